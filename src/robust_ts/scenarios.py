"""Ready-made closed-loop cases: a plant, a controller, an initial state and a duration.

- :func:`paper_two_link`: the paper's case study;
- :func:`panda_pose`, :func:`ur5_pose` (:func:`pose_scenario`): 6-D pose tracking at
  1 kHz under mass errors, an unknown payload, friction and a disturbance;
- :func:`any_arm`: a small 3-D circle for any arm ``example_robot_data`` ships (:data:`ARMS`);
- :func:`panda_limits`: the Panda's figure-eight with 40 % of its torque and the wrist driven close to its stop,
  with the limits inside the law (``constraints="qp"``), clipped (``"clip"``) or ignored (``"none"``).

Each can be built with the robust controller or a baseline (``controller=``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pinocchio as pin

from robust_ts._validate import positive
from robust_ts.control.baselines import IKJointTrajectory, JointPDGravity, OperationalSpaceController
from robust_ts.control.design import GainDesign, design_gains
from robust_ts.control.limits import JointLimits
from robust_ts.control.phi import ExponentialDecay
from robust_ts.control.robust import RobustTaskSpaceController
from robust_ts.errors import InvalidArgument
from robust_ts.model.robot import RobotModel, bundled_urdf
from robust_ts.plants.friction import Friction, SinusoidalDisturbance
from robust_ts.plants.pinocchio import Plant
from robust_ts.simulation.simulate import Controller, simulate
from robust_ts.tasks.base import Task
from robust_ts.tasks.pose import PoseTask
from robust_ts.tasks.position import PositionTask
from robust_ts.trajectories import Circle, PoseFigureEight
from robust_ts.uncertainty.bounds import MassIntervalBounds
from robust_ts.uncertainty.perturbation import Payload, Perturbation
from robust_ts.uncertainty.rho import DerivedRho, PolynomialBound
from robust_ts.uncertainty.sets import SplitModel, UncertaintySet


@dataclass
class Scenario:
    """Everything :func:`~robust_ts.simulation.simulate.simulate` needs, with a name.

    Attributes:
        name: Label for reports.
        plant: The true robot.
        controller: The controller under test.
        q0, v0: Initial state.
        duration: Simulated time in [s].
        control_period: ``None`` (continuous time) or the ZOH period in [s].
        split: The split model the plant and the controller's model came from.
        settings: The keyword values the scenario was built with.
        run_options: Keywords :meth:`run` passes to :func:`~robust_ts.simulation.simulate.simulate` by default
            (e.g. ``saturate=True`` for a case whose torques are clipped).
    """

    name: str
    plant: Plant
    controller: Controller
    q0: np.ndarray
    v0: np.ndarray
    duration: float
    control_period: float | None = None
    split: SplitModel | None = None
    settings: dict[str, Any] = field(default_factory=dict)
    run_options: dict[str, Any] = field(default_factory=dict)

    def run(self, **kwargs: Any) -> Any:
        """Simulate the scenario; keywords go to :func:`~robust_ts.simulation.simulate.simulate` (over
        :attr:`run_options`)."""
        kwargs = {**self.run_options, **kwargs}
        kwargs.setdefault("control_period", self.control_period)
        return simulate(self.plant, self.controller, self.q0, self.v0, self.duration, **kwargs)

    def with_controller(self, controller: Controller, name: str | None = None) -> Scenario:
        """The same case with another controller (e.g. a baseline)."""
        return replace(self, controller=controller, name=name or self.name)

    def on_mujoco(self, *, limits: bool = False, contact: str | None = None, **options: Any) -> Scenario:
        """The same case on MuJoCo (:meth:`robust_ts.plants.mujoco.MuJoCoPlant.from_plant`; needs ``[mujoco]``).

        ``limits`` switches on the engine's joint and torque limits, ``contact="box"`` puts an
        unmodelled box where the tool grazes it on the path
        (:func:`~robust_ts.plants.mujoco.grazing_box`); ``options`` go to ``from_plant``.
        """
        try:
            from robust_ts.plants.mujoco import MuJoCoPlant, grazing_box
        except ImportError as exc:
            raise ImportError(f"the MuJoCo plant needs mujoco ({exc}): pip install 'robust_ts[mujoco]'") from exc

        if limits:
            options.update(limited=True, torque_limits=True)
        if contact == "box":
            radius = options.get("tool_radius", 0.02)
            options["obstacles"] = (grazing_box(self.controller, self.duration, tool_radius=radius),)
        elif contact is not None:
            raise InvalidArgument(f"`contact` must be None or 'box', got {contact!r}")
        plant: Any = MuJoCoPlant.from_plant(self.plant, **options)
        return replace(self, plant=plant, name=f"{self.name}_mujoco")

    def on_engine(self, plant: str = "pinocchio", *, limits: bool = False, contact: str | None = None) -> Scenario:
        """The case on the physics engine ``plant`` (``"pinocchio"``: itself; ``"mujoco"``: :meth:`on_mujoco`)."""
        if plant == "mujoco":
            return self.on_mujoco(limits=limits, contact=contact)
        if plant != "pinocchio":
            raise InvalidArgument(f"`plant` must be 'pinocchio' or 'mujoco', got {plant!r}")
        if limits or contact:
            raise InvalidArgument("engine joint limits and contacts need the MuJoCo plant (plant='mujoco')")
        return self


def paper_two_link(
    *,
    known_mass_factor: float = 0.75,
    viscous: float = 2.0,
    coulomb: float = 1.0,
    disturbance: float = 5.0,
    mass_interval: tuple[float, float] = (0.5, 1.5),
    K: float = 1.0,
    alpha: float = 0.3,
    epsilon: float = 30.0,
    phi: Any = None,
    rho: Any = None,
    robust: bool = True,
    center: tuple[float, float] = (1.2, 0.4),
    radius: float = 0.3,
    omega: float = 1.0,
    duration: float = 10.0,
    control_period: float | None = None,
    known_dynamics: bool = True,
    plant: Plant | None = None,
    start_offset: tuple[float, float] = (0.0, 0.0),
    controller_period: float | None = None,
    max_loop_gain: float = 0.6,
) -> Scenario:
    """The case study of the paper (Table 1, Eq. 54–55) on the bundled two-link arm.

    The true plant is Table 1 (l = 1 m, m = 10 kg and 5 kg) with F_d = 2,
    F_s = 1 and T_d = 5 on both joints; the controller knows both masses at
    ``known_mass_factor`` of the truth and no friction or disturbance. The
    eigenvalue bounds come from the mass-factor interval ``mass_interval``
    relative to the known model (it holds the truth, 1/0.75). Gains K = 1,
    α = 0.3, ε = 30, φ = e^{−0.2t}, ρ = 300 + 65(‖Z‖ + ‖Z‖²); ``robust=False``
    sets ρ = 0 (the computed-torque baseline); ``rho="derived"`` uses
    :class:`~robust_ts.uncertainty.rho.DerivedRho` from :func:`paper_uncertainty`. The
    reference is a circle in the x–z plane; the arm starts at rest, elbow-up, at
    the circle's first point (shifted by ``start_offset`` [m]).

    ``plant`` replaces the true plant (e.g. one sampled from
    :func:`paper_uncertainty`); ``controller_period`` builds the controller with
    the boundary-layer floor for that period (see :mod:`robust_ts.control.sampling`).
    """
    robot = RobotModel.from_urdf(bundled_urdf("two_link_elbow"), ee_frame="tool", gravity=(0.0, 0.0, -9.8))
    split = SplitModel(
        robot,
        known=Perturbation(mass_scale=known_mass_factor),
        friction=Friction(viscous=viscous, coulomb=coulomb),
        disturbance=disturbance,
    )
    reference = Circle(center, radius, omega)
    task = PositionTask("xz")
    if not robust:
        rho_fn: Any = 0.0
    elif rho is None:
        rho_fn = PolynomialBound(300.0, 65.0, 65.0)
    elif isinstance(rho, str) and rho == "derived":
        rho_fn = DerivedRho(split.known, paper_uncertainty(mass_interval, viscous, coulomb, disturbance))
    else:
        rho_fn = rho
    controller = RobustTaskSpaceController(
        split.known,
        task,
        reference,
        K=K,
        alpha=alpha,
        epsilon=epsilon,
        phi=phi if phi is not None else ExponentialDecay(1.0, 0.2),
        rho=rho_fn,
        bounds=MassIntervalBounds(*mass_interval),
        known_dynamics=known_dynamics,
        control_period=controller_period,
        max_loop_gain=max_loop_gain,
    )
    x0 = reference(0.0)[0] + np.asarray(start_offset, dtype=float)
    q0 = split.true.robot.inverse_kinematics((x0[0], 0.0, x0[1]), q_seed=(1.0, -1.4), axes=(0, 2))
    settings = {k: v for k, v in locals().items() if k in _PAPER_KEYS}
    return Scenario(
        name="paper_two_link" if robust else "paper_two_link_rho0",
        plant=plant if plant is not None else split.true,
        controller=controller,
        q0=q0,
        v0=np.zeros(2),
        duration=duration,
        control_period=control_period,
        split=split,
        settings=settings,
    )


def paper_uncertainty(
    mass_interval: tuple[float, float] = (0.5, 1.5),
    viscous: float = 2.0,
    coulomb: float = 1.0,
    disturbance: float = 5.0,
) -> UncertaintySet:
    """The paper's uncertainty set relative to the known model (Eq. 54, Table 1 as maxima)."""
    return UncertaintySet(
        mass_lo=mass_interval[0], mass_hi=mass_interval[1], viscous_max=viscous, coulomb_max=coulomb,
        disturbance_max=disturbance,
    )  # fmt: skip


