r"""Whether the law's torque already meets every limit: the limits layer's check, one compiled call per step.

:func:`check_step` tests ``τ_law`` against the torque box, the rate box around the last torque and the
joint-acceleration bounds (:mod:`~robust_ts.kernels.viability`), with ``q̈ = M_k⁻¹(τ_law − h_k)`` from the known
model's articulated-body pass (:func:`~robust_ts.kernels.aba.articulated_body_acceleration`; no ``M_k`` formed). A
feasible ``τ_law`` is the step's torque as it is; else :mod:`~robust_ts.kernels.limit_qp` takes over. It reads and
writes the limits block (:mod:`~robust_ts.kernels.limit_layout`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from robust_ts.kernels.aba import articulated_body_acceleration
from robust_ts.kernels.layout import field_matrix, field_vector
from robust_ts.kernels.limit_layout import (
    ACCELERATION_BITS,
    LimitBit,
    LimitField,
    LimitInt,
    LimitSize,
    float_table,
    int_table,
)
from robust_ts.kernels.viability import acceleration_bounds

_TORQUE, _RATE = int(LimitBit.TORQUE), int(LimitBit.RATE)

__all__ = ["check_step"]


@njit(cache=True)
def check_step(t: float, F: np.ndarray, I: np.ndarray, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> int:
    """Whether ``τ_law`` (``tau``) meets every limit at ``(q, v)``: 0 if it does (it is then the step's torque: the
    last torque becomes ``tau``, the active set is cleared), else the :class:`LimitBit` bits it breaks.

    ``q̈ = M_k⁻¹(τ_law − h_k)`` is the known model's articulated-body pass (with :attr:`LimitSize.COMPILED_ABA`;
    else the caller wrote it to ``DDQ``), every step: a light joint's velocity bound (``(q̇_max − q̇)/dt``, about
    2000 rad/s² for a Panda wrist at rest) is within what a torque inside its box can cause, so no cheaper test
    clears it. Leaves this step's torque box (``BOX_LO``, ``BOX_HI``), acceleration bounds and ``q̈`` of ``τ_law``
    in ``F`` for the QP terms. A ``t`` at or before the last step's starts afresh: no rate box (a new run). A
    ``τ_law`` that breaks a limit is copied to ``LAW``.
    """
    n = I[LimitSize.N]
    T, TI = float_table(I), int_table(I)
    t_prev = field_vector(F, T, LimitField.T_PREV)
    if t <= t_prev[0]:
        I[LimitSize.HAS_PREV] = 0
    t_prev[0] = t
    rate, prev = field_vector(F, T, LimitField.RATE), field_vector(F, T, LimitField.PREV)
    tlo, thi = field_vector(F, T, LimitField.TAU_LO), field_vector(F, T, LimitField.TAU_HI)
    blo, bhi = field_vector(F, T, LimitField.BOX_LO), field_vector(F, T, LimitField.BOX_HI)
    has_prev = I[LimitSize.HAS_PREV] != 0
    broken = 0
    for j in range(n):
        lo, hi = tlo[j], thi[j]
        if tau[j] < lo or tau[j] > hi:
            broken |= _TORQUE
        if has_prev:
            r_lo, r_hi = prev[j] - rate[j], prev[j] + rate[j]
            if tau[j] < r_lo or tau[j] > r_hi:
                broken |= _RATE
            lo, hi = max(lo, r_lo), min(hi, r_hi)
            if lo > hi:  # the last torque is outside the torque box (limits changed): the torque box wins
                lo, hi = tlo[j], thi[j]
        blo[j], bhi[j] = lo, hi
    ddq = field_vector(F, T, LimitField.DDQ)
    if I[LimitSize.COMPILED_ABA] != 0:
        bodies = field_matrix(F, T, LimitField.BODIES)
        W = field_matrix(F, T, LimitField.BODY_WORK)
        ints = field_matrix(I, TI, LimitInt.BODY_INTS)
        gravity = field_vector(F, T, LimitField.GRAVITY)
        articulated_body_acceleration(bodies, ints, gravity, q, v, tau, W, ddq)
    acceleration_bounds(F, I, q, v)
    alo, ahi = field_vector(F, T, LimitField.A_LO), field_vector(F, T, LimitField.A_HI)
    for j in range(n):
        if ddq[j] < alo[j] or ddq[j] > ahi[j]:
            broken |= ACCELERATION_BITS
            break
    if broken == 0:
        active = field_vector(I, TI, LimitInt.ACTIVE)
        for j in range(n):
            prev[j] = tau[j]
            active[j] = 0
        I[LimitSize.HAS_PREV] = 1
        I[LimitSize.SOLVED] = 0
    else:
        law = field_vector(F, T, LimitField.LAW)
        for j in range(n):
            law[j] = tau[j]
    return broken
