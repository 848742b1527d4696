"""Monte-Carlo sweeps: reproducible across executors, robust to lost workers, resumable."""

from __future__ import annotations

import json
import os
import signal
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import robust_ts as rts
from robust_ts.analysis.sweep import SweepJob, read_sweep, run_sample
from robust_ts.cli import main
from robust_ts.control.engine import PythonPathWarning

# Short runs: the sweep machinery, not the controller, is under test here.
FAST = {"duration": 0.3, "progress": False}


def same_table(a: pd.DataFrame, b: pd.DataFrame) -> None:
    """Identical rows, except the wall time."""
    pd.testing.assert_frame_equal(a.drop(columns="wall_time"), b.drop(columns="wall_time"), check_exact=True)


@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    )
    with distributed.Client(cluster) as c:
        yield c
    cluster.close()


@pytest.fixture(scope="module")
def serial6() -> pd.DataFrame:
    return rts.sweep("paper", n=6, seed=3, executor="serial", **FAST)


def test_rows_hold_parameters_and_metrics(serial6):
    df = serial6
    assert list(df["sample"]) == list(range(6))
    for col in ("mass_scale_0", "mass_scale_1", "viscous_0", "coulomb_1", "disturbance_0", "rms_error", "max_error",
                "final_error", "max_torque", "saturation_share", "max_delta_A_over_rho", "rho_violations",
                "eigen_violations", "lyapunov_violations", "diverged", "wall_time"):  # fmt: skip
        assert col in df.columns, col
    assert not df["diverged"].any()
    assert df["mass_scale_0"].between(0.5, 1.5).all() and df["mass_scale_0"].std() > 0.05
    assert (df["rms_error"] <= df["max_error"]).all()
    assert (df["max_delta_A_over_rho"] > 0).all()
    # Sample k is the same plant as check_coverage's sample k (same generator).
    rows = rts.check_coverage(
        partial(rts.scenarios.paper_two_link, rho="derived", duration=0.3), rts.scenarios.paper_uncertainty(), 2, seed=3
    )
    assert [r["mass_scale_1"] for r in rows] == list(df["mass_scale_1"][:2])
    assert [r["rms_error"] for r in rows] == list(df["rms_error"][:2])


def test_same_seed_same_rows_on_a_process_pool_and_on_dask(serial6, client):
    pool = rts.sweep("paper", n=6, seed=3, executor=2, chunk_size=2, **FAST)
    dask = rts.sweep("paper", n=6, seed=3, executor=client, chunk_size=1, **FAST)
    same_table(pool, serial6)
    same_table(dask, serial6)
    other = rts.sweep("paper", n=2, seed=4, executor="serial", **FAST)
    assert not np.allclose(other["mass_scale_0"], serial6["mass_scale_0"][:2])


def test_a_killed_dask_worker_loses_no_sample_and_duplicates_none(client, tmp_path):
    killed: list[int] = []

    def kill_a_busy_worker(_chunk: pd.DataFrame) -> None:
        if killed:
            return
        busy = [w for w, keys in client.processing().items() if keys] or list(client.scheduler_info()["workers"])
        pids = client.run(os.getpid, workers=busy[:1])
        pid = next(iter(pids.values()))
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)

    n = 12
    df = rts.sweep("paper", n=n, seed=5, executor=client, chunk_size=1, out=tmp_path / "s", on_chunk=kill_a_busy_worker,
                   **FAST)  # fmt: skip
    assert killed
    assert list(df["sample"]) == list(range(n))
    parts = [pd.read_parquet(p) for p in sorted((tmp_path / "s").glob("part-*.parquet"))]
    on_disk = pd.concat(parts)["sample"]
    assert sorted(on_disk) == list(range(n))  # every sample exactly once on disk too
    reference = rts.sweep("paper", n=n, seed=5, executor="serial", **FAST)
    same_table(df, reference)


