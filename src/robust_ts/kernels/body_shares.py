r"""What both derived-ρ kernels read and write: their buffers' layouts, the constants of a
:class:`~robust_ts.uncertainty.rho.DerivedRho`, where ``data`` keeps each body's state, and each body's share of the
inverse dynamics.

A body's share ``h_i`` (and its gravity share ``g_i``) needs its joint's placement ``⁰M_i = (R_i, p_i)``, local
velocity ``v_i`` and local acceleration with gravity ``a_gf,i`` (q̈ = 0), and the world joint Jacobians
(:func:`body_shares_into`). They are read from the rows of a joint state (``nb × JOINT_STATE_WIDTH`` floats,
:data:`~robust_ts.kernels.abi.JOINT_ROW`): in the control step its own, which its kinematics and bias forces write
(with each body's wrench, so a share need not form it again); elsewhere copied from ``data`` after
``pin.crba(model, data, q, pin.Convention.WORLD)`` and ``pin.nonLinearEffects(model, data, q, v)``
(:func:`load_joint_state`). The kernels are
:func:`~robust_ts.kernels.derived_rho.derived_rho_kernel` (Eq. 26–27, m = n) and
:func:`~robust_ts.kernels.general_rho.general_rho_kernel` (m ≤ n, a payload).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numba import njit

from robust_ts.kernels.abi import BODY_ROW, JOINT_STATE_WIDTH, JointState
from robust_ts.kernels.layout import Layout
from robust_ts.kernels.pointers import matrix_view

__all__ = [
    "BODY_INERTIA", "BODY_LAYOUT", "BODY_LEVER", "BODY_MASS", "BODY_SIZE", "F_C_M", "F_GRAVITY", "F_HEAD",
    "F_MARGIN", "F_MASS_HI", "F_MASS_LO", "F_PAYLOAD", "F_PAYLOAD_POINT", "GENERAL_SLOTS", "GENERAL_TERMS",
    "I_HEAD", "I_NB", "I_NS", "I_NV", "I_PAYLOAD_BODY", "I_REUSE_PAYLOAD", "I_WRENCH", "OUT_A_U", "OUT_BETA",
    "OUT_INERTIA", "OUT_LAYOUT", "OUT_RHO", "OUT_SIZE", "OUT_XI_C", "OUT_XI_F_T", "OUT_XI_G", "OUT_XI_N", "TERMS",
    "body_shares", "body_shares_into", "derived_rho_constants", "float_layout", "friction_offset",
    "inertia_constants", "inertia_times", "int_layout", "load_joint_state", "world_wrench",
]  # fmt: skip

# ------------------------------------------------------------------------------------------------ layouts
#: The kernel's output ``out``, in the order (and with the names) of :attr:`DerivedRho.last`; :func:`general_rho_kernel`
#: also writes ``ξ_n`` and ``β`` after them.
TERMS = ("A_u", "inertia", "xi_c", "xi_g", "xi_f_t", "rho")
OUT_LAYOUT = Layout("derived rho terms", [(name, 1) for name in (*TERMS, "xi_n", "beta")])
OUT_A_U, OUT_INERTIA, OUT_XI_C, OUT_XI_G, OUT_XI_F_T, OUT_RHO = (OUT_LAYOUT.offset(name) for name in TERMS)
OUT_XI_N, OUT_BETA = OUT_LAYOUT.offset("xi_n"), OUT_LAYOUT.offset("beta")
OUT_SIZE = OUT_LAYOUT.size
#: ... and :func:`general_rho_kernel`'s terms are keyed as :meth:`DerivedRho.general_terms` returns them, in this order.
GENERAL_TERMS = ("A_u", "inertia", "xi_c", "xi_g", "xi_f_t", "xi_n", "beta", "rho")
GENERAL_SLOTS = tuple(OUT_LAYOUT.offset(name) for name in GENERAL_TERMS)

#: One body share's constants (also the control step's bias forces' bodies, :func:`inertia_constants`):
#: :data:`~robust_ts.kernels.abi.BODY_ROW`.
BODY_LAYOUT = BODY_ROW
BODY_MASS, BODY_LEVER, BODY_INERTIA = (BODY_LAYOUT.offset(name) for name in ("mass", "lever", "inertia"))
BODY_SIZE = BODY_LAYOUT.size

#: The head of the float constants ``fc`` (g: the model's gravity, world frame; ``[mass_lo, mass_hi]`` the mass
#: interval, ``payload`` the payload bound ``m_max``, ``payload_point`` the payload point in its parent joint's frame).
_FLOAT_HEAD = [("c_m", 1), ("margin", 1), ("gravity", 3), ("mass_lo", 1), ("mass_hi", 1), ("payload", 1),
               ("payload_point", 3)]  # fmt: skip
#: The head of the int constants ``ic`` (``ns``: shares, nb + 1 with a payload; ``payload_body``: the payload's body,
#: its frame's parent joint − 1, or −1; ``reuse_payload``: 1 if the caller's law bounds the same payload, so that the
#: step hands the kernel its ``λ_min(Φ_up)``, set by the caller; ``wrench``: 1 if the joint state's rows hold each
#: body's wrench, as the control step's bias forces leave them, set by the caller).
_INT_HEAD = [("nv", 1), ("nb", 1), ("ns", 1), ("payload_body", 1), ("reuse_payload", 1), ("wrench", 1)]


def float_layout(ns: int, nv: int) -> Layout:
    """``fc``: the head, one :data:`BODY_LAYOUT` block per share (joints 1..nb, then the payload's unit point mass if
    ``m_max > 0``), then the per-joint bounds ``b_fd``, ``b_fs``, ``b_td`` (nv each)."""
    return Layout("derived rho floats", [*_FLOAT_HEAD, ("bodies", (ns, BODY_SIZE)), ("friction", (3, nv))])


def int_layout(ns: int, nv: int) -> Layout:
    """``ic``: the head, the support masks ``mask[b, k] = 1`` if velocity ``k`` belongs to a joint supporting share
    ``b``'s body (``model.supports``), then each share's extent (1 + its last supporting velocity)."""
    return Layout("derived rho ints", [*_INT_HEAD, ("masks", (ns, nv)), ("extents", ns)], dtype=np.int64)


#: Offsets of the heads' fields (the same for every ``ns`` and ``nv``: the heads come first), which compiled code reads
#: as constants; the fields after the heads are found from ``ns`` and ``nv`` (:func:`friction_offset`).
_FLOATS, _INTS = float_layout(0, 0), int_layout(0, 0)
F_C_M, F_MARGIN, F_GRAVITY, F_MASS_LO, F_MASS_HI, F_PAYLOAD, F_PAYLOAD_POINT = (
    _FLOATS.offset(name) for name, _ in _FLOAT_HEAD
)
F_HEAD = _FLOATS.offset("bodies")
I_NV, I_NB, I_NS, I_PAYLOAD_BODY, I_REUSE_PAYLOAD, I_WRENCH = (_INTS.offset(name) for name, _ in _INT_HEAD)
I_HEAD = _INTS.offset("masks")


def friction_offset(ns: int) -> int:
    """Index in ``fc`` of ``b_fd`` (``b_fs`` and ``b_td`` follow, nv floats each), after ``ns`` share blocks."""
    return float_layout(ns, 0).offset("friction")


# --------------------------------------------------------------------------------------- constant inputs
def derived_rho_constants(rho: Any) -> tuple[np.ndarray, np.ndarray]:
    """The constant inputs ``(fc, ic)`` of :func:`derived_rho_kernel` and :func:`general_rho_kernel` for a
    :class:`~robust_ts.uncertainty.rho.DerivedRho`.

    Args:
        rho: The bound; its ``model`` (the known model) gives the inertias and supports,
            its uncertainty set ``c_M``, the mass interval, the payload and the friction/disturbance bounds.

    Returns:
        ``fc`` (float64): ``[c_M, margin, gravity (3), lo, hi, m_max, payload point (3)]`` (offsets :data:`F_C_M`,
        :data:`F_MARGIN`, :data:`F_GRAVITY`, :data:`F_MASS_LO`, :data:`F_MASS_HI`, :data:`F_PAYLOAD`,
        :data:`F_PAYLOAD_POINT`), then per share ``[mass, lever (3), inertia about the COM (9, row-major)]``
        (:data:`BODY_MASS`, :data:`BODY_LEVER`, :data:`BODY_INERTIA`, stride :data:`BODY_SIZE`; the payload's unit
        point mass last), then ``b_fd, b_fs, b_td`` from :func:`friction_offset`. ``ic`` (int64): ``[nv, nb, ns,
        b_p, reuse, wrench]`` (:data:`I_NV`, :data:`I_NB`, :data:`I_NS`, :data:`I_PAYLOAD_BODY`,
        :data:`I_REUSE_PAYLOAD`, :data:`I_WRENCH`, 0 and 0 here), then the support masks, ns × nv row-major, from
        :data:`I_HEAD`, then the shares' extents (ns).
    """
    import pinocchio as pin

    model = rho.model
    nv, nb = model.nv, model.njoints - 1
    inertias = [model.inertias[b + 1] for b in range(nb)]
    parents = list(range(nb))
    point = np.zeros(3)
    if rho.payload_max > 0:  # a unit point mass at the offset, as a share of the frame's parent body
        frame = model.frames[rho.frame_id]
        unit = frame.placement.act(
            pin.Inertia(1.0, np.asarray(rho.uncertainty.payload_offset, float), np.zeros((3, 3)))
        )
        inertias.append(unit)
        parents.append(frame.parentJoint - 1)
        point = np.asarray(unit.lever, float)
    ns = len(inertias)
    if np.any(model.gravity.angular != 0.0):
        raise ValueError("derived_rho_constants: the model's gravity has an angular part")
    floats, ints = float_layout(ns, nv), int_layout(ns, nv)
    fc, ic = floats.allocate(), ints.allocate()
    f, i = floats.views(fc), ints.views(ic)
    f["c_m"][:] = rho.uncertainty.mass_deviation
    f["margin"][:] = rho.margin
    f["gravity"][:] = model.gravity.linear
    f["mass_lo"][:], f["mass_hi"][:] = rho.uncertainty.mass_lo, rho.uncertainty.mass_hi
    f["payload"][:], f["payload_point"][:] = rho.payload_max, point
    f["bodies"].ravel()[:] = inertia_constants(inertias)
    f["friction"][:] = np.asarray(rho.uncertainty.limits(nv), dtype=float).reshape(3, nv)
    i["nv"][:], i["nb"][:], i["ns"][:] = nv, nb, ns
    i["payload_body"][:] = parents[-1] if ns > nb else -1
    for b, parent in enumerate(parents):
        mask = i["masks"][b]
        for j in model.supports[parent + 1]:
            mask[model.idx_vs[j] : model.idx_vs[j] + model.nvs[j]] = 1
        i["extents"][b] = int(np.flatnonzero(mask)[-1]) + 1 if np.any(mask) else 0
    return fc, ic


def inertia_constants(inertias: Sequence[Any]) -> np.ndarray:
    """``[mass, lever (3), inertia about the COM (9, row-major)]`` of each ``pin.Inertia``, :data:`BODY_SIZE` floats
    apiece (:data:`BODY_MASS`, :data:`BODY_LEVER`, :data:`BODY_INERTIA`): the derived ρ's shares and the control
    step's bias forces (:func:`~robust_ts.kernels.rnea.bias_forces`) read this layout."""
    shares = np.zeros((len(inertias), BODY_SIZE))
    for b, inertia in enumerate(inertias):
        share = BODY_LAYOUT.views(shares[b])
        share["mass"][:] = inertia.mass
        share["lever"][:] = inertia.lever
        share["inertia"][:] = np.asarray(inertia.inertia)
    out = shares.ravel()
    return out


