"""Small compiled helpers of the simulation hot loop (numba, cached on disk)."""

from __future__ import annotations

import numpy as np
from numba import njit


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
