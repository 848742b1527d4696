r"""A rigid-body model of one arm and the terms task-space control needs.

:class:`RobotModel` owns one ``pin.Model`` and its own ``pin.Data`` and gives,
in a single Pinocchio pass (``computeAllTerms``), every term of

.. math::  M(q)\,\ddot q + h(q, \dot q) = \tau, \qquad h = C(q,\dot q)\dot q + g(q),
           \qquad \ddot x = J \ddot q + \dot J \dot q

for the end-effector frame: the joint-space inertia ``M`` (CRBA), the
non-linear effects ``h`` (RNEA at zero acceleration), the 6×nv frame Jacobian
``J`` and the drift ``J̇q̇`` (the *classical* frame acceleration at q̈ = 0), both
expressed LOCAL_WORLD_ALIGNED, and the frame pose.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from robust_ts._validate import vector
from robust_ts.errors import InvalidArgument, InvalidModel, UnknownFrame
from robust_ts.model.urdf_check import check_urdf

#: End-effector frames of the arms that ``example_robot_data`` ships.
DEFAULT_EE_FRAMES: dict[str, str] = {
    "panda": "panda_hand_tcp",
    "panda_collision": "panda_hand_tcp",
    "ur3": "tool0",
    "ur3_limited": "tool0",
    "ur3_gripper": "tool0",
    "ur5": "tool0",
    "ur5_limited": "tool0",
    "ur5_gripper": "tool0",
    "ur10": "tool0",
    "ur10_limited": "tool0",
    "z1": "gripperStator",
    "xarm7": "link_eef",
    "kinova": "j2s6s200_end_effector",
    "so100": "gripper",
    "so101": "gripper_frame_link",
    "talos_arm": "gripper_left_base_link",
    "bravo7_no_ee": "end_effector_ball",
    "bravo7_gripper": "grasping_poing",
    "double_pendulum": "link2",
    "double_pendulum_simple": "link2",
    "double_pendulum_continuous": "link2",
    "asr_twodof": "Tip",
}

#: Arms that ``example_robot_data`` loads with a free-flyer root although they are fixed-base arms.
_FIXED_BASE = frozenset({"so100", "so101"})


def bundled_urdf(name: str = "two_link_elbow") -> Path:
    """Path of a URDF shipped inside the package (works from a wheel)."""
    path = Path(str(resources.files("robust_ts") / "urdf" / f"{name}.urdf"))
    if not path.is_file():
        raise FileNotFoundError(f"no bundled URDF named {name!r} (looked for {path})")
    return path


@dataclass(frozen=True)
class Terms:
    """Dynamics and kinematics of the model at one state.

    Attributes:
        M: Joint-space inertia matrix, symmetric positive definite. ``(nv, nv)``
        h: Non-linear effects ``C(q, q̇) q̇ + g(q)`` in [N·m]. ``(nv,)``
        J: End-effector frame Jacobian, LOCAL_WORLD_ALIGNED, rows
            ``(vx, vy, vz, wx, wy, wz)``. ``(6, nv)``
        dJv: ``J̇ q̇``: classical frame acceleration at ``q̈ = 0``, same
            frame and row order as ``J``. ``(6,)``
        pose: End-effector placement in the world frame.
    """

    M: np.ndarray
    h: np.ndarray
    J: np.ndarray
    dJv: np.ndarray
    pose: pin.SE3


class RobotModel:
    """One arm: a Pinocchio model, its data and an end-effector frame.

    Args:
        model: The kinematic tree; it is copied, so the caller's model is
            never changed.
        ee_frame: Name of the end-effector (task) frame.
        visual_model: Optional visual geometry, for the viewer.
        collision_model: Optional collision geometry.
        gravity: Gravity vector in [m/s²]; ``None`` keeps the model's.
        name: A label for plots and reports.
    """

    def __init__(
        self,
        model: pin.Model,
        ee_frame: str,
        *,
        visual_model: pin.GeometryModel | None = None,
        collision_model: pin.GeometryModel | None = None,
        gravity: npt.ArrayLike | None = None,
        name: str | None = None,
    ) -> None:
        if not isinstance(model, pin.Model):
            raise InvalidArgument(f"`model` must be a pinocchio.Model, got {type(model).__name__}")
        self.model: pin.Model = model.copy()
        if gravity is not None:
            self.model.gravity.linear = vector(gravity, 3, "gravity")
        self.visual_model = visual_model
        self.collision_model = collision_model
        self.name = name or model.name
        self.ee_frame = ee_frame
        self.ee_frame_id = self.frame_id(ee_frame)
        self.data: pin.Data = self.model.createData()

    # ------------------------------------------------------------------ build
    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        ee_frame: str = "tool",
        gravity: npt.ArrayLike | None = (0.0, 0.0, -9.8),
        *,
        package_dirs: list[str] | None = None,
        load_geometry: bool = True,
    ) -> RobotModel:
        """Load an arm from a URDF file.

        Args:
            path: The URDF file.
            ee_frame: Name of the end-effector frame.
            gravity: Gravity vector in [m/s²] (the paper uses 9.8 m/s² along −z);
                ``None`` keeps Pinocchio's default (−9.81 z).
            package_dirs: Where ``package://`` mesh paths are looked up (default: every
                folder above the URDF; if the meshes are not found there the model
                loads without geometry, with a warning).
            load_geometry: Also load the visual geometry (for the viewer).

        Raises:
            InvalidModel: the file is missing or malformed, a joint names an undeclared link, an inertia
                is not physical (:mod:`robust_ts.model.urdf_check`; doubtful inertias are an
                :class:`~robust_ts.errors.InertiaWarning`), or Pinocchio cannot build it.
            UnknownFrame: ``ee_frame`` is not a frame of the model.
        """
        path = Path(path)
        check_urdf(path)  # file, XML, links and joints, inertias: one InvalidModel naming the problem
        try:
            model = pin.buildModelFromUrdf(str(path))
        except (ValueError, RuntimeError) as exc:  # what the XML check cannot see (e.g. an unsupported joint)
            raise InvalidModel(f"{path}: Pinocchio cannot build a model from this URDF ({exc})") from None
        visual = None
        if load_geometry:
            # ``package://PKG/...`` is looked up in every folder above the URDF by default
            # (the ROS layout: share/PKG/urdf/robot.urdf).
            dirs = package_dirs if package_dirs is not None else [str(p) for p in path.resolve().parents]
            try:
                visual = pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.VISUAL, package_dirs=dirs)
            except (ValueError, RuntimeError) as exc:
                if package_dirs is not None:
                    raise InvalidModel(f"{path}: visual meshes not found in `package_dirs` ({exc})") from None
                warnings.warn(f"{path.name}: visual meshes not found ({exc}); loading without geometry", stacklevel=2)
        return cls(model, ee_frame, visual_model=visual, gravity=gravity, name=path.stem)

    @classmethod
    def from_example_robot_data(
        cls,
        name: str,
        ee_frame: str | None = None,
        gravity: npt.ArrayLike | None = None,
        *,
        locked_joints: Sequence[str] = (),
        q_locked: npt.ArrayLike | None = None,
    ) -> RobotModel:
        """Load one of the arms that ``example_robot_data`` ships (``"panda"``, ``"ur5"``, ...).

        Arms that ``example_robot_data`` mounts on a free flyer (``so100``,
        ``so101``) are loaded with a fixed base.

        Args:
            name: The robot's name in ``example_robot_data``.
            ee_frame: End-effector frame; defaults to the arm's tool frame
                (:data:`DEFAULT_EE_FRAMES`) or, for an arm not listed, the
                last frame of the model.
            gravity: Gravity vector; ``None`` keeps the model's.
            locked_joints: Joints to remove (e.g. the Panda's fingers), fixed at
                their value in ``q_locked``.
            q_locked: Configuration of the full model the locked joints keep;
                default the robot's reference ``q0``.
        """
        import example_robot_data as erd

        try:
            if name in _FIXED_BASE:
                from example_robot_data.robots_loader import ROBOTS

                loader = type("FixedBase", (ROBOTS[name],), {"free_flyer": False})
                robot = loader().robot
            else:
                robot = erd.load(name)
        except Exception as exc:  # erd raises ImportError/ValueError/KeyError
            raise InvalidArgument(f"example_robot_data cannot load {name!r}: {exc}") from exc
        model, visual, collision = robot.model, robot.visual_model, robot.collision_model
        if locked_joints:
            unknown = [j for j in locked_joints if not model.existJointName(j)]
            if unknown:
                raise InvalidArgument(f"`locked_joints`: unknown {unknown}; joints: {', '.join(model.names[1:])}")
            q_ref = robot.q0 if q_locked is None else vector(q_locked, model.nq, "q_locked")
            ids = [model.getJointId(j) for j in locked_joints]
            model, (visual, collision) = pin.buildReducedModel(model, [visual, collision], ids, q_ref)
        frame = ee_frame or DEFAULT_EE_FRAMES.get(name) or model.frames[len(model.frames) - 1].name
        return cls(model, frame, visual_model=visual, collision_model=collision, gravity=gravity, name=name)

    def copy(self) -> RobotModel:
        """An independent copy (new ``pin.Model`` and ``pin.Data``)."""
        return RobotModel(
            self.model,
            self.ee_frame,
            visual_model=self.visual_model,
            collision_model=self.collision_model,
            name=self.name,
        )

    # ------------------------------------------------------------- properties
    @property
    def nq(self) -> int:
        """Size of the configuration vector."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Number of degrees of freedom (size of q̇, τ)."""
        return int(self.model.nv)

    @property
    def frame_names(self) -> list[str]:
        """Names of every frame of the model."""
        return [f.name for f in self.model.frames]

    @property
    def effort_limit(self) -> np.ndarray:
        """Joint effort limits from the URDF in [N·m]."""
        return np.array(self.model.effortLimit, dtype=float)

    @property
    def velocity_limit(self) -> np.ndarray:
        """Joint velocity limits from the URDF in [rad/s]."""
        return np.array(self.model.velocityLimit, dtype=float)

    @property
    def neutral(self) -> np.ndarray:
        """The neutral configuration."""
        return np.array(pin.neutral(self.model))

    def frame_id(self, name: str) -> int:
        """Index of frame ``name``; an unknown name lists the frames that exist."""
        if not isinstance(name, str) or not self.model.existFrame(name):
            raise UnknownFrame(
                f"frame {name!r} not in model {self.model.name!r}; frames: {', '.join(self.frame_names)}"
            )
        matches = [i for i, f in enumerate(self.model.frames) if f.name == name]
        if len(matches) > 1:  # e.g. a joint and its body share a name: prefer the body
            bodies = [i for i in matches if self.model.frames[i].type == pin.FrameType.BODY]
            return int((bodies or matches)[0])
        return int(matches[0])

    # ------------------------------------------------------------------- math
    def check_state(self, q: npt.ArrayLike, v: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Validate a state: shapes ``(nq,)``, ``(nv,)`` and finite values."""
        return vector(q, self.nq, "q"), vector(v, self.nv, "v")

    def terms(self, q: npt.ArrayLike, v: npt.ArrayLike) -> Terms:
        """M, h, J, J̇q̇ and the end-effector pose at ``(q, v)``, in one pass.

        Uses ``computeAllTerms`` (CRBA, RNEA with q̈ = 0, joint Jacobians and
        the zero-acceleration spatial accelerations), then the frame's
        placement, Jacobian and classical acceleration.
        """
        q, v = self.check_state(q, v)
        return self.terms_at(q, v, self.ee_frame_id)

    def terms_at(self, q: np.ndarray, v: np.ndarray, fid: int) -> Terms:
        """:meth:`terms` for frame ``fid`` at a state already checked (no validation: the callers that loop)."""
        model, data = self.model, self.data
        pin.computeAllTerms(model, data, q, v)
        pin.updateFramePlacement(model, data, fid)
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        acc = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        return Terms(
            M=data.M.copy(),
            h=data.nle.copy(),
            J=J,
            dJv=acc.vector,
            pose=pin.SE3(data.oMf[fid]),
        )

    def forward_dynamics(self, q: npt.ArrayLike, v: npt.ArrayLike, tau: npt.ArrayLike) -> np.ndarray:
        """Joint accelerations ``q̈ = M⁻¹ (τ − h)`` by the ABA (no friction)."""
        q, v = self.check_state(q, v)
        tau = vector(tau, self.nv, "tau")
        return np.array(pin.aba(self.model, self.data, q, v, tau))

    def same_kinematics(self, other: RobotModel, frame: str | None = None) -> bool:
        """Whether ``other`` places ``frame`` (default: the end effector) as this model does at every ``q``.

        Same joints (types, parents, placements to 1e-12) and the same frame placement; the
        inertias may differ (a split model's known and true parts usually do, their
        kinematics only under a ``length_scale`` perturbation).
        """
        a, b = self.model, other.model
        name = frame or self.ee_frame
        if (a.nq, a.nv, a.njoints) != (b.nq, b.nv, b.njoints) or list(a.parents) != list(b.parents):
            return False
        if not (a.existFrame(name) and b.existFrame(name)):
            return False
        fa, fb = a.frames[self.frame_id(name)], b.frames[other.frame_id(name)]
        if fa.parentJoint != fb.parentJoint or not fa.placement.isApprox(fb.placement, 1e-12):
            return False
        for ja, jb, Pa, Pb in zip(a.joints, b.joints, a.jointPlacements, b.jointPlacements, strict=True):
            if ja.shortname() != jb.shortname() or not Pa.isApprox(Pb, 1e-12):
                return False
        return True

    def reach(self, frame: str | None = None) -> tuple[np.ndarray, float]:
        r"""A ball the frame never leaves: ``(c, R)`` with ``‖p_frame(q) − c‖ ≤ R`` for every ``q``.

        ``c`` is the origin of the first joint of the frame's chain (fixed in the world for a fixed-base
        arm) and, by the triangle inequality along the chain,
        ``R = Σ_{i > 1} ‖t_i‖ + ‖t_f‖ + Σ_{prismatic} max(|q_lo|, |q_hi|)`` with ``t_i`` the joint
        placements' translations and ``t_f`` the frame's. ``R = inf`` for a prismatic joint without limits.
        """
        model = self.model
        fid = self.ee_frame_id if frame is None else self.frame_id(frame)
        f = model.frames[fid]
        chain = []
        j = int(f.parentJoint)
        while j > 0:
            chain.append(j)
            j = int(model.parents[j])
        if not chain:
            return np.array(f.placement.translation, float), 0.0
        first = chain[-1]
        center = np.array(model.jointPlacements[first].translation, float)
        radius = float(np.linalg.norm(f.placement.translation))
        for j in chain:
            if j != first:
                radius += float(np.linalg.norm(model.jointPlacements[j].translation))
            joint = model.joints[j]
            if "Prismatic" in joint.shortname() or joint.shortname().startswith("JointModelP"):
                i = joint.idx_q
                lo, hi = float(model.lowerPositionLimit[i]), float(model.upperPositionLimit[i])
                radius += max(abs(lo), abs(hi))  # inf without limits
        return center, radius

    def frame_pose(self, q: npt.ArrayLike, frame: str | None = None) -> pin.SE3:
        """World placement of ``frame`` (default: the end effector) at ``q``."""
        q = vector(q, self.nq, "q")
        fid = self.ee_frame_id if frame is None else self.frame_id(frame)
        pin.framesForwardKinematics(self.model, self.data, q)
        return pin.SE3(self.data.oMf[fid])

    def joint_positions(self, q: npt.ArrayLike) -> np.ndarray:
        """World positions of every joint origin, base to tip. ``(njoints, 3)``"""
        q = vector(q, self.nq, "q")
        pin.forwardKinematics(self.model, self.data, q)
        return np.array([self.data.oMi[i].translation for i in range(self.model.njoints)])

    def inverse_kinematics(
        self,
        position: npt.ArrayLike,
        q_seed: npt.ArrayLike | None = None,
        *,
        rotation: npt.ArrayLike | None = None,
        axes: Sequence[int] | None = None,
        tol: float = 1e-10,
        max_iter: int = 500,
        damping: float = 1e-6,
    ) -> np.ndarray:
        """Configuration placing the end effector at ``position`` (and ``rotation``).

        Damped least squares from ``q_seed``, which picks the IK branch (e.g.
        elbow-up). ``position`` is a 3-vector; ``axes`` restricts which of its
        rows are enforced (indices into x, y, z), e.g. ``(0, 2)`` for a planar arm.

        Raises:
            InvalidArgument: if the target is not reached to ``tol``.
        """
        q = self.neutral if q_seed is None else vector(q_seed, self.nq, "q_seed").copy()
        target_p = vector(position, 3, "position")
        target_R = None if rotation is None else np.asarray(rotation, dtype=float).reshape(3, 3)
        rows = [0, 1, 2] if axes is None else [int(a) for a in axes]
        if target_R is not None:
            rows += [3, 4, 5]
        fid = self.ee_frame_id
        err = np.zeros(6)
        for _ in range(max_iter):
            pin.framesForwardKinematics(self.model, self.data, q)
            oMf = self.data.oMf[fid]
            err[:3] = target_p - oMf.translation
            if target_R is not None:
                err[3:] = pin.log3(target_R @ oMf.rotation.T)
            e = err[rows]
            if np.linalg.norm(e) < tol:
                return q
            J = pin.computeFrameJacobian(self.model, self.data, q, fid, pin.LOCAL_WORLD_ALIGNED)[rows]
            dq = J.T @ np.linalg.solve(J @ J.T + damping * np.eye(len(rows)), e)
            q = pin.integrate(self.model, q, dq)
        raise InvalidArgument(f"inverse kinematics did not reach {target_p} (residual {np.linalg.norm(e):.3g} > {tol})")

    def __repr__(self) -> str:
        return f"RobotModel({self.name!r}, nq={self.nq}, nv={self.nv}, ee_frame={self.ee_frame!r})"
