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
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from robust_ts._validate import positive, vector
from robust_ts.bounds import BoundContext, FixedBounds, MassIntervalBounds, PolynomialBound, StateDependentBound
from robust_ts.errors import InvalidArgument
from robust_ts.model import RobotModel
from robust_ts.tasks import Task

Reference = Callable[[float], tuple]
RhoFunction = Callable[[np.ndarray, float], float]
PhiFunction = Callable[[float], float]


@dataclass(frozen=True)
class ExponentialDecay:
    r"""The paper's boundary-layer function with an optional floor.

    .. math::  \varphi(t) = \max(a\,e^{-b t},\; \varphi_{min})

    With ``floor = 0`` it is integrable (Eq. 32) and the error converges to
    zero; with a floor > 0 the error converges to a ball whose size the floor sets.

    Attributes:
        scale: ``a`` (dimensionless).
        rate: ``b`` in [1/s].
        floor: ``φ_min`` (≥ 0).
    """

    scale: float = 1.0
    rate: float = 0.2
    floor: float = 0.0

    def __post_init__(self) -> None:
        positive(self.scale, "phi scale")
        positive(self.rate, "phi rate", allow_zero=True)
        positive(self.floor, "phi floor", allow_zero=True)

    def __call__(self, t: float) -> float:
        return max(self.scale * np.exp(-self.rate * t), self.floor)


