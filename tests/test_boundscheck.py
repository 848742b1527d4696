"""The kernels' own tests and their parity with Pinocchio, with numba's bounds checks on (``NUMBA_BOUNDSCHECK=1``).

The kernels index flat blocks by computed offsets (:mod:`robust_ts.kernels.abi`); an offset one too far reads a
neighbour's floats and goes unseen. With bounds checks every index into an array is checked and raises
``IndexError``. numba reads the setting at import, and a cached kernel compiled without it is loaded as it is (the
cache's key does not hold the flag), so each run is a process of its own with an empty ``NUMBA_CACHE_DIR``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: What runs with bounds checks (the one place that says which): the kernels' own tests, the compiled kinematics and
#: bias forces against Pinocchio, and the compiled law's parity with the oracle on the configurations that together
#: run every kernel of the step (each configuration compiles its own entry, with bounds checks seconds apiece, so
#: not all 30 of tests/test_parity.py): the polynomial ρ on a circle, the derived ρ (m = n), fixed bounds and a
#: minimum-jerk reference, ρ given from Python with its own φ, the OSC and computed-torque baselines, the pose task
#: with the general derived ρ, payload bound, posture and figure-eight, pose waypoints, a weighted task metric with a
#: payload, and the damped law at a singular pose.
_PARITY = "tests/test_parity.py::test_parity_with_oracle"
BOUNDSCHECKED = (
    "tests/test_kernels.py",
    "tests/test_kinematics.py",
    "tests/test_rnea.py",
    *(f"{_PARITY}[{name}-call]" for name in (
        "paper_two_link", "tuned_two_link", "two_link_fixed_bounds_minjerk", "two_link_callable_rho_custom_phi",
        "two_link_osc", "panda_pose", "panda_pose_computed_torque", "ur5_pose_waypoints_fixed",
        "panda_position_weighted_metric_payload",
    )),
    "tests/test_parity.py::test_parity_at_a_singular_pose[paper_two_link-call]",
)  # fmt: skip
#: A guard against a hung process, not a measurement.
TIMEOUT = 1800

# an out-of-range index in a function of this snippet, and one in a kernel of the package
_OUT_OF_RANGE = """
import numpy as np
from numba import config, njit
from robust_ts.kernels.linalg import cholesky

print("boundscheck", config.BOUNDSCHECK)

@njit
def element(a, i):
    return a[i]

for name, call in (("own", lambda: element(np.zeros(3), 3)), ("package", lambda: cholesky(np.eye(3), np.eye(2)))):
    try:
        call()
        print(name, "no error")
    except IndexError as exc:
        print(name, "IndexError", exc)
"""


def _run(args: list[str], cache: Path, boundscheck: bool) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_BOUNDSCHECK"}
    env.update(NUMBA_CACHE_DIR=str(cache), **({"NUMBA_BOUNDSCHECK": "1"} if boundscheck else {}))
    return subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=TIMEOUT)


def test_bounds_checks_catch_an_out_of_range_index(tmp_path):
    """So that the run below cannot be a silent no-op: under ``NUMBA_BOUNDSCHECK=1`` an index one past the end, in
    a function compiled here and in the package's :func:`~robust_ts.kernels.linalg.cholesky` (a 3×3 matrix into
    a 2×2 factor), raises ``IndexError``."""
    proc = _run(["-c", _OUT_OF_RANGE], tmp_path / "cache", boundscheck=True)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0] == "boundscheck 1"
    assert lines[1].startswith("own IndexError") and lines[2].startswith("package IndexError"), proc.stdout


@pytest.mark.slow
def test_kernel_and_parity_tests_pass_with_bounds_checks(tmp_path):
    """:data:`BOUNDSCHECKED` in a pytest of its own, bounds checks on, cache empty: it must pass (its output is
    the failure message)."""
    args = ["-m", "pytest", "-q", "-n", "0", "-p", "no:cacheprovider", *BOUNDSCHECKED]
    proc = _run(args, tmp_path / "cache", boundscheck=True)
    summary = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else ""
    run = f"pytest {' '.join(BOUNDSCHECKED)}"
    report = f"{run} with NUMBA_BOUNDSCHECK=1 failed:\n{proc.stdout[-20000:]}\n{proc.stderr}"
    assert proc.returncode == 0, report
    assert " passed" in summary and "failed" not in summary and "error" not in summary, report
