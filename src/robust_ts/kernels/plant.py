"""Small compiled helpers of the simulation hot loop (numba, cached on disk)."""

from __future__ import annotations

import numpy as np
from numba import carray, njit

from robust_ts.kernels.aba import articulated_body_acceleration
from robust_ts.kernels.abi import (
    N_BODY_COLUMNS,
    N_BODY_INTS,
    N_BODY_WORK,
    N_RK4_INTS,
    N_RK4_ROWS,
    RK4Constant,
    RK4Int,
    RK4Row,
)
from robust_ts.kernels.pointers import as_int_pointer, as_pointer


@njit(cache=True)
def axpy(x: np.ndarray, a: float, y: np.ndarray, out: np.ndarray) -> np.ndarray:  # pragma: no cover
    """``out = x + a y``."""
    for i in range(x.shape[0]):
        out[i] = x[i] + a * y[i]
    return out


@njit(cache=True)
def rk4_combine(
    x: np.ndarray, k1: np.ndarray, k2: np.ndarray, k3: np.ndarray, k4: np.ndarray, h: float, out: np.ndarray
) -> np.ndarray:  # pragma: no cover
    """``out = x + h/6 (k1 + 2 k2 + 2 k3 + k4)``."""
    c = h / 6.0
    for i in range(x.shape[0]):
        out[i] = x[i] + c * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return out


@njit(cache=True)
def friction_input(
    tau: np.ndarray,
    v: np.ndarray,
    viscous: np.ndarray,
    coulomb: np.ndarray,
    width: float,
    td: np.ndarray,
    out: np.ndarray,
) -> np.ndarray:  # pragma: no cover
    """``out = τ − (F_d q̇ + f_s tanh(q̇/w) + T_d)``: the torque the rigid body feels."""
    for i in range(v.shape[0]):
        out[i] = tau[i] - (viscous[i] * v[i] + coulomb[i] * np.tanh(v[i] / width) + td[i])
    return out


@njit(cache=True)
def bad_state(q: np.ndarray, v: np.ndarray, max_velocity: float) -> bool:  # pragma: no cover
    """True if ``q`` or ``v`` holds NaN/inf or ``|v_i| ≥ max_velocity``."""
    for i in range(q.shape[0]):
        if not np.isfinite(q[i]):
            return True
    for i in range(v.shape[0]):
        if not np.isfinite(v[i]) or abs(v[i]) >= max_velocity:
            return True
    return False


@njit(cache=True)
def first_bad_sample(
    Q: np.ndarray, V: np.ndarray, start: int, stop: int, max_velocity: float
) -> int:  # pragma: no cover - compiled
    """The first row ``k`` in ``[start, stop)`` where :func:`bad_state` ``(Q[k], V[k])`` holds, else −1."""
    for k in range(start, stop):
        if bad_state(Q[k], V[k], max_velocity):
            return k
    return -1


