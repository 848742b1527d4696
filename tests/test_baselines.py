"""Baselines: computed torque is the robust law with ρ = 0; OSC with matched gains equals it; joint PD tracks IK."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robust_ts as rts

Q = np.array([0.0, -1.7, 1.7, -1.6, -1.0, 0.4])


def _ref(ur5):
    return rts.PoseFigureEight(ur5.frame_pose(Q), 0.05, 2.0, rotation_amplitude=0.2, ramp=0.3)


def test_osc_with_matched_gains_equals_computed_torque(ur5, panda):
    for robot, q in ((ur5, Q), (panda, np.array([0.0, -0.5, 0.0, -2.2, 0.0, 1.8, 0.785, 0.02, 0.02]))):
        ref = rts.PoseFigureEight(robot.frame_pose(q), 0.05, 2.0, rotation_amplitude=0.2)
        task = rts.PoseTask("full", rotation_scale=0.2)
        K, alpha = 100.0, 20.0
        ct = rts.computed_torque(robot, task, ref, K=K, alpha=alpha)
        osc = rts.OperationalSpaceController(robot, task, ref, Kp=K + alpha**2, Kd=2 * alpha)
        v = np.linspace(-0.3, 0.3, robot.nv)
        np.testing.assert_allclose(osc(0.4, q, v), ct(0.4, q, v), rtol=1e-9, atol=1e-9)
        assert ct.robust is False and np.all(ct.last.u_r == 0.0)
        assert osc.model is robot and osc.task is task and osc.reference is ref and osc.last is not None


def test_computed_torque_rejects_rho(ur5):
    with pytest.raises(rts.InvalidArgument, match="rho"):
        rts.computed_torque(ur5, rts.PoseTask(), _ref(ur5), rho=1.0)


def test_osc_tracks_with_exact_model(ur5):
    ref = _ref(ur5)
    osc = rts.OperationalSpaceController(ur5, rts.PoseTask("full", rotation_scale=0.2), ref, Kp=400.0)
    res = rts.simulate(rts.Plant(ur5), osc, Q, np.zeros(6), 1.5, control_period=1e-3)
    assert rts.analysis.task_errors(res, 1.0)["max_position"] < 1e-4
    assert "min_sigma" in rts.summary(res)


def test_joint_pd_gravity_follows_the_ik_trajectory(ur5):
    ref = _ref(ur5)
    task = rts.PoseTask("full", rotation_scale=0.2)
    traj = rts.control.IKJointTrajectory(ur5, ref, 2.0, Q, task)
    q_d, v_d, _ = traj(0.7)
    np.testing.assert_allclose(ur5.frame_pose(q_d).translation, ref(0.7)[0].translation, atol=1e-6)
    h = 1e-4
    np.testing.assert_allclose(pin.difference(ur5.model, traj(0.7 - h)[0], traj(0.7 + h)[0]) / (2 * h), v_d, atol=1e-3)
    m_diag = np.diag(ur5.terms(Q, np.zeros(6)).M)  # per-joint gains for a 30 rad/s, critically damped loop
    pd = rts.JointPDGravity(ur5, task, ref, traj, Kp=900.0 * m_diag, Kd=60.0 * m_diag)
    res = rts.simulate(rts.Plant(ur5), pd, Q, np.zeros(6), 1.5, control_period=1e-3)
    err = rts.analysis.task_errors(res, 1.0)
    assert err["max_position"] < 5e-3  # PD lags, but follows
    assert pd.last is not None and pd.model is ur5


def test_baselines_reject_bad_arguments(ur5):
    with pytest.raises(rts.InvalidArgument, match="Kp"):
        rts.OperationalSpaceController(ur5, rts.PoseTask(), _ref(ur5), Kp=-1.0)
    with pytest.raises(rts.InvalidArgument, match="joint_reference"):
        rts.JointPDGravity(ur5, rts.PoseTask(), _ref(ur5), None)