def load_joint_state(model: Any, data: Any, state: np.ndarray, motions: bool = True) -> np.ndarray:
    """Copy ``data``'s placements ``oMi`` (and, with ``motions``, ``v`` and ``a_gf``) of the moving joints into the
    rows of ``state`` (``(nb, JOINT_STATE_WIDTH)``, :data:`~robust_ts.kernels.abi.JOINT_ROW`), as the kernels read
    them; no wrench (``ic[I_WRENCH] = 0``). Returns ``state``."""
    nb = model.njoints - 1
    if state.shape != (nb, JOINT_STATE_WIDTH) or state.dtype != np.float64 or not state.flags.c_contiguous:
        raise ValueError(f"load_joint_state: `state` must be a C-contiguous float64 ({nb}, {JOINT_STATE_WIDTH}) array")
    R, P, V, A = JointState.ROTATION, JointState.TRANSLATION, JointState.VELOCITY, JointState.ACCELERATION
    for b in range(nb):
        placement = data.oMi[b + 1]
        state[b, R : R + 9] = np.asarray(placement.rotation).ravel()
        state[b, P : P + 3] = placement.translation
        if motions:
            state[b, V : V + 6] = data.v[b + 1].vector
            state[b, A : A + 6] = data.a_gf[b + 1].vector
    return state


