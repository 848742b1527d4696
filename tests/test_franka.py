"""The Franka loop end to end: the real pylibfranka client against franka-sim on 127.0.0.1:1337.

Every test that needs the simulated robot is in this one file: libfranka always dials port 1337, so only one sim
can run per machine, and ``--dist loadfile`` keeps a file's tests on one worker. franka-sim runs from its own
venv (``robust-ts franka-sim install``; ``.ci/install-franka-sim.sh`` makes it in CI; the fixture makes it when
missing). Wall-clock timing is reported (``-s`` prints it; the JSON lines go to the test's properties), never
asserted here: ``benchmarks/test_franka_timing.py`` asserts statistics with margins.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _platform_skip() -> str | None:
    """Why pylibfranka's wheel cannot run here (None: it can)."""
    if sys.platform != "linux" or platform.machine() != "x86_64":
        return f"pylibfranka ships manylinux x86_64 wheels only; this is {sys.platform}/{platform.machine()}"
    libc, version = platform.libc_ver()
    if libc == "glibc" and tuple(int(x) for x in version.split(".")[:2]) < (2, 34):
        return f"pylibfranka's wheel needs glibc >= 2.34; this machine has {version}"
    return None


#: The sim tests drive a 1 kHz loop against franka-sim, one simulated robot per machine (``FrankaSim`` takes a lock
#: on its port, so that ``benchmarks/test_franka_timing.py`` on the other worker waits its turn), inside the README's
#: test command; ``.ci/run`` makes the sim's venv first (``bash .ci/install-franka-sim.sh``), and the fixture makes
#: it when missing. Loaded (the suite's other worker beside them), they hold: the sim and the loop run under
#: SCHED_FIFO where permitted (robust_ts.robots.franka.realtime). ``ROBUST_TS_FRANKA_SIM=0`` skips them (a machine
#: that cannot install franka-sim's venv, e.g. offline).
_OPT_OUT = "ROBUST_TS_FRANKA_SIM"
_WHY = _platform_skip()
if _WHY is None and os.environ.get(_OPT_OUT) == "0":
    _WHY = f"{_OPT_OUT}=0: the franka-sim tests are skipped on request"
if _WHY is not None:
    pytest.skip(_WHY, allow_module_level=True)

import pylibfranka as pf  # noqa: E402  (the platform runs the wheel: it must be installed, `.[dev]` has it)

from robust_ts.robots.franka import Obstacle  # noqa: E402
from robust_ts.robots.franka.command import START, connect, run_case  # noqa: E402
from robust_ts.robots.franka.loop import LoopSettings, MoveFailed, RobotLoopAborted, move_to  # noqa: E402
from robust_ts.robots.franka.sim import FrankaSim, install, port_in_use  # noqa: E402

pytestmark = pytest.mark.slow

#: The deadline budget the runs here get: the robot's own (20 lost cycles, a reflex) less one. These tests assert
#: what the law and the loop do, not this machine's scheduling: a loaded 2-core machine stalls 10–18 ms now and
#: then at ordinary priority (about 10 ms at most under SCHED_FIFO, measured with two CPU burners), which the
#: default budget (15) would rightly answer with the fallback.
LOADED = {"max_gap_cycles": 19, "max_missed_per_s": 900}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    status = Path(f"/proc/{pid}/status")
    return not (status.is_file() and "State:\tZ" in status.read_text())


def _children() -> set[int]:
    """PIDs whose parent is this process."""
    me, out = os.getpid(), set()
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == me:
                out.add(int(d.name))
    return out


def _report(record_property, name: str, summary: dict) -> None:
    keep = {
        k: summary.get(k)
        for k in (
            "status",
            "rms_position_error_mm",
            "rms_orientation_error_mrad",
            "period_ms",
            "compute_ms",
            "missed_cycles",
            "reflexes",
            "fallback",
            "clipped_cycles",
            "realtime",
            "move_to",
        )
    }
    line = json.dumps({"run": name, **keep}, default=str)
    record_property(name, line)
    print(line)


