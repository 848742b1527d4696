"""The Pinocchio plant's public accessors and its copy on another robot model."""

from __future__ import annotations

import numpy as np
import pytest

import robust_ts as rts
from robust_ts.plants import Friction


def test_with_robot_keeps_friction_and_the_disturbance_object(two_link):
    calls = []

    def td(t):
        calls.append(t)
        return np.array([np.sin(t), 0.5])

    friction = Friction(viscous=[1.0, 2.0], coulomb=0.3)
    plant = rts.Plant(two_link, friction, td)
    heavier = rts.Perturbation(mass_scale=1.3).apply(two_link)
    n_calls = len(calls)
    other = plant.with_robot(heavier)
    assert len(calls) == n_calls  # the disturbance is shared, not called again
    assert other.robot is heavier and plant.robot is two_link
    assert other.friction is friction and other.disturbance_spec is td
    fresh = rts.Plant(heavier, friction, td)
    q, v, tau = np.array([0.2, 0.4]), np.array([0.3, -0.1]), np.array([1.0, -2.0])
    np.testing.assert_array_equal(other.acceleration(0.7, q, v, tau), fresh.acceleration(0.7, q, v, tau))
    np.testing.assert_array_equal(other.external_torque(0.7, v), plant.external_torque(0.7, v))
    with pytest.raises(rts.InvalidArgument, match="nv"):
        plant.with_robot(rts.RobotModel.from_example_robot_data("ur5"))


def test_friction_and_disturbance_accessors_are_read_only(two_link):
    plant = rts.Plant(two_link, Friction(1.0), 2.0)
    with pytest.raises(AttributeError):
        plant.friction = Friction(5.0)  # type: ignore[misc]
    spec = plant.disturbance_spec
    np.testing.assert_array_equal(spec, [2.0, 2.0])
    with pytest.raises(ValueError):
        spec[0] = 0.0
    np.testing.assert_array_equal(rts.Plant(two_link).disturbance_spec, [0.0, 0.0])
    rebuilt = rts.Plant(two_link, plant.friction, plant.disturbance_spec)
    v = np.array([0.1, -0.3])
    np.testing.assert_array_equal(rebuilt.external_torque(0.0, v), plant.external_torque(0.0, v))
