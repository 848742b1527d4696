"""A frame's placement, Jacobian and classical acceleration from its parent joint's Pinocchio buffers."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def frame_terms(
    Ri: np.ndarray,
    pi: np.ndarray,
    vi: np.ndarray,
    agf: np.ndarray,
    Jw: np.ndarray,
    mask: np.ndarray,
    Rif: np.ndarray,
    pif: np.ndarray,
    g: np.ndarray,
    R: np.ndarray,
    p: np.ndarray,
    J6: np.ndarray,
    a6: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r"""A frame's placement, ``LOCAL_WORLD_ALIGNED`` Jacobian and classical acceleration at ``q̈ = 0``.

    From its parent joint ``i`` (placement ``(R_i, p_i)``, local velocity
    ``v_i = (ν, ω)``, the RNEA's ``a_gf,i = a_i − X_i⁻¹ g``) and the frame's
    placement ``(R_if, p_if)`` in the joint:

    .. math::
        R = R_i R_{if},\quad p = p_i + R_i p_{if},\quad
        J = \begin{bmatrix} J_{O} + [J_\omega]^\times{}^{\!\top}\! p \\ J_\omega\end{bmatrix}
        \text{ (support columns of the world } J_O\text{: } v_p = v_O + \omega\times p) \\
        a = R_i\big(a_i + \dot\omega\times p_{if} + \omega\times(\nu + \omega\times p_{if})\big),
        \quad a_i = a_{gf,i} + R_i^\top g,\qquad \dot\omega_{world} = R_i\dot\omega
    """
    for r in range(3):
        acc = pi[r]
        for k in range(3):
            acc += Ri[r, k] * pif[k]
        p[r] = acc
        for c in range(3):
            s = 0.0
            for k in range(3):
                s += Ri[r, k] * Rif[k, c]
            R[r, c] = s
    for k in range(Jw.shape[1]):
        if mask[k]:
            wx, wy, wz = Jw[3, k], Jw[4, k], Jw[5, k]
            J6[0, k] = Jw[0, k] + wy * p[2] - wz * p[1]
            J6[1, k] = Jw[1, k] + wz * p[0] - wx * p[2]
            J6[2, k] = Jw[2, k] + wx * p[1] - wy * p[0]
            J6[3, k], J6[4, k], J6[5, k] = wx, wy, wz
        else:
            for r in range(6):
                J6[r, k] = 0.0
    nx, ny, nz, ox, oy, oz = vi[0], vi[1], vi[2], vi[3], vi[4], vi[5]
    ax, ay, az = agf[0], agf[1], agf[2]
    for k in range(3):  # a_i = a_gf + R_iᵀ g
        ax += Ri[k, 0] * g[k]
        ay += Ri[k, 1] * g[k]
        az += Ri[k, 2] * g[k]
    dx, dy, dz = agf[3], agf[4], agf[5]
    px, py, pz = pif[0], pif[1], pif[2]
    # velocity of the frame's origin in joint coordinates: ν + ω × p_if
    ux, uy, uz = nx + oy * pz - oz * py, ny + oz * px - ox * pz, nz + ox * py - oy * px
    bx = ax + dy * pz - dz * py + oy * uz - oz * uy
    by = ay + dz * px - dx * pz + oz * ux - ox * uz
    bz = az + dx * py - dy * px + ox * uy - oy * ux
    for r in range(3):
        a6[r] = Ri[r, 0] * bx + Ri[r, 1] * by + Ri[r, 2] * bz
        a6[3 + r] = Ri[r, 0] * dx + Ri[r, 1] * dy + Ri[r, 2] * dz


@njit(cache=True)
def point_jacobian(J6: np.ndarray, R: np.ndarray, offset: np.ndarray, Jc: np.ndarray) -> None:  # pragma: no cover
    """World-aligned Jacobian of the point at ``offset`` in the frame: ``J_c = J_lin − [R o]_× J_ω`` (v + ω × r)."""
    rx = R[0, 0] * offset[0] + R[0, 1] * offset[1] + R[0, 2] * offset[2]
    ry = R[1, 0] * offset[0] + R[1, 1] * offset[1] + R[1, 2] * offset[2]
    rz = R[2, 0] * offset[0] + R[2, 1] * offset[1] + R[2, 2] * offset[2]
    for k in range(J6.shape[1]):
        wx, wy, wz = J6[3, k], J6[4, k], J6[5, k]
        Jc[0, k] = J6[0, k] + wy * rz - wz * ry
        Jc[1, k] = J6[1, k] + wz * rx - wx * rz
        Jc[2, k] = J6[2, k] + wx * ry - wy * rx
