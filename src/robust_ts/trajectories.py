r"""Reference trajectories: callables ``reference(t) -> (x_d, ẋ_d, ẍ_d)``.

Position references return vectors; SE(3) references (:class:`PoseWaypoints`,
:class:`PoseFigureEight`) return ``(pin.SE3, twist [ṗ; ω], [p̈; ω̇])`` with
world-aligned velocities, for :class:`~robust_ts.tasks.PoseTask`.

Each reference is smooth (at least C²), so ẍ_d is exact and the error
derivative ``ė = ẋ_d − J q̇`` the controller uses is the true derivative of
``e = x_d − x``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from robust_ts._validate import positive, vector
from robust_ts.errors import InvalidArgument
from robust_ts.kernels.references import (
    CIRCLE,
    FIGURE_EIGHT,
    FIGURE_EIGHT_LAYOUT,
    MINIMUM_JERK,
    POSE_WAYPOINTS,
    PW_SEGMENT_LAYOUT,
    circle_layout,
    evaluate_packed_pose,
    evaluate_packed_position,
    minimum_jerk,
    minimum_jerk_layout,
    pose_waypoints_layout,
)

Sample = tuple[np.ndarray, np.ndarray, np.ndarray]


class Circle:
    r"""A circle traversed at constant angular rate.

    .. math::  x_d(t) = c + R\,(\cos\theta\,u + \sin\theta\,w),\quad \theta = \omega t + \theta_0

    so ``ẋ_d = Rω(−sin θ u + cos θ w)`` and ``ẍ_d = −ω² (x_d − c)``.

    Args:
        center: Centre ``c`` in [m] (any dimension ≥ 2).
        radius: Radius ``R`` in [m].
        omega: Angular rate ``ω`` in [rad/s].
        u, w: Orthonormal vectors spanning the circle's plane; default the
            first two coordinate axes.
        phase: ``θ₀`` in [rad].
    """

    def __init__(
        self,
        center: npt.ArrayLike,
        radius: float,
        omega: float = 1.0,
        *,
        u: npt.ArrayLike | None = None,
        w: npt.ArrayLike | None = None,
        phase: float = 0.0,
    ) -> None:
        c = np.asarray(center, dtype=float)
        if c.ndim != 1 or c.size < 2:
            raise InvalidArgument(f"`center` must be a vector of length ≥ 2, got shape {c.shape}")
        m = c.size
        self.center = vector(c, m, "center")
        self.radius = positive(radius, "radius")
        self.omega = float(omega)
        self.phase = float(phase)
        self.u = np.eye(m)[0] if u is None else vector(u, m, "u")
        self.w = np.eye(m)[1] if w is None else vector(w, m, "w")
        if abs(self.u @ self.w) > 1e-9 or abs(self.u @ self.u - 1) > 1e-9 or abs(self.w @ self.w - 1) > 1e-9:
            raise InvalidArgument("`u` and `w` must be orthonormal")

    @property
    def dim(self) -> int:
        """Dimension of the reference."""
        return self.center.size

    def __call__(self, t: float) -> Sample:
        th = self.omega * t + self.phase
        c, s = np.cos(th), np.sin(th)
        radial = self.radius * (c * self.u + s * self.w)
        x = self.center + radial
        dx = self.radius * self.omega * (-s * self.u + c * self.w)
        ddx = -(self.omega**2) * radial
        return x, dx, ddx

    def fill(self, t: float, out: np.ndarray) -> None:
        """Write ``[x_d; ẋ_d; ẍ_d]`` into ``out`` (3, m) with no allocation (hot path)."""
        kind, packed = self.packed()
        evaluate_packed_position(kind, packed, float(t), out)

    def packed(self) -> tuple[int, np.ndarray]:
        """``(kind, constants)`` for compiled code: :func:`evaluate_packed_position` evaluates it."""
        if getattr(self, "_packed", None) is None:
            layout = circle_layout(len(self.center))
            self._packed = packed = layout.allocate()
            for name, value in (("radius", self.radius), ("omega", self.omega), ("phase", self.phase),
                                ("center", self.center), ("u", self.u), ("w", self.w)):  # fmt: skip
                layout.view(packed, name)[:] = value
        return CIRCLE, self._packed

    def __repr__(self) -> str:
        return f"Circle(center={self.center.tolist()}, radius={self.radius}, omega={self.omega})"


#: :func:`minimum_jerk` compiled (the same source, so the same arithmetic).


@dataclass(frozen=True)
class MinimumJerk:
    r"""A point-to-point move with minimum-jerk timing.

    .. math::  x_d(t) = x_0 + (x_1 - x_0)\,p\!\left(\frac{t - t_0}{T}\right),
               \quad p(s) = 10s^3 - 15s^4 + 6s^5

    at rest at both ends (ẋ_d = ẍ_d = 0 before ``t0`` and after ``t0 + T``).

    Attributes:
        start: ``x_0`` in [m].
        goal: ``x_1`` in [m].
        duration: ``T`` in [s].
        t0: Start time in [s].
    """

    start: npt.ArrayLike
    goal: npt.ArrayLike
    duration: float
    t0: float = 0.0

    def __post_init__(self) -> None:
        a = np.asarray(self.start, dtype=float)
        object.__setattr__(self, "start", vector(a, a.size, "start"))
        object.__setattr__(self, "goal", vector(self.goal, a.size, "goal"))
        positive(self.duration, "duration")

    @property
    def dim(self) -> int:
        """Dimension of the reference."""
        return int(np.asarray(self.start).size)

    def __call__(self, t: float) -> Sample:
        T = self.duration
        p, dp, ddp = minimum_jerk((t - self.t0) / T)
        delta = np.asarray(self.goal) - np.asarray(self.start)
        return np.asarray(self.start) + p * delta, (dp / T) * delta, (ddp / T**2) * delta

    def packed(self) -> tuple[int, np.ndarray]:
        """``(kind, constants)`` for compiled code: :func:`evaluate_packed_position` evaluates it.

        Layout ``[t0, T, x_0 (m), x_1 − x_0 (m)]`` (:func:`~robust_ts.kernels.references.minimum_jerk_layout`).
        """
        if getattr(self, "_packed", None) is None:
            start, goal = np.asarray(self.start, float), np.asarray(self.goal, float)
            layout = minimum_jerk_layout(len(start))
            packed = layout.allocate()
            fields = layout.views(packed)
            fields["t0"][:], fields["duration"][:] = float(self.t0), float(self.duration)
            fields["start"][:], fields["delta"][:] = start, goal - start
            object.__setattr__(self, "_packed", packed)  # frozen dataclass
        return MINIMUM_JERK, self._packed  # type: ignore[attr-defined]


# ----------------------------------------------------------------------------- SE(3) references
PoseSample = tuple[pin.SE3, np.ndarray, np.ndarray]


def _as_pose(value: object, name: str) -> pin.SE3:
    if isinstance(value, pin.SE3):
        return pin.SE3(value)
    raise InvalidArgument(f"`{name}` must be a pinocchio.SE3, got {type(value).__name__}")


def smooth_start(t: float, ramp: float) -> tuple[float, float, float]:
    r"""A time warp ``s(t)`` whose rate rises from 0 to 1 with minimum-jerk timing.

    .. math::  \dot s(t) = p(t / T_r),\qquad s(t) = T_r\,P(t/T_r),\quad
               P(u) = \tfrac52 u^4 - 3u^5 + u^6 \ (u \le 1),\qquad s = t - T_r/2 \ (t \ge T_r)

    so a periodic path started through ``s(t)`` begins at rest and is C³.

    Args:
        t: Time in [s].
        ramp: ``T_r`` in [s]; 0 means no ramp (``s = t``).

    Returns:
        ``(s, ṡ, s̈)``.
    """
    if ramp <= 0.0 or t >= ramp:
        return t - 0.5 * ramp, 1.0, 0.0
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    u = t / ramp
    u4 = u**4
    p, dp, _ = minimum_jerk(u)
    return ramp * u4 * (2.5 - 3.0 * u + u * u), p, dp / ramp


class PoseWaypoints:
    r"""An SE(3) path through waypoints, each segment with minimum-jerk timing.

    On segment ``i`` (from pose ``(p_i, R_i)`` to ``(p_{i+1}, R_{i+1})``, duration
    ``T_i``, ``s = (t − t_i)/T_i``, ``p(s) = 10s³ − 15s⁴ + 6s⁵``):

    .. math::  p_d = p_i + p(s)\,(p_{i+1} - p_i),\qquad
               R_d = \exp_3\!\big(p(s)\,\phi_i\big)\,R_i,\quad \phi_i = \log_3(R_{i+1} R_i^\top)

    The world angular velocity is then ``ω_d = φ_i ṗ(s)/T_i`` (the rotation axis
    is fixed on a segment) and ``ω̇_d = φ_i p̈(s)/T_i²``; the pose is at rest at
    every waypoint. Before the start and after the end it holds still.

    Args:
        poses: The waypoints (``pin.SE3``), at least two.
        durations: Duration of each segment in [s] (one fewer than poses), or
            a single number for every segment.
        t0: Start time in [s].
    """

    def __init__(self, poses: Sequence[pin.SE3], durations: float | Sequence[float], t0: float = 0.0) -> None:
        if len(poses) < 2:
            raise InvalidArgument(f"`poses` needs at least two waypoints, got {len(poses)}")
        self.poses = [_as_pose(P, f"poses[{i}]") for i, P in enumerate(poses)]
        nseg = len(self.poses) - 1
        d = np.atleast_1d(np.asarray(durations, dtype=float))
        if d.size == 1:
            d = np.full(nseg, float(d[0]))
        if d.shape != (nseg,):
            raise InvalidArgument(f"`durations` must be a number or have {nseg} entries, got {d.size}")
        for k, T in enumerate(d):
            positive(T, f"durations[{k}]")
        self.durations = d
        self.t0 = float(t0)
        self.starts = self.t0 + np.concatenate(([0.0], np.cumsum(d)[:-1]))
        self._phi = [pin.log3(b.rotation @ a.rotation.T) for a, b in zip(self.poses[:-1], self.poses[1:])]

    @property
    def duration(self) -> float:
        """Total duration in [s]."""
        return float(np.sum(self.durations))

    def __call__(self, t: float) -> PoseSample:
        i = int(np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, len(self.durations) - 1))
        T = self.durations[i]
        p, dp, ddp = minimum_jerk((t - self.starts[i]) / T)
        a, b = self.poses[i], self.poses[i + 1]
        phi = self._phi[i]
        dpos = b.translation - a.translation
        pose = pin.SE3(pin.exp3(p * phi) @ a.rotation, a.translation + p * dpos)
        twist = np.concatenate(((dp / T) * dpos, (dp / T) * phi))
        acc = np.concatenate(((ddp / T**2) * dpos, (ddp / T**2) * phi))
        return pose, twist, acc

    def packed(self) -> tuple[int, np.ndarray]:
        """``(kind, constants)`` for compiled code: :func:`evaluate_packed_pose` evaluates it.

        Layout ``[N, start times (N), N segment blocks]``
        (:func:`~robust_ts.kernels.references.pose_waypoints_layout`).
        """
        if getattr(self, "_packed", None) is None:
            nseg = len(self.durations)
            layout = pose_waypoints_layout(nseg)
            self._packed = packed = layout.allocate()
            layout.view(packed, "count")[:] = float(nseg)
            layout.view(packed, "starts")[:] = self.starts
            blocks = layout.view(packed, "segments")
            for i in range(nseg):
                a, b, phi = self.poses[i], self.poses[i + 1], self._phi[i]
                angle = float(np.linalg.norm(phi))
                block = PW_SEGMENT_LAYOUT.views(blocks[i])
                block["duration"][:] = self.durations[i]
                block["position"][:] = a.translation
                block["delta"][:] = b.translation - a.translation
                block["phi"][:] = phi
                block["axis"][:] = phi / angle if angle > 0.0 else 0.0
                block["angle"][:] = angle
                block["rotation"][:] = a.rotation
        return POSE_WAYPOINTS, self._packed

    def __repr__(self) -> str:
        return f"PoseWaypoints({len(self.poses)} poses, durations={self.durations.tolist()})"


class PoseFigureEight:
    r"""A figure-eight in position with an orientation that rocks about a fixed world axis.

    With the phase ``θ = ω s(t) + θ₀`` (``s`` from :func:`smooth_start`, so the
    path starts at rest):

    .. math::
        p_d &= c + a\,(\sin\theta\,u + \tfrac{b}{a}\sin 2\theta\,w) \\
        R_d &= \exp_3(\beta\,k)\,R_0,\qquad \beta = \beta_{max}\sin\theta

    hence ``ω_d = β̇ k`` (world frame), ``ω̇_d = β̈ k`` and
    ``ṗ_d = a cos θ θ̇ u + 2b cos 2θ θ̇ w``,
    ``p̈_d = a(cos θ θ̈ − sin θ θ̇²) u + 2b(cos 2θ θ̈ − 2 sin 2θ θ̇²) w``.

    Args:
        center: The centre pose ``(c, R_0)`` (``pin.SE3``).
        amplitude: ``a`` in [m] along ``u``.
        omega: ``ω`` in [rad/s].
        u, w: Orthonormal world directions of the figure's plane (default x, y).
        lobe: ``b`` in [m] along ``w``; default ``a/2``.
        axis: Unit world axis ``k`` of the orientation change (default z).
        rotation_amplitude: ``β_max`` in [rad] (peak-to-peak ``2 β_max``).
        ramp: ``T_r`` in [s] of the smooth start (0: none).
        phase: ``θ₀`` in [rad].
    """

    def __init__(
        self,
        center: pin.SE3,
        amplitude: float,
        omega: float = 1.0,
        *,
        u: npt.ArrayLike = (1.0, 0.0, 0.0),
        w: npt.ArrayLike = (0.0, 1.0, 0.0),
        lobe: float | None = None,
        axis: npt.ArrayLike = (0.0, 0.0, 1.0),
        rotation_amplitude: float = 0.0,
        ramp: float = 0.0,
        phase: float = 0.0,
    ) -> None:
        self.center = _as_pose(center, "center")
        self.amplitude = positive(amplitude, "amplitude")
        self.lobe = 0.5 * self.amplitude if lobe is None else positive(lobe, "lobe", allow_zero=True)
        self.omega = float(omega)
        self.u, self.w = vector(u, 3, "u"), vector(w, 3, "w")
        if abs(self.u @ self.w) > 1e-9 or abs(self.u @ self.u - 1) > 1e-9 or abs(self.w @ self.w - 1) > 1e-9:
            raise InvalidArgument("`u` and `w` must be orthonormal")
        k = vector(axis, 3, "axis")
        if np.linalg.norm(k) < 1e-12:
            raise InvalidArgument("`axis` must be non-zero")
        self.axis = k / np.linalg.norm(k)
        self.rotation_amplitude = float(rotation_amplitude)
        self.ramp = positive(ramp, "ramp", allow_zero=True)
        self.phase = float(phase)

    def __call__(self, t: float) -> PoseSample:
        s, ds, dds = smooth_start(t, self.ramp)
        om = self.omega
        th, dth, ddth = om * s + self.phase, om * ds, om * dds
        a, b = self.amplitude, self.lobe
        s1, c1, s2, c2 = np.sin(th), np.cos(th), np.sin(2 * th), np.cos(2 * th)
        p = self.center.translation + a * s1 * self.u + b * s2 * self.w
        dp = a * c1 * dth * self.u + 2 * b * c2 * dth * self.w
        ddp = a * (c1 * ddth - s1 * dth**2) * self.u + 2 * b * (c2 * ddth - 2 * s2 * dth**2) * self.w
        bm = self.rotation_amplitude
        beta, dbeta, ddbeta = bm * s1, bm * c1 * dth, bm * (c1 * ddth - s1 * dth**2)
        R = pin.exp3(beta * self.axis) @ self.center.rotation
        return pin.SE3(R, p), np.concatenate((dp, dbeta * self.axis)), np.concatenate((ddp, ddbeta * self.axis))

    def fill_pose(self, t: float, p: np.ndarray, R: np.ndarray, nu: np.ndarray, acc: np.ndarray) -> None:
        """:meth:`__call__` into buffers, compiled, with no allocation (hot path)."""
        kind, packed = self.packed()
        evaluate_packed_pose(kind, packed, float(t), p, R, nu, acc)

    def packed(self) -> tuple[int, np.ndarray]:
        """``(kind, constants)`` for compiled code: :func:`evaluate_packed_pose` evaluates it."""
        if getattr(self, "_packed", None) is None:
            self._packed = packed = FIGURE_EIGHT_LAYOUT.allocate()
            fields = FIGURE_EIGHT_LAYOUT.views(packed)
            for name in ("ramp", "omega", "phase", "amplitude", "lobe", "rotation_amplitude", "u", "w", "axis"):
                fields[name][:] = getattr(self, name)
            fields["center"][:], fields["rotation"][:] = self.center.translation, self.center.rotation
        return FIGURE_EIGHT, self._packed

    def __repr__(self) -> str:
        return (
            f"PoseFigureEight(amplitude={self.amplitude}, omega={self.omega}, "
            f"rotation_amplitude={self.rotation_amplitude}, ramp={self.ramp})"
        )