def tuned_two_link(
    *,
    control_period: float = 1e-3,
    K: float = 400.0,
    alpha: float = 20.0,
    epsilon: float = 1e-3,
    start_offset: tuple[float, float] = (0.1, 0.0),
    duration: float = 10.0,
    **kwargs: Any,
) -> Scenario:
    """The paper's arm and uncertainty at 1 kHz, tuned not to chatter.

    Same plant, known model and reference as :func:`paper_two_link`, with the
    derived state-dependent ρ (:class:`~robust_ts.uncertainty.rho.DerivedRho`), faster
    gains (poles −α ± i√K of the nominal error dynamics) and the boundary-layer
    floor of :mod:`robust_ts.control.sampling` for ``control_period`` at loop gain
    ``dt·Ā·κ ≤ 1`` (``max_loop_gain=1``: the worst direction's discrete pole at 0,
    the others in (0, 1)). ε is small so
    that the floor, not φ(t), sets the boundary layer from the start. The arm
    starts ``start_offset`` [m] off the path.
    """
    sc = paper_two_link(
        K=K, alpha=alpha, epsilon=epsilon, rho="derived", control_period=control_period,
        controller_period=control_period, start_offset=start_offset, duration=duration, max_loop_gain=1.0, **kwargs,
    )  # fmt: skip
    sc.name = "tuned_two_link"
    sc.settings.update({"K": K, "alpha": alpha, "epsilon": epsilon, "rho": "derived", "start_offset": start_offset})
    return sc


