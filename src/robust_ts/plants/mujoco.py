r"""The true robot on MuJoCo: a second, independent physics engine behind the same :class:`~robust_ts.contracts.Plant`.

The rigid-body dynamics come from MuJoCo (``mj_forward``: CRB inertia, RNE bias forces,
actuation, and — when switched on — joint limits and contacts as MuJoCo's soft constraints);
the unmodelled torques are the Pinocchio plant's, applied through ``qfrc_applied``:

.. math::  M(q)\,\ddot q + h(q, \dot q) = τ − F_d \dot q − f_s \tanh(\dot q / w) − T_d(t) + τ_c(q, \dot q)

(``τ_c``: MuJoCo's constraint forces, zero unless ``limited`` or ``contact`` are on). The held τ
is MuJoCo's ``ctrl`` on one ``motor`` per joint (gear 1), so ``torque_limits`` clamps it to the
URDF effort limits (``ctrlrange``) inside the engine.

:meth:`MuJoCoPlant.from_plant` builds the MuJoCo model from a Pinocchio plant's *true*
``pin.Model`` — every perturbation (mass, inertia, COM, link length, payload) is already in it —
as MJCF generated from its kinematic tree: one body per joint at the joint placement, the
joint's axis, and the joint's spatial inertia (with the fixed links Pinocchio merged into it)
as ``fullinertia`` at its COM. No meshes (visuals do not enter the dynamics); joint armature,
damping and ``frictionloss`` are 0 (the Pinocchio plant has none: friction is the
plant's ``F_d``, ``f_s``), so the two engines model the same ODE.

Integration (:class:`MuJoCoSubstepper`) is the Pinocchio plant's classical RK4 at the same
substep ``h`` with MuJoCo's ``qacc`` as the stage acceleration (friction and ``T_d`` evaluated
per stage), so the two plants' runs differ only by the engines' rounding: that is what
``tests/test_mujoco.py`` checks (max ``|Δq| ≤ 1e-6`` rad).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import mujoco
import numpy as np
import numpy.typing as npt
import pinocchio as pin

from robust_ts._validate import positive, vector
from robust_ts.contracts import TaskSpaceController
from robust_ts.errors import EngineMismatch, InvalidArgument
from robust_ts.kernels.abi import RK4Constant, RK4Row
from robust_ts.kernels.mujoco_rk4 import mujoco_begin, mujoco_stage
from robust_ts.kernels.plant import check_rk4_block
from robust_ts.model.robot import RobotModel
from robust_ts.plants.friction import Disturbance, Friction
from robust_ts.plants.pinocchio import Plant as PinocchioPlant
from robust_ts.plants.pinocchio import disturbance_rows, rk4_block

_FLOAT64 = np.dtype(np.float64)
_NOT_HELD = float("nan")
#: Pinocchio joint types and their MuJoCo joint type and axis (``None``: the joint's own axis).
_JOINTS: dict[str, tuple[str, tuple[float, float, float] | None]] = {
    "JointModelRX": ("hinge", (1.0, 0.0, 0.0)),
    "JointModelRY": ("hinge", (0.0, 1.0, 0.0)),
    "JointModelRZ": ("hinge", (0.0, 0.0, 1.0)),
    "JointModelRevoluteUnaligned": ("hinge", None),
    "JointModelPX": ("slide", (1.0, 0.0, 0.0)),
    "JointModelPY": ("slide", (0.0, 1.0, 0.0)),
    "JointModelPZ": ("slide", (0.0, 0.0, 1.0)),
    "JointModelPrismaticUnaligned": ("slide", None),
}
#: Smallest mass [kg] and principal moment [kg·m²] handed to MuJoCo (its compiler refuses ≤ 1e-15).
MASS_FLOOR = 1e-14
INERTIA_FLOOR = 1e-14
#: Relative slack of the triangle inequality ``λa + λb ≥ λc`` MuJoCo's compiler enforces.
_TRIANGLE_SLACK = 1e-9


@dataclass(frozen=True)
class Box:
    """A static box in the world (an obstacle MuJoCo collides with; the controller does not know it).

    Attributes:
        center: Its center in the world frame [m].
        half_size: Its half extents along x, y, z [m].
        rgba: Its colour (for MuJoCo's own viewer).
    """

    center: tuple[float, float, float]
    half_size: tuple[float, float, float]
    rgba: tuple[float, float, float, float] = (0.8, 0.3, 0.3, 0.6)

    def __post_init__(self) -> None:
        vector(self.center, 3, "box center")
        if np.any(vector(self.half_size, 3, "box half_size") <= 0):
            raise InvalidArgument(f"box half_size must be positive, got {self.half_size}")


def grazing_box(controller: Any, duration: float, *, tool_radius: float = 0.02, depth: float = 0.005,
                samples: int = 400) -> Box:  # fmt: skip
    r"""A box beside a task-space controller's reference path that the tool grazes at the path's largest x.

    Its face ``x = x* + r − depth`` (``x*`` the largest reference x over ``[0, duration]``, ``r``
    the tool sphere's radius) is ``depth`` [m] inside the tool's reach there, square to the path
    (12 cm × 12 cm around that point): the tool slides along it for a stretch each time the
    reference passes the tip, pushed back by up to ``depth``, and the controller knows nothing of it.

    Raises:
        InvalidArgument: if the controller has no 3-D position or pose reference.
    """
    if not isinstance(controller, TaskSpaceController):
        raise InvalidArgument("grazing_box needs a task-space controller (with a `reference`)")
    reference = controller.reference
    points = []
    for t in np.linspace(0.0, float(duration), samples):
        x = reference(float(t))[0]
        p = np.asarray(x.translation if isinstance(x, pin.SE3) else x, dtype=float)
        if p.shape != (3,):
            raise InvalidArgument(f"grazing_box needs a 3-D position or pose reference, got x_d of shape {p.shape}")
        points.append(p)
    tip = np.array(points)[int(np.argmax(np.array(points)[:, 0]))]
    half = (0.05, 0.06, 0.06)
    face = tip[0] + tool_radius - depth
    return Box(center=(float(face + half[0]), float(tip[1]), float(tip[2])), half_size=half)


@dataclass(frozen=True)
class EngineOptions:
    """What of MuJoCo's own features a :class:`MuJoCoPlant` switches on (all off: the Pinocchio plant's ODE).

    Attributes:
        limited: The URDF position limits as MuJoCo joint limits (soft constraints).
        torque_limits: Clamp the applied τ to the URDF effort limits (the motors' ``ctrlrange``).
        contact: Collisions on (off: ``<flag contact="disable"/>``); the robot's only collision
            geometry is a sphere of ``tool_radius`` at the end-effector frame.
        obstacles: Static boxes in the world; giving any turns ``contact`` on.
        tool_radius: Radius of the tool sphere in [m].
    """

    limited: bool = False
    torque_limits: bool = False
    contact: bool = False
    obstacles: tuple[Box, ...] = ()
    tool_radius: float = 0.02

    def __post_init__(self) -> None:
        positive(self.tool_radius, "tool_radius")
        for box in self.obstacles:
            if not isinstance(box, Box):
                raise InvalidArgument(f"`obstacles` must hold Box objects, got {type(box).__name__}")


def _num(x: float) -> str:
    return repr(float(x))  # shortest round-trip repr: MuJoCo reads back the same double


def _name(name: str) -> str:
    """A name as an XML attribute value, quotes included (URDF names may hold any character)."""
    return quoteattr(str(name))


def _nums(values: Any) -> str:
    return " ".join(_num(x) for x in np.ravel(values))


def _quat(R: np.ndarray) -> str:
    quat = pin.Quaternion(np.asarray(R))
    return _nums((quat.w, quat.x, quat.y, quat.z))


def _link_name(model: pin.Model, joint: int) -> str:
    """The URDF link a joint moves (its first body frame), for messages and MJCF body names."""
    for frame in model.frames:
        if frame.parentJoint == joint and frame.type == pin.FrameType.BODY:
            return str(frame.name)
    return f"{model.names[joint]}_body"


def mujoco_inertias(model: pin.Model) -> tuple[list[tuple[float, np.ndarray]], list[str]]:
    r"""Each moving body's ``(m, I_c)`` as MuJoCo will take it, and the links whose values were floored.

    MuJoCo needs ``m > 0`` and principal moments ``λ > 0`` on every moving body, with the
    triangle inequality ``λa + λb ≥ λc`` (every rigid body satisfies it; some URDFs do not).
    A point mass or a massless link (the paper's two-link has point masses) is floored:
    ``m ← max(m, m₀)`` and ``I_c ← I_c + i₀ 1₃`` when ``λmin < i₀`` (keeps the triangle
    inequality), with :data:`MASS_FLOOR` ``m₀`` and :data:`INERTIA_FLOOR` ``i₀`` far below
    what changes a trajectory (``M`` moves by ``≤ i₀`` per entry).

    Raises:
        EngineMismatch: naming the link and its joint, for a negative mass, an indefinite
            inertia or a triangle-inequality violation.
    """
    out, floored = [], []
    for i in range(1, model.njoints):
        Y = model.inertias[i]
        link, joint = _link_name(model, i), model.names[i]
        mass, I = float(Y.mass), 0.5 * (Y.inertia + Y.inertia.T)
        lam = np.linalg.eigvalsh(I)
        if not (math.isfinite(mass) and mass >= 0.0 and np.all(np.isfinite(lam))):
            raise EngineMismatch(f"link {link!r} (joint {joint!r}) has mass {mass:g} and principal moments "
                                 f"{lam.tolist()}: MuJoCo needs m > 0 and a positive definite inertia")  # fmt: skip
        if lam[0] < -1e-12 * max(1.0, lam[2]):
            raise EngineMismatch(f"link {link!r} (joint {joint!r}): rotational inertia not positive semi-definite "
                                 f"(principal moments {lam.tolist()}): fix the URDF's <inertia>")  # fmt: skip
        if lam[0] + lam[1] < lam[2] * (1.0 - _TRIANGLE_SLACK):
            raise EngineMismatch(
                f"link {link!r} (joint {joint!r}): principal moments {lam.tolist()} violate the triangle inequality "
                f"λ1 + λ2 ≥ λ3 (no rigid body has them; MuJoCo refuses them): fix the URDF's <inertia>"
            )
        if mass < MASS_FLOOR or lam[0] < INERTIA_FLOOR:
            floored.append(link)
            mass = max(mass, MASS_FLOOR)
            if lam[0] < INERTIA_FLOOR:
                I = I + INERTIA_FLOOR * np.eye(3)
        out.append((mass, I))
    return out, floored


def mjcf_from_robot(robot: RobotModel, options: EngineOptions | None = None, *, timestep: float = 1e-3) -> str:
    r"""MJCF of ``robot``'s kinematic tree and inertias (no meshes), one body per Pinocchio joint.

    Body ``i`` sits at ``jointPlacements[i]`` in its parent, carries joint ``i`` (same name, its
    axis, armature and damping 0) and the joint's spatial inertia ``model.inertias[i]`` (mass, COM
    ``lever``, rotational inertia about the COM as ``fullinertia``). A site named after the
    end-effector frame sits at its placement. One motor per joint (gear 1), limited to the URDF
    effort limits when ``options.torque_limits``. Gravity is the model's.

    Raises:
        EngineMismatch: a joint MuJoCo's model here cannot take (a free flyer, a spherical or
            ``continuous`` joint), an invalid inertia (:func:`mujoco_inertias`).
    """
    opts = options or EngineOptions()
    model = robot.model
    _check_joints(model)
    ee = model.frames[robot.ee_frame_id]
    if int(ee.parentJoint) == 0:
        raise EngineMismatch(f"end-effector frame {robot.ee_frame!r} is fixed to the world: nothing to control")
    children: dict[int, list[int]] = {i: [] for i in range(model.njoints)}
    for i in range(1, model.njoints):
        children[int(model.parents[i])].append(i)
    tree = _BodyTree(robot, opts, mujoco_inertias(model)[0], children)
    lines: list[str] = []
    for c in children[0]:
        tree.write(c, "    ", lines)
    world = [
        f'    <geom name="obstacle_{k}" type="box" pos="{_nums(b.center)}" size="{_nums(b.half_size)}" '
        f'rgba="{_nums(b.rgba)}"/>'
        for k, b in enumerate(opts.obstacles)
    ]
    contact = "enable" if (opts.contact or opts.obstacles) else "disable"
    limit = "enable" if opts.limited else "disable"
    return "\n".join([
        f"<mujoco model={_name(robot.name)}>",
        '  <compiler angle="radian" inertiafromgeom="false" balanceinertia="false" boundmass="0" boundinertia="0" '
        'autolimits="false"/>',
        f'  <option timestep="{_num(timestep)}" gravity="{_nums(model.gravity.linear)}" integrator="RK4">',
        f'    <flag contact="{contact}" limit="{limit}" frictionloss="disable" equality="disable" energy="disable"/>',
        "  </option>",
        "  <worldbody>",
        *world,
        *lines,
        "  </worldbody>",
        "  <actuator>",
        *_motors(model, opts),
        "  </actuator>",
        "</mujoco>",
    ])  # fmt: skip


def _check_joints(model: pin.Model) -> None:
    """Raise :class:`EngineMismatch` for a joint the MJCF here cannot take (a free flyer, spherical, continuous)."""
    for i in range(1, model.njoints):
        kind = model.joints[i].shortname()
        if kind not in _JOINTS:
            what = "a continuous joint (q = (cos θ, sin θ))" if kind.startswith("JointModelRUB") else kind
            raise EngineMismatch(
                f"joint {model.names[i]!r} is {what}: the MuJoCo plant takes fixed-base arms with revolute or "
                f"prismatic joints (give a continuous joint limits in the URDF to make it revolute)"
            )


@dataclass(frozen=True)
class _BodyTree:
    """Writes the ``<body>`` of each joint, its inertial, joint, the end-effector site and its children."""

    robot: RobotModel
    opts: EngineOptions
    inertias: list[tuple[float, np.ndarray]]
    children: dict[int, list[int]]

    def write(self, i: int, indent: str, lines: list[str]) -> None:
        """Append body ``i`` (and, nested, its subtree) to ``lines``."""
        model, opts = self.robot.model, self.opts
        P, Y = model.jointPlacements[i], model.inertias[i]
        mass, I = self.inertias[i - 1]
        kind, axis = _JOINTS[model.joints[i].shortname()]
        if axis is None:
            axis = tuple(np.asarray(model.joints[i].extract().axis, dtype=float))
        lines.append(
            f'{indent}<body name={_name(_link_name(model, i))} pos="{_nums(P.translation)}" quat="{_quat(P.rotation)}">'
        )
        lines.append(f'{indent}  <inertial pos="{_nums(Y.lever)}" mass="{_num(mass)}" '
                     f'fullinertia="{_nums((I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]))}"/>')  # fmt: skip
        lo, hi = float(model.lowerPositionLimit[i - 1]), float(model.upperPositionLimit[i - 1])
        limits = ""
        if opts.limited and np.isfinite(lo) and np.isfinite(hi) and lo < hi:
            limits = f' limited="true" range="{_num(lo)} {_num(hi)}"'
        lines.append(f'{indent}  <joint name={_name(model.names[i])} type="{kind}" axis="{_nums(axis)}" armature="0" '
                     f'damping="0" frictionloss="0"{limits}/>')  # fmt: skip
        ee = model.frames[self.robot.ee_frame_id]
        if int(ee.parentJoint) == i:
            F = ee.placement
            where = f'pos="{_nums(F.translation)}" quat="{_quat(F.rotation)}"'
            lines.append(f"{indent}  <site name={_name(self.robot.ee_frame)} {where}/>")
            if opts.contact or opts.obstacles:
                lines.append(f'{indent}  <geom name="tool" type="sphere" size="{_num(opts.tool_radius)}" '
                             f'pos="{_nums(F.translation)}" rgba="0.2 0.6 0.9 1"/>')  # fmt: skip
        for c in self.children[i]:
            self.write(c, indent + "  ", lines)
        lines.append(f"{indent}</body>")


def _motors(model: pin.Model, opts: EngineOptions) -> list[str]:
    """One motor per joint (gear 1), clamped to the URDF effort limit when ``opts.torque_limits``."""
    motors = []
    for i in range(1, model.njoints):
        lim = float(model.effortLimit[i - 1])
        clamp = (f' ctrllimited="true" ctrlrange="{_num(-lim)} {_num(lim)}"'
                 if opts.torque_limits and np.isfinite(lim) and lim > 0 else ' ctrllimited="false"')  # fmt: skip
        motors.append(f'    <motor name={_name(model.names[i])} joint={_name(model.names[i])} gear="1"{clamp}/>')
    return motors


def _compile(xml: str, where: str) -> mujoco.MjModel:
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise EngineMismatch(f"MuJoCo refuses {where}: {str(exc).strip().splitlines()[0]}") from exc


class MuJoCoPlant:
    r"""The true robot integrated by MuJoCo (a :class:`~robust_ts.contracts.SteppingPlant`).

    Build it with :meth:`from_plant` (the same true robot as a Pinocchio plant, friction and
    disturbance included), :meth:`from_robot`, :meth:`from_urdf` or :meth:`from_mjcf`.

    Args:
        robot: The true rigid-body model as Pinocchio reads it: its kinematics serve the
            analysis and the viewer, as for the Pinocchio plant; the dynamics are MuJoCo's.
        mj_model: The MuJoCo model (joints in Pinocchio's order, one motor per joint, gear 1).
        friction, disturbance: As for :class:`~robust_ts.plants.Plant` (applied per RK4 stage
            through ``qfrc_applied``).
        options: The engine features switched on (:class:`EngineOptions`).
        mjcf: The MJCF text ``mj_model`` was compiled from, if any (:meth:`save_mjcf`).

    Attributes:
        mj_model, mj_data: MuJoCo's model and the data :meth:`acceleration` uses (a substepper has its own).
        options: The :class:`EngineOptions`.
        floored_links: Links whose zero mass or inertia was raised to :data:`MASS_FLOOR` /
            :data:`INERTIA_FLOOR` for MuJoCo (e.g. point masses), see :func:`mujoco_inertias`.
    """

    def __init__(
        self,
        robot: RobotModel,
        mj_model: mujoco.MjModel,
        friction: Friction | None = None,
        disturbance: float | npt.ArrayLike | Disturbance | None = None,
        *,
        options: EngineOptions | None = None,
        mjcf: str | None = None,
    ) -> None:
        if not isinstance(robot, RobotModel):
            raise InvalidArgument(f"`robot` must be a RobotModel, got {type(robot).__name__}")
        _check_layout(robot, mj_model)
        # Friction and disturbance are validated and kept exactly as the Pinocchio plant does.
        self._torques = PinocchioPlant(robot, friction, disturbance)
        self.mj_model = mj_model
        self.mj_data = mujoco.MjData(mj_model)
        self.options = options or EngineOptions()
        self._mjcf = mjcf
        self.floored_links: list[str] = []

    # ------------------------------------------------------------ constructors
    @classmethod
    def from_robot(
        cls,
        robot: RobotModel,
        friction: Friction | None = None,
        disturbance: float | npt.ArrayLike | Disturbance | None = None,
        **options: Any,
    ) -> MuJoCoPlant:
        """MuJoCo's model of ``robot`` (:func:`mjcf_from_robot`); ``options``: the fields of :class:`EngineOptions`.

        Raises:
            EngineMismatch: for what MuJoCo cannot take as given, naming the joint or link.
        """
        if not isinstance(robot, RobotModel):
            raise InvalidArgument(f"`robot` must be a RobotModel, got {type(robot).__name__}")
        known = set(EngineOptions.__dataclass_fields__)
        unknown = sorted(set(options) - known)
        if unknown:
            raise InvalidArgument(f"unknown MuJoCo plant option(s) {unknown}; options: {sorted(known)}")
        if "obstacles" in options:
            options["obstacles"] = tuple(options["obstacles"])
        opts = EngineOptions(**options)
        xml = mjcf_from_robot(robot, opts)
        out = cls(robot, _compile(xml, f"the model of {robot.name!r}"), friction, disturbance, options=opts, mjcf=xml)
        out.floored_links = mujoco_inertias(robot.model)[1]
        return out

    @classmethod
    def from_plant(cls, plant: PinocchioPlant, **options: Any) -> MuJoCoPlant:
        """The same true robot as the Pinocchio ``plant`` on MuJoCo: its (perturbed) rigid-body model,
        friction and disturbance (the same object). ``options``: the fields of :class:`EngineOptions`."""
        if isinstance(plant, MuJoCoPlant):
            return plant.with_options(**options)
        if not isinstance(plant, PinocchioPlant):
            raise InvalidArgument(f"`plant` must be a robust_ts Plant (Pinocchio), got {type(plant).__name__}")
        return cls.from_robot(plant.robot, plant.friction, plant.disturbance_spec, **options)

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        ee_frame: str,
        gravity: npt.ArrayLike | None = (0.0, 0.0, -9.8),
        friction: Friction | None = None,
        disturbance: float | npt.ArrayLike | Disturbance | None = None,
        **options: Any,
    ) -> MuJoCoPlant:
        """A URDF arm on MuJoCo, read by Pinocchio (no meshes) and converted by :func:`mjcf_from_robot`.

        Raises:
            EngineMismatch: for a ``<mimic>`` joint (Pinocchio reads it as an independent joint,
                MuJoCo would need an equality constraint), and for what :meth:`from_robot` refuses.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"URDF file not found: {path}")
        try:
            joints = list(ET.parse(path).getroot().iter("joint"))
        except ET.ParseError as exc:
            raise InvalidArgument(f"{path.name} is not valid XML: {exc}") from exc
        mimic = [j.get("name") for j in joints if j.find("mimic") is not None]
        if mimic:
            raise EngineMismatch(
                f"{path.name}: mimic joint(s) {mimic}: Pinocchio reads them as independent joints, MuJoCo needs an "
                f"equality constraint; lock them (RobotModel.from_example_robot_data(locked_joints=...)) or remove them"
            )
        robot = RobotModel.from_urdf(path, ee_frame, gravity, load_geometry=False)
        return cls.from_robot(robot, friction, disturbance, **options)

    @classmethod
    def from_mjcf(
        cls,
        path: str | Path,
        ee_frame: str,
        friction: Friction | None = None,
        disturbance: float | npt.ArrayLike | Disturbance | None = None,
    ) -> MuJoCoPlant:
        """A user's MJCF file, as it is (its armature, damping, limits, contacts and actuators stay MuJoCo's).

        The :attr:`robot` the analysis uses is Pinocchio's reading of the same file
        (``pin.buildModelFromMJCF``). The file must have one hinge or slide joint and one motor
        (gear 1) per degree of freedom, in the same order.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"MJCF file not found: {path}")
        try:
            mj_model = mujoco.MjModel.from_xml_path(str(path))
        except ValueError as exc:
            raise EngineMismatch(f"MuJoCo refuses {path.name}: {str(exc).strip().splitlines()[0]}") from exc
        pin_model = pin.buildModelFromMJCF(str(path))
        pin_model.gravity.linear = np.asarray(mj_model.opt.gravity, dtype=float)
        robot = RobotModel(pin_model, ee_frame, name=path.stem)
        return cls(robot, mj_model, friction, disturbance)

    def with_options(self, **options: Any) -> MuJoCoPlant:
        """This plant rebuilt with other :class:`EngineOptions` (same robot, friction and disturbance)."""
        merged = {**self.options.__dict__, **options}
        return MuJoCoPlant.from_robot(self.robot, self.friction, self.disturbance_spec, **merged)

    def with_robot(self, robot: RobotModel) -> MuJoCoPlant:
        """This plant on another rigid-body model (e.g. with a payload), same friction, disturbance and options."""
        if robot.nq != self.nq or robot.nv != self.nv:
            raise InvalidArgument(f"`robot` must have nq = {self.nq}, nv = {self.nv} like the plant's")
        return MuJoCoPlant.from_robot(robot, self.friction, self.disturbance_spec, **self.options.__dict__)

    def save_mjcf(self, path: str | Path) -> Path:
        """Write the MJCF this plant was compiled from (e.g. to open it in MuJoCo's viewer)."""
        if self._mjcf is None:
            raise InvalidArgument("this plant was loaded from a user's MJCF file: it has no generated MJCF to save")
        path = Path(path)
        path.write_text(self._mjcf)
        return path

    @property
    def mjcf(self) -> str | None:
        """The generated MJCF text (``None`` for :meth:`from_mjcf`)."""
        return self._mjcf

    # --------------------------------------------------------------- contract
    @property
    def robot(self) -> RobotModel:
        return self._torques.robot

    @property
    def nq(self) -> int:
        return self._torques.nq

    @property
    def nv(self) -> int:
        return self._torques.nv

    @property
    def friction(self) -> Friction | None:
        """The joint friction as given (``None`` for none)."""
        return self._torques.friction

    @property
    def disturbance_spec(self) -> Disturbance | np.ndarray:
        """``T_d`` as given (see :attr:`robust_ts.plants.Plant.disturbance_spec`)."""
        return self._torques.disturbance_spec

    def disturbance(self, t: float) -> np.ndarray:
        """``T_d(t)`` in [N·m]."""
        return self._torques.disturbance(t)

    def external_torque(self, t: float, v: np.ndarray) -> np.ndarray:
        """``F_d q̇ + F_s(q̇) + T_d(t)`` (MuJoCo's constraint forces, if on, are not part of it)."""
        return self._torques.external_torque(t, v)

    def acceleration(self, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """MuJoCo's ``q̈`` (``mj_forward``) under ``tau`` at ``(t, q, v)``, friction and ``T_d`` applied."""
        d = self.mj_data
        d.qpos[:], d.qvel[:] = q, v
        d.ctrl[:] = tau
        d.qfrc_applied[:] = -self._torques.external_torque(t, v)
        d.time = t
        mujoco.mj_forward(self.mj_model, d)
        return d.qacc.copy()

    def substepper(self, q0: np.ndarray, v0: np.ndarray, h: float) -> MuJoCoSubstepper:
        """The RK4 substep of length ``h`` on MuJoCo from ``(q0, v0)`` (:class:`MuJoCoSubstepper`)."""
        return MuJoCoSubstepper(self, q0, v0, h)

    def __repr__(self) -> str:
        on = [k for k in ("limited", "torque_limits", "contact") if getattr(self.options, k)]
        extra = f", obstacles={len(self.options.obstacles)}" if self.options.obstacles else ""
        return f"MuJoCoPlant({self.robot!r}, friction={self.friction}, on={on}{extra})"


def _check_layout(robot: RobotModel, m: mujoco.MjModel) -> None:
    """Same joints, in the same order, and one gear-1 motor per joint, or a clear error naming the first mismatch."""
    if m.nq != robot.nq or m.nv != robot.nv:
        raise EngineMismatch(
            f"MuJoCo model has nq = {m.nq}, nv = {m.nv}; the robot has nq = {robot.nq}, nv = {robot.nv} "
            f"(a floating base or a ball joint?)"
        )
    for k in range(m.njnt):
        mj_name, pin_name = m.joint(k).name, robot.model.names[k + 1]
        if int(m.jnt_type[k]) not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            raise EngineMismatch(f"MuJoCo joint {mj_name!r} is not a hinge or slide joint")
        if mj_name != pin_name:
            raise EngineMismatch(f"joint {k}: MuJoCo has {mj_name!r}, Pinocchio {pin_name!r} (different order?)")
    if m.nu != m.nv:
        raise EngineMismatch(
            f"MuJoCo model has {m.nu} actuators for {m.nv} joints: it needs one motor (gear 1) per joint"
        )
    for a in range(m.nu):
        if int(m.actuator_trnid[a, 0]) != a or int(m.actuator_trntype[a]) != int(mujoco.mjtTrn.mjTRN_JOINT):
            raise EngineMismatch(f"actuator {m.actuator(a).name!r} must drive joint {a} ({m.joint(a).name!r}) directly")
        if not (m.actuator_gear[a, 0] == 1.0 and m.actuator_gainprm[a, 0] == 1.0 and not np.any(m.actuator_biasprm[a])):
            raise EngineMismatch(f"actuator {m.actuator(a).name!r} must be a motor with gear 1 (τ is the joint torque)")


class MuJoCoSubstepper:
    r"""The RK4 substep of a :class:`MuJoCoPlant` (a :class:`~robust_ts.contracts.Substepper`).

    The Pinocchio plant's integrator (:class:`~robust_ts.plants.pinocchio.PinocchioSubstepper`):
    with τ held over ``[t, t + h]`` (MuJoCo's ``ctrl``), classical RK4 of

    .. math::  \dot q = v, \qquad \dot v = \ddot q_{\mathrm{MuJoCo}}\big(q, v, τ,\
               \mathrm{qfrc\_applied} = −F_d v − f_s \tanh(v / w) − T_d(t)\big)

    stages at ``(t, q, v)``, ``(t + h/2, q + h/2 v₁, v + h/2 a₁)``, ``(t + h/2, q + h/2 v₂, v + h/2 a₂)``,
    ``(t + h, q + h v₃, v + h a₃)``, then ``q += h/6 (v₁ + 2v₂ + 2v₃ + v₄)``,
    ``v += h/6 (a₁ + 2a₂ + 2a₃ + a₄)``. A substep is four ``mj_forward`` calls and four compiled
    :func:`~robust_ts.kernels.mujoco_rk4.mujoco_stage` calls that read ``qacc`` and write the
    next stage into ``qpos``, ``qvel``, ``qfrc_applied`` (the ``MjData``'s own arrays); nothing is allocated.
    ``T_d`` as in the Pinocchio substep (a sinusoid or a constant compiled, any other
    function called at ``t``, ``t + h/2``, ``t + h``). It owns its ``MjData``.

    Attributes:
        q, v: The state ``(nv,)`` (views, updated in place: copy to keep them).
        tau: The held torque ``(nv,)``.
        h: The substep length in [s].
    """

    def __init__(self, plant: MuJoCoPlant, q0: np.ndarray, v0: np.ndarray, h: float) -> None:
        nv = plant.nv
        self.h = float(positive(h, "substep"))
        self.mj_model = m = plant.mj_model
        self.mj_data = d = mujoco.MjData(m)
        R = RK4Row
        layout, block, fn = rk4_block(plant._torques, q0, v0, self.h)
        self._block = check_rk4_block(layout, block)  # the Pinocchio plant's block, with no bodies
        self._X = X = layout.view(block, "x")
        X[R.TAU, :] = 0.0  # the stages read row TAU as zero (τ is MuJoCo's ctrl): written, not left to the allocation
        self._disturbance_fn = fn  # a Python T_d(t), or None (compiled)
        self.q, self.v, self.tau = X[R.DELTA, :nv], X[R.V, :nv], d.ctrl  # τ is held in the motors' ctrl
        self._nv = nv
        # The MjData arrays themselves (views that stay valid while d lives), checked against nv here and per call.
        self._mj = mj = (d.qacc, d.qpos, d.qvel, d.qfrc_applied)
        if any(a.shape != (nv,) or a.dtype != np.float64 or not a.flags.c_contiguous for a in (*mj, d.ctrl)):
            raise EngineMismatch(f"MuJoCo's qacc, qpos, qvel, qfrc_applied and ctrl must be ({nv},) float64 arrays")
        self._views = (block, *mj, mujoco.mj_forward, m, d)
        self._held_at = _NOT_HELD
        self._shape = self.tau.shape

    def hold(self, t: float, tau: np.ndarray) -> None:
        """Hold ``tau`` (into ``ctrl``) from time ``t`` and load stage 0 from the current state."""
        X = self._X
        X[RK4Row.CONSTANTS, RK4Constant.T] = t
        if type(tau) is not np.ndarray or tau.dtype is not _FLOAT64 or tau.shape != self._shape:
            self.tau[:] = tau  # any array-like τ (a wrong shape raises); the compiled copy then reads ctrl itself
            tau = self.tau
        mujoco_begin(self._block, tau, self.tau, *self._mj)
        self._held_at = t if self._disturbance_fn is None else _NOT_HELD

    def advance(self, t: float, tau: np.ndarray) -> None:
        """:meth:`hold` then :meth:`step` at ``t``."""
        self.hold(t, tau)
        self.step(t)

    def step(self, t: float) -> None:
        """One RK4 substep over ``[t, t + h]`` with the held τ (``q``, ``v`` in place)."""
        block, qacc, qpos, qvel, qfrc, forward, m, d = self._views
        if self._held_at == t:
            self._held_at = _NOT_HELD
        else:
            X = self._X
            if self._disturbance_fn is not None:
                disturbance_rows(X, self._disturbance_fn, t, self.h, self._nv)
            X[RK4Row.CONSTANTS, RK4Constant.T] = t
            mujoco_stage(-1, block, qacc, qpos, qvel, qfrc)
        forward(m, d)
        mujoco_stage(0, block, qacc, qpos, qvel, qfrc)
        forward(m, d)
        mujoco_stage(1, block, qacc, qpos, qvel, qfrc)
        forward(m, d)
        mujoco_stage(2, block, qacc, qpos, qvel, qfrc)
        forward(m, d)
        mujoco_stage(3, block, qacc, qpos, qvel, qfrc)
