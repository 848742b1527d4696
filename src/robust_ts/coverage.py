"""Do the bounds hold? ‖ΔA‖ ≤ ρ and ``A̲ ≤ λ(J M⁻¹ Jᵀ) ≤ Ā`` along runs over sampled true plants."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from typing import Any

import numpy as np

from robust_ts.metrics import lyapunov_violations
from robust_ts.result import Result
from robust_ts.uncertainty import UncertaintySet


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


def check_coverage(
    factory: Callable[..., Any],
    uncertainty: UncertaintySet,
    n: int,
    seed: int = 0,
    *,
    sample_period: float = 0.01,
    workers: int = 1,
) -> list[dict[str, Any]]:
    """Simulate ``n`` true plants drawn from ``uncertainty`` and report every bound violation.

    Args:
        factory: Builds the scenario: ``factory()`` nominal, ``factory(plant=p)``
            with a sampled plant (e.g. ``partial(scenarios.paper_two_link, rho="derived")``).
        uncertainty: The set the plants are drawn from (relative to the scenario's
            known model).
        n: Number of plants.
        seed: Sample ``k`` uses ``np.random.default_rng([seed, k])``, whatever the
            number of workers.
        sample_period: Spacing of the checked samples in [s].
        workers: Processes to use (1: in this process).

    Returns:
        One row per plant: its parameters, ``max_delta_A_over_rho``, the
        numbers of ρ, eigenvalue and Lyapunov violations, RMS and final error
        (the rows of :func:`robust_ts.sweep.run_sample`; :func:`robust_ts.sweep.sweep`
        is the same study as a table, resumable and on Dask).
    """
    from robust_ts.sweep import SweepJob, run_sample

    job = partial(run_sample, SweepJob(factory, uncertainty, (), seed, sample_period))
    if workers <= 1:
        return [job(k) for k in range(n)]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(job, range(n), chunksize=max(1, n // (4 * workers))))
