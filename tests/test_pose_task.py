"""PoseTask: ė and ë are the exact time derivatives of e (finite differences along moving robot and reference)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robust_ts as rts


def _joint_path(robot: rts.RobotModel, seed: int = 0):
    """A smooth joint trajectory q(t) = q0 ⊕ (a ∘ sin(b t + c)) with exact q̇, q̈."""
    rng = np.random.default_rng(seed)
    nv = robot.nv
    q0 = pin.randomConfiguration(robot.model, -np.ones(robot.nq), np.ones(robot.nq)) if robot.nq != nv else None
    if q0 is None:
        q0 = rng.uniform(-1.0, 1.0, nv)
    a, b, c = rng.uniform(0.2, 0.6, nv), rng.uniform(0.5, 2.0, nv), rng.uniform(0, 2 * np.pi, nv)

    def path(t: float):
        q = pin.integrate(robot.model, q0, a * np.sin(b * t + c))
        return q, a * b * np.cos(b * t + c), -a * b**2 * np.sin(b * t + c)

    return path


def _references():
    center = pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.4, 0.8), np.array([0.4, 0.1, 0.5]))
    fig8 = rts.PoseFigureEight(center, 0.1, 2.0, axis=(0.3, 1.0, 0.2), rotation_amplitude=0.6, ramp=0.5)
    goal = pin.SE3(pin.rpy.rpyToMatrix(-0.5, 0.6, 2.0), np.array([0.2, -0.3, 0.6]))
    way = rts.PoseWaypoints([center, goal, pin.SE3(np.eye(3), np.array([0.5, 0.0, 0.3]))], [1.0, 0.8])
    return {"figure8": fig8, "waypoints": way}


def _state(robot, task, path, ref, t):
    q, v, a = path(t)
    return task.state(robot.terms(q, v), v, ref(t)), a


@pytest.mark.parametrize("ref_name", ["figure8", "waypoints"])
@pytest.mark.parametrize("axes", ["full", "position+yaw", ("rx", "ry", "rz")])
def test_pose_error_derivatives_match_finite_differences(ur5, ref_name, axes):
    ref = _references()[ref_name]
    task = rts.PoseTask(axes, rotation_scale=0.3)
    path = _joint_path(ur5)
    h = 1e-5
    for t in (0.13, 0.41, 0.77, 1.25):
        ts, a = _state(ur5, task, path, ref, t)
        tp, _ = _state(ur5, task, path, ref, t + h)
        tm, _ = _state(ur5, task, path, ref, t - h)
        de_fd = (tp.e - tm.e) / (2 * h)
        dde_fd = (tp.de - tm.de) / (2 * h)
        np.testing.assert_allclose(ts.de, de_fd, atol=1e-6, rtol=1e-6)
        np.testing.assert_allclose(ts.drift - ts.J @ a, dde_fd, atol=1e-5, rtol=1e-5)
        assert np.linalg.norm(ts.e) > 1e-2  # the check is not trivial: the robot is off the reference


def test_pose_task_on_a_redundant_arm(panda):
    task = rts.PoseTask("full", rotation_scale=1.0)
    ref = _references()["figure8"]
    path = _joint_path(panda, seed=3)
    h = 1e-5
    ts, a = _state(panda, task, path, ref, 0.6)
    tp, _ = _state(panda, task, path, ref, 0.6 + h)
    tm, _ = _state(panda, task, path, ref, 0.6 - h)
    np.testing.assert_allclose(ts.de, (tp.e - tm.e) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(ts.drift - ts.J @ a, (tp.de - tm.de) / (2 * h), atol=1e-5)
    assert ts.J.shape == (6, panda.nv)


def test_pose_error_is_zero_on_target_and_rotation_vector_is_world_frame(ur5):
    q = np.array([0.1, -1.2, 1.4, -0.3, 1.2, 0.4])
    terms = ur5.terms(q, np.zeros(6))
    task = rts.PoseTask()
    ts = task.state(terms, np.zeros(6), (terms.pose, np.zeros(6), np.zeros(6)))
    np.testing.assert_allclose(ts.e, 0.0, atol=1e-12)
    np.testing.assert_allclose(ts.J, terms.J, atol=1e-12)  # Jlog3(I) = I
    # a small world-frame rotation δ of the target appears as e_R = δ
    delta = np.array([0.01, -0.02, 0.015])
    target = pin.SE3(pin.exp3(delta) @ terms.pose.rotation, terms.pose.translation)
    ts = task.state(terms, np.zeros(6), (target, np.zeros(6), np.zeros(6)))
    np.testing.assert_allclose(ts.e[3:], delta, atol=1e-12)
    np.testing.assert_allclose(ts.x_des[3:], pin.log3(target.rotation), atol=1e-12)


def test_pose_task_rejects_bad_input():
    with pytest.raises(rts.InvalidArgument, match="axes"):
        rts.PoseTask("yaw")
    with pytest.raises(rts.InvalidArgument, match="axes"):
        rts.PoseTask(("x", "x"))
    with pytest.raises(rts.InvalidArgument, match="rotation_scale"):
        rts.PoseTask(rotation_scale=0.0)


def test_pose_references_are_consistent():
    """Twist and acceleration of the SE(3) references are the derivatives of their pose."""
    h = 1e-6
    for ref in _references().values():
        for t in (0.05, 0.3, 0.9, 1.3):
            _, nu, acc = ref(t)
            Pp, nup, _ = ref(t + h)
            Pm, num, _ = ref(t - h)
            np.testing.assert_allclose((Pp.translation - Pm.translation) / (2 * h), nu[:3], atol=1e-6)
            w_fd = pin.log3(Pp.rotation @ Pm.rotation.T) / (2 * h)  # world angular velocity
            np.testing.assert_allclose(w_fd, nu[3:], atol=1e-6)
            np.testing.assert_allclose((nup - num) / (2 * h), acc, atol=1e-5)


def test_waypoints_rest_at_the_waypoints():
    ref = _references()["waypoints"]
    for t in (0.0, 1.0, 1.8, 5.0):
        _, nu, acc = ref(t)
        np.testing.assert_allclose(nu, 0.0, atol=1e-12)
        np.testing.assert_allclose(acc, 0.0, atol=1e-12)
    P, _, _ = ref(1.0)
    assert np.allclose(P.translation, ref.poses[1].translation)


def test_smooth_start_starts_at_rest():
    s, ds, dds = rts.trajectories.smooth_start(0.0, 1.0)
    assert (s, ds, dds) == (0.0, 0.0, 0.0)
    s, ds, dds = rts.trajectories.smooth_start(1.0 - 1e-9, 1.0)
    assert abs(s - 0.5) < 1e-6 and abs(ds - 1.0) < 1e-6


@pytest.mark.parametrize("angle", [0.0, 1e-7, 1e-4, 2e-3])
def test_pose_derivatives_near_zero_orientation_error(ur5, angle):
    """On and near the target (R_e ≈ I, where Hlog3 is singular) ë is finite and still exact."""
    path = _joint_path(ur5, seed=5)
    axis = np.array([0.6, -0.8, 0.0])

    def ref(t):
        q, v, a = path(t)
        terms = ur5.terms(q, v)
        # a reference that moves exactly with the tool, rotated by a constant small world rotation
        Rc = pin.exp3(angle * axis)
        pose = pin.SE3(Rc @ terms.pose.rotation, terms.pose.translation)
        w = terms.J[3:] @ v
        dw = terms.J[3:] @ a + terms.dJv[3:]
        return (
            pose,
            np.concatenate((terms.J[:3] @ v, Rc @ w)),
            np.concatenate((terms.J[:3] @ a + terms.dJv[:3], Rc @ dw)),
        )

    task = rts.PoseTask("full")
    h = 1e-5
    ts, a = _state(ur5, task, path, ref, 0.5)
    tp, _ = _state(ur5, task, path, ref, 0.5 + h)
    tm, _ = _state(ur5, task, path, ref, 0.5 - h)
    assert np.all(np.isfinite(ts.drift))
    np.testing.assert_allclose(ts.e[3:], angle * axis, atol=1e-12)
    np.testing.assert_allclose(ts.de, (tp.e - tm.e) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(ts.drift - ts.J @ a, (tp.de - tm.de) / (2 * h), atol=1e-5)


def test_figure_eight_fill_pose_matches_call():
    ref = rts.PoseFigureEight(pin.SE3(pin.exp3(np.array([0.1, -0.2, 0.3])), np.array([0.4, 0.1, 0.5])), 0.12,
                              1.5, rotation_amplitude=0.35, axis=(0.3, 0.3, 1.0), ramp=0.5, phase=0.2)  # fmt: skip
    p, R, nu, acc = np.zeros(3), np.zeros((3, 3)), np.zeros(6), np.zeros(6)
    for t in (0.0, 0.2, 0.5, 1.7, 4.0):
        X, nu_ref, acc_ref = ref(t)
        ref.fill_pose(t, p, R, nu, acc)
        np.testing.assert_allclose(p, X.translation, atol=1e-15)
        np.testing.assert_allclose(R, X.rotation, atol=1e-14)
        np.testing.assert_allclose(nu, nu_ref, atol=1e-14)
        np.testing.assert_allclose(acc, acc_ref, atol=1e-13)


@pytest.mark.parametrize("axes", ["full", "position", "position+yaw"])
def test_pose_state_equals_the_oracle_at_every_rotation_error(axes):
    """``PoseTask.state`` against the oracle's closed forms of ``J_log`` and ``d/dt J_log`` (``tests/oracle.py``), to
    1e-9, for rotation errors from 0 to 0.5 rad: 1e-4 … 2e-3 rad included, where ``pin.Jlog3`` and ``pin.Hlog3``
    (which ``state`` used until it became the compiled kernel) lose digits (the drift off by up to ~4e-4)."""
    from types import SimpleNamespace

    from oracle import task_state

    sc = rts.scenarios.pose_scenario("panda", duration=1.0)
    robot = sc.controller.model
    task = rts.PoseTask(axes, rotation_scale=0.2)
    rng = np.random.default_rng(3)
    for angle in (0.0, 1e-9, 1e-4, 3e-4, 1e-3, 2e-3, 0.05, 0.5):
        q = sc.q0 + rng.normal(0, 0.2, robot.nq)
        v = rng.normal(0, 0.5, robot.nv)
        pose = robot.frame_pose(q)
        axis = rng.normal(size=3)
        R_d = pin.exp3(angle * axis / np.linalg.norm(axis)) @ pose.rotation
        sample = (pin.SE3(R_d, pose.translation + rng.normal(0, 0.01, 3)), rng.normal(0, 0.3, 6), rng.normal(0, 1, 6))
        terms = robot.terms(q, v)
        ts = task.state(terms, v, sample)
        want = task_state(SimpleNamespace(task=task, model=robot, reference=lambda t, s=sample: s), 0.0, q, v)
        for name in ("e", "de", "J", "drift"):
            a, b = getattr(ts, name), want[name]
            assert np.linalg.norm(a - b) <= 1e-9 * np.linalg.norm(b) + 1e-12, (angle, name, a - b)
        # the coordinates: [p; L log3(R)] of the frame and of the reference, on the task's rows
        np.testing.assert_allclose(ts.x, task.coordinates(terms), rtol=1e-9, atol=1e-12)
        x_des = np.concatenate((sample[0].translation, 0.2 * pin.log3(R_d)))[task.rows]
        np.testing.assert_allclose(ts.x_des, x_des, rtol=1e-9, atol=1e-12)


def test_pose_state_names_a_bad_reference():
    task = rts.PoseTask("full")
    sc = rts.scenarios.pose_scenario("panda", duration=1.0)
    robot = sc.controller.model
    terms, v = robot.terms(sc.q0, np.zeros(robot.nv)), np.zeros(robot.nv)
    with pytest.raises(rts.InvalidArgument, match="SE3"):
        task.state(terms, v, (np.eye(4), np.zeros(6), np.zeros(6)))
    with pytest.raises(rts.InvalidArgument, match="6-D twist"):
        task.state(terms, v, (terms.pose, np.zeros(3), np.zeros(6)))
    with pytest.raises(rts.InvalidArgument, match="nv velocities"):
        task.state(terms, np.zeros(3), (terms.pose, np.zeros(6), np.zeros(6)))