class _Sim:
    """The one simulated robot of this file, restarted when a test needs another world (an obstacle)."""

    def __init__(self) -> None:
        self.sim: FrankaSim | None = None
        self.obstacles: tuple[Obstacle, ...] = ()
        self.robot = None

    def use(self, obstacles: tuple[Obstacle, ...] = ()):
        if self.sim is None or not self.sim.running or obstacles != self.obstacles:
            self.stop()
            self.sim = FrankaSim(obstacles=obstacles).start()
            self.obstacles = obstacles
            self.robot = connect("127.0.0.1")
        return self.robot

    def recover(self) -> str:
        """After a test: the robot back in Idle (``automatic_error_recovery()`` from a reflex), else a fresh sim
        for the next test, so that one test's failure is that test's alone. Returns what it did."""
        if self.sim is None or self.robot is None:
            return "no sim"
        if not self.sim.running:
            self.stop()
            return "the sim had exited: restarted for the next test"
        try:
            mode = self.robot.read_once().robot_mode
            if mode == pf.RobotMode.Idle:
                return "idle"
            self.robot.automatic_error_recovery()
            after = self.robot.read_once().robot_mode
            if after == pf.RobotMode.Idle:
                return f"{mode.name} -> Idle (automatic_error_recovery)"
            what = f"{mode.name} -> {after.name} after automatic_error_recovery"
        except Exception as exc:
            what = f"{type(exc).__name__}: {exc}"
        self.stop()
        return f"{what}: the sim is restarted for the next test"

    def stop(self) -> None:
        self.robot = None
        if self.sim is not None:
            self.sim.stop()
            self.sim = None


@pytest.fixture(scope="module")
def _sim_holder():
    install()  # a no-op once `robust-ts franka-sim install` (or .ci/install-franka-sim.sh) has run
    holder = _Sim()
    yield holder
    holder.stop()


@pytest.fixture
def sim(_sim_holder):
    """The file's simulated robot, recovered to Idle (or restarted) after each test: no failure cascades."""
    yield _sim_holder
    what = _sim_holder.recover()
    if what not in ("idle", "no sim"):
        print(f"[recovered after the test: {what}]")


