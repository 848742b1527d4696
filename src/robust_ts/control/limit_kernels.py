r"""The limits layer's compiled parts: joint-acceleration bounds, the feasibility check of ``τ_law`` and the QP terms.

Four kernels serve :class:`~robust_ts.control.constrained.LimitedStep` (the math is in
:mod:`robust_ts.control.limits`). They live outside :mod:`robust_ts.kernels` (whose every module stamps every
cached kernel, :mod:`robust_ts.kernels.caching`) and read only it, as the fault wrapper's kernels do:

- :func:`acceleration_bounds`: per joint, the bounds on ``q̈`` that keep the joint inside its position limits and
  under its velocity limit at the next sample, and able to stop before its position limit from there (Del Prete
  2018); and which of the three is the tightest;
- :func:`check_step`: whether ``τ_law`` already meets every limit (the torque box, the rate box around the last
  torque and those acceleration bounds, with ``q̈ = M_k⁻¹(τ_law − h_k)`` from the known model's articulated-body
  pass, :func:`~robust_ts.kernels.aba.articulated_body_acceleration`): one call, no ``M_k`` formed. A feasible
  ``τ_law`` is the step's torque as it is;
- :func:`qp_terms`: the dense QP ``min ½ τᵀHτ + gᵀτ`` s.t. ``l ≤ Cτ ≤ u``, ``l_box ≤ τ ≤ u_box`` when it is not;
- :func:`active_set`: after the solve, each joint's active constraints (:class:`LimitBit`).

Everything is packed in one float block ``F`` and one int block ``I`` (:class:`Slot`; offsets in ``I``), so that
a check is one call with five arrays.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np
from numba import njit

from robust_ts.kernels.aba import articulated_body_acceleration
from robust_ts.kernels.abi import N_BODY_COLUMNS, N_BODY_INTS, N_BODY_WORK


class LimitBit(IntEnum):
    """Bits of a joint's entry in the active set (and of :func:`check_step`'s answer, OR-ed over the joints)."""

    TORQUE = 1  #: the torque box ``τ_min ≤ τ ≤ τ_max``
    RATE = 2  #: the rate box ``|τ − τ_prev| ≤ τ̇_max dt``
    POSITION = 4  #: ``q`` inside its limits at the next sample
    VELOCITY = 8  #: ``|q̇| ≤ q̇_max`` at the next sample
    VIABILITY = 16  #: able to stop before the position limit from the next sample
    RELAXED = 32  #: the acceleration bound could not be met within the torque box (the torque box won)


#: The bits as plain numbers for the kernels (frozen into them at compile time).
_TORQUE, _RATE, _RELAXED = int(LimitBit.TORQUE), int(LimitBit.RATE), int(LimitBit.RELAXED)
_POSITION, _VELOCITY, _VIABILITY = float(LimitBit.POSITION), float(LimitBit.VELOCITY), float(LimitBit.VIABILITY)
#: The three joint-acceleration bits.
ACCELERATION_BITS = int(LimitBit.POSITION | LimitBit.VELOCITY | LimitBit.VIABILITY)


class Slot(IntEnum):
    """The int block's head: sizes, flags and the float block's offsets."""

    N = 0  #: joints
    HAS_PREV = 1  #: whether ``τ_prev`` holds the last step's torque (else no rate box this step)
    COMPILED_ABA = 2  #: whether the check computes ``q̈`` itself (else the caller wrote it to ``DDQ``)
    TAU_LO = 3  #: the torque limits (n each)
    TAU_HI = 4
    RATE = 5  #: ``τ̇_max dt`` (n; inf: none)
    Q_LO = 6  #: position limits with the margin taken off (n each; ±inf: none)
    Q_HI = 7
    V_MAX = 8  #: velocity limit with the margin taken off (n; inf: none)
    A_STOP = 9  #: the stopping deceleration ``ā`` (n)
    PREV = 10  #: the last step's torque (n)
    BOX_LO = 11  #: out: the box on τ this step (torque ∩ rate) (n each)
    BOX_HI = 12
    A_LO = 13  #: out: the joint-acceleration bounds this step (n each)
    A_HI = 14
    DDQ = 15  #: out: ``q̈`` of ``τ_law`` (n)
    SOURCE_LO = 16  #: out: which :class:`LimitBit` gives each acceleration bound (n each, as floats)
    SOURCE_HI = 17
    GRAVITY = 18  #: the model's gravity (3)
    DT = 19  #: the control period (1)
    T_PREV = 20  #: the time of the last step (1)
    BODIES = 21  #: the articulated-body model (n × N_BODY_COLUMNS)
    WORK = 22  #: its workspace (n × N_BODY_WORK)
    MINV = 23  #: ``M_k⁻¹`` of the last QP (n × n)
    SCRATCH = 24  #: scratch of :func:`qp_terms` (4 n² + 2 n)
    ACTIVE = 25  #: (int block) out: the active set, one :class:`LimitBit` mask per joint (n)
    INTS = 26  #: (int block) the articulated-body model's ints (n × N_BODY_INTS)
    SIZE = 27  #: (int block) the int block's size
    SOLVED = 28  #: (int block) whether the last step's torque came from the QP (0: it is ``τ_law``)
    WEIGHTS = 29  #: ``β, κ`` of the metric (2)
    J_MODE = 30  #: (int block) the task rows' Jacobian: :data:`J_NONE`, :data:`J_WORLD` or :data:`J_GIVEN`
    J_ROWS = 31  #: (int block) the task's rows ``m`` (with ``J_WORLD``: their indices follow at ``J_INDEX``)
    J_INDEX = 32  #: (int block) the rows of ``data.J`` to take (m), then the support mask (n: 1 where a joint moves
    #: the frame)


#: Slots of the head.
N_SLOTS = 33

#: No task share (a joint-space law): ``W = M⁻¹``.
J_NONE = 0
#: The task's rows span those of ``data.J`` (world, after ``pin.crba``) on the frame's support: take them.
J_WORLD = 1
#: The caller wrote the task rows' Jacobian (``m × n``) into the array passed.
J_GIVEN = 2


def qp_views(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The QP block :func:`qp_terms` writes, and its views ``H (n × n), g, C (n × n), l, u``."""
    Q = np.zeros(2 * n * n + 3 * n)
    H, C = Q[: n * n].reshape(n, n), Q[n * n : 2 * n * n].reshape(n, n)
    g, l, u = Q[2 * n * n : 2 * n * n + n], Q[2 * n * n + n : 2 * n * n + 2 * n], Q[2 * n * n + 2 * n :]
    return Q, H, g, C, l, u


