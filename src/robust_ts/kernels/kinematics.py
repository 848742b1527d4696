r"""The known model's kinematics and joint-space inertia compiled, as ``pin.crba(model, data, q, WORLD)`` leaves them.

For 1-DoF revolute (continuous too) and prismatic joints (:class:`~robust_ts.kernels.abi.JointKind`), every
quantity in the world
frame at its origin, spatial vectors (linear, angular) as in Pinocchio:

1. Root to tip: ``⁰M_i = ⁰M_λ · M_λi · exp(S q_i)`` (:func:`joint_placement`, :func:`compose_placement`), the
   motion subspace ``S_i = (p_i × w_i, w_i)`` of a rotation about the world axis ``w_i`` through ``p_i`` (``(w_i,
   0)`` for a translation, :func:`motion_subspace`), the column ``i`` of ``data.J``; the body's spatial inertia
   ``Y_i`` at the origin (:func:`world_inertia`).
2. Tip to root (Featherstone, *Rigid Body Dynamics Algorithms*, 2008, Table 6.2, in the world frame, where a
   composite inertia needs no change of frame): ``I^c_i = Y_i + Σ_children I^c_j``, ``F_i = I^c_i S_i``,
   ``M_ii = S_iᵀ F_i + armature_i`` and ``M_ji = M_ij = S_jᵀ F_i`` for every ancestor ``j``.

:func:`joint_space_inertia` writes ``data.oMi``, ``data.J`` and ``data.M`` (both triangles) where Pinocchio keeps
them, so that the control step needs no ``pin.crba`` call from Python: that crossing costs more than the
arithmetic (about 0.8 µs against 0.3 µs here for the Panda). The plant's articulated-body pass
(:mod:`~robust_ts.kernels.aba`) shares the placements, axes and inertias. ``tests/test_kinematics.py`` checks all
three against ``pin.crba`` on every model of ``tests/dynamics_models.py``.
"""

from __future__ import annotations

import numpy as np
from numba import carray, farray, njit

from robust_ts.kernels.abi import BodyColumn, JointColumn, JointKind
from robust_ts.kernels.pointers import as_pointer

#: Floats per joint of :func:`joint_space_inertia`'s scratch: the composite inertia ``(m, m c, B)`` (10).
COMPOSITE_SIZE = 10


@njit(cache=True, inline="always")
def joint_placement(body: np.ndarray, kind: int, q: float) -> tuple[float, ...]:  # pragma: no cover
    """``M_λi · exp(S q)``: the joint frame in its parent's, as ``(R row-major (9), p (3))``
    (:class:`~robust_ts.kernels.abi.BodyColumn`: :func:`rotated_placement` at ``cos q, sin q``, or a shift along
    ``R_λi a``)."""
    B0, P, A = BodyColumn.B0, BodyColumn.P, BodyColumn.PARENT_AXIS
    if kind == JointKind.REVOLUTE:
        return rotated_placement(body, np.cos(q), np.sin(q))
    return (body[B0], body[B0 + 1], body[B0 + 2], body[B0 + 3], body[B0 + 4], body[B0 + 5],
            body[B0 + 6], body[B0 + 7], body[B0 + 8],
            body[P] + q * body[A], body[P + 1] + q * body[A + 1], body[P + 2] + q * body[A + 2])  # fmt: skip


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
def compose_placement(parent: tuple[float, ...], L: tuple[float, ...]) -> tuple[float, ...]:  # pragma: no cover
    """``⁰M_i = ⁰M_λ · L``, both as ``(R row-major (9), p (3))``."""
    out = (
        parent[0] * L[0] + parent[1] * L[3] + parent[2] * L[6],
        parent[0] * L[1] + parent[1] * L[4] + parent[2] * L[7],
        parent[0] * L[2] + parent[1] * L[5] + parent[2] * L[8],
        parent[3] * L[0] + parent[4] * L[3] + parent[5] * L[6],
        parent[3] * L[1] + parent[4] * L[4] + parent[5] * L[7],
        parent[3] * L[2] + parent[4] * L[5] + parent[5] * L[8],
        parent[6] * L[0] + parent[7] * L[3] + parent[8] * L[6],
        parent[6] * L[1] + parent[7] * L[4] + parent[8] * L[7],
        parent[6] * L[2] + parent[7] * L[5] + parent[8] * L[8],
        parent[9] + parent[0] * L[9] + parent[1] * L[10] + parent[2] * L[11],
        parent[10] + parent[3] * L[9] + parent[4] * L[10] + parent[5] * L[11],
        parent[11] + parent[6] * L[9] + parent[7] * L[10] + parent[8] * L[11],
    )
    return out


