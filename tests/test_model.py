"""RobotModel against the closed-form two-link dynamics and finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robust_ts as rts

L1 = L2 = 1.0
M1, M2 = 10.0, 5.0
G = 9.8

angle = st.floats(-np.pi, np.pi, allow_nan=False)
speed = st.floats(-3.0, 3.0, allow_nan=False)


def closed_form(q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The paper's Eq. 49–53 with the errata of DESIGN §1 (point masses at the tips)."""
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    M11 = (M1 + M2) * L1**2 + M2 * L2**2 + 2 * M2 * L1 * L2 * c2
    M12 = M2 * L2**2 + M2 * L1 * L2 * c2
    M22 = M2 * L2**2
    h1 = (
        -M2 * L1 * L2 * s2 * v[1] ** 2
        - 2 * M2 * L1 * L2 * s2 * v[0] * v[1]
        + M2 * L2 * G * np.cos(q[0] + q[1])
        + (M1 + M2) * L1 * G * np.cos(q[0])
    )
    h2 = M2 * L2 * G * np.cos(q[0] + q[1]) + M2 * L1 * L2 * s2 * v[0] ** 2
    return np.array([[M11, M12], [M12, M22]]), np.array([h1, h2])


@settings(max_examples=60, deadline=None)
@given(q1=angle, q2=angle, v1=speed, v2=speed)
def test_mass_matrix_and_nonlinear_effects_match_closed_form(two_link, q1, q2, v1, v2):
    q, v = np.array([q1, q2]), np.array([v1, v2])
    terms = two_link.terms(q, v)
    M, h = closed_form(q, v)
    np.testing.assert_allclose(terms.M, M, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(terms.h, h, rtol=1e-12, atol=1e-10)
    np.testing.assert_array_equal(terms.M, terms.M.T)


def test_paper_m12_typo_is_not_what_pinocchio_computes(two_link):
    """The paper prints cos(q1) in M12 and drops m2 in M11's last term; both are wrong."""
    q = np.array([0.4, 1.1])
    M = two_link.terms(q, np.zeros(2)).M
    paper_M12 = L2**2 * M2 + L1 * L2 * M2 * np.cos(q[0])
    paper_M11 = L2**2 * M2 + 2 * L1 * L2 * np.cos(q[1]) + L1**2 * (M1 + M2)
    assert abs(M[0, 1] - paper_M12) > 0.1
    assert abs(M[0, 0] - paper_M11) > 0.1


def test_tip_position_is_planar_forward_kinematics(two_link, rng):
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, 2)
        p = two_link.terms(q, np.zeros(2)).pose.translation
        x = L1 * np.cos(q[0]) + L2 * np.cos(q[0] + q[1])
        z = L1 * np.sin(q[0]) + L2 * np.sin(q[0] + q[1])
        np.testing.assert_allclose(p, [x, 0.0, z], atol=1e-12)


@pytest.mark.parametrize("name", ["two_link", "panda"])
def test_jacobian_and_drift_match_finite_differences(name, two_link, rng):
    robot = two_link if name == "two_link" else rts.RobotModel.from_example_robot_data("panda")
    model = robot.model
    for _ in range(3):
        q = pin.randomConfiguration(model) if name == "panda" else rng.uniform(-3, 3, 2)
        v = rng.normal(size=robot.nv)
        terms = robot.terms(q, v)
        h = 1e-6

        def twist_at(s: float, q=q, v=v) -> tuple[np.ndarray, np.ndarray]:
            qs = pin.integrate(model, q, s * v)
            t = robot.terms(qs, v)
            return t.pose.translation, t.J @ v

        # Linear rows of J: d/ds p(q + s v) = J_lin v.
        p_plus, w_plus = twist_at(h)
        p_minus, w_minus = twist_at(-h)
        np.testing.assert_allclose((p_plus - p_minus) / (2 * h), terms.J[:3] @ v, rtol=1e-6, atol=1e-7)
        # Angular rows: R(q + s v) = exp(ω s) R(q) in the world frame.
        R_plus = robot.frame_pose(pin.integrate(model, q, h * v)).rotation
        R_minus = robot.frame_pose(pin.integrate(model, q, -h * v)).rotation
        omega = pin.log3(R_plus @ R_minus.T) / (2 * h)
        np.testing.assert_allclose(omega, terms.J[3:] @ v, rtol=1e-6, atol=1e-7)
        # Classical acceleration at q̈ = 0: d/dt (J(q(t)) v) along q̇ = v, v constant.
        np.testing.assert_allclose((w_plus - w_minus) / (2 * h), terms.dJv, rtol=1e-5, atol=1e-5)


def test_forward_dynamics_inverts_the_equation_of_motion(two_link, rng):
    q, v, tau = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2) * 50
    qdd = two_link.forward_dynamics(q, v, tau)
    terms = two_link.terms(q, v)
    np.testing.assert_allclose(terms.M @ qdd + terms.h, tau, atol=1e-9)


def test_unknown_frame_lists_existing_frames(two_link):
    with pytest.raises(rts.errors.UnknownFrame) as err:
        rts.RobotModel(two_link.model, ee_frame="gripper")
    assert "gripper" in str(err.value) and "tool" in str(err.value) and "link2" in str(err.value)
    assert isinstance(err.value, ValueError)


def test_missing_urdf_is_named(tmp_path):
    missing = tmp_path / "nope.urdf"
    with pytest.raises(FileNotFoundError, match=r"nope\.urdf"):
        rts.RobotModel.from_urdf(missing)


@pytest.mark.parametrize(
    ("q", "v", "match"),
    [
        (np.zeros(3), np.zeros(2), r"`q` must have shape \(2,\)"),
        (np.zeros(2), np.zeros((2, 1)), r"`v` must have shape \(2,\)"),
        (np.array([0.0, np.nan]), np.zeros(2), "`q` must be finite"),
        (np.zeros(2), np.array([np.inf, 0.0]), "`v` must be finite"),
    ],
)
def test_bad_state_raises_clear_error(two_link, q, v, match):
    with pytest.raises(rts.InvalidArgument, match=match):
        two_link.terms(q, v)


def test_unknown_example_robot_is_reported():
    with pytest.raises(rts.InvalidArgument, match="not_a_robot"):
        rts.RobotModel.from_example_robot_data("not_a_robot")


def test_inverse_kinematics_elbow_up(two_link):
    q = two_link.inverse_kinematics((1.5, 0.0, 0.4), q_seed=(1.0, -1.4), axes=(0, 2))
    assert q[1] < 0  # elbow up
    np.testing.assert_allclose(two_link.frame_pose(q).translation[[0, 2]], [1.5, 0.4], atol=1e-9)
    with pytest.raises(rts.InvalidArgument, match="did not reach"):
        two_link.inverse_kinematics((3.0, 0.0, 0.0), q_seed=(0.1, 0.1), axes=(0, 2), max_iter=50)
