"""Timing of one control step against the Pinocchio "floor" measured in the same run.

Run with ``pytest benchmarks --benchmark-enable``; CI runs each once with
``--benchmark-disable`` so that the suite cannot rot.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robust_ts as rts


@pytest.fixture(scope="module")
def paper():
    sc = rts.scenarios.paper_two_link()
    return sc, sc.q0.copy(), np.array([0.1, -0.2])


def test_floor_two_link(benchmark, paper):
    """The Pinocchio calls a task-space step needs, from Python."""
    sc, q, v = paper
    robot = sc.controller.model
    model, data, fid = robot.model, robot.data, robot.ee_frame_id

    def floor():
        pin.computeAllTerms(model, data, q, v)
        pin.updateFramePlacement(model, data, fid)
        pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        return pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED)

    benchmark(floor)


def test_robust_step_two_link(benchmark, paper):
    sc, q, v = paper
    tau = benchmark(sc.controller.compute, 0.5, q, v)
    assert tau.shape == (2,) and np.all(np.isfinite(tau))


def test_sampled_tick_two_link(benchmark, paper):
    """One 1 kHz tick: a control step and an RK4 plant step of 1 ms."""
    sc, q, v = paper

    def tick():
        return rts.simulate(sc.plant, sc.controller, q, v, 1e-3, control_period=1e-3, analyse=False)

    res = benchmark(tick)
    assert len(res) == 2
