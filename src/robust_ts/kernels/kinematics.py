r"""The known model's kinematics and joint-space inertia compiled, as ``pin.crba(model, data, q, WORLD)`` leaves them.

For 1-DoF revolute (continuous too) and prismatic joints (:class:`~robust_ts.kernels.abi.JointKind`), every
quantity in the world frame at its origin, spatial vectors (linear, angular) as in Pinocchio:

1. Root to tip: ``⁰M_i = ⁰M_λ · M_λi · exp(S q_i)`` (:func:`joint_placement`, :func:`world_placement`), the
   motion subspace ``S_i = (p_i × w_i, w_i)`` of a rotation about the world axis ``w_i`` through ``p_i`` (``(w_i,
   0)`` for a translation, :func:`motion_subspace`), the column ``i`` of ``data.J``; the body's spatial inertia
   ``Y_i`` at the origin (:func:`world_inertia`).
2. Tip to root (Featherstone, *Rigid Body Dynamics Algorithms*, 2008, Table 6.2, in the world frame, where a
   composite inertia needs no change of frame): ``I^c_i = Y_i + Σ_children I^c_j``, ``F_i = I^c_i S_i``,
   ``M_ii = S_iᵀ F_i + armature_i`` and ``M_ji = M_ij = S_jᵀ F_i`` for every ancestor ``j``.

:func:`joint_space_inertia` writes what ``pin.crba`` leaves in ``data.oMi``, ``data.J`` and ``data.M`` (both
triangles) into the step's own fields (the placements into the joint state's rows,
:data:`~robust_ts.kernels.abi.JOINT_ROW`), so that the control step needs no ``pin.crba`` call from Python: that
crossing costs more than the arithmetic (0.83–1.0 µs from Python against 0.35–0.5 µs here for the Panda). The
plant's articulated-body pass (:mod:`~robust_ts.kernels.aba`) shares the placements, axes and inertias.
``tests/test_kinematics.py`` checks all three against ``pin.crba`` on every model of ``tests/dynamics_models.py``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from robust_ts.kernels.abi import JOINT_STATE_WIDTH, BodyColumn, BodyWork, JointColumn, JointKind, JointState
from robust_ts.kernels.layout import Layout

#: A row of :func:`joint_space_inertia`'s scratch: the joint's placement (``R`` row-major, ``p``, where the
#: articulated-body workspace holds them, :attr:`BodyWork.R` and :attr:`BodyWork.P`), then its composite inertia
#: ``(m, m c, B)``; :data:`COMPOSITE` is where that starts and :data:`WORK_WIDTH` the row's width.
KINEMATICS_ROW = Layout("kinematics scratch row", [("rotation", (3, 3)), ("translation", 3), ("composite", 10)])
COMPOSITE, WORK_WIDTH = KINEMATICS_ROW.offset("composite"), KINEMATICS_ROW.size
if (KINEMATICS_ROW.offset("rotation"), KINEMATICS_ROW.offset("translation")) != (BodyWork.R, BodyWork.P):
    raise ImportError("robust_ts.kernels.kinematics: KINEMATICS_ROW and abi.BodyWork disagree")  # pragma: no cover


@njit(cache=True, inline="always")
def joint_placement(body: np.ndarray, kind: int, q: float) -> tuple[float, ...]:  # pragma: no cover
    """``M_λi · exp(S q)``: the joint frame in its parent's, as ``(R row-major (9), p (3))``
    (:class:`~robust_ts.kernels.abi.BodyColumn`: :func:`rotated_placement` at ``cos q, sin q``, or a shift along
    ``R_λi a``)."""
    if kind == JointKind.REVOLUTE:
        return rotated_placement(body, np.cos(q), np.sin(q))
    return shifted_placement(body, q)


@njit(cache=True, inline="always")
def shifted_placement(body: np.ndarray, x: float) -> tuple[float, ...]:  # pragma: no cover - compiled
    """A prismatic joint's frame in its parent's at the offset ``x``: ``R_λi``, ``p_λi + x R_λi a``."""
    B0, P, A = BodyColumn.B0, BodyColumn.P, BodyColumn.PARENT_AXIS
    return (body[B0], body[B0 + 1], body[B0 + 2], body[B0 + 3], body[B0 + 4], body[B0 + 5],
            body[B0 + 6], body[B0 + 7], body[B0 + 8],
            body[P] + x * body[A], body[P + 1] + x * body[A + 1], body[P + 2] + x * body[A + 2])  # fmt: skip


@njit(cache=True, inline="always")
def rotated_placement(body: np.ndarray, c: float, s: float) -> tuple[float, ...]:  # pragma: no cover - compiled
    """A revolute joint's frame in its parent's at ``(cos θ, sin θ) = (c, s)``: ``B₂ + c B₀ + s B₁``, ``p_λi``."""
    B0, B1, B2, P = BodyColumn.B0, BodyColumn.B1, BodyColumn.B2, BodyColumn.P
    return (body[B2] + c * body[B0] + s * body[B1], body[B2 + 1] + c * body[B0 + 1] + s * body[B1 + 1],
                body[B2 + 2] + c * body[B0 + 2] + s * body[B1 + 2], body[B2 + 3] + c * body[B0 + 3] + s * body[B1 + 3],
                body[B2 + 4] + c * body[B0 + 4] + s * body[B1 + 4], body[B2 + 5] + c * body[B0 + 5] + s * body[B1 + 5],
                body[B2 + 6] + c * body[B0 + 6] + s * body[B1 + 6], body[B2 + 7] + c * body[B0 + 7] + s * body[B1 + 7],
                body[B2 + 8] + c * body[B0 + 8] + s * body[B1 + 8], body[P], body[P + 1], body[P + 2])  # fmt: skip


@njit(cache=True, inline="always")
def world_placement(w: np.ndarray, parent: np.ndarray, L: tuple[float, ...], root: bool) -> None:  # pragma: no cover
    """``⁰M_i = ⁰M_λ · L`` into the row ``w`` (``R`` row-major at :attr:`BodyWork.R`, ``p`` at :attr:`BodyWork.P`)
    from the parent's row (``root``: ``⁰M_i = L``)."""
    R, P = BodyWork.R, BodyWork.P
    if root:
        for e in range(12):
            w[R + e] = L[e]
        return
    for r in range(3):
        x0, x1, x2 = parent[R + 3 * r], parent[R + 3 * r + 1], parent[R + 3 * r + 2]
        w[R + 3 * r] = x0 * L[0] + x1 * L[3] + x2 * L[6]
        w[R + 3 * r + 1] = x0 * L[1] + x1 * L[4] + x2 * L[7]
        w[R + 3 * r + 2] = x0 * L[2] + x1 * L[5] + x2 * L[8]
        w[P + r] = parent[P + r] + x0 * L[9] + x1 * L[10] + x2 * L[11]


