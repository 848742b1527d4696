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

import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

from robust_ts._validate import positive, vector
from robust_ts.contracts import Reference
from robust_ts.control.diagnostics import ControllerDiagnostics, SingularityWarning
from robust_ts.control.phi import ExponentialDecay
from robust_ts.control.posture import Posture
from robust_ts.control.task_metric import _metric
from robust_ts.errors import InvalidArgument
from robust_ts.model.robot import RobotModel
from robust_ts.tasks.base import Task, TaskState
from robust_ts.uncertainty.bounds import FixedBounds, MassIntervalBounds, PayloadBounds
from robust_ts.uncertainty.rho import BoundContext, PolynomialBound, StateDependentBound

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
        phi: ``φ(t)`` > 0; default the paper's ``e^{−0.2 t}``.
        rho: Bound on ‖ΔA‖: a :class:`~robust_ts.uncertainty.rho.PolynomialBound`, any
            callable ``ρ(Z, t)``, or a number (0 turns the robust term off:
            the computed-torque baseline).
        bounds: ``(Ā, A̲)`` of the true ``J M⁻¹ Jᵀ``: a
            :class:`~robust_ts.uncertainty.bounds.MassIntervalBounds` (default ``[0.5, 1.5]``)
            :class:`~robust_ts.uncertainty.bounds.PayloadBounds` (mass interval plus an
            unknown payload; state dependent) or :class:`~robust_ts.uncertainty.bounds.FixedBounds`.
        known_dynamics: ``False`` is the paper's "no model" case
            ``Λ_k = I, μ_k = 0`` (the model is then used for kinematics and
            the bounds only).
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

    The damped operational-space inertia near rank loss is

    .. math::  \Lambda_k = (J M_k^{-1} J^\top + \delta\,\lambda_{max} I)^{-1},\quad
               \delta = \delta_{max}\,(1 - \sigma^2/\sigma_0^2)\ \text{if}\ \sigma < \sigma_0\ \text{else}\ 0

    with ``σ² = λmin/λmax`` of ``J M_k⁻¹ Jᵀ``: it keeps ``Λ_k`` bounded (so
    does the torque) where ``J`` loses rank, and is exactly the paper's law
    elsewhere. There the robust term's ``A̲`` uses the damped ``λmin + δ λmax``
    too (``λmin → 0`` would make ``u_r`` unbounded); the paper's proof assumes a
    full-rank J, so its eigenvalue bound is not claimed while ``damping > 0``.
    """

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
        rho: RhoFunction | float = 0.0,
        bounds: MassIntervalBounds | PayloadBounds | FixedBounds | None = None,
        known_dynamics: bool = True,
        posture: Posture | None = None,
        singular_threshold: float = 0.05,
        max_damping: float = 2.5e-3,
        task_metric: npt.ArrayLike | None = None,
        control_period: float | None = None,
        max_loop_gain: float = 0.6,
    ) -> None:
        check_task_controller(model, task, reference)
        self.task_metric = None if task_metric is None else _metric(task_metric, task.m)
        self.control_period = None if control_period is None else positive(control_period, "control_period")
        self.max_loop_gain = positive(max_loop_gain, "max_loop_gain")
        self.model = model
        self.task = task
        self.reference = reference
        self.frame = task.frame or model.ee_frame
        self._fid = model.frame_id(self.frame)
        m, n = task.m, model.nv
        self.K = positive(K, "K")
        self.alpha = positive(alpha, "alpha")
        self.epsilon = positive(epsilon, "epsilon")
        self.phi = phi if phi is not None else ExponentialDecay(1.0, 0.2)
        if not callable(self.phi):
            raise InvalidArgument("`phi` must be callable as phi(t) -> float")
        if callable(rho):
            self.rho: RhoFunction = rho
        else:
            self.rho = PolynomialBound(positive(rho, "rho", allow_zero=True))
        self.robust = not (isinstance(self.rho, PolynomialBound) and self.rho == PolynomialBound(0.0))
        self.bounds = bounds if bounds is not None else MassIntervalBounds(0.5, 1.5)
        self.known_dynamics = bool(known_dynamics)
        self.redundant = m < n
        self.posture = posture if posture is not None else (Posture(model.neutral) if self.redundant else None)
        self.singular_threshold = positive(singular_threshold, "singular_threshold")
        self.max_damping = positive(max_damping, "max_damping", allow_zero=True)
        self._rho_needs_state = isinstance(self.rho, StateDependentBound)
        self.last: ControllerDiagnostics | None = None
        self._singular_warned = False
        self._state_bounds = bool(getattr(self.bounds, "state_dependent", False))
        #: Smallest ``σ`` seen so far (``inf`` before the first call).
        self.min_sigma = np.inf

    @property
    def m(self) -> int:
        """Task dimension."""
        return self.task.m

    def __call__(self, t: float, q: npt.ArrayLike, v: npt.ArrayLike) -> np.ndarray:
        """Joint torque ``τ`` at time ``t`` and state ``(q, v)``. ``(nv,)``"""
        q = vector(q, self.model.nq, "q")
        v = vector(v, self.model.nv, "v")
        return self.compute(float(t), q, v)

    def compute(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """:meth:`__call__` without input checks (for simulators that already checked)."""
        terms = self.model._terms(q, v, self._fid)
        ts = self.task.state(terms, v, self.reference(t))
        K, alpha = self.K, self.alpha
        e, de, J, drift = ts.e, ts.de, ts.J, ts.drift
        metric = self.task_metric
        if metric is not None:
            e, de, J, drift = metric @ e, metric @ de, metric @ J, metric @ drift
            ts = TaskState(x=ts.x, e=e, de=de, J=J, drift=drift)
        r = alpha * e + de

        # M_k⁻¹ [Jᵀ | h_k] by one solve (no inverse); Φ = J M_k⁻¹ Jᵀ.
        m = J.shape[0]
        sol = np.linalg.solve(terms.M, np.column_stack((J.T, terms.h)))
        X = sol[:, :m]  # M_k⁻¹ Jᵀ  (n, m)
        Phi = J @ X  # (m, m)
        lam, U = np.linalg.eigh(Phi)
        lam_min, lam_max = max(lam[0], 0.0), lam[-1]
        sigma = float(np.sqrt(lam_min / lam_max))
        damping = 0.0
        if sigma < self.min_sigma:
            self.min_sigma = sigma
        if sigma < self.singular_threshold:
            damping = self.max_damping * (1.0 - (sigma / self.singular_threshold) ** 2)
            if not self._singular_warned:
                self._singular_warned = True
                warnings.warn(
                    f"task Jacobian near singular at t = {t:.4g} s: sigma = {sigma:.3g} < "
                    f"singular_threshold = {self.singular_threshold:g}; damping the operational-space inertia",
                    SingularityWarning,
                    stacklevel=2,
                )

        # Eq. 18: f = Λ_k (ẍ_d − J̇q̇ + αė + Ke + αr + J M_k⁻¹ h_k) + u_r
        w = drift + alpha * de + K * e + alpha * r
        if self.known_dynamics:
            w = w + J @ sol[:, m]  # J M_k⁻¹ h_k
        tau0 = None
        if self.redundant and self.posture is not None:
            tau0 = self.posture.torque(self.model.model, q, v, terms.M)
            w_null = X.T @ tau0  # J M_k⁻¹ τ₀, removed so that τ₀ acts in the null space only
        if self.known_dynamics:
            lam_damped = lam + damping * lam_max
            Lw = U @ ((U.T @ w) / lam_damped)  # Λ_k w
        else:
            Lw = w

        # Eq. 42: the robust term.
        Z = np.concatenate((e, de))
        if self._rho_needs_state:
            rho = float(self.rho.at(BoundContext(t, q, v, terms, ts, r, K, alpha, lam_min)))  # type: ignore[attr-defined]
        else:
            rho = float(self.rho(Z, t))
        phi = float(self.phi(t))
        # Near rank loss the damped λmin stands in for λmin (A̲ would be 0): torques stay
        # bounded, but the eigenvalue bound of the proof is not claimed there (damping > 0).
        lam_low = lam_min + damping * lam_max
        if isinstance(self.bounds, PayloadBounds) or self._state_bounds:
            A_upper, A_lower = self.bounds.at_state(q, J, lam_low, lam_max)  # type: ignore[union-attr]
        else:
            A_upper, A_lower = self.bounds(lam_low, lam_max)
        gain = 0.0
        if self.robust and rho > 0.0:
            if self.control_period is not None:  # sampled-data guard: dt·Ā·κ ≤ max_loop_gain
                floor = self.control_period * A_upper**3 * rho**2 / (self.max_loop_gain * A_lower * self.epsilon)
                phi = max(phi, floor)
            gamma = (A_upper * rho) * r
            u_r = gamma * (rho * A_upper / (A_lower * (np.linalg.norm(gamma) + self.epsilon * phi)))
            gain = (A_upper * rho) ** 2 / (A_lower * self.epsilon * phi)
        else:
            u_r = np.zeros_like(r)
        f = Lw + u_r
        tau = J.T @ f
        if tau0 is not None:
            Lnull = U @ ((U.T @ w_null) / (lam + damping * lam_max))
            tau += tau0 - J.T @ Lnull
        self.last = ControllerDiagnostics(
            t=t,
            e=e,
            de=de,
            r=r,
            u_r=u_r,
            f=f,
            rho=rho,
            phi=phi,
            A_upper=float(A_upper),
            A_lower=float(A_lower),
            V=0.5 * K * float(e @ e) + 0.5 * float(r @ r),
            gain=gain,
            sigma=sigma,
            damping=damping,
            tau=tau,
        )
        return tau

    def compiled(self) -> Any:
        """The same law on the compiled hot path (:class:`~robust_ts.control.compiled.CompiledController`).

        It returns the same τ to round-off (``tests/test_compiled.py``); the first
        call compiles the kernel (cached on disk afterwards).
        """
        from robust_ts.control.compiled import CompiledController

        return CompiledController(self)

    def __repr__(self) -> str:
        return (
            f"RobustTaskSpaceController(model={self.model.name!r}, task={self.task!r}, K={self.K}, "
            f"alpha={self.alpha}, epsilon={self.epsilon}, rho={self.rho!r}, bounds={self.bounds!r})"
        )


def check_task_controller(model: RobotModel, task: Task, reference: Reference) -> None:
    """The argument checks every task-space controller shares."""
    if not isinstance(model, RobotModel):
        raise InvalidArgument(f"`model` must be a RobotModel, got {type(model).__name__}")
    if not isinstance(task, Task):
        raise InvalidArgument(f"`task` must be a Task, got {type(task).__name__}")
    if not callable(reference):
        raise InvalidArgument("`reference` must be callable as reference(t) -> (x_d, dx_d, ddx_d)")
    if task.m > model.nv:
        raise InvalidArgument(f"task dimension m={task.m} exceeds the arm's nv={model.nv}")
