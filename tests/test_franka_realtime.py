"""The Franka loop's real-time scheduling (robust_ts.robots.franka.realtime), no robot or sim needed."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from robust_ts.robots.franka.realtime import realtime, set_realtime

pytestmark = pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="no sched_setscheduler here")


def _scheduling() -> tuple[int, int, int]:
    return os.sched_getscheduler(0), os.sched_getparam(0).sched_priority, os.getpriority(os.PRIO_PROCESS, 0)


def test_realtime_says_what_it_got_and_restores_the_thread():
    before = _scheduling()
    with realtime(20) as got:
        now = _scheduling()
        if got.startswith("SCHED_FIFO"):
            assert got == "SCHED_FIFO 20" and now[:2] == (os.SCHED_FIFO, 20)
        else:  # refused: a negative nice, or nothing, said so
            assert "SCHED_FIFO refused" in got
    assert _scheduling() == before
    with realtime(None) as got:  # sets nothing, still restores what the block changed
        assert got.startswith("none")
        try:
            os.setpriority(os.PRIO_PROCESS, 0, before[2] + 1)
        except OSError:
            pass
    assert _scheduling() == before


@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("setpriv") is None, reason="needs root and setpriv")
def test_refused_it_falls_back_and_logs_it():
    code = (
        "import logging; logging.basicConfig()\n"
        "from robust_ts.robots.franka.realtime import realtime\n"
        "with realtime(80) as got: print(got)\n"
    )
    src = str(Path(__file__).resolve().parents[1] / "src")
    env = dict(os.environ, PYTHONPATH=src + os.pathsep + os.environ.get("PYTHONPATH", ""))
    cmd = ["setpriv", "--bounding-set=-sys_nice", "--inh-caps=-sys_nice", sys.executable, "-c", code]
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120, check=False)
    if done.returncode != 0 and "setpriv" in done.stderr:
        pytest.skip(f"setpriv cannot drop CAP_SYS_NICE here: {done.stderr.strip()[:200]}")
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().startswith("none (SCHED_FIFO refused"), done.stdout
    assert "WARNING:robust_ts.robots.franka:real-time scheduling of the loop: none" in done.stderr
    assert set_realtime(None) == "none (not asked for)"
