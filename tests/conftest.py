"""Shared fixtures: the bundled two-link arm and the paper's runs (simulated once per session)."""

from __future__ import annotations

import matplotlib
import numpy as np
import pytest

import robust_ts as rts

matplotlib.use("Agg")


@pytest.fixture(scope="session")
def two_link() -> rts.RobotModel:
    return rts.RobotModel.from_urdf(rts.bundled_urdf(), ee_frame="tool", gravity=(0, 0, -9.8))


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
