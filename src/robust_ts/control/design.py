r"""Choosing the robust law's settings for an arm, an uncertainty set and a control rate.

:func:`design_gains` returns a :class:`GainDesign`: every setting of
:class:`~robust_ts.control.robust.RobustTaskSpaceController` and the numbers it
predicts, each from one rule:

1. **Task metric** ``S = Φ_k(q₀)^{-1/2}``, ``Φ_k = J M_k⁻¹ Jᵀ``
   (:func:`~robust_ts.control.task_metric.inertia_metric`): in the law's coordinates
   ``x' = S x`` the known operational-space inertia is the identity at the start, so
   a light hobby arm and a heavy industrial one present the robust term the same
   ``Ā ≈ 1/lo``, ``A̲ ≈ 1/hi`` scale.
2. **K, α from the control rate.** Eq. 18 cancels the known inertia, so ``K`` [1/s²] and
   ``α`` [1/s] are rates whatever the arm: the nominal error obeys
   ``ë + 2αė + (α² + K)e = 0`` (poles ``−α ± i√K``). A zero-order hold at ``dt``
   supports a bandwidth well below ``1/dt``; the design takes ``α = bandwidth/dt``
   (``bandwidth = 0.02``: α = 20 /s at 1 kHz) and ``K = α²`` (damping ratio 1/√2).
   The robust term then acts at the much faster rate ``max_loop_gain/dt`` (600 /s at
   1 kHz with the default 0.6).
3. **ρ** is :class:`~robust_ts.uncertainty.rho.DerivedRho` of the uncertainty set
   (Eq. 26–27, with the m < n and payload terms), so ``‖ΔA‖ ≤ ρ`` holds at every state
   for every plant of the set; the bounds ``Ā, A̲`` are the mass interval's or, with a
   payload, :class:`~robust_ts.uncertainty.bounds.PayloadBounds` (Eq. 41–42).
4. **ε** from the loop-gain rule (:func:`robust_gains_for`) with the derived ρ's worst
   value along the path: ``ε_path = max_path Ā³ρ² dt / (A̲ g φ_min)``, ``g = max_loop_gain``,
   is the ε at which the boundary layer's discrete loop gain ``dt Ā κ``,
   ``κ = Ā²ρ²/(A̲ εφ)`` (:mod:`robust_ts.control.sampling`), reaches g on the path once φ
   is at its floor ``φ_min``. With ``layer="path"`` the design uses it; with the default
   ``layer="floor"`` it uses ``10⁻³ ε_path``, so the controller's sampled-data floor
   ``φ ≥ dt Ā³ρ²/(g A̲ ε)`` sets the layer at every state (``dt Ā κ = g`` everywhere): on
   the Panda's 6-D path with a payload that tracks about 4× better (1.0 mm against
   4.0 mm RMS). Either way ``εφ = dt Ā³ρ²/(g A̲)`` at the floor, so the Lemma's bound is the same.
5. **φ** ``= max(e^{−φ_rate t}, φ_min)`` (:class:`~robust_ts.control.phi.ExponentialDecay`).
6. **Posture** (m < n): inertia weighted (a PD on joint accelerations) at a quarter of
   the task bandwidth, ``K_p = (α/4)²``, ``K_d = 2·α/4``.

Predictions: the chattering index ``dt·Ā·κ`` along the path (≤ g) and the Lemma's
ultimate bound ``‖e'‖ ≤ √(ε_path φ_min /(αK)) = √(max_path dt Ā³ρ²/(g A̲)/(αK))`` in the law's
coordinates (:func:`~robust_ts.control.sampling.ultimate_error_bound`), and
``‖S⁻¹‖`` times it in the task's own units. It is a certificate, not an estimate: the
measured error is usually far below it.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from robust_ts._validate import positive
from robust_ts.contracts import InertiaBounds, Reference
from robust_ts.control.baselines import IKJointTrajectory
from robust_ts.control.limits import JointLimits
from robust_ts.control.phi import ExponentialDecay
from robust_ts.control.posture import Posture
from robust_ts.control.robust import RobustTaskSpaceController
from robust_ts.control.sampling import ultimate_error_bound
from robust_ts.control.task_metric import inertia_metric
from robust_ts.errors import InvalidArgument, RobustTSWarning
from robust_ts.model.robot import RobotModel
from robust_ts.tasks.base import Task
from robust_ts.tasks.pose import PoseTask
from robust_ts.uncertainty.bounds import MassIntervalBounds, PayloadBounds
from robust_ts.uncertainty.perturbation import Payload
from robust_ts.uncertainty.rho import DerivedRho
from robust_ts.uncertainty.sets import UncertaintySet


class GainDesignWarning(RobustTSWarning):
    """The design cannot certify the run (singular path, not enough torque): the reasons are in the message."""


def robust_gains_for(
    controller_model: RobotModel,
    task: Task,
    configurations: Any,
    bounds: Any,
    *,
    rho: float,
    control_period: float,
    rate_dt: float = 0.3,
    metric: np.ndarray | None = None,
    phi_min: float = 1.0,
) -> float:
    r"""``ε`` that keeps the robust term's loop gain per control period at most ``rate_dt``, for a constant ρ.

    In the boundary layer ``u_r ≈ Ā²ρ² r / (A̲ εφ)``, so ``r`` is pulled in at a
    rate up to ``λmax(J M⁻¹Jᵀ) Ā²ρ²/(A̲ εφ) ≤ Ā³ρ²/(A̲ εφ)``. A zero-order hold
    of period ``dt`` stays smooth (no chattering) while that rate × dt ≪ 1; this
    returns ``ε = max_q Ā³ρ²·dt / (A̲ · rate_dt · φ_min)`` over ``configurations``
    (one ``q`` or a sequence of them, e.g. IK along the path), ``φ_min`` the
    smallest ``φ(t)`` (the floor of :class:`~robust_ts.control.phi.ExponentialDecay`).
    :func:`design_gains` applies the same rule with a derived, state-dependent ρ.
    """
    qs = np.atleast_2d(np.asarray(configurations, float))
    worst = 0.0
    zero_v = np.zeros(controller_model.nv)
    for q in qs:
        terms = controller_model.terms(q, zero_v)
        x_d = terms.pose if isinstance(task, PoseTask) else task.coordinates(terms)
        zero = np.zeros(6) if isinstance(task, PoseTask) else np.zeros(task.m)
        J = task.state(terms, zero_v, (x_d, zero, zero)).J
        if metric is not None:
            J = metric @ J
        lam = np.linalg.eigvalsh(J @ np.linalg.solve(terms.M, J.T))
        A_up, A_lo = bounds.at_state(q, J, lam[0], lam[-1])
        worst = max(worst, A_up**3 / A_lo)
    return float(worst * rho**2 * control_period / (rate_dt * phi_min))


@dataclass(frozen=True, eq=False)
class GainDesign:
    """The settings :func:`design_gains` chose and what they predict.

    Attributes:
        model, task, reference: What the controller is for (its known model).
        K, alpha, epsilon: Eq. 18 and 42's gains.
        phi: ``φ(t)`` with its floor ``φ_min``.
        rho: The derived bound (Eq. 26–27) of ``uncertainty``.
        bounds: ``Ā, A̲`` (Eq. 41–42).
        metric: The task metric ``S`` (``None``: the task's own coordinates).
        posture: The null-space posture (m < n), else ``None``.
        control_period, max_loop_gain: ``dt`` and ``g``.
        uncertainty: The set the bound covers.
        path_times: Times of the path states the design examined. ``(N,)``
        path_rho, path_A_upper, path_A_lower: ρ, Ā and A̲ there. ``(N,)``
        path_torque: The known model's torque along the path (IK), ``M_k q̈_d + h_k``. ``(N, nv)``
        chattering_index: ``max_path dt·Ā·κ`` at the floor of φ (= ``max_loop_gain`` by construction).
        ultimate_bound: ``√(ε_path φ_min/(αK))`` on ``‖S e‖`` (the law's coordinates).
        ultimate_bound_task: ``‖S⁻¹‖₂`` times that, on ``‖e‖`` in the task's units.
        effort_ratio: ``max_path |τ_i|/effort_i`` of :attr:`path_torque` (∞-norm over joints).
        min_sigma: The smallest ``√(λmin/λmax)`` of ``Φ_k`` along the path.
        singular_threshold: The controller's σ below which it damps ``Λ_k``.
        issues: Why the run cannot be certified (empty: nothing found).
        limits: The :class:`~robust_ts.control.limits.JointLimits` the design was checked against (``None``: the
            URDF's effort limits only).
        limit_share: With ``limits``: the share of the path on which the effort the design needs,
            ``(1 + c_M)|M_k q̈_d + h_k|`` along the path's IK (``c_M`` the mass uncertainty), exceeds the torque
            limits: where a constrained law will bind and its certificate is not claimed.
        limit_shares: That share by limit: ``effort``, ``rate`` (``|Δτ|/Δt`` of that effort over ``τ̇_max``),
            ``position`` (the path's IK within the margin of a position limit) and ``velocity`` (its ``|q̇|`` over
            ``(1 − velocity_margin) q̇_max``).
    """

    model: RobotModel
    task: Task
    reference: Reference
    K: float
    alpha: float
    epsilon: float
    phi: ExponentialDecay
    rho: DerivedRho
    bounds: InertiaBounds
    metric: np.ndarray | None
    posture: Posture | None
    control_period: float
    max_loop_gain: float
    uncertainty: UncertaintySet
    path_times: np.ndarray
    path_rho: np.ndarray
    path_A_upper: np.ndarray
    path_A_lower: np.ndarray
    path_torque: np.ndarray
    chattering_index: float
    ultimate_bound: float
    ultimate_bound_task: float
    effort_ratio: float
    min_sigma: float
    singular_threshold: float = 0.05
    issues: tuple[str, ...] = field(default=())
    limits: JointLimits | None = None
    limit_share: float | None = None
    limit_shares: dict[str, float] = field(default_factory=dict)

    @property
    def certified(self) -> bool:
        """Whether the design found nothing that voids ``‖ΔA‖ ≤ ρ`` and the Lyapunov inequality."""
        return not self.issues

    def settings(self) -> dict[str, Any]:
        """The keyword arguments of :class:`~robust_ts.control.robust.RobustTaskSpaceController` it chose."""
        return {"K": self.K, "alpha": self.alpha, "epsilon": self.epsilon, "phi": self.phi, "rho": self.rho,
                "bounds": self.bounds, "posture": self.posture, "task_metric": self.metric,
                "control_period": self.control_period, "max_loop_gain": self.max_loop_gain,
                "singular_threshold": self.singular_threshold}  # fmt: skip

    def controller(self, **changes: Any) -> RobustTaskSpaceController:
        """The robust controller with these settings (keywords override any of them)."""
        return RobustTaskSpaceController(self.model, self.task, self.reference, **{**self.settings(), **changes})

    def report(self) -> str:
        """A few lines a user can read: the gains, ρ along the path and the predictions."""
        dt = self.control_period
        lines = [
            f"gain design at dt = {dt:g} s ({1.0 / dt:.0f} Hz), task {self.task!r}:",
            f"  K = {self.K:.4g} 1/s², alpha = {self.alpha:.4g} 1/s (poles -alpha ± i·sqrt(K)), "
            f"epsilon = {self.epsilon:.4g}, phi = max(exp(-{self.phi.rate:g} t), {self.phi.floor:g})",
            f"  rho: derived (Eq. 26-27) from {_describe(self.uncertainty)}",
            f"  along the path: rho {self.path_rho.min():.4g}–{self.path_rho.max():.4g}, "
            f"A_upper {self.path_A_upper.max():.4g}, A_lower {self.path_A_lower.min():.4g}, "
            f"min sigma {self.min_sigma:.3g}",
            f"  chattering index dt·Ā·κ on the path ≤ {self.chattering_index:.3g} "
            f"(chatters above 2; the floor keeps it ≤ {self.max_loop_gain:g})",
            f"  ultimate bound ‖S e‖ ≤ {self.ultimate_bound:.3g} (law's coordinates), "
            f"‖e‖ ≤ {self.ultimate_bound_task:.3g} (task units)",
            f"  torque along the path: {self.effort_ratio:.2f} of the effort limit",
        ]
        if self.limits is not None and self.limit_share is not None:
            shares = ", ".join(f"{k} {v:.1%}" for k, v in self.limit_shares.items())
            lines.append(f"  limits: the design's effort exceeds them on {self.limit_share:.1%} of the path ({shares})")
        if self.issues:
            lines += ["  cannot certify:", *(f"    - {why}" for why in self.issues)]
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.report()


def _describe(u: UncertaintySet) -> str:
    """The uncertainty set in one short line."""
    fd, fs, td = (np.max(np.atleast_1d(np.asarray(x, float))) for x in (u.viscous_max, u.coulomb_max,
                                                                        u.disturbance_max))  # fmt: skip
    text = f"mass factors [{u.mass_lo:g}, {u.mass_hi:g}], friction ≤ {fd:.3g} N·m·s/rad + {fs:.3g} N·m, "
    text += f"disturbance ≤ {td:.3g} N·m"
    return text + (f", payload ≤ {u.payload_max:g} kg" if u.payload_max > 0 else "")


def design_gains(
    known: RobotModel,
    task: Task,
    reference: Reference,
    uncertainty: UncertaintySet,
    control_period: float,
    *,
    q0: npt.ArrayLike,
    duration: float,
    path_samples: int = 21,
    bandwidth: float = 0.02,
    K: float | None = None,
    alpha: float | None = None,
    max_loop_gain: float = 1.0,
    layer: str = "floor",
    phi_floor: float = 0.5,
    phi_rate: float = 2.0,
    normalise: bool = True,
    posture: Posture | str | None = "auto",
    singular_threshold: float = 0.05,
    warn: bool = True,
    limits: JointLimits | None = None,
) -> GainDesign:
    r"""Every setting of the robust law for ``known`` (the controller's model), a task and its reference,
    an uncertainty set and a control period ``dt`` (the module docstring gives the rules and equations).

    Args:
        known: The controller's model (the uncertainty set is relative to it).
        task, reference: The task and its reference.
        uncertainty: What the true plant may be (mass factors, friction, disturbance, payload).
        control_period: ``dt`` in [s] the controller will run at.
        q0: The start configuration (the metric is taken there, the path's IK seeded from it).
        duration: How much of the reference the design examines [s].
        path_samples: Path states examined (IK of the known model along the reference).
        bandwidth: ``α·dt``; ``K = α²``. ``K`` and ``alpha`` override the rule.
        max_loop_gain: ``g``, the boundary layer's loop gain per period at the floor (1: the worst
            direction's discrete pole at 0).
        layer: ``"floor"``: ε 1000× below the path rule, so the sampled-data floor sets the boundary layer
            at every state (κ = g/(dt Ā), the stiffest the rate allows; tracks best); ``"path"``: ε from the
            rule itself, so φ(t) sets it on the path and the floor only off it.
        phi_floor, phi_rate: ``φ = max(e^{−rate t}, floor)``.
        normalise: Use the task metric ``S = Φ_k(q₀)^{-1/2}``.
        posture: ``"auto"`` (inertia weighted, rest at ``q0``, for m < n), a :class:`Posture`, or ``None``.
        singular_threshold: The controller's damping threshold on σ (the path is checked against it).
        warn: Issue a :class:`GainDesignWarning` listing the issues, if any.
        limits: :class:`~robust_ts.control.limits.JointLimits` the controller will meet (``limits=``): the design
            then predicts the share of the path where its effort exceeds them (:attr:`GainDesign.limit_share`,
            on ``10 × path_samples`` states of the path's IK) and judges the effort against their torque box.
    """
    dt = positive(control_period, "control_period")
    positive(duration, "duration")
    q0 = np.asarray(q0, float)
    if not isinstance(uncertainty, UncertaintySet):
        raise InvalidArgument(f"`uncertainty` must be an UncertaintySet, got {type(uncertainty).__name__}")
    alpha = float(alpha) if alpha is not None else positive(bandwidth, "bandwidth") / dt
    K = float(K) if K is not None else alpha**2
    if layer not in ("floor", "path"):
        raise InvalidArgument(f"`layer` must be 'floor' or 'path', got {layer!r}")
    bounds = _inertia_bounds(known, uncertainty)
    if isinstance(posture, str):
        if posture != "auto":
            raise InvalidArgument(f"`posture` must be 'auto', a Posture or None, got {posture!r}")
        w = alpha / 4.0
        posture = Posture(q0, stiffness=w * w, damping=2.0 * w, inertia_weighted=True) if task.m < known.nv else None
    S = inertia_metric(known, task, q0, reference) if normalise else None
    rho = DerivedRho(known, uncertainty)
    phi = ExponentialDecay(1.0, phi_rate, floor=phi_floor)

    times = np.linspace(0.0, duration, path_samples)
    traj = IKJointTrajectory(known, reference, duration, q0, task, knots_per_second=max(20.0, path_samples / duration))
    probe = _PathProbe(known, task, reference, K, alpha, phi, rho, bounds, posture, S, singular_threshold)
    path_rho, A_up, A_lo, sigma, torque = probe.along(traj, times)
    worst = float(np.max(A_up**3 * path_rho**2 / A_lo))
    eps_path = worst * dt / (max_loop_gain * phi_floor)  # robust_gains_for's rule, ρ derived along the path
    epsilon = eps_path if layer == "path" else 1e-3 * eps_path
    # at the floor εφ = dt Ā³ρ²/(g A̲) whatever ε: the same Lemma bound for both rules
    index = float(np.max(dt * A_up**3 * path_rho**2 / (A_lo * max(epsilon * phi_floor, worst * dt / max_loop_gain))))
    bound = ultimate_error_bound(eps_path, phi_floor, alpha, K)
    scale = float(np.linalg.norm(np.linalg.inv(S), 2)) if S is not None else 1.0
    effort = known.effort_limit if limits is None else limits.effort_upper
    effort_ratio = _effort_ratio(torque, effort)
    issues = _issues(path_rho, sigma, torque, effort, effort_ratio, singular_threshold,
                     uncertainty.mass_deviation, limits is not None)  # fmt: skip
    share: float | None = None
    shares: dict[str, float] = {}
    if limits is not None:
        share, shares = _limit_shares(known, traj, duration, 10 * path_samples, limits, uncertainty.mass_deviation)
        if share > 0 and not any("effort limit" in why for why in issues):
            issues += (f"the design's effort exceeds the limits on {share:.1%} of the path: the constrained law "
                       "meets the limits there instead of the certificate",)  # fmt: skip
    design = GainDesign(
        model=known, task=task, reference=reference, K=K, alpha=alpha, epsilon=float(epsilon), phi=phi, rho=rho,
        bounds=bounds, metric=S, posture=posture, control_period=dt, max_loop_gain=max_loop_gain,
        uncertainty=uncertainty, path_times=times, path_rho=path_rho, path_A_upper=A_up, path_A_lower=A_lo,
        path_torque=torque, chattering_index=index, ultimate_bound=bound, ultimate_bound_task=scale * bound,
        effort_ratio=effort_ratio, min_sigma=float(sigma.min()), singular_threshold=singular_threshold,
        issues=issues, limits=limits, limit_share=share, limit_shares=shares,
    )  # fmt: skip
    if warn and issues:
        warnings.warn("gain design cannot certify the run: " + "; ".join(issues), GainDesignWarning, stacklevel=2)
    return design


def _inertia_bounds(known: RobotModel, uncertainty: UncertaintySet) -> InertiaBounds:
    """(Ā, A̲) for the uncertainty set: the payload bound if it carries a payload, else the mass interval."""
    lo, hi = uncertainty.mass_lo, uncertainty.mass_hi
    if uncertainty.payload_max > 0:
        return PayloadBounds(known, lo, hi, Payload(uncertainty.payload_max, uncertainty.payload_offset))
    return MassIntervalBounds(lo, hi)


def _effort_ratio(torque: np.ndarray, effort_limit: npt.ArrayLike) -> float:
    """``max |τ_j| / τ̄_j`` over the path and the joints with a finite, positive effort limit (0 if none)."""
    effort = np.asarray(effort_limit, float)
    limited = np.isfinite(effort) & (effort > 0)
    return float(np.max(np.abs(torque[:, limited]) / effort[limited])) if limited.any() else 0.0


@dataclass(frozen=True)
class _PathProbe:
    """The law's ρ, Ā, A̲, σ and the known inverse-dynamics torque ``M̂ q̈ + ĥ`` along a joint path."""

    known: RobotModel
    task: Task
    reference: Reference
    K: float
    alpha: float
    phi: ExponentialDecay
    rho: DerivedRho
    bounds: InertiaBounds
    posture: Posture | None
    metric: np.ndarray | None
    singular_threshold: float

    def along(self, traj: IKJointTrajectory, times: np.ndarray) -> tuple[np.ndarray, ...]:
        """``(ρ, Ā, A̲, σ, τ)`` at each of ``times`` on ``traj`` (the last four ``(n,)``, τ ``(n, nv)``)."""
        n = len(times)
        path_rho, A_up, A_lo, sigma = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
        torque = np.zeros((n, self.known.nv))
        with warnings.catch_warnings():
            # the probe's Python-path and singularity notes (the real controller's stay)
            warnings.simplefilter("ignore")
            probe = RobustTaskSpaceController(
                self.known, self.task, self.reference, K=self.K, alpha=self.alpha, epsilon=1.0, phi=self.phi,
                rho=self.rho, bounds=self.bounds, posture=self.posture, task_metric=self.metric,
                singular_threshold=self.singular_threshold,
            )  # fmt: skip
            for i, t in enumerate(times):
                q, v, a = traj(float(t))
                probe(float(t), q, v)
                d = probe.last
                assert d is not None  # a step has run
                path_rho[i], A_up[i], A_lo[i], sigma[i] = d.rho, d.A_upper, d.A_lower, d.sigma
                terms = self.known.terms(q, v)
                torque[i] = terms.M @ a + terms.h
        return path_rho, A_up, A_lo, sigma, torque


def _limit_shares(known: RobotModel, traj: IKJointTrajectory, duration: float, samples: int, limits: JointLimits,
                  c_M: float) -> tuple[float, dict[str, float]]:  # fmt: skip
    """The share of ``samples`` path states (the IK) where the design's effort, rate or joint motion exceeds
    ``limits``, overall and by limit (:attr:`GainDesign.limit_share`)."""
    import pinocchio as pin

    model, data = known.model, known.model.createData()
    times = np.linspace(0.0, duration, max(int(samples), 2))
    Q, V, T = (np.zeros((len(times), known.nv)) for _ in range(3))
    for i, t in enumerate(times):
        q, v, a = traj(float(t))
        if known.nq == known.nv:  # else the limits have no position limits (JointLimits.from_model)
            Q[i] = q
        V[i] = v
        T[i] = (1.0 + c_M) * pin.rnea(model, data, q, v, a)
    effort = np.any(np.abs(T) > limits.effort_upper, axis=1)
    rate = np.zeros(len(times), bool)
    if limits.has_rate:
        rate[1:] = np.any(np.abs(np.diff(T, axis=0)) / np.diff(times)[:, None] > limits.rate, axis=1)
    margin = limits.position_margin
    position = np.any((Q < limits.position_lower + margin) | (Q > limits.position_upper - margin), axis=1)
    velocity = np.any(np.abs(V) > (1.0 - limits.velocity_margin) * limits.velocity, axis=1)
    shares = {k: float(np.mean(x)) for k, x in (("effort", effort), ("rate", rate), ("position", position),
                                                 ("velocity", velocity))}  # fmt: skip
    return float(np.mean(effort | rate | position | velocity)), shares


def _issues(path_rho: np.ndarray, sigma: np.ndarray, torque: np.ndarray, effort_limit: npt.ArrayLike,
            effort_ratio: float, singular_threshold: float, c_M: float,
            constrained: bool = False) -> tuple[str, ...]:  # fmt: skip
    """What keeps the design from certifying a run: a non-finite ρ, a near-singular path, saturation."""
    effort = np.asarray(effort_limit, float)
    limited = np.isfinite(effort) & (effort > 0)
    issues = []
    if not np.all(np.isfinite(path_rho)):
        issues.append("the derived rho is not finite along the path")
    if singular_threshold > 0 and sigma.min() < singular_threshold:
        issues.append(f"the path comes within sigma = {sigma.min():.3g} of a singularity (threshold "
                      f"{singular_threshold:g}): the damped law is outside the bound")  # fmt: skip
    if effort_ratio * (1.0 + c_M) > 1.0:
        j = int(np.argmax(np.max(np.abs(torque), axis=0) / np.where(limited, effort, np.inf)))
        what = ("the constrained law meets the limits there instead of the certificate" if constrained
                else "saturation voids the bound")  # fmt: skip
        issues.append(f"joint {j + 1} needs {effort_ratio * (1 + c_M):.2f}× its effort limit along the path "
                      f"(with the {c_M:.0%} mass uncertainty): {what}")  # fmt: skip
    return tuple(issues)


__all__ = ["GainDesign", "GainDesignWarning", "design_gains", "robust_gains_for"]
