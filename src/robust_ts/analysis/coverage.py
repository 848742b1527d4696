"""Do the bounds hold? ‖ΔA‖ ≤ ρ and ``A̲ ≤ λ(J M⁻¹ Jᵀ) ≤ Ā`` along runs over sampled true plants."""

from __future__ import annotations

from typing import Any

import numpy as np

from robust_ts.analysis.metrics import lyapunov_violations
from robust_ts.simulation.result import Result


def coverage(result: Result) -> dict[str, Any]:
    """Coverage of one run: the worst ``‖ΔA‖/ρ`` and whether the eigenvalue bounds held at every sample."""
    dA, rho, A_up, A_lo, e_max, e_min = (
        result.delta_A,
        result.rho,
        result.A_upper,
        result.A_lower,
        result.eig_max,
        result.eig_min,
    )
    if dA is None or rho is None or A_up is None or A_lo is None or e_max is None or e_min is None:
        raise ValueError("result has no ΔA analysis (simulate a RobustTaskSpaceController)")
    ratio = dA / np.maximum(rho, 1e-300)
    upper = e_max <= A_up * (1 + 1e-12)
    lower = e_min >= A_lo * (1 - 1e-12)
    return {
        "max_delta_A_over_rho": float(np.max(ratio)),
        "rho_violations": int(np.count_nonzero(ratio > 1.0)),
        "eigen_violations": int(np.count_nonzero(~(upper & lower))),
        "lyapunov_violations": lyapunov_violations(result),
    }
