"""Shared fixtures: arms are loaded and the paper's runs simulated once per test session."""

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
