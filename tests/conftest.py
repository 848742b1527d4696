"""Shared fixtures: arms are loaded once per test session (loading a URDF takes ~0.3 s)."""

from __future__ import annotations

import os

# Small matrices only: BLAS threads just compete with the simulation loop (and other jobs) on a shared machine.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import warnings

import pytest

import robust_ts as rts


@pytest.fixture(scope="session")
def ur5() -> rts.RobotModel:
    return rts.RobotModel.from_example_robot_data("ur5")


@pytest.fixture(scope="session")
def panda() -> rts.RobotModel:
    return rts.RobotModel.from_example_robot_data("panda")


@pytest.fixture(scope="session")
def two_link() -> rts.RobotModel:
    return rts.RobotModel.from_urdf(rts.bundled_urdf("two_link_elbow"), ee_frame="tool", gravity=(0.0, 0.0, -9.8))


@pytest.fixture(autouse=True)
def _no_leaked_figures():
    yield
    import sys

    if "matplotlib.pyplot" in sys.modules:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sys.modules["matplotlib.pyplot"].close("all")
