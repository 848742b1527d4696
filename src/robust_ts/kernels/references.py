r"""References evaluated in compiled code from their packed constants.

Each reference class of :mod:`robust_ts.trajectories` with a compiled form has a
``packed()`` method returning ``(kind, constants)``; :func:`evaluate_packed_position`
and :func:`evaluate_packed_pose` evaluate those kinds with the same formulas as the
classes' ``__call__`` (the tests compare them to 1e-12).
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Kinds of packed references understood by compiled code (0: the caller fills the buffer).
CIRCLE, FIGURE_EIGHT = 1, 2
#: Compiled :class:`MinimumJerk` (a position kind) and :class:`PoseWaypoints` (a pose kind).
MINIMUM_JERK, POSE_WAYPOINTS = 3, 4
#: The kinds :func:`evaluate_packed_position` and :func:`evaluate_packed_pose` evaluate.
POSITION_KINDS, POSE_KINDS = (CIRCLE, MINIMUM_JERK), (FIGURE_EIGHT, POSE_WAYPOINTS)

#: Packed :class:`MinimumJerk`: ``[t0, T, x_0 (m), x_1 − x_0 (m)]`` (offsets of ``t0``, ``T`` and ``x_0``).
MJ_T0, MJ_DURATION, MJ_START = 0, 1, 2

#: Packed :class:`PoseWaypoints`: ``[N, t_0 … t_{N−1} (segment start times), N segment blocks]``;
#: ``PW_COUNT`` and ``PW_STARTS`` are offsets in the whole vector.
PW_COUNT, PW_STARTS = 0, 1
#: Offsets in a segment block of ``PW_SEGMENT`` floats: ``T_i``, ``p_i`` (3), ``p_{i+1} − p_i`` (3),
#: ``φ_i`` (3), its unit axis ``φ_i/|φ_i|`` (3, zero if ``φ_i = 0``), the angle ``|φ_i|``, ``R_i`` (9, row-major).
PW_DURATION, PW_POSITION, PW_DELTA, PW_PHI, PW_AXIS, PW_ANGLE, PW_ROTATION = 0, 1, 4, 7, 10, 13, 14
PW_SEGMENT = PW_ROTATION + 9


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
    radius, omega, phase = packed[0], packed[1], packed[2]
    th = omega * t + phase
    cs, sn = np.cos(th), np.sin(th)
    for i in range(m):
        u, w = packed[3 + m + i], packed[3 + 2 * m + i]
        radial = radius * (cs * u + sn * w)
        out[0, i] = packed[3 + i] + radial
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
    ramp, omega, phase, a, b, bm = packed[0], packed[1], packed[2], packed[3], packed[4], packed[5]
    c, u, w, k = packed[6:9], packed[18:21], packed[21:24], packed[24:27]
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
    # E = exp3(β k) = I + sin β [k] + (1 − cos β)(k kᵀ − I), then R = E R0 (R0 row-major in packed[9:18])
    sb, cb = np.sin(beta), 1.0 - np.cos(beta)
    k0, k1, k2 = k[0], k[1], k[2]
    e00, e01, e02 = 1.0 - cb + cb * k0 * k0, cb * k0 * k1 - sb * k2, cb * k0 * k2 + sb * k1
    e10, e11, e12 = cb * k1 * k0 + sb * k2, 1.0 - cb + cb * k1 * k1, cb * k1 * k2 - sb * k0
    e20, e21, e22 = cb * k2 * k0 - sb * k1, cb * k2 * k1 + sb * k0, 1.0 - cb + cb * k2 * k2
    for j in range(3):
        r0, r1, r2 = packed[9 + j], packed[12 + j], packed[15 + j]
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
