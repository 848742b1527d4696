"""``robust-ts franka`` and ``robust-ts franka-sim``: the figure-eight on a simulated or a real FR3.

:func:`run_case` is what the command does, callable from Python (the example and the tests use it): start the
simulated robot (or take the real one's address), connect with ``pylibfranka``, move to the start configuration,
run the certified figure-eight (and, with ``compare``, computed torque and OSC with the same gains), write
``summary.json``, ``result*.npz`` and the figures.
"""

from __future__ import annotations

import json
import sys
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import numpy as np

from robust_ts.errors import RobustTSError
from robust_ts.robots.franka.loop import LoopSettings, RobotLoopAborted, RobotRun, move_to, run
from robust_ts.robots.franka.model import figure_eight
from robust_ts.robots.franka.realtime import realtime
from robust_ts.robots.franka.sim import HOST, FrankaSim, install, sim_home
from robust_ts.scenarios import HOME

#: The start configuration of the figure-eight: ``panda_pose``'s (well inside the FR3's limits).
START = np.asarray(HOME["panda"], float)


def connect(address: str) -> Any:
    """A ``pylibfranka.Robot`` at ``address`` (``RealtimeConfig.kIgnore``: no PREEMPT_RT kernel needed).

    libfranka's constructor puts the calling thread under ``SCHED_FIFO`` 99 whenever it may (with ``kIgnore``
    too: it ignores only a refusal) and leaves it there, so everything the process does afterwards (the
    analysis, plotting, a test suite's other tests) would run ahead of every ordinary process on its core, the
    simulated robot's included. ``connect`` restores the thread's scheduling; the loop asks for real-time
    scheduling for the motions only (:mod:`~robust_ts.robots.franka.realtime`).
    """
    try:
        import pylibfranka as pf
    except ImportError as exc:
        raise ImportError(f"the Franka loop needs pylibfranka ({exc}): pip install 'robust_ts[franka]'") from exc
    with realtime(None):  # restores the caller's scheduling after libfranka's constructor
        return pf.Robot(address, pf.RealtimeConfig.kIgnore)


def run_case(
    robot: Any,
    *,
    duration: float = 10.0,
    controller: str = "robust",
    clock: str = "sim",
    settings: LoopSettings | None = None,
    out: str | Path | None = None,
    move: bool = True,
) -> tuple[RobotRun, Any]:
    """Move ``robot`` to :data:`START`, run the figure-eight with ``controller`` for ``duration`` s and return the
    run and its case (:class:`~robust_ts.robots.franka.model.FrankaCase`). An aborted run is saved to ``out``
    (when given) before :class:`RobotLoopAborted` goes up.

    The move to the start recovers and retries a reflex (:func:`~robust_ts.robots.franka.loop.move_to`; how it
    went is the run's ``meta["move_to"]`` and the summary's ``move_to``); the run itself never does.
    """
    case = figure_eight(START, duration=duration, controller=controller, warn=False)
    moved = None
    if move:
        priority = (settings or LoopSettings()).realtime
        moved = move_to(robot, START, realtime_priority=priority).as_dict()
    try:
        ran = run(robot, case.controller, duration, design=case.design if controller == "robust" else None,
                  settings=settings, clock=clock, log_dir=out)  # fmt: skip
    except RobotLoopAborted as exc:
        exc.run.meta["move_to"] = moved
        if out is not None:
            exc.run.save(out)
        raise
    ran.meta["move_to"] = moved
    return ran, case


def _row(run: RobotRun) -> dict[str, Any]:
    return run.summary()


def _clips(r: dict[str, Any]) -> str:
    return f"{r['clipped_cycles']['torque']}/{r['clipped_cycles']['rate']}"


def print_table(rows: dict[str, dict[str, Any]]) -> None:
    """Tracking and timing, one column per controller."""

    def f(x: Any, fmt: str = "{:.3g}") -> str:
        return "n/a" if x is None else fmt.format(x)

    lines = [
        ("status", [r["status"] for r in rows.values()]),
        ("RMS |e_p| after 1 s [mm]", [f(r["rms_position_error_mm"]) for r in rows.values()]),
        ("RMS |e_R| after 1 s [mrad]", [f(r["rms_orientation_error_mrad"]) for r in rows.values()]),
        ("period median [ms]", [f(r["period_ms"]["median"]) for r in rows.values()]),
        ("period p99 [ms]", [f(r["period_ms"]["p99"]) for r in rows.values()]),
        ("period max [ms]", [f(r["period_ms"]["max"]) for r in rows.values()]),
        ("compute median [ms]", [f(r["compute_ms"]["median"]) for r in rows.values()]),
        ("missed cycles", [str(r["missed_cycles"]) for r in rows.values()]),
        ("clipped cycles (torque/rate)", [_clips(r) for r in rows.values()]),
        ("reflexes", [",".join(r["reflexes"]) or "0" for r in rows.values()]),
        ("fallback", ["none" if r["fallback"] is None else f"t={r['fallback']['t']:.3f}s" for r in rows.values()]),
    ]
    w0 = max(len(a) for a, _ in lines)
    w = max(14, *(len(n) for n in rows))
    print(" " * w0 + "  " + "  ".join(n.rjust(w) for n in rows))
    for label, vals in lines:
        print(label.ljust(w0) + "  " + "  ".join(v.rjust(w) for v in vals))
    for name, r in rows.items():
        if r["fallback"] is not None:
            print(f"{name}: fallback at t = {r['fallback']['t']:.3f} s: {r['fallback']['reason']}")


