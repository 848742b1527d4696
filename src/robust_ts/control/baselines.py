r"""Baseline controllers to compare the robust law with.

Each is a callable ``ctrl(t, q, v) -> tau`` exposing ``.model`` (the known
:class:`~robust_ts.model.RobotModel`), ``.task``, ``.reference`` and ``.last``
(diagnostics of the last call), like
:class:`~robust_ts.control.robust.RobustTaskSpaceController`:

- :class:`JointPDGravity`: joint PD around an IK joint trajectory plus the known
  gravity, ``τ = K_p (q_d ⊖ q) + K_d (q̇_d − q̇) + g_k(q)``;
- :func:`computed_torque`: the task-space computed-torque law, i.e. the robust
  controller with ``ρ = 0`` (``u_r = 0``);
- :class:`OperationalSpaceController`: Khatib's operational-space controller
  ``f = Λ_k (ẍ_d − J̇q̇ + K_d ė + K_p e) + Λ_k J M_k⁻¹ h_k``, i.e.
  ``Λ_k(ẍ_d + K_d ė + K_p e) + μ_k``, with the same null-space posture term.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from robust_ts._validate import dynamics_choice, per_joint, positive, time, vector
from robust_ts.contracts import CompiledStep, Reference
from robust_ts.control.engine import DiagnosticsLog, LawEngine, LawSpec
from robust_ts.control.phi import ExponentialDecay
from robust_ts.control.posture import Posture, task_posture
from robust_ts.control.robust import (
    RobustTaskSpaceController,
    check_task_controller,
    limited_diagnostics,
    limited_step,
)
from robust_ts.control.self_check import verify_limits, verify_step
from robust_ts.errors import InvalidArgument
from robust_ts.kernels.abi import Gains
from robust_ts.model.robot import RobotModel
from robust_ts.tasks.base import Task
from robust_ts.tasks.pose import PoseTask
from robust_ts.uncertainty.bounds import MassIntervalBounds
from robust_ts.uncertainty.rho import PolynomialBound

if TYPE_CHECKING:
    from robust_ts.control.constrained import ConstrainedLog
    from robust_ts.control.limits import JointLimits

JointReference = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class BaselineDiagnostics:
    """What one call of a baseline computed.

    Attributes:
        t: Time in [s].
        e, de: Task error and its derivative (``None`` if not computed). ``(m,)``
        tau: Joint torque returned. ``(nv,)``
        sigma: ``sqrt(λmin/λmax)`` of ``J M_k⁻¹ Jᵀ`` (task-space controllers).
        constraints: With ``limits=``, the step's :class:`~robust_ts.control.constrained.LimitReport`.
    """

    t: float
    e: np.ndarray | None
    de: np.ndarray | None
    tau: np.ndarray
    sigma: float = float("nan")
    constraints: Any = None


def computed_torque(model: RobotModel, task: Task, reference: Reference, **kwargs: Any) -> RobustTaskSpaceController:
    r"""Task-space computed torque: :class:`RobustTaskSpaceController` with ``ρ = 0``.

    .. math::  f = \Lambda_k(\ddot x_d + \alpha\dot e + K e + \alpha r) + \mu_k

    Keywords go to the controller (``K``, ``alpha``, ``posture``, ``limits``, ...); ``rho``
    is not allowed.
    """
    if "rho" in kwargs:
        raise InvalidArgument("computed_torque has rho = 0 by definition; do not pass `rho`")
    return RobustTaskSpaceController(model, task, reference, rho=0.0, **kwargs)


class OperationalSpaceController:
    r"""Khatib's operational-space controller on the known model.

    .. math::
        f &= \Lambda_k(\ddot x_d - \dot J\dot q + K_d\,\dot e + K_p\,e) + \Lambda_k J M_k^{-1} h_k \\
        \tau &= J^\top f + (I - J^\top \bar J_k^\top)\,\tau_0,\qquad \bar J_k = M_k^{-1} J^\top \Lambda_k

    (``ẍ_d − J̇q̇`` is the task's ``drift``). With an exact model the task error
    obeys ``ë + K_d ė + K_p e = 0``. It runs the robust law's operational-space core
    (:mod:`robust_ts.kernels.law`, with ``u_r = 0`` and these gains), so near rank
    loss ``J M_k⁻¹ Jᵀ`` is damped exactly as in
    :class:`~robust_ts.control.robust.RobustTaskSpaceController`.

    Args:
        model: The known model.
        task: The task; its frame defaults to ``model.ee_frame``.
        reference: ``reference(t) -> (x_d, ẋ_d, ẍ_d)``.
        Kp: Stiffness ``K_p`` > 0 in [1/s²].
        Kd: Damping ``K_d`` > 0 in [1/s]; default ``2 sqrt(K_p)`` (critical).
        posture: Null-space posture for m < n (default: PD to the neutral configuration).
        singular_threshold, max_damping, dynamics, limits: As for the robust controller.
    """

    #: :meth:`__call__` without input checks: the engine's compiled step.
    compute: Callable[[float, np.ndarray, np.ndarray], np.ndarray]

    def __init__(
        self,
        model: RobotModel,
        task: Task,
        reference: Reference,
        *,
        Kp: float = 500.0,
        Kd: float | None = None,
        posture: Posture | None = None,
        singular_threshold: float = 0.05,
        max_damping: float = 2.5e-3,
        dynamics: str | None = None,
        limits: JointLimits | None = None,
    ) -> None:
        check_task_controller(model, task, reference)
        self.dynamics = dynamics_choice(dynamics)
        self.model, self.task, self.reference = model, task, reference
        self.frame = task.frame or model.ee_frame
        self._fid = model.frame_id(self.frame)
        self.Kp = positive(Kp, "Kp")
        self.Kd = 2.0 * np.sqrt(self.Kp) if Kd is None else positive(Kd, "Kd")
        self.redundant = task.m < model.nv
        self.posture = task_posture(posture, model, task.m)
        self.singular_threshold = positive(singular_threshold, "singular_threshold")
        self.max_damping = positive(max_damping, "max_damping", allow_zero=True)
        self._engine = LawEngine(
            LawSpec(
                model=model, task=task, reference=reference, frame=self.frame, K=1.0, alpha=1.0, epsilon=1.0,
                phi=ExponentialDecay(), rho=PolynomialBound(0.0), bounds=MassIntervalBounds(), known_dynamics=True,
                posture=self.posture, singular_threshold=self.singular_threshold, max_damping=self.max_damping,
                task_metric=None, control_period=None, max_loop_gain=1.0, gains=Gains.OSC, osc_kp=self.Kp,
                osc_kd=self.Kd, dynamics=self.dynamics,
            )
        )  # fmt: skip
        self.compute = self._engine.compute
        #: The compiled step against the reference law (:func:`~robust_ts.control.self_check.verify_step`).
        self.step_check = verify_step(self)
        #: The limits the step meets (``None``: none; :mod:`robust_ts.control.constrained`).
        self.limits = limits
        self._limited, self._call = limited_step(self, limits, self._engine.compute, self._engine.call)
        if self._limited is not None:
            self.compute = self._limited.compute
            # the check above is the law's (τ_law against the reference law); the limits layer's compiled q̈ beside it
            self.step_check = verify_limits(self.step_check, self._limited)

    def __call__(self, t: float, q: npt.ArrayLike, v: npt.ArrayLike) -> np.ndarray:
        """Joint torque at time ``t`` and state ``(q, v)``. ``(nv,)`` (a buffer the next call reuses).

        Raises:
            InvalidArgument: ``q`` or ``v`` of the wrong shape, or ``t``, ``q``, ``v`` not finite.
        """
        return self._call(t, q, v)  # the engine's checked step (LawEngine.call), as the robust law's

    @property
    def last(self) -> BaselineDiagnostics | None:
        """Diagnostics of the last call, ``None`` before the first (with limits: the torque returned and the
        step's :class:`~robust_ts.control.constrained.LimitReport` in ``constraints``)."""
        d = self._engine.last
        if d is None:
            return None
        return limited_diagnostics(BaselineDiagnostics(t=d.t, e=d.e, de=d.de, tau=d.tau, sigma=d.sigma), self._limited)

    def new_log(self, capacity: int) -> DiagnosticsLog | ConstrainedLog:
        """An empty :class:`~robust_ts.control.engine.DiagnosticsLog` of this controller's steps (with limits, a
        :class:`~robust_ts.control.constrained.ConstrainedLog` over it)."""
        log = DiagnosticsLog(self._engine, capacity)
        return log if self._limited is None else self._limited.new_log(log, capacity)

    def compiled_step(self, log: Any) -> CompiledStep | None:
        """This controller's step for a simulator's compiled loop, logging into ``log`` (``None`` if a piece of it
        runs in Python, :meth:`~robust_ts.control.engine.LawEngine.compiled_step`, with limits, or if ``compute``
        was replaced)."""
        if self._limited is not None or self.compute is not self._engine.compute:
            return None
        return self._engine.compiled_step(log)

    @property
    def engine(self) -> LawEngine:
        """The compiled step (the robust law's operational-space core with the OSC gains)."""
        return self._engine

    def __reduce__(self) -> tuple[Any, ...]:
        kwargs = dict(Kp=self.Kp, Kd=self.Kd, posture=self.posture, singular_threshold=self.singular_threshold,
                      max_damping=self.max_damping, dynamics=self.dynamics, limits=self.limits)  # fmt: skip
        return _rebuild_osc, (self.model, self.task, self.reference, kwargs)

    def __repr__(self) -> str:
        return f"OperationalSpaceController(model={self.model.name!r}, task={self.task!r}, Kp={self.Kp}, Kd={self.Kd})"


def _rebuild_osc(model: RobotModel, task: Task, reference: Reference, kwargs: dict) -> OperationalSpaceController:
    return OperationalSpaceController(model, task, reference, **kwargs)


class IKJointTrajectory:
    r"""A joint trajectory ``(q_d, q̇_d, q̈_d)(t)`` from inverse kinematics of a task reference.

    IK is solved at ``n`` knots on ``[0, duration]`` (each seeded by the previous
    solution, the first by ``q_seed``), the knots are expressed as tangent
    vectors ``δ_k = q_k ⊖ q_seed`` and joined by a cubic spline, so
    ``q_d(t) = q_seed ⊕ δ(t)``, ``q̇_d = δ̇(t)``, ``q̈_d = δ̈(t)`` (exact for
    1-DoF joints, continuous ones included).

    Args:
        model: The model to solve IK on.
        reference: The task reference (vector positions or ``SE3`` poses).
        duration: Time span in [s].
        q_seed: Initial guess and origin of the tangent vectors. ``(nq,)``
        task: The task the reference belongs to (selects position rows and
            whether orientation is enforced).
        knots_per_second: IK knots per second.
    """

    def __init__(
        self,
        model: RobotModel,
        reference: Reference,
        duration: float,
        q_seed: npt.ArrayLike,
        task: Task,
        *,
        knots_per_second: float = 100.0,
    ) -> None:
        from scipy.interpolate import CubicSpline

        duration = positive(duration, "duration")
        q = vector(q_seed, model.nq, "q_seed")
        self.model, self.q_seed = model, q.copy()
        n = max(4, int(np.ceil(duration * positive(knots_per_second, "knots_per_second"))) + 1)
        times = np.linspace(0.0, duration, n)
        deltas = np.empty((n, model.nv))
        pose = isinstance(task, PoseTask)
        axes: Sequence[int] | None = None
        if not pose:
            axes = [int(i) for i in task.rows]
        rotate = pose and len(task.rotation_rows) == 3
        for k, t in enumerate(times):
            x_d = reference(float(t))[0]
            if pose:
                position = x_d.translation
                rotation = x_d.rotation if rotate else None
            else:
                position = np.zeros(3)
                position[axes] = x_d
                rotation = None
            q = model.inverse_kinematics(position, q, rotation=rotation, axes=axes, tol=1e-9)
            deltas[k] = pin.difference(model.model, self.q_seed, q)
        self._spline = CubicSpline(times, deltas, axis=0, bc_type="clamped")
        self._d1, self._d2 = self._spline.derivative(1), self._spline.derivative(2)
        self.duration = duration

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = min(max(t, 0.0), self.duration)
        q = pin.integrate(self.model.model, self.q_seed, self._spline(t))
        return q, self._d1(t), self._d2(t)


class JointPDGravity:
    r"""Joint-space PD plus gravity compensation around a joint trajectory.

    .. math::  \tau = K_p\,(q_d \ominus q) + K_d\,(\dot q_d - \dot q) + g_k(q)

    Args:
        model: The known model (for ``g_k``).
        task: The task (only to report its error, like the other controllers).
        reference: The task reference (reported; the law tracks ``joint_reference``).
        joint_reference: ``(q_d, q̇_d, q̈_d)(t)``, e.g. an :class:`IKJointTrajectory`.
        Kp: Joint stiffness in [N·m/rad], scalar or per joint.
        Kd: Joint damping in [N·m·s/rad], scalar or per joint.
        limits: As for the robust controller (:mod:`robust_ts.control.constrained`; a joint-space law: the QP's
            metric is ``M_k⁻¹``).
    """

    #: The QP layer's cue: no task share (:mod:`robust_ts.control.constrained`).
    joint_space = True

    def __init__(
        self,
        model: RobotModel,
        task: Task,
        reference: Reference,
        joint_reference: JointReference,
        *,
        Kp: float | npt.ArrayLike = 400.0,
        Kd: float | npt.ArrayLike = 40.0,
        limits: JointLimits | None = None,
    ) -> None:
        if not isinstance(model, RobotModel):
            raise InvalidArgument(f"`model` must be a RobotModel, got {type(model).__name__}")
        if not callable(joint_reference):
            raise InvalidArgument("`joint_reference` must be callable as joint_reference(t) -> (q_d, v_d, a_d)")
        self.model, self.task, self.reference = model, task, reference
        self.joint_reference = joint_reference
        self.frame = task.frame or model.ee_frame
        self.Kp = per_joint(Kp, model.nv, "Kp")
        self.Kd = per_joint(Kd, model.nv, "Kd")
        if np.any(self.Kp <= 0) or np.any(self.Kd <= 0):
            raise InvalidArgument("`Kp` and `Kd` must be positive")
        self._last: BaselineDiagnostics | None = None
        #: The limits the step meets (``None``: none; :mod:`robust_ts.control.constrained`).
        self.limits = limits
        law = self._law
        self._limited, _ = limited_step(self, limits, law, law)
        if self._limited is not None:
            self.compute = self._limited.compute  # type: ignore[method-assign,assignment]

    def __call__(self, t: float, q: npt.ArrayLike, v: npt.ArrayLike) -> np.ndarray:
        """Joint torque at time ``t`` and state ``(q, v)``. ``(nv,)``

        Raises:
            InvalidArgument: ``q`` or ``v`` of the wrong shape, or ``t``, ``q``, ``v`` not finite.
        """
        return self.compute(time(t), vector(q, self.model.nq, "q"), vector(v, self.model.nv, "v"))

    def compute(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """:meth:`__call__` without input checks."""
        return self._law(t, q, v)

    def _law(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        q_d, v_d, _ = self.joint_reference(t)
        g = pin.computeGeneralizedGravity(self.model.model, self.model.data, q)
        tau = self.Kp * pin.difference(self.model.model, q, q_d) + self.Kd * (v_d - v) + g
        self._last = BaselineDiagnostics(t=t, e=None, de=None, tau=tau)
        return tau

    @property
    def last(self) -> BaselineDiagnostics | None:
        """Diagnostics of the last call, ``None`` before the first (with limits: the torque returned and the
        step's :class:`~robust_ts.control.constrained.LimitReport` in ``constraints``)."""
        return limited_diagnostics(self._last, self._limited)

    def __repr__(self) -> str:
        return f"JointPDGravity(model={self.model.name!r}, Kp={self.Kp.tolist()}, Kd={self.Kd.tolist()})"
