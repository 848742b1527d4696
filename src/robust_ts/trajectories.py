r"""Reference trajectories: callables ``reference(t) -> (x_d, ẋ_d, ẍ_d)``.

Each reference is smooth (at least C²), so ẍ_d is exact and the error
derivative ``ė = ẋ_d − J q̇`` the controller uses is the true derivative of
``e = x_d − x``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numba import njit

from robust_ts._validate import positive, vector
from robust_ts.errors import InvalidArgument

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
        _circle_fill(float(t), self.center, self.u, self.w, self.radius, self.omega, self.phase, out)

    def __repr__(self) -> str:
        return f"Circle(center={self.center.tolist()}, radius={self.radius}, omega={self.omega})"


@njit(cache=True)
def _circle_fill(
    t: float, c: np.ndarray, u: np.ndarray, w: np.ndarray, radius: float, omega: float, phase: float, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    th = omega * t + phase
    cs, sn = np.cos(th), np.sin(th)
    for i in range(c.shape[0]):
        radial = radius * (cs * u[i] + sn * w[i])
        out[0, i] = c[i] + radial
        out[1, i] = radius * omega * (-sn * u[i] + cs * w[i])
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
