r"""Closed-loop simulation of a controller on a plant.

Two modes:

- **continuous time** (``control_period=None``): the controller is evaluated
  inside the ODE right-hand side ``ẏ = (q̇, q̈(t, q, q̇, τ(t, q, q̇)))`` and a
  stiff-capable SciPy integrator (Radau by default) follows it; this is the
  setting of the paper's proof.
- **sampled data** (``control_period=dt``): the torque is computed at
  ``t_k = k dt`` and held (zero-order hold) while the plant is integrated with
  fixed-step RK4 substeps: what a robot running at ``1/dt`` Hz sees. A plant
  that integrates itself (:class:`~robust_ts.contracts.SteppingPlant`, e.g. the
  Pinocchio plant's compiled substep) does the substeps; any other
  :class:`~robust_ts.contracts.Plant` is integrated here through ``acceleration``.

The configuration is integrated in the tangent space, ``q = q₀ ⊕ δ`` with
``δ̇ = q̇``, exact for the 1-DoF joints of fixed-base arms (revolute,
prismatic and ``continuous`` joints, where nq ≠ nv).

After the run, every sample is analysed with the *true* plant (``A`` from the
true ``M``, ``ë`` from the true ``q̈``): ``ΔA = A(ṙ + Ke + αr) + u_r`` and
``V̇ = K eᵀė + rᵀṙ`` (paper Eq. 24, 29).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from functools import partial
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from robust_ts._validate import positive, vector
from robust_ts.contracts import (
    CompiledLoopController,
    CompiledStep,
    CompiledSubstepper,
    Controller,
    LoggingController,
    Plant,
    SteppedController,
    SteppingPlant,
    TaskSpaceController,
)
from robust_ts.control.sampling import ChatteringMonitor
from robust_ts.errors import InvalidArgument, SimulationDiverged, SimulationStalled
from robust_ts.kernels.closed_loop import (
    BAD_STATE,
    PROGRESS_LAYOUT,
    PROGRESS_LOGGED,
    PROGRESS_PERIOD,
    PROGRESS_SAMPLES,
    control_periods,
    record_samples,
)
from robust_ts.kernels.plant import axpy, bad_state, first_bad_sample, rk4_advance_at, rk4_combine
from robust_ts.simulation.health import warn_if_failed
from robust_ts.simulation.result import Result


def simulate(
    plant: Plant,
    controller: Controller,
    q0: npt.ArrayLike,
    v0: npt.ArrayLike,
    duration: float,
    *,
    control_period: float | None = None,
    sample_period: float = 1e-3,
    method: str = "Radau",
    rtol: float = 1e-7,
    atol: float = 1e-9,
    max_step: float = np.inf,
    substep: float = 1e-3,
    max_velocity: float = 1e3,
    analyse: bool = True,
    saturate: bool = False,
    max_steps: int | None = None,
    max_wall_time: float | None = None,
    progress: bool | None = None,
) -> Result:
    """Simulate ``controller`` on ``plant`` from ``(q0, v0)`` for ``duration`` seconds.

    Args:
        plant: The true robot (:class:`~robust_ts.plants.Plant`).
        controller: Any callable ``controller(t, q, v) -> tau``.
        q0, v0: Initial state. ``(nq,)``, ``(nv,)``
        duration: Simulated time in [s].
        control_period: ``None`` for continuous time, else the zero-order-hold
            period ``dt`` in [s].
        sample_period: Spacing of the recorded samples in [s] (1 ms default).
        method: SciPy integrator for continuous time (``"Radau"``, ``"BDF"``, ``"LSODA"``).
        rtol, atol: Its tolerances.
        max_step: Its largest step in [s].
        substep: Largest RK4 substep in sampled-data mode in [s].
        max_velocity: A joint speed above this (or NaN) counts as divergence.
        analyse: Compute the Lyapunov and ΔA analysis (needs the controller's
            ``task``, ``reference``, ``K`` and ``alpha``).
        saturate: Clip the applied torque to the plant's URDF ``effortLimit``
            (joints with a zero or infinite limit are not clipped); the result
            records which samples were clipped (``Result.saturated``).
        max_steps: Continuous time: the integrator's step budget; default ``50 000`` per simulated
            second (at least 100 000). Beyond it the run stops with :class:`SimulationStalled`.
        max_wall_time: A wall-clock budget in [s] for either mode (default: none); beyond it the run
            stops with :class:`SimulationStalled`, keeping the samples so far.
        progress: A progress bar over simulated time (tqdm, on stderr): ``True`` always, ``False``
            never, ``None`` (default) when stderr is a terminal and the run takes more than 2 s.

    A continuous-time run whose integrator stalls (1000 steps in a row advancing time by less than
    ``10⁻⁶ × duration``: step-size collapse, e.g. a chattering law started at a singular configuration)
    stops with :class:`SimulationStalled` too. A run that finishes but fails its job (the reference
    leaves the arm's reach, the certified bound fails, a joint saturates most of the time; see
    :mod:`robust_ts.simulation.health`) issues a :class:`~robust_ts.errors.RunFailedWarning`.

    Sampled data with one substep per control period, a controller compiled whole (a
    :class:`~robust_ts.contracts.CompiledLoopController`: the library's laws and baselines with compiled
    pieces) and the Pinocchio plant (a :class:`~robust_ts.contracts.CompiledSubstepper`) run in compiled
    blocks (:mod:`robust_ts.kernels.closed_loop`), bit-identical to the Python loop any other pair takes; in
    continuous time, such a controller's samples are recorded in compiled blocks likewise.

    Returns:
        The :class:`~robust_ts.simulation.result.Result`.

    Raises:
        SimulationDiverged: with ``.result`` holding every sample up to the failure; its message names the
            joint, the time, the torque and σ.
        SimulationStalled: (a :class:`SimulationDiverged`) the integrator stalled or a budget ran out.
    """
    nq, nv = plant.nq, plant.nv
    q0 = vector(q0, nq, "q0")
    v0 = vector(v0, nv, "v0")
    duration = positive(duration, "duration")
    sample_period = positive(sample_period, "sample_period")
    model = plant.robot.model
    if any(j.nv != 1 for j in model.joints[1:]):
        raise InvalidArgument("simulate supports arms with 1-DoF joints only (no spherical/free-flyer joints)")
    limit = plant.robot.effort_limit
    lim = np.where(np.isfinite(limit) & (limit > 0), limit, np.inf)
    compute = _applied_torque(controller, lim if saturate else None)

    def config(delta: np.ndarray) -> np.ndarray:
        return q0 + delta if nq == nv else pin.integrate(model, q0, delta)

    def diverged(q: np.ndarray, v: np.ndarray) -> bool:
        return bool(bad_state(q, v, max_velocity))

    max_steps, max_wall_time = _budgets(duration, max_steps, max_wall_time)
    n_samples = int(np.floor(duration / sample_period + 1e-9)) + 1
    t_grid = np.arange(n_samples) * sample_period
    Q, V, TAU = np.full((n_samples, nq), np.nan), np.full((n_samples, nv), np.nan), np.full((n_samples, nv), np.nan)
    diags: _LoggedSamples = _LoggedSamples()
    dt = None if control_period is None else positive(control_period, "control_period")
    wall = time.perf_counter()
    message, stalled = "", False
    budget = _Budget(duration, max_steps, max_wall_time, progress)
    try:
        if dt is None:
            k_done = _run_continuous(plant, compute, controller, config, q0, v0, t_grid, Q, V, TAU, diags, method,
                                     rtol, atol, max_step, diverged, budget, max_velocity)  # fmt: skip
        else:
            k_done = _run_sampled(plant, compute, controller, config, nv, v0, dt, t_grid, sample_period, substep, Q,
                                  V, TAU, diags, diverged, budget=budget, max_velocity=max_velocity)  # fmt: skip
    except _Diverged as exc:
        k_done, message, stalled = exc.k, str(exc), exc.stalled
    except (np.linalg.LinAlgError, FloatingPointError) as exc:  # NaN reached a factorisation
        k_done, message = len(diags), f"{type(exc).__name__}: {exc}"
    finally:
        budget.close()
    if message and not stalled:
        message += _blame(Q, V, TAU, min(k_done, len(diags)), controller, max_velocity, lim)

    n = min(k_done, len(diags))
    meta = _meta(plant, controller, dt, sample_period, duration, method, time.perf_counter() - wall, message,
                 stalled, budget.steps, saturate)  # fmt: skip
    result = Result.from_samples(
        t=t_grid[:n], q=Q[:n], v=V[:n], tau=TAU[:n], diagnostics=diags[:n], plant=plant, controller=controller,
        analyse=analyse, meta=meta, saturated=(np.abs(TAU[:n]) >= lim * (1 - 1e-12)) if saturate else None,
    )  # fmt: skip
    if message:
        cls = SimulationStalled if stalled else SimulationDiverged
        what = "stopped" if stalled else "diverged"
        raise cls(f"simulation {what} at t = {result.t[-1] if n else 0.0:.4f} s: {message}", result)
    warn_if_failed(result)
    return result


def _meta(plant: Plant, controller: Controller, dt: float | None, sample_period: float, duration: float, method: str,
          wall_time: float, message: str, stalled: bool, steps: int, saturate: bool) -> dict[str, Any]:  # fmt: skip
    """The run's record in :attr:`Result.meta`: its mode, settings, outcome, the plant's limits, the reach check."""
    return {
        "mode": "continuous" if dt is None else "sampled",
        "control_period": dt,
        "sample_period": sample_period,
        "duration": duration,
        "method": method if dt is None else "rk4-zoh",
        "wall_time": wall_time,
        "status": "diverged" if message else "ok",
        "message": message,
        "stalled": stalled,
        "steps": steps,
        "saturate": bool(saturate),
        **_limits(plant.robot),
        **_reach(plant.robot, controller),
    }


def _budgets(duration: float, max_steps: int | None, max_wall_time: float | None) -> tuple[int, float | None]:
    """The integrator's step budget (default 50 000 per simulated second, at least 100 000) and the wall budget."""
    if max_steps is None:
        max_steps = max(100_000, int(np.ceil(50_000 * duration)))
    elif not isinstance(max_steps, int | np.integer) or max_steps < 1:
        raise InvalidArgument(f"`max_steps` must be a positive integer, got {max_steps!r}")
    if max_wall_time is not None:
        max_wall_time = positive(max_wall_time, "max_wall_time")
    return int(max_steps), max_wall_time


