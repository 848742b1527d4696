"""The ``robust-ts`` command.

robust-ts paper --out DIR [--control-period DT] [--tuned] [--duration T] [--html FILE] [--view]
    the paper's two-link case study; --html writes an animated, self-contained
    Meshcat page of the robust run, --view replays it in a live Meshcat viewer
    (served on 127.0.0.1)
robust-ts run --robot NAME | --urdf PATH --frame NAME [--out DIR] [--html FILE] [--view]
        [--effort-scale S] [--constraints qp|clip|none]
    robust vs computed torque, OSC and joint PD on any arm; --constraints runs the arm's limits case
robust-ts bench [--arms two_link,ur5,panda] [--quick]
    control-loop timings against the Pinocchio floor
robust-ts sweep --scenario paper --n 1000 --out sweep.parquet [--scheduler tcp://HOST:PORT]
    Monte-Carlo sweep over the uncertainty set (a process pool, or a Dask cluster)
robust-ts franka --sim | --ip ADDRESS [--duration T] [--sim-mjcf PATH] [--compare] [--out DIR]
    the certified figure-eight in a Franka's 1 kHz loop through pylibfranka (franka-sim or a real robot)
robust-ts franka-sim install | start | check
    the simulated FR3's own venv, server and a connection check
robust-ts cache [--clear]
    where numba caches the compiled kernels (folders, sizes, files); --clear removes them

The first command after an install (or after the kernels' source changed) compiles the kernels it needs: it says
so in one line on stderr, then every 10 s while compiling (:class:`robust_ts.compile_cache.CompileNotice`).
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeAlias

# Only the standard library and robust_ts.errors here: `robust-ts --help` must not import numpy, Pinocchio or
# numba (tests/test_cli_run.py checks it); each command imports what it needs after parsing.
from robust_ts.errors import RobustTSError

if TYPE_CHECKING:
    from robust_ts.simulation.result import Result


@contextmanager
def deferred_warnings() -> Iterator[list[str]]:
    """Collect the warnings of a block (one line each: category and message, no source line) to print after
    the tables instead of inside them; the list is filled when the block ends."""
    lines: list[str] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield lines
    seen = set()
    for w in caught:
        text = f"{w.category.__name__}: {w.message}"
        if text not in seen:
            seen.add(text)
            lines.append(text)


def print_warnings(lines: list[str]) -> None:
    """The deferred warnings, after the tables (on stderr)."""
    if lines:
        print("warnings:", file=sys.stderr)
        for text in lines:
            print(f"  {text}", file=sys.stderr)


def failed(label: str, s: dict[str, Any]) -> bool:
    """Print one line (reason and likely fix) on stderr when run ``label`` failed; return whether it did."""
    if s.get("status", "ok") == "ok":
        return False
    print(f"robust-ts: {label} run {s['status']}: {s.get('reason') or 'see summary.json'}", file=sys.stderr)
    return True


def _run(scenario: Any, **kwargs: Any) -> tuple[Result, bool]:
    """Run a scenario; a diverged run still returns its partial result (its summary says so)."""
    from robust_ts.errors import SimulationDiverged

    try:
        return scenario.run(**kwargs), True
    except SimulationDiverged as exc:
        return exc.result, False


def _fmt(x: Any, scale: float = 1.0, unit: str = "") -> str:
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "NO"
    return f"{x * scale:.4g}{unit}"


def _settle(t: float | None) -> str:
    return "never" if t is None else f"{t:.3g}"


def print_table(rows: dict[str, dict[str, Any]]) -> None:
    """A short table: one column per run.

    Rows are named by the task's labels (``x``, ``rz``, ...): position rows in [mm], rotation rows of a pose
    task in [mrad] (the task's ``L·rad`` rows divided by ``L``, its ``rotation_scale``); the tail window is
    named by its length (the whole run when it is shorter than 5 s).
    """
    names = list(rows)
    first = rows[names[0]]
    m = len(first["rms_error"])
    shown = first.get("task_labels") or [f"X{i + 1}" for i in range(m)]
    rot = set(first.get("rotation_rows") or [])
    L = float(first.get("rotation_scale") or 1.0)
    lines: list[tuple[str, list[str]]] = []
    for i in range(m):
        key = f"X{i + 1}"
        for level, thr in (("1cm", 1e-2), ("1mm", 1e-3)):
            values = [rows[n]["settling_time"][level][key] for n in names]
            what = f"{thr / L * 1e3:g} mrad" if i in rot else f"{level[:-2]} {level[-2:]}"
            lines.append((f"stays < {what} {shown[i]} after [s]", [_settle(v) for v in values]))
    for i in range(m):
        key = f"X{i + 1}"
        unit, scale = ("mrad", 1e3 / L) if i in rot else ("mm", 1e3)
        lines.append((f"RMS error {shown[i]} [{unit}]", [_fmt(rows[n]["rms_error"][key], scale) for n in names]))
        lines.append((f"max error {shown[i]} [{unit}]", [_fmt(rows[n]["max_error"][key], scale) for n in names]))
    window = float(first.get("tail_window", 5.0))
    span = "the whole run" if window >= first.get("duration", 0.0) - 1e-9 else f"the last {window:g} s"
    tail_key = next((k for k in first if k.startswith("rms_error_last_")), None)
    if tail_key is not None:
        pos = [f"X{i + 1}" for i in range(m) if i not in rot]
        for label, keys, scale in (("|e_p|", pos, 1e3), ("|e_R|", [f"X{i + 1}" for i in sorted(rot)], 1e3 / L)):
            if keys:
                unit = "mm" if label == "|e_p|" else "mrad"
                vals = [sum(rows[n][tail_key][k] ** 2 for k in keys) ** 0.5 for n in names]
                lines.append((f"RMS {label} over {span} [{unit}]", [_fmt(v, scale) for v in vals]))
    if all("errors_after_1s" in rows[n] for n in names):
        errs = [rows[n]["errors_after_1s"] for n in names]
        if all(e.get("rms_position") is not None for e in errs):
            lines.append(("RMS |e_p| after 1 s [mm]", [_fmt(e["rms_position"], 1e3) for e in errs]))
        if all(e.get("rms_orientation") is not None for e in errs):
            lines.append(("RMS |e_R| after 1 s [mrad]", [_fmt(e["rms_orientation"], 1e3) for e in errs]))
    if any("min_sigma" in rows[n] for n in names):
        lines.append(("min sigma", [_fmt(rows[n]["min_sigma"]) if "min_sigma" in rows[n] else "-" for n in names]))
    if all(rows[n].get("limits", {}).get("saturation_share") is not None for n in names):
        lines.append(("max saturated share", [_fmt(max(rows[n]["limits"]["saturation_share"])) for n in names]))
    lines.append(("max |tau| [N m]", [_fmt(max(rows[n]["max_torque"])) for n in names]))
    lines.append(("torque TV [N m/s]", [_fmt(rows[n]["torque_total_variation_per_s"]) for n in names]))
    hf = [_fmt(rows[n]["torque_high_frequency_share_after_1s"], 100, " %") for n in names]
    lines.append(("torque energy > rate/10, t>1s", hf))
    if all("torque_limit_violations" in rows[n] for n in names):  # runs judged against limits (issue 29)
        for key, label in (("torque_limit_violations", "torque limit violations"),
                           ("torque_rate_violations", "torque rate violations"),
                           ("joint_position_limit_violations", "joint position violations"),
                           ("joint_velocity_limit_violations", "joint velocity violations")):  # fmt: skip
            lines.append((f"{label} [samples]", [str(rows[n][key]) for n in names]))
        lines.append(("constraint active [share]", [_fmt(rows[n]["constraint_active_fraction"]) for n in names]))
        lines.append(("Eq. 47 held where none active",
                      [_fmt(rows[n]["certificate_held_unconstrained"]) for n in names]))  # fmt: skip
    lines.append(("Lyapunov ineq. held", [_fmt(rows[n].get("lyapunov_holds")) for n in names]))
    lines.append(("min(rho - |dA|)", [_fmt(rows[n].get("min_rho_minus_delta_A")) for n in names]))
    lines.append(("status", [str(rows[n].get("status", "ok")) for n in names]))
    w0 = max(len(label) for label, _ in lines)
    w = max(12, *(len(n) for n in names))
    print(" " * w0 + "  " + "  ".join(n.rjust(w) for n in names))
    for label, vals in lines:
        print(label.ljust(w0) + "  " + "  ".join(v.rjust(w) for v in vals))


def write_figures(
    result: Result,
    baseline: Result | None,
    out: Path,
    labels: tuple[str, ...],
    contrast_label: str = "ρ = 0",
    *,
    run: str = "",
    label: str = "robust",
    rotation_scale: float | None = None,
) -> list[Path]:
    """The paper-style figures of a run (and of a contrast run), every task row, titled with ``run``."""
    import matplotlib

    matplotlib.use("Agg")
    from robust_ts.viz import plots

    files = []
    m = result.e.shape[1]
    main = f"{run} · {label}" if run else label
    for i in range(m):
        kw: dict[str, Any] = {"labels": labels, "run": main, "rotation_scale": rotation_scale}
        # the paper's Figs 2–3 (tracking) and 4–5 (error) for the first two rows, then row by row
        track, err = (f"fig{2 + i}_", f"fig{4 + i}_") if i < 2 else ("", "")
        files.append(plots.save(plots.plot_tracking(result, i, **kw), out / f"{track}tracking_{labels[i]}.png"))
        files.append(plots.save(plots.plot_error(result, i, label=label, **kw), out / f"{err}error_{labels[i]}.png"))
    if m > 2:
        axes = plots.plot_task_errors(result, labels, baseline=baseline, baseline_label=contrast_label, label=label,
                                      run=run, rotation_scale=rotation_scale)  # fmt: skip
        files.append(plots.save(axes[0], out / "task_errors.png"))
    files.append(plots.save(plots.plot_torques(result, run=main), out / "torques.png"))
    if result.dV is not None:
        files.append(plots.save(plots.plot_lyapunov(result, run=main), out / "lyapunov.png"))
        files.append(plots.save(plots.plot_uncertainty(result, run=main), out / "uncertainty.png"))
    if baseline is not None:
        comp = plots.plot_error_comparison({label: result, contrast_label: baseline}, run=run or None)
        files.append(plots.save(comp, out / "error_comparison.png"))
        contrast = f"{run} · {contrast_label}" if run else contrast_label
        files.append(plots.save(plots.plot_torques(baseline, run=contrast), out / "torques_contrast.png"))
        if m == 2:
            path = plots.plot_path(result, (0, 1), baseline=baseline, labels=labels, baseline_label=contrast_label,
                                   run=run or None)  # fmt: skip
            files.append(plots.save(path, out / "path.png"))
    return files


def cmd_paper(args: argparse.Namespace) -> int:
    """Run the paper's two-link case and a contrast run, and write figures and numbers.

    Default: the paper's settings, contrasted with ρ = 0. With ``--tuned``: the
    1 kHz tuned scenario, contrasted with the paper's settings at the same rate.
    """
    from robust_ts import scenarios
    from robust_ts.analysis.metrics import summary
    from robust_ts.control.sampling import ChatteringWarning, predict_chattering

    out = Path(args.out)
    kw: dict[str, Any] = {} if args.duration is None else {"duration": args.duration}
    duration = kw.get("duration", 10.0)
    if args.tuned:
        dt = args.control_period or 1e-3
        main_sc = scenarios.tuned_two_link(control_period=dt, **kw)
        contrast_sc = scenarios.paper_two_link(control_period=dt, **kw)
        names = ("tuned", "paper settings")
        print(f"robust-ts paper --tuned: two-link elbow arm, sampled data at dt = {dt} s, {duration} s")
    else:
        main_sc = scenarios.paper_two_link(control_period=args.control_period, **kw)
        contrast_sc = scenarios.paper_two_link(robust=False, control_period=args.control_period, **kw)
        names = ("robust", "rho = 0")
        mode = "continuous time" if args.control_period is None else f"sampled data, dt = {args.control_period} s"
        print(f"robust-ts paper: two-link elbow arm, {mode}, {duration} s")
    out.mkdir(parents=True, exist_ok=True)  # only once every argument was accepted
    with deferred_warnings() as caught:
        warnings.simplefilter("ignore", ChatteringWarning)  # reported below, from the numbers
        result, ok = _run(main_sc)
        contrast, _ = _run(contrast_sc)
    result.save(out / "result.npz")
    contrast.save(out / "result_contrast.npz")
    labels = ("X1", "X2")
    files = write_figures(result, contrast, out, labels, contrast_label=names[1], run=main_sc.name, label=names[0])
    s_main, s_contrast = summary(result), summary(contrast)
    dt = main_sc.control_period
    if dt is not None:
        for sc, s in ((main_sc, s_main), (contrast_sc, s_contrast)):
            pred = predict_chattering(sc.controller, dt, sc.q0, sc.v0, sc.duration) if _is_robust(sc) else None
            s["chattering_predicted"] = None if pred is None else pred.chatters
            s["chattering_onset"] = None if pred is None else pred.onset
    report = {"scenario": main_sc.name, "settings": main_sc.settings, **s_main,
              "contrast": {"scenario": contrast_sc.name, **s_contrast}}  # fmt: skip
    (out / "summary.json").write_text(json.dumps(report, indent=2, default=str))
    print_table({names[0]: s_main, names[1]: s_contrast})
    print(f"wrote {len(files)} figures, result.npz, result_contrast.npz and summary.json to {out}/")
    print_warnings([w for w in caught if not w.startswith("RunFailedWarning")])  # the status line says it
    if args.html or args.view:
        _show(result, main_sc.plant.robot, html=args.html, view=args.view)
    return 1 if failed(names[0], s_main) or not ok else 0


def _show(result: Result, robot: Any, *, html: str | None, view: bool) -> None:
    """``--html FILE`` and ``--view``: the run in Meshcat (offline page, live viewer on 127.0.0.1)."""
    from robust_ts.viz import meshcat as viewer

    if html:
        page = viewer.export_html(result, robot, html)
        print(f"wrote {page} (open it in a browser; it works offline)")
    if view:
        viewer.serve(result, robot, interactive=sys.stdin.isatty())


def _is_robust(scenario: Any) -> bool:
    from robust_ts.contracts import RobustLaw
    from robust_ts.uncertainty.rho import PolynomialBound

    return isinstance(scenario.controller, RobustLaw) and scenario.controller.rho != PolynomialBound(0.0)


def cmd_bench(args: argparse.Namespace) -> int:
    """Time each case as µs and as a ratio to the floor, with its target; then where a step's time goes."""
    from robust_ts import bench

    arms = tuple(args.arms.split(","))
    with deferred_warnings() as caught:  # printed after the tables, not inside them
        rows = bench.report(arms, with_runs=not args.quick)
        parts = {name: bench.step_breakdown(bench.make_arm(name)) for name in arms}
    stat = f"{bench.QUANTILE:.0%} quantile"
    print(f"robust-ts bench: {arms}; per call, the {stat} of interleaved batches; ratio to the same arm's floor, "
          "measured in this process")  # fmt: skip
    width = max(len(r["case"]) for r in rows)
    print(f"\n  {'case'.ljust(width)}  {'time':>12}  {'ratio':>16}  {'target':>8}  met")
    current = None
    for r in rows:
        if r["arm"] != current:
            current = r["arm"]
            print(f"{current}")
        run = r["case"] == bench.RUN_CASE
        target = "" if r["target"] is None else f"{'>=' if run else '<='} {r['target']:g}x"
        met = "" if r["met"] is None else ("yes" if r["met"] else "NO")
        if run:
            time, ratio = f"{r['us'] / 1e6:9.3f} s ", f"{r['ratio']:7.1f}x real time"
        else:
            time, ratio = f"{r['us']:9.2f} us", f"{r['ratio']:7.2f}x floor    "
        print(f"  {r['case'].ljust(width)}  {time:>12}  {ratio:>16}  {target:>8}  {met}")
    print(f"\nwhere ctrl(t, q, v)'s time goes [us] ({stat} per call; a residual within its noise says so)")
    for name in arms:
        if not parts[name]:
            print(f"{name}: not one compiled step (a piece runs in Python)")
            continue
        print(name)
        for p, shown in zip(parts[name], breakdown_values(parts[name]), strict=True):
            print(f"  {p['part']:38s} {shown:>8}   {p['how']}, +- {p['noise']:.2f}")
    print_warnings(caught)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0


def breakdown_values(parts: list[dict[str, Any]]) -> list[str]:
    """The breakdown's values as printed (the last row is the measured total).

    The parts that are differences of measurements (``bench.step_breakdown``) add up to the total by
    construction; one that comes out below zero (timing noise: it is the remainder of larger measured
    numbers) is shown as 0 and labelled with its measured value, never as a negative time.
    """
    out = []
    for p in parts[:-1]:
        us = float(p["us"])
        if us < 0:
            out.append(f"0 (measured {us:.2f}: remainder below 0, {'within' if p['within_noise'] else 'beyond'} noise)")
        elif p["within_noise"]:
            out.append(f"{us:6.2f} (within noise)")
        else:
            out.append(f"{us:6.2f}")
    return [*out, f"{float(parts[-1]['us']):6.2f}"] if parts else []


_CONTROLLERS = ("robust", "computed_torque", "osc", "joint_pd")


def run_name(args: argparse.Namespace, home: Any = None) -> str:
    """The default output folder's name of ``robust-ts run``: ``run_urdf_STEM`` for a URDF file, ``run_ROBOT_TASK``
    for an example_robot_data arm (so ``--urdf .../panda.urdf`` and ``--robot panda`` never share a folder), with
    ``_mujoco`` when the true robot runs on MuJoCo."""
    engine = "_mujoco" if args.plant == "mujoco" else ""
    if args.urdf is not None:
        return f"run_urdf_{Path(args.urdf).stem}{engine}"
    if home is None:
        from robust_ts.scenarios import HOME as home
    task = args.task or ("pose" if args.robot in home else "circle")
    limits = "" if getattr(args, "constraints", None) is None else f"_limits_{args.constraints}"
    return f"run_{args.robot}_{task}{limits}{engine}"


def _run_scenarios(args: argparse.Namespace) -> tuple[str, dict[str, Any]]:
    """The robust scenario and its baselines for ``robust-ts run``, and the default output folder's name."""
    from robust_ts import scenarios
    from robust_ts.model.robot import DEFAULT_EE_FRAMES

    kw: dict[str, Any] = {"control_period": args.control_period}
    if args.duration is not None:
        kw["duration"] = args.duration
    if args.urdf is not None and (getattr(args, "constraints", None) or getattr(args, "effort_scale", None)):
        raise RobustTSError("--constraints and --effort-scale need the pose case (--robot panda or ur5, --task pose)")
    if args.urdf is not None:
        if not args.frame:
            raise RobustTSError("--urdf needs --frame NAME (the end-effector frame)")
        name = Path(args.urdf).stem
        build = lambda c: scenarios.any_arm(name, urdf=args.urdf, ee_frame=args.frame, controller=c, **kw)  # noqa: E731
        return f"urdf_{name}", {c: build(c) for c in _CONTROLLERS}
    name = args.robot
    task = args.task or ("pose" if name in scenarios.HOME else "circle")
    constraints, scale = getattr(args, "constraints", None), getattr(args, "effort_scale", None)
    if task == "pose":
        if name not in scenarios.HOME:
            raise RobustTSError(f"--task pose needs a robot with a home pose: {sorted(scenarios.HOME)}")
        default = DEFAULT_EE_FRAMES.get(name)
        if args.frame and args.frame != default:
            raise RobustTSError(
                f"--frame {args.frame!r}: the pose task of --robot {name} tracks its tool frame {default!r}; "
                f"use --task circle --frame {args.frame} for another frame"
            )
        if constraints is not None:  # the arm's limits case (scenarios.LIMITS_CASE), at 40 % torque by default
            if scale is not None:
                kw["effort_scale"] = scale
            cases = {c: scenarios.limits_scenario(name, constraints=constraints, controller=c, **kw)
                     for c in _CONTROLLERS}  # fmt: skip
            return f"{name}_pose_limits_{constraints}", cases
        if scale is not None:
            kw["effort_scale"] = scale
        return f"{name}_pose", {c: scenarios.pose_scenario(name, controller=c, **kw) for c in _CONTROLLERS}
    if constraints is not None or scale is not None:
        raise RobustTSError("--constraints and --effort-scale need the pose case (--robot panda or ur5, --task pose)")
    if args.frame:
        kw["ee_frame"] = args.frame
    return f"{name}_circle", {c: scenarios.any_arm(name, controller=c, **kw) for c in _CONTROLLERS}


def cmd_run(args: argparse.Namespace) -> int:
    """Run the robust controller and the computed-torque, OSC and joint-PD baselines on one arm; write the results."""
    import matplotlib

    from robust_ts.analysis.metrics import summary, task_errors
    from robust_ts.control.diagnostics import SingularityWarning

    _, cases = _run_scenarios(args)
    cases = {c: sc.on_engine(args.plant, limits=args.limits, contact=args.contact) for c, sc in cases.items()}
    out = Path(args.out or Path("out") / run_name(args))
    out.mkdir(parents=True, exist_ok=True)
    robust_sc = cases["robust"]
    mode = "continuous time" if robust_sc.control_period is None else f"sampled data, dt = {robust_sc.control_period} s"
    print(f"robust-ts run: {robust_sc.name}, {mode}, {robust_sc.duration} s")
    design = robust_sc.settings.get("design")  # the robust law's gain design (robust_ts.control.design)
    if design is not None:
        print(design.report(), file=sys.stderr if design.issues else sys.stdout)
    results: dict[str, Result] = {}
    ok = True
    limits = robust_sc.settings.get("limits")  # the limits case's (scenarios.limits_scenario), else None
    clip = {} if getattr(args, "constraints", None) is not None else {"saturate": True}  # the case's own, else clip
    with deferred_warnings() as caught:
        warnings.simplefilter("ignore", SingularityWarning)  # min sigma is in the table
        for label, sc in cases.items():
            results[label], finished = _run(sc, **clip)
            ok = ok and (finished or label != "robust")
    for label, res in results.items():
        res.save(out / f"result_{label}.npz")
    labels = tuple(robust_sc.controller.task.labels)
    rotation_scale = robust_sc.controller.task.rotation_scale
    files = write_figures(results["robust"], results["computed_torque"], out, labels, contrast_label="computed torque",
                          run=robust_sc.name, rotation_scale=rotation_scale)  # fmt: skip
    matplotlib.use("Agg")
    from robust_ts.viz import plots

    names = {"robust": "robust", "computed_torque": "computed torque", "osc": "OSC", "joint_pd": "joint PD + g"}
    comp = plots.plot_error_comparison({names[label]: res for label, res in results.items()}, run=robust_sc.name)
    files.append(plots.save(comp, out / "error_robust_vs_baselines.png"))
    summaries = {label: summary(res, limits=limits) for label, res in results.items()}
    report = {
        "scenario": robust_sc.name,
        "settings": robust_sc.settings,
        **({"limits": limits.as_dict(), "constraints": args.constraints} if limits is not None else {}),
        "errors_after_1s": {label: task_errors(res, 1.0) for label, res in results.items()},
        **{label: summaries[label] for label in results},
    }
    (out / "summary.json").write_text(json.dumps(report, indent=2, default=str))
    print_table({names[label]: s for label, s in summaries.items()})
    print(f"wrote {len(files)} figures, {len(results)} results and summary.json to {out}/")
    print_warnings([w for w in caught if not w.startswith("RunFailedWarning")])  # the status line says it
    if args.html or args.view:
        _show(results["robust"], robust_sc.plant.robot, html=args.html, view=args.view)
    return 1 if failed("robust", summaries["robust"]) or not ok else 0


def cmd_sweep(args: argparse.Namespace) -> int:
    """Run a Monte-Carlo sweep and write its table (a directory of Parquet parts) to ``--out``."""
    import time

    from robust_ts.analysis.sweep import sweep
    from robust_ts.simulation.faults import parse_faults

    faults = parse_faults(args.faults)
    kwargs: dict[str, Any] = {}
    if args.duration is not None:
        kwargs["duration"] = args.duration
    client = None
    if args.scheduler:
        try:
            from distributed import Client
        except ImportError as exc:
            raise ImportError("--scheduler needs dask.distributed; pip install 'robust_ts[sweep]'") from exc
        client = Client(args.scheduler)
        executor: Any = client
    elif args.workers is not None:
        executor = "serial" if args.workers == 1 else args.workers
    else:
        executor = None
    wall = time.perf_counter()
    try:
        df = sweep(args.scenario, n=args.n, seed=args.seed, faults=faults, executor=executor, out=args.out,
                   sample_period=args.sample_period, progress=not args.no_progress, plant=args.plant,
                   **kwargs)  # fmt: skip
    finally:
        if client is not None:
            client.close()
    wall = time.perf_counter() - wall
    what = f"{len(df)} samples of {args.scenario!r}" + ("" if args.plant == "pinocchio" else f" on {args.plant}")
    print(f"robust-ts sweep: {what} (seed {args.seed}) in {wall:.1f} s -> {args.out}/")
    cols = ["rms_error", "max_error", "final_error", "max_torque", "max_delta_A_over_rho"]
    print(df[cols].describe().loc[["mean", "50%", "max"]].to_string())
    counts = {c: int((df[c] > 0).sum()) for c in ("rho_violations", "eigen_violations", "lyapunov_violations")}
    print(f"diverged: {int(df['diverged'].sum())}; samples with violations: {counts}")
    return 0


def cmd_cache(args: argparse.Namespace) -> int:
    """Print where numba caches robust_ts's compiled kernels (folder, files, size); ``--clear`` removes them."""
    from robust_ts import compile_cache

    if args.clear:
        n, freed = compile_cache.clear()
        print(f"robust-ts cache: removed {n} files ({compile_cache.human(freed)}); the next run compiles again")
        return 0
    folders = compile_cache.cache_folders()
    total = sum(f.size for f in folders)
    count = sum(len(f.files) for f in folders)
    print(f"robust-ts cache: {count} files, {compile_cache.human(total)} of compiled kernels (numba's cache)")
    for f in folders:
        print(f"  {f.path}  {len(f.files)} files, {compile_cache.human(f.size)}  (for {f.source})")
    print("remove them with: robust-ts cache --clear (NUMBA_CACHE_DIR moves them)")
    return 0


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0 (refused before anything runs or any folder is created)."""
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not (x > 0 and x < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return x


def positive_int(text: str) -> int:
    """An argparse type: an integer > 0."""
    try:
        x = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer > 0, got {text!r}") from None
    if x <= 0:
        raise argparse.ArgumentTypeError(f"expected an integer > 0, got {text!r}")
    return x


_DESCRIPTIONS = {
    "paper": "Reproduce the paper's two-link case study (Table 1 arm, 25 % mass error, friction, disturbance): "
    "the robust law against rho = 0 (or, with --tuned, the 1 kHz tuned law against the paper's settings); "
    "prints a table, writes figures, result.npz files and summary.json. Exits 1 if the main run fails.",
    "bench": "Time ctrl(t, q, v), the plant step, the 1 kHz tick and a 10 s run as ratios to the Pinocchio floor "
    "measured in the same process, then where a control step's time goes.",
    "run": "Run the robust task-space law and three baselines (computed torque, OSC, joint PD + gravity) with the "
    "same gains on an example_robot_data arm or a URDF file, at 1 kHz with mass errors, friction and a "
    "disturbance; prints a table and writes figures, results and summary.json. With --constraints, the arm's "
    "limits case: every controller meets torque, torque-rate, joint position and velocity limits as a QP in each "
    "step (qp), has its torque clipped (clip) or meets none (none), and summary.json counts the violations. Exits 1 "
    "if the robust run fails (leaves the workspace, breaks its certified bound, saturates most of the time, its "
    "certificate fails because of the limits, or diverges).",
    "sweep": "Monte-Carlo sweep: sample true plants from the scenario's uncertainty set (and faults), run each and "
    "write one row per sample to a directory of Parquet parts (resumable); a local process pool or a Dask cluster.",
    "franka": "Run the certified 6-D figure-eight (the panda_pose case on the FR3 model) in a Franka's 1 kHz torque "
    "loop through pylibfranka: against franka-sim on 127.0.0.1 (--sim, started and stopped here) or a real robot "
    "(--ip ADDRESS; read docs/robot.md's safety checklist first). Prints a tracking/timing table and writes "
    "summary.json, result.npz and figures. Exits 1 if the run falls back, is aborted or cannot certify.",
    "franka-sim": "The simulated FR3: `install` makes franka-sim's own virtual environment under the user's cache "
    "directory (an install step: it needs the package index once); `start` serves it on 127.0.0.1:1337 until "
    "Ctrl-C; `check` starts it, connects with pylibfranka, prints the state and stops it.",
    "cache": "Show where numba caches robust_ts's compiled kernels (each folder, its file count and size); with "
    "--clear, remove those cache files (only robust_ts's *.nbi and *.nbc) so that the next run compiles afresh.",
}


_Subcommands: TypeAlias = "argparse._SubParsersAction[argparse.ArgumentParser]"


def build_parser() -> argparse.ArgumentParser:
    """The ``robust-ts`` parser: one subcommand per job (``paper``, ``bench``, ``run``, ``sweep``, ``cache``)."""
    parser = argparse.ArgumentParser(prog="robust-ts", description="Robust task-space tracking control on Pinocchio.")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in (_add_paper, _add_bench, _add_run, _add_sweep, _add_cache, _add_franka):
        add(sub)
    return parser


def _add_paper(sub: _Subcommands) -> None:
    p = sub.add_parser("paper", help="reproduce the paper's two-link case study", description=_DESCRIPTIONS["paper"])
    p.add_argument("--out", default="out/paper", help="output directory (default: out/paper)")
    p.add_argument("--control-period", type=positive_float, default=None, metavar="DT",
                   help="sampled-data control at period DT [s] (default: continuous time)")  # fmt: skip
    p.add_argument("--tuned", action="store_true",
                   help="1 kHz tuned scenario (derived rho, boundary-layer floor) vs the paper's settings")  # fmt: skip
    p.add_argument("--duration", type=positive_float, default=None, metavar="T",
                   help="simulated time [s] (default: 10)")  # fmt: skip
    p.add_argument("--html", default=None, metavar="FILE",
                   help="also write an animated, self-contained Meshcat HTML view of the main run")  # fmt: skip
    p.add_argument("--view", action="store_true",
                   help="replay the main run in a live Meshcat viewer on 127.0.0.1 (needs meshcat)")  # fmt: skip
    p.set_defaults(func=cmd_paper)


def _add_bench(sub: _Subcommands) -> None:
    p = sub.add_parser("bench", help="time the control loop against the Pinocchio floor",
                       description=_DESCRIPTIONS["bench"])  # fmt: skip
    p.add_argument("--arms", default="two_link,ur5,panda", help="comma-separated arms (default: two_link,ur5,panda)")
    p.add_argument("--quick", action="store_true", help="skip the 10 s runs")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the rows as JSON")
    p.set_defaults(func=cmd_bench)


def _add_run(sub: _Subcommands) -> None:
    p = sub.add_parser("run", help="robust vs computed torque, OSC and joint PD on an example_robot_data arm or a URDF",
                       description=_DESCRIPTIONS["run"])  # fmt: skip
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--robot", help="example_robot_data name (panda, ur5, ur10, z1, xarm7, kinova, so101, ...)")
    src.add_argument("--urdf", help="a URDF file (fixed-base arm)")
    p.add_argument("--frame", help="end-effector frame (required with --urdf; with --robot: --task circle only)")
    p.add_argument(
        "--task",
        choices=("pose", "circle"),
        default=None,
        help="6-D pose figure-eight (panda, ur5) or 3-D position circle (default: pose where available)",
    )
    p.add_argument("--duration", type=positive_float, default=None, help="simulated time [s]")
    p.add_argument(
        "--control-period",
        type=positive_float,
        default=1e-3,
        metavar="DT",
        help="sampled-data control period [s] (default 1e-3)",
    )
    p.add_argument("--out", default=None,
                   help="output directory (default: out/run_ROBOT_TASK, or out/run_urdf_STEM with --urdf)")  # fmt: skip
    p.add_argument("--html", default=None, metavar="FILE",
                   help="also write an animated, self-contained Meshcat HTML view of the robust run")  # fmt: skip
    p.add_argument("--view", action="store_true", help="replay the robust run in a live Meshcat viewer on 127.0.0.1")
    p.add_argument(
        "--plant",
        choices=("pinocchio", "mujoco"),
        default="pinocchio",
        help="physics engine of the true robot (mujoco: pip install 'robust_ts[mujoco]')",
    )
    p.add_argument("--limits", action="store_true", help="with --plant mujoco: the engine's joint and torque limits on")
    p.add_argument(
        "--contact",
        choices=("box",),
        default=None,
        help="with --plant mujoco: an unmodelled box the tool grazes on the path",
    )
    p.add_argument("--effort-scale", type=positive_float, default=None, metavar="S",
                   help="scale the arm's effort limits by S (the plant's, the controllers' and MuJoCo's); default 1, "
                        "or 0.4 with --constraints")  # fmt: skip
    p.add_argument("--constraints", choices=("qp", "clip", "none"), default=None,
                   help="the arm's limits case (the Panda: its figure-eight in 3 s with the wrist near its stop): "
                        "torque, torque-rate, joint position and velocity limits solved in each step as a QP (qp), "
                        "the torque clipped by the plant (clip) or no limits at all (none)")  # fmt: skip
    p.set_defaults(func=cmd_run)  # fmt: skip


def _add_sweep(sub: _Subcommands) -> None:
    p = sub.add_parser("sweep", help="Monte-Carlo sweep over sampled true plants (and faults)",
                       description=_DESCRIPTIONS["sweep"])  # fmt: skip
    p.add_argument("--scenario", default="paper", choices=("paper", "tuned"), help="scenario (default: paper)")
    p.add_argument("--n", type=positive_int, default=100, help="number of samples (default: 100)")
    p.add_argument("--seed", type=int, default=0, help="sweep seed (default: 0)")
    p.add_argument("--out", default="sweep.parquet", help="output directory of Parquet parts (default: sweep.parquet)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="Dask scheduler, e.g. tcp://HOST:PORT")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="local processes (default: all cores; 1: in-process)")  # fmt: skip
    p.add_argument("--faults", default=None, metavar="SPEC",
                   help="e.g. latency=2,noise=1e-3,task_noise=1e-3,missed=0.05,saturation=80,payload=2@5")  # fmt: skip
    p.add_argument("--duration", type=positive_float, default=None, help="simulated time per sample [s]")
    p.add_argument("--sample-period", type=positive_float, default=0.01,
                   help="recorded sample spacing [s] (default: 0.01)")  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--plant", choices=("pinocchio", "mujoco"), default="pinocchio",
                   help="physics engine of every sample (mujoco: pip install 'robust_ts[mujoco]')")  # fmt: skip
    p.set_defaults(func=cmd_sweep)


def _add_cache(sub: _Subcommands) -> None:
    p = sub.add_parser("cache", help="show (or --clear) numba's cache of the compiled kernels",
                       description=_DESCRIPTIONS["cache"])  # fmt: skip
    p.add_argument("--clear", action="store_true", help="remove robust_ts's cached kernels (*.nbi, *.nbc)")
    p.set_defaults(func=cmd_cache)


def _add_franka(sub: _Subcommands) -> None:
    p = sub.add_parser("franka", help="the certified figure-eight on a Franka FR3: franka-sim (--sim) or a robot",
                       description=_DESCRIPTIONS["franka"])  # fmt: skip
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--sim", action="store_true", help="start franka-sim on 127.0.0.1:1337 and run against it")
    where.add_argument("--ip", default=None, metavar="ADDRESS", help="a real robot's address (FCI enabled)")
    p.add_argument("--duration", type=positive_float, default=10.0, help="seconds of the figure-eight (default 10)")
    p.add_argument(
        "--sim-mjcf",
        default=None,
        metavar="PATH",
        help="with --sim: serve this MJCF instead of the mesh-free FR3 (joints *joint1..7, body *link7)",
    )
    p.add_argument("--compare", action="store_true", help="also run computed torque and OSC with the same gains")
    p.add_argument("--out", default="out/franka", help="output directory (default: out/franka)")
    p.add_argument("--confirm", action="store_true", help="with --ip: skip the interactive confirmation")
    p.set_defaults(func=_cmd_franka)
    p = sub.add_parser("franka-sim", help="install, start or check the simulated FR3 (franka-sim)",
                       description=_DESCRIPTIONS["franka-sim"])  # fmt: skip
    p.add_argument("action", choices=("install", "start", "check"))
    p.add_argument("--sim-mjcf", default=None, metavar="PATH", help="serve this MJCF instead of the mesh-free FR3")
    p.add_argument("--verbose", action="store_true", help="show pip's output while installing")
    p.set_defaults(func=_cmd_franka_sim)


def _cmd_franka(args: argparse.Namespace) -> int:
    from robust_ts.robots.franka.command import cmd_franka

    return cmd_franka(args)


def _cmd_franka_sim(args: argparse.Namespace) -> int:
    from robust_ts.robots.franka.command import cmd_franka_sim

    return cmd_franka_sim(args)


def main(argv: Sequence[str] | None = None) -> int:
    import os

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small matrices: BLAS threads only cost time
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.func is cmd_cache:
            return int(args.func(args))
        from robust_ts.compile_cache import CompileNotice

        with CompileNotice():  # a line on stderr when numba compiles (a cold cache), nothing otherwise
            return int(args.func(args))
    except RobustTSError as exc:  # every bad file, frame, shape or value: one line, no traceback
        print(f"robust-ts: error: {exc}", file=sys.stderr)
        return 2
    except ImportError as exc:  # an optional dependency (meshcat) is missing; the message says what to install
        print(f"robust-ts: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:
        if not _from_numba_cache(exc):
            raise
        # a cache file numba cannot read (a run killed while writing it, a full disk): say how to clear it
        print(f"robust-ts: error: numba's cache of the compiled kernels is unreadable ({type(exc).__name__}: {exc}); "
              "clear it with `robust-ts cache --clear` and run again", file=sys.stderr)  # fmt: skip
        return 2


def _from_numba_cache(exc: BaseException) -> bool:
    """Whether ``exc`` was raised while numba read its on-disk cache (``numba/core/caching.py``)."""
    tb = exc.__traceback__
    last = None
    while tb is not None:
        last = tb.tb_frame.f_code.co_filename
        tb = tb.tb_next
    return last is not None and Path(last).name == "caching.py" and Path(last).parent.name == "core"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
