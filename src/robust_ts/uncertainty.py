r"""The controller's *known* model and the *true* plant it is tested on.

The true plant (paper Eq. 1) is

.. math::  M(q)\ddot q + h(q,\dot q) + F_d \dot q + F_s(\dot q) + T_d(t) = \tau ,

with ``M``, ``h`` from a perturbed copy of the URDF, viscous friction ``F_d``,
Coulomb friction ``F_s`` (a smooth sign, :class:`Friction`) and a disturbance
``T_d`` the controller does not know. :class:`SplitModel` builds both sides
from one :class:`~robust_ts.model.RobotModel`; building one never changes the
other.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from robust_ts._kernels import friction_input
from robust_ts._validate import per_joint, positive, vector
from robust_ts.errors import InvalidArgument
from robust_ts.model import RobotModel


def _per_body(value: float | npt.ArrayLike | dict[str, float], model: pin.Model, name: str) -> np.ndarray:
    """Factors for the moving bodies (joints 1..njoints-1), from a scalar, an array or {joint name: factor}."""
    nb = model.njoints - 1
    if isinstance(value, dict):
        out = np.ones(nb)
        for joint, factor in value.items():
            if not model.existJointName(joint):
                names = ", ".join(model.names[1:])
                raise InvalidArgument(f"`{name}`: unknown joint {joint!r}; joints: {names}")
            out[model.getJointId(joint) - 1] = float(factor)
        return out
    return per_joint(value, nb, name)


@dataclass(frozen=True)
class Payload:
    """A point mass rigidly held by the end-effector frame.

    Attributes:
        mass: Mass in [kg].
        offset: Position of the mass in the end-effector frame in [m].
    """

    mass: float
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        positive(self.mass, "payload mass", allow_zero=True)
        vector(self.offset, 3, "payload offset")


@dataclass(frozen=True)
class Perturbation:
    """A change of a model's parameters, applied to a copy of it.

    Scalars apply to every moving body; arrays give one factor per joint
    (body), in joint order; dicts map joint names to factors.

    Attributes:
        mass_scale: Factor on each body's whole spatial inertia (mass and
            rotational inertia together, COM kept): the case for which
            ``lo·M_k ⪯ M ⪯ hi·M_k`` holds exactly.
        inertia_scale: Extra factor on the rotational inertia about the COM only.
        com_offset: Shift of each body's COM in its joint frame in [m],
            ``{joint name: (x, y, z)}``.
        length_scale: Factor on each link's length: the translation from a
            joint to its child joints and frames, and the COM of its body.
        payload: An extra point mass at the end effector.
    """

    mass_scale: float | npt.ArrayLike | dict[str, float] = 1.0
    inertia_scale: float | npt.ArrayLike | dict[str, float] = 1.0
    com_offset: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    length_scale: float | npt.ArrayLike | dict[str, float] = 1.0
    payload: Payload | None = None

    @classmethod
    def sample(
        cls,
        robot: RobotModel,
        rng: np.random.Generator,
        *,
        mass_range: tuple[float, float] = (0.8, 1.2),
        inertia_range: tuple[float, float] = (1.0, 1.0),
        com_shift: float = 0.0,
        payload_range: tuple[float, float] | None = None,
        payload_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> Perturbation:
        """A random per-link perturbation (one draw of a Monte-Carlo study).

        Every moving body gets a mass factor ``U(mass_range)`` and a rotational
        inertia factor ``U(inertia_range)``; with ``com_shift`` > 0 its COM moves
        by ``U(−com_shift, com_shift)`` [m] per axis; with ``payload_range`` a
        point mass ``U(payload_range)`` [kg] is attached at ``payload_offset``.

        Args:
            robot: The model whose bodies are perturbed.
            rng: The random generator (seed it for reproducible draws).
            mass_range: ``(lo, hi)`` of the mass (whole spatial inertia) factor.
            inertia_range: ``(lo, hi)`` of the extra rotational inertia factor.
            com_shift: Half-width of the COM shift in [m].
            payload_range: ``(lo, hi)`` payload mass in [kg]; ``None`` for none.
            payload_offset: Payload position in the end-effector frame in [m].
        """
        if not isinstance(rng, np.random.Generator):
            raise InvalidArgument(f"`rng` must be a numpy.random.Generator, got {type(rng).__name__}")
        for name, (lo, hi) in (("mass_range", mass_range), ("inertia_range", inertia_range)):
            if not (0.0 < lo <= hi):
                raise InvalidArgument(f"`{name}` must satisfy 0 < lo ≤ hi, got {(lo, hi)}")
        positive(com_shift, "com_shift", allow_zero=True)
        nb = robot.model.njoints - 1
        names = list(robot.model.names[1:])
        com = {}
        if com_shift > 0:
            com = {j: tuple(rng.uniform(-com_shift, com_shift, 3)) for j in names}
        payload = None
        if payload_range is not None:
            lo, hi = payload_range
            if not (0.0 <= lo <= hi):
                raise InvalidArgument(f"`payload_range` must satisfy 0 ≤ lo ≤ hi, got {payload_range}")
            payload = Payload(float(rng.uniform(lo, hi)), payload_offset)
        return cls(
            mass_scale=rng.uniform(*mass_range, nb),
            inertia_scale=rng.uniform(*inertia_range, nb),
            com_offset=com,
            payload=payload,
        )

    def apply(self, robot: RobotModel) -> RobotModel:
        """A perturbed, independent copy of ``robot`` (``robot`` is not changed)."""
        out = robot.copy()
        model = out.model
        mass = _per_body(self.mass_scale, model, "mass_scale")
        rot = _per_body(self.inertia_scale, model, "inertia_scale")
        length = _per_body(self.length_scale, model, "length_scale")
        if np.any(mass <= 0) or np.any(rot <= 0) or np.any(length <= 0):
            raise InvalidArgument("mass_scale, inertia_scale and length_scale must be positive")
        for joint, offset in self.com_offset.items():
            if not model.existJointName(joint):
                raise InvalidArgument(f"`com_offset`: unknown joint {joint!r}; joints: {', '.join(model.names[1:])}")
            j = model.getJointId(joint)
            Y = model.inertias[j]
            model.inertias[j] = pin.Inertia(Y.mass, Y.lever + vector(offset, 3, "com_offset"), Y.inertia)
        for j in range(1, model.njoints):
            Y = model.inertias[j]
            model.inertias[j] = pin.Inertia(
                Y.mass * mass[j - 1], Y.lever * length[j - 1], Y.inertia * mass[j - 1] * rot[j - 1]
            )
            parent = model.parents[j]
            if parent > 0:
                M = model.jointPlacements[j]
                model.jointPlacements[j] = pin.SE3(M.rotation, M.translation * length[parent - 1])
        for f in model.frames:
            if f.parentJoint > 0 and f.type != pin.FrameType.JOINT:
                f.placement = pin.SE3(f.placement.rotation, f.placement.translation * length[f.parentJoint - 1])
        if self.payload is not None and self.payload.mass > 0:
            frame = model.frames[out.ee_frame_id]
            point = pin.Inertia(self.payload.mass, np.asarray(self.payload.offset, float), np.zeros((3, 3)))
            model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + frame.placement.act(point)
        out.data = model.createData()
        return out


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
        self.friction = friction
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
        return f"Plant({self.robot!r}, friction={self.friction}, disturbance={disturbance})"


class SplitModel:
    """The known model a controller uses and the true plant it runs on, from one robot.

    Args:
        robot: The nominal model (e.g. loaded from the URDF).
        known: Perturbation giving the controller's model from ``robot``.
        true: Perturbation giving the plant's rigid-body model from ``robot``.
        friction: The plant's joint friction (unknown to the controller).
        disturbance: The plant's disturbance torque ``T_d``.

    Attributes:
        known: The controller's :class:`RobotModel`.
        true: The simulated :class:`Plant`.
    """

    def __init__(
        self,
        robot: RobotModel,
        known: Perturbation | None = None,
        true: Perturbation | None = None,
        friction: Friction | None = None,
        disturbance: float | npt.ArrayLike | Disturbance | None = None,
    ) -> None:
        self.nominal = robot
        self.known_perturbation = known or Perturbation()
        self.true_perturbation = true or Perturbation()
        self.known: RobotModel = self.known_perturbation.apply(robot)
        self.true: Plant = Plant(self.true_perturbation.apply(robot), friction, disturbance)

    def __repr__(self) -> str:
        return f"SplitModel(known={self.known_perturbation}, true={self.true_perturbation}, plant={self.true})"


@dataclass(frozen=True)
class UncertaintySet:
    r"""What is known about the true plant, relative to the controller's known model.

    The true plant is the known model with body ``i``'s spatial inertia scaled by
    ``s_i ∈ [mass_lo, mass_hi]``, joint friction ``F_d,i ∈ [0, viscous_max]``,
    ``f_s,i ∈ [0, coulomb_max]`` and a disturbance with ``|T_d,i| ≤ disturbance_max``.
    These are the paper's assumptions (after Eq. 6): ``‖F_d y + F_s(y)‖ ≤ ξ_f0 + ξ_f1‖y‖``
    and ``‖T_d‖ ≤ ξ_t``, here per joint.

    Attributes:
        mass_lo, mass_hi: The mass-factor interval (the paper's Eq. 54 reads
            ``[0.5, 1.5]``).
        viscous_max: Largest viscous coefficient in [N·m·s/rad], scalar or per joint.
        coulomb_max: Largest Coulomb level in [N·m], scalar or per joint.
        disturbance_max: Largest disturbance magnitude in [N·m], scalar or per joint.
        coulomb_width: Smoothing width of the sampled plants' Coulomb friction in [rad/s].
    """

    mass_lo: float = 0.5
    mass_hi: float = 1.5
    viscous_max: float | npt.ArrayLike = 0.0
    coulomb_max: float | npt.ArrayLike = 0.0
    disturbance_max: float | npt.ArrayLike = 0.0
    coulomb_width: float = 0.01

    def __post_init__(self) -> None:
        positive(self.mass_lo, "mass_lo")
        positive(self.mass_hi, "mass_hi")
        if self.mass_hi < self.mass_lo:
            raise InvalidArgument(f"need mass_lo ≤ mass_hi, got [{self.mass_lo}, {self.mass_hi}]")

    @property
    def mass_deviation(self) -> float:
        """``c_M = max(1 − lo, hi − 1)``: the largest relative inertia error."""
        return max(1.0 - self.mass_lo, self.mass_hi - 1.0)

    def limits(self, nv: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-joint ``(viscous_max, coulomb_max, disturbance_max)``."""
        return (
            per_joint(self.viscous_max, nv, "viscous_max"),
            per_joint(self.coulomb_max, nv, "coulomb_max"),
            per_joint(self.disturbance_max, nv, "disturbance_max"),
        )

    def sample(self, known: RobotModel, rng: np.random.Generator) -> tuple[Plant, dict[str, np.ndarray]]:
        """One true plant drawn uniformly from the set, and its parameters.

        Args:
            known: The controller's model the factors are relative to.
            rng: The random generator (seed it per sample for reproducibility).
        """
        nv, nb = known.nv, known.model.njoints - 1
        fd, fs, td = self.limits(nv)
        params = {
            "mass_scale": rng.uniform(self.mass_lo, self.mass_hi, nb),
            "viscous": rng.uniform(0.0, 1.0, nv) * fd,
            "coulomb": rng.uniform(0.0, 1.0, nv) * fs,
            "disturbance": rng.uniform(-1.0, 1.0, nv) * td,
        }
        robot = Perturbation(mass_scale=params["mass_scale"]).apply(known)
        friction = Friction(params["viscous"], params["coulomb"], self.coulomb_width)
        return Plant(robot, friction, params["disturbance"]), params
