"""Bounds ρ on the lumped uncertainty ‖ΔA‖ (paper Eq. 23, 26–27)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from robust_ts._validate import positive
from robust_ts.contracts import BoundContext, RhoBound
from robust_ts.errors import InvalidArgument

if TYPE_CHECKING:
    pass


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

    def at(self, ctx: BoundContext) -> float:
        """ρ at the step ``ctx`` (the :class:`~robust_ts.contracts.RhoBound` contract)."""
        return self(np.concatenate((ctx.task.e, ctx.task.de)), ctx.t)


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


@dataclass(frozen=True)
class CallableRho:
    """A user's function ``ρ(Z, t)`` as a :class:`~robust_ts.contracts.RhoBound` (evaluated in Python)."""

    function: Any

    def __call__(self, Z: np.ndarray, t: float) -> float:
        """The user's ``ρ(Z, t)``."""
        return float(self.function(Z, t))

    def at(self, ctx: BoundContext) -> float:
        """ρ at the step ``ctx``: the function at ``Z = [e; ė]`` and ``t``."""
        return self(np.concatenate((ctx.task.e, ctx.task.de)), ctx.t)

    def __repr__(self) -> str:
        return f"CallableRho({getattr(self.function, '__qualname__', self.function)!r})"


def as_rho_bound(rho: Any) -> Any:
    """``rho`` as a :class:`~robust_ts.contracts.RhoBound`: a bound with ``.at(ctx)`` as it is, a function
    ``ρ(Z, t)`` wrapped in :class:`CallableRho`, a number ``c₀ ≥ 0`` as ``PolynomialBound(c₀)``."""
    if isinstance(rho, RhoBound):
        return rho
    if callable(rho):
        return CallableRho(rho)
    return PolynomialBound(positive(rho, "rho", allow_zero=True))