@njit(cache=True, inline="always")
def rk4_stage(k: int, X: np.ndarray, sizes: np.ndarray) -> None:  # pragma: no cover
    r"""Finish RK4 stage ``k`` with its acceleration ``a`` (the plant's ``data.ddq``) and prepare stage ``k + 1``.

    Stages ``k = 0..3`` of ``(δ̇, v̇) = (v, q̈)`` with the stage states
    ``(δ, v)``, ``(δ + h/2 v₁, v + h/2 a₁)``, ``(δ + h/2 v₂, v + h/2 a₂)``,
    ``(δ + h v₃, v + h a₃)``; after the last, ``δ += h/6 (v₁ + 2v₂ + 2v₃ + v₄)``
    and ``v += h/6 (a₁ + 2a₂ + 2a₃ + a₄)``. ``k = −1`` only prepares stage 0 (call it
    first, after τ and the disturbance rows are set). Each prepared stage gets its net
    torque ``τ − (F_d v + f_s tanh(v/w) + T_d)``, with ``T_d`` at the stage time from the
    rows ``td_start/mid/end`` or, if ``sinusoid``, ``c + a sin(ω t + ψ)`` from the rows
    ``td_offset, …`` (:class:`~robust_ts.plants.SinusoidalDisturbance`).
    ``X`` holds the rows of :class:`~robust_ts.kernels.abi.RK4Row` (``X.shape[1] ≥ max(n, N_RK4_CONSTANTS)``), the
    last one the constants :class:`~robust_ts.kernels.abi.RK4Constant`; ``sizes`` the ints
    :class:`~robust_ts.kernels.abi.RK4Int`. The hot loop calls it as :func:`rk4_stage_at`.

    With :attr:`~robust_ts.kernels.abi.RK4Int.CONFIG` set (continuous joints, nq ≠ nv), ``δ`` holds the joint
    angles: stage 0 first takes them from the configuration where the caller wrote it
    (:func:`_angles_from_configuration`) and the last stage writes the configuration back
    (:func:`_configuration_from_angles`). A continuous joint's rotation is a function of its angle alone, so
    RK4 on the angle is RK4 on the joint's circle, as ``q₀ ⊕ δ`` would integrate it.
    """
    R, C = RK4Row, RK4Constant
    n = sizes[RK4Int.N]
    a = carray(as_pointer(sizes[RK4Int.DDQ_ADDRESS]), (n,))
    t, h, width = X[R.CONSTANTS, C.T], X[R.CONSTANTS, C.H], X[R.CONSTANTS, C.WIDTH]
    sinusoid = sizes[RK4Int.SINUSOID] != 0
    if k >= 0:
        wk = 1.0 if (k == 0 or k == 3) else 2.0
        step = 0.5 * h if k < 2 else h
        for i in range(n):
            X[R.SUM_V, i] = (0.0 if k == 0 else X[R.SUM_V, i]) + wk * X[R.V_STAGE, i]
            X[R.SUM_A, i] = (0.0 if k == 0 else X[R.SUM_A, i]) + wk * a[i]
            if k < 3:
                X[R.Q_STAGE, i] = X[R.DELTA, i] + step * X[R.V_STAGE, i]
                X[R.V_STAGE, i] = X[R.V, i] + step * a[i]
            else:
                X[R.DELTA, i] += h / 6.0 * X[R.SUM_V, i]
                X[R.V, i] += h / 6.0 * X[R.SUM_A, i]
        if k == 3:
            if sizes[RK4Int.CONFIG] != 0:
                _configuration_from_angles(X, sizes)
            return
    else:
        if sizes[RK4Int.CONFIG] != 0:
            _angles_from_configuration(X, sizes)
        for i in range(n):
            X[R.Q_STAGE, i] = X[R.DELTA, i]
            X[R.V_STAGE, i] = X[R.V, i]
    nxt = k + 1
    row = R.TD_START if nxt == 0 else (R.TD_END if nxt == 3 else R.TD_MID)
    ts = t + (0.0 if nxt == 0 else (h if nxt == 3 else 0.5 * h))
    for i in range(n):
        vi = X[R.V_STAGE, i]
        if sinusoid:
            td = X[R.TD_OFFSET, i] + X[R.TD_AMPLITUDE, i] * np.sin(X[R.TD_OMEGA, i] * ts + X[R.TD_PHASE, i])
        else:
            td = X[row, i]
        X[R.NET, i] = X[R.TAU, i] - (X[R.VISCOUS, i] * vi + X[R.COULOMB, i] * np.tanh(vi / width) + td)