@dataclass(frozen=True)
class Posture:
    r"""Null-space posture torque ``τ₀ = K_p (q_rest ⊖ q) − K_d q̇`` (used when m < n).

    Attributes:
        q_rest: Rest configuration. ``(nq,)``
        stiffness: ``K_p`` in [N·m/rad].
        damping: ``K_d`` in [N·m·s/rad].
    """

    q_rest: npt.ArrayLike
    stiffness: float = 10.0
    damping: float = 2.0

    def torque(self, model: pin.Model, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self.stiffness * pin.difference(model, q, np.asarray(self.q_rest, float)) - self.damping * v


@dataclass(frozen=True)
class ControllerDiagnostics:
    """What one call of the controller computed.

    Attributes:
        t: Time in [s].
        e, de, r: Task error, its derivative and ``r = αe + ė``. ``(m,)``
        u_r: Robust term (Eq. 42). ``(m,)``
        f: Task-space force ``f`` (Eq. 18). ``(m,)``
        rho: ρ(Z, t).
        phi: φ(t).
        A_upper, A_lower: ``Ā``, ``A̲`` used in Eq. 42.
        V: ``½K‖e‖² + ½‖r‖²`` (Eq. 28).
        gain: ``κ = Ā²ρ²/(A̲εφ)``, the robust term's gain on r inside its
            boundary layer (``u_r ≈ κ r`` for ``‖γ‖ ≪ εφ``).
        sigma: ``sqrt(λmin/λmax)`` of ``J M_k⁻¹ Jᵀ`` (1 = isotropic, 0 = singular).
        damping: Relative damping added to ``J M_k⁻¹ Jᵀ`` (0 away from singularities).
        tau: Joint torque returned. ``(nv,)``
    """

    t: float
    e: np.ndarray
    de: np.ndarray
    r: np.ndarray
    u_r: np.ndarray
    f: np.ndarray
    rho: float
    phi: float
    A_upper: float
    A_lower: float
    V: float
    gain: float
    sigma: float
    damping: float
    tau: np.ndarray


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
        rho: Bound on ‖ΔA‖: a :class:`~robust_ts.bounds.PolynomialBound`, any
            callable ``ρ(Z, t)``, or a number (0 turns the robust term off:
            the computed-torque baseline).
        bounds: ``(Ā, A̲)`` of the true ``J M⁻¹ Jᵀ``: a
            :class:`~robust_ts.bounds.MassIntervalBounds` (default ``[0.5, 1.5]``)
            or :class:`~robust_ts.bounds.FixedBounds`.
        known_dynamics: ``False`` is the paper's "no model" case
            ``Λ_k = I, μ_k = 0`` (the model is then used for kinematics and
            the bounds only).
        posture: Null-space posture task for m < n; default a PD towards the
            model's neutral configuration.
        singular_threshold: ``σ₀``: below it ``J M_k⁻¹ Jᵀ`` is damped.
        max_damping: ``δ_max``: damping at ``σ = 0``, relative to ``λmax``.
        control_period: If set, the period ``dt`` [s] the law runs at; φ then gets
            the boundary-layer floor ``φ_min = dt Ā³ρ² / (c A̲ ε)``, which keeps
            ``dt · Ā · κ ≤ c``: the boundary layer is never thinner than one
            sample can resolve, so the robust term cannot chatter.
        sampling_margin: ``c`` above (``≤ 1``: the discrete pole ``1 − dt λ κ``
            of the fastest direction stays in ``[0, 1)``).

    The damped operational-space inertia near rank loss is

    .. math::  \Lambda_k = (J M_k^{-1} J^\top + \delta\,\lambda_{max} I)^{-1},\quad
               \delta = \delta_{max}\,(1 - \sigma^2/\sigma_0^2)\ \text{if}\ \sigma < \sigma_0\ \text{else}\ 0

    with ``σ² = λmin/λmax`` of ``J M_k⁻¹ Jᵀ``: it keeps ``Λ_k`` bounded (so
    does the torque) where ``J`` loses rank, and is exactly the paper's law
    elsewhere.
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
        bounds: MassIntervalBounds | FixedBounds | None = None,
        known_dynamics: bool = True,
        posture: Posture | None = None,
        singular_threshold: float = 0.05,
        max_damping: float = 2.5e-3,
        control_period: float | None = None,
        sampling_margin: float = 1.0,
    ) -> None:
        if not isinstance(model, RobotModel):
            raise InvalidArgument(f"`model` must be a RobotModel, got {type(model).__name__}")
        if not isinstance(task, Task):
            raise InvalidArgument(f"`task` must be a Task, got {type(task).__name__}")
        if not callable(reference):
            raise InvalidArgument("`reference` must be callable as reference(t) -> (x_d, dx_d, ddx_d)")
        self.model = model
        self.task = task
        self.reference = reference
        self.frame = task.frame or model.ee_frame
        self._fid = model.frame_id(self.frame)
        m, n = task.m, model.nv
        if m > n:
            raise InvalidArgument(f"task dimension m={m} exceeds the arm's nv={n}")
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
        self.control_period = None if control_period is None else positive(control_period, "control_period")
        self.sampling_margin = positive(sampling_margin, "sampling_margin")
        self._rho_needs_state = isinstance(self.rho, StateDependentBound)
        self.last: ControllerDiagnostics | None = None
        self._singular_warned = False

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
        e, de, J = ts.e, ts.de, ts.J
        r = alpha * e + de

        # M_k⁻¹ [Jᵀ | h_k] by one solve (no inverse); Φ = J M_k⁻¹ Jᵀ.
        m = J.shape[0]
        S = np.linalg.solve(terms.M, np.column_stack((J.T, terms.h)))
        X = S[:, :m]  # M_k⁻¹ Jᵀ  (n, m)
        Phi = J @ X  # (m, m)
        lam, U = np.linalg.eigh(Phi)
        lam_min, lam_max = max(lam[0], 0.0), lam[-1]
        sigma = float(np.sqrt(lam_min / lam_max))
        damping = 0.0
        if sigma < self.singular_threshold:
            damping = self.max_damping * (1.0 - (sigma / self.singular_threshold) ** 2)

        # Eq. 18: f = Λ_k (ẍ_d − J̇q̇ + αė + Ke + αr + J M_k⁻¹ h_k) + u_r
        w = ts.drift + alpha * de + K * e + alpha * r
        if self.known_dynamics:
            w = w + J @ S[:, m]  # J M_k⁻¹ h_k
        tau0 = None
        if self.redundant and self.posture is not None:
            tau0 = self.posture.torque(self.model.model, q, v)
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
        A_upper, A_lower = self.bounds(lam_min, lam_max)
        gain = 0.0
        if self.robust and rho > 0.0:
            if self.control_period is not None:
                floor = self.control_period * A_upper**3 * rho**2 / (self.sampling_margin * A_lower * self.epsilon)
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

    def __repr__(self) -> str:
        return (
            f"RobustTaskSpaceController(model={self.model.name!r}, task={self.task!r}, K={self.K}, "
            f"alpha={self.alpha}, epsilon={self.epsilon}, rho={self.rho!r}, bounds={self.bounds!r})"
        )
