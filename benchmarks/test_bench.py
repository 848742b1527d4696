"""pytest-benchmark suite: the control step, the plant step, a 1 kHz tick and a 10 s run.

Each arm's floor (the Pinocchio calls a task-space step needs) is timed in the
same run; compare ratios, not absolute times. ``robust-ts bench`` prints the
same cases as a table. CI runs this once with ``--benchmark-disable``.
"""

from __future__ import annotations

import numpy as np
import pytest

from robust_ts import bench

ARMS = ("two_link", "ur5", "panda")
CASES = ("floor", "robust step", "robust step, rho = 0", "plant RK4 step (1 ms)", "1 kHz tick (control + RK4)")


@pytest.fixture(scope="module", params=ARMS)
def arm_cases(request):
    arm = bench.make_arm(request.param)
    return arm, bench.cases(arm)


@pytest.mark.parametrize("case", CASES)
def test_case(benchmark, arm_cases, case):
    arm, cases = arm_cases
    benchmark.group = arm.name
    benchmark.name = case
    out = benchmark(cases[case])
    if case.startswith("robust step"):
        assert out.shape == (arm.robot.nv,) and np.all(np.isfinite(out))


@pytest.mark.parametrize("name", ["panda"])
def test_10s_run_at_1khz(benchmark, name):
    arm = bench.make_arm(name)
    benchmark.group = name
    wall = benchmark.pedantic(bench.run_10s, args=(arm,), rounds=1, iterations=1)
    assert wall > 0
