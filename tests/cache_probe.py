"""Build shipped configurations, evaluate their torque at fixed states and dump it (a helper of the cache tests).

Run as a script, in a process of its own (numba reads ``NUMBA_CACHE_DIR`` at import; it must be set)::

    python tests/cache_probe.py tuned paper --dump out.npz

builds the named configurations (:data:`CONFIGS`) in the order given, *all before any runs* (each build compiles
or loads its kernels, the step's entry among them), then evaluates each one's public call ``ctrl(t, q, v)`` at
:func:`states` (``q0`` and small seeded perturbations, the same in every process) and, for the MuJoCo plant, a few
substeps of the plant under that torque. The ``.npz`` holds ``<config>/tau``, ``<config>/rho``, ``<config>/status``
(and ``<config>/q``, ``<config>/v`` for the MuJoCo plant) and a JSON ``meta``:

- ``configs``: per configuration, the key of its step entry (:func:`robust_ts.kernels.step.task_step_at`,
  :func:`entry_key`) and whether the step's block held NaN before the first call (``ROBUST_TS_POISON_SCRATCH``);
- ``entries``: every step entry the process asked for, in order, with the configuration that asked first and
  whether numba compiled it here or loaded it from the cache;
- ``requests``: the entry keys each configuration's build asked for (a baseline's build also designs the robust
  law, so it asks for the robust law's entry first);
- ``errors``: what a configuration's evaluation raised, if it did (the others are still evaluated);
- ``cpu``: CPU seconds of the imports, of each build and of the whole process.

``--build-only`` builds (compiles) and writes only ``meta``. The probe uses the public API (``engine.entry``,
``engine.mutable_buffers()``, numba's ``Dispatcher.stats``) plus two internals, in one marked section: the entry's
closure (what configuration an entry is) and the engine's reference to
:func:`~robust_ts.kernels.step.task_step_at` (which entries a build asks for).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import replace
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

#: States evaluated per configuration (the first is ``(q0, v0)`` at ``t = 0``).
N_STATES = 4
#: Their times: within the first period, later ones (φ(t), the reference and the fault clock move).
TIMES = (0.0, 0.0135, 0.25, 1.7)
#: MuJoCo substeps (1 ms each) run under the controller's torque.
N_MUJOCO_STEPS = 5
#: Length in [s] of the short closed-loop run of each configuration (``Scenario.run``).
RUN_DURATION = 0.02


def _paper() -> Any:
    from robust_ts import scenarios

    return scenarios.paper_two_link()


def _tuned() -> Any:
    from robust_ts import scenarios

    return scenarios.tuned_two_link()


def _panda_pose() -> Any:
    from robust_ts import scenarios

    return scenarios.panda_pose()


def _ur5_pose() -> Any:
    from robust_ts import scenarios

    return scenarios.ur5_pose()


def _any_arm_panda() -> Any:
    from robust_ts import scenarios

    return scenarios.any_arm("panda")


def _osc() -> Any:
    from robust_ts import scenarios

    return scenarios.panda_pose(controller="osc")


def _computed_torque() -> Any:
    from robust_ts import scenarios

    return scenarios.panda_pose(controller="computed_torque")


def _faults() -> Any:
    from robust_ts import scenarios
    from robust_ts.simulation.faults import EncoderNoise, Latency, TorqueSaturation, apply_faults

    faults = [Latency(1), EncoderNoise(1e-4, 1e-3), TorqueSaturation(4000.0)]  # clips some of the states only
    return apply_faults(scenarios.tuned_two_link(), faults, np.random.default_rng(26))


def _mujoco() -> Any:
    from robust_ts import scenarios

    return scenarios.paper_two_link(control_period=1e-3).on_mujoco()


#: The shipped configurations, by name: the paper's and the tuned two-link case, the 6-D pose cases, a 3-D circle on
#: the Panda, the OSC and computed-torque baselines (on the Panda pose case), the tuned law behind faults and the
#: paper's case on the MuJoCo plant.
CONFIGS: dict[str, Callable[[], Any]] = {
    "paper": _paper,
    "tuned": _tuned,
    "panda_pose": _panda_pose,
    "ur5_pose": _ur5_pose,
    "any_arm_panda": _any_arm_panda,
    "osc": _osc,
    "computed_torque": _computed_torque,
    "faults": _faults,
    "mujoco": _mujoco,
}


def states(q0: np.ndarray, v0: np.ndarray, model: Any) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """``N_STATES`` states ``(t, q, v)``: ``(0, q0, v0)``, then ``q0 ⊕ 0.05 N(0, 1)``, ``v = 0.2 N(0, 1)``
    (``np.random.default_rng(2026)``): the same in every process."""
    import pinocchio as pin

    rng = np.random.default_rng(2026)
    out = [(TIMES[0], np.array(q0, float), np.array(v0, float))]
    for t in TIMES[1:N_STATES]:
        dq = 0.05 * rng.standard_normal(model.nv)
        out.append((t, np.asarray(pin.integrate(model, q0, dq), float), 0.2 * rng.standard_normal(model.nv)))
    return out


def engine_of(controller: Any) -> Any:
    """The :class:`~robust_ts.control.engine.LawEngine` of a controller (through a fault wrapper)."""
    inner = getattr(controller, "controller", controller)
    return inner.engine


def nan_before_first_call(controller: Any) -> bool:
    """Whether the engine's blocks (:meth:`~robust_ts.control.engine.LawEngine.mutable_buffers`: the step's float
    block, whose outputs, scratch and derived ρ's work are fields of it) hold NaN before the first call: under
    ``ROBUST_TS_POISON_SCRATCH`` they do, else never (an unused minimum starts at ``inf``, nothing at NaN)."""
    return any(bool(np.isnan(b).any()) for b in engine_of(controller).mutable_buffers())


# --------------------------------------------------------------------------------- the one place with internals
# What the public API does not say, and the probe needs: which step entry (robust_ts.kernels.step.task_step_at)
# each build asks for, and what configuration an entry is. The entry's *configuration* is read from the values its
# closure holds (``is_pose``, ``rho``, ``bound``, ``general_rho``; ``entry_data`` for an entry that takes ``data``'s
# buffers), not from its name, so that a broken naming (two configurations under one name) still tells them apart.
# The requests are recorded by wrapping the engine module's reference to ``task_step_at`` (the engine imports it
# by name). Everything else the probe reads is public: ``engine.entry``, ``mutable_buffers()``, numba's
# ``Dispatcher.stats``.
_CLOSURE = ("is_pose", "rho", "bound", "general_rho")


def entry_key(entry: Any) -> str:
    """``<function>:<pieces>`` of a step entry (a dispatcher), e.g. ``entry:is_pose,bound``."""
    fn = entry.py_func
    cells = dict(zip(fn.__code__.co_freevars, (c.cell_contents for c in fn.__closure__ or ()), strict=True))
    return f"{fn.__code__.co_name}:" + ",".join(name for name in _CLOSURE if cells[name] is not None)


class EntryLog:
    """Every step entry the process asks for (:func:`~robust_ts.kernels.step.task_step_at`, through the engine's
    reference to it): which configuration's build asked for which keys, and for each entry whether numba compiled
    it in this process (a cache miss) or loaded it from the cache (a hit)."""

    def __init__(self) -> None:
        import robust_ts.control.engine as engine_module

        self.building = ""
        self.requests: dict[str, list[str]] = {}  # configuration -> keys its build asked for, in order
        self.entries: list[tuple[str, Any]] = []  # (first asker, dispatcher), in the order first asked for
        inner = engine_module.task_step_at

        def recording(*args: Any) -> Any:
            entry = inner(*args)
            keys = self.requests.setdefault(self.building, [])
            if entry_key(entry) not in keys:
                keys.append(entry_key(entry))
            if all(e is not entry for _, e in self.entries):
                self.entries.append((self.building, entry))
            return entry

        engine_module.task_step_at = recording

    def report(self) -> dict[str, Any]:
        entries = [
            {
                "key": entry_key(entry),
                "by": by,
                "compiled": sum(entry.stats.cache_misses.values()),
                "loaded": sum(entry.stats.cache_hits.values()),
            }
            for by, entry in self.entries
        ]
        return {"entries": entries, "requests": self.requests}


# ------------------------------------------------------------------------------------------------ evaluation
def evaluate(name: str, sc: Any, out: dict[str, np.ndarray]) -> None:
    """Into ``out``: τ, ρ and status of ``sc.controller`` at :func:`states`, then τ, ρ and ``q`` of a short run of
    the scenario (:data:`RUN_DURATION`; the simulator's compiled loop where it has one), and the MuJoCo plant's
    substeps under the controller."""
    ctrl, engine = sc.controller, engine_of(sc.controller)
    model = sc.plant.robot.model
    taus, rhos, status = [], [], []
    for t, q, v in states(sc.q0, sc.v0, model):
        taus.append(np.array(ctrl(t, q, v), float))
        rhos.append(engine.last.rho)
        status.append(engine.status)
    out.update({f"{name}/tau": np.array(taus), f"{name}/rho": np.array(rhos), f"{name}/status": np.array(status)})
    # the simulator's compiled loops call the step through its address, which numba looks up by the entry's
    # symbol name: before the fix the direct calls above were right and this run ran another configuration's step
    run = replace(sc, duration=RUN_DURATION).run()
    out[f"{name}/run_tau"], out[f"{name}/run_q"] = np.asarray(run.tau), np.asarray(run.q)
    if run.rho is not None:
        out[f"{name}/run_rho"] = np.asarray(run.rho)
    if type(sc.plant).__name__ == "MuJoCoPlant":  # a few substeps of the plant under the controller's torque
        sub = sc.plant.substepper(np.array(sc.q0, float), np.array(sc.v0, float), 1e-3)
        qs, vs = [], []
        for k in range(N_MUJOCO_STEPS):
            t = k * 1e-3
            tau = np.array(ctrl(t, sub.q.copy(), sub.v.copy()), float)
            sub.advance(t, tau)
            qs.append(sub.q.copy())
            vs.append(sub.v.copy())
        out[f"{name}/q"], out[f"{name}/v"] = np.array(qs), np.array(vs)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("configs", nargs="+", choices=sorted(CONFIGS), metavar="CONFIG")
    p.add_argument("--dump", required=True, help="the .npz to write")
    p.add_argument("--build-only", action="store_true", help="build (compile) only; write meta")
    args = p.parse_args(argv)
    if "NUMBA_CACHE_DIR" not in os.environ:
        p.error("set NUMBA_CACHE_DIR (the tests never touch the repository's own cache)")
    warnings.simplefilter("ignore")  # design warnings are not what this probes
    log = EntryLog()
    built, cpu = {}, {"import": time.process_time()}
    for name in args.configs:  # every entry compiled or loaded before any configuration runs
        log.building = name
        start = time.process_time()
        built[name] = CONFIGS[name]()
        cpu[name] = time.process_time() - start
    configs: dict[str, Any] = {}
    arrays: dict[str, np.ndarray] = {}
    errors: dict[str, str] = {}
    for name, sc in built.items():
        engine = engine_of(sc.controller)
        configs[name] = {"key": entry_key(engine.entry), "fused": bool(engine.fused),
                         "nan": nan_before_first_call(sc.controller)}  # fmt: skip
        if not args.build_only:
            try:
                evaluate(name, sc, arrays)
            except Exception as exc:  # reported (what it computed so far is kept), the others still evaluated
                errors[name] = f"{type(exc).__name__}: {exc}"
    cpu["total"] = time.process_time()
    meta = {"configs": configs, "errors": errors, "cpu": cpu, **log.report()}
    np.savez(args.dump, meta=np.array(json.dumps(meta)), **arrays)
    return 0


if __name__ == "__main__":
    sys.exit(main())
