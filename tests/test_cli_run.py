"""`robust-ts run`: robust vs baselines on an example_robot_data arm or a URDF, figures and summary.json."""

from __future__ import annotations

import json

import pytest

from robust_ts.cli import main


@pytest.mark.slow
def test_run_robot_writes_summary_and_figures(tmp_path, capsys):
    out = tmp_path / "ur5"
    code = main(["run", "--robot", "ur5", "--task", "circle", "--duration", "1.2", "--out", str(out)])
    assert code == 0
    report = json.loads((out / "summary.json").read_text())
    assert set(report["errors_after_1s"]) == {"robust", "computed_torque", "osc", "joint_pd"}
    assert report["robust"]["status"] == "ok"
    assert report["errors_after_1s"]["robust"]["rms_position"] < report["errors_after_1s"]["osc"]["rms_position"]
    assert (out / "error_robust_vs_baselines.png").is_file() and (out / "result_osc.npz").is_file()
    assert "RMS |e_p| after 1 s" in capsys.readouterr().out


@pytest.mark.slow
def test_run_urdf(tmp_path):
    from example_robot_data.robots_loader import ROBOTS

    urdf = ROBOTS["ur5"]().df_path
    out = tmp_path / "urdf"
    page = tmp_path / "ur5.html"
    args = ["run", "--urdf", urdf, "--frame", "tool0", "--duration", "1.0", "--out", str(out), "--html", str(page)]
    assert main(args) == 0
    assert json.loads((out / "summary.json").read_text())["scenario"].startswith("ur5")
    html = page.read_text()
    assert "<html" in html.lower() and "animation" in html.lower() and len(html) > 100_000  # meshcat inlined


def test_run_urdf_needs_a_frame(tmp_path, capsys):
    assert main(["run", "--urdf", str(tmp_path / "x.urdf"), "--out", str(tmp_path)]) == 2
    assert "--frame" in capsys.readouterr().err
