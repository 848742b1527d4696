"""The compiled hot path returns what the readable reference computes."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robust_ts as rts


def _panda_controller(**kw):
    panda = rts.RobotModel.from_example_robot_data("panda")
    q = pin.neutral(panda.model)
    q[3], q[5] = -1.5, 1.5
    ref = rts.Circle(panda.frame_pose(q).translation, 0.05, 1.0, u=(0, 1, 0), w=(0, 0, 1))
    ctrl = rts.RobustTaskSpaceController(
        panda, rts.PositionTask("xyz"), ref, K=100.0, alpha=20.0, rho=rts.PolynomialBound(10.0, 1.0, 1.0),
        posture=rts.Posture(q + 0.1), **kw,
    )  # fmt: skip
    return ctrl, q


def _assert_same(ctrl, states):
    fast = ctrl.compiled()
    for t, q, v in states:
        tau_ref = ctrl(t, q, v).copy()
        tau_fast = fast(t, q, v).copy()
        np.testing.assert_allclose(tau_fast, tau_ref, rtol=1e-10, atol=1e-9)
        a, b = ctrl.last, fast.last
        for name in ("e", "de", "r", "u_r", "f"):
            np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=1e-10, atol=1e-11, err_msg=name)
        for name in ("rho", "phi", "A_upper", "A_lower", "V", "gain", "sigma", "damping"):
            assert getattr(b, name) == pytest.approx(getattr(a, name), rel=1e-9, abs=1e-12), name


@pytest.mark.parametrize("variant", ["paper", "rho0", "no_model", "fixed_bounds", "floored"])
def test_two_link_compiled_equals_reference(variant, rng):
    kw = {
        "paper": {},
        "rho0": {"robust": False},
        "no_model": {"known_dynamics": False},
        "fixed_bounds": {},
        "floored": {"controller_period": 1e-3},
    }[variant]
    sc = rts.scenarios.paper_two_link(**kw)
    ctrl = sc.controller
    if variant == "fixed_bounds":
        ctrl.bounds = rts.FixedBounds(upper=0.6, lower=0.04)
    states = [(float(rng.uniform(0, 10)), sc.q0 + rng.normal(0, 0.3, 2), rng.normal(0, 1, 2)) for _ in range(20)]
    states.append((0.5, np.array([0.3, 0.0]), np.zeros(2)))  # singular: damped
    _assert_same(ctrl, states)


def test_panda_null_space_compiled_equals_reference(rng):
    ctrl, q = _panda_controller()
    states = [(float(rng.uniform(0, 5)), q + rng.normal(0, 0.2, 9), rng.normal(0, 0.5, 9)) for _ in range(10)]
    _assert_same(ctrl, states)


@pytest.mark.filterwarnings("ignore::robust_ts.ChatteringWarning")
def test_compiled_simulation_matches_reference():
    sc = rts.scenarios.paper_two_link(duration=1.0)
    ref = sc.run(control_period=1e-3)
    fast = sc.with_controller(sc.controller.compiled()).run(control_period=1e-3)
    np.testing.assert_allclose(fast.e, ref.e, atol=1e-12)
    np.testing.assert_allclose(fast.delta_A, ref.delta_A, rtol=1e-9)


def test_compiled_path_rejects_what_it_cannot_do(two_link):
    sc = rts.scenarios.paper_two_link(rho="derived")
    with pytest.raises(rts.InvalidArgument, match="PolynomialBound"):
        sc.controller.compiled()


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_pose_scenarios_compiled_equal_reference(name, rng):
    """6-D pose task, task metric, payload bounds, inertia-weighted posture and the sampled-data guard."""
    sc = rts.scenarios.pose_scenario(name, duration=1.0)
    ctrl = sc.controller
    nq, nv = ctrl.model.nq, ctrl.model.nv
    states = [(float(rng.uniform(0, 1)), sc.q0 + rng.normal(0, 0.05, nq), rng.normal(0, 0.3, nv)) for _ in range(8)]
    _assert_same(ctrl, states)


def test_compiled_log3_near_pi_and_zero():
    from robust_ts.control.compiled import _hlog3, _jlog3, _log3

    rng = np.random.default_rng(5)
    for angle in (1e-9, 1e-5, 1e-3, 0.7, 2.5, np.pi - 1e-3, np.pi - 1e-5, np.pi - 1e-8):
        axis = rng.normal(size=3)
        R = pin.exp3(angle * axis / np.linalg.norm(axis))
        theta = _log3(R)
        np.testing.assert_allclose(pin.exp3(theta), R, atol=1e-10)
        np.testing.assert_allclose(theta, pin.log3(R), atol=1e-6 if np.pi - angle < 1e-4 else 1e-12)
        if angle < 3.0:
            np.testing.assert_allclose(_jlog3(theta), pin.Jlog3(R), atol=1e-9)
        if 1e-3 < angle < 3.0:
            w = rng.normal(size=3)
            np.testing.assert_allclose(_hlog3(theta, _jlog3(theta) @ w), pin.Hlog3(R, w), atol=1e-9)


def test_generic_branch_equals_reference(rng):
    """A position task with a task metric and an inertia-weighted posture takes the generic branch."""
    sc = rts.scenarios.any_arm("ur5", duration=1.0)
    ctrl = sc.controller
    assert ctrl.task_metric is not None and not ctrl.compiled()._position and not ctrl.compiled()._pose
    nq, nv = ctrl.model.nq, ctrl.model.nv
    states = [(float(rng.uniform(0, 1)), sc.q0 + rng.normal(0, 0.05, nq), rng.normal(0, 0.3, nv)) for _ in range(6)]
    _assert_same(ctrl, states)