_PAPER_KEYS = (
    "known_mass_factor", "viscous", "coulomb", "disturbance", "mass_interval", "K", "alpha", "epsilon",
    "robust", "center", "radius", "omega", "duration", "control_period", "known_dynamics", "start_offset",
)  # fmt: skip


# ---------------------------------------------------------------------------------------------- real arms
#: Joints ``pose_scenario`` locks on arms with a gripper (fingers are not part of the tracking problem).
LOCKED_JOINTS: dict[str, tuple[str, ...]] = {
    "panda": ("panda_finger_joint1", "panda_finger_joint2"),
    "so101": ("gripper",),
    "bravo7_gripper": ("bravo_finger1_joint", "bravo_finger2_joint"),
}

#: Start configurations of the 6-D scenarios (well inside the limits, away from singularities).
HOME: dict[str, tuple[float, ...]] = {
    "panda": (0.0, -0.5, 0.0, -2.2, 0.0, 1.8, 0.785),
    "ur5": (0.0, -1.7, 1.7, -1.6, -1.57, 0.4),
}

#: Arms that :func:`any_arm` knows to load with a fixed base (``example_robot_data`` names).
ARMS: tuple[str, ...] = (
    "panda", "ur3", "ur3_limited", "ur5", "ur5_limited", "ur10", "ur10_limited", "z1", "xarm7",
    "kinova", "so100", "so101", "talos_arm", "bravo7_no_ee", "bravo7_gripper",
)  # fmt: skip


