r"""References evaluated in compiled code from their packed constants.

Each reference class of :mod:`robust_ts.trajectories` with a compiled form has a
``packed()`` method returning ``(kind, constants)``; :func:`evaluate_packed_position`
and :func:`evaluate_packed_pose` evaluate those kinds with the same formulas as the
classes' ``__call__`` (the tests compare them to 1e-12).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from robust_ts.kernels.layout import Layout

#: Kinds of packed references understood by compiled code (0: the caller fills the buffer).
CIRCLE, FIGURE_EIGHT = 1, 2
#: Compiled :class:`MinimumJerk` (a position kind) and :class:`PoseWaypoints` (a pose kind).
MINIMUM_JERK, POSE_WAYPOINTS = 3, 4
#: The kinds :func:`evaluate_packed_position` and :func:`evaluate_packed_pose` evaluate.
POSITION_KINDS, POSE_KINDS = (CIRCLE, MINIMUM_JERK), (FIGURE_EIGHT, POSE_WAYPOINTS)


def circle_layout(m: int) -> Layout:
    """Packed :class:`Circle`: radius, ω, phase, then the centre, and the plane's two unit vectors u, w (m each)."""
    return Layout("packed circle", [("radius", 1), ("omega", 1), ("phase", 1), ("center", m), ("u", m), ("w", m)])


def minimum_jerk_layout(m: int) -> Layout:
    """Packed :class:`MinimumJerk`: ``[t0, T, x_0 (m), x_1 − x_0 (m)]``."""
    return Layout("packed minimum jerk", [("t0", 1), ("duration", 1), ("start", m), ("delta", m)])


#: One segment of a packed :class:`PoseWaypoints`: ``T_i``, ``p_i`` (3), ``p_{i+1} − p_i`` (3), ``φ_i`` (3), its unit
#: axis ``φ_i/|φ_i|`` (3, zero if ``φ_i = 0``), the angle ``|φ_i|``, ``R_i`` (3 × 3, row-major).
PW_SEGMENT_LAYOUT = Layout(
    "pose waypoint segment",
    [("duration", 1), ("position", 3), ("delta", 3), ("phi", 3), ("axis", 3), ("angle", 1), ("rotation", (3, 3))],
)


def pose_waypoints_layout(nseg: int) -> Layout:
    """Packed :class:`PoseWaypoints`: ``[N, t_0 … t_{N−1} (segment start times), N segment blocks]``."""
    return Layout(
        "packed pose waypoints", [("count", 1), ("starts", nseg), ("segments", (nseg, PW_SEGMENT_LAYOUT.size))]
    )


#: Packed :class:`PoseFigureEight`: the start ramp, ω, phase, the lobes' amplitudes a and b, the rotation's amplitude,
#: the centre's position and rotation R₀ (3 × 3, row-major), the path's unit vectors u, w and the rotation axis k.
FIGURE_EIGHT_LAYOUT = Layout(
    "packed pose figure eight",
    [("ramp", 1), ("omega", 1), ("phase", 1), ("amplitude", 1), ("lobe", 1), ("rotation_amplitude", 1),
     ("center", 3), ("rotation", (3, 3)), ("u", 3), ("w", 3), ("axis", 3)],
)  # fmt: skip

#: The offsets compiled code reads as constants, from the layouts above (the heads do not depend on m or N).
_CIRCLE = circle_layout(0)
C_RADIUS, C_OMEGA, C_PHASE, C_CENTER = (_CIRCLE.offset(k) for k in ("radius", "omega", "phase", "center"))
MJ_T0, MJ_DURATION, MJ_START = (minimum_jerk_layout(0).offset(k) for k in ("t0", "duration", "start"))
PW_COUNT, PW_STARTS = (pose_waypoints_layout(0).offset(k) for k in ("count", "starts"))
PW_DURATION, PW_POSITION, PW_DELTA, PW_PHI, PW_AXIS, PW_ANGLE, PW_ROTATION = (
    PW_SEGMENT_LAYOUT.offset(k) for k in PW_SEGMENT_LAYOUT.fields
)
PW_SEGMENT = PW_SEGMENT_LAYOUT.size
F8_RAMP, F8_OMEGA, F8_PHASE, F8_A, F8_B, F8_BETA, F8_CENTER, F8_ROTATION, F8_U, F8_W, F8_AXIS = (
    FIGURE_EIGHT_LAYOUT.offset(k) for k in FIGURE_EIGHT_LAYOUT.fields
)