@njit(cache=True, inline="always")
def motion_subspace(
    w: np.ndarray, parent: np.ndarray, body: np.ndarray, kind: int, root: bool
) -> tuple[float, float, float, float, float, float]:  # pragma: no cover - compiled
    """``S_i`` in the world frame at its origin, from the joint's row ``w`` and its parent's: the axis
    ``w_i = ⁰R_λ (R_λi a)`` (a rotation about ``a`` leaves ``a`` where it is), ``(p_i × w_i, w_i)`` for a rotation
    about it through the joint's origin ``p_i``, ``(w_i, 0)`` for a translation along it (``root``: ``⁰R_λ = I``)."""
    a, R, P = BodyColumn.PARENT_AXIS, BodyWork.R, BodyWork.P
    a0, a1, a2 = body[a], body[a + 1], body[a + 2]
    if root:
        w0, w1, w2 = a0, a1, a2
    else:
        w0 = parent[R] * a0 + parent[R + 1] * a1 + parent[R + 2] * a2
        w1 = parent[R + 3] * a0 + parent[R + 4] * a1 + parent[R + 5] * a2
        w2 = parent[R + 6] * a0 + parent[R + 7] * a1 + parent[R + 8] * a2
    if kind == JointKind.REVOLUTE:
        px, py, pz = w[P], w[P + 1], w[P + 2]
        return py * w2 - pz * w1, pz * w0 - px * w2, px * w1 - py * w0, w0, w1, w2
    return w0, w1, w2, 0.0, 0.0, 0.0