@njit(cache=True, inline="always")
def motion_subspace(
    parent: tuple[float, ...], body: np.ndarray, kind: int, p: tuple[float, ...], root: bool
) -> tuple[float, float, float, float, float, float]:  # pragma: no cover - compiled
    """``S_i`` in the world frame at its origin: the axis ``w = ⁰R_λ (R_λi a)`` (a rotation about ``a`` leaves ``a``
    where it is), ``(p × w, w)`` for a rotation about it through the joint's origin ``p``, ``(w, 0)`` for a
    translation along it (``root``: ``⁰R_λ = I``)."""
    a = BodyColumn.PARENT_AXIS
    a0, a1, a2 = body[a], body[a + 1], body[a + 2]
    if root:
        w0, w1, w2 = a0, a1, a2
    else:
        w0 = parent[0] * a0 + parent[1] * a1 + parent[2] * a2
        w1 = parent[3] * a0 + parent[4] * a1 + parent[5] * a2
        w2 = parent[6] * a0 + parent[7] * a1 + parent[8] * a2
    if kind == JointKind.REVOLUTE:
        return p[1] * w2 - p[2] * w1, p[2] * w0 - p[0] * w2, p[0] * w1 - p[1] * w0, w0, w1, w2
    return w0, w1, w2, 0.0, 0.0, 0.0


@njit(cache=True, inline="always")
def world_inertia(M: tuple[float, ...], body: np.ndarray) -> tuple[float, ...]:  # pragma: no cover - compiled
    """The body's spatial inertia at the world origin ``Y = [[m 1, −m [c]×], [m [c]×, R I_c Rᵀ − m [c]×[c]×]]``
    (``c`` the world centre of mass, ``M = ⁰M_i``), as ``(m, m c (3), the lower-right block's upper triangle
    b₀₀, b₀₁, b₀₂, b₁₁, b₁₂, b₂₂)``."""
    m, L, I = body[BodyColumn.MASS], BodyColumn.LEVER, BodyColumn.INERTIA
    l0, l1, l2 = body[L], body[L + 1], body[L + 2]
    cx = M[9] + M[0] * l0 + M[1] * l1 + M[2] * l2
    cy = M[10] + M[3] * l0 + M[4] * l1 + M[5] * l2
    cz = M[11] + M[6] * l0 + M[7] * l1 + M[8] * l2
    # T = R I_c, then R I_c Rᵀ = T Rᵀ (its upper triangle)
    T = (M[0] * body[I] + M[1] * body[I + 3] + M[2] * body[I + 6],
         M[0] * body[I + 1] + M[1] * body[I + 4] + M[2] * body[I + 7],
         M[0] * body[I + 2] + M[1] * body[I + 5] + M[2] * body[I + 8],
         M[3] * body[I] + M[4] * body[I + 3] + M[5] * body[I + 6],
         M[3] * body[I + 1] + M[4] * body[I + 4] + M[5] * body[I + 7],
         M[3] * body[I + 2] + M[4] * body[I + 5] + M[5] * body[I + 8],
         M[6] * body[I] + M[7] * body[I + 3] + M[8] * body[I + 6],
         M[6] * body[I + 1] + M[7] * body[I + 4] + M[8] * body[I + 7],
         M[6] * body[I + 2] + M[7] * body[I + 5] + M[8] * body[I + 8])  # fmt: skip
    mx, my, mz = m * cx, m * cy, m * cz
    b00 = T[0] * M[0] + T[1] * M[1] + T[2] * M[2] + my * cy + mz * cz
    b01 = T[0] * M[3] + T[1] * M[4] + T[2] * M[5] - mx * cy
    b02 = T[0] * M[6] + T[1] * M[7] + T[2] * M[8] - mx * cz
    b11 = T[3] * M[3] + T[4] * M[4] + T[5] * M[5] + mx * cx + mz * cz
    b12 = T[3] * M[6] + T[4] * M[7] + T[5] * M[8] - my * cz
    b22 = T[6] * M[6] + T[7] * M[7] + T[8] * M[8] + mx * cx + my * cy
    return m, mx, my, mz, b00, b01, b02, b11, b12, b22