@njit(cache=True)
def evaluate_packed_position(kind: int, packed: np.ndarray, t: float, out: np.ndarray) -> None:  # pragma: no cover
    """A packed position reference at ``t`` into ``out`` = ``[x_d; ẋ_d; ẍ_d]`` (3, m); kind 1: :class:`Circle`,
    kind 3: :class:`MinimumJerk` (:func:`evaluate_minimum_jerk`)."""
    if kind == MINIMUM_JERK:
        evaluate_minimum_jerk(packed, t, out)
        return
    if kind != CIRCLE:
        return
    m = out.shape[1]
    radius, omega, phase = packed[C_RADIUS], packed[C_OMEGA], packed[C_PHASE]
    th = omega * t + phase
    cs, sn = np.cos(th), np.sin(th)
    for i in range(m):
        u, w = packed[C_CENTER + m + i], packed[C_CENTER + 2 * m + i]
        radial = radius * (cs * u + sn * w)
        out[0, i] = packed[C_CENTER + i] + radial
        out[1, i] = radius * omega * (-sn * u + cs * w)
        out[2, i] = -(omega**2) * radial


def minimum_jerk(s: float) -> tuple[float, float, float]:
    r"""The quintic ``p(s) = 10s³ − 15s⁴ + 6s⁵`` and its first two derivatives on ``[0, 1]``."""
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0, 0.0
    s2 = s * s
    p = s2 * s * (10.0 - 15.0 * s + 6.0 * s2)
    dp = 30.0 * s2 * (1.0 - s) ** 2
    ddp = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s)
    return p, dp, ddp


minimum_jerk_compiled = njit(cache=True)(minimum_jerk)