@njit(cache=True, inline="always")
def world_inertia(w: np.ndarray, body: np.ndarray) -> tuple[float, ...]:  # pragma: no cover - compiled
    """The body's spatial inertia at the world origin ``Y = [[m 1, −m [c]×], [m [c]×, R I_c Rᵀ − m [c]×[c]×]]``
    (``c`` the world centre of mass, ``⁰M_i`` from the joint's row ``w``), as ``(m, m c (3), the lower-right
    block's upper triangle b₀₀, b₀₁, b₀₂, b₁₁, b₁₂, b₂₂)``."""
    R, P = BodyWork.R, BodyWork.P
    m, L, I = body[BodyColumn.MASS], BodyColumn.LEVER, BodyColumn.INERTIA
    l0, l1, l2 = body[L], body[L + 1], body[L + 2]
    cx = w[P] + w[R] * l0 + w[R + 1] * l1 + w[R + 2] * l2
    cy = w[P + 1] + w[R + 3] * l0 + w[R + 4] * l1 + w[R + 5] * l2
    cz = w[P + 2] + w[R + 6] * l0 + w[R + 7] * l1 + w[R + 8] * l2
    # T = R I_c, then R I_c Rᵀ = T Rᵀ (its upper triangle)
    T = (w[R] * body[I] + w[R + 1] * body[I + 3] + w[R + 2] * body[I + 6],
         w[R] * body[I + 1] + w[R + 1] * body[I + 4] + w[R + 2] * body[I + 7],
         w[R] * body[I + 2] + w[R + 1] * body[I + 5] + w[R + 2] * body[I + 8],
         w[R + 3] * body[I] + w[R + 4] * body[I + 3] + w[R + 5] * body[I + 6],
         w[R + 3] * body[I + 1] + w[R + 4] * body[I + 4] + w[R + 5] * body[I + 7],
         w[R + 3] * body[I + 2] + w[R + 4] * body[I + 5] + w[R + 5] * body[I + 8],
         w[R + 6] * body[I] + w[R + 7] * body[I + 3] + w[R + 8] * body[I + 6],
         w[R + 6] * body[I + 1] + w[R + 7] * body[I + 4] + w[R + 8] * body[I + 7],
         w[R + 6] * body[I + 2] + w[R + 7] * body[I + 5] + w[R + 8] * body[I + 8])  # fmt: skip
    mx, my, mz = m * cx, m * cy, m * cz
    b00 = T[0] * w[R] + T[1] * w[R + 1] + T[2] * w[R + 2] + my * cy + mz * cz
    b01 = T[0] * w[R + 3] + T[1] * w[R + 4] + T[2] * w[R + 5] - mx * cy
    b02 = T[0] * w[R + 6] + T[1] * w[R + 7] + T[2] * w[R + 8] - mx * cz
    b11 = T[3] * w[R + 3] + T[4] * w[R + 4] + T[5] * w[R + 5] + mx * cx + mz * cz
    b12 = T[3] * w[R + 6] + T[4] * w[R + 7] + T[5] * w[R + 8] - my * cz
    b22 = T[6] * w[R + 6] + T[7] * w[R + 7] + T[8] * w[R + 8] + mx * cx + my * cy
    return m, mx, my, mz, b00, b01, b02, b11, b12, b22