#: The controllers a scenario can be built with.
CONTROLLERS: tuple[str, ...] = ("robust", "computed_torque", "osc", "joint_pd")

#: How a limits case meets its limits (:func:`pose_scenario`'s ``constraints``): the QP inside the law, the plant
#: clipping the torque, or nothing.
CONSTRAINTS: tuple[str, ...] = ("qp", "clip", "none")


def joint_pd_baseline(
    known: RobotModel,
    task: Task,
    reference: Any,
    q0: np.ndarray,
    duration: float,
    bandwidth_sq: float,
    limits: JointLimits | None = None,
) -> Controller:
    r"""Joint PD + gravity around the IK of the reference, with the same bandwidth as the task-space laws.

    ``K_p = ω² m_i``, ``K_d = 2ω m_i`` with ``ω² = bandwidth_sq`` (``K + α²``
    of the task-space controllers) and ``m_i = 1/(M_k(q₀)⁻¹)_ii`` the inertia
    joint ``i`` feels when the others move freely: each joint is a critically
    damped loop at ``ω`` (at most) and the sampled loop stays stable.
    """
    m_diag = 1.0 / np.diag(np.linalg.inv(known.terms(q0, np.zeros(known.nv)).M))
    traj = IKJointTrajectory(known, reference, duration, q0, task)
    w = float(np.sqrt(bandwidth_sq))
    return JointPDGravity(known, task, reference, traj, Kp=w**2 * m_diag, Kd=2.0 * w * m_diag, limits=limits)


def _uncertainty(
    robot: RobotModel,
    rng: np.random.Generator,
    mass_error: float,
    payload: float,
    friction: float,
    disturbance: float,
    q0: np.ndarray | None = None,
    payload_bound: float | None = None,
) -> tuple[SplitModel, UncertaintySet]:
    """Known = nominal URDF; true = link inertias scaled by U(1 ± mass_error), a payload, friction, T_d(t).

    Friction and disturbance are fractions of each joint's effort limit; the
    friction is capped so that no joint's friction acts faster than 200 /s
    (``F_d ≤ 0.2 M_ii/ms`` at ``q0``, likewise the Coulomb slope), which keeps
    the plant a non-stiff ODE for light hobby arms.

    Returns the split model and the :class:`~robust_ts.uncertainty.sets.UncertaintySet` that holds
    exactly what it perturbs: the mass-factor interval, those friction levels, the disturbance's
    largest value ``1.5 × disturbance × effort`` and a payload up to ``payload_bound`` (default
    ``payload``) at the same offset.
    """
    nb = robot.model.njoints - 1
    effort = robot.effort_limit
    effort = np.where(np.isfinite(effort) & (effort > 0), effort, 10.0)
    factors = rng.uniform(1.0 - mass_error, 1.0 + mass_error, nb)
    phase = rng.uniform(0.0, 2.0 * np.pi, robot.nv)
    td0 = disturbance * effort
    width = 0.05
    q_ref = robot.neutral if q0 is None else q0
    cap = 200.0 * np.diag(robot.terms(q_ref, np.zeros(robot.nv)).M)
    viscous = np.minimum(friction * effort, cap)
    coulomb = np.minimum(friction * effort, cap * width)
    offset = (0.0, 0.0, 0.02)

    T_d = SinusoidalDisturbance(td0, 0.5 * td0, 3.0, phase, nv=robot.nv)  # td0 (1 + ½ sin(3t + ψ))
    true = Perturbation(mass_scale=factors, payload=Payload(payload, offset) if payload > 0 else None)
    split = SplitModel(
        robot,
        known=Perturbation(),
        true=true,
        friction=Friction(viscous=viscous, coulomb=coulomb, width=width),
        disturbance=T_d if disturbance > 0 else None,
    )
    bound = payload if payload_bound is None else max(payload_bound, payload)
    uncertainty = UncertaintySet(
        mass_lo=1.0 - mass_error, mass_hi=1.0 + mass_error, viscous_max=viscous, coulomb_max=coulomb,
        disturbance_max=1.5 * td0 if disturbance > 0 else 0.0, coulomb_width=width, payload_max=bound,
        payload_offset=offset,
    )  # fmt: skip
    return split, uncertainty


