"""Issue 12: every mistake gets a clear error at the door, every failed run says it failed, singular starts
finish, continuous runs are bounded in steps and time, and tests measure behaviour, not the clock."""

from __future__ import annotations

import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import robust_ts as rts
from robust_ts import scenarios
from robust_ts.cli import breakdown_values, main
from robust_ts.errors import (
    InertiaWarning,
    InvalidModel,
    ModelFileNotFound,
    RobustTSWarning,
    RunFailedWarning,
    SimulationStalled,
)

HERE = Path(__file__).parent
ROBOT = """<robot name="one"><link name="base"/>
<link name="arm"><inertial><mass value="{mass}"/><origin xyz="0 0 0.5"/>
<inertia ixx="{ixx}" ixy="{ixy}" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial></link>
<joint name="j1" type="revolute"><parent link="{parent}"/><child link="arm"/><axis xyz="0 1 0"/>
<limit effort="50" velocity="5" lower="-3" upper="3"/></joint>
<link name="tip"/><joint name="tool" type="fixed"><parent link="arm"/><child link="tip"/>
<origin xyz="0 0 1"/></joint></robot>"""


def _urdf(tmp_path: Path, **kw: object) -> Path:
    values = {"mass": 1.0, "ixx": 0.1, "ixy": 0.0, "iyy": 0.1, "izz": 0.1, "parent": "base", **kw}
    path = tmp_path / "one.urdf"
    path.write_text(ROBOT.format(**values))
    return path


