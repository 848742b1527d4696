"""The true robot on Pinocchio's dynamics: ``M q̈ + h + F_d q̇ + F_s(q̇) + T_d = τ``."""

from __future__ import annotations

import copy

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from robust_ts._validate import per_joint, vector
from robust_ts.errors import InvalidArgument
from robust_ts.kernels.plant import friction_input
from robust_ts.model.robot import RobotModel
from robust_ts.plants.friction import Disturbance, Friction


class Plant:
    r"""The simulated robot: a (true) model plus friction and a disturbance.

    Its forward dynamics are ``q̈ = aba(q, q̇, τ − F_d q̇ − F_s(q̇) − T_d(t))``
    (``aba`` ignores URDF damping; friction is modelled here).

    Args:
        robot: The true rigid-body model.
        friction: Joint friction; ``None`` for none.
        disturbance: ``T_d``: a constant (scalar or per joint) or a function of
            time returning an ``(nv,)`` torque in [N·m].
    """

    def __init__(
        self,
        robot: RobotModel,
        friction: Friction | None = None,
        disturbance: float | npt.ArrayLike | Disturbance | None = None,
    ) -> None:
        self.robot = robot
        self._friction = friction
        nv = robot.nv
        self._disturbance_fn: Disturbance | None
        if disturbance is None:
            self._disturbance_fn, self._disturbance_const = None, np.zeros(nv)
        elif callable(disturbance):
            self._disturbance_fn, self._disturbance_const = disturbance, np.zeros(nv)
            vector(disturbance(0.0), nv, "disturbance(t)")  # checked once; the hot path trusts it
        else:
            self._disturbance_fn, self._disturbance_const = None, per_joint(disturbance, nv, "disturbance")
        self._viscous = np.zeros(nv) if friction is None else per_joint(friction.viscous, nv, "viscous")
        self._coulomb = np.zeros(nv) if friction is None else per_joint(friction.coulomb, nv, "coulomb")
        self._width = 1.0 if friction is None else friction.width
        self._net = np.zeros(nv)  # buffer of the net joint torque

    @property
    def nq(self) -> int:
        return self.robot.nq

    @property
    def nv(self) -> int:
        return self.robot.nv

    @property
    def friction(self) -> Friction | None:
        """The joint friction ``F_d q̇ + F_s(q̇)`` as given (``None`` for none); read-only."""
        return self._friction

    @property
    def disturbance_spec(self) -> Disturbance | np.ndarray:
        """``T_d`` as given: its function of time, or the per-joint constant ``(nv,)`` in [N·m]
        (zeros for none; a read-only view). ``Plant(robot, p.friction, p.disturbance_spec)``
        has ``p``'s friction and disturbance."""
        if self._disturbance_fn is not None:
            return self._disturbance_fn
        out = self._disturbance_const.view()
        out.flags.writeable = False
        return out

    def with_robot(self, robot: RobotModel) -> Plant:
        """A copy of this plant on another rigid-body model (e.g. with a payload): the same
        friction and the same disturbance object (a function of time is shared, not called again).

        Raises:
            InvalidArgument: if ``robot`` has another number of joints.
        """
        if robot.nq != self.nq or robot.nv != self.nv:
            raise InvalidArgument(f"`robot` must have nq = {self.nq}, nv = {self.nv} like the plant's")
        out = copy.copy(self)  # shares the (never written) friction and disturbance arrays
        out.robot = robot
        out._net = np.zeros(self.nv)
        return out

    def disturbance(self, t: float) -> np.ndarray:
        """``T_d(t)`` in [N·m]."""
        if self._disturbance_fn is None:
            return self._disturbance_const
        return vector(self._disturbance_fn(t), self.nv, "disturbance(t)")

    def friction_torque(self, v: np.ndarray) -> np.ndarray:
        """``F_d q̇ + F_s(q̇)`` in [N·m]."""
        return self._viscous * v + self._coulomb * np.tanh(v / self._width)

    def external_torque(self, t: float, v: np.ndarray) -> np.ndarray:
        """Everything the rigid-body model leaves out: ``F_d q̇ + F_s(q̇) + T_d(t)``."""
        return self.friction_torque(v) + self.disturbance(t)

    def acceleration(self, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``q̈`` of the plant under torque ``tau`` (no input checks: hot path)."""
        rob = self.robot
        fn = self._disturbance_fn  # called unchecked here (hot path); `disturbance(t)` validates
        td = self._disturbance_const if fn is None else np.asarray(fn(t), dtype=float)
        net = friction_input(tau, v, self._viscous, self._coulomb, self._width, td, self._net)
        return pin.aba(rob.model, rob.data, q, v, net)

    def __repr__(self) -> str:
        disturbance = self._disturbance_fn or self._disturbance_const
        return f"Plant({self.robot!r}, friction={self._friction}, disturbance={disturbance})"