def path_configurations(robot: RobotModel, reference: Any, task: Task, q0: np.ndarray, times: Any) -> np.ndarray:
    """IK solutions of the known model along a reference (seeded one from the next), ``(len(times), nq)``."""
    times = np.asarray(times, float)
    traj = IKJointTrajectory(robot, reference, float(times[-1]), q0, task, knots_per_second=len(times) / times[-1])
    return np.array([traj(float(t))[0] for t in times])


def pose_scenario(
    name: str,
    *,
    seed: int = 0,
    duration: float = 4.0,
    control_period: float | None = 1e-3,
    amplitude: float = 0.12,
    period: float = 4.0,
    rotation_amplitude: float = 0.35,
    rotation_axis: tuple[float, float, float] = (0.3, 0.3, 1.0),
    rotation_scale: float = 0.2,
    mass_error: float = 0.2,
    payload: float = 1.0,
    payload_bound: float = 1.5,
    friction: float = 0.01,
    disturbance: float = 0.02,
    K: float | None = None,
    alpha: float | None = None,
    bandwidth: float = 0.02,
    rate_dt: float = 1.0,
    phi_floor: float = 0.5,
    phi_rate: float = 2.0,
    normalise: bool = True,
    controller: str = "robust",
    effort_scale: float = 1.0,
    constraints: str | None = None,
    rate_limit: float | None = None,
    home: Any = None,
) -> Scenario:
    r"""A 6-D pose-tracking case on a real arm at 1 kHz (the basis of :func:`panda_pose`, :func:`ur5_pose`).

    - **Reference**: a figure-eight of ``amplitude`` [m] in the horizontal plane
      with period ``period`` [s], while the orientation rocks by
      ``±rotation_amplitude`` [rad] about a tilted world axis; it starts at rest
      (0.5 s smooth start) at the arm's home pose.
    - **Uncertainty**: link inertias off by ``U(1 ± mass_error)`` (seeded
      ``np.random.default_rng(seed)``), an unknown ``payload`` [kg] at the tool,
      viscous + Coulomb friction ``friction × effort limit`` and a disturbance
      ``disturbance × effort limit × (1 + ½ sin(3t + ψ_i))``; the controller
      knows the nominal URDF only.
    - **Controller**: ``"robust"``: every setting from
      :func:`~robust_ts.control.design.design_gains` for the uncertainty set of exactly
      those perturbations (a payload up to ``payload_bound``) at ``control_period``:
      ρ derived (Eq. 26–27, ``‖ΔA‖ ≤ ρ`` by construction), :class:`PayloadBounds`,
      the task metric ``S = Φ_k(q₀)^{-1/2}``, ``α = bandwidth/dt``, ``K = α²`` (or the
      ``K``, ``alpha`` given), ε from the loop-gain rule along the path, φ = max(e^{−φ_rate·t},
      φ_floor), the sampled-data guard ``max_loop_gain = rate_dt``; ``"computed_torque"``
      (ρ = 0), ``"osc"`` (Khatib, ``K_p = K + α²``, ``K_d = 2√K_p``) or ``"joint_pd"``
      (:func:`joint_pd_baseline`, same bandwidth), all with the same gains. The design is
      in ``settings["design"]``.
    - **Limits** (issue 29): ``effort_scale`` scales the URDF's effort limits of the arm itself (the plant's,
      the controller's model's, MuJoCo's motors'). ``constraints`` chooses how the controller meets them:
      ``"qp"`` (``limits=``: :mod:`robust_ts.control.constrained`, torque, ``rate_limit`` [N·m/s], joint position
      and velocity limits), ``"clip"`` (the plant clips the torque to the effort limits: ``run_options`` has
      ``saturate=True``) or ``"none"``; ``None`` is the plain case. With any of the three, the limits
      (:class:`~robust_ts.control.limits.JointLimits`) are in ``settings["limits"]`` and the design predicts where
      its effort exceeds them (``design.limit_share``). ``home`` replaces the start configuration.

    Measured: see ``docs/arms.md`` and ``tests/test_design.py``.
    """

    if constraints not in (*CONSTRAINTS, None):
        raise InvalidArgument(f"`constraints` must be one of {list(CONSTRAINTS)} or None, got {constraints!r}")
    robot = RobotModel.from_example_robot_data(name, locked_joints=LOCKED_JOINTS.get(name, ()))
    if effort_scale != 1.0:
        robot.model.effortLimit = np.asarray(robot.model.effortLimit, float) * positive(effort_scale, "effort_scale")
    rng = np.random.default_rng(seed)
    if home is not None:
        q0 = np.asarray(home, float)
    else:
        q0 = np.asarray(HOME[name], float) if name in HOME else home_configuration(robot)
    split, uncertainty = _uncertainty(robot, rng, mass_error, payload, friction, disturbance, q0, payload_bound)
    X0 = robot.frame_pose(q0)
    reference = PoseFigureEight(
        X0,
        amplitude,
        2.0 * np.pi / period,
        axis=rotation_axis,
        rotation_amplitude=rotation_amplitude,
        ramp=0.5,
    )
    task = PoseTask("full", rotation_scale=rotation_scale)
    dt = control_period if control_period is not None else 1e-3
    limits = None
    if constraints is not None:
        limits = JointLimits.from_model(split.known, rate=rate_limit, control_period=dt, q_ref=q0)
        limits = replace(limits, effort_scale=float(effort_scale))  # the arm's own limits are the URDF's × this
    design = design_gains(
        split.known, task, reference, uncertainty, dt, q0=q0, duration=min(duration, period), bandwidth=bandwidth,
        K=K, alpha=alpha, max_loop_gain=rate_dt, phi_floor=phi_floor, phi_rate=phi_rate, normalise=normalise,
        limits=limits,
    )  # fmt: skip
    ctrl = _make_controller(controller, design, q0, duration, control_period, limits if constraints == "qp" else None)
    settings = {k: v for k, v in locals().items() if k in _POSE_KEYS}
    settings.update(K=design.K, alpha=design.alpha, epsilon=design.epsilon, design=design, uncertainty=uncertainty)
    if limits is not None:
        settings["limits"] = limits
    suffix = "" if constraints is None else f"_limits_{constraints}"
    return Scenario(
        name=f"{name}_pose{suffix}" + ("" if controller == "robust" else f"_{controller}"),
        plant=split.true,
        controller=ctrl,
        q0=q0,
        v0=np.zeros(robot.nv),
        duration=duration,
        control_period=control_period,
        split=split,
        settings=settings,
        run_options={"saturate": True} if constraints == "clip" else {},
    )