def test_an_interrupted_sweep_resumes_where_it_stopped(tmp_path):
    out = tmp_path / "sweep.parquet"
    seen: list[list[int]] = []

    def stop_after_two_chunks(chunk: pd.DataFrame) -> None:
        seen.append(list(chunk["sample"]))
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        rts.sweep("paper", n=6, seed=1, executor="serial", chunk_size=2, out=out, on_chunk=stop_after_two_chunks,
                  **FAST)  # fmt: skip
    assert sorted(read_sweep(out)["sample"]) == [0, 1, 2, 3]
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary files left
    resumed: list[list[int]] = []
    df = rts.sweep("paper", n=6, seed=1, executor="serial", chunk_size=2, out=out,
                   on_chunk=lambda c: resumed.append(list(c["sample"])), **FAST)  # fmt: skip
    assert resumed == [[4, 5]]  # only the missing samples ran
    uninterrupted = rts.sweep("paper", n=6, seed=1, executor="serial", chunk_size=3, **FAST)
    same_table(df, uninterrupted)
    same_table(pd.read_parquet(out).sort_values("sample").reset_index(drop=True), uninterrupted)  # a Parquet dataset
    # Nothing left to do: nothing runs; a different seed in the same directory is refused.
    again: list = []
    same_table(rts.sweep("paper", n=6, seed=1, executor="serial", out=out, on_chunk=again.append, **FAST), df)
    assert again == []
    with pytest.raises(rts.InvalidArgument, match="seed"):
        rts.sweep("paper", n=6, seed=2, executor="serial", out=out, **FAST)


def test_faults_show_in_the_table():
    # The tuned 1 kHz case started on the path, so that the error is the faults' doing.
    kw = {"n": 3, "seed": 0, "executor": "serial", "duration": 1.0, "progress": False, "start_offset": (0.0, 0.0)}
    clean = rts.sweep("tuned", **kw)
    late = rts.sweep("tuned", faults=[rts.simulation.Latency(3)], **kw)
    noisy = rts.sweep("tuned", faults=[rts.simulation.EncoderNoise(5e-3)], **kw)
    clipped = rts.sweep("tuned", faults=[rts.simulation.TorqueSaturation(60.0)], **kw)
    params = [c for c in clean.columns if c.startswith(("mass_scale", "viscous", "coulomb", "disturbance"))]
    for df in (late, noisy, clipped):
        pd.testing.assert_frame_equal(df[params], clean[params])  # the same plants
    assert (late["rms_error"] > 1.1 * clean["rms_error"]).all()
    assert (noisy["rms_error"] > 1.2 * clean["rms_error"]).all()
    assert clean["faults"].eq("").all() and late["faults"].eq("latency=3").all()
    assert clean["saturation_share"].isna().all()
    assert (clipped["saturation_share"] > 0).all() and (clipped["max_torque"] <= 60.0).all()
    assert (late["max_delta_A_over_rho"] > clean["max_delta_A_over_rho"]).all()


def test_a_diverged_sample_is_a_row():
    job = SweepJob(_diverging_factory, rts.scenarios.paper_uncertainty())
    row = run_sample(job, 0)
    assert row["diverged"] and "diverged" in row["message"]
    assert 0.0 <= row["t_end"] < 0.5
    assert np.isfinite(row["max_error"])


def _diverging_factory(plant=None):
    """The tuned case with gains far too high for its 1 kHz loop: the sampled loop is unstable."""
    sc = rts.scenarios.tuned_two_link(duration=0.5, plant=plant)
    return sc.with_controller(sc.controller.replace(K=1e8, alpha=1e4))


def test_sweep_checks_its_arguments(tmp_path):
    with pytest.raises(rts.InvalidArgument, match="`scenario`: unknown name"):
        rts.sweep("nope", n=1)
    with pytest.raises(rts.InvalidArgument, match="`n`"):
        rts.sweep("paper", n=0)
    with pytest.raises(rts.InvalidArgument, match="`seed`"):
        rts.sweep("paper", n=1, seed=-1)
    with pytest.raises(rts.InvalidArgument, match="`executor`"):
        rts.sweep("paper", n=1, executor="threads")
    with pytest.raises(rts.InvalidArgument, match="`faults`"):
        rts.sweep("paper", n=1, faults=["latency"])
    with pytest.raises(rts.InvalidArgument, match="Latency need a control period"):
        rts.sweep("paper", n=1, executor="serial", faults=[rts.simulation.Latency(1)], **FAST)
    sc = rts.scenarios.paper_two_link(rho="derived", duration=0.3)
    with pytest.warns(PythonPathWarning):  # a lambda does not pickle (DerivedRho does)
        unpicklable = rts.scenarios.paper_two_link(rho=lambda Z, t: 50.0, duration=0.3)
    with pytest.raises(rts.InvalidArgument, match="pass its factory"):
        rts.sweep(unpicklable, n=1, **FAST)
    df = rts.sweep(sc, n=1, seed=3, executor="serial", **FAST)  # a Scenario instance works in-process
    assert df["mass_scale_0"].iloc[0] == rts.sweep("paper", n=1, seed=3, executor="serial", **FAST)["mass_scale_0"][0]
    (tmp_path / "file").write_text("x")
    with pytest.raises(rts.InvalidArgument, match="`out` must be a directory"):
        rts.sweep("paper", n=1, out=tmp_path / "file", **FAST)


