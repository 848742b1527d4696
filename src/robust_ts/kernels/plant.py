"""Small compiled helpers of the simulation hot loop (numba, cached on disk)."""

from __future__ import annotations

import numpy as np
from numba import carray, njit

from robust_ts.kernels.pointers import as_pointer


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


#: Rows of the state block of :class:`~robust_ts.plants.pinocchio.PinocchioSubstepper` used by :func:`rk4_stage`.
RK4_ROWS = ("delta", "v", "q_stage", "v_stage", "net", "tau", "sum_v", "sum_a", "viscous", "coulomb",
            "td_start", "td_mid", "td_end", "td_offset", "td_amplitude", "td_omega", "td_phase",
            "constants")  # fmt: skip


@njit(cache=True)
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
    ``X`` holds the rows of :data:`RK4_ROWS` (``X.shape[1] ≥ max(n, 4)``), the last one
    ``[t, h, w, sinusoid]`` with ``t`` the time at the substep's start; ``sizes = [n, address
    of data.ddq]`` (few arguments: each costs a call ~60 ns).
    """
    n = sizes[0]
    a = carray(as_pointer(sizes[1]), (n,))
    t, h, width, sinusoid = X[17, 0], X[17, 1], X[17, 2], X[17, 3] > 0.5
    if k >= 0:
        wk = 1.0 if (k == 0 or k == 3) else 2.0
        step = 0.5 * h if k < 2 else h
        for i in range(n):
            X[6, i] = (0.0 if k == 0 else X[6, i]) + wk * X[3, i]
            X[7, i] = (0.0 if k == 0 else X[7, i]) + wk * a[i]
            if k < 3:
                X[2, i] = X[0, i] + step * X[3, i]
                X[3, i] = X[1, i] + step * a[i]
            else:
                X[0, i] += h / 6.0 * X[6, i]
                X[1, i] += h / 6.0 * X[7, i]
        if k == 3:
            return
    else:
        for i in range(n):
            X[2, i] = X[0, i]
            X[3, i] = X[1, i]
    nxt = k + 1
    row = 10 if nxt == 0 else (12 if nxt == 3 else 11)
    ts = t + (0.0 if nxt == 0 else (h if nxt == 3 else 0.5 * h))
    for i in range(n):
        vi = X[3, i]
        td = X[13, i] + X[14, i] * np.sin(X[15, i] * ts + X[16, i]) if sinusoid else X[row, i]
        X[4, i] = X[5, i] - (X[8, i] * vi + X[9, i] * np.tanh(vi / width) + td)


@njit(cache=True)
def rk4_begin(X: np.ndarray, sizes: np.ndarray, tau: np.ndarray) -> None:  # pragma: no cover - compiled
    """Hold ``tau`` (row ``tau`` of ``X``) and prepare RK4 stage 0: :func:`rk4_stage` ``(−1, …)`` after the copy."""
    for i in range(sizes[0]):
        X[5, i] = tau[i]
    rk4_stage(-1, X, sizes)