def _make_controller(
    kind: str,
    design: GainDesign,
    q0: np.ndarray,
    duration: float,
    control_period: float | None,
    limits: JointLimits | None = None,
) -> Controller:
    """The robust law of ``design`` or one of its baselines, all with the same K, α (see :func:`pose_scenario`),
    meeting ``limits`` when given."""
    known, task, reference, K, alpha = design.model, design.task, design.reference, design.K, design.alpha
    posture = design.posture
    if kind == "robust":
        return design.controller(control_period=control_period, limits=limits)
    if kind == "computed_torque":
        return RobustTaskSpaceController(known, task, reference, K=K, alpha=alpha, rho=0.0, bounds=design.bounds,
                                         posture=posture, task_metric=design.metric, limits=limits)  # fmt: skip
    if kind == "osc":
        Kp = K + alpha**2
        return OperationalSpaceController(known, task, reference, Kp=Kp, Kd=2.0 * np.sqrt(Kp), posture=posture,
                                          limits=limits)  # fmt: skip
    if kind == "joint_pd":
        return joint_pd_baseline(known, task, reference, q0, duration, K + alpha**2, limits=limits)
    raise InvalidArgument(f"`controller` must be one of {list(CONTROLLERS)}, got {kind!r}")


_POSE_KEYS = (
    "name", "seed", "duration", "control_period", "amplitude", "period", "rotation_amplitude", "rotation_axis",
    "rotation_scale", "mass_error", "payload", "payload_bound", "friction", "disturbance", "bandwidth", "rate_dt",
    "phi_floor", "phi_rate", "normalise", "controller", "effort_scale", "constraints", "rate_limit",
)  # fmt: skip


