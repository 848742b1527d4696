"""Singularities (σ monitor, one warning, bounded torque) and limits (saturation, joint limits, continuous joints)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import robust_ts as rts

Q_A = np.array([0.0, -1.7, 1.7, -1.6, -1.0, 0.4])


def test_path_through_wrist_singularity_is_safe(ur5):
    """UR5 wrist singularity (q5 = 0): one warning, no NaN, torques within the URDF effort limits, recovery."""
    q_b = Q_A.copy()
    q_b[4] = -0.01  # the pose where wrist joints 4 and 6 align
    A, B = ur5.frame_pose(Q_A), ur5.frame_pose(q_b)
    ref = rts.PoseWaypoints([A, B, A], [2.0, 2.0])
    ctrl = rts.RobustTaskSpaceController(ur5, rts.PoseTask("full", rotation_scale=0.2), ref, K=100.0, alpha=20.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = rts.simulate(rts.Plant(ur5), ctrl, Q_A, np.zeros(6), 4.0, control_period=1e-3)
    singular = [w for w in caught if issubclass(w.category, rts.control.SingularityWarning)]
    assert len(singular) == 1  # once per controller, not once per step
    s = rts.summary(res)
    assert s["status"] == "ok"
    assert s["min_sigma"] < ctrl.singular_threshold  # the path did reach the singular region
    assert ctrl.min_sigma == pytest.approx(s["min_sigma"])
    assert np.all(np.isfinite(res.tau)) and np.all(np.isfinite(res.q))
    assert np.all(np.max(np.abs(res.tau), axis=0) <= ur5.effort_limit)
    assert np.max(np.abs(res.e)) < 0.02  # degraded near the singularity, not lost
    assert np.max(np.abs(res.e[-1])) < 1e-4  # and back on track once it is left


def test_no_warning_away_from_singularities(ur5):
    A = ur5.frame_pose(Q_A)
    ref = rts.PoseWaypoints([A, A], [1.0])
    ctrl = rts.RobustTaskSpaceController(ur5, rts.PoseTask("full", rotation_scale=0.2), ref, K=100.0, alpha=20.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", rts.control.SingularityWarning)
        ctrl(0.0, Q_A, np.zeros(6))
    assert ctrl.last.damping == 0.0


class _Constant:
    """A controller that asks for a fixed torque (and exposes the attributes results look for)."""

    def __init__(self, robot, tau):
        self.model, self.tau = robot, np.asarray(tau, float)
        self.task = rts.PositionTask("xz")
        self.reference = rts.Circle((1.2, 0.4), 0.3, 1.0)
        self.last = None

    def __call__(self, t, q, v):
        return self.tau


def test_saturation_clips_to_effort_limit_and_is_reported(two_link):
    plant = rts.Plant(two_link)
    ctrl = _Constant(two_link, [8000.0, -100.0])  # joint 1 above its 5000 N·m limit, joint 2 below
    res = rts.simulate(plant, ctrl, [0.3, -0.5], [0.0, 0.0], 0.05, control_period=1e-3, saturate=True)
    np.testing.assert_allclose(res.tau[:, 0], 5000.0)
    np.testing.assert_allclose(res.tau[:, 1], -100.0)
    report = rts.analysis.limit_report(res)
    assert report["saturation_share"] == [1.0, 0.0]
    assert rts.summary(res)["limits"]["saturation_share"] == [1.0, 0.0]
    free = rts.simulate(plant, ctrl, [0.3, -0.5], [0.0, 0.0], 0.05, control_period=1e-3)
    assert free.saturated is None and rts.analysis.limit_report(free)["saturation_share"] is None
    np.testing.assert_allclose(free.tau[:, 0], 8000.0)


def test_velocity_and_position_limits_are_monitored(two_link):
    plant = rts.Plant(two_link)
    ctrl = _Constant(two_link, [5000.0, 0.0])
    res = rts.simulate(plant, ctrl, [0.3, -0.5], [0.0, 0.0], 0.6, control_period=1e-3)
    report = rts.analysis.limit_report(res)
    assert report["max_velocity_ratio"] > 1.0  # 20 rad/s limit of the URDF exceeded
    assert report["velocity_limit_share"][0] > 0.0
    assert report["position_limit_share"][0] > 0.0  # |q1| > 6.28 rad
    calm = rts.simulate(plant, _Constant(two_link, [0.0, 0.0]), [0.3, -0.5], [0.0, 0.0], 0.05)
    assert rts.analysis.limit_report(calm)["position_limit_share"] == [0.0, 0.0]


def test_continuous_joints_track_a_circle():
    """nq ≠ nv: the Kinova arm's continuous joints (cos/sin pairs) are integrated with pin.integrate."""
    sc = rts.scenarios.any_arm("kinova", duration=1.5)
    model = sc.plant.robot.model
    assert model.nq == 9 and model.nv == 6
    res = sc.run()
    assert res.meta["status"] == "ok"
    pairs = [(j.idx_q, j.nq) for j in model.joints[1:] if j.nq == 2]
    assert len(pairs) == 3
    for iq, _ in pairs:  # each continuous joint stays on the unit circle
        np.testing.assert_allclose(res.q[:, iq] ** 2 + res.q[:, iq + 1] ** 2, 1.0, atol=1e-9)
    assert rts.analysis.task_errors(res, 1.0)["max_position"] < 5e-3
