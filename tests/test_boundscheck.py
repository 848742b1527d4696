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
#: The test files run with bounds checks (the one place that says which): the kernels' own tests, the compiled law's
#: parity with the oracle over every configuration it covers, and the compiled kinematics and bias forces against
#: Pinocchio (every kernel of the step runs in them). tests/test_engine.py is not in (minutes more).
BOUNDSCHECKED = (
    "tests/test_kernels.py",
    "tests/test_parity.py",
    "tests/test_kinematics.py",
    "tests/test_rnea.py",
)
#: Of those, not the oracle's own tests (``test_oracle_*`` of tests/test_parity.py check the Python oracle, by
#: finite differences and hypothesis, and run no kernel that the parity tests do not).
DESELECT = "not test_oracle_"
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
    args = ["-m", "pytest", "-q", "-n", "0", "-p", "no:cacheprovider", "-k", DESELECT, *BOUNDSCHECKED]
    proc = _run(args, tmp_path / "cache", boundscheck=True)
    summary = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else ""
    run = f"pytest -k {DESELECT!r} {' '.join(BOUNDSCHECKED)}"
    report = f"{run} with NUMBA_BOUNDSCHECK=1 failed:\n{proc.stdout[-20000:]}\n{proc.stderr}"
    assert proc.returncode == 0, report
    assert " passed" in summary and "failed" not in summary and "error" not in summary, report
