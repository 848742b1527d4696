"""Joint friction and disturbance torques the controller does not know."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from robust_ts._validate import per_joint, positive


@dataclass(frozen=True)
class Friction:
    r"""Joint friction ``F_d q̇ + F_s(q̇)``.

    The Coulomb part is a smooth sign so that the plant stays a smooth ODE:

    .. math::  F_s(\dot q)_i = f_{s,i} \tanh(\dot q_i / w)

    with width ``w`` [rad/s] (default 0.01 rad/s: 76 % of ``f_s`` at
    ``w``, 99.9 % at ``4 w``).

    Attributes:
        viscous: ``F_d`` diagonal in [N·m·s/rad], scalar or per joint.
        coulomb: ``f_s`` in [N·m], scalar or per joint.
        width: Smoothing width ``w`` in [rad/s].
    """

    viscous: float | npt.ArrayLike = 0.0
    coulomb: float | npt.ArrayLike = 0.0
    width: float = 0.01

    def __post_init__(self) -> None:
        positive(self.width, "friction width")


Disturbance = Callable[[float], np.ndarray]


class SinusoidalDisturbance:
    r"""A joint disturbance torque ``T_{d,i}(t) = c_i + a_i \sin(\omega_i t + \psi_i)``.

    A plain callable ``T_d(t)`` works as a plant's disturbance too; this one is
    also evaluated inside the compiled RK4 substep (no Python call per stage).

    Args:
        offset: ``c`` in [N·m], scalar or per joint.
        amplitude: ``a`` in [N·m], scalar or per joint.
        omega: ``ω`` in [rad/s], scalar or per joint.
        phase: ``ψ`` in [rad], scalar or per joint.
        nv: Number of joints.
    """

    def __init__(self, offset: float | npt.ArrayLike, amplitude: float | npt.ArrayLike,
                 omega: float | npt.ArrayLike, phase: float | npt.ArrayLike = 0.0, *, nv: int) -> None:  # fmt: skip
        self.offset = per_joint(offset, nv, "offset")
        self.amplitude = per_joint(amplitude, nv, "amplitude")
        self.omega = per_joint(omega, nv, "omega")
        self.phase = per_joint(phase, nv, "phase")

    def __call__(self, t: float) -> np.ndarray:
        return self.offset + self.amplitude * np.sin(self.omega * t + self.phase)

    def bound(self) -> np.ndarray:
        """``max_t |T_{d,i}(t)| = |c_i| + |a_i|`` per joint."""
        return np.abs(self.offset) + np.abs(self.amplitude)

    def __repr__(self) -> str:
        return f"SinusoidalDisturbance(offset={self.offset.tolist()}, amplitude={self.amplitude.tolist()})"