def block_sizes(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Empty float and int blocks for ``n`` joints with the head's offsets filled in (:class:`Slot`)."""
    sizes = {
        Slot.TAU_LO: n, Slot.TAU_HI: n, Slot.RATE: n, Slot.Q_LO: n, Slot.Q_HI: n, Slot.V_MAX: n, Slot.A_STOP: n,
        Slot.PREV: n, Slot.BOX_LO: n, Slot.BOX_HI: n, Slot.A_LO: n, Slot.A_HI: n, Slot.DDQ: n, Slot.SOURCE_LO: n,
        Slot.SOURCE_HI: n, Slot.GRAVITY: 3, Slot.DT: 1, Slot.T_PREV: 1, Slot.BODIES: n * N_BODY_COLUMNS,
        Slot.WORK: n * N_BODY_WORK, Slot.MINV: n * n, Slot.SCRATCH: 5 * n * n + 2 * n, Slot.WEIGHTS: 2,
    }  # fmt: skip
    ints = np.zeros(N_SLOTS + n + n * N_BODY_INTS + 6 + n, dtype=np.int64)
    offset = 0
    for slot, size in sizes.items():
        ints[slot] = offset
        offset += size
    ints[Slot.N] = n
    ints[Slot.ACTIVE] = N_SLOTS
    ints[Slot.INTS] = N_SLOTS + n
    ints[Slot.J_INDEX] = N_SLOTS + n + n * N_BODY_INTS
    ints[Slot.SIZE] = ints.size
    return np.zeros(offset), ints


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
    r"""``A_LO ≤ q̈ ≤ A_HI`` per joint, and which constraint gives each (``SOURCE_LO``, ``SOURCE_HI``):

    - position at the next sample: ``q_lo ≤ q + dt q̇ + ½dt² q̈ ≤ q_hi``;
    - velocity at the next sample: ``|q̇ + dt q̈| ≤ q̇_max``;
    - viability (:func:`viability_bounds`).

    Where the bounds cross (a state the margins no longer cover) both are set to the one that keeps the joint
    inside its position limits (the position and viability bounds come before the velocity's).
    """
    n = I[Slot.N]
    dt = F[I[Slot.DT]]
    qlo, qhi, vmax, astop = I[Slot.Q_LO], I[Slot.Q_HI], I[Slot.V_MAX], I[Slot.A_STOP]
    alo, ahi, slo, shi = I[Slot.A_LO], I[Slot.A_HI], I[Slot.SOURCE_LO], I[Slot.SOURCE_HI]
    inv2 = 2.0 / (dt * dt)
    for j in range(n):
        lo, hi, vm = F[qlo + j], F[qhi + j], F[vmax + j]
        drift = q[j] + dt * v[j]
        p_lo, p_hi = (lo - drift) * inv2, (hi - drift) * inv2  # ±inf without a limit
        v_lo, v_hi = (-vm - v[j]) / dt, (vm - v[j]) / dt
        b_lo, b_hi = viability_bounds(q[j], v[j], lo, hi, F[astop + j], dt)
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
        F[alo + j], F[ahi + j], F[slo + j], F[shi + j] = low, high, s_low, s_high


@njit(cache=True)
def check_step(t: float, F: np.ndarray, I: np.ndarray, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> int:
    """Whether ``τ_law`` (``tau``) meets every limit at ``(q, v)``: 0 if it does (it is then the step's torque: the
    last torque becomes ``tau``, the active set is cleared), else the :class:`LimitBit` bits it breaks.

    ``q̈ = M_k⁻¹(τ_law − h_k)`` is the known model's articulated-body pass, every step: a light joint's velocity
    bound (``(q̇_max − q̇)/dt``, about 2000 rad/s² for a Panda wrist at rest) is within what a torque inside its
    box can cause, so no cheaper test clears it. Leaves this step's torque box (``BOX_LO``, ``BOX_HI``),
    acceleration bounds and ``q̈`` of ``τ_law`` in ``F`` for :func:`qp_terms`. A ``t`` at or before the last
    step's starts afresh: no rate box (a new run).
    """
    n = I[Slot.N]
    t_prev = I[Slot.T_PREV]
    if t <= F[t_prev]:
        I[Slot.HAS_PREV] = 0
    F[t_prev] = t
    rate, prev = I[Slot.RATE], I[Slot.PREV]
    tlo, thi, blo, bhi = I[Slot.TAU_LO], I[Slot.TAU_HI], I[Slot.BOX_LO], I[Slot.BOX_HI]
    has_prev = I[Slot.HAS_PREV] != 0
    broken = 0
    for j in range(n):
        lo, hi = F[tlo + j], F[thi + j]
        if tau[j] < lo or tau[j] > hi:
            broken |= _TORQUE
        if has_prev:
            r_lo, r_hi = F[prev + j] - F[rate + j], F[prev + j] + F[rate + j]
            if tau[j] < r_lo or tau[j] > r_hi:
                broken |= _RATE
            lo, hi = max(lo, r_lo), min(hi, r_hi)
            if lo > hi:  # the last torque is outside the torque box (limits changed): the torque box wins
                lo, hi = F[tlo + j], F[thi + j]
        F[blo + j], F[bhi + j] = lo, hi
    ddq = F[I[Slot.DDQ] : I[Slot.DDQ] + n]
    if I[Slot.COMPILED_ABA] != 0:
        bodies = F[I[Slot.BODIES] : I[Slot.BODIES] + n * N_BODY_COLUMNS].reshape((n, N_BODY_COLUMNS))
        W = F[I[Slot.WORK] : I[Slot.WORK] + n * N_BODY_WORK].reshape((n, N_BODY_WORK))
        ints = I[I[Slot.INTS] : I[Slot.INTS] + n * N_BODY_INTS].reshape((n, N_BODY_INTS))
        gravity = F[I[Slot.GRAVITY] : I[Slot.GRAVITY] + 3]
        articulated_body_acceleration(bodies, ints, gravity, q, v, tau, W, ddq)
    acceleration_bounds(F, I, q, v)
    alo, ahi = I[Slot.A_LO], I[Slot.A_HI]
    for j in range(n):
        if ddq[j] < F[alo + j] or ddq[j] > F[ahi + j]:
            broken |= ACCELERATION_BITS
            break
    active = I[Slot.ACTIVE]
    if broken == 0:
        for j in range(n):
            F[prev + j] = tau[j]
            I[active + j] = 0
        I[Slot.HAS_PREV] = 1
        I[Slot.SOLVED] = 0
    return broken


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
def qp_terms(F: np.ndarray, I: np.ndarray, M: np.ndarray, Jsrc: np.ndarray, tau: np.ndarray, Q: np.ndarray,
             out: np.ndarray) -> int:  # fmt: skip  # pragma: no cover - compiled
    r"""The step's torque when removing (part of) the posture's share meets the limits, else its QP.

    First the posture's share gives way: with the task share ``τ_T = Jᵀ Λ J M⁻¹ τ_law`` and the null-space share
    ``τ_N = τ_law − τ_T``, every constraint is linear in ``s`` along ``τ(s) = τ_T + s τ_N``; if some ``s`` in
    ``[0, 1]`` meets them all, the largest is taken, ``τ(s)`` is written to ``out`` and 1 returned (the task force,
    hence the task acceleration, is exactly the law's). Else the QP around ``τ_T`` is written into ``Q``
    (:func:`qp_views`: ``H = W / w₀``, ``g = −H τ_T``, ``C = D M⁻¹``, ``l, u``) and 2 returned; 0 if ``M`` or
    ``JM⁻¹Jᵀ`` is not positive definite.

    ``M`` is ``M_k`` (its upper triangle is read: ``pin.crba``'s), ``Jsrc`` ``data.J`` (``J_WORLD``: the task's rows
    on the frame's support are taken from it) or the task rows' Jacobian itself (``J_GIVEN``). With
    ``P = M⁻¹Jᵀ(JM⁻¹Jᵀ)⁻¹JM⁻¹`` (it depends on the row space of ``J`` only), ``p = P τ_law``, ``s = τ_lawᵀ P τ_law``:

    .. math::  W = M^{-1} + (\beta\kappa - 1) P - \beta(\kappa - 1)\, p p^\top / s

    (the last term only where ``s > 0``; ``W = M⁻¹`` with ``J_NONE``, where ``τ_T = 0``: the whole torque is the
    "posture's"), ``w₀`` its largest diagonal entry. The acceleration rows are ``a_lo + M⁻¹h ≤ M⁻¹τ ≤ a_hi + M⁻¹h``
    with ``M⁻¹h = M⁻¹τ_law − q̈_law``, each scaled by ``D`` to unit norm. Leaves ``M⁻¹`` in ``MINV``.
    """
    n = I[Slot.N]
    mode = I[Slot.J_MODE]
    m = I[Slot.J_ROWS] if mode != J_NONE else 0
    beta, kappa = F[I[Slot.WEIGHTS]], F[I[Slot.WEIGHTS] + 1]
    H = Q[: n * n].reshape((n, n))
    C = Q[n * n : 2 * n * n].reshape((n, n))
    g = Q[2 * n * n : 2 * n * n + n]
    lo_out = Q[2 * n * n + n : 2 * n * n + 2 * n]
    hi_out = Q[2 * n * n + 2 * n : 2 * n * n + 3 * n]
    s0 = I[Slot.SCRATCH]
    L = F[s0 : s0 + n * n].reshape((n, n))
    Minv = F[I[Slot.MINV] : I[Slot.MINV] + n * n].reshape((n, n))
    X = F[s0 + n * n : s0 + 2 * n * n].reshape((n, n))  # rows 0..m-1: J M⁻¹
    G = F[s0 + 2 * n * n : s0 + 3 * n * n].reshape((n, n))  # Φ and its factor (m × m)
    Y = F[s0 + 3 * n * n : s0 + 4 * n * n].reshape((n, n))  # rows 0..m-1: Φ⁻¹ J M⁻¹
    J = F[s0 + 4 * n * n : s0 + 5 * n * n].reshape((n, n))  # rows 0..m-1: the task rows' Jacobian
    w = F[s0 + 5 * n * n : s0 + 5 * n * n + n]
    p = F[s0 + 5 * n * n + n : s0 + 5 * n * n + 2 * n]
    if mode == J_WORLD:
        rows, mask = I[Slot.J_INDEX], I[Slot.J_INDEX] + m
        for r in range(m):
            for c in range(n):
                J[r, c] = Jsrc[I[rows + r], c] if I[mask + c] != 0 else 0.0
    elif mode == J_GIVEN:
        for r in range(m):
            for c in range(n):
                J[r, c] = Jsrc[r, c]
    # Cholesky of M (upper triangle read), then M⁻¹
    for j in range(n):
        acc = M[j, j]
        for k in range(j):
            acc -= L[j, k] * L[j, k]
        if not acc > 0.0:
            return 0
        L[j, j] = np.sqrt(acc)
        for i in range(j + 1, n):
            acc = M[j, i]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc / L[j, j]
    for c in range(n):
        for i in range(n):  # forward: L y = e_c
            acc = 1.0 if i == c else 0.0
            for k in range(i):
                acc -= L[i, k] * w[k]
            w[i] = acc / L[i, i]
        for i in range(n - 1, -1, -1):  # backward: Lᵀ x = y
            acc = w[i]
            for k in range(i + 1, n):
                acc -= L[k, i] * Minv[k, c]
            Minv[i, c] = acc / L[i, i]
    for i in range(n):
        for j in range(n):
            H[i, j] = Minv[i, j]
    if m > 0:
        for r in range(m):  # X = J M⁻¹
            for c in range(n):
                acc = 0.0
                for k in range(n):
                    acc += J[r, k] * Minv[k, c]
                X[r, c] = acc
        trace = 0.0
        for r in range(m):  # Φ = X Jᵀ (lower triangle), then its Cholesky in place
            for c in range(r + 1):
                acc = 0.0
                for k in range(n):
                    acc += X[r, k] * J[c, k]
                G[r, c] = acc
            trace += G[r, r]
        shift = 1e-12 * trace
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
        for c in range(n):  # Y = Φ⁻¹ X, column by column
            for i in range(m):
                acc = X[i, c]
                for k in range(i):
                    acc -= G[i, k] * Y[k, c]
                Y[i, c] = acc / G[i, i]
            for i in range(m - 1, -1, -1):
                acc = Y[i, c]
                for k in range(i + 1, m):
                    acc -= G[k, i] * Y[k, c]
                Y[i, c] = acc / G[i, i]
        s = 0.0
        for i in range(n):  # P = Xᵀ Y; p = P τ_law
            acc_p = 0.0
            for j in range(n):
                acc = 0.0
                for r in range(m):
                    acc += X[r, i] * Y[r, j]
                H[i, j] += (beta * kappa - 1.0) * acc
                acc_p += acc * tau[j]
            p[i] = acc_p
            s += acc_p * tau[i]
        if s > 0.0 and kappa != 1.0:
            c1 = beta * (kappa - 1.0) / s
            for i in range(n):
                for j in range(n):
                    H[i, j] -= c1 * p[i] * p[j]
    # the shares: τ_T = M p (p = P τ_law = M⁻¹ τ_T), τ_N = τ_law − τ_T; then the posture's share first
    tT = w  # (reuses the forward-solve scratch); a joint-space law has no posture share: the QP centred on τ_law
    for i in range(n):
        acc = tau[i] if m == 0 else 0.0
        if m > 0:
            for j in range(n):
                acc += (M[i, j] if j >= i else M[j, i]) * p[j]
        tT[i] = acc
    ddq = F[I[Slot.DDQ] : I[Slot.DDQ] + n]
    alo, ahi, blo, bhi = I[Slot.A_LO], I[Slot.A_HI], I[Slot.BOX_LO], I[Slot.BOX_HI]
    s_lo, s_hi = 0.0, 1.0
    for i in range(n):  # the box: lo ≤ τ_T + s τ_N ≤ hi
        d = tau[i] - tT[i]
        s_lo, s_hi = _interval(s_lo, s_hi, tT[i], d, F[blo + i], F[bhi + i])
    for i in range(n):  # the rows: a_lo ≤ q̈(s) = q̈_law − (1 − s) M⁻¹τ_N ≤ a_hi
        b = 0.0
        for j in range(n):
            b += Minv[i, j] * (tau[j] - tT[j])
        s_lo, s_hi = _interval(s_lo, s_hi, ddq[i] - b, b, F[alo + i], F[ahi + i])
    if s_lo <= s_hi:
        for i in range(n):
            out[i] = tT[i] + s_hi * (tau[i] - tT[i])
        return 1
    scale = 0.0
    for i in range(n):
        scale = max(scale, H[i, i])
    for i in range(n):  # symmetric to the bit (P = XᵀY is only up to round-off), largest diagonal entry 1
        for j in range(i + 1):
            H[i, j] = H[j, i] = 0.5 * (H[i, j] + H[j, i]) / scale
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += H[i, j] * tT[j]
        g[i] = -acc
    for i in range(n):
        norm, minv_tau = 0.0, 0.0
        for j in range(n):
            norm += Minv[i, j] * Minv[i, j]
            minv_tau += Minv[i, j] * tau[j]
        norm = np.sqrt(norm)
        minv_h = minv_tau - ddq[i]
        for j in range(n):
            C[i, j] = Minv[i, j] / norm
        lo_out[i] = max((F[alo + i] + minv_h) / norm, -1e20)
        hi_out[i] = min((F[ahi + i] + minv_h) / norm, 1e20)
    return 2


@njit(cache=True)
def active_set(F: np.ndarray, I: np.ndarray, tau_law: np.ndarray, tau: np.ndarray, tol: float) -> int:
    """After the solve: ``tau`` clipped to the box (exactly; a torque within ``tol`` of a bound is put on it), each
    joint's active constraints written to the active set (torque or rate at the box, an acceleration bound within
    ``tol`` of ``q̈``, :data:`LimitBit.RELAXED` where ``q̈`` is past its bound by more), the last torque becomes
    ``tau``. Returns the OR of the joints' bits."""
    n = I[Slot.N]
    Minv = F[I[Slot.MINV] : I[Slot.MINV] + n * n].reshape((n, n))
    blo, bhi, tlo, thi = I[Slot.BOX_LO], I[Slot.BOX_HI], I[Slot.TAU_LO], I[Slot.TAU_HI]
    alo, ahi, slo, shi = I[Slot.A_LO], I[Slot.A_HI], I[Slot.SOURCE_LO], I[Slot.SOURCE_HI]
    ddq, prev, active = I[Slot.DDQ], I[Slot.PREV], I[Slot.ACTIVE]
    every = 0
    for j in range(n):
        bits = 0
        x, lo, hi = tau[j], F[blo + j], F[bhi + j]
        if x <= lo + tol * (1.0 + abs(lo)):
            x = lo
            bits |= _TORQUE if lo == F[tlo + j] else _RATE
        elif x >= hi - tol * (1.0 + abs(hi)):
            x = hi
            bits |= _TORQUE if hi == F[thi + j] else _RATE
        tau[j] = x
        I[active + j] = bits
    for j in range(n):
        a = F[ddq + j]
        for k in range(n):
            a += Minv[j, k] * (tau[k] - tau_law[k])
        lo, hi = F[alo + j], F[ahi + j]
        span = tol * (1.0 + abs(a))
        bits = 0
        if a <= lo + span:
            bits |= int(F[slo + j])
            if a < lo - span:
                bits |= _RELAXED
        if a >= hi - span:
            bits |= int(F[shi + j])
            if a > hi + span:
                bits |= _RELAXED
        I[active + j] |= bits
        F[prev + j] = tau[j]
        every |= I[active + j]
    I[Slot.HAS_PREV] = 1
    I[Slot.SOLVED] = 1
    return every