def body_shares(work: np.ndarray, nv: int, nb: int) -> tuple[np.ndarray, np.ndarray]:
    """Views ``(H, G)`` of the body shares ``h_i(q, q̇)`` and ``g_i(q)`` (nb × nv each) the kernel left in ``work``
    (``nb``: the shares the kernel computed, ``ns`` for :func:`general_rho_kernel`)."""
    return work[: nb * nv].reshape(nb, nv), work[nb * nv : 2 * nb * nv].reshape(nb, nv)


# ------------------------------------------------------------------------------------------------ the kernel
@njit(cache=True, inline="always")
def _body_torques(
    Jw: np.ndarray,
    mask: np.ndarray,
    fl0: float,
    fl1: float,
    fl2: float,
    fa0: float,
    fa1: float,
    fa2: float,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """``out[k] = J_w[:, k] · (f, n)`` on the support (``mask[k] = 1``), 0 elsewhere, for a world wrench ``(f, n)``."""
    for k in range(Jw.shape[1]):
        if mask[k]:
            out[k] = (Jw[0, k] * fl0 + Jw[1, k] * fl1 + Jw[2, k] * fl2
                      + Jw[3, k] * fa0 + Jw[4, k] * fa1 + Jw[5, k] * fa2)  # fmt: skip
        else:
            out[k] = 0.0


@njit(cache=True, inline="always")
def inertia_times(
    mass: float,
    cx: float,
    cy: float,
    cz: float,
    Ic: np.ndarray,
    nx: float,
    ny: float,
    nz: float,
    wx: float,
    wy: float,
    wz: float,
) -> tuple[float, float, float, float, float, float]:  # pragma: no cover - compiled
    """A spatial inertia (``mass``, lever ``c``, ``I_c`` about the COM) times a motion ``(ν, ω)``:
    ``(u, I_c ω + c × u)`` with ``u = m(ν − c × ω)``."""
    ux = mass * (nx - (cy * wz - cz * wy))
    uy = mass * (ny - (cz * wx - cx * wz))
    uz = mass * (nz - (cx * wy - cy * wx))
    Lx = Ic[0, 0] * wx + Ic[0, 1] * wy + Ic[0, 2] * wz + (cy * uz - cz * uy)
    Ly = Ic[1, 0] * wx + Ic[1, 1] * wy + Ic[1, 2] * wz + (cz * ux - cx * uz)
    Lz = Ic[2, 0] * wx + Ic[2, 1] * wy + Ic[2, 2] * wz + (cx * uy - cy * ux)
    return ux, uy, uz, Lx, Ly, Lz


@njit(cache=True, inline="always")
def world_wrench(
    mass: float,
    cx: float,
    cy: float,
    cz: float,
    Ic: np.ndarray,
    R: np.ndarray,
    p: np.ndarray,
    vel: np.ndarray,
    agf: np.ndarray,
) -> tuple[float, float, float, float, float, float]:  # pragma: no cover - compiled
    r"""A body's wrench of the inverse dynamics at ``q̈ = 0``, ``f = I a_gf + v ×* (I v)`` from its local velocity
    ``vel`` and acceleration ``agf`` (``data.v``, ``data.a_gf``), in the world frame at its origin for the
    placement ``(R, p)``: ``(R f, R n + p × R f)``."""
    nx, ny, nz, wx, wy, wz = vel[0], vel[1], vel[2], vel[3], vel[4], vel[5]
    ux, uy, uz, Lx, Ly, Lz = inertia_times(mass, cx, cy, cz, Ic, nx, ny, nz, wx, wy, wz)  # I v
    fx, fy, fz, tx, ty, tz = inertia_times(mass, cx, cy, cz, Ic, agf[0], agf[1], agf[2], agf[3], agf[4], agf[5])
    # + v ×* (I v) = (ω × u, ω × L + ν × u)
    fx += wy * uz - wz * uy
    fy += wz * ux - wx * uz
    fz += wx * uy - wy * ux
    tx += wy * Lz - wz * Ly + ny * uz - nz * uy
    ty += wz * Lx - wx * Lz + nz * ux - nx * uz
    tz += wx * Ly - wy * Lx + nx * uy - ny * ux
    # to the world frame: (R f, R n + p × R f)
    Fx = R[0, 0] * fx + R[0, 1] * fy + R[0, 2] * fz
    Fy = R[1, 0] * fx + R[1, 1] * fy + R[1, 2] * fz
    Fz = R[2, 0] * fx + R[2, 1] * fy + R[2, 2] * fz
    Nx = R[0, 0] * tx + R[0, 1] * ty + R[0, 2] * tz + (p[1] * Fz - p[2] * Fy)
    Ny = R[1, 0] * tx + R[1, 1] * ty + R[1, 2] * tz + (p[2] * Fx - p[0] * Fz)
    Nz = R[2, 0] * tx + R[2, 1] * ty + R[2, 2] * tz + (p[0] * Fy - p[1] * Fx)
    return Fx, Fy, Fz, Nx, Ny, Nz


@njit(cache=True)
def body_shares_into(
    Jw: np.ndarray, state: np.ndarray, fc: np.ndarray, ic: np.ndarray, H: np.ndarray, G: np.ndarray
) -> None:  # pragma: no cover - compiled
    r"""Every body's share ``h_i(q, q̇)`` (row ``i`` of ``H``) and ``g_i(q)`` (of ``G``) of the known inverse dynamics,
    for the first ``H.shape[0]`` shares of ``fc`` (the bodies, then the payload's unit mass).

    The local wrench ``f_i = I_i a_{gf,i} + v_i ×* (I_i v_i)`` in the world frame (:func:`world_wrench`, or the
    joint state's, with ``ic[I_WRENCH]``), through the world joint Jacobians of the joints supporting body ``i``;
    gravity alone is ``−m g`` at the world COM (see :func:`derived_rho_kernel`). ``state``: the joints' rows
    (:data:`~robust_ts.kernels.abi.JOINT_ROW`); the payload's share reads its parent body's (not its wrench: the
    payload's inertia is its own).
    """
    n, nb, ns = ic[I_NV], ic[I_NB], H.shape[0]
    if state.shape[0] != nb or state.shape[1] != JOINT_STATE_WIDTH or fc.shape[0] < F_HEAD + ns * BODY_SIZE:
        raise ValueError("body_shares_into: the joint state or the constants do not match the shares")
    gx, gy, gz = fc[F_GRAVITY], fc[F_GRAVITY + 1], fc[F_GRAVITY + 2]
    formed = ic[I_WRENCH] != 0
    ROT, TR, V, A, W = (JointState.ROTATION, JointState.TRANSLATION, JointState.VELOCITY, JointState.ACCELERATION,
                        JointState.WRENCH)  # fmt: skip
    for b in range(ns):
        row = state[b] if b < nb else state[ic[I_PAYLOAD_BODY]]
        R, p = matrix_view(row, ROT, 3, 3), row[TR : TR + 3]
        mask = ic[I_HEAD + b * n : I_HEAD + (b + 1) * n]
        ob = F_HEAD + b * BODY_SIZE
        mass = fc[ob + BODY_MASS]
        cx, cy, cz = fc[ob + BODY_LEVER], fc[ob + BODY_LEVER + 1], fc[ob + BODY_LEVER + 2]
        if formed and b < nb:  # the step's bias forces formed it
            Fx, Fy, Fz, Nx, Ny, Nz = row[W], row[W + 1], row[W + 2], row[W + 3], row[W + 4], row[W + 5]
        else:
            Ic = matrix_view(fc, ob + BODY_INERTIA, 3, 3)
            Fx, Fy, Fz, Nx, Ny, Nz = world_wrench(mass, cx, cy, cz, Ic, R, p, row[V : V + 6], row[A : A + 6])
        _body_torques(Jw, mask, Fx, Fy, Fz, Nx, Ny, Nz, H[b])
        # gravity: the world force −m g at the world COM p + R c
        Fx, Fy, Fz = -mass * gx, -mass * gy, -mass * gz
        px = p[0] + R[0, 0] * cx + R[0, 1] * cy + R[0, 2] * cz
        py = p[1] + R[1, 0] * cx + R[1, 1] * cy + R[1, 2] * cz
        pz = p[2] + R[2, 0] * cx + R[2, 1] * cy + R[2, 2] * cz
        _body_torques(Jw, mask, Fx, Fy, Fz, py * Fz - pz * Fy, pz * Fx - px * Fz, px * Fy - py * Fx, G[b])