def cmd_franka(args: Any) -> int:
    """``robust-ts franka``: the certified figure-eight against the sim (``--sim``) or a robot (``--ip``)."""
    if args.ip is None and not args.sim:
        raise RobustTSError("say where the robot is: --sim (franka-sim on 127.0.0.1) or --ip ADDRESS (a real FR3)")
    if args.ip is not None and not args.confirm:
        if not sys.stdin.isatty():
            raise RobustTSError("--ip drives a real robot: read docs/robot.md's safety checklist, then pass --confirm")
        answer = input(f"Drive the robot at {args.ip} in torque control? The arm moves to the start pose, then "
                       "draws a 12 cm figure-eight. Type 'yes' with the user stop in your hand: ")  # fmt: skip
        if answer.strip().lower() != "yes":
            print("not started")
            return 1
    out = Path(args.out)
    kinds = ["robust", "computed_torque", "osc"] if args.compare else ["robust"]
    rows: dict[str, dict[str, Any]] = {}
    runs: dict[str, RobotRun] = {}
    code = 0
    with ExitStack() as stack:
        if args.sim:
            sim = stack.enter_context(FrankaSim(mjcf=args.sim_mjcf))
            print(f"franka-sim on {HOST}:1337 (pid {sim.pid}, MJCF {sim.mjcf_path})")
        robot = connect(HOST if args.sim else args.ip)
        clock = "sim" if args.sim else "robot"
        for kind in kinds:
            where = out if kind == "robust" else out / kind
            try:
                ran, case = run_case(robot, duration=args.duration, controller=kind, clock=clock, out=where)
            except RobotLoopAborted as exc:
                print(f"robust-ts: {kind} run aborted: {exc}", file=sys.stderr)
                ran, code = exc.run, 1
                case = None
            if kind == "robust" and case is not None:
                print(case.design.report())
            ran.save(where)
            runs[kind], rows[kind] = ran, ran.summary()
            if kind == "robust" and ran.status != "ok":
                code = 1
    _figures(runs, out)
    report = dict(rows["robust"])
    if len(rows) > 1:
        report["baselines"] = {k: {n: v for n, v in r.items() if n != "analysis"} for k, r in rows.items()
                               if k != "robust"}  # fmt: skip
    (out / "summary.json").write_text(json.dumps(report, indent=2, default=str))
    print_table(rows)
    print(f"wrote summary.json, result.npz and figures to {out}/")
    return code


def _figures(runs: dict[str, RobotRun], out: Path) -> list[Path]:
    """The task errors, torques and Lyapunov figures of the robust run, and the comparison with the baselines."""
    import matplotlib

    matplotlib.use("Agg")
    from robust_ts.viz import plots

    main = runs.get("robust")
    if main is None or len(main.result) < 3:
        return []
    res = main.result
    labels = tuple(res.meta.get("task_labels") or [f"X{i + 1}" for i in range(res.e.shape[1])])
    scale = res.meta.get("rotation_scale")
    base = runs.get("computed_torque")
    base_res = base.result if base is not None and len(base.result) > 2 else None
    files = [plots.save(plots.plot_task_errors(res, labels, baseline=base_res, baseline_label="computed torque",
                                               label="robust", run="fr3 figure-eight", rotation_scale=scale)[0],
                        out / "task_errors.png")]  # fmt: skip
    files.append(plots.save(plots.plot_torques(res, run="fr3 figure-eight · robust"), out / "torques.png"))
    if res.dV is not None:
        files.append(plots.save(plots.plot_lyapunov(res, run="fr3 figure-eight · robust"), out / "lyapunov.png"))
    others = {k: r.result for k, r in runs.items() if len(r.result) > 2}
    if len(others) > 1:
        comp = plots.plot_error_comparison({k.replace("_", " "): r for k, r in others.items()}, run="fr3 figure-eight")
        files.append(plots.save(comp, out / "error_comparison.png"))
    return files


def cmd_franka_sim(args: Any) -> int:
    """``robust-ts franka-sim install|start|check``."""
    if args.action == "install":
        python = install(quiet=not args.verbose)
        print(f"franka-sim is installed in {sim_home()} ({python})")
        return 0
    with FrankaSim(mjcf=args.sim_mjcf) as sim:
        print(f"franka-sim serves the FR3 on {HOST}:1337 (pid {sim.pid}); MJCF {sim.mjcf_path}; log {sim.log_path}")
        if args.action == "check":
            robot = connect(HOST)
            state = robot.read_once()
            print(f"connected: mode {state.robot_mode.name}, q = {np.round(np.asarray(state.q), 3).tolist()}")
            return 0
        print("Ctrl-C stops it")
        try:
            while sim.running:
                import time

                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
    return 0


__all__ = ["START", "cmd_franka", "cmd_franka_sim", "connect", "print_table", "run_case"]
