r"""The plant's forward dynamics compiled: Featherstone's articulated-body algorithm in the world frame.

``q̈ = M(q)⁻¹ (τ − h(q, q̇))`` in three passes over the joints (Featherstone, *Rigid Body Dynamics
Algorithms*, 2008, Table 7.1), every quantity expressed in the world frame at its origin, as
``pin.aba(model, data, q, v, τ, pin.Convention.WORLD)``; spatial vectors are (linear, angular), as in Pinocchio.

1. Root to tip: ``⁰M_i = ⁰M_λ · M_λi · exp(S q_i)``, ``S_i = ⁰M_i · S`` (revolute about the world axis
   ``w`` through ``p_i``: ``S_i = (p_i × w, w)``; prismatic: ``(w, 0)``), ``v_i = v_λ + S_i q̇_i``,
   ``c_i = v_i × S_i q̇_i``, ``I^A_i = Y_i`` (the body's inertia in the world frame) and
   ``p^A_i = v_i ×* Y_i v_i``.
2. Tip to root: ``U_i = I^A_i S_i``, ``D_i = S_iᵀ U_i + armature_i``, ``u_i = τ_i − S_iᵀ p^A_i``, and the
   parent takes ``I^a = I^A_i − U_i D_i⁻¹ U_iᵀ`` and ``p^a = p^A_i + I^a c_i + U_i D_i⁻¹ u_i``
   (no change of frame: both are already in the world frame).
3. Root to tip: ``a'_i = a_λ + c_i`` (``a_0 = −g``), ``q̈_i = D_i⁻¹ (u_i − U_iᵀ a'_i)``,
   ``a_i = a'_i + S_i q̈_i``.

It knows 1-DoF revolute and prismatic joints (:class:`~robust_ts.kernels.abi.JointKind`); a plant with any
other joint keeps ``pin.aba`` (:class:`~robust_ts.plants.pinocchio.PinocchioSubstepper`). The two agree to
round-off on every shipped arm (``tests/test_aba.py``). It exists because four ``pin.aba`` calls from Python
per RK4 substep cost more in the crossing than in the arithmetic; the whole substep is one compiled call.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from robust_ts.kernels.abi import BodyColumn, BodyInt, BodyWork
from robust_ts.kernels.kinematics import joint_placement, motion_subspace, world_inertia, world_placement


@njit(cache=True, inline="always")
def _world_inertia(w: np.ndarray, body: np.ndarray) -> tuple[float, ...]:  # pragma: no cover
    """The body's spatial inertia at the world origin (:func:`~robust_ts.kernels.kinematics.world_inertia`) into
    ``I^A`` (row-major 6×6); returns ``(m, m c, the lower-right block's 6 entries)`` for ``Y v``."""
    IA = BodyWork.IA
    m, mx, my, mz, b00, b01, b02, b11, b12, b22 = world_inertia(w, body)
    Y = (m, 0.0, 0.0, 0.0, mz, -my,
         0.0, m, 0.0, -mz, 0.0, mx,
         0.0, 0.0, m, my, -mx, 0.0,
         0.0, -mz, my, b00, b01, b02,
         mz, 0.0, -mx, b01, b11, b12,
         -my, mx, 0.0, b02, b12, b22)  # fmt: skip
    for e in range(36):
        w[IA + e] = Y[e]
    return m, mx, my, mz, b00, b01, b02, b11, b12, b22


@njit(cache=True, inline="always")
def _root_to_tip(
    bodies: np.ndarray, ints: np.ndarray, W: np.ndarray, q: np.ndarray, v: np.ndarray
) -> None:  # pragma: no cover - compiled
    """Pass 1: placements, motion subspaces, velocities, bias accelerations, body inertias and bias forces."""
    S, V, C, PA = BodyWork.S, BodyWork.V, BodyWork.C, BodyWork.PA
    for i in range(bodies.shape[0]):
        body, w = bodies[i], W[i]
        parent, kind, k = ints[i, BodyInt.PARENT], ints[i, BodyInt.KIND], ints[i, BodyInt.IDX_V]
        root = parent < 0
        pw = W[0] if root else W[parent]
        world_placement(w, pw, joint_placement(body, kind, q[k]), root)
        s = motion_subspace(w, pw, body, kind, root)
        for e in range(6):
            w[S + e] = s[e]
        qd = v[k]
        x0, x1, x2, x3, x4, x5 = s[0] * qd, s[1] * qd, s[2] * qd, s[3] * qd, s[4] * qd, s[5] * qd
        if root:
            u0 = u1 = u2 = u3 = u4 = u5 = 0.0
        else:
            u0, u1, u2, u3, u4, u5 = pw[V], pw[V + 1], pw[V + 2], pw[V + 3], pw[V + 4], pw[V + 5]
        # c_i = v_λ × (S q̇), motion cross (v, ω) × (v', ω') = (ω × v' + v × ω', ω × ω')
        w[C] = u4 * x2 - u5 * x1 + u1 * x5 - u2 * x4
        w[C + 1] = u5 * x0 - u3 * x2 + u2 * x3 - u0 * x5
        w[C + 2] = u3 * x1 - u4 * x0 + u0 * x4 - u1 * x3
        w[C + 3] = u4 * x5 - u5 * x4
        w[C + 4] = u5 * x3 - u3 * x5
        w[C + 5] = u3 * x4 - u4 * x3
        u0, u1, u2, u3, u4, u5 = u0 + x0, u1 + x1, u2 + x2, u3 + x3, u4 + x4, u5 + x5
        w[V], w[V + 1], w[V + 2], w[V + 3], w[V + 4], w[V + 5] = u0, u1, u2, u3, u4, u5
        m, mx, my, mz, b00, b01, b02, b11, b12, b22 = _world_inertia(w, body)
        # h = Y v, then p^A = v ×* h, force cross (v, ω) ×* (f, n) = (ω × f, ω × n + v × f)
        h0 = m * u0 + mz * u4 - my * u5
        h1 = m * u1 - mz * u3 + mx * u5
        h2 = m * u2 + my * u3 - mx * u4
        h3 = -mz * u1 + my * u2 + b00 * u3 + b01 * u4 + b02 * u5
        h4 = mz * u0 - mx * u2 + b01 * u3 + b11 * u4 + b12 * u5
        h5 = -my * u0 + mx * u1 + b02 * u3 + b12 * u4 + b22 * u5
        w[PA] = u4 * h2 - u5 * h1
        w[PA + 1] = u5 * h0 - u3 * h2
        w[PA + 2] = u3 * h1 - u4 * h0
        w[PA + 3] = u4 * h5 - u5 * h4 + u1 * h2 - u2 * h1
        w[PA + 4] = u5 * h3 - u3 * h5 + u2 * h0 - u0 * h2
        w[PA + 5] = u3 * h4 - u4 * h3 + u0 * h1 - u1 * h0


@njit(cache=True, inline="always")
def _tip_to_root(bodies: np.ndarray, ints: np.ndarray, W: np.ndarray, tau: np.ndarray) -> None:  # pragma: no cover
    """Pass 2: ``U_i``, ``D_i⁻¹``, ``u_i``, and each joint's articulated inertia and bias force into its parent."""
    S, C, IA, PA, U = BodyWork.S, BodyWork.C, BodyWork.IA, BodyWork.PA, BodyWork.U
    for i in range(bodies.shape[0] - 1, -1, -1):
        w = W[i]
        for r in range(6):
            acc = 0.0
            for c in range(6):
                acc += w[IA + 6 * r + c] * w[S + c]
            w[U + r] = acc
        D, Sp = bodies[i, BodyColumn.ARMATURE], 0.0
        for r in range(6):
            D += w[S + r] * w[U + r]
            Sp += w[S + r] * w[PA + r]
        d_inv = 1.0 / D if D != 0.0 else np.inf  # a massless subtree: inf, then NaN, as pin.aba (no exception)
        u = tau[ints[i, BodyInt.IDX_V]] - Sp
        w[BodyWork.D_INV], w[BodyWork.U_BIAS] = d_inv, u
        parent = ints[i, BodyInt.PARENT]
        if parent < 0:
            continue
        pw = W[parent]
        Uc = 0.0
        for r in range(6):
            Uc += w[U + r] * w[C + r]
        coef = d_inv * (u - Uc)  # p^a = p^A + I^A c + U D⁻¹ (u − Uᵀ c)
        for r in range(6):
            ur = w[U + r] * d_inv
            acc = 0.0
            for c in range(6):
                pw[IA + 6 * r + c] += w[IA + 6 * r + c] - ur * w[U + c]
                acc += w[IA + 6 * r + c] * w[C + c]
            pw[PA + r] += w[PA + r] + acc + w[U + r] * coef


@njit(cache=True, inline="always")
def _accelerations(ints: np.ndarray, W: np.ndarray, gravity: np.ndarray, ddq: np.ndarray) -> None:  # pragma: no cover
    """Pass 3: ``a'_i = a_λ + c_i`` (``a_0 = −g``), ``q̈_i = D_i⁻¹ (u_i − U_iᵀ a'_i)``, ``a_i = a'_i + S_i q̈_i``."""
    S, C, U, A = BodyWork.S, BodyWork.C, BodyWork.U, BodyWork.A
    for i in range(ints.shape[0]):
        w, parent = W[i], ints[i, BodyInt.PARENT]
        if parent < 0:
            a = (-gravity[0], -gravity[1], -gravity[2], 0.0, 0.0, 0.0)
        else:
            pw = W[parent]
            a = (pw[A], pw[A + 1], pw[A + 2], pw[A + 3], pw[A + 4], pw[A + 5])
        Ua = 0.0
        for r in range(6):
            w[A + r] = a[r] + w[C + r]
            Ua += w[U + r] * w[A + r]
        qdd = w[BodyWork.D_INV] * (w[BodyWork.U_BIAS] - Ua)
        ddq[ints[i, BodyInt.IDX_V]] = qdd
        for r in range(6):
            w[A + r] += w[S + r] * qdd


#: Floating-point freedoms the pass may take: fused multiply-adds and reassociation (≈17 % faster), never
#: ``nnan``/``ninf``: a NaN state still comes out as NaN for the divergence checks.
_FAST = {"contract", "reassoc", "nsz", "arcp"}


@njit(cache=True, fastmath=_FAST)
def articulated_body_acceleration(
    bodies: np.ndarray,
    ints: np.ndarray,
    gravity: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    W: np.ndarray,
    ddq: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """``ddq ← q̈ = M(q)⁻¹ (τ − C(q, q̇) q̇ − g(q))``: the three passes of the module docstring.

    ``bodies`` (rows: joints, columns :class:`~robust_ts.kernels.abi.BodyColumn`) and ``ints``
    (:class:`~robust_ts.kernels.abi.BodyInt`) describe the model, parents before children
    (:func:`~robust_ts.plants.pinocchio.articulated_model`); ``W`` is the workspace
    (:class:`~robust_ts.kernels.abi.BodyWork` columns); ``gravity`` is ``model.gravity.linear``.
    """
    _root_to_tip(bodies, ints, W, q, v)
    _tip_to_root(bodies, ints, W, tau)
    _accelerations(ints, W, gravity, ddq)