#: The limits case of an arm (:func:`limits_scenario`): the keywords of :func:`pose_scenario` that make it. The
#: Panda's: its figure-eight in 3 s instead of 4 (at 40 % of the torque the shoulder's demand then exceeds its limit
#: for a while), the Franka's torque-rate limit (1000 N·m/s) and the wrist (joint 7) started 1.73 rad further round,
#: so that the path's IK comes within 0.8° of its stop (2.8973 rad, at t = 2.28 s) and the unconstrained law's own
#: null-space motion takes it 1.5° past.
LIMITS_CASE: dict[str, dict[str, Any]] = {
    "panda": {"home": (0.0, -0.5, 0.0, -2.2, 0.0, 1.8, 2.515), "period": 3.0, "rate_limit": 1000.0},
}


def limits_scenario(name: str = "panda", *, constraints: str = "qp", effort_scale: float = 0.4,
                    **kwargs: Any) -> Scenario:  # fmt: skip
    """An arm's limits case (:data:`LIMITS_CASE`): :func:`pose_scenario` with ``effort_scale`` × its effort limits
    and the limits met by the QP inside the law (``constraints="qp"``), clipped (``"clip"``) or not at all
    (``"none"``). Keywords override the case's (and go to :func:`pose_scenario`)."""
    options = {**LIMITS_CASE.get(name, {}), **kwargs}
    return pose_scenario(name, constraints=constraints, effort_scale=effort_scale, **options)


def panda_limits(**kwargs: Any) -> Scenario:
    """The Panda's limits case (issue 29): see :func:`limits_scenario` and :data:`LIMITS_CASE`."""
    return limits_scenario("panda", **kwargs)


def panda_pose(**kwargs: Any) -> Scenario:
    """Franka Panda (fingers locked, 7 DoF, m = 6 < n): see :func:`pose_scenario` for the case and keywords."""
    return pose_scenario("panda", **kwargs)


def ur5_pose(**kwargs: Any) -> Scenario:
    """UR5 (6 DoF, m = n = 6): see :func:`pose_scenario` for the case and keywords."""
    return pose_scenario("ur5", **kwargs)


