r"""The joint-acceleration bounds of the limits layer: position and velocity at the next sample, and viability.

Per joint, the bounds on ``q̈`` that keep the joint inside its position limits and under its velocity limit at the
next sample, and able to stop before its position limit from there with the deceleration ``ā`` (Del Prete,
"Joint position and velocity bounds in discrete-time acceleration/torque control of robot manipulators", IEEE RA-L
3(1), 2018); the math is in :mod:`robust_ts.control.limits`. They read and write the limits block
(:mod:`~robust_ts.kernels.limit_layout`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from robust_ts.kernels.layout import field_vector
from robust_ts.kernels.limit_layout import LimitBit, LimitField, LimitSize, float_table

#: The bits as plain numbers (frozen into the kernels at compile time).
_POSITION, _VELOCITY, _VIABILITY = float(LimitBit.POSITION), float(LimitBit.VELOCITY), float(LimitBit.VIABILITY)

__all__ = ["acceleration_bounds", "viability_bounds"]


@njit(cache=True)
def viability_bounds(q: float, v: float, lo: float, hi: float, a_stop: float, dt: float) -> tuple[float, float]:
    r"""The bounds on ``q̈`` that leave the next state ``(q⁺, q̇⁺) = (q + dt q̇ + ½dt² q̈, q̇ + dt q̇)`` able to stop
    inside ``[lo, hi]`` with deceleration ``ā``: ``q̇⁺ ≤ sqrt(2ā(hi − q⁺))`` and ``−q̇⁺ ≤ sqrt(2ā(q⁺ − lo))``.

    Solved for ``q̈`` (the larger root of the quadratic):

    .. math::  \ddot q \le \frac{-(2\dot q + \bar a\,dt) + \sqrt{\bar a\,(\bar a\,dt^2 - 4\,dt\,\dot q
               + 8(q_{max} - q))}}{2\,dt}

    and its mirror image for ``lo``; where the root is not real (no acceleration stops the joint in time: a
    state already past viability) the bound is ``∓ā``, the hardest braking assumed. ``±inf`` without a limit.
    """
    upper, lower = np.inf, -np.inf
    if np.isfinite(hi):
        disc = a_stop * (a_stop * dt * dt - 4.0 * dt * v + 8.0 * (hi - q))
        upper = (-(2.0 * v + a_stop * dt) + np.sqrt(disc)) / (2.0 * dt) if disc >= 0.0 else -a_stop
    if np.isfinite(lo):
        disc = a_stop * (a_stop * dt * dt + 4.0 * dt * v + 8.0 * (q - lo))
        lower = (-(2.0 * v - a_stop * dt) - np.sqrt(disc)) / (2.0 * dt) if disc >= 0.0 else a_stop
    return lower, upper


@njit(cache=True)
def acceleration_bounds(F: np.ndarray, I: np.ndarray, q: np.ndarray, v: np.ndarray) -> None:  # pragma: no cover
    r"""``A_LO ≤ q̈ ≤ A_HI`` per joint, and which constraint gives each (``SOURCE_LO``, ``SOURCE_HI``), from the
    limits' constants (``Q_LO``, ``Q_HI``, ``V_MAX``, ``A_STOP``, ``DT``) of the block ``F`` (int block ``I``):

    - position at the next sample: ``q_lo ≤ q + dt q̇ + ½dt² q̈ ≤ q_hi``;
    - velocity at the next sample: ``|q̇ + dt q̈| ≤ q̇_max``;
    - viability (:func:`viability_bounds`).

    Where the bounds cross (a state the margins no longer cover) both are set to the one that keeps the joint
    inside its position limits (the position and viability bounds come before the velocity's).
    """
    n = I[LimitSize.N]
    T = float_table(I)
    dt = field_vector(F, T, LimitField.DT)[0]
    qlo, qhi = field_vector(F, T, LimitField.Q_LO), field_vector(F, T, LimitField.Q_HI)
    vmax, astop = field_vector(F, T, LimitField.V_MAX), field_vector(F, T, LimitField.A_STOP)
    alo, ahi = field_vector(F, T, LimitField.A_LO), field_vector(F, T, LimitField.A_HI)
    slo, shi = field_vector(F, T, LimitField.SOURCE_LO), field_vector(F, T, LimitField.SOURCE_HI)
    inv2 = 2.0 / (dt * dt)
    for j in range(n):
        lo, hi, vm = qlo[j], qhi[j], vmax[j]
        drift = q[j] + dt * v[j]
        p_lo, p_hi = (lo - drift) * inv2, (hi - drift) * inv2  # ±inf without a limit
        v_lo, v_hi = (-vm - v[j]) / dt, (vm - v[j]) / dt
        b_lo, b_hi = viability_bounds(q[j], v[j], lo, hi, astop[j], dt)
        low, s_low = p_lo, _POSITION
        if b_lo > low:
            low, s_low = b_lo, _VIABILITY
        high, s_high = p_hi, _POSITION
        if b_hi < high:
            high, s_high = b_hi, _VIABILITY
        position_low, position_high = low, high
        if v_lo > low:
            low, s_low = v_lo, _VELOCITY
        if v_hi < high:
            high, s_high = v_hi, _VELOCITY
        if low > high:  # the velocity bound conflicts with staying inside: staying inside wins
            low, high = max(position_low, min(low, position_high)), min(position_high, max(high, position_low))
            if low > high:
                low = high = 0.5 * (low + high)
        alo[j], ahi[j], slo[j], shi[j] = low, high, s_low, s_high
