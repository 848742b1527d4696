"""Split model: perturbations, friction and disturbance of the true plant."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robust_ts as rts


def test_known_model_is_not_mutated_by_building_the_true_one(two_link):
    before = [np.array(two_link.model.inertias[j].toDynamicParameters()) for j in range(1, 3)]
    split = rts.SplitModel(
        two_link,
        known=rts.Perturbation(mass_scale=0.75),
        true=rts.Perturbation(mass_scale=1.3, length_scale=1.1, payload=rts.Payload(2.0)),
    )
    after = [np.array(two_link.model.inertias[j].toDynamicParameters()) for j in range(1, 3)]
    for b, a in zip(before, after):
        np.testing.assert_array_equal(a, b)
    assert split.known.model.inertias[1].mass == pytest.approx(7.5)
    assert split.true.robot.model.inertias[1].mass == pytest.approx(13.0)
    assert split.known.model is not split.true.robot.model
    assert split.known.data is not split.true.robot.data


def test_mass_scale_scales_the_inertia_matrix(two_link, rng):
    scaled = rts.Perturbation(mass_scale=0.75).apply(two_link)
    for _ in range(5):
        q = rng.uniform(-3, 3, 2)
        np.testing.assert_allclose(scaled.terms(q, np.zeros(2)).M, 0.75 * two_link.terms(q, np.zeros(2)).M)


def test_per_joint_mass_scale_by_name(two_link):
    p = rts.Perturbation(mass_scale={"joint2": 2.0}).apply(two_link)
    assert p.model.inertias[1].mass == pytest.approx(10.0)
    assert p.model.inertias[2].mass == pytest.approx(10.0)
    with pytest.raises(rts.InvalidArgument, match="elbow"):
        rts.Perturbation(mass_scale={"elbow": 2.0}).apply(two_link)


def test_length_scale_moves_joints_masses_and_tool(two_link):
    p = rts.Perturbation(length_scale=(1.2, 0.8)).apply(two_link)
    q = np.array([0.3, 0.5])
    x = 1.2 * np.cos(0.3) + 0.8 * np.cos(0.8)
    z = 1.2 * np.sin(0.3) + 0.8 * np.sin(0.8)
    np.testing.assert_allclose(p.frame_pose(q).translation, [x, 0, z], atol=1e-12)
    # Gravity torque of joint 2: m2 g l2 cos(q1 + q2) with the longer/shorter link.
    g2 = p.terms(q, np.zeros(2)).h[1]
    assert g2 == pytest.approx(5.0 * 9.8 * 0.8 * np.cos(0.8))


def test_payload_adds_a_point_mass_at_the_tool(two_link):
    p = rts.Perturbation(payload=rts.Payload(3.0)).apply(two_link)
    q = np.array([0.0, 0.0])
    # Gravity torque at joint 1 with the arm horizontal: g (m1 l1 + (m2 + mp)(l1 + l2)).
    assert p.terms(q, np.zeros(2)).h[0] == pytest.approx(9.8 * (10 * 1 + 8 * 2))


def test_plant_acceleration_includes_friction_and_disturbance(two_link, rng):
    friction = rts.Friction(viscous=(2.0, 3.0), coulomb=1.0, width=0.01)
    plant = rts.Plant(two_link, friction, disturbance=lambda t: np.array([5.0, -1.0]) * t)
    q, v, tau = rng.normal(size=2), np.array([0.5, -0.02]), np.array([10.0, -3.0])
    t = 0.7
    expected_ext = np.array([2.0, 3.0]) * v + np.tanh(v / 0.01) + np.array([5.0, -1.0]) * t
    qdd = plant.acceleration(t, q, v, tau)
    terms = two_link.terms(q, v)
    np.testing.assert_allclose(terms.M @ qdd + terms.h + expected_ext, tau, atol=1e-9)
    np.testing.assert_allclose(plant.external_torque(t, v), expected_ext)


def test_constant_disturbance_and_bad_values(two_link):
    plant = rts.Plant(two_link, disturbance=5.0)
    np.testing.assert_array_equal(plant.disturbance(3.0), [5.0, 5.0])
    with pytest.raises(rts.InvalidArgument, match="disturbance"):
        rts.Plant(two_link, disturbance=(1.0, 2.0, 3.0))
    with pytest.raises(rts.InvalidArgument, match="friction width"):
        rts.Friction(coulomb=1.0, width=0.0)
    with pytest.raises(rts.InvalidArgument, match="payload mass"):
        rts.Payload(-1.0)


def test_panda_payload_is_on_the_hand(rng):
    panda = rts.RobotModel.from_example_robot_data("panda")
    heavy = rts.Perturbation(payload=rts.Payload(1.0, (0, 0, 0.05))).apply(panda)
    q = pin.neutral(panda.model)
    total = sum(heavy.model.inertias[j].mass for j in range(1, heavy.model.njoints))
    base = sum(panda.model.inertias[j].mass for j in range(1, panda.model.njoints))
    assert total == pytest.approx(base + 1.0)
    # The extra gravity wrench acts at the tool frame position.
    g_extra = heavy.terms(q, np.zeros(panda.nv)).h - panda.terms(q, np.zeros(panda.nv)).h
    pose = panda.frame_pose(q)
    J = panda.terms(q, np.zeros(panda.nv)).J
    point = pose.translation + pose.rotation @ np.array([0, 0, 0.05])
    # Jacobian of the payload point: J_lin + [ω]× lever, in world-aligned axes.
    lever = point - pose.translation
    J_point = J[:3] - pin.skew(lever) @ J[3:]
    np.testing.assert_allclose(g_extra, J_point.T @ np.array([0, 0, 9.81]), atol=1e-9)