def _blame(Q: np.ndarray, V: np.ndarray, TAU: np.ndarray, n: int, controller: Controller, max_velocity: float,
           limit: np.ndarray) -> str:  # fmt: skip
    """What blew up: the joint, its speed, the torque and σ at the last good sample (for the message)."""
    if n == 0:
        return ""
    v, tau = V[n - 1], TAU[n - 1]
    parts = []
    j = int(np.nanargmax(np.abs(v))) if np.any(np.isfinite(v)) else 0
    parts.append(f"fastest joint {j + 1} at |v| = {abs(v[j]):.3g} rad/s (limit for divergence {max_velocity:g})")
    if np.any(np.isfinite(tau)):
        i = int(np.nanargmax(np.abs(tau)))
        lim = "" if not np.isfinite(limit[i]) else f", effort limit {limit[i]:.3g}"
        parts.append(f"largest torque {tau[i]:.3g} N m on joint {i + 1}{lim}")
    sigma = controller.min_sigma if isinstance(controller, _HasSigma) else None
    if sigma is not None and np.isfinite(sigma):
        parts.append(f"min sigma so far {sigma:.3g}" + (" (near a singularity)" if sigma < 0.05 else ""))
    return "; last good sample: " + ", ".join(parts)


@runtime_checkable
class _HasSigma(Protocol):
    @property
    def min_sigma(self) -> float: ...