@njit(cache=True, inline="always")
def _read_placement(rotation: int, translation: int) -> tuple[float, ...]:  # pragma: no cover - compiled
    """A ``data.oMi`` (column-major rotation, translation) as ``(R row-major (9), p (3))``."""
    R = farray(as_pointer(rotation), (3, 3))
    p = carray(as_pointer(translation), (3,))
    return (R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2], R[2, 0], R[2, 1], R[2, 2], p[0], p[1], p[2])


@njit(cache=True)
def joint_space_inertia(
    q: np.ndarray, bodies: np.ndarray, joints: np.ndarray, Ic: np.ndarray, J: np.ndarray, M: np.ndarray
) -> None:  # pragma: no cover - compiled
    r"""``data.oMi``, ``data.J`` (world) and ``data.M`` (both triangles) at ``q``: the two passes of the module.

    Args:
        q: Pinocchio's configuration (a continuous joint's ``(cos θ, sin θ)``).
        bodies: The joints' rows of :class:`~robust_ts.kernels.abi.BodyColumn` (placement, axis, inertia,
            armature), parents first.
        joints: The joint table (:class:`~robust_ts.kernels.abi.JointColumn`): parent (0: the universe), velocity
            and configuration index, the addresses of each ``data.oMi`` (written), the kind and whether continuous.
        Ic: Scratch, ``(nb, COMPOSITE_SIZE)``: the composite inertias.
        J, M: ``data.J`` (6 × nv) and ``data.M`` (nv × nv), written.
    """
    nb = bodies.shape[0]
    for i in range(nb):
        body, kind = bodies[i], joints[i, JointColumn.KIND]
        parent = joints[i, JointColumn.PARENT] - 1
        root = parent < 0
        k, iq = joints[i, JointColumn.VELOCITY], joints[i, JointColumn.CONFIG]
        if joints[i, JointColumn.UNBOUNDED] != 0:  # q = (cos θ, sin θ)
            L = rotated_placement(body, q[iq], q[iq + 1])
        else:
            L = joint_placement(body, kind, q[iq])
        if root:
            P = L
            W = L
        else:
            W = _read_placement(joints[parent, JointColumn.ROTATION], joints[parent, JointColumn.TRANSLATION])
            P = compose_placement(W, L)
        R = farray(as_pointer(joints[i, JointColumn.ROTATION]), (3, 3))
        p = carray(as_pointer(joints[i, JointColumn.TRANSLATION]), (3,))
        R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2] = P[0], P[1], P[2], P[3], P[4], P[5]
        R[2, 0], R[2, 1], R[2, 2], p[0], p[1], p[2] = P[6], P[7], P[8], P[9], P[10], P[11]
        s = motion_subspace(W, body, kind, (P[9], P[10], P[11]), root)
        for r in range(6):
            J[r, k] = s[r]
        y = world_inertia(P, body)
        for r in range(COMPOSITE_SIZE):
            Ic[i, r] = y[r]
    for i in range(nb - 1, -1, -1):
        c = Ic[i]
        k = joints[i, JointColumn.VELOCITY]
        m, mx, my, mz = c[0], c[1], c[2], c[3]
        s0, s1, s2, s3, s4, s5 = J[0, k], J[1, k], J[2, k], J[3, k], J[4, k], J[5, k]
        # F = I^c S: linear m s_lin + s_ang × (m c), angular (m c) × s_lin + B s_ang
        f0 = m * s0 + s4 * mz - s5 * my
        f1 = m * s1 + s5 * mx - s3 * mz
        f2 = m * s2 + s3 * my - s4 * mx
        f3 = my * s2 - mz * s1 + c[4] * s3 + c[5] * s4 + c[6] * s5
        f4 = mz * s0 - mx * s2 + c[5] * s3 + c[7] * s4 + c[8] * s5
        f5 = mx * s1 - my * s0 + c[6] * s3 + c[8] * s4 + c[9] * s5
        M[k, k] = s0 * f0 + s1 * f1 + s2 * f2 + s3 * f3 + s4 * f4 + s5 * f5 + bodies[i, BodyColumn.ARMATURE]
        j = joints[i, JointColumn.PARENT] - 1
        while j >= 0:
            kj = joints[j, JointColumn.VELOCITY]
            x = J[0, kj] * f0 + J[1, kj] * f1 + J[2, kj] * f2 + J[3, kj] * f3 + J[4, kj] * f4 + J[5, kj] * f5
            M[kj, k] = x
            M[k, kj] = x
            j = joints[j, JointColumn.PARENT] - 1
        parent = joints[i, JointColumn.PARENT] - 1
        if parent >= 0:
            for r in range(COMPOSITE_SIZE):
                Ic[parent, r] += c[r]