def home_configuration(robot: RobotModel, *, samples: int = 300, seed: int = 0) -> np.ndarray:
    """A well-conditioned start configuration: the best of random samples inside the middle of the limits.

    Samples joints in the middle half of their range (ranges wider than ±π are
    clipped to ±π/2 around the middle) and keeps the one with the largest
    smallest singular value of the 3 × nv position Jacobian.
    """
    model = robot.model
    rng = np.random.default_rng(seed)
    lo = np.array(model.lowerPositionLimit, float)
    hi = np.array(model.upperPositionLimit, float)
    best, best_score = robot.neutral, -1.0
    for _ in range(samples):
        if robot.nq == robot.nv:
            mid = np.where(np.isfinite(lo + hi), 0.5 * (lo + hi), 0.0)
            half = np.minimum(np.where(np.isfinite(hi - lo), 0.25 * (hi - lo), np.pi / 2), np.pi / 2)
            q = rng.uniform(mid - half, mid + half)
        else:
            q = pin.integrate(model, robot.neutral, rng.uniform(-np.pi / 2, np.pi / 2, robot.nv))
        J = pin.computeFrameJacobian(model, robot.data, q, robot.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
        score = float(np.linalg.svd(J, compute_uv=False)[-1]) if robot.nv >= 3 else 0.0
        if score > best_score:
            best, best_score = q, score
    return np.asarray(best)


def any_arm(
    name: str,
    *,
    ee_frame: str | None = None,
    urdf: str | None = None,
    radius: float = 0.03,
    omega: float = 2.0,
    duration: float = 2.0,
    control_period: float | None = 1e-3,
    seed: int = 0,
    mass_error: float = 0.1,
    K: float | None = None,
    alpha: float | None = None,
    bandwidth: float = 0.02,
    rate_dt: float = 1.0,
    controller: str = "robust",
) -> Scenario:
    r"""A small 3-D position circle for any arm ``example_robot_data`` ships (or a URDF file).

    The circle (``radius`` [m], ``omega`` [rad/s]) lies in a plane tilted 45°
    about x through the end effector's start position; the arm starts at rest
    at :func:`home_configuration`. The true link inertias are off by
    ``U(1 ± mass_error)`` with small friction (0.2 % of the effort limit) and
    disturbance (0.5 %); the controller knows the nominal model, and every setting
    of the robust law comes from :func:`~robust_ts.control.design.design_gains` for the
    uncertainty set of exactly those perturbations (ρ derived, the mass interval's
    bounds, the task metric at the start, K and α from the control rate, ε along the
    path, an inertia-weighted posture); the design is in ``settings["design"]`` and
    warns (:class:`~robust_ts.control.design.GainDesignWarning`) when it cannot certify the run.
    """

    if urdf is not None:
        robot = RobotModel.from_urdf(urdf, ee_frame=ee_frame or "tool")
    else:
        robot = RobotModel.from_example_robot_data(name, ee_frame=ee_frame, locked_joints=LOCKED_JOINTS.get(name, ()))
    if robot.nv < 3:
        raise InvalidArgument(f"any_arm needs an arm with at least 3 joints for a 3-D circle; {name!r} has {robot.nv}")
    rng = np.random.default_rng(seed)
    q0 = np.asarray(HOME[name], float) if name in HOME and urdf is None else home_configuration(robot)
    split, uncertainty = _uncertainty(robot, rng, mass_error, 0.0, 0.002, 0.005, q0)
    p0 = robot.frame_pose(q0).translation
    u = np.array([1.0, 0.0, 0.0])
    w = np.array([0.0, np.sqrt(0.5), np.sqrt(0.5)])
    reference = Circle(p0 - radius * u, radius, omega, u=u, w=w)
    task = PositionTask("xyz")
    design = design_gains(
        split.known, task, reference, uncertainty, control_period if control_period is not None else 1e-3,
        q0=q0, duration=min(duration, 2.0 * np.pi / omega), bandwidth=bandwidth, K=K, alpha=alpha,
        max_loop_gain=rate_dt,
    )  # fmt: skip
    ctrl = _make_controller(controller, design, q0, duration, control_period)
    return Scenario(
        name=f"{robot.name}_circle" + ("" if controller == "robust" else f"_{controller}"),
        plant=split.true,
        controller=ctrl,
        q0=q0,
        v0=np.zeros(robot.nv),
        duration=duration,
        control_period=control_period,
        split=split,
        settings={"name": name, "radius": radius, "omega": omega, "K": design.K, "alpha": design.alpha,
                  "epsilon": design.epsilon, "mass_error": mass_error, "seed": seed, "controller": controller,
                  "design": design, "uncertainty": uncertainty},
    )  # fmt: skip