def _reach(robot: Any, controller: Controller) -> dict[str, Any]:
    """The task frame's reach (for :mod:`robust_ts.simulation.health`): ``reach`` [m] from ``reach_center``."""
    if not isinstance(controller, TaskSpaceController):
        return {}
    try:
        center, radius = robot.reach(controller.frame)
    except Exception:  # a model the reach bound does not cover: no workspace check
        return {}
    task = controller.task
    axes = [int(a) for a in np.asarray(task.rows)[np.asarray(task.position_rows, int)]]
    return {"reach": float(radius), "reach_center": [float(x) for x in center], "position_axes": axes}


class _Budget:
    """Step and wall-clock budgets, stall detection and the progress bar of one run."""

    #: Steps per stall check, and the least share of the duration they must advance.
    STALL_WINDOW = 1000
    STALL_SPAN = 1e-6

    def __init__(self, duration: float, max_steps: int, max_wall_time: float | None, progress: bool | None) -> None:
        self.duration, self.max_steps, self.max_wall_time = duration, int(max_steps), max_wall_time
        self.steps = 0
        self.start = time.perf_counter()
        self._t_window = 0.0
        self._shown = 0.0
        self.bar: Any = None
        if progress is None:
            progress = sys.stderr.isatty()
            auto = True
        else:
            auto = False
        if progress:
            try:
                from tqdm import tqdm
            except ImportError:
                if not auto:
                    raise InvalidArgument("`progress=True` needs tqdm (pip install tqdm)") from None
            else:
                self.bar = tqdm(total=duration, unit="s sim", delay=2.0 if auto else 0.0, leave=False,
                                bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} s [{elapsed}<{remaining}]")  # fmt: skip

    def step(self, t: float, k: int) -> None:
        """After one integrator step reaching ``t`` (``k`` samples stored): budgets and stall."""
        self.steps += 1
        if self.steps > self.max_steps:
            raise _Diverged(f"the integrator used its step budget (max_steps = {self.max_steps}) at t = {t:.6g} s; "
                            "raise max_steps, or use a control period", k, stalled=True)  # fmt: skip
        if self.steps % self.STALL_WINDOW == 0:
            if t - self._t_window < self.STALL_SPAN * self.duration:
                raise _Diverged(
                    f"the integrator stalled: {self.STALL_WINDOW} steps advanced t by {t - self._t_window:.3g} s "
                    f"(mean step {(t - self._t_window) / self.STALL_WINDOW:.3g} s) at t = {t:.6g} s", k, stalled=True
                )  # fmt: skip
            self._t_window = t
            self.tick(t, k)

    def tick(self, t: float, k: int) -> None:
        """Wall-clock budget and progress (called every few steps)."""
        if self.max_wall_time is not None and time.perf_counter() - self.start > self.max_wall_time:
            raise _Diverged(f"the run used its wall-clock budget (max_wall_time = {self.max_wall_time:g} s) at "
                            f"t = {t:.6g} s", k, stalled=True)  # fmt: skip
        if self.bar is not None:
            self.bar.update(t - self._shown)
            self._shown = t

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _applied_torque(controller: Controller, limit: np.ndarray | None) -> Controller:
    """The torque the plant receives: the controller's (unchecked ``compute`` when it has one), clipped to
    ``±limit`` when given."""
    raw: Controller = controller.compute if isinstance(controller, SteppedController) else controller
    if limit is None:
        return raw

    def clipped(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.clip(raw(t, q, v), -limit, limit)

    return clipped


def _limits(robot: object) -> dict[str, list[float]]:
    """The plant's URDF limits, for the result's ``meta`` (position limits only when nq = nv)."""
    model = robot.model  # type: ignore[attr-defined]
    out = {
        "effort_limit": [float(x) for x in model.effortLimit],
        "velocity_limit": [float(x) for x in model.velocityLimit],
    }
    if model.nq == model.nv:
        out["position_lower"] = [float(x) for x in model.lowerPositionLimit]
        out["position_upper"] = [float(x) for x in model.upperPositionLimit]
    return out


class _Diverged(Exception):
    def __init__(self, message: str, k: int, *, stalled: bool = False) -> None:
        super().__init__(message)
        self.k = k
        self.stalled = stalled

    @classmethod
    def bad_state(cls, t: float, k: int) -> _Diverged:
        """The state went NaN or too fast at ``t``; ``k`` samples are kept."""
        return cls(f"state is NaN or |v| too large at t = {t:.4f} s", k)


def _record(controller: Controller) -> object:
    return controller.last if isinstance(controller, SteppedController) else None


def _run_continuous(plant, compute, controller, config, q0, v0, t_grid, Q, V, TAU, diags,
                    method, rtol, atol, max_step, diverged, budget, max_velocity) -> int:  # fmt: skip
    """Integrate in chunks of about 1 s, each one SciPy solver stepped here (as ``solve_ivp`` with ``t_eval``
    does), so that every step meets the budget, the stall check, the progress bar and the divergence check
    (a state gone NaN or too fast stops the run at that step, not at the end of its chunk: a stiff
    blow-up otherwise kept the solver taking ever smaller steps for the rest of the second)."""
    nv = plant.nv
    acc = plant.acceleration
    solver_class = _solver_class(method)

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        q, v = config(y[:nv]), y[nv:]
        tau = compute(t, q, v)
        out = np.empty_like(y)
        out[:nv] = v
        out[nv:] = acc(t, q, v, tau)
        return out

    y = np.concatenate((np.zeros(nv), v0))
    log = diags.start(controller, plant, len(t_grid), every_sample_controlled=True)
    step = _compiled_step(controller, compute, log) if plant.nq == nv else None
    store: Callable[[np.ndarray, np.ndarray, int], None] = (
        partial(_store_continuous, compute, controller, config, nv, Q, V, TAU, diags, diverged, log)
        if step is None
        else _CompiledSamples(step, q0, Q, V, TAU, diags, max_velocity)
    )
    chunk = max(1, int(round(1.0 / (t_grid[1] - t_grid[0])))) if len(t_grid) > 1 else 1  # ~1 s per solve

    def keep(ts: list[np.ndarray], ys: list[np.ndarray], k0: int) -> None:
        """Store the samples a chunk has so far before the run stops (``store`` raises at the first bad one)."""
        if ts:
            store(np.concatenate(ts), np.hstack(ys), k0)

    k, last = 0, len(t_grid) - 1
    while k < last:
        k1 = min(k + chunk, last)
        t_eval = t_grid[k : k1 + 1]
        solver = solver_class(rhs, t_grid[k], y, t_grid[k1], rtol=rtol, atol=atol, max_step=max_step)
        ts: list[np.ndarray] = []
        ys: list[np.ndarray] = []
        i = 0
        while solver.status == "running":
            message = solver.step()
            if solver.status == "failed":
                keep(ts, ys, k)
                raise _Diverged(f"integrator failed: {message}", len(diags))
            i_new = int(np.searchsorted(t_eval, solver.t, side="right"))
            if i_new > i:
                ts.append(t_eval[i:i_new])
                ys.append(solver.dense_output()(t_eval[i:i_new]))
                i = i_new
            if diverged(config(solver.y[:nv]), solver.y[nv:]):
                keep(ts, ys, k)  # a bad sample up to here raises first, with its time
                raise _Diverged.bad_state(float(solver.t), len(diags))
            try:
                budget.step(solver.t, len(diags))
            except _Diverged as exc:  # keep what this chunk computed
                keep(ts, ys, k)
                raise _Diverged(str(exc), len(diags), stalled=exc.stalled) from None
        t_out, y_out = np.concatenate(ts), np.hstack(ys)
        store(t_out[:-1], y_out[:, :-1], k)
        y, k = y_out[:, -1], k1
        budget.tick(float(t_grid[k]), len(diags))
    store(t_grid[last:], y[:, None], last)
    return last + 1


def _solver_class(method: str) -> Any:
    """SciPy's integrator class named ``method`` (the names ``solve_ivp`` takes); ``"Radau"`` is
    :class:`robust_ts.simulation.radau.Radau` (SciPy's, bit-identical, with direct LAPACK calls)."""
    import scipy.integrate as si

    names = ("RK23", "RK45", "DOP853", "Radau", "BDF", "LSODA")
    if method not in names:
        raise InvalidArgument(f"`method` must be one of {list(names)}, got {method!r}")
    if method == "Radau":
        from robust_ts.simulation.radau import Radau

        return Radau
    return getattr(si, method)


def _store_continuous(compute, controller, config, nv, Q, V, TAU, diags, diverged, log, ts, ys, k0) -> None:
    for i in range(len(ts)):
        q, v = config(ys[:nv, i]), ys[nv:, i]
        if diverged(q, v):
            raise _Diverged.bad_state(ts[i], len(diags))
        tau = compute(float(ts[i]), q, v)
        Q[k0 + i], V[k0 + i], TAU[k0 + i] = q, v, tau
        if log is not None:
            log.append(float(ts[i]))
            diags.append(len(log) - 1)
        else:
            diags.append(_record(controller))


class SampledLoop:
    r"""The sampled-data closed loop, one control period at a time.

    ``tick()`` computes τ at the current state, holds it (zero-order hold), and
    integrates the plant over one control period with ``n_sub`` RK4 substeps of
    ``h = dt / n_sub``: with τ constant over the substep, RK4 on the position state
    ``δ`` (``q = q₀ ⊕ δ``) and ``v``,

    .. math::  \dot δ = v, \qquad \dot v = \ddot q(t, q₀ ⊕ δ, v, τ),

    ``k₁ = f(t, y)``, ``k₂ = f(t + h/2, y + h/2 k₁)``, ``k₃ = f(t + h/2, y + h/2 k₂)``,
    ``k₄ = f(t + h, y + h k₃)``, ``y ← y + h/6 (k₁ + 2k₂ + 2k₃ + k₄)``.

    A :class:`~robust_ts.contracts.SteppingPlant` does the substep itself (its
    ``substepper``; the Pinocchio plant's is compiled, a tick then costs one controller
    call and four ``aba`` calls per substep); any other plant, or one whose
    ``substepper`` returns ``None``, is integrated here through ``plant.acceleration``.

    Args:
        plant: The true robot (:class:`~robust_ts.contracts.Plant`).
        controller: ``controller(t, q, v) -> tau`` (its ``compute`` is used if present).
        q0, v0: Initial state.
        control_period: ``dt`` in [s].
        n_sub: RK4 substeps per control period.

    Attributes:
        delta: The position state: the configuration itself when nq = nv or the plant steps
            itself, else ``δ`` with ``q = q₀ ⊕ δ`` (a view, updated in place).
        v, tau: Velocity and held torque (views, updated in place).
        t: The time of the state in [s].
    """

    def __init__(self, plant: Plant, controller: Controller, q0: np.ndarray, v0: np.ndarray,
                 control_period: float, n_sub: int = 1) -> None:  # fmt: skip
        self.plant = plant
        self.compute = controller.compute if isinstance(controller, SteppedController) else controller
        model = plant.robot.model
        self._model = model
        self.euclidean = plant.nq == plant.nv
        self.q0 = np.array(q0, dtype=float)
        self.n_sub = int(n_sub)
        self.h = control_period / self.n_sub
        self.dt = control_period
        nv = plant.nv
        self.t = 0.0
        stepper = plant.substepper(self.q0, v0, self.h) if isinstance(plant, SteppingPlant) else None
        self.stepper = stepper
        if stepper is not None:  # the plant's own substep: its state is the loop's
            self.delta, self.v, self.tau = stepper.q, stepper.v, stepper.tau
            self._hold, self._step, self._advance = stepper.hold, stepper.step, stepper.advance
        else:
            self.delta, self.v, self.tau = np.zeros(nv), np.zeros(nv), np.zeros(nv)
            if self.euclidean:
                self.delta[:] = self.q0
            self.v[:] = v0
            self._d = [np.zeros(nv) for _ in range(3)]
            self._w = [np.zeros(nv) for _ in range(3)]
        self._q_is_state = self.euclidean or stepper is not None

    @property
    def q(self) -> np.ndarray:
        """The configuration ``q₀ ⊕ δ`` (a view of the state when nq = nv: copy to keep it)."""
        return self.delta if self._q_is_state else pin.integrate(self._model, self.q0, self.delta)

    def config(self, delta: np.ndarray) -> np.ndarray:
        """Configuration of a position state (identity when nq = nv)."""
        return delta if self._q_is_state else pin.integrate(self._model, self.q0, delta)

    def control(self) -> np.ndarray:
        """τ at the current state, held until the next call."""
        if self.stepper is not None:  # the plant holds τ (and may prepare its first stage)
            self._hold(self.t, self.compute(self.t, self.delta, self.v))
        else:
            self.tau[:] = self.compute(self.t, self.q, self.v)
        return self.tau

    def plant_step(self) -> None:
        """One RK4 substep of ``(δ̇, v̇) = (v, q̈)`` with τ held."""
        if self.stepper is None:
            return self._plant_step_generic()
        t = self.t
        self._step(t)
        self.t = t + self.h

    def _plant_step_generic(self) -> None:
        """:meth:`plant_step` through ``plant.acceleration`` (any plant, any configuration space)."""
        h, t, tau, acc = self.h, self.t, self.tau, self.plant.acceleration
        delta, v = self.delta, self.v
        d2, d3, d4 = self._d
        v2, v3, v4 = self._w
        a1 = acc(t, self.config(delta), v, tau)
        axpy(delta, 0.5 * h, v, d2)
        axpy(v, 0.5 * h, a1, v2)
        a2 = acc(t + 0.5 * h, self.config(d2), v2, tau)
        axpy(delta, 0.5 * h, v2, d3)
        axpy(v, 0.5 * h, a2, v3)
        a3 = acc(t + 0.5 * h, self.config(d3), v3, tau)
        axpy(delta, h, v3, d4)
        axpy(v, h, a3, v4)
        a4 = acc(t + h, self.config(d4), v4, tau)
        rk4_combine(delta, v, v2, v3, v4, h, delta)
        rk4_combine(v, a1, a2, a3, a4, h, v)
        self.t = t + h

    def tick(self) -> None:
        """One control period: a controller call, then ``n_sub`` plant substeps."""
        if self.stepper is not None:  # control() and plant_step() without their own calls (hot loop)
            t, h, step = self.t, self.h, self._step
            if self.n_sub == 1:
                self._advance(t, self.compute(t, self.delta, self.v))
                self.t = t + h
                return
            self._hold(t, self.compute(t, self.delta, self.v))
            for _ in range(self.n_sub):
                step(t)
                t = t + h
            self.t = t
            return
        self.control()
        if self.n_sub == 1:
            self.plant_step()
            return
        for _ in range(self.n_sub):
            self.plant_step()


def _run_sampled(plant, compute, controller, config, nv, v0, dt, t_grid, sample_period, substep,
                 Q, V, TAU, diags, diverged, record=True, budget=None, max_velocity=np.inf) -> int:  # fmt: skip
    h = min(dt, sample_period, substep)
    per_control = dt / h
    per_sample = sample_period / h
    if abs(per_control - round(per_control)) > 1e-6 or abs(per_sample - round(per_sample)) > 1e-6:
        raise InvalidArgument(
            f"control_period={dt} and sample_period={sample_period} must be integer multiples of one step "
            f"(substep {h}); e.g. make one a multiple of the other"
        )
    per_control, per_sample = int(round(per_control)), int(round(per_sample))
    loop = SampledLoop(plant, compute, config(np.zeros(nv)), v0, dt, per_control)
    monitor = ChatteringMonitor(dt)
    n_steps = (len(t_grid) - 1) * per_sample
    log = diags.start(controller, plant, n_steps // per_control + 1, per_sample % per_control == 0) if record else None
    if loop.stepper is not None and log is not None and per_sample % per_control == 0:
        try:
            return _run_stepped(loop, compute, controller, max_velocity, n_steps // per_control,
                                per_sample // per_control, Q, V, TAU, diags, log, budget)  # fmt: skip
        finally:
            if len(log):
                monitor.check_columns(log.column("t"), log.column("A_upper"), log.column("gain"))
    diag = None
    k = 0
    every = max(1, int(0.01 / h))  # budget and progress every 10 ms of simulated time
    try:
        for step in range(n_steps + 1):
            if budget is not None and step % every == 0:
                budget.tick(loop.t, k)
            if step % per_control == 0 or step % per_sample == 0:
                q, v = loop.q, loop.v
                if diverged(q, v):
                    raise _Diverged.bad_state(loop.t, k)
                if step % per_control == 0:
                    loop.t = step * h  # no drift of the clock over long runs
                    loop.control()
                    if log is not None:
                        log.append(loop.t)
                    elif record:
                        diag = _record(controller)
                        monitor.check(diag)
                if step % per_sample == 0:
                    Q[k], V[k], TAU[k] = q, v, loop.tau
                    diags.append(len(log) - 1 if log is not None else diag)
                    k += 1
            if step == n_steps:
                break
            loop.plant_step()
    finally:
        if log is not None and len(log):
            monitor.check_columns(log.column("t"), log.column("A_upper"), log.column("gain"))
    return k


#: Samples between two divergence checks of :func:`_run_stepped` (one compiled call over the block).
CHECK_EVERY = 50
#: Samples per call of the compiled loop (:func:`_compiled_periods`; it stops at a bad state itself). Each call
#: costs about 0.1 ms of argument handling (numba looks its two function arguments up).
COMPILED_BLOCK = 1000


def _run_stepped(loop: SampledLoop, compute: Controller, controller: Controller, max_velocity: float,
                 n_control: int, every: int, Q: np.ndarray, V: np.ndarray, TAU: np.ndarray, diags: _LoggedSamples,
                 log: Any, budget: _Budget | None) -> int:  # fmt: skip
    """:func:`_run_sampled`'s loop when the plant steps itself, the controller logs and every sample is a
    control instant (``every`` control periods apart): the same steps and clock, without its per-substep
    bookkeeping (the 1 kHz hot loop). With one substep per period, a controller whose whole step is compiled
    and a plant whose substep is (:func:`_compiled_loop`), the periods run in compiled blocks
    (:func:`_compiled_periods`), to the bit as here.

    The state is checked for divergence over blocks of :data:`CHECK_EVERY` recorded samples (and when the
    controller raises): the run stops at the first bad sample, as a check at every sample would, only
    up to that many periods later. The wall-clock budget and the progress bar are updated there too.
    """
    stepper = loop.stepper
    assert stepper is not None
    hold, step, append, sample = stepper.hold, stepper.step, log.append, diags.append
    q, v, tau = loop.delta, loop.v, loop.tau
    h, per_control = loop.h, loop.n_sub

    def check(start: int, stop: int, t: float | None = None) -> None:
        """Samples ``start … stop − 1`` checked for divergence; then the budget ticks at ``t`` (if given)."""
        bad = first_bad_sample(Q, V, start, stop, max_velocity)
        if bad >= 0:
            raise _Diverged.bad_state(bad * every * per_control * h, bad)
        if budget is not None and t is not None:
            budget.tick(t, stop)

    def diverged_first(t: float, start: int, k: int) -> None:
        """Before an exception of the controller or the plant goes up: a divergence it may come from."""
        check(start, k)
        if bad_state(q, v, max_velocity):
            raise _Diverged.bad_state(t, k) from None

    fast = _compiled_loop(controller, compute, stepper, log) if per_control == 1 else None
    c0 = k = 0
    if fast is not None:
        c0, k = _compiled_periods(fast, q, v, n_control, every, h, max_velocity, Q, V, TAU, diags, check,
                                  diverged_first)  # fmt: skip
    checked = k
    advance = stepper.advance if per_control == 1 else None  # hold and the one substep in one call
    for c in range(c0, n_control + 1):
        t = c * per_control * h  # the clock of _run_sampled: no drift over long runs
        try:
            u = compute(t, q, v)
            if advance is None or c == n_control:
                hold(t, u)
        except Exception:
            diverged_first(t, checked, k)
            raise
        append(t)
        if c % every == 0:
            Q[k], V[k], TAU[k] = q, v, tau if advance is None else u  # (q, v) at t, the τ held from t
            sample(c)
            k += 1
            if k - checked == CHECK_EVERY:
                check(checked, k, t)
                checked = k
        if c == n_control:
            break
        if advance is not None:
            try:
                advance(t, u)
            except Exception:  # e.g. a τ of the wrong shape, as hold() raises it above
                diverged_first(t, checked, k)
                raise
            continue
        for _ in range(per_control):
            step(t)
            t = t + h
    check(checked, k)
    return k


def _compiled_loop(
    controller: Controller, compute: Controller, stepper: Any, log: Any
) -> tuple[CompiledStep, np.ndarray] | None:
    """The controller's compiled step and the plant's compiled substep, when the loop may run both compiled: the
    controller's own ``compute`` is what the loop calls (no clipping) and both are compiled whole."""
    plant = stepper.advance_block() if isinstance(stepper, CompiledSubstepper) else None
    if plant is None:
        return None
    step = _compiled_step(controller, compute, log)
    return None if step is None else (step, plant)


def _compiled_step(controller: Controller, compute: Controller, log: Any) -> CompiledStep | None:
    """The controller's compiled step logging into ``log``, when the loop calls the controller's own ``compute``
    (no clipping) and the controller is compiled whole."""
    if log is None or not isinstance(controller, CompiledLoopController) or compute is not controller.compute:
        return None
    return controller.compiled_step(log)


class _CompiledSamples:
    """:func:`_store_continuous` in compiled blocks (:func:`~robust_ts.kernels.closed_loop.record_samples`): the
    control step at each sampled state, its log row and the sample, with no Python between two samples; it hands
    back to the controller where its status needs it (a first near-singular step, a non-finite τ) and raises at a
    bad state, as the Python loop does."""

    def __init__(self, step: CompiledStep, q0: np.ndarray, Q: np.ndarray, V: np.ndarray, TAU: np.ndarray,
                 diags: _LoggedSamples, max_velocity: float) -> None:  # fmt: skip
        self.step, self.q0, self.Q, self.V, self.TAU = step, q0, Q, V, TAU
        self.diags, self.max_velocity = diags, float(max_velocity)
        self.run = record_samples()
        self.q, self.progress = np.zeros(q0.shape[0]), PROGRESS_LAYOUT.allocate(0)
        self.stop_on = -1  # every status bit, until the controller says which it still needs

    def __call__(self, ts: np.ndarray, ys: np.ndarray, k0: int) -> None:
        step, progress = self.step, self.progress
        i = 0
        while i < len(ts):
            try:
                status = self.run(k0 + i, ts[i:], ys[:, i:], self.q0, self.stop_on, step.entry, step.block,
                                  step.ints, step.row, step.rows, step.times, self.Q, self.V, self.TAU, self.q,
                                  self.max_velocity, progress)  # fmt: skip
            except Exception:  # the samples so far stay recorded, as the Python loop's
                self._recorded(k0 + i, ts, k0, 0)
                raise
            k = self._recorded(k0 + i, ts, k0, max(status, 0))
            if status == BAD_STATE:
                raise _Diverged.bad_state(float(ts[k - k0]), k)
            i = k - k0

    def _recorded(self, start: int, ts: np.ndarray, k0: int, status: int) -> int:
        """Book the samples ``start …`` the last call recorded; returns how many the run has."""
        k = int(self.progress[PROGRESS_SAMPLES])
        self.diags.items.extend(range(start, k))
        if k > start:
            self.stop_on = self.step.report(k, float(ts[k - k0 - 1]), status)
        return k


def _compiled_periods(fast: tuple[CompiledStep, np.ndarray], q: np.ndarray, v: np.ndarray, n_control: int, every: int,
                      h: float, max_velocity: float, Q: np.ndarray, V: np.ndarray, TAU: np.ndarray,
                      diags: _LoggedSamples,
                      check: Callable[[int, int, float | None], None],
                      diverged_first: Callable[[float, int, int], None]) -> tuple[int, int]:  # fmt: skip
    """Periods ``0 … n_control − 1`` of :func:`_run_stepped` in compiled blocks of :data:`COMPILED_BLOCK` samples
    (:func:`~robust_ts.kernels.closed_loop.control_periods`), each checked for divergence when it returns. A block
    ends early at a bad state or where a step's status needs the controller (a first near-singular step, a
    non-finite state or τ). Returns the next period and the samples written (all checked)."""
    step, plant = fast
    run = control_periods()
    progress = PROGRESS_LAYOUT.allocate(0)
    c = k = checked = 0
    stop_on = -1  # every status bit, until the controller says which it still needs
    while c < n_control:
        first = -(-c // every) * every  # the next sampled period
        stop = min(n_control, first + (COMPILED_BLOCK - 1) * every + 1)
        progress[PROGRESS_PERIOD], progress[PROGRESS_SAMPLES], progress[PROGRESS_LOGGED] = c, k, c
        try:
            status = run(c, stop, h, every, stop_on, step.entry, step.block, step.ints, step.row, rk4_advance_at, plant,
                         q, v, step.rows, step.times, Q, V, TAU, progress, max_velocity)  # fmt: skip
        except Exception:
            at, done = int(progress[PROGRESS_PERIOD]), int(progress[PROGRESS_SAMPLES])
            diags.items.extend(range(first, first + (done - k) * every, every))
            step.report(int(progress[PROGRESS_LOGGED]), max(at - 1, 0) * h, 0)
            diverged_first(at * h, checked, done)
            raise
        c_next, k_next = int(progress[PROGRESS_PERIOD]), int(progress[PROGRESS_SAMPLES])
        diags.items.extend(range(first, first + (k_next - k) * every, every))
        stop_on = step.report(c_next, (c_next - 1) * h, status)
        c, k = c_next, k_next
        check(checked, k, (c - 1) * h)
        checked = k
    return c, k


class _LoggedSamples:
    """The samples' diagnostics as rows of a controller's :class:`~robust_ts.control.compiled.DiagnosticsLog`.

    Without a log (a controller that has none) it is a plain list of diagnostics objects.
    """

    def __init__(self) -> None:
        self.log: Any = None
        self.items: list = []
        self.task_coordinates = False

    def start(self, controller: Any, plant: Plant, capacity: int, every_sample_controlled: bool) -> Any:
        """The controller's new log of ``capacity`` steps, or ``None`` if it keeps none.

        The log's task coordinates serve the result when every sample is a control instant and the
        controller's model has the plant's kinematics (else they are recomputed on the plant).
        """
        if not isinstance(controller, LoggingController) or not isinstance(controller, TaskSpaceController):
            return None
        same = plant.robot.same_kinematics(controller.model, controller.frame)
        self.log, self.task_coordinates = controller.new_log(capacity), same and every_sample_controlled
        return self.log

    def append(self, item: object) -> None:
        self.items.append(item)

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, index: slice) -> Any:
        if self.log is None:
            return self.items[index]
        rows = self.log.take(np.asarray(self.items[index], dtype=np.int64))
        rows.has_task_coordinates = rows.has_task_coordinates and self.task_coordinates
        return rows
