"""Shared fixtures: arms, the paper's runs and short viewer cases, simulated once per test session."""

from __future__ import annotations

import os

# Small matrices only: BLAS threads just compete with the simulation loop (and other jobs) on a shared machine.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import warnings

import matplotlib
import numpy as np
import pytest

import robust_ts as rts

matplotlib.use("Agg")


@pytest.fixture(scope="session")
def ur5() -> rts.RobotModel:
    return rts.RobotModel.from_example_robot_data("ur5")


@pytest.fixture(scope="session")
def panda() -> rts.RobotModel:
    return rts.RobotModel.from_example_robot_data("panda")


@pytest.fixture(scope="session")
def two_link() -> rts.RobotModel:
    return rts.RobotModel.from_urdf(rts.bundled_urdf("two_link_elbow"), ee_frame="tool", gravity=(0.0, 0.0, -9.8))


@pytest.fixture(scope="session")
def paper_run() -> rts.Result:
    """The paper's case in continuous time (10 s)."""
    return rts.scenarios.paper_two_link().run()


@pytest.fixture(scope="session")
def paper_run_rho0() -> rts.Result:
    """The same case with ρ = 0 (computed torque with the known model)."""
    return rts.scenarios.paper_two_link(robust=False).run()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(autouse=True)
def _no_leaked_figures():
    yield
    import sys

    if "matplotlib.pyplot" in sys.modules:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sys.modules["matplotlib.pyplot"].close("all")


#: A comfortable Panda configuration (elbow bent, hand down), fingers slightly open.
PANDA_Q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.02, 0.02])


@pytest.fixture(scope="session")
def two_link_case():
    """The paper's scenario, 6.5 s of it (one lap of the circle), recorded every 10 ms."""
    sc = rts.scenarios.paper_two_link(duration=6.5)
    return sc, sc.run(sample_period=1e-2)


@pytest.fixture(scope="session")
def two_link_case_rho0():
    """The ρ = 0 contrast, 3 s."""
    sc = rts.scenarios.paper_two_link(duration=3.0, robust=False)
    return sc.run(sample_period=1e-2)


@pytest.fixture(scope="session")
def panda_robot():
    return rts.RobotModel.from_example_robot_data("panda")


@pytest.fixture(scope="session")
def panda_result(panda_robot):
    """The Panda tracing a 10 cm vertical circle for 3.2 s at 1 kHz (known model, ρ = 0)."""
    robot = panda_robot
    x0 = robot.frame_pose(PANDA_Q0).translation
    radius = 0.1
    ref = rts.Circle(x0 - [0.0, radius, 0.0], radius, omega=2.0, u=(0, 1, 0), w=(0, 0, 1))
    ctrl = rts.RobustTaskSpaceController(
        robot, rts.PositionTask("xyz"), ref, K=100.0, alpha=10.0, epsilon=1.0, rho=0.0,
        posture=rts.Posture(PANDA_Q0, 50.0, 10.0),
    )  # fmt: skip
    plant = rts.Plant(robot.copy())
    return rts.simulate(plant, ctrl, PANDA_Q0, np.zeros(robot.nv), 3.2, control_period=1e-3, sample_period=1e-2)
