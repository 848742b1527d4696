"""Wall-clock timing of the Franka loop against franka-sim, asserted as statistics with margins that hold under load.

The machine this runs on is shared (2 cores, other builds compiling): the period's tail is set by the scheduler,
not by the loop. What is asserted is robust to that load:

- the library's own share of a cycle (read's return to write, median) is well under the 1 ms period;
- the period's *median* (half the cycles or more are on time even at a load average of 8: measured 1.0–1.3 ms);
- at least half of the robot's cycles got a fresh command (measured: 65–99 % on this machine);
- when the sim and the loop both got ``SCHED_FIFO`` (``robust_ts.robots.franka.realtime``), the period's p99
  < 3 ms, the issue's figure for an idle machine: measured 1.07–1.28 ms in 40 runs at a load average of 5–7 with
  one or two CPU burners beside them (at ordinary priority under the same load it was 6.0–8.3 ms, so without
  real-time scheduling it is reported, not asserted). The max is never asserted (rare 5–11 ms gaps remain).

It waits for the simulated robot's lock (``tests/test_franka.py`` holds it while it runs: one sim per machine).
"""

from __future__ import annotations

import json
import os
import platform
import sys

import pytest

if sys.platform != "linux" or platform.machine() != "x86_64":
    pytest.skip(f"pylibfranka ships manylinux x86_64 wheels only; this is {sys.platform}/{platform.machine()}",
                allow_module_level=True)  # fmt: skip
if os.environ.get("ROBUST_TS_FRANKA_SIM") == "0":  # as tests/test_franka.py
    pytest.skip("ROBUST_TS_FRANKA_SIM=0: the franka-sim timing is skipped on request", allow_module_level=True)


@pytest.mark.slow
def test_loop_timing_against_the_sim(record_property):

    from robust_ts.robots.franka.command import connect, run_case
    from robust_ts.robots.franka.loop import LoopSettings
    from robust_ts.robots.franka.sim import FrankaSim, install

    install()
    with FrankaSim() as sim:
        robot = connect("127.0.0.1")
        run, _ = run_case(robot, duration=5.0, settings=LoopSettings(max_gap_cycles=19, max_missed_per_s=900))
        sim_got = sim.realtime_got
    stats = run.timing.stats()
    stats["realtime"] = {"sim": sim_got, "loop": run.meta["realtime"]}
    record_property("franka_timing", json.dumps(stats))
    print(json.dumps(stats))
    cycles, missed = stats["cycles"], stats["missed_cycles"]
    assert stats["compute_ms"]["median"] < 0.5, stats
    assert stats["period_ms"]["median"] < 1.5, stats
    assert missed < cycles, stats  # a fresh command for at least half of the robot's cycles
    if sim_got.startswith("SCHED_FIFO") and run.meta["realtime"].startswith("SCHED_FIFO"):
        assert stats["period_ms"]["p99"] < 3.0, stats