# ------------------------------------------------------------------ errors at the door
def test_a_valid_urdf_loads(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error", RobustTSWarning)
        robot = rts.RobotModel.from_urdf(_urdf(tmp_path), ee_frame="tip", load_geometry=False)
    assert robot.nv == 1


def test_missing_urdf_is_one_clear_error(tmp_path):
    with pytest.raises(ModelFileNotFound, match=r"nope\.urdf") as err:
        rts.RobotModel.from_urdf(tmp_path / "nope.urdf")
    assert isinstance(err.value, FileNotFoundError) and isinstance(err.value, rts.RobustTSError)


def test_malformed_urdf_names_the_line(tmp_path, capfd):
    path = tmp_path / "bad.urdf"
    path.write_text('<robot name="x"><link name="a"/>\n<joint name="j" type="revolute">\n')
    with pytest.raises(InvalidModel, match=r"not well-formed XML at line \d+"):
        rts.RobotModel.from_urdf(path)
    assert "urdfdom" not in capfd.readouterr().err.lower()  # refused before Pinocchio saw it


def test_undeclared_link_is_named(tmp_path):
    with pytest.raises(InvalidModel, match=r"joint 'j1' names parent link 'nosuch', which is not declared"):
        rts.RobotModel.from_urdf(_urdf(tmp_path, parent="nosuch"))


@pytest.mark.parametrize(
    ("values", "match"),
    [
        ({"mass": -2.0}, r"link 'arm': mass = -2 kg"),
        ({"ixx": -0.5}, r"link 'arm': inertia tensor is indefinite.*negative by 0\.5"),
        ({"mass": "heavy"}, r"link 'arm': <mass value> must be a number"),
    ],
)
def test_unphysical_inertia_is_an_error_naming_link_property_and_amount(tmp_path, values, match):
    with pytest.raises(InvalidModel, match=match):
        rts.RobotModel.from_urdf(_urdf(tmp_path, **values), ee_frame="tip")


def test_triangle_inequality_is_a_warning_with_the_excess(tmp_path):
    with pytest.warns(InertiaWarning, match=r"link 'arm'.*triangle inequality.*by 0\.8 kg m\^2"):
        rts.RobotModel.from_urdf(_urdf(tmp_path, ixx=0.1, iyy=0.1, izz=1.0), ee_frame="tip", load_geometry=False)


def test_reference_of_the_wrong_dimension_is_refused_at_construction(two_link):
    with pytest.raises(rts.InvalidArgument, match=r"x_d has shape \(3,\).*needs 2 coordinates \(x, z\)"):
        rts.RobustTaskSpaceController(two_link, rts.PositionTask("xz"), rts.Circle(center=(1.2, 0, 0.4), radius=0.3))
    with pytest.raises(rts.InvalidArgument, match=r"SE3|twist"):
        rts.RobustTaskSpaceController(two_link, rts.PoseTask(("x", "z")), rts.Circle(center=(1.2, 0.4), radius=0.3))


def test_non_finite_time_is_refused_by_every_controller():
    sc = scenarios.any_arm("ur5", controller="joint_pd", duration=0.5)
    with pytest.raises(rts.InvalidArgument, match="`t`"):
        sc.controller(float("nan"), sc.q0, sc.v0)
    paper = scenarios.paper_two_link()
    with pytest.raises(rts.InvalidArgument, match="`t`"):
        paper.controller(float("inf"), paper.q0, paper.v0)


@pytest.mark.parametrize("t", ["0.1 s", None, [0.1]])
def test_a_time_that_is_not_a_number_is_named_by_every_controller(t):
    """Not a bare ``ValueError``/``TypeError`` from ``float()``: the robust law, the OSC baseline (both on the engine's
    checked step), the joint PD and a fault wrapper each say ``t`` is not a number, in one line."""
    paper = scenarios.paper_two_link()
    faulty = rts.apply_faults(paper, [rts.simulation.Latency(1)], np.random.default_rng(0), period=1e-3)
    controllers = {
        "robust": paper,
        "osc": scenarios.any_arm("ur5", controller="osc", duration=0.5),
        "joint_pd": scenarios.any_arm("ur5", controller="joint_pd", duration=0.5),
        "faulty": faulty,
    }
    for name, sc in controllers.items():
        with pytest.raises(rts.InvalidArgument, match=r"^`t` must be a finite number of seconds, got ") as info:
            sc.controller(t, sc.q0, sc.v0)
        assert "\n" not in str(info.value), name


# ------------------------------------------------------------------ loud on failure
def test_unreachable_reference_fails_loudly(two_link):
    sc = scenarios.paper_two_link(duration=1.0)
    ctrl = sc.controller.replace(reference=rts.Circle(center=(3.0, 0.4), radius=0.3))
    with pytest.warns(RunFailedWarning, match="leaves the arm's reach"):
        res = rts.simulate(sc.plant, ctrl, sc.q0, sc.v0, 1.0)
    s = rts.summary(res)
    assert s["status"] == "failed"
    assert "left_workspace" in [r["code"] for r in s["reasons"]]
    assert "likely fix" in s["reason"]


def test_a_good_run_is_ok_with_no_warning():
    sc = scenarios.paper_two_link(duration=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RunFailedWarning)
        res = sc.run()
    s = rts.summary(res)
    assert s["status"] == "ok" and s["reasons"] == [] and s["reason"] == ""


def test_saturated_most_of_the_time_fails(two_link):
    sc = scenarios.paper_two_link(duration=0.2)
    with pytest.warns(RunFailedWarning, match=r"joint 1 was at its effort limit 100%"):
        res = rts.simulate(sc.plant, lambda t, q, v: np.array([8000.0, 0.0]), sc.q0, sc.v0, 0.2,
                           control_period=1e-3, saturate=True)  # fmt: skip
    assert rts.summary(res)["status"] == "failed"


def test_divergence_names_joint_time_torque_and_sigma():
    sc = scenarios.paper_two_link(duration=2.0, control_period=0.05)  # far too slow a loop for these gains
    with pytest.raises(rts.SimulationDiverged) as err:
        sc.run()
    text = str(err.value)
    assert re.search(r"at t = [\d.]+ s", text) and re.search(r"joint \d", text)
    assert "N m" in text and "sigma" in text
    assert rts.summary(err.value.result)["status"] == "diverged"


def test_cli_run_exits_nonzero_with_one_line_on_failure(tmp_path, capsys, monkeypatch):
    from robust_ts import cli

    original = cli._run

    def unreachable(scenario, **kw):  # the robust run's reference moved out of reach (a real run, not a mock)
        if scenario.name.endswith("_circle"):
            ctrl = scenario.controller.replace(reference=rts.Circle(center=(5.0, 0.0, 0.5), radius=0.03))
            scenario = scenario.with_controller(ctrl)
        return original(scenario, **kw)

    monkeypatch.setattr(cli, "_run", unreachable)
    code = main(["run", "--robot", "ur5", "--task", "circle", "--duration", "0.3", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 1
    line = [x for x in err.splitlines() if x.startswith("robust-ts: robust run failed")]
    assert len(line) == 1 and "reach" in line[0] and "likely fix" in line[0]


def test_rotation_rows_are_true_mrad_and_the_window_is_named(capsys):
    sc = scenarios.panda_pose(duration=0.3)
    res = sc.run()
    s = rts.summary(res)
    cli_table = __import__("robust_ts.cli", fromlist=["print_table"]).print_table
    cli_table({"robust": s})
    out = capsys.readouterr().out
    L = sc.controller.task.rotation_scale
    rz = float(re.search(r"RMS error rz \[mrad\]\s+([\d.e+-]+)", out).group(1))
    assert rz == pytest.approx(s["rms_error"]["X6"] / L * 1e3, rel=1e-3)
    assert "last 5 s" not in out and "over the whole run" in out


def test_a_law_without_robust_term_says_it_is_uncertified(two_link_case_rho0, two_link_case):
    """The paper's ρ = 0 contrast drifts by metres: still "ok" (nothing it claims failed), but a note says
    that nothing certifies it; the robust run has no such note."""
    s0 = rts.summary(two_link_case_rho0)
    assert s0["status"] == "ok" and max(s0["rms_error"].values()) > 0.1
    note = [n for n in s0["notes"] if n["code"] == "uncertified"]
    assert len(note) == 1 and "rho = 0" in note[0]["message"] and not note[0]["failed"]
    assert "uncertified" not in [n["code"] for n in rts.summary(two_link_case[1])["notes"]]


# ------------------------------------------------------------------ singularity without loss
def test_stretched_start_finishes_analysed_and_reported():
    sc = scenarios.paper_two_link(duration=1.0)
    res = rts.simulate(sc.plant, sc.controller, [0.0, 0.0], [0.0, 0.0], 1.0)  # was LinAlgError in the analysis
    assert res.delta_A is not None and np.all(np.isfinite(res.delta_A)) and np.all(np.isfinite(res.tau))
    s = rts.summary(res)
    assert "singular" in [n["code"] for n in s["notes"]]
    # the damping design bounds the torque: a ten times smaller max_damping lets it grow
    softer = sc.controller.replace(max_damping=2.5e-4)
    res2 = rts.simulate(sc.plant, softer, [0.0, 0.0], [0.0, 0.0], 0.05, analyse=False)
    assert np.abs(res.tau).max() < np.abs(res2.tau).max()


# ------------------------------------------------------------------ bounded time
def test_step_budget_stops_with_the_partial_result():
    sc = scenarios.paper_two_link(duration=1.0)
    with pytest.raises(SimulationStalled, match="max_steps = 30") as err:
        sc.run(max_steps=30)
    assert 0 < len(err.value.result) < 1001


def test_step_size_collapse_is_detected(two_link):
    plant = rts.Plant(two_link)
    with pytest.raises(SimulationStalled, match="stalled"):
        rts.simulate(plant, lambda t, q, v: -1e4 * np.sign(v) + 3e2, [0.3, -0.5], [0.0, 0.0], 1.0)


def test_wall_clock_budget_stops_a_sampled_run_too():
    sc = scenarios.paper_two_link(duration=50.0, control_period=1e-3)
    with pytest.raises(SimulationStalled, match="max_wall_time"):
        sc.run(max_wall_time=0.05, analyse=False)


def test_progress_bar_on_request(capsys):
    pytest.importorskip("tqdm")
    scenarios.paper_two_link(duration=0.5).run(progress=True)
    assert "/0.5 s" in capsys.readouterr().err  # the bar: simulated seconds done / duration


# ------------------------------------------------------------------ CLI at the door
def test_help_imports_no_heavy_module():
    code = (
        "import sys; from robust_ts.cli import build_parser; p = build_parser()\n"
        "for c in ([], ['paper'], ['run'], ['bench'], ['sweep']):\n"
        "    try: p.parse_args([*c, '--help'])\n"
        "    except SystemExit: pass\n"
        "print(sorted(m for m in ('pinocchio', 'numba', 'numpy', 'scipy') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "[]"


def test_every_command_has_a_description():
    from robust_ts.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    for name, parser in sub.choices.items():
        assert parser.description and len(parser.description) > 40, name


def test_zero_duration_is_refused_before_any_folder(tmp_path, capsys):
    out = tmp_path / "paper"
    with pytest.raises(SystemExit) as exc:
        main(["paper", "--duration", "0", "--out", str(out)])
    assert exc.value.code == 2 and not out.exists()
    assert "--duration" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args",
    [
        ["run", "--robot", "panda", "--frame", "nosuch"],
        ["run", "--robot", "ur5", "--task", "circle", "--frame", "nosuch"],
        ["run", "--urdf", "missing.urdf", "--frame", "tool"],
    ],
)
def test_cli_bad_input_is_one_line(tmp_path, capsys, args):
    assert main([*args, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("robust-ts: error:")
    assert "nosuch" in err[0] or "missing.urdf" in err[0]
    assert not (tmp_path / "o").exists()


def test_output_folders_do_not_collide():
    from robust_ts.cli import build_parser, run_name

    parse = build_parser().parse_args
    names = {
        run_name(parse(["run", "--urdf", "/some/where/panda.urdf", "--frame", "panda_hand_tcp"])),
        run_name(parse(["run", "--robot", "panda"])),
        run_name(parse(["run", "--robot", "panda", "--task", "circle"])),
    }
    assert names == {"run_urdf_panda", "run_panda_pose", "run_panda_circle"}


def test_breakdown_shows_no_negative_time():
    parts = [
        {"part": "a", "us": 2.0, "within_noise": False},
        {"part": "python", "us": -3.86, "within_noise": False},
        {"part": "b", "us": 5.0, "within_noise": False},
        {"part": "total", "us": 3.14, "within_noise": False},
    ]
    shown = breakdown_values(parts)
    assert not any(re.match(r"\s*-", x) for x in shown) and "measured -3.86" in shown[1]
    assert shown[-1].strip() == "3.14"


# ------------------------------------------------------------------ tests measure behaviour
def test_no_wall_clock_asserts_in_tests():
    pattern = re.compile(r"assert\s+[^#\n]*\b(took|wall\w*|elapsed)\b\s*(<|<=)")
    offenders = [
        f"{p.name}:{i}" for p in HERE.glob("*.py") for i, line in enumerate(p.read_text().splitlines(), 1)
        if pattern.search(line) and p.name != Path(__file__).name
    ]  # fmt: skip
    assert offenders == []


def test_a_posture_for_a_square_task_is_refused_not_ignored(ur5):
    """A 6-D pose task on the 6-DoF UR5 has no null space: a posture given for it would do nothing."""
    reference = rts.PoseWaypoints([ur5.frame_pose(ur5.neutral)] * 2, 1.0)
    posture = rts.Posture(ur5.neutral)
    for build in (
        lambda: rts.RobustTaskSpaceController(ur5, rts.PoseTask(), reference, posture=posture),
        lambda: rts.OperationalSpaceController(ur5, rts.PoseTask(), reference, Kp=100.0, posture=posture),
    ):
        with pytest.raises(rts.InvalidArgument, match="no null space"):
            build()
    assert rts.RobustTaskSpaceController(ur5, rts.PoseTask(), reference).posture is None
