r"""The robust task-space tracking law of the source paper, for any arm.

With the known model's ``M_k``, ``h_k`` and the task Jacobian ``J`` (m × n,
m ≤ n), the controller computes

.. math::
    \Lambda_k &= (J M_k^{-1} J^\top)^{-1}, \qquad
    \mu_k = \Lambda_k (J M_k^{-1} h_k - \dot J \dot q) \\
    r &= \alpha e + \dot e, \qquad Z = [e; \dot e] \\
    f &= \Lambda_k(\ddot x_d + \alpha \dot e + K e + \alpha r) + \mu_k + u_r
        &&\text{(Eq. 18)} \\
    u_r &= \frac{\gamma\,\rho\,\bar A}{\underline A\,(\|\gamma\| + \varepsilon\varphi(t))},
        \quad \gamma = \bar A \rho\, r &&\text{(Eq. 42)} \\
    \tau &= J^\top f + (I - J^\top \bar J_k^\top)\,\tau_0, \quad
        \bar J_k = M_k^{-1} J^\top \Lambda_k &&\text{(null space, m < n)}

For m = n, ``Λ_k = J⁻ᵀ M_k J⁻¹`` and ``μ_k = J⁻ᵀ h_k − Λ_k J̇ q̇`` are the
paper's ``A_k`` and ``N_k`` (Eq. 14–15). With ``V = ½K‖e‖² + ½‖r‖²`` the closed
loop satisfies ``V̇ ≤ −α(K‖e‖² + ‖r‖²) + εφ(t)`` whenever ‖ΔA‖ ≤ ρ and
``A̲ ≤ λ(J M⁻¹ Jᵀ) ≤ Ā`` (Eq. 30, 47).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace as _replace
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from robust_ts._validate import dynamics_choice, positive
from robust_ts.contracts import CompiledStep, InertiaBounds, Reference, RhoBound
from robust_ts.control.diagnostics import ControllerDiagnostics
from robust_ts.control.engine import DiagnosticsLog, LawEngine, LawSpec
from robust_ts.control.phi import ExponentialDecay, as_phi
from robust_ts.control.posture import Posture, task_posture
from robust_ts.control.self_check import verify_limits, verify_step
from robust_ts.control.task_metric import _metric
from robust_ts.errors import InvalidArgument
from robust_ts.model.robot import RobotModel
from robust_ts.tasks.base import Task
from robust_ts.uncertainty.bounds import MassIntervalBounds
from robust_ts.uncertainty.rho import PolynomialBound, as_rho_bound

if TYPE_CHECKING:
    from robust_ts.control.constrained import ConstrainedLog, LimitedStep
    from robust_ts.control.limits import JointLimits

RhoFunction = Callable[[np.ndarray, float], float]
PhiFunction = Callable[[float], float]


class RobustTaskSpaceController:
    r"""The paper's robust task-space controller (Eq. 18 and 42), generalised to m ≤ n.

    Args:
        model: The controller's *known* model.
        task: The task (e.g. ``PositionTask("xz")``); its frame defaults to
            ``model.ee_frame``.
        reference: ``reference(t) -> (x_d, ẋ_d, ẍ_d)``.
        K: Position gain ``K`` > 0 in [1/s²].
        alpha: ``α`` > 0 in [1/s]; the sliding surface ``r = αe + ė``.
        epsilon: ``ε`` > 0 of Eq. 42.
        phi: ``φ(t)`` > 0; default the paper's ``e^{−0.2 t}``
            (:class:`~robust_ts.control.phi.ExponentialDecay`). A numba function
            (``numba.njit(lambda t: ...)``, or :class:`~robust_ts.control.phi.CompiledPhi`) runs inside the
            compiled step; any other callable runs in Python at every step (a ``PythonPathWarning`` says so).
        rho: Bound on ‖ΔA‖: a :class:`~robust_ts.uncertainty.rho.PolynomialBound`, a
            :class:`~robust_ts.uncertainty.rho.DerivedRho`, a numba function ``ρ(Z, t)`` of
            ``Z = [e; ė]`` (``numba.njit(lambda Z, t: ...)``, or
            :class:`~robust_ts.uncertainty.rho.CompiledRho`: it runs inside the compiled step), any other
            callable ``ρ(Z, t)`` (in Python), or a number (0 turns the robust term off:
            the computed-torque baseline).
        bounds: ``(Ā, A̲)`` of the true ``J M⁻¹ Jᵀ``: a
            :class:`~robust_ts.uncertainty.bounds.MassIntervalBounds` (default ``[0.5, 1.5]``)
            :class:`~robust_ts.uncertainty.bounds.PayloadBounds` (mass interval plus an
            unknown payload; state dependent) or :class:`~robust_ts.uncertainty.bounds.FixedBounds`.
        known_dynamics: ``False`` is the paper's "no model" case ``Λ_k = I``
            with no known ``h_k``: ``f = ẍ_d − J̇q̇ + αė + Ke + αr + u_r`` (``J̇q̇``
            is kinematics, so it stays). The model still gives the kinematics,
            the eigenvalue bounds and, for m < n, the null-space projector and
            an inertia-weighted posture.
        posture: Null-space posture task for m < n; default a PD towards the
            model's neutral configuration.
        singular_threshold: ``σ₀``: below it ``J M_k⁻¹ Jᵀ`` is damped and a
            :class:`SingularityWarning` is issued (once per controller).
        max_damping: ``δ_max``: damping at ``σ = 0``, relative to ``λmax``.
        task_metric: A constant invertible ``S`` (m × m): the law is applied in
            the task coordinates ``x' = S x`` (``e' = S e``, ``J' = S J``, ...)
            and mapped back by ``τ = J'ᵀ f'``. The computed-torque part does not
            change (it is coordinate free); the robust term, the eigenvalue
            bounds, ``V`` and the singularity monitor are those of the new
            coordinates. ``S = Φ_k(q₀)^{-1/2}`` (:func:`inertia_metric`) makes
            ``J' M_k⁻¹ J'ᵀ ≈ I`` near ``q₀``, so that one robust gain suits every
            task direction. ``None``: ``S = I``.
        control_period: If set, the period ``dt`` [s] the law runs at (sampled-data
            guard): φ then gets the boundary-layer floor
            ``φ_min = dt Ā³ρ² / (g A̲ ε)``, which keeps the boundary layer's discrete
            loop gain ``dt · Ā · κ ≤ g`` (``κ = Ā²ρ²/(A̲εφ)``): the layer is never
            thinner than one sample can resolve, so the robust term cannot chatter
            (see :mod:`robust_ts.control.sampling`).
        max_loop_gain: ``g`` above (``≤ 1`` keeps the discrete pole ``1 − dt λ κ`` of
            the fastest direction in ``[0, 1)``).
        dynamics: Who computes ``M_k``, ``h_k``, the frame's placement, ``J`` and ``J̇q̇``: ``"compiled"`` (the
            step's own mirror of Pinocchio's CRBA and RNEA, :mod:`robust_ts.kernels.kinematics` and
            :mod:`robust_ts.kernels.rnea`; every joint 1-DoF revolute or prismatic), ``"pinocchio"`` (``pin.crba``
            and ``pin.nonLinearEffects`` before the step: the reference) or ``None``: compiled where the model
            allows. The two agree to round-off.
        limits: A :class:`~robust_ts.control.limits.JointLimits` (torque, torque-rate, joint position and velocity
            limits): each step's torque is then the QP closest to the law's that meets them
            (:mod:`robust_ts.control.constrained`), exactly the law's where that already does; ``last.constraints``
            says which were active. ``None``: the law as it is.

    The damped operational-space inertia near rank loss is

    .. math::  \Lambda_k = (J M_k^{-1} J^\top + \delta\,\lambda_{max} I)^{-1},\quad
               \delta = \delta_{max}\,(1 - \sigma^2/\sigma_0^2)\ \text{if}\ \sigma < \sigma_0\ \text{else}\ 0

    with ``σ² = λmin/λmax`` of ``J M_k⁻¹ Jᵀ``: it keeps ``Λ_k`` bounded (so
    does the torque) where ``J`` loses rank, and is exactly the paper's law
    elsewhere. There the robust term's ``A̲`` uses the damped ``λmin + δ λmax``
    too (``λmin → 0`` would make ``u_r`` unbounded); the paper's proof assumes a
    full-rank J, so its eigenvalue bound is not claimed while ``damping > 0``.
    """

    #: :meth:`__call__` without input checks (for simulators that already checked): the engine's compiled step.
    compute: Callable[[float, np.ndarray, np.ndarray], np.ndarray]

    def __init__(
        self,
        model: RobotModel,
        task: Task,
        reference: Reference,
        *,
        K: float = 1.0,
        alpha: float = 0.3,
        epsilon: float = 30.0,
        phi: PhiFunction | None = None,
        rho: RhoBound | RhoFunction | float = 0.0,
        bounds: InertiaBounds | None = None,
        known_dynamics: bool = True,
        posture: Posture | None = None,
        singular_threshold: float = 0.05,
        max_damping: float = 2.5e-3,
        task_metric: npt.ArrayLike | None = None,
        control_period: float | None = None,
        max_loop_gain: float = 0.6,
        dynamics: str | None = None,
        limits: JointLimits | None = None,
    ) -> None:
        check_task_controller(model, task, reference)
        self.dynamics = dynamics_choice(dynamics)
        self.task_metric = None if task_metric is None else _metric(task_metric, task.m)
        self.control_period = None if control_period is None else positive(control_period, "control_period")
        self.max_loop_gain = positive(max_loop_gain, "max_loop_gain")
        self.model = model
        self.task = task
        self.reference = reference
        self.frame = task.frame or model.ee_frame
        m, n = task.m, model.nv
        self.K = positive(K, "K")
        self.alpha = positive(alpha, "alpha")
        self.epsilon = positive(epsilon, "epsilon")
        self.phi = as_phi(phi) if phi is not None else ExponentialDecay(1.0, 0.2)
        if not callable(self.phi):
            raise InvalidArgument("`phi` must be callable as phi(t) -> float")
        self.rho: RhoBound = as_rho_bound(rho)
        self.robust = not (isinstance(self.rho, PolynomialBound) and self.rho == PolynomialBound(0.0))
        self.bounds: InertiaBounds = bounds if bounds is not None else MassIntervalBounds(0.5, 1.5)
        if not isinstance(self.bounds, InertiaBounds):
            raise InvalidArgument(f"`bounds` must implement at_state(q, J, eig_min, eig_max), got {self.bounds!r}")
        self.known_dynamics = bool(known_dynamics)
        self.redundant = m < n
        self.posture = task_posture(posture, model, m)
        self.singular_threshold = positive(singular_threshold, "singular_threshold")
        self.max_damping = positive(max_damping, "max_damping", allow_zero=True)
        self._engine = LawEngine(self._spec())
        self._nq, self._nv = (model.nq,), (n,)
        self.compute = self._engine.compute
        #: The compiled step against the reference law at fixed states (:func:`~.self_check.verify_step`; a
        #: disagreement raised :class:`~robust_ts.errors.CompiledStepMismatch` here).
        self.step_check = verify_step(self)
        #: The limits the step meets (``None``: none; :mod:`robust_ts.control.constrained`).
        self.limits = limits
        self._limited, self._call = limited_step(self, limits, self._engine.compute, self._engine.call)
        if self._limited is not None:
            self.compute = self._limited.compute
            # the check above is the law's (τ_law against the reference law); the limits layer's compiled q̈ beside it
            self.step_check = verify_limits(self.step_check, self._limited)
        self._frozen = True

    def __setattr__(self, name: str, value: Any) -> None:
        if getattr(self, "_frozen", False) and not name.startswith("_"):
            raise InvalidArgument(
                f"a controller's settings are fixed at construction (they are compiled into its step): "
                f"build a new RobustTaskSpaceController instead of setting `{name}`"
            )
        object.__setattr__(self, name, value)

    def _spec(self) -> LawSpec:
        return LawSpec(
            model=self.model, task=self.task, reference=self.reference, frame=self.frame, K=self.K,
            alpha=self.alpha, epsilon=self.epsilon, phi=self.phi, rho=self.rho, bounds=self.bounds,
            known_dynamics=self.known_dynamics, posture=self.posture, singular_threshold=self.singular_threshold,
            max_damping=self.max_damping, task_metric=self.task_metric, control_period=self.control_period,
            max_loop_gain=self.max_loop_gain, dynamics=self.dynamics,
        )  # fmt: skip

    @property
    def m(self) -> int:
        """Task dimension."""
        return self.task.m

    def __call__(self, t: float, q: npt.ArrayLike, v: npt.ArrayLike) -> np.ndarray:
        """Joint torque ``τ`` at time ``t`` and state ``(q, v)``. ``(nv,)``

        The returned array is a buffer the next call reuses: copy it to keep it.

        Raises:
            InvalidArgument: ``q`` or ``v`` of the wrong shape, or ``t``, ``q``, ``v`` not finite.
        """
        return self._call(t, q, v)  # the engine's checked step (LawEngine.call), or that and the limits

    @property
    def last(self) -> ControllerDiagnostics | None:
        """Diagnostics of the last call (a fresh :class:`ControllerDiagnostics`), ``None`` before the first; with
        limits, ``tau`` is the torque returned and ``constraints`` the step's
        :class:`~robust_ts.control.constrained.LimitReport`."""
        return limited_diagnostics(self._engine.last, self._limited)

    @property
    def engine(self) -> LawEngine:
        """The compiled step this controller runs (:class:`~robust_ts.control.engine.LawEngine`)."""
        return self._engine

    @property
    def rho_terms(self) -> dict[str, float]:
        """The terms of a derived ρ (:class:`~robust_ts.uncertainty.rho.DerivedRho`) at the last call:
        ``A_u``, ``inertia`` (= A_u·kin), ``xi_c``, ``xi_g``, ``xi_f_t`` and ``rho``; empty for other bounds."""
        return self._engine.rho_terms

    @property
    def min_sigma(self) -> float:
        """Smallest ``σ`` seen so far (``inf`` before the first call)."""
        return self._engine.min_sigma

    def new_log(self, capacity: int) -> DiagnosticsLog | ConstrainedLog:
        """An empty :class:`~robust_ts.control.engine.DiagnosticsLog` of this controller's steps (with limits, a
        :class:`~robust_ts.control.constrained.ConstrainedLog` over it)."""
        log = DiagnosticsLog(self._engine, capacity)
        return log if self._limited is None else self._limited.new_log(log, capacity)

    def compiled_step(self, log: Any) -> CompiledStep | None:
        """This controller's step for a simulator's compiled loop, logging into ``log`` (``None`` if a piece of it
        runs in Python, :meth:`~robust_ts.control.engine.LawEngine.compiled_step`, with limits (the QP runs in
        Python), or if ``compute`` was replaced)."""
        if self._limited is not None or self.compute is not self._engine.compute:
            return None
        return self._engine.compiled_step(log)

    def compiled(self) -> RobustTaskSpaceController:
        """The controller itself: every call already runs the compiled law (kept for older code)."""
        return self

    def replace(self, **changes: Any) -> RobustTaskSpaceController:
        """A new controller with the same settings but ``changes`` (any keyword of the constructor)."""
        kwargs = self._init_arguments()
        unknown = set(changes) - set(kwargs)
        if unknown:
            raise InvalidArgument(f"unknown setting(s) {sorted(unknown)}; known: {sorted(kwargs)}")
        kwargs.update(changes)
        return _rebuild(type(self), kwargs)

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle and copy by rebuilding (new buffers, new addresses)."""
        return _rebuild, (type(self), self._init_arguments())

    def _init_arguments(self) -> dict[str, Any]:
        return dict(
            model=self.model, task=self.task, reference=self.reference, K=self.K, alpha=self.alpha,
            epsilon=self.epsilon, phi=self.phi, rho=self.rho, bounds=self.bounds, known_dynamics=self.known_dynamics,
            posture=self.posture, singular_threshold=self.singular_threshold, max_damping=self.max_damping,
            task_metric=self.task_metric, control_period=self.control_period, max_loop_gain=self.max_loop_gain,
            dynamics=self.dynamics, limits=self.limits,
        )  # fmt: skip

    def __repr__(self) -> str:
        limits = "" if self.limits is None else f", limits={self.limits!r}"
        return (
            f"RobustTaskSpaceController(model={self.model.name!r}, task={self.task!r}, K={self.K}, "
            f"alpha={self.alpha}, epsilon={self.epsilon}, rho={self.rho!r}, bounds={self.bounds!r}{limits})"
        )


