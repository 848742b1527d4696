"""The paper's two-link case study: the inequalities of the proof along the run."""

from __future__ import annotations

import numpy as np
import pytest

import robust_ts as rts
from robust_ts.analysis.metrics import rms, window


def test_lyapunov_inequality_holds_at_every_sample(paper_run):
    assert len(paper_run) == 10001
    assert rts.analysis.lyapunov_violations(paper_run) == 0
    # Not vacuous: the bound is approached, V̇ is negative while V is large.
    assert np.min(paper_run.dV_bound - paper_run.dV) >= 0
    assert np.min(paper_run.dV[:200]) < 0


def test_uncertainty_bound_covers_the_true_delta_A(paper_run):
    assert np.all(paper_run.delta_A <= paper_run.rho)
    assert np.max(paper_run.delta_A) > 1.0  # the plant really is uncertain (friction, T_d, 25 % mass)


def test_eigenvalue_bounds_hold_for_the_true_plant(paper_run):
    assert np.all(paper_run.eig_max <= paper_run.A_upper)
    assert np.all(paper_run.eig_min >= paper_run.A_lower)


def test_robust_term_beats_computed_torque_tenfold_over_last_5s(paper_run, paper_run_rho0):
    tail = window(paper_run, 5.0)
    robust = rms(paper_run.error_norm[tail])
    baseline = rms(paper_run_rho0.error_norm[window(paper_run_rho0, 5.0)])
    assert robust * 10 <= baseline
    assert robust < 5e-3  # within a few millimetres of the circle


def test_summary_reports_the_papers_numbers(paper_run):
    s = rts.summary(paper_run)
    assert s["lyapunov_holds"] is True and s["rho_bound_holds"] is True and s["eigen_bounds_hold"] is True
    assert s["min_rho_minus_delta_A"] > 0
    assert s["settling_time"]["1cm"]["X1"] is not None
    assert set(s["rms_error"]) == {"X1", "X2"}


@pytest.mark.slow
def test_sampled_data_approaches_continuous_time():
    cont = rts.scenarios.paper_two_link(duration=2.0).run()
    diffs = []
    for dt in (5e-4, 2.5e-4):
        samp = rts.scenarios.paper_two_link(duration=2.0, control_period=dt).run(substep=dt)
        diffs.append(np.max(np.abs(samp.e - cont.e)))
    assert diffs[0] < 0.05 * np.max(np.abs(cont.e))
    assert diffs[1] < 0.7 * diffs[0]  # first order in dt
