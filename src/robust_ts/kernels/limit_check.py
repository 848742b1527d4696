r"""Whether the law's torque already meets every limit: the limits layer's check, one compiled call per step.

:func:`check_step` tests ``τ_law`` against the torque box, the rate box around the last torque and the
joint-acceleration bounds (:mod:`~robust_ts.kernels.viability`), with ``q̈ = M_k⁻¹(τ_law − h_k)`` from the known
model's articulated-body pass (:func:`~robust_ts.kernels.aba.articulated_body_acceleration`; no ``M_k`` formed). A
feasible ``τ_law`` is the step's torque as it is; else :mod:`~robust_ts.kernels.limit_qp` takes over. Where the law
is a compiled step (:attr:`~robust_ts.kernels.limit_layout.LimitSize.STEP_DYNAMICS`) its block already holds
``M_k`` and ``h_k`` at the state: the check factors ``M_k = L Lᵀ`` (kept for the QP) and solves for ``q̈`` instead.
It reads and writes the limits block (:mod:`~robust_ts.kernels.limit_layout`) and reads the step's
(:mod:`~robust_ts.kernels.step_layout`).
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
from robust_ts.kernels.step_layout import StepField
from robust_ts.kernels.step_layout import float_table as step_float_table
from robust_ts.kernels.viability import acceleration_bounds

_TORQUE, _RATE = int(LimitBit.TORQUE), int(LimitBit.RATE)

__all__ = ["check_step", "factor"]


@njit(cache=True)
def factor(M: np.ndarray, L: np.ndarray) -> bool:  # pragma: no cover - compiled
    """``L ← `` the lower Cholesky factor of ``M`` (its upper triangle read, as ``pin.crba`` leaves it; ``L``'s upper
    triangle zeroed); ``False`` if ``M`` is not positive definite."""
    n = M.shape[0]
    for j in range(n):
        acc = M[j, j]
        for k in range(j):
            acc -= L[j, k] * L[j, k]
        if not acc > 0.0:
            return False
        L[j, j] = np.sqrt(acc)
        for i in range(j + 1, n):
            acc = M[j, i]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc / L[j, j]
        for i in range(j):
            L[i, j] = 0.0
    return True


@njit(cache=True)
def check_step(t: float, F: np.ndarray, I: np.ndarray, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
               S: np.ndarray, SI: np.ndarray) -> int:  # fmt: skip  # pragma: no cover - compiled
    """Whether ``τ_law`` (``tau``) meets every limit at ``(q, v)``: 0 if it does (it is then the step's torque: the
    last torque becomes ``tau``, the active set is cleared), else the :class:`LimitBit` bits it breaks; −1 if the
    step's ``M_k`` is not positive definite.

    ``q̈ = M_k⁻¹(τ_law − h_k)``: with :attr:`LimitSize.STEP_DYNAMICS` from the law's step's ``M_k``, ``h_k`` (its float
    block ``S``, int block ``SI``), factored into ``FACTOR`` with ``h_k`` copied to ``BIAS``; else by the known model's
    articulated-body pass (:attr:`LimitSize.COMPILED_ABA`), else the caller wrote it to ``DDQ``. Every step: a light
    joint's velocity bound (``(q̇_max − q̇)/dt``, about 2000 rad/s² for a Panda wrist at rest) is within what a torque
    inside its box can cause, so no cheaper test clears it. Leaves this step's torque box (``BOX_LO``, ``BOX_HI``),
    acceleration bounds and ``q̈`` of ``τ_law`` in ``F`` for the QP terms. A ``t`` at or before the last step's starts
    afresh: no rate box (a new run). A ``τ_law`` that breaks a limit is copied to ``LAW``.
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
    if I[LimitSize.STEP_DYNAMICS] != 0:
        ST = step_float_table(SI)
        M, h = field_matrix(S, ST, StepField.MASS_MATRIX), field_vector(S, ST, StepField.BIAS_FORCES)
        L, bias = field_matrix(F, T, LimitField.FACTOR), field_vector(F, T, LimitField.BIAS)
        if not factor(M, L):
            return -1
        for i in range(n):  # L z = τ − h (z in ddq), then Lᵀ q̈ = z
            bias[i] = h[i]
            acc = tau[i] - h[i]
            for k in range(i):
                acc -= L[i, k] * ddq[k]
            ddq[i] = acc / L[i, i]
        for i in range(n - 1, -1, -1):
            acc = ddq[i]
            for k in range(i + 1, n):
                acc -= L[k, i] * ddq[k]
            ddq[i] = acc / L[i, i]
    elif I[LimitSize.COMPILED_ABA] != 0:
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
