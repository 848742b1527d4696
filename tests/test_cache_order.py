"""numba's on-disk cache gives every configuration its own compiled step, however the cache was filled (issue 26).

The step has one compiled entry per configuration (:func:`robust_ts.kernels.step.task_step_at`). Before the fix
every entry had one name, and its compiled symbol was that name plus a per-process counter: two entries compiled
first in two processes defined one symbol. A process that loaded both from the cache still ran each one right when
called from Python, but the simulator's compiled loops, which call the step through its address (looked up by
symbol name), ran one configuration's step on the other's buffers: the tuned two-link run reported ``status
failed``, with ρ ~ 1e-302. So the probe runs each configuration's closed loop for a few periods too.

Every process here is ``tests/cache_probe.py`` (it builds configurations and dumps their τ at fixed states and
along a short run), with ``NUMBA_CACHE_DIR`` in a scratch folder, so the repository's own cache is neither read
nor written. The reference is one process that compiles every configuration with an empty cache of its own
(nothing loaded from disk); the other tests start from a copy of its cache. Run on the commit before the fix
(``PYTHONPATH=<old>/src``), the cache-order and recipe tests fail (and the poison test, which needs the fix's
``ROBUST_TS_POISON_SCRATCH``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cache_probe import CONFIGS

PROBE = Path(__file__).with_name("cache_probe.py")
#: Every shipped configuration the probe builds.
ALL: tuple[str, ...] = tuple(CONFIGS)
#: Two ways of filling one cache: the configurations each process builds, process after process. Each starts
#: processes with a two-link case whose entry is not cached yet: that build compiles its step entry before any other
#: function, and numba numbers a process's compiled functions in the order it compiles them (the symbol's ``v1``),
#: so that before the fix the paper's and the tuned entry, compiled first in two processes, got one symbol. (A
#: process whose build compiles other kernels first, as a 6-D design does, gives its entry another number.)
ORDERS: dict[str, tuple[tuple[str, ...], ...]] = {
    "forward": (
        ("paper", "panda_pose", "osc"),
        ("tuned", "computed_torque", "any_arm_panda"),
        ("faults", "mujoco", "ur5_pose"),
    ),
    "backward": (
        ("tuned", "any_arm_panda"),
        ("paper", "faults", "ur5_pose"),
        ("computed_torque", "osc", "panda_pose", "mujoco"),
    ),
}
#: The step entries' cache files: ``step._configured.<locals>.entry-….nbi/.nbc`` before the fix,
#: ``step.entry__<configuration>-….nbi/.nbc`` after it.
ENTRY_FILES = "step.*entry*"
#: Environment variable of :mod:`robust_ts.control.engine` that fills new scratch with NaN.
POISON_SCRATCH = "ROBUST_TS_POISON_SCRATCH"
#: Same compiled code on the same input: the same τ (to the bit, in practice).
TOL = 1e-12
#: Processes at a time (the machine has two cores).
WORKERS = 2
#: A guard against a hung process, not a measurement.
TIMEOUT = 1800


@dataclass
class Probe:
    """What one probe process reported (see ``tests/cache_probe.py``)."""

    meta: dict[str, Any]
    arrays: dict[str, np.ndarray]
    cache: Path

    def key(self, config: str) -> tuple[bool, ...]:
        return tuple(self.meta["configs"][config]["key"])

    def compiled(self) -> list[tuple[bool, ...]]:
        """The entries this process compiled (rather than loaded from the cache)."""
        return [tuple(e["key"]) for e in self.meta["entries"] if e["compiled"]]


def probe(configs: Iterable[str], cache: Path, dump: Path, *, build_only: bool = False, **env: str) -> Probe:
    """``tests/cache_probe.py configs --dump dump`` in a fresh process with ``NUMBA_CACHE_DIR=cache``."""
    args = [sys.executable, str(PROBE), *configs, "--dump", str(dump), *(["--build-only"] if build_only else [])]
    environ = {k: v for k, v in os.environ.items() if k != POISON_SCRATCH}
    environ.update(NUMBA_CACHE_DIR=str(cache), **env)
    proc = subprocess.run(args, env=environ, capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 0, f"{' '.join(args[1:])} failed:\n{proc.stdout}\n{proc.stderr}"
    with np.load(dump) as data:
        arrays = {k: data[k] for k in data.files if k != "meta"}
        meta = json.loads(str(data["meta"]))
    return Probe(meta, arrays, cache)


def in_parallel(jobs: Sequence[Callable[[], Any]]) -> list[Any]:
    with ThreadPoolExecutor(WORKERS) as pool:
        return [f.result() for f in [pool.submit(job) for job in jobs]]


def mismatches(got: Probe, ref: Probe, configs: Iterable[str], label: str) -> list[str]:
    """Every array of ``configs`` that differs from the reference's (beyond :data:`TOL`), or is missing, and what
    an evaluation raised."""
    out = [f"{label}: {config} raised {error}" for config, error in got.meta["errors"].items()]
    for config in configs:
        for name in sorted(k for k in ref.arrays if k.startswith(config + "/")):
            a, b = got.arrays.get(name), ref.arrays[name]
            if a is None or a.shape != b.shape:
                out.append(f"{label}: {name} missing or of shape {None if a is None else a.shape}, not {b.shape}")
            elif not np.allclose(a, b, rtol=TOL, atol=TOL, equal_nan=False):
                diff = np.max(np.abs(np.nan_to_num(a - b, nan=np.inf)))
                out.append(f"{label}: {name} differs by up to {diff:.3g}: {a.ravel()[:4]} vs {b.ravel()[:4]}")
    return out


def nothing_compiled(got: Probe, label: str) -> list[str]:
    """A check process must load every entry from the cache (else it tests a fresh compile, not the cache)."""
    return [f"{label}: compiled {key} instead of loading it" for key in got.compiled()]


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """Every configuration compiled in one process with an empty cache of its own, started at once and awaited by
    ``.result()`` (so that it runs alongside the first test's processes)."""
    folder = tmp_path_factory.mktemp("reference")
    with ThreadPoolExecutor(1) as pool:
        future: Future[Probe] = pool.submit(probe, ALL, folder / "cache", folder / "reference.npz")
        yield future


def settled(reference: Future[Probe]) -> Probe:
    """The reference, once its process is done: every entry compiled there (none loaded), nothing raised."""
    ref = reference.result()
    assert not ref.meta["errors"], ref.meta["errors"]
    assert all(e["compiled"] and not e["loaded"] for e in ref.meta["entries"]), "the reference loaded a step"
    return ref


def copy_of_reference_cache(ref: Probe, to: Path) -> Path:
    shutil.copytree(ref.cache, to)
    return to


# ---------------------------------------------------------------------------------------------- 1. cache order
@pytest.mark.slow
def test_one_cache_filled_in_either_order_gives_each_configuration_its_fresh_compile_torque(reference, tmp_path):
    assert all(sorted(c for group in groups for c in group) == sorted(ALL) for groups in ORDERS.values())

    def fill_then_check(order: str) -> tuple[list[Probe], Probe]:
        cache = tmp_path / order
        fills = [probe(group, cache, tmp_path / f"{order}-{i}.npz", build_only=True)
                 for i, group in enumerate(ORDERS[order])]  # fmt: skip
        loading = ALL if order == "forward" else ALL[::-1]  # the check loads the entries in either order too
        return fills, probe(loading, cache, tmp_path / f"{order}-check.npz")

    runs = dict(zip(ORDERS, in_parallel([lambda o=o: fill_then_check(o) for o in ORDERS]), strict=True))
    ref = settled(reference)
    for order, (fills, _) in runs.items():  # the premise of ORDERS: the two-link entries compiled in two processes
        where = {key: i for i, fill in enumerate(fills) for key in fill.compiled()}
        assert where[ref.key("paper")] != where[ref.key("tuned")], (order, where)
    checks = {order: check for order, (_, check) in runs.items()}
    bad = [m for order, got in checks.items() for m in nothing_compiled(got, order)]
    bad += [m for order, got in checks.items() for m in mismatches(got, ref, ALL, order)]
    assert not bad, "\n".join(bad)


# ---------------------------------------------------------------------------------------------- 2. the recipe
def representatives(ref: Probe) -> tuple[list[str], list[str]]:
    """One configuration per distinct entry key, in two phases: those whose build asks for their own entry only,
    then the others (a baseline's build designs the robust law first), whose other entries phase 1 compiles."""
    by_key: dict[tuple[bool, ...], list[str]] = {}
    for config in ALL:
        by_key.setdefault(ref.key(config), []).append(config)
    asks = {c: [tuple(k) for k in ref.meta["requests"][c]] for c in ALL}
    alone, after = [], []
    for key, configs in by_key.items():
        own = [c for c in configs if asks[c] == [key]]
        (alone if own else after).append(own[0] if own else min(configs, key=lambda c: len(asks[c])))
    first = {ref.key(c) for c in alone}
    for config in after:
        missing = [k for k in asks[config] if k != ref.key(config) and k not in first]
        assert not missing, f"{config}'s build asks for {missing}, which no configuration compiles alone"
    return alone, after


@pytest.mark.slow
def test_entries_compiled_alone_in_separate_processes_then_loaded_together_run_their_own_steps(reference, tmp_path):
    """The issue's recipe for every pair of configurations with different entries, at once: fill the cache, delete
    the step entries, compile each entry alone (the only entry compiled in its process, so that before the fix
    each got the same symbol), then load them all in one fresh process, in both orders, and check every
    configuration's τ; and the issue's own pair (build tuned, build paper, run them) in a process of its own.

    Loading all the entries in one process puts every pair (A, B) in it, in both orders across the two check
    processes: the pairwise recipe's 15 pairs in 6 compiles and 3 checks instead of 30 compiles and 15 checks."""
    ref = settled(reference)
    assert ref.key("tuned") != ref.key("paper")  # the pair has two entries
    cache = copy_of_reference_cache(ref, tmp_path / "cache")
    entries = sorted(cache.rglob(ENTRY_FILES))
    keys = {ref.key(c) for c in ALL}
    assert len([p for p in entries if p.suffix == ".nbc"]) >= len(keys), [p.name for p in entries]
    for path in entries:
        path.unlink()
    assert any(cache.rglob("*.nbc")), "the other kernels stay cached"

    alone, after = representatives(ref)
    assert len(alone) + len(after) == len(keys)
    compiles = {}
    for phase in (alone, after):
        runs = in_parallel([lambda c=c: probe([c], cache, tmp_path / f"alone-{c}.npz", build_only=True) for c in phase])
        compiles.update(zip(phase, runs, strict=True))
    # the recipe's premise: each entry is the one entry its process compiled (the others it needs were loaded)
    assert {c: got.compiled() for c, got in compiles.items()} == {c: [ref.key(c)] for c in compiles}

    checks = in_parallel(
        [
            lambda: ("all, forward", probe(ALL, cache, tmp_path / "forward.npz")),
            lambda: ("all, backward", probe(ALL[::-1], cache, tmp_path / "backward.npz")),
            lambda: ("tuned then paper", probe(["tuned", "paper"], cache, tmp_path / "pair.npz")),
        ]
    )
    bad = [m for label, got in checks for m in nothing_compiled(got, label)]
    bad += [m for label, got in checks for m in mismatches(got, ref, got.meta["configs"], label)]
    assert not bad, "\n".join(bad)


# ---------------------------------------------------------------------------------------------- 3. poisoned scratch
@pytest.mark.slow
def test_no_kernel_reads_scratch_before_writing_it(reference, tmp_path):
    """With the engines' outputs and scratch (and the derived ρ's) NaN until written, every configuration's τ is
    finite and the unpoisoned one: no kernel reads a float of them before writing it, in any configuration."""
    from robust_ts.control import engine

    assert engine.POISON_SCRATCH == POISON_SCRATCH
    ref = settled(reference)
    cache = copy_of_reference_cache(ref, tmp_path / "cache")
    got = probe(ALL, cache, tmp_path / "poisoned.npz", **{POISON_SCRATCH: "1"})
    configs = got.meta["configs"]
    # the poison is live (scratch all NaN before the first call), and absent from the reference
    assert {c: (m["scratch_nan"], m["rho_scratch_nan"]) for c, m in configs.items()} == {c: (True, True) for c in ALL}
    assert all(m["scratch_zero"] for m in ref.meta["configs"].values())
    bad = [f"{k} not finite: {a}" for k, a in got.arrays.items() if not np.all(np.isfinite(a))]
    bad += mismatches(got, ref, ALL, "poisoned")
    assert not bad, "\n".join(bad)
