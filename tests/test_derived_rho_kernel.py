"""The compiled DerivedRho (``robust_ts.kernels.derived_rho``) against ``DerivedRho.at`` and the torque regressor."""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest

import robust_ts as rts
from robust_ts.control.engine import PythonPathWarning
from robust_ts.kernels.derived_rho import (
    BODY_INERTIA,
    BODY_MASS,
    BODY_SIZE,
    F_C_M,
    F_HEAD,
    F_MARGIN,
    I_HEAD,
    I_NB,
    I_NV,
    OUT_RHO,
    TERMS,
    DerivedRhoKernel,
    derived_rho_constants,
    friction_offset,
)
from robust_ts.trajectories import PoseFigureEight
from robust_ts.uncertainty import UncertaintySet
from robust_ts.uncertainty.bounds import MassIntervalBounds
from robust_ts.uncertainty.rho import DerivedRho

RTOL = 1e-10
#: Random states per case.
STATES = 25
#: Above this condition number of J, λ_min(J Jᵀ) of two different eigensolvers (numpy's and the kernel's)
#: agree only to ~κ² · 1e-16 relative: too loose for RTOL, and says nothing about the kernel.
MAX_COND = 100.0


class Recorder:
    """A RhoBound that evaluates a DerivedRho in Python (``at``) and keeps each BoundContext and its terms.

    Not being a DerivedRho itself, it puts the controller on its Python ρ path, so the contexts are
    those the controller builds at each step.
    """

    def __init__(self, rho: DerivedRho) -> None:
        self.rho = rho
        self.calls: list[tuple[object, dict[str, float]]] = []

    def at(self, ctx):
        value = self.rho.at(ctx)
        self.calls.append((ctx, dict(self.rho.last)))
        return value


def _ur5_controller(uncertainty: UncertaintySet, margin: float = 1.0):
    robot = rts.RobotModel.from_example_robot_data("ur5")
    q0 = np.array(rts.scenarios.HOME["ur5"])
    reference = PoseFigureEight(robot.frame_pose(q0), 0.05, 2.0 * np.pi / 4.0, rotation_amplitude=0.2, ramp=0.5)
    rho = DerivedRho(robot, uncertainty, margin=margin)
    return rts.RobustTaskSpaceController(
        robot, rts.PoseTask("full", rotation_scale=0.3), reference, K=100.0, alpha=10.0, epsilon=1.0, rho=rho,
        bounds=MassIntervalBounds(uncertainty.mass_lo, uncertainty.mass_hi),
    )  # fmt: skip


def _two_link_state(rng, q0):
    return q0 + rng.uniform(-0.6, 0.6, 2), rng.uniform(-3.0, 3.0, 2)


def _ur5_state(rng, q0):
    return rng.uniform(-np.pi, np.pi, 6), rng.uniform(-1.5, 1.5, 6)


#: Per-joint friction and disturbance bounds, all different.
UR5_FRICTION = UncertaintySet(
    0.7, 1.2, viscous_max=[2.0, 1.5, 1.0, 0.5, 0.3, 0.2], coulomb_max=[3.0, 2.0, 1.5, 1.0, 0.5, 0.4],
    disturbance_max=[5.0, 4.0, 3.0, 1.0, 1.0, 0.5],
)  # fmt: skip

CASES = {
    "tuned_two_link": lambda: (rts.scenarios.tuned_two_link().controller, _two_link_state),
    "paper_two_link": lambda: (rts.scenarios.paper_two_link(rho="derived").controller, _two_link_state),
    "ur5_friction": lambda: (_ur5_controller(UR5_FRICTION, margin=1.3), _ur5_state),
    "ur5_no_friction": lambda: (_ur5_controller(UncertaintySet(0.8, 1.2)), _ur5_state),
}


@pytest.fixture(scope="module", params=list(CASES))
def case(request):
    """The controller, its recorded bound calls at seeded random states, and a kernel on a data of its own."""
    ctrl, draw = CASES[request.param]()
    rho = ctrl.rho
    rec = Recorder(rho)
    with pytest.warns(PythonPathWarning, match="rho"):
        ctrl = ctrl.replace(rho=rec)
    rng = np.random.default_rng(20240917)
    q0 = np.zeros(ctrl.model.nv) if ctrl.model.nv != 2 else np.array([0.9, -1.3])
    kept = 0
    while kept < STATES:
        q, v = draw(rng, q0)
        with warnings.catch_warnings():  # random UR5 states come near singular ones (filtered below)
            warnings.simplefilter("ignore", rts.control.SingularityWarning)
            ctrl(float(rng.uniform(0.0, 5.0)), q, v)
        if np.linalg.cond(rec.calls[-1][0].task.J) > MAX_COND:
            rec.calls.pop()
        else:
            kept += 1
    model = rho.model
    data = model.createData()
    return request.param, rho, rec.calls, model, data, DerivedRhoKernel(rho, data)


def _fill(model, data, q, v):
    pin.crba(model, data, q, pin.Convention.WORLD)
    pin.nonLinearEffects(model, data, q, v)


