"""Compiled (packed) MinimumJerk and PoseWaypoints equal their ``__call__``, and the compiled controller uses them."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robust_ts as rts
from robust_ts.control.engine import PythonPathWarning
from robust_ts.trajectories import (
    MINIMUM_JERK,
    POSE_WAYPOINTS,
    evaluate_packed_pose,
    evaluate_packed_position,
)


def _times(starts, end):
    """Before the start, every segment boundary, the end, after it, and many times in between."""
    starts = np.asarray(starts, float)
    edges = np.concatenate((starts, [end]))
    inside = np.linspace(starts[0], end, 97)
    return np.concatenate(([starts[0] - 1.0, starts[0] - 1e-9], edges, edges + 1e-9, edges - 1e-9, inside,
                           [end + 0.5, end + 10.0]))  # fmt: skip


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_minimum_jerk_packed_equals_call(dim, rng):
    ref = rts.MinimumJerk(start=rng.normal(size=dim), goal=rng.normal(size=dim), duration=1.3, t0=0.4)
    kind, packed = ref.packed()
    assert kind == MINIMUM_JERK
    out = np.full((3, dim), np.nan)
    for t in _times([ref.t0], ref.t0 + ref.duration):
        evaluate_packed_position(kind, packed, float(t), out)
        np.testing.assert_allclose(out, np.array(ref(t)), rtol=0, atol=1e-12, err_msg=f"t = {t}")


def _near_pi(R, axis):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    return pin.exp3((np.pi - 1e-6) * k) @ R


def _waypoints(count, rng):
    X0 = pin.SE3(pin.exp3(np.array([0.2, -0.4, 0.1])), np.array([0.4, 0.1, 0.5]))
    if count == 2:  # one segment, a rotation of almost π
        return [X0, pin.SE3(_near_pi(X0.rotation, (0.3, -1.0, 0.5)), X0.translation + np.array([0.1, -0.2, 0.05]))], 0.8
    if count == 3:  # translations only: φ = log3(I) = 0 exactly
        return [pin.SE3(np.eye(3), np.array(x)) for x in ([0.4, 0.1, 0.5], [0.5, 0.1, 0.4], [0.5, 0.2, 0.4])], 0.6
    X1 = pin.SE3(pin.exp3(rng.normal(0, 0.5, 3)) @ X0.rotation, X0.translation + rng.normal(0, 0.1, 3))
    X2 = pin.SE3(X1.rotation.copy(), X1.translation + np.array([0.0, 0.05, -0.1]))  # no rotation: φ = 0
    X3 = pin.SE3(_near_pi(X2.rotation, (1.0, 0.2, -0.3)), X2.translation + np.array([0.05, 0.0, 0.0]))
    return [X0, X1, X2, X3], [0.5, 0.7, 0.4]


@pytest.mark.parametrize("count", [2, 3, 4])
def test_pose_waypoints_packed_equals_call(count, rng):
    poses, durations = _waypoints(count, rng)
    ref = rts.PoseWaypoints(poses, durations, t0=0.25)
    kind, packed = ref.packed()
    assert kind == POSE_WAYPOINTS
    p, R, nu, acc = np.full(3, np.nan), np.full((3, 3), np.nan), np.full(6, np.nan), np.full(6, np.nan)
    for t in _times(ref.starts, ref.t0 + ref.duration):
        X, nu_ref, acc_ref = ref(t)
        evaluate_packed_pose(kind, packed, float(t), p, R, nu, acc)
        for got, want, name in ((p, X.translation, "p"), (R, X.rotation, "R"), (nu, nu_ref, "nu"),
                                (acc, acc_ref, "acc")):  # fmt: skip
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12, err_msg=f"{name}, t = {t}")


# ----------------------------------------------------------------------------- the compiled controller
class _CountingMinimumJerk(rts.MinimumJerk):
    calls = 0

    def __call__(self, t):
        type(self).calls += 1
        return super().__call__(t)


class _CountingPoseWaypoints(rts.PoseWaypoints):
    calls = 0

    def __call__(self, t):
        type(self).calls += 1
        return super().__call__(t)


def _same_tau_without_python_reference(ctrl, counter, states):
    """The compiled reference gives the τ of the same law fed by the reference evaluated in Python."""
    with pytest.warns(PythonPathWarning, match="reference"):
        python_ref = ctrl.replace(reference=lambda t: ctrl.reference(t))
    for t, q, v in states:
        tau_ref = python_ref(t, q, v).copy()
        before = counter.calls
        tau_fast = ctrl(t, q, v).copy()
        assert counter.calls == before, "the compiled controller evaluated the reference in Python"
        np.testing.assert_allclose(tau_fast, tau_ref, rtol=1e-10, atol=1e-10, err_msg=f"t = {t}")


def test_compiled_controller_with_minimum_jerk(rng):
    panda = rts.RobotModel.from_example_robot_data("panda")
    q = pin.neutral(panda.model)
    q[3], q[5] = -1.5, 1.5
    x0 = panda.frame_pose(q).translation
    ref = _CountingMinimumJerk(start=x0, goal=x0 + np.array([0.05, -0.03, 0.04]), duration=1.0, t0=0.2)
    ctrl = rts.RobustTaskSpaceController(
        panda, rts.PositionTask("xyz"), ref, K=100.0, alpha=20.0, rho=rts.PolynomialBound(10.0, 1.0, 1.0),
        posture=rts.Posture(q + 0.1),
    )  # fmt: skip
    times = [0.0, 0.2, 0.45, 0.7, 1.2, 1.5, *rng.uniform(0.0, 1.5, 4)]
    states = [(float(t), q + rng.normal(0, 0.2, 9), rng.normal(0, 0.5, 9)) for t in times]
    _same_tau_without_python_reference(ctrl, _CountingMinimumJerk, states)


def test_compiled_pose_controller_with_pose_waypoints(rng):
    sc = rts.scenarios.panda_pose(duration=1.0)
    X0 = sc.controller.reference(0.0)[0]
    step = pin.SE3(pin.exp3(np.array([0.0, 0.0, 0.3])), np.array([0.03, 0.0, 0.02]))
    tilt = pin.SE3(pin.exp3(np.array([0.25, -0.1, 0.0])), np.array([0.0, -0.04, 0.0]))
    ref = _CountingPoseWaypoints([X0, X0 * step, X0 * step * tilt, X0], [0.3, 0.4, 0.3], t0=0.1)
    ctrl = sc.controller.replace(reference=ref)
    nq, nv = ctrl.model.nq, ctrl.model.nv
    times = [0.0, *ref.starts, 1.1, 1.4, *rng.uniform(0.0, 1.4, 4)]
    states = [(float(t), sc.q0 + rng.normal(0, 0.05, nq), rng.normal(0, 0.3, nv)) for t in times]
    _same_tau_without_python_reference(ctrl, _CountingPoseWaypoints, states)


def test_a_reference_with_no_compiled_form_is_still_called_in_python():
    """The counting above sees Python evaluations: a plain callable is evaluated once per compiled step."""
    sc = rts.scenarios.panda_pose(duration=1.0)
    ctrl = sc.controller
    calls, figure_eight = [], ctrl.reference

    def plain(t):
        calls.append(t)
        return figure_eight(t)

    with pytest.warns(PythonPathWarning, match="reference"):
        python_ref = ctrl.replace(reference=plain)
    tau_ref = ctrl(0.3, sc.q0, np.zeros(ctrl.model.nv)).copy()
    calls.clear()
    np.testing.assert_allclose(python_ref(0.3, sc.q0, np.zeros(ctrl.model.nv)), tau_ref, rtol=1e-10, atol=1e-10)
    assert calls == [0.3]
