r"""The limits layer's compiled parts: joint-acceleration bounds, the feasibility check of ``τ_law`` and the QP terms.

These kernels serve :class:`~robust_ts.control.constrained.LimitedStep` (the math is in
:mod:`robust_ts.control.limits`). They live outside :mod:`robust_ts.kernels` (whose every module stamps every
cached kernel, :mod:`robust_ts.kernels.caching`) and read only it, as the fault wrapper's kernels do:

- :func:`acceleration_bounds`: per joint, the bounds on ``q̈`` that keep the joint inside its position limits and
  under its velocity limit at the next sample, and able to stop before its position limit from there (Del Prete
  2018); and which of the three is the tightest;
- :func:`check_step`: whether ``τ_law`` already meets every limit (the torque box, the rate box around the last
  torque and those acceleration bounds, with ``q̈ = M_k⁻¹(τ_law − h_k)`` from the known model's articulated-body
  pass, :func:`~robust_ts.kernels.aba.articulated_body_acceleration`): one call, no ``M_k`` formed. A feasible
  ``τ_law`` is the step's torque as it is;
- :func:`qp_terms`: when it is not, the torque with the posture's share scaled down (a ratio test), or the dense
  QP in the scaled torque ``y`` (``τ = L y + h_k``);
- :func:`finish_qp` (:func:`torque_of`, :func:`active_set`): after the solve, ``τ`` and each joint's active
  constraints (:class:`LimitBit`).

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
    FACTOR = 23  #: the last QP's ``L`` (``M_k = L Lᵀ``), ``L⁻¹`` (n × n each) and ``h_k`` (n)
    SCRATCH = 24  #: scratch of :func:`qp_terms` (3 n² + 3 n)
    ACTIVE = 25  #: (int block) out: the active set, one :class:`LimitBit` mask per joint (n)
    INTS = 26  #: (int block) the articulated-body model's ints (n × N_BODY_INTS)
    SIZE = 27  #: (int block) the int block's size
    SOLVED = 28  #: (int block) whether the last step's torque came from the QP (0: it is ``τ_law``)
    WEIGHTS = 29  #: ``β, κ`` of the metric (2)
    J_MODE = 30  #: (int block) the task rows' Jacobian: :data:`J_NONE`, :data:`J_WORLD` or :data:`J_GIVEN`
    J_ROWS = 31  #: (int block) the task's rows ``m`` (with ``J_WORLD``: their indices follow at ``J_INDEX``)
    J_INDEX = 32  #: (int block) the rows of ``data.J`` to take (m), then the support mask (n: 1 where a joint moves
    #: the frame)
    LAW = 33  #: ``τ_law`` of the last step that broke a limit (n)
    ROWS = 34  #: (int block) out of :func:`qp_terms`: 2 if the QP needs its acceleration rows, else 1 (the box's only)


#: Slots of the head.
N_SLOTS = 35

#: No task share (a joint-space law): ``W = M⁻¹``.
J_NONE = 0
#: The task's rows span those of ``data.J`` (world, after ``pin.crba``) on the frame's support: take them.
J_WORLD = 1
#: The caller wrote the task rows' Jacobian (``m × n``) into the array passed.
J_GIVEN = 2


def qp_views(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The QP block :func:`qp_terms` writes, and its views ``H (n × n), g (n), C (2n × n), l, u (2n)``."""
    Q = np.zeros(3 * n * n + 5 * n)
    H, C = Q[: n * n].reshape(n, n), Q[n * n : 3 * n * n].reshape(2 * n, n)
    g, l, u = Q[3 * n * n : 3 * n * n + n], Q[3 * n * n + n : 3 * n * n + 3 * n], Q[3 * n * n + 3 * n :]
    return Q, H, g, C, l, u


