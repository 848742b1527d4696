r"""Bounds on the true task-space inverse inertia ``A⁻¹ = J M⁻¹ Jᵀ`` (paper Eq. 41–42).

The robust term Eq. 42 needs ``Ā`` and ``A̲`` with
``A̲ ≤ λ(J M⁻¹ Jᵀ) ≤ Ā`` for every plant of the uncertainty set.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robust_ts._validate import positive
from robust_ts.errors import InvalidArgument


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
