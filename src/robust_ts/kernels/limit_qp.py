r"""The limits layer's QP: the posture's share scaled down first, else the dense QP's terms, and the active set.

When ``τ_law`` breaks a limit (:mod:`~robust_ts.kernels.limit_check`), :func:`qp_terms` either finds the torque
with (part of) the posture's share removed that meets every limit (a ratio test), or writes the dense QP in the
scaled torque ``y`` (``τ = L y + h_k``) that ProxSuite solves; :func:`finish_qp` (:func:`torque_of`,
:func:`active_set`) turns the solution into ``τ`` and each joint's active constraints. The math is in
:mod:`robust_ts.control.constrained`; every buffer is a field of the limits block
(:mod:`~robust_ts.kernels.limit_layout`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from robust_ts.kernels.layout import field_matrix, field_vector
from robust_ts.kernels.limit_check import check_step, factor
from robust_ts.kernels.limit_layout import (
    J_FRAME,
    J_NONE,
    J_WORLD,
    LimitBit,
    LimitField,
    LimitInt,
    LimitSize,
    float_table,
    int_table,
)
from robust_ts.kernels.step_layout import StepField
from robust_ts.kernels.step_layout import float_table as step_float_table

_TORQUE, _RATE, _RELAXED = int(LimitBit.TORQUE), int(LimitBit.RATE), int(LimitBit.RELAXED)

__all__ = ["active_set", "check_terms", "finish_qp", "qp_terms", "torque_of"]


@njit(cache=True, inline="always")
def _interval(s_lo: float, s_hi: float, a: float, b: float, lo: float, hi: float) -> tuple[float, float]:
    """``[s_lo, s_hi]`` intersected with ``{s : lo ≤ a + s b ≤ hi}``."""
    if b > 0.0:
        s_lo, s_hi = max(s_lo, (lo - a) / b), min(s_hi, (hi - a) / b)
    elif b < 0.0:
        s_lo, s_hi = max(s_lo, (hi - a) / b), min(s_hi, (lo - a) / b)
    elif a < lo or a > hi:
        s_lo, s_hi = 1.0, 0.0
    return s_lo, s_hi


@njit(cache=True)
def qp_terms(F: np.ndarray, I: np.ndarray, M: np.ndarray, Jw: np.ndarray, S: np.ndarray,
             SI: np.ndarray) -> int:  # fmt: skip  # pragma: no cover - compiled
    r"""The step's torque when removing (part of) the posture's share meets the limits, else its QP.

    With ``M_k = L Lᵀ`` and ``h_k``: with :attr:`LimitSize.STEP_DYNAMICS` the check's (``FACTOR``, ``BIAS``, from the
    law's step's block ``S``, ``SI``), else ``M``'s factor (its upper triangle is read: ``pin.crba``'s) and ``h_k =
    τ_law − M_k q̈_law`` (``τ_law`` from ``LAW``, ``q̈_law`` from ``DDQ``); and the task rows' Jacobian ``J``
    (``J_WORLD``: the task's rows ``J_INDEX`` of the world joint Jacobians on the frame's support ``MASK``: ``data.J``
    (``Jw``), or the step's ``JACOBIANS``; ``J_FRAME``: the rows ``J_INDEX`` of the step's ``FRAME_JACOBIAN``;
    ``J_GIVEN``: the caller wrote ``TASK_JACOBIAN``; ``J_NONE``: none; each copied to ``TASK_JACOBIAN``), ``B = J L⁻ᵀ``
    and ``Π = Bᵀ(BBᵀ)⁻¹B`` (the task share in the scaled torque ``L⁻¹τ``; it depends on the row space of ``J`` only):

    1. the task share ``τ_T = L Π L⁻¹ τ_law`` and the posture's ``τ_N = τ_law − τ_T``; every constraint is linear
       along ``τ(s) = τ_T + s τ_N``: if some ``s ∈ [0, 1]`` meets them all, the largest is taken, ``τ(s)`` is
       written to ``TAU`` and 1 returned (the task force is exactly the law's);
    2. else the QP in ``y`` with ``τ = L y + h_k`` is written to ``QP_H``, ``QP_G``, ``QP_C``, ``QP_LOWER``,
       ``QP_UPPER`` and 2 returned:

       .. math::  \tfrac12 (y - y_T)^\top H (y - y_T), \quad H = I + (\beta\kappa - 1)\,\Pi
                  - \beta(\kappa - 1)\,\tilde p \tilde p^\top / \|\tilde p\|^2, \quad \tilde p = \Pi L^{-1} \tau_{law}

       (``LᵀWL`` for the metric ``W`` of :mod:`robust_ts.control.constrained`: ``LᵀM⁻¹L = I``, so ``H``'s
       eigenvalues are 1, ``β`` and ``βκ``, whatever the arm's inertia; ``y_T = L⁻¹(τ_T − h_k)``), rows
       ``τ_lo − h ≤ L y ≤ τ_hi − h`` (the box) and ``a_lo ≤ L⁻ᵀ y ≤ a_hi`` (``q̈ = M⁻¹(τ − h) = L⁻ᵀ y``), each
       scaled to unit norm.

    The acceleration rows are left out (``ROWS`` = 1: the QP's first ``n`` rows only) where no torque in the box can
    break them: ``q̈_j`` over the box is ``q̈_law,j + Σ_k (M⁻¹)_jk [τ_lo,k − τ_law,k, τ_hi,k − τ_law,k]``; when that
    interval lies inside ``[a_lo,j, a_hi,j]`` for every joint the rows cannot be active at the solution, so the
    QP without them has the same one (the rate box, ±τ̇_max dt around the last torque, usually makes it so).

    Leaves ``L``, ``L⁻¹`` and ``h_k`` in ``FACTOR``, ``INVERSE``, ``BIAS``. Returns 0 if ``M`` or ``BBᵀ`` is not
    positive definite.
    """
    n = I[LimitSize.N]
    T, TI = float_table(I), int_table(I)
    mode = I[LimitSize.J_MODE]
    m = I[LimitSize.M] if mode != J_NONE else 0
    weights = field_vector(F, T, LimitField.WEIGHTS)
    beta, kappa = weights[0], weights[1]
    tau = field_vector(F, T, LimitField.LAW)
    out = field_vector(F, T, LimitField.TAU)
    H = field_matrix(F, T, LimitField.QP_H)
    C = field_matrix(F, T, LimitField.QP_C)
    g = field_vector(F, T, LimitField.QP_G)
    lo_out, hi_out = field_vector(F, T, LimitField.QP_LOWER), field_vector(F, T, LimitField.QP_UPPER)
    L, Li = field_matrix(F, T, LimitField.FACTOR), field_matrix(F, T, LimitField.INVERSE)
    h = field_vector(F, T, LimitField.BIAS)
    J = field_matrix(F, T, LimitField.TASK_JACOBIAN)  # m × n
    Z = field_matrix(F, T, LimitField.TASK_COLUMNS)  # n × m: L⁻¹ Jᵀ = Bᵀ
    G = field_matrix(F, T, LimitField.GRAM)  # m × m: BBᵀ and its factor
    u = field_vector(F, T, LimitField.SCALED_LAW)  # L⁻¹ τ_law
    pt = field_vector(F, T, LimitField.TASK_PART)  # p̃ = Π L⁻¹ τ_law
    tT = field_vector(F, T, LimitField.TASK_TORQUE)  # τ_T
    zu = field_vector(F, T, LimitField.TASK_DOTS)
    yT = field_vector(F, T, LimitField.TARGET)
    ddq = field_vector(F, T, LimitField.DDQ)
    own = I[LimitSize.STEP_DYNAMICS] != 0
    take, mask = field_vector(I, TI, LimitInt.J_INDEX), field_vector(I, TI, LimitInt.MASK)
    if own:
        ST = step_float_table(SI)
        if mode == J_WORLD:  # the step's world joint Jacobians, joint k's column as row k
            joints = field_matrix(S, ST, StepField.JACOBIANS)
            for r in range(m):
                for c in range(n):
                    J[r, c] = joints[c, take[r]] if mask[c] != 0 else 0.0
        elif mode == J_FRAME:
            frame = field_matrix(S, ST, StepField.FRAME_JACOBIAN)
            for r in range(m):
                for c in range(n):
                    J[r, c] = frame[take[r], c]
    elif mode == J_WORLD:
        for r in range(m):
            for c in range(n):
                J[r, c] = Jw[take[r], c] if mask[c] != 0 else 0.0
    if not own and not factor(M, L):  # L Lᵀ = M (upper triangle read); with the step's, the check factored it
        return 0
    for c in range(n):  # L⁻¹ (lower triangular), column by column
        for i in range(n):
            acc = 1.0 if i == c else 0.0
            for k in range(c, i):
                acc -= L[i, k] * Li[k, c]
            Li[i, c] = acc / L[i, i] if i >= c else 0.0
    for i in range(n):  # u = L⁻¹ τ_law; h = τ_law − M q̈_law (the step's h_k, with its M_k)
        acc, hm = 0.0, 0.0
        for k in range(n):
            acc += Li[i, k] * tau[k]
            if not own:
                hm += (M[i, k] if k >= i else M[k, i]) * ddq[k]
        u[i] = acc
        if not own:
            h[i] = tau[i] - hm
    for i in range(n):
        for j in range(n):
            H[i, j] = 1.0 if i == j else 0.0
    if m > 0:
        for r in range(m):  # Z = L⁻¹ Jᵀ
            for i in range(n):
                acc = 0.0
                for k in range(i + 1):
                    acc += Li[i, k] * J[r, k]
                Z[i, r] = acc
        for r in range(m):  # G = Zᵀ Z, then its Cholesky in place (lower triangle)
            for c in range(r + 1):
                acc = 0.0
                for k in range(n):
                    acc += Z[k, r] * Z[k, c]
                G[r, c] = acc
        shift = 0.0
        for r in range(m):
            shift += 1e-12 * G[r, r]
        for j in range(m):
            acc = G[j, j] + shift
            for k in range(j):
                acc -= G[j, k] * G[j, k]
            if not acc > 0.0:
                return 0
            G[j, j] = np.sqrt(acc)
            for i in range(j + 1, m):
                acc = G[i, j]
                for k in range(j):
                    acc -= G[i, k] * G[j, k]
                G[i, j] = acc / G[j, j]
        # Π = Z G⁻¹ Zᵀ: with G = R Rᵀ, Π = (Z R⁻ᵀ)(Z R⁻ᵀ)ᵀ; overwrite Z by Z R⁻ᵀ (rows solve R x = z_i)
        for i in range(n):
            for r in range(m):
                acc = Z[i, r]
                for k in range(r):
                    acc -= G[r, k] * Z[i, k]
                Z[i, r] = acc / G[r, r]
        for i in range(n):
            for j in range(i + 1):
                acc = 0.0
                for r in range(m):
                    acc += Z[i, r] * Z[j, r]
                H[i, j] += (beta * kappa - 1.0) * acc
                if j < i:
                    H[j, i] = H[i, j]
        for r in range(m):  # Zᵀu, then p̃ = Π u = Z (Zᵀ u)
            acc = 0.0
            for k in range(n):
                acc += Z[k, r] * u[k]
            zu[r] = acc
        s = 0.0
        for i in range(n):
            acc = 0.0
            for r in range(m):
                acc += Z[i, r] * zu[r]
            pt[i] = acc
            s += acc * acc
        if s > 0.0 and kappa != 1.0:
            c1 = beta * (kappa - 1.0) / s
            for i in range(n):
                for j in range(n):
                    H[i, j] -= c1 * pt[i] * pt[j]
        for i in range(n):  # τ_T = L p̃
            acc = 0.0
            for k in range(i + 1):
                acc += L[i, k] * pt[k]
            tT[i] = acc
    else:  # a joint-space law: no posture share; the QP centred on τ_law
        for i in range(n):
            pt[i], tT[i] = u[i], tau[i]
    # 1. the posture's share first: the largest s in [0, 1] with τ_T + s τ_N meeting every constraint
    alo, ahi = field_vector(F, T, LimitField.A_LO), field_vector(F, T, LimitField.A_HI)
    blo, bhi = field_vector(F, T, LimitField.BOX_LO), field_vector(F, T, LimitField.BOX_HI)
    s_lo, s_hi = 0.0, 1.0
    for i in range(n):  # the box: lo ≤ τ_T + s τ_N ≤ hi
        s_lo, s_hi = _interval(s_lo, s_hi, tT[i], tau[i] - tT[i], blo[i], bhi[i])
    for i in range(n):  # the rows: a_lo ≤ q̈(s) = q̈_law − (1 − s) b ≤ a_hi, b = M⁻¹τ_N = L⁻ᵀ(u − p̃)
        b = 0.0
        for k in range(i, n):
            b += Li[k, i] * (u[k] - pt[k])
        s_lo, s_hi = _interval(s_lo, s_hi, ddq[i] - b, b, alo[i], ahi[i])
    if m > 0 and s_lo <= s_hi:
        for i in range(n):
            out[i] = tT[i] + s_hi * (tau[i] - tT[i])
        return 1
    # 2. the QP in y (τ = L y + h), around y_T = L⁻¹(τ_T − h) = p̃ − L⁻¹h; its acceleration rows only if some
    # torque in the box could break them
    rows = 1
    for j in range(n):
        centre, radius = ddq[j], 0.0
        for k in range(n):
            mjk = 0.0  # (M⁻¹)_jk = Σ_i L⁻¹_ij L⁻¹_ik
            for i in range(max(j, k), n):
                mjk += Li[i, j] * Li[i, k]
            mid, half = 0.5 * (blo[k] + bhi[k]), 0.5 * (bhi[k] - blo[k])
            centre += mjk * (mid - tau[k])
            radius += abs(mjk) * half
        if centre - radius < alo[j] or centre + radius > ahi[j]:
            rows = 2
            break
    I[LimitSize.ROWS] = rows
    for i in range(n):
        acc = 0.0
        for k in range(i + 1):
            acc += Li[i, k] * h[k]
        yT[i] = pt[i] - acc
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += H[i, j] * yT[j]
        g[i] = -acc
    for i in range(n):  # box rows: L y ∈ [τ_lo − h, τ_hi − h]; acceleration rows: L⁻ᵀ y ∈ [a_lo, a_hi]
        norm = 0.0
        for k in range(i + 1):
            norm += L[i, k] * L[i, k]
        norm = np.sqrt(norm)
        for k in range(n):
            C[i, k] = L[i, k] / norm
        lo_out[i] = max((blo[i] - h[i]) / norm, -1e20)
        hi_out[i] = min((bhi[i] - h[i]) / norm, 1e20)
        norm = 0.0
        for k in range(i, n):
            norm += Li[k, i] * Li[k, i]
        norm = np.sqrt(norm)
        for k in range(n):
            C[n + i, k] = Li[k, i] / norm
        lo_out[n + i] = max(alo[i] / norm, -1e20)
        hi_out[n + i] = min(ahi[i] / norm, 1e20)
    return 2


@njit(cache=True)
def check_terms(t: float, F: np.ndarray, I: np.ndarray, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
                S: np.ndarray, SI: np.ndarray) -> int:  # fmt: skip  # pragma: no cover - compiled
    """:func:`~robust_ts.kernels.limit_check.check_step` then, if ``τ_law`` breaks a limit, :func:`qp_terms`, in one
    call: for a law whose step's block ``S``, ``SI`` holds ``M_k``, ``h_k`` and the Jacobians
    (:attr:`LimitSize.STEP_DYNAMICS`, task rows ``J_WORLD``, ``J_FRAME`` or ``J_NONE``: nothing from Python between
    the two). Returns 0 (feasible: the check's), −1 (``M_k`` not positive definite) or ``4 + how``, ``how`` the
    terms' answer (0: not positive definite, 1: the posture's share gave way, 2: the QP's terms written).
    """
    broken = check_step(t, F, I, q, v, tau, S, SI)
    if broken <= 0:
        return broken
    ST = step_float_table(SI)
    M = field_matrix(S, ST, StepField.MASS_MATRIX)  # (not read: with the step's dynamics qp_terms reads S, SI)
    return 4 + qp_terms(F, I, M, M, S, SI)


@njit(cache=True)
def torque_of(F: np.ndarray, I: np.ndarray, y: np.ndarray) -> None:  # pragma: no cover - compiled
    """``TAU ← τ = L y + h_k`` of the last :func:`qp_terms`."""
    n = I[LimitSize.N]
    T = float_table(I)
    L, h = field_matrix(F, T, LimitField.FACTOR), field_vector(F, T, LimitField.BIAS)
    tau = field_vector(F, T, LimitField.TAU)
    for i in range(n):
        acc = h[i]
        for k in range(i + 1):
            acc += L[i, k] * y[k]
        tau[i] = acc


@njit(cache=True)
def finish_qp(F: np.ndarray, I: np.ndarray, y: np.ndarray, tol: float) -> int:  # pragma: no cover - compiled
    """:func:`torque_of` then :func:`active_set`, in one call."""
    torque_of(F, I, y)
    return active_set(F, I, tol)


@njit(cache=True)
def active_set(F: np.ndarray, I: np.ndarray, tol: float) -> int:  # pragma: no cover - compiled
    """After the solve: ``TAU`` clipped to the box (exactly; a torque within ``tol (10 + |bound|)`` of a bound is put
    on it), each joint's active constraints written to the active set (torque or rate at the box, an acceleration
    bound within ``tol (10 + |q̈|)`` of ``q̈``, :data:`LimitBit.RELAXED` where ``q̈`` is past its bound by more; ``q̈``
    from ``τ_law`` in ``LAW`` and its ``q̈`` in ``DDQ``), the last torque becomes ``TAU``. Returns the OR of the
    joints' bits."""
    n = I[LimitSize.N]
    T, TI = float_table(I), int_table(I)
    Li = field_matrix(F, T, LimitField.INVERSE)
    w = field_vector(F, T, LimitField.DELTA)
    tau, tau_law = field_vector(F, T, LimitField.TAU), field_vector(F, T, LimitField.LAW)
    blo, bhi = field_vector(F, T, LimitField.BOX_LO), field_vector(F, T, LimitField.BOX_HI)
    tlo, thi = field_vector(F, T, LimitField.TAU_LO), field_vector(F, T, LimitField.TAU_HI)
    alo, ahi = field_vector(F, T, LimitField.A_LO), field_vector(F, T, LimitField.A_HI)
    slo, shi = field_vector(F, T, LimitField.SOURCE_LO), field_vector(F, T, LimitField.SOURCE_HI)
    ddq, prev = field_vector(F, T, LimitField.DDQ), field_vector(F, T, LimitField.PREV)
    active = field_vector(I, TI, LimitInt.ACTIVE)
    every = 0
    for j in range(n):
        bits = 0
        x, lo, hi = tau[j], blo[j], bhi[j]
        if x <= lo + tol * (10.0 + abs(lo)):
            x = lo
            bits |= _TORQUE if lo == tlo[j] else _RATE
        elif x >= hi - tol * (10.0 + abs(hi)):
            x = hi
            bits |= _TORQUE if hi == thi[j] else _RATE
        tau[j] = x
        active[j] = bits
    for i in range(n):  # w = L⁻¹ (τ − τ_law); q̈ = q̈_law + L⁻ᵀ w
        acc = 0.0
        for k in range(i + 1):
            acc += Li[i, k] * (tau[k] - tau_law[k])
        w[i] = acc
    for j in range(n):
        a = ddq[j]
        for k in range(j, n):
            a += Li[k, j] * w[k]
        lo, hi = alo[j], ahi[j]
        span = tol * (10.0 + abs(a))
        bits = 0
        if a <= lo + span:
            bits |= int(slo[j])
            if a < lo - span:
                bits |= _RELAXED
        if a >= hi - span:
            bits |= int(shi[j])
            if a > hi + span:
                bits |= _RELAXED
        active[j] |= bits
        prev[j] = tau[j]
        every |= active[j]
    I[LimitSize.HAS_PREV] = 1
    I[LimitSize.SOLVED] = 1
    return every