def test_cli_sweep(tmp_path, capsys):
    out = tmp_path / "sweep.parquet"
    code = main(["sweep", "--scenario", "tuned", "--n", "2", "--seed", "4", "--out", str(out), "--workers", "1",
                 "--duration", "0.3", "--faults", "latency=2,saturation=300", "--no-progress"])  # fmt: skip
    assert code == 0
    text = capsys.readouterr().out
    assert "2 samples" in text and "diverged: 0" in text
    df = pd.read_parquet(out)
    assert sorted(df["sample"]) == [0, 1] and df["faults"].eq("latency=2,saturation=300").all()
    assert Path(out, "_sweep.json").exists()


def test_cli_sweep_on_mujoco(tmp_path, capsys):
    pytest.importorskip("mujoco")
    out = tmp_path / "sweep.parquet"
    code = main(["sweep", "--scenario", "tuned", "--n", "1", "--out", str(out), "--workers", "1", "--duration", "0.2",
                 "--plant", "mujoco", "--no-progress"])  # fmt: skip
    assert code == 0
    assert "1 samples of 'tuned' on mujoco" in capsys.readouterr().out
    assert json.loads(Path(out, "_sweep.json").read_text())["plant"] == "mujoco"


def test_cli_sweep_on_a_dask_scheduler(client, tmp_path, capsys):
    out = tmp_path / "s.parquet"
    code = main(["sweep", "--n", "3", "--seed", "3", "--out", str(out), "--scheduler", client.scheduler.address,
                 "--duration", "0.3", "--no-progress"])  # fmt: skip
    assert code == 0 and "3 samples" in capsys.readouterr().out
    local = rts.sweep("paper", n=3, seed=3, executor="serial", **FAST)
    same_table(read_sweep(out), local)


@pytest.mark.slow
def test_paper_derived_rho_holds_over_200_sampled_plants():
    """The paper's case, continuous time, derived ρ: no bound violation, no divergence (~1–2 s a plant)."""
    df = rts.sweep("paper", n=200, seed=11, executor=None, sample_period=0.01, progress=False)
    assert len(df) == 200 and list(df["sample"]) == list(range(200))
    assert int(df["diverged"].sum()) == 0
    assert int(df["rho_violations"].sum()) == 0
    assert int(df["eigen_violations"].sum()) == 0
    assert int(df["lyapunov_violations"].sum()) == 0
    assert 0.2 < df["max_delta_A_over_rho"].max() <= 1.0  # the bound is used, not vacuous
    assert df["mass_scale_0"].std() > 0.2


def test_report_figures_draw_the_table(serial6):
    import matplotlib.pyplot as plt

    from robust_ts.viz import sweep_report as rep

    df = serial6.copy()
    df.loc[5, "diverged"] = True
    ax = rep.plot_distribution({"clean": df, "other": df.assign(rms_error=df["rms_error"] * 2)}, "rms_error")
    assert len(ax.patches) > 0 and ax.get_xscale() == "log"
    ax = rep.plot_coverage(df)
    assert "100.0% with" in ax.get_legend().get_texts()[0].get_text()
    worst = rep.worst_samples(df, "rms_error", 3)
    assert int(worst.iloc[0]["sample"]) == 5  # diverged first
    assert list(worst["rms_error"].iloc[1:]) == sorted(df["rms_error"].iloc[:5], reverse=True)[:2]
    ax = rep.plot_worst(df, k=3)
    assert len(ax.patches) == 3
    ax = rep.plot_error_vs_torque(df)
    assert len(ax.collections) == 2
    _fig, axes = rep.sweep_report(df)
    assert axes.shape == (2, 2)
    with pytest.raises(rts.InvalidArgument, match="no 'nope'"):
        rep.plot_distribution(df, "nope")
    plt.close("all")
