"""Each figure returns the axes it drew on, with the run's data in its lines, and honours ``ax=``."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pytest

import robust_ts as rts
from robust_ts.viz import plots


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _line(ax, label):
    (line,) = [ln for ln in ax.get_lines() if ln.get_label() == label]
    return line


def test_tracking(two_link_case):
    _, res = two_link_case
    ax = plots.plot_tracking(res, 1, labels=("X1", "X2"))
    np.testing.assert_array_equal(_line(ax, "desired X2").get_ydata(), res.x_des[:, 1])
    np.testing.assert_array_equal(_line(ax, "actual X2").get_xdata(), res.t)
    np.testing.assert_array_equal(_line(ax, "actual X2").get_ydata(), res.x[:, 1])


def test_error_with_baseline_and_log(two_link_case, two_link_case_rho0):
    _, res = two_link_case
    ax = plots.plot_error(res, 0, labels=("X1", "X2"), baseline=two_link_case_rho0, log=True)
    np.testing.assert_allclose(_line(ax, "robust e_X1").get_ydata(), np.abs(res.e[:, 0]) * 1e3)
    np.testing.assert_allclose(_line(ax, "ρ = 0 e_X1").get_ydata(), np.abs(two_link_case_rho0.e[:, 0]) * 1e3)
    assert ax.get_yscale() == "log"
    ax = plots.plot_error(res, 1, baseline=two_link_case_rho0, baseline_label="CT")
    np.testing.assert_allclose(_line(ax, "CT e_X2").get_ydata(), two_link_case_rho0.e[:, 1] * 1e3)


def test_comparison(two_link_case, two_link_case_rho0):
    _, res = two_link_case
    ax = plots.plot_error_comparison({"robust": res, "rho0": two_link_case_rho0})
    assert [ln.get_label() for ln in ax.get_lines()] == ["robust", "rho0"]
    np.testing.assert_allclose(_line(ax, "rho0").get_ydata(), np.maximum(two_link_case_rho0.error_norm, 1e-6) * 1e3)


def test_torques(two_link_case):
    _, res = two_link_case
    ax = plots.plot_torques(res)
    assert len(ax.get_lines()) == res.tau.shape[1]
    np.testing.assert_array_equal(_line(ax, "τ2").get_ydata(), res.tau[:, 1])


def test_lyapunov(two_link_case):
    _, res = two_link_case
    ax = plots.plot_lyapunov(res)
    np.testing.assert_array_equal(_line(ax, "dV/dt (true plant)").get_ydata(), res.dV)
    np.testing.assert_array_equal(_line(ax, "−α(K‖e‖²+‖r‖²)+εφ").get_ydata(), res.dV_bound)
    (twin,) = [a for a in ax.figure.axes if a is not ax]
    np.testing.assert_allclose(twin.get_lines()[0].get_ydata(), np.maximum(res.V, 1e-16))
    assert len(ax.get_legend().get_texts()) == 3


def test_uncertainty(two_link_case):
    _, res = two_link_case
    ax = plots.plot_uncertainty(res)
    np.testing.assert_allclose(_line(ax, "‖ΔA‖ (true)").get_ydata(), np.maximum(res.delta_A, 1e-12))
    np.testing.assert_array_equal(_line(ax, "ρ(Z, t)").get_ydata(), res.rho)


def test_path(two_link_case, two_link_case_rho0):
    _, res = two_link_case
    ax = plots.plot_path(res, (0, 1), baseline=two_link_case_rho0)
    np.testing.assert_array_equal(_line(ax, "desired").get_xydata(), res.x_des[:, :2])
    np.testing.assert_array_equal(_line(ax, "robust").get_xydata(), res.x[:, :2])
    np.testing.assert_array_equal(_line(ax, "ρ = 0").get_xydata(), two_link_case_rho0.x[:, :2])
    ax = plots.plot_path(res, (0, 1), baseline=two_link_case_rho0, baseline_label="PD")
    np.testing.assert_array_equal(_line(ax, "PD").get_xydata(), two_link_case_rho0.x[:, :2])


@pytest.mark.parametrize(
    "draw",
    [
        lambda r, ax: plots.plot_tracking(r, 0, ax=ax),
        lambda r, ax: plots.plot_error(r, 1, ax=ax),
        lambda r, ax: plots.plot_error_comparison({"a": r}, ax=ax),
        lambda r, ax: plots.plot_torques(r, ax=ax),
        lambda r, ax: plots.plot_lyapunov(r, ax=ax),
        lambda r, ax: plots.plot_uncertainty(r, ax=ax),
        lambda r, ax: plots.plot_path(r, ax=ax),
    ],
)
def test_draws_on_the_given_axes(two_link_case, draw):
    _, res = two_link_case
    _, axes = plt.subplots(1, 2)
    before = len(plt.get_fignums())
    assert draw(res, axes[1]) is axes[1]
    assert len(plt.get_fignums()) == before  # no new figure
    assert axes[1].get_lines() and not axes[0].get_lines()


def test_save_writes_and_closes(two_link_case, tmp_path):
    _, res = two_link_case
    ax = plots.plot_torques(res)
    num = ax.figure.number
    out = plots.save(ax, tmp_path / "deep" / "torques.png")
    assert out.is_file() and out.stat().st_size > 1000
    assert num not in plt.get_fignums()


def test_analysis_plots_need_the_analysis(two_link_case):
    _, res = two_link_case
    bare = rts.Result(t=res.t, q=res.q, v=res.v, tau=res.tau, x=res.x, x_des=res.x_des, e=res.e, de=res.de)
    with pytest.raises(ValueError, match="Lyapunov"):
        plots.plot_lyapunov(bare)
    with pytest.raises(ValueError, match="ΔA"):
        plots.plot_uncertainty(bare)