@njit(cache=True)
def evaluate_minimum_jerk(packed: np.ndarray, t: float, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """A packed :class:`MinimumJerk` (layout at :data:`MJ_T0`) at ``t`` into ``out`` = ``[x_d; ẋ_d; ẍ_d]`` (3, m).

    The arithmetic of :meth:`MinimumJerk.__call__`, so the two agree to the last bit or so.
    """
    m = out.shape[1]
    T = packed[MJ_DURATION]
    p, dp, ddp = minimum_jerk_compiled((t - packed[MJ_T0]) / T)
    dp_T, ddp_T2 = dp / T, ddp / T**2
    for i in range(m):
        start, delta = packed[MJ_START + i], packed[MJ_START + m + i]
        out[0, i] = start + p * delta
        out[1, i] = dp_T * delta
        out[2, i] = ddp_T2 * delta


@njit(cache=True)
def evaluate_packed_pose(
    kind: int, packed: np.ndarray, t: float, p: np.ndarray, R: np.ndarray, nu: np.ndarray, acc: np.ndarray
) -> None:  # pragma: no cover - compiled
    """A packed pose reference at ``t`` into ``(p, R, ν, a)``; kind 2: :class:`PoseFigureEight`,
    kind 4: :class:`PoseWaypoints` (:func:`evaluate_pose_waypoints`).

    Same formulas as :meth:`PoseFigureEight.__call__`, with :func:`smooth_start` and
    Rodrigues' ``exp3(β k) = I + sin β [k] + (1 − cos β)(k kᵀ − I)``.
    """
    if kind == POSE_WAYPOINTS:
        evaluate_pose_waypoints(packed, t, p, R, nu, acc)
        return
    if kind != FIGURE_EIGHT:
        return
    ramp, omega, phase = packed[F8_RAMP], packed[F8_OMEGA], packed[F8_PHASE]
    a, b, bm = packed[F8_A], packed[F8_B], packed[F8_BETA]
    c, u = packed[F8_CENTER : F8_CENTER + 3], packed[F8_U : F8_U + 3]
    w, k = packed[F8_W : F8_W + 3], packed[F8_AXIS : F8_AXIS + 3]
    if ramp <= 0.0 or t >= ramp:
        s, ds, dds = t - 0.5 * ramp, 1.0, 0.0
    elif t <= 0.0:
        s, ds, dds = 0.0, 0.0, 0.0
    else:
        x = t / ramp
        s = ramp * x**4 * (2.5 - 3.0 * x + x * x)
        ds = x**3 * (10.0 - 15.0 * x + 6.0 * x * x)
        dds = 30.0 * x * x * (1.0 - x) ** 2 / ramp
    th, dth, ddth = omega * s + phase, omega * ds, omega * dds
    s1, c1, s2, c2 = np.sin(th), np.cos(th), np.sin(2.0 * th), np.cos(2.0 * th)
    beta, dbeta, ddbeta = bm * s1, bm * c1 * dth, bm * (c1 * ddth - s1 * dth**2)
    for i in range(3):
        p[i] = c[i] + a * s1 * u[i] + b * s2 * w[i]
        nu[i] = a * c1 * dth * u[i] + 2.0 * b * c2 * dth * w[i]
        acc[i] = a * (c1 * ddth - s1 * dth**2) * u[i] + 2.0 * b * (c2 * ddth - 2.0 * s2 * dth**2) * w[i]
        nu[3 + i] = dbeta * k[i]
        acc[3 + i] = ddbeta * k[i]
    # E = exp3(β k) = I + sin β [k] + (1 − cos β)(k kᵀ − I), then R = E R0 (R0 row-major from F8_ROTATION)
    sb, cb = np.sin(beta), 1.0 - np.cos(beta)
    k0, k1, k2 = k[0], k[1], k[2]
    e00, e01, e02 = 1.0 - cb + cb * k0 * k0, cb * k0 * k1 - sb * k2, cb * k0 * k2 + sb * k1
    e10, e11, e12 = cb * k1 * k0 + sb * k2, 1.0 - cb + cb * k1 * k1, cb * k1 * k2 - sb * k0
    e20, e21, e22 = cb * k2 * k0 - sb * k1, cb * k2 * k1 + sb * k0, 1.0 - cb + cb * k2 * k2
    for j in range(3):
        r0, r1, r2 = packed[F8_ROTATION + j], packed[F8_ROTATION + 3 + j], packed[F8_ROTATION + 6 + j]
        R[0, j] = e00 * r0 + e01 * r1 + e02 * r2
        R[1, j] = e10 * r0 + e11 * r1 + e12 * r2
        R[2, j] = e20 * r0 + e21 * r1 + e22 * r2


@njit(cache=True)
def evaluate_pose_waypoints(
    packed: np.ndarray, t: float, p: np.ndarray, R: np.ndarray, nu: np.ndarray, acc: np.ndarray
) -> None:  # pragma: no cover - compiled
    """A packed :class:`PoseWaypoints` (layout at :data:`PW_COUNT`) at ``t`` into ``(p, R, ν, a)``.

    The arithmetic of :meth:`PoseWaypoints.__call__`: segment ``i`` is the last one starting at or
    before ``t`` (the first before the start, the last after the end, where :func:`minimum_jerk`
    holds still), and ``exp3(p(s) φ_i) = I + sin β [k] + (1 − cos β)(k kᵀ − I)`` with ``β = p(s)|φ_i|``
    and the unit axis ``k`` (Rodrigues).
    """
    nseg = int(packed[PW_COUNT])
    i = 0
    for j in range(1, nseg):  # start times increase: searchsorted(starts, t, "right") − 1, clipped
        if packed[PW_STARTS + j] <= t:
            i = j
    o = PW_STARTS + nseg + i * PW_SEGMENT
    T = packed[o + PW_DURATION]
    ps, dps, ddps = minimum_jerk_compiled((t - packed[PW_STARTS + i]) / T)
    dp_T, ddp_T2 = dps / T, ddps / T**2
    for j in range(3):
        delta, phi = packed[o + PW_DELTA + j], packed[o + PW_PHI + j]
        p[j] = packed[o + PW_POSITION + j] + ps * delta
        nu[j] = dp_T * delta
        nu[3 + j] = dp_T * phi
        acc[j] = ddp_T2 * delta
        acc[3 + j] = ddp_T2 * phi
    beta = ps * packed[o + PW_ANGLE]
    sb, cb = np.sin(beta), 1.0 - np.cos(beta)
    k0, k1, k2 = packed[o + PW_AXIS], packed[o + PW_AXIS + 1], packed[o + PW_AXIS + 2]
    e00, e01, e02 = 1.0 - cb + cb * k0 * k0, cb * k0 * k1 - sb * k2, cb * k0 * k2 + sb * k1
    e10, e11, e12 = cb * k1 * k0 + sb * k2, 1.0 - cb + cb * k1 * k1, cb * k1 * k2 - sb * k0
    e20, e21, e22 = cb * k2 * k0 - sb * k1, cb * k2 * k1 + sb * k0, 1.0 - cb + cb * k2 * k2
    r = o + PW_ROTATION  # R_i row-major
    for j in range(3):
        r0, r1, r2 = packed[r + j], packed[r + 3 + j], packed[r + 6 + j]
        R[0, j] = e00 * r0 + e01 * r1 + e02 * r2
        R[1, j] = e10 * r0 + e11 * r1 + e12 * r2
        R[2, j] = e20 * r0 + e21 * r1 + e22 * r2
