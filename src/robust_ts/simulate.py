r"""Closed-loop simulation of a controller on a plant.

Two modes:

- **continuous time** (``control_period=None``): the controller is evaluated
  inside the ODE right-hand side ``ẏ = (q̇, q̈(t, q, q̇, τ(t, q, q̇)))`` and a
  stiff-capable SciPy integrator (Radau by default) follows it; this is the
  setting of the paper's proof.
- **sampled data** (``control_period=dt``): the torque is computed at
  ``t_k = k dt`` and held (zero-order hold) while the plant is integrated with
  fixed-step RK4 substeps: what a robot running at ``1/dt`` Hz sees.

The configuration is integrated in the tangent space, ``q = q₀ ⊕ δ`` with
``δ̇ = q̇``, exact for the 1-DoF joints of fixed-base arms (revolute,
prismatic and ``continuous`` joints, where nq ≠ nv).

After the run, every sample is analysed with the *true* plant (``A`` from the
true ``M``, ``ë`` from the true ``q̈``): ``ΔA = A(ṙ + Ke + αr) + u_r`` and
``V̇ = K eᵀė + rᵀṙ`` (paper Eq. 24, 29).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.integrate import solve_ivp

from robust_ts._validate import positive, vector
from robust_ts.errors import InvalidArgument, SimulationDiverged
from robust_ts.result import Result
from robust_ts.sampling import ChatteringMonitor
from robust_ts.uncertainty import Plant

Controller = Callable[[float, np.ndarray, np.ndarray], np.ndarray]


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
) -> Result:
    """Simulate ``controller`` on ``plant`` from ``(q0, v0)`` for ``duration`` seconds.

    Args:
        plant: The true robot (:class:`~robust_ts.uncertainty.Plant`).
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

    Returns:
        The :class:`~robust_ts.result.Result`.

    Raises:
        SimulationDiverged: with ``.result`` holding every sample up to the failure.
    """
    nq, nv = plant.nq, plant.nv
    q0 = vector(q0, nq, "q0")
    v0 = vector(v0, nv, "v0")
    duration = positive(duration, "duration")
    sample_period = positive(sample_period, "sample_period")
    model = plant.robot.model
    if any(j.nv != 1 for j in model.joints[1:]):
        raise InvalidArgument("simulate supports arms with 1-DoF joints only (no spherical/free-flyer joints)")
    compute = getattr(controller, "compute", None) or controller
    euclidean = nq == nv

    def config(delta: np.ndarray) -> np.ndarray:
        return q0 + delta if euclidean else pin.integrate(model, q0, delta)

    n_samples = int(np.floor(duration / sample_period + 1e-9)) + 1
    t_grid = np.arange(n_samples) * sample_period
    Q = np.full((n_samples, nq), np.nan)
    V = np.full((n_samples, nv), np.nan)
    TAU = np.full((n_samples, nv), np.nan)
    diags: list = []
    wall = time.perf_counter()
    message = ""
    k_done = 0

    def diverged(q: np.ndarray, v: np.ndarray) -> bool:
        return not (np.all(np.isfinite(q)) and np.all(np.isfinite(v)) and np.max(np.abs(v)) < max_velocity)

    try:
        if control_period is None:
            k_done = _run_continuous(
                plant,
                compute,
                controller,
                config,
                q0,
                v0,
                t_grid,
                Q,
                V,
                TAU,
                diags,
                method,
                rtol,
                atol,
                max_step,
                diverged,
            )
        else:
            dt = positive(control_period, "control_period")
            k_done = _run_sampled(
                plant,
                compute,
                controller,
                config,
                nv,
                v0,
                dt,
                t_grid,
                sample_period,
                substep,
                Q,
                V,
                TAU,
                diags,
                diverged,
            )
    except _Diverged as exc:
        k_done, message = exc.k, str(exc)
    except (np.linalg.LinAlgError, FloatingPointError) as exc:  # NaN reached a factorisation
        k_done, message = len(diags), f"{type(exc).__name__}: {exc}"

    n = min(k_done, len(diags))
    result = Result.from_samples(
        t=t_grid[:n],
        q=Q[:n],
        v=V[:n],
        tau=TAU[:n],
        diagnostics=diags[:n],
        plant=plant,
        controller=controller,
        analyse=analyse,
        meta={
            "mode": "continuous" if control_period is None else "sampled",
            "control_period": control_period,
            "sample_period": sample_period,
            "duration": duration,
            "method": method if control_period is None else "rk4-zoh",
            "wall_time": time.perf_counter() - wall,
            "status": "diverged" if message else "ok",
            "message": message,
        },
    )
    if message:
        raise SimulationDiverged(f"simulation diverged at t = {result.t[-1] if n else 0.0:.4f} s: {message}", result)
    return result


class _Diverged(Exception):
    def __init__(self, message: str, k: int) -> None:
        super().__init__(message)
        self.k = k


def _record(controller: Controller) -> object:
    return getattr(controller, "last", None)


def _run_continuous(plant, compute, controller, config, q0, v0, t_grid, Q, V, TAU, diags,
                    method, rtol, atol, max_step, diverged) -> int:  # fmt: skip
    nv = plant.nv
    acc = plant.acceleration

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        q, v = config(y[:nv]), y[nv:]
        tau = compute(t, q, v)
        out = np.empty_like(y)
        out[:nv] = v
        out[nv:] = acc(t, q, v, tau)
        return out

    y = np.concatenate((np.zeros(nv), v0))
    store = partial(_store_continuous, compute, controller, config, nv, Q, V, TAU, diags, diverged)
    chunk = max(1, int(round(1.0 / (t_grid[1] - t_grid[0])))) if len(t_grid) > 1 else 1  # ~1 s per solve
    k, last = 0, len(t_grid) - 1
    while k < last:
        k1 = min(k + chunk, last)
        sol = solve_ivp(rhs, (t_grid[k], t_grid[k1]), y, method=method, t_eval=t_grid[k : k1 + 1],
                        rtol=rtol, atol=atol, max_step=max_step)  # fmt: skip
        n_ok = sol.y.shape[1]
        if sol.status != 0 or n_ok != k1 - k + 1:
            store(sol.t, sol.y, k)
            raise _Diverged(f"integrator failed: {sol.message}", len(diags))
        store(sol.t[:-1], sol.y[:, :-1], k)
        y, k = sol.y[:, -1], k1
    store(t_grid[last:], y[:, None], last)
    return last + 1


def _store_continuous(compute, controller, config, nv, Q, V, TAU, diags, diverged, ts, ys, k0) -> None:
    for i in range(len(ts)):
        q, v = config(ys[:nv, i]), ys[nv:, i]
        if diverged(q, v):
            raise _Diverged(f"state is NaN or |v| too large at t = {ts[i]:.4f} s", len(diags))
        tau = compute(float(ts[i]), q, v)
        Q[k0 + i], V[k0 + i], TAU[k0 + i] = q, v, tau
        diags.append(_record(controller))


def _run_sampled(plant, compute, controller, config, nv, v0, dt, t_grid, sample_period, substep,
                 Q, V, TAU, diags, diverged) -> int:  # fmt: skip
    h = min(dt, sample_period, substep)
    per_control = dt / h
    per_sample = sample_period / h
    if abs(per_control - round(per_control)) > 1e-6 or abs(per_sample - round(per_sample)) > 1e-6:
        raise InvalidArgument(
            f"control_period={dt} and sample_period={sample_period} must be integer multiples of one step "
            f"(substep {h}); e.g. make one a multiple of the other"
        )
    per_control, per_sample = int(round(per_control)), int(round(per_sample))
    acc = plant.acceleration
    monitor = ChatteringMonitor(dt)
    delta = np.zeros(nv)
    v = v0.copy()
    n_steps = (len(t_grid) - 1) * per_sample
    tau = np.zeros(nv)
    diag = None
    k = 0
    for step in range(n_steps + 1):
        t = step * h
        q = config(delta)
        if step % per_control == 0:
            if diverged(q, v):
                raise _Diverged(f"state is NaN or |v| too large at t = {t:.4f} s", k)
            tau = compute(t, q, v)
            diag = _record(controller)
            monitor.check(diag)
        if step % per_sample == 0:
            if diverged(q, v):
                raise _Diverged(f"state is NaN or |v| too large at t = {t:.4f} s", k)
            Q[k], V[k], TAU[k] = q, v, tau
            diags.append(diag)
            k += 1
        if step == n_steps:
            break
        # RK4 on (δ, v) with τ held.
        a1 = acc(t, q, v, tau)
        d2, v2 = delta + 0.5 * h * v, v + 0.5 * h * a1
        a2 = acc(t + 0.5 * h, config(d2), v2, tau)
        d3, v3 = delta + 0.5 * h * v2, v + 0.5 * h * a2
        a3 = acc(t + 0.5 * h, config(d3), v3, tau)
        d4, v4 = delta + h * v3, v + h * a3
        a4 = acc(t + h, config(d4), v4, tau)
        delta = delta + (h / 6.0) * (v + 2.0 * v2 + 2.0 * v3 + v4)
        v = v + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return k