@njit(cache=True)
def joint_space_inertia(
    q: np.ndarray,
    bodies: np.ndarray,
    joints: np.ndarray,
    W: np.ndarray,
    J: np.ndarray,
    M: np.ndarray,
    state: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r"""The placements ``⁰M_i``, ``J`` (world) and ``M`` (both triangles) at ``q``: the two passes of the module.

    Args:
        q: Pinocchio's configuration (a continuous joint's ``(cos θ, sin θ)``).
        bodies: The joints' rows of :class:`~robust_ts.kernels.abi.BodyColumn` (placement, axis, inertia,
            armature), parents first.
        joints: The joint table (:class:`~robust_ts.kernels.abi.JointColumn`): parent (0: the universe), velocity
            and configuration index, the kind and whether continuous.
        W: Scratch, ``(nb, WORK_WIDTH)``: each joint's placement (as the articulated-body workspace holds it) and
            composite inertia ``(m, m c, B)`` (at :data:`COMPOSITE`).
        J, M: The world joint Jacobians (6 × nv) and the joint-space inertia (nv × nv), written.
        state: The joint state (nb × ``JOINT_STATE_WIDTH``): each row's placement (``R_i`` row-major, ``p_i``) written.
    """
    nb = bodies.shape[0]
    if (joints.shape[0] != nb or W.shape[0] != nb or W.shape[1] < WORK_WIDTH or state.shape[0] != nb
            or state.shape[1] != JOINT_STATE_WIDTH):  # fmt: skip
        raise ValueError("joint_space_inertia: the joint table, scratch and joint state must have a row per joint")
    RI, PI = JointState.ROTATION, JointState.TRANSLATION
    R, P, C = BodyWork.R, BodyWork.P, COMPOSITE
    for i in range(nb):
        body, kind, w = bodies[i], joints[i, JointColumn.KIND], W[i]
        parent = joints[i, JointColumn.PARENT] - 1
        root = parent < 0
        pw = W[0] if root else W[parent]
        k, iq = joints[i, JointColumn.VELOCITY], joints[i, JointColumn.CONFIG]
        x = q[iq]
        if kind == JointKind.REVOLUTE:
            unbounded = joints[i, JointColumn.UNBOUNDED] != 0  # q = (cos θ, sin θ)
            L = rotated_placement(body, x if unbounded else np.cos(x), q[iq + 1] if unbounded else np.sin(x))
        else:
            L = shifted_placement(body, x)
        world_placement(w, pw, L, root)
        st = state[i]
        for e in range(9):
            st[RI + e] = w[R + e]
        for r in range(3):
            st[PI + r] = w[P + r]
        s = motion_subspace(w, pw, body, kind, root)
        for r in range(6):
            J[r, k] = s[r]
        y = world_inertia(w, body)
        for r in range(10):
            w[C + r] = y[r]
    for i in range(nb - 1, -1, -1):
        c = W[i]
        k = joints[i, JointColumn.VELOCITY]
        m, mx, my, mz = c[C], c[C + 1], c[C + 2], c[C + 3]
        s0, s1, s2, s3, s4, s5 = J[0, k], J[1, k], J[2, k], J[3, k], J[4, k], J[5, k]
        # F = I^c S: linear m s_lin + s_ang × (m c), angular (m c) × s_lin + B s_ang
        f0 = m * s0 + s4 * mz - s5 * my
        f1 = m * s1 + s5 * mx - s3 * mz
        f2 = m * s2 + s3 * my - s4 * mx
        f3 = my * s2 - mz * s1 + c[C + 4] * s3 + c[C + 5] * s4 + c[C + 6] * s5
        f4 = mz * s0 - mx * s2 + c[C + 5] * s3 + c[C + 7] * s4 + c[C + 8] * s5
        f5 = mx * s1 - my * s0 + c[C + 6] * s3 + c[C + 8] * s4 + c[C + 9] * s5
        M[k, k] = s0 * f0 + s1 * f1 + s2 * f2 + s3 * f3 + s4 * f4 + s5 * f5 + bodies[i, BodyColumn.ARMATURE]
        j = joints[i, JointColumn.PARENT] - 1
        while j >= 0:
            kj = joints[j, JointColumn.VELOCITY]
            Mjk = J[0, kj] * f0 + J[1, kj] * f1 + J[2, kj] * f2 + J[3, kj] * f3 + J[4, kj] * f4 + J[5, kj] * f5
            M[kj, k] = Mjk
            M[k, kj] = Mjk
            j = joints[j, JointColumn.PARENT] - 1
        parent = joints[i, JointColumn.PARENT] - 1
        if parent >= 0:
            pc = W[parent]
            for r in range(10):
                pc[C + r] += c[C + r]