def limited_step(controller: Any, limits: JointLimits | None, compute: Callable[..., np.ndarray],
                 call: Callable[..., np.ndarray]) -> tuple[LimitedStep | None, Callable[..., np.ndarray]]:  # fmt: skip
    """A controller's limits layer (``None`` without limits) and its public call: ``call`` itself, or ``call`` then
    the limits (:class:`~robust_ts.control.constrained.LimitedStep` around ``compute``)."""
    if limits is None:
        return None, call
    from robust_ts.control.constrained import LimitedStep

    step = LimitedStep(controller, limits, compute)
    return step, step.call(call)


def limited_diagnostics(d: Any, step: LimitedStep | None) -> Any:
    """``d`` (the law's diagnostics of the last step) with, under limits, the torque returned and the report."""
    if d is None or step is None:
        return d
    return _replace(d, tau=step.tau, constraints=step.report)


def _rebuild(cls: type, kwargs: dict[str, Any]) -> Any:
    model, task, reference = kwargs.pop("model"), kwargs.pop("task"), kwargs.pop("reference")
    return cls(model, task, reference, **kwargs)


def check_task_controller(model: RobotModel, task: Task, reference: Reference) -> None:
    """The argument checks every task-space controller shares (types, sizes, and the reference's sample at
    ``t = 0`` against the task: :meth:`~robust_ts.tasks.base.Task.check_reference`)."""
    if not isinstance(model, RobotModel):
        raise InvalidArgument(f"`model` must be a RobotModel, got {type(model).__name__}")
    if not isinstance(task, Task):
        raise InvalidArgument(f"`task` must be a Task, got {type(task).__name__}")
    if not callable(reference):
        raise InvalidArgument("`reference` must be callable as reference(t) -> (x_d, dx_d, ddx_d)")
    if task.m > model.nv:
        raise InvalidArgument(f"task dimension m={task.m} exceeds the arm's nv={model.nv}")
    try:
        sample = reference(0.0)
    except Exception as exc:  # a user's reference: say which call failed
        raise InvalidArgument(f"`reference(0.0)` raised {type(exc).__name__}: {exc}") from exc
    task.check_reference(sample)