def test_kernel_terms_match_derived_rho(case):
    """Every term of ``DerivedRho.last`` (same names, same order) to rel 1e-10 at every recorded state."""
    name, _, calls, model, data, kernel = case
    assert list(calls[0][1]) == list(TERMS)
    for ctx, expected in calls:
        _fill(model, data, ctx.q, ctx.v)
        value = kernel.at(ctx)
        got = kernel.last
        assert value == got["rho"] == kernel.out[OUT_RHO]
        for term in TERMS:
            assert got[term] == pytest.approx(expected[term], rel=RTOL, abs=1e-300), (name, term)
        if name == "ur5_no_friction":
            assert got["xi_f_t"] == 0.0
        else:
            assert got["xi_f_t"] > 0.0 and got["xi_c"] > 0.0


def test_body_shares_match_the_regressor(case):
    """h_i and g_i of the kernel are the rows of ``(Y @ P).T`` of the regressor, to ~1e-12 of their scale."""
    _, rho, calls, model, data, kernel = case
    for ctx, _ in calls[:10]:
        _fill(model, data, ctx.q, ctx.v)
        kernel.at(ctx)
        H, G = kernel.shares()
        H_ref, G_ref = rho._body_shares(ctx.q, ctx.v), rho._body_shares(ctx.q, rho._zero)
        scale = max(np.abs(H_ref).max(), np.abs(G_ref).max())
        np.testing.assert_allclose(H, H_ref, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(G, G_ref, rtol=0, atol=1e-12 * scale)
        # a body's share vanishes on the joints that do not support it, and the shares add up to h
        for b in range(model.njoints - 1):
            outside = np.ones(model.nv, bool)
            for j in model.supports[b + 1]:
                outside[model.idx_vs[j] : model.idx_vs[j] + model.nvs[j]] = False
            assert np.all(H[b, outside] == 0.0) and np.all(G[b, outside] == 0.0)
        np.testing.assert_allclose(H.sum(axis=0), data.nle, rtol=0, atol=1e-12 * scale)


def test_wrong_inputs_change_rho(case):
    """The comparison can fail: Pinocchio's buffers filled at a perturbed v, or stale, give another ρ."""
    _, _, calls, model, data, kernel = case
    ctx, expected = calls[0]
    _fill(model, data, ctx.q, ctx.v + 0.05)
    assert kernel.at(ctx) != pytest.approx(expected["rho"], rel=1e-6)
    _fill(model, data, ctx.q + 0.05, ctx.v)
    assert kernel.at(ctx) != pytest.approx(expected["rho"], rel=1e-6)
    ctx2, expected2 = calls[1]
    _fill(model, data, ctx.q, ctx.v)  # data at the first state, context of the second: stale buffers
    assert kernel.at(ctx2) != pytest.approx(expected2["rho"], rel=1e-6)
    _fill(model, data, ctx2.q, ctx2.v)
    assert kernel.at(ctx2) == pytest.approx(expected2["rho"], rel=RTOL)


def test_constants_layout(case):
    """The named offsets of ``derived_rho_constants`` point at what they say."""
    _, rho, _, model, _, _ = case
    fc, ic = derived_rho_constants(rho)
    nv, nb = model.nv, model.njoints - 1
    assert (ic[I_NV], ic[I_NB]) == (nv, nb)
    assert fc[F_C_M] == rho.uncertainty.mass_deviation and fc[F_MARGIN] == rho.margin
    assert fc.size == friction_offset(nb) + 3 * nv and ic.size == I_HEAD + nb * nv
    for b in range(nb):
        o = F_HEAD + b * BODY_SIZE
        assert fc[o + BODY_MASS] == model.inertias[b + 1].mass
        np.testing.assert_array_equal(fc[o + BODY_INERTIA : o + BODY_INERTIA + 9].reshape(3, 3),
                                      model.inertias[b + 1].inertia)  # fmt: skip
    o = friction_offset(nb)
    np.testing.assert_array_equal(fc[o:].reshape(3, nv), np.vstack((rho._b_fd, rho._b_fs, rho._b_td)))


def test_kernel_rejects_a_non_square_task_jacobian(case):
    _, _, calls, model, data, kernel = case
    ctx, _ = calls[0]
    _fill(model, data, ctx.q, ctx.v)
    n = model.nv
    with pytest.raises(ValueError, match="square"):
        kernel.evaluate(np.zeros((n - 1, n)), ctx.task.e, ctx.task.de, ctx.task.drift, ctx.r, ctx.v, 1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="singular"):
        kernel.evaluate(np.zeros((n, n)), ctx.task.e, ctx.task.de, ctx.task.drift, ctx.r, ctx.v, 1.0, 1.0, 1.0)


def test_local_convention_crba_is_caught_by_the_consistency_check(case):
    """crba in Pinocchio's default (LOCAL) convention leaves data.J unset: ρ is wrong, ``consistent()`` says so."""
    _, _, calls, model, _, _ = case
    ctx, expected = calls[0]
    data = model.createData()
    kernel = DerivedRhoKernel(case[1], data)
    pin.crba(model, data, ctx.q)
    pin.nonLinearEffects(model, data, ctx.q, ctx.v)
    assert kernel.at(ctx) != pytest.approx(expected["rho"], rel=1e-6)
    assert not kernel.consistent()
    _fill(model, data, ctx.q, ctx.v)
    assert kernel.at(ctx) == pytest.approx(expected["rho"], rel=RTOL)
    assert kernel.consistent()
    # computeAllTerms (the reference controller's RobotModel._terms) fills the same buffers
    pin.computeAllTerms(model, data, ctx.q, ctx.v)
    assert kernel.at(ctx) == pytest.approx(expected["rho"], rel=RTOL)
