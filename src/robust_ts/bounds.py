r"""Bounds on the true task-space inverse inertia ``A⁻¹ = J M⁻¹ Jᵀ`` (paper Eq. 41–42).

The robust term Eq. 42 needs ``Ā`` and ``A̲`` with
``A̲ ≤ λ(J M⁻¹ Jᵀ) ≤ Ā`` for every plant of the uncertainty set.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from robust_ts._validate import positive
from robust_ts.errors import InvalidArgument

if TYPE_CHECKING:
    from robust_ts.model import RobotModel
    from robust_ts.uncertainty import Payload


@dataclass(frozen=True)
class MassIntervalBounds:
    r"""Eigenvalue bounds from a mass-factor interval ``[lo, hi]``.

    If each link's spatial inertia is the known one scaled by a factor in
    ``[lo, hi]`` then, since ``M = Σ_i s_i M_i`` with ``M_i ⪰ 0``,

    .. math::  lo\,M_k \preceq M \preceq hi\,M_k
        \;\Rightarrow\; \frac{J M_k^{-1} J^\top}{hi} \preceq J M^{-1} J^\top \preceq \frac{J M_k^{-1} J^\top}{lo}

    so ``Ā = λmax(J M_k⁻¹ Jᵀ)/lo`` and ``A̲ = λmin(J M_k⁻¹ Jᵀ)/hi``.

    Attributes:
        lo: Smallest factor, relative to the known model (> 0).
        hi: Largest factor (≥ lo).
    """

    lo: float = 0.5
    hi: float = 1.5

    def __post_init__(self) -> None:
        positive(self.lo, "lo")
        positive(self.hi, "hi")
        if self.hi < self.lo:
            raise InvalidArgument(f"need lo ≤ hi, got [{self.lo}, {self.hi}]")

    def __call__(self, eig_min: float, eig_max: float) -> tuple[float, float]:
        """``(Ā, A̲)`` from the extreme eigenvalues of ``J M_k⁻¹ Jᵀ``."""
        return eig_max / self.lo, eig_min / self.hi


class PayloadBounds:
    r"""Eigenvalue bounds for a mass-factor interval *and* an unknown payload.

    The true inertia is ``M = Σ_i s_i M_{k,i} + P(q)`` with link factors
    ``s_i ∈ [lo, hi]`` and the payload's inertia ``P = J_cᵀ m J_c ⪰ 0``
    (a point mass ``m ∈ [0, m_max]`` at a known offset, linear in ``m``). In
    the Loewner order

    .. math::  lo\,M_k \preceq M \preceq hi\,M_k + P_{max}(q) =: M_{up}(q)

    (the payload only adds inertia, so the lower side is unchanged). Inverting
    reverses the order, ``M_up⁻¹ ⪯ M⁻¹ ⪯ M_k⁻¹/lo``, and so does ``J (·) Jᵀ``:

    .. math::  \bar A = \lambda_{max}(J M_k^{-1} J^\top)/lo,\qquad
               \underline A = \lambda_{min}(J M_{up}^{-1} J^\top)

    ``M_up`` is the known model with every inertia multiplied by ``hi`` and
    the largest payload attached: one CRBA of that model per call.

    Args:
        known: The controller's known model.
        lo, hi: Link inertia factor interval relative to ``known`` (0 < lo ≤ hi).
        payload: The largest payload (mass and offset in the end-effector frame).
    """

    #: The controller calls :meth:`at_state` (it needs ``q`` and ``J``).
    state_dependent = True

    def __init__(self, known: RobotModel, lo: float, hi: float, payload: Payload) -> None:
        from robust_ts.uncertainty import Perturbation

        self.lo = positive(lo, "lo")
        self.hi = positive(hi, "hi")
        if self.hi < self.lo:
            raise InvalidArgument(f"need lo ≤ hi, got [{self.lo}, {self.hi}]")
        self.payload = payload
        self.upper_model = Perturbation(mass_scale=self.hi, payload=payload).apply(known)
        self._model = self.upper_model.model
        self._data = self._model.createData()

    def __call__(self, eig_min: float, eig_max: float) -> tuple[float, float]:
        raise InvalidArgument("PayloadBounds depends on the state: call at_state(q, J, eig_min, eig_max)")

    def at_state(self, q: np.ndarray, J: np.ndarray, eig_min: float, eig_max: float) -> tuple[float, float]:
        """``(Ā, A̲)`` at configuration ``q`` for the task Jacobian ``J``.

        Args:
            q: Configuration. ``(nq,)``
            J: Task Jacobian. ``(m, nv)``
            eig_min, eig_max: Extreme eigenvalues of ``J M_k⁻¹ Jᵀ``.
        """
        M_up = pin.crba(self._model, self._data, q)
        M_up = np.triu(M_up) + np.triu(M_up, 1).T
        lam = np.linalg.eigvalsh(J @ np.linalg.solve(M_up, J.T))
        return eig_max / self.lo, float(lam[0])

    def __repr__(self) -> str:
        return f"PayloadBounds(lo={self.lo}, hi={self.hi}, payload={self.payload})"


@dataclass(frozen=True)
class FixedBounds:
    """Constant eigenvalue bounds ``(Ā, A̲)``, e.g. from an offline study.

    Attributes:
        upper: ``Ā`` in [1/kg].
        lower: ``A̲`` in [1/kg], ``0 < lower ≤ upper``.
    """

    upper: float
    lower: float

    def __post_init__(self) -> None:
        positive(self.upper, "upper")
        positive(self.lower, "lower")
        if self.lower > self.upper:
            raise InvalidArgument(f"need lower ≤ upper, got lower={self.lower}, upper={self.upper}")

    def __call__(self, eig_min: float, eig_max: float) -> tuple[float, float]:
        return self.upper, self.lower


@dataclass(frozen=True)
class PolynomialBound:
    r"""A bound on the lumped uncertainty ‖ΔA‖ (paper Eq. 27, 55).

    .. math::  \rho(Z, t) = c_0 + c_1 \|Z\| + c_2 \|Z\|^2, \qquad Z = [e; \dot e]

    The paper's case study uses ``PolynomialBound(300, 65, 65)``.
    """

    c0: float
    c1: float = 0.0
    c2: float = 0.0

    def __post_init__(self) -> None:
        for name in ("c0", "c1", "c2"):
            positive(getattr(self, name), name, allow_zero=True)

    def __call__(self, Z: np.ndarray, t: float) -> float:
        """ρ at ``Z = [e; ė]`` and time ``t``."""
        z = float(np.sqrt(Z @ Z))
        return self.c0 + z * (self.c1 + self.c2 * z)


@dataclass(frozen=True)
class BoundContext:
    """What a state-dependent bound may use at one control step.

    Attributes:
        t: Time in [s].
        q, v: Measured state.
        terms: The known model's terms at ``(q, v)``.
        task: The task state (``e``, ``ė``, ``J``, ``drift = ẍ_d − J̇q̇``).
        r: ``αe + ė``.
        K, alpha: The controller's gains.
        eig_min: λmin of ``J M_k⁻¹ Jᵀ``.
    """

    t: float
    q: np.ndarray
    v: np.ndarray
    terms: Any
    task: Any
    r: np.ndarray
    K: float
    alpha: float
    eig_min: float


class StateDependentBound:
    """Base of the bounds ρ that need the current state, not only ``(Z, t)``."""

    def at(self, ctx: BoundContext) -> float:  # pragma: no cover - interface
        raise NotImplementedError

    def __call__(self, Z: np.ndarray, t: float) -> float:
        raise InvalidArgument(f"{type(self).__name__} needs the state: the controller calls .at(context)")


class DerivedRho(StateDependentBound):
    r"""ρ of the paper's Eq. 26–27 with every ξ derived from an :class:`UncertaintySet`.

    For m = n, with ``a = ẍ_d + αė + Ke + αr`` and the true ``M = Σ s_i M_i``,
    ``h = Σ s_i h_i`` (inverse dynamics is linear in each body's inertia, so
    ``M_i``, ``h_i`` are body ``i``'s share of the known model),

    .. math::
        \Delta A = A_u (a - \dot J\dot q) + J^{-\top}\Big(\sum_i (s_i - 1) h_i
                   + F_d\dot q + F_s(\dot q) + T_d\Big)

    and each term is bounded at the current state:

    - ``Ā_u = c_M λmax(A_k) = c_M / λmin(J M_k⁻¹ Jᵀ)``: from
      ``(lo−1)A_k ⪯ A − A_k ⪯ (hi−1)A_k`` (Loewner, exact for inertia
      scaling), ``c_M = max(1 − lo, hi − 1)``; it multiplies
      ``‖ẍ_d − J̇q̇‖ + α‖ė‖ + K‖e‖ + α‖r‖`` (the paper's sup‖ẍ_d‖ taken at t,
      with the J̇q̇ term the paper leaves implicit);
    - ``ξ_c = c_M Σ_i ‖J⁻ᵀ (h_i(q, q̇) − g_i(q))‖`` (Coriolis and centrifugal),
    - ``ξ_g = c_M Σ_i ‖J⁻ᵀ g_i(q)‖`` (gravity),
    - ``ξ_f + ξ_t = ‖J⁻ᵀ‖ ‖F_d,max|q̇| + f_s,max + t_d,max‖`` (friction and
      disturbance, per joint: ``|F_d,i q̇_i + F_s,i + T_d,i| ≤`` that entry).

    Every step uses only the triangle and Cauchy–Schwarz inequalities, so
    ``‖ΔA‖ ≤ ρ`` holds for every plant of the set. ``margin ≥ 1`` scales the
    result (for effects outside the set, e.g. kinematic errors).

    Args:
        known: The controller's model (the same one it was built with).
        uncertainty: The uncertainty set.
        margin: Safety factor ≥ 1.
    """

    def __init__(self, known: Any, uncertainty: Any, margin: float = 1.0) -> None:
        import pinocchio as pin

        self._pin = pin
        self.model = known.model
        self.data = known.model.createData()
        self.uncertainty = uncertainty
        self.margin = positive(margin, "margin")
        if self.margin < 1.0:
            raise InvalidArgument(f"`margin` must be ≥ 1, got {margin}")
        nb = self.model.njoints - 1
        # Block-diagonal parameters: (Y @ P)[:, i] = body i's share of the inverse dynamics.
        self._P = np.zeros((10 * nb, nb))
        for i in range(nb):
            self._P[10 * i : 10 * i + 10, i] = self.model.inertias[i + 1].toDynamicParameters()
        self._b_fd, self._b_fs, self._b_td = uncertainty.limits(self.model.nv)
        self._zero = np.zeros(self.model.nv)
        self.last: dict[str, float] = {}

    def _body_shares(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``h_i(q, v)`` of each body with the known parameters. ``(nb, nv)``"""
        Y = self._pin.computeJointTorqueRegressor(self.model, self.data, q, v, self._zero)
        return (Y @ self._P).T

    def at(self, ctx: BoundContext) -> float:
        J = ctx.task.J
        if J.shape[0] != J.shape[1]:
            raise InvalidArgument("DerivedRho needs a square task Jacobian (m = n)")
        c_M = self.uncertainty.mass_deviation
        A_u = c_M / ctx.eig_min
        e, de = ctx.task.e, ctx.task.de
        kin = np.linalg.norm(ctx.task.drift) + ctx.alpha * np.linalg.norm(de) + ctx.K * np.linalg.norm(e)
        kin += ctx.alpha * np.linalg.norm(ctx.r)
        h_i = self._body_shares(ctx.q, ctx.v)
        g_i = self._body_shares(ctx.q, self._zero)
        # Rows of J⁻ᵀ h_i for every body at once: solve Jᵀ X = [h_i − g_i | g_i].
        shares = np.linalg.solve(J.T, np.vstack((h_i - g_i, g_i)).T).T
        nb = h_i.shape[0]
        xi_c = c_M * float(np.sum(np.linalg.norm(shares[:nb], axis=1)))
        xi_g = c_M * float(np.sum(np.linalg.norm(shares[nb:], axis=1)))
        b = self._b_fd * np.abs(ctx.v) + self._b_fs + self._b_td
        JinvT_norm = 1.0 / np.sqrt(np.linalg.eigvalsh(J @ J.T)[0])  # ‖J⁻ᵀ‖₂ = 1/σmin(J)
        xi_ft = float(JinvT_norm * np.linalg.norm(b))
        rho = self.margin * (A_u * kin + xi_c + xi_g + xi_ft)
        self.last = {"A_u": float(A_u), "inertia": float(A_u * kin), "xi_c": xi_c, "xi_g": xi_g, "xi_f_t": xi_ft,
                     "rho": float(rho)}  # fmt: skip
        return rho

    def __repr__(self) -> str:
        return f"DerivedRho({self.uncertainty!r}, margin={self.margin})"