@njit(cache=True, inline="always")
def _configuration(sizes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """The configuration block ``(2, nq)`` and the map ``(nv, 2)`` of :attr:`~robust_ts.kernels.abi.RK4Int.CONFIG`."""
    config = carray(as_pointer(sizes[RK4Int.CONFIG_ADDRESS]), (2, sizes[RK4Int.NQ]))
    return config, carray(as_int_pointer(sizes[RK4Int.CONFIG_MAP_ADDRESS]), (sizes[RK4Int.N], 2))


@njit(cache=True)
def _angles_from_configuration(X: np.ndarray, sizes: np.ndarray) -> None:  # pragma: no cover - compiled
    """``θ`` (row ``DELTA``) from the configuration: ``q[idx_q]`` for a 1-DoF joint, ``atan2(s, c)`` for a
    continuous one whose ``(c, s)`` differ from what the last substep wrote (the caller set it; else θ is
    kept, to the bit)."""
    config, qmap = _configuration(sizes)
    for i in range(sizes[RK4Int.N]):
        iq = qmap[i, 0]
        if qmap[i, 1] == 0:
            X[RK4Row.DELTA, i] = config[0, iq]
            continue
        c, s = config[0, iq], config[0, iq + 1]
        if c != config[1, iq] or s != config[1, iq + 1]:
            X[RK4Row.DELTA, i] = np.arctan2(s, c)
            config[1, iq], config[1, iq + 1] = c, s


@njit(cache=True)
def _configuration_from_angles(X: np.ndarray, sizes: np.ndarray) -> None:  # pragma: no cover - compiled
    """The configuration from ``θ`` (row ``DELTA``): ``q[idx_q] = θ``, or ``(cos θ, sin θ)`` for a continuous
    joint, whose θ is first brought back into ``[−π, π]`` (it would lose digits growing turn after turn)."""
    config, qmap = _configuration(sizes)
    for i in range(sizes[RK4Int.N]):
        iq, th = qmap[i, 0], X[RK4Row.DELTA, i]
        if qmap[i, 1] == 0:
            config[0, iq] = th
            continue
        if abs(th) > np.pi:
            th -= 2.0 * np.pi * np.round(th / (2.0 * np.pi))
            X[RK4Row.DELTA, i] = th
        c, s = np.cos(th), np.sin(th)
        config[0, iq], config[0, iq + 1] = c, s
        config[1, iq], config[1, iq + 1] = c, s


@njit(cache=True, inline="always")
def _blocks(address: int) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """The ``sizes`` array at ``address`` and the state block ``X`` it points to (no reference counts)."""
    sizes = carray(as_int_pointer(address), (N_RK4_INTS,))
    X = carray(as_pointer(sizes[RK4Int.X_ADDRESS]), (N_RK4_ROWS, sizes[RK4Int.X_COLUMNS]))
    return X, sizes


@njit(cache=True)
def rk4_stage_at(k: int, address: int) -> None:  # pragma: no cover - compiled
    """:func:`rk4_stage` ``(k, X, sizes)`` with ``sizes`` at ``address`` (two ints: the cheapest call from Python)."""
    X, sizes = _blocks(address)
    rk4_stage(k, X, sizes)


@njit(cache=True, inline="always")
def _hold(X: np.ndarray, sizes: np.ndarray, tau: np.ndarray, t: float) -> None:  # pragma: no cover - compiled
    """Hold ``tau`` (row ``TAU`` of ``X``) from time ``t`` and prepare RK4 stage 0 (:func:`rk4_stage` ``(−1, …)``)."""
    X[RK4Row.CONSTANTS, RK4Constant.T] = t
    for i in range(sizes[RK4Int.N]):
        X[RK4Row.TAU, i] = tau[i]
    rk4_stage(-1, X, sizes)


@njit(cache=True)
def rk4_begin_at(address: int, tau: np.ndarray, t: float) -> None:  # pragma: no cover - compiled
    """Hold ``tau`` from time ``t`` and prepare RK4 stage 0 (:func:`_hold`), with the blocks at ``address``."""
    X, sizes = _blocks(address)
    _hold(X, sizes, tau, t)


@njit(cache=True, inline="always")
def _compiled_substep(X: np.ndarray, sizes: np.ndarray) -> None:  # pragma: no cover - compiled
    """Stage 0 prepared: four :func:`~robust_ts.kernels.aba.articulated_body_acceleration` passes into row
    ``ACC`` (where ``RK4Int.DDQ_ADDRESS`` points), each finished by :func:`rk4_stage`."""
    n, bodies = sizes[RK4Int.N], sizes[RK4Int.BODIES]
    model = carray(as_pointer(sizes[RK4Int.BODY_ADDRESS]), (bodies, N_BODY_COLUMNS))
    ints = carray(as_int_pointer(sizes[RK4Int.BODY_INT_ADDRESS]), (bodies, N_BODY_INTS))
    W = carray(as_pointer(sizes[RK4Int.BODY_WORK_ADDRESS]), (bodies, N_BODY_WORK))
    g = RK4Constant.GRAVITY
    gravity = X[RK4Row.CONSTANTS, g : g + 3]
    q, v, net, acc = X[RK4Row.Q_STAGE, :n], X[RK4Row.V_STAGE, :n], X[RK4Row.NET, :n], X[RK4Row.ACC, :n]
    for k in range(4):
        articulated_body_acceleration(model, ints, gravity, q, v, net, W, acc)
        rk4_stage(k, X, sizes)


@njit(cache=True)
def rk4_substep_at(address: int) -> None:  # pragma: no cover - compiled
    """One whole RK4 substep with the compiled articulated-body pass, stage 0 prepared (:func:`rk4_begin_at`
    or ``rk4_stage_at(−1, …)``)."""
    X, sizes = _blocks(address)
    _compiled_substep(X, sizes)


@njit(cache=True)
def rk4_advance_at(address: int, tau: np.ndarray, t: float) -> None:  # pragma: no cover - compiled
    """:func:`rk4_begin_at` then :func:`rk4_substep_at`: hold ``tau`` from ``t`` and take one substep, in one call."""
    X, sizes = _blocks(address)
    _hold(X, sizes, tau, t)
    _compiled_substep(X, sizes)