def test_venv_and_server_start_and_stop_leave_no_process(sim):
    sim.stop()
    before = _children()
    install()  # every step of the install is a child that has ended
    assert _children() <= before
    with FrankaSim() as one:
        pid = one.pid
        assert pid is not None and _alive(pid) and port_in_use()
        robot = connect("127.0.0.1")
        assert robot.read_once().robot_mode == pf.RobotMode.Idle
        del robot
    deadline = time.monotonic() + 5
    while _alive(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(pid), f"franka-sim (pid {pid}) outlived its stop"
    with pytest.raises(ProcessLookupError):
        os.killpg(pid, 0)  # nothing left in its process group either
    assert _children() <= before


def test_certified_figure_eight_for_10_s(sim, tmp_path, record_property):
    robot = sim.use()
    run, case = run_case(robot, duration=10.0, controller="robust", out=tmp_path, settings=LoopSettings(**LOADED))
    s = run.summary()
    _report(record_property, "robust_10s", s)
    assert case.certified, case.design.report()
    assert s["status"] == "ok", s["fallback"]
    assert s["reflexes"] == [] and s["fallback"] is None
    assert s["rms_position_error_mm"] < 2.0
    assert s["certificate_checked"] and s["min_certificate_margin"] > 0
    assert s["max_error_over_bound"] < 1.0
    assert run.result.t[-1] > 10.0 and run.result.V is not None  # the Result of simulate, analysed
    assert run.phase[-1] == 4 and np.all(np.abs(run.command[-1]) < 1e-9)  # ended by the ramp, at zero torque
    rate = np.abs(np.diff(run.command, axis=0)).max()
    assert rate <= 0.9 * 1000.0 * 1e-3 + 1e-9  # our own commands never ask for a discontinuity
    run.save(tmp_path)
    saved = json.loads((tmp_path / "summary.json").read_text())
    for key in (
        "status",
        "rms_position_error_mm",
        "rms_orientation_error_mrad",
        "period_ms",
        "missed_cycles",
        "reflexes",
        "fallback",
        "libfranka_version",
    ):
        assert key in saved
    assert set(saved["period_ms"]) == {"median", "p99", "max"} and saved["libfranka_version"] == "0.21.3"


def test_robust_tracks_better_than_computed_torque_and_osc(sim, record_property):
    robot = sim.use()
    rms = {}
    for kind in ("robust", "computed_torque", "osc"):
        run, _ = run_case(robot, duration=6.0, controller=kind, settings=LoopSettings(**LOADED))
        s = run.summary()
        _report(record_property, f"{kind}_6s", s)
        assert s["reflexes"] == [] and s["status"] == "ok", (kind, s["fallback"])
        rms[kind] = (s["rms_position_error_mm"], s["rms_orientation_error_mrad"])
    record_property("rms_mm_mrad", json.dumps(rms))
    print("RMS after 1 s [mm, mrad]:", rms)
    assert rms["robust"][0] < rms["computed_torque"][0] and rms["robust"][0] < rms["osc"][0]
    assert rms["robust"][1] < rms["computed_torque"][1] and rms["robust"][1] < rms["osc"][1]


def test_a_5_ms_stall_is_survived_and_recorded(sim, record_property):
    robot = sim.use()
    run, _ = run_case(robot, duration=3.0, settings=LoopSettings(stall=(1.5, 0.005), **LOADED))
    s = run.summary()
    _report(record_property, "stall_5ms", s)
    assert s["status"] == "ok" and s["reflexes"] == [] and s["fallback"] is None
    assert s["period_ms"]["max"] >= 5.0  # the stall is in the record
    assert s["rms_position_error_mm"] < 2.0


def test_a_fatal_stall_ends_with_a_clear_error_and_keeps_the_log(sim, tmp_path, record_property):
    robot = sim.use()
    with pytest.raises(RobotLoopAborted, match="communication_constraints_violation") as caught:
        run_case(robot, duration=3.0, settings=LoopSettings(stall=(1.0, 0.2), **LOADED), out=tmp_path)
    run = caught.value.run
    s = run.summary()
    _report(record_property, "stall_200ms", s)
    assert s["status"] == "aborted" and s["reflexes"] == ["communication_constraints_violation"]
    assert run.recovered is True  # automatic_error_recovery() brought it back to Idle
    assert run.result.t[-1] >= 1.0  # every sample up to the stall is kept ...
    saved = json.loads((tmp_path / "summary.json").read_text())  # ... and on disk
    assert saved["status"] == "aborted" and (tmp_path / "result.npz").is_file()
    assert robot.read_once().robot_mode == pf.RobotMode.Idle


def test_a_reflex_in_the_move_to_the_start_is_recovered_and_retried(sim, record_property):
    # the move to the start is not the certified motion: a reflex in it (here a 200 ms stall of ours, a
    # communication_constraints_violation) is recovered and the move made again, a bounded number of times
    robot = sim.use()
    away = START + np.array([0.25, 0.15, 0.0, 0.2, 0.0, -0.2, 0.0])
    move_to(robot, away)
    moved = move_to(robot, START, stall=(0.3, 0.2))
    record_property("move_retry", json.dumps(moved.as_dict()))
    assert moved.attempts == 2 and moved.reflexes == ("communication_constraints_violation",), moved
    state = robot.read_once()
    assert state.robot_mode == pf.RobotMode.Idle
    assert np.max(np.abs(np.asarray(state.q) - START)) < 0.01  # it arrived
    move_to(robot, away)
    with pytest.raises(MoveFailed, match="communication_constraints_violation") as caught:
        move_to(robot, START, retries=0, stall=(0.3, 0.2))  # no retry left: the reflex is the answer
    assert caught.value.reflexes == ("communication_constraints_violation",)
    assert robot.read_once().robot_mode == pf.RobotMode.Idle  # ... and the robot is recovered


def test_an_unmodelled_contact_engages_the_fallback_smoothly(sim, tmp_path, record_property):
    # a soft box 4 cm along x from the figure-eight's centre (where the tool passes at about t = 0.8 s)
    from robust_ts.robots.franka import fr3_model

    p0 = fr3_model().frame_pose(START).translation
    box = Obstacle(center=(float(p0[0]) + 0.04 + 0.03 + 0.1, float(p0[1]), float(p0[2])), half_size=(0.1, 0.2, 0.2))
    robot = sim.use(obstacles=(box,))
    run, _ = run_case(robot, duration=4.0, out=tmp_path, settings=LoopSettings(**LOADED))
    s = run.summary()
    _report(record_property, "contact", s)
    assert s["status"] == "fallback" and s["reflexes"] == [], s
    assert s["fallback"]["reason"].startswith("certificate"), s["fallback"]
    assert 0.3 < s["fallback"]["t"] < 2.0
    rate = np.abs(np.diff(run.command, axis=0)).max()
    assert rate <= 0.9 * 1000.0 * 1e-3 + 1e-9  # the switch is rate limited: no discontinuity
    assert np.max(np.abs(run.result.v[-1])) < 0.05  # it came to rest
    assert run.phase[-1] == 4  # held, then ramped out
    sim.stop()


def test_the_example_runs_the_sim_case(sim, tmp_path):
    sim.stop()  # the example starts its own simulated robot
    env = dict(os.environ, ROBUST_TS_EXAMPLE_QUICK="1", MPLBACKEND="Agg")
    src = str(ROOT / "src")
    env["PYTHONPATH"] = src + os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else src
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / "franka_sim.py"), str(tmp_path)], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=900)  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "status ok" in proc.stdout and (tmp_path / "summary.json").is_file(), proc.stdout


def test_the_command_line_runs_against_the_sim(sim, tmp_path):
    sim.stop()
    env = dict(os.environ, MPLBACKEND="Agg")
    src = str(ROOT / "src")
    env["PYTHONPATH"] = src + os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else src
    proc = subprocess.run([sys.executable, "-m", "robust_ts.cli", "franka", "--sim", "--duration", "3", "--out",
                           str(tmp_path)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["status"] == "ok" and s["fallback"] is None and s["reflexes"] == []
    assert (tmp_path / "task_errors.png").is_file() and "period p99 [ms]" in proc.stdout
    assert not port_in_use()  # the command stopped its sim