def block_sizes(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Empty float and int blocks for ``n`` joints with the head's offsets filled in (:class:`Slot`)."""
    sizes = {
        Slot.TAU_LO: n, Slot.TAU_HI: n, Slot.RATE: n, Slot.Q_LO: n, Slot.Q_HI: n, Slot.V_MAX: n, Slot.A_STOP: n,
        Slot.PREV: n, Slot.BOX_LO: n, Slot.BOX_HI: n, Slot.A_LO: n, Slot.A_HI: n, Slot.DDQ: n, Slot.SOURCE_LO: n,
        Slot.SOURCE_HI: n, Slot.GRAVITY: 3, Slot.DT: 1, Slot.T_PREV: 1, Slot.BODIES: n * N_BODY_COLUMNS,
        Slot.WORK: n * N_BODY_WORK, Slot.FACTOR: 2 * n * n + n, Slot.SCRATCH: 3 * n * n + 3 * n, Slot.WEIGHTS: 2,
        Slot.LAW: n,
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
    step's starts afresh: no rate box (a new run). A ``τ_law`` that breaks a limit is copied to ``LAW``.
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
    else:
        law = I[Slot.LAW]
        for j in range(n):
            F[law + j] = tau[j]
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

    With ``M_k = L Lᵀ`` (``M``'s upper triangle is read: ``pin.crba``'s), ``h_k = τ_law − M_k q̈_law`` and the task
    rows' Jacobian ``J`` (``J_WORLD``: the task's rows of ``data.J`` (``Jsrc``) on the frame's support;
    ``J_GIVEN``: ``Jsrc`` itself; ``J_NONE``: none), ``B = J L⁻ᵀ`` and ``Π = Bᵀ(BBᵀ)⁻¹B`` (the task share in the
    scaled torque ``L⁻¹τ``; it depends on the row space of ``J`` only):

    1. the task share ``τ_T = L Π L⁻¹ τ_law`` and the posture's ``τ_N = τ_law − τ_T``; every constraint is linear
       along ``τ(s) = τ_T + s τ_N``: if some ``s ∈ [0, 1]`` meets them all, the largest is taken, ``τ(s)`` is
       written to ``out`` and 1 returned (the task force is exactly the law's);
    2. else the QP in ``y`` with ``τ = L y + h_k`` is written into ``Q`` (:func:`qp_views`) and 2 returned:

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

    Leaves ``L``, ``L⁻¹`` and ``h_k`` in ``FACTOR``. Returns 0 if ``M`` or ``BBᵀ`` is not positive definite.
    """
    n = I[Slot.N]
    mode = I[Slot.J_MODE]
    m = I[Slot.J_ROWS] if mode != J_NONE else 0
    beta, kappa = F[I[Slot.WEIGHTS]], F[I[Slot.WEIGHTS] + 1]
    H = Q[: n * n].reshape((n, n))
    C = Q[n * n : 3 * n * n].reshape((2 * n, n))
    g = Q[3 * n * n : 3 * n * n + n]
    lo_out = Q[3 * n * n + n : 3 * n * n + 3 * n]
    hi_out = Q[3 * n * n + 3 * n : 3 * n * n + 5 * n]
    f0 = I[Slot.FACTOR]
    L = F[f0 : f0 + n * n].reshape((n, n))
    Li = F[f0 + n * n : f0 + 2 * n * n].reshape((n, n))
    h = F[f0 + 2 * n * n : f0 + 2 * n * n + n]
    s0 = I[Slot.SCRATCH]
    J = F[s0 : s0 + n * n].reshape((n, n))  # rows 0..m-1: the task rows' Jacobian
    Z = F[s0 + n * n : s0 + 2 * n * n].reshape((n, n))  # columns 0..m-1: L⁻¹ Jᵀ = Bᵀ
    G = F[s0 + 2 * n * n : s0 + 3 * n * n].reshape((n, n))  # BBᵀ and its factor (m × m)
    u = F[s0 + 3 * n * n : s0 + 3 * n * n + n]  # L⁻¹ τ_law
    pt = F[s0 + 3 * n * n + n : s0 + 3 * n * n + 2 * n]  # p̃ = Π L⁻¹ τ_law
    tT = F[s0 + 3 * n * n + 2 * n : s0 + 3 * n * n + 3 * n]  # τ_T
    if mode == J_WORLD:
        rows, mask = I[Slot.J_INDEX], I[Slot.J_INDEX] + m
        for r in range(m):
            for c in range(n):
                J[r, c] = Jsrc[I[rows + r], c] if I[mask + c] != 0 else 0.0
    elif mode == J_GIVEN:
        for r in range(m):
            for c in range(n):
                J[r, c] = Jsrc[r, c]
    for j in range(n):  # L Lᵀ = M (upper triangle read)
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
        for i in range(j):
            L[i, j] = 0.0
    for c in range(n):  # L⁻¹ (lower triangular), column by column
        for i in range(n):
            acc = 1.0 if i == c else 0.0
            for k in range(c, i):
                acc -= L[i, k] * Li[k, c]
            Li[i, c] = acc / L[i, i] if i >= c else 0.0
    ddq = F[I[Slot.DDQ] : I[Slot.DDQ] + n]
    for i in range(n):  # u = L⁻¹ τ_law; h = τ_law − M q̈_law
        acc, hm = 0.0, 0.0
        for k in range(n):
            acc += Li[i, k] * tau[k]
            hm += (M[i, k] if k >= i else M[k, i]) * ddq[k]
        u[i], h[i] = acc, tau[i] - hm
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
        zu = tT  # (scratch until τ_T is formed below) Zᵀu, then p̃ = Π u = Z (Zᵀ u)
        for r in range(m):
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
    alo, ahi, blo, bhi = I[Slot.A_LO], I[Slot.A_HI], I[Slot.BOX_LO], I[Slot.BOX_HI]
    s_lo, s_hi = 0.0, 1.0
    for i in range(n):  # the box: lo ≤ τ_T + s τ_N ≤ hi
        s_lo, s_hi = _interval(s_lo, s_hi, tT[i], tau[i] - tT[i], F[blo + i], F[bhi + i])
    for i in range(n):  # the rows: a_lo ≤ q̈(s) = q̈_law − (1 − s) b ≤ a_hi, b = M⁻¹τ_N = L⁻ᵀ(u − p̃)
        b = 0.0
        for k in range(i, n):
            b += Li[k, i] * (u[k] - pt[k])
        s_lo, s_hi = _interval(s_lo, s_hi, ddq[i] - b, b, F[alo + i], F[ahi + i])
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
            mid, half = 0.5 * (F[blo + k] + F[bhi + k]), 0.5 * (F[bhi + k] - F[blo + k])
            centre += mjk * (mid - tau[k])
            radius += abs(mjk) * half
        if centre - radius < F[alo + j] or centre + radius > F[ahi + j]:
            rows = 2
            break
    I[Slot.ROWS] = rows
    for i in range(n):
        acc = 0.0
        for k in range(i + 1):
            acc += Li[i, k] * h[k]
        out[i] = pt[i] - acc  # y_T (out is scratch until the solve)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += H[i, j] * out[j]
        g[i] = -acc
    for i in range(n):  # box rows: L y ∈ [τ_lo − h, τ_hi − h]; acceleration rows: L⁻ᵀ y ∈ [a_lo, a_hi]
        norm = 0.0
        for k in range(i + 1):
            norm += L[i, k] * L[i, k]
        norm = np.sqrt(norm)
        for k in range(n):
            C[i, k] = L[i, k] / norm
        lo_out[i] = max((F[blo + i] - h[i]) / norm, -1e20)
        hi_out[i] = min((F[bhi + i] - h[i]) / norm, 1e20)
        norm = 0.0
        for k in range(i, n):
            norm += Li[k, i] * Li[k, i]
        norm = np.sqrt(norm)
        for k in range(n):
            C[n + i, k] = Li[k, i] / norm
        lo_out[n + i] = max(F[alo + i] / norm, -1e20)
        hi_out[n + i] = min(F[ahi + i] / norm, 1e20)
    return 2


@njit(cache=True)
def torque_of(F: np.ndarray, I: np.ndarray, y: np.ndarray, tau: np.ndarray) -> None:  # pragma: no cover - compiled
    """``τ = L y + h_k`` of the last :func:`qp_terms`."""
    n = I[Slot.N]
    f0 = I[Slot.FACTOR]
    L = F[f0 : f0 + n * n].reshape((n, n))
    h = F[f0 + 2 * n * n : f0 + 2 * n * n + n]
    for i in range(n):
        acc = h[i]
        for k in range(i + 1):
            acc += L[i, k] * y[k]
        tau[i] = acc


@njit(cache=True)
def finish_qp(F: np.ndarray, I: np.ndarray, y: np.ndarray, tau: np.ndarray, tol: float) -> int:  # pragma: no cover
    """:func:`torque_of` then :func:`active_set` (with ``τ_law`` from ``LAW``), in one call."""
    torque_of(F, I, y, tau)
    n = I[Slot.N]
    return active_set(F, I, F[I[Slot.LAW] : I[Slot.LAW] + n], tau, tol)


@njit(cache=True)
def active_set(F: np.ndarray, I: np.ndarray, tau_law: np.ndarray, tau: np.ndarray, tol: float) -> int:
    """After the solve: ``tau`` clipped to the box (exactly; a torque within ``tol (10 + |bound|)`` of a bound is put
    on it), each joint's active constraints written to the active set (torque or rate at the box, an acceleration
    bound within ``tol (10 + |q̈|)`` of ``q̈``, :data:`LimitBit.RELAXED` where ``q̈`` is past its bound by more), the
    last torque becomes ``tau``. Returns the OR of the joints' bits."""
    n = I[Slot.N]
    Li = F[I[Slot.FACTOR] + n * n : I[Slot.FACTOR] + 2 * n * n].reshape((n, n))
    w = F[I[Slot.SCRATCH] : I[Slot.SCRATCH] + n]
    blo, bhi, tlo, thi = I[Slot.BOX_LO], I[Slot.BOX_HI], I[Slot.TAU_LO], I[Slot.TAU_HI]
    alo, ahi, slo, shi = I[Slot.A_LO], I[Slot.A_HI], I[Slot.SOURCE_LO], I[Slot.SOURCE_HI]
    ddq, prev, active = I[Slot.DDQ], I[Slot.PREV], I[Slot.ACTIVE]
    every = 0
    for j in range(n):
        bits = 0
        x, lo, hi = tau[j], F[blo + j], F[bhi + j]
        if x <= lo + tol * (10.0 + abs(lo)):
            x = lo
            bits |= _TORQUE if lo == F[tlo + j] else _RATE
        elif x >= hi - tol * (10.0 + abs(hi)):
            x = hi
            bits |= _TORQUE if hi == F[thi + j] else _RATE
        tau[j] = x
        I[active + j] = bits
    for i in range(n):  # w = L⁻¹ (τ − τ_law); q̈ = q̈_law + L⁻ᵀ w
        acc = 0.0
        for k in range(i + 1):
            acc += Li[i, k] * (tau[k] - tau_law[k])
        w[i] = acc
    for j in range(n):
        a = F[ddq + j]
        for k in range(j, n):
            a += Li[k, j] * w[k]
        lo, hi = F[alo + j], F[ahi + j]
        span = tol * (10.0 + abs(a))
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
