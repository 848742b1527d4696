"""Parameter perturbations of a robot model: mass, inertia, COM, link length and an attached payload."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from robust_ts._validate import per_joint, positive, vector
from robust_ts.errors import InvalidArgument
from robust_ts.model.robot import RobotModel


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
