"""What a controller reports about its last call."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from robust_ts.errors import RobustTSWarning


class SingularityWarning(RobustTSWarning, RuntimeWarning):
    """The task Jacobian came close to losing rank (σ below the controller's threshold)."""


@dataclass(frozen=True)
class ControllerDiagnostics:
    """What one call of the controller computed.

    Attributes:
        t: Time in [s].
        e, de, r: Task error, its derivative and ``r = αe + ė``. ``(m,)``
        u_r: Robust term (Eq. 42). ``(m,)``
        f: Task-space force ``f`` (Eq. 18). ``(m,)``
        rho: ρ(Z, t).
        phi: φ(t) used (``φ_eff`` when the sampled-data guard widened it).
        A_upper, A_lower: ``Ā``, ``A̲`` used in Eq. 42.
        V: ``½K‖e‖² + ½‖r‖²`` (Eq. 28).
        gain: ``κ = Ā²ρ²/(A̲εφ)``, the robust term's gain on r inside its
            boundary layer (``u_r ≈ κ r`` for ``‖γ‖ ≪ εφ``).
        sigma: ``sqrt(λmin/λmax)`` of ``J M_k⁻¹ Jᵀ`` (1 = isotropic, 0 = singular).
        damping: Relative damping added to ``J M_k⁻¹ Jᵀ`` (0 away from singularities).
        tau: Joint torque returned. ``(nv,)``
        constraints: A constrained controller's (``limits=``) report of the step: which limits were active and
            the law's own torque (:class:`~robust_ts.control.constrained.LimitReport`); ``None`` without limits.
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
    constraints: Any = None
