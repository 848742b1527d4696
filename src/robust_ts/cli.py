"""The ``robust-ts`` command.

robust-ts paper --out DIR [--control-period DT] [--duration T] [--html FILE] [--view]
    the paper's two-link case study; --html writes an animated, self-contained
    Meshcat page of the robust run, --view replays it in a live Meshcat viewer
    (served on 127.0.0.1)
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from robust_ts.errors import RobustTSError, SimulationDiverged
from robust_ts.metrics import summary
from robust_ts.result import Result


def _run(scenario: Any) -> tuple[Result, bool]:
    """Run a scenario; a diverged run still returns its partial result."""
    try:
        return scenario.run(), True
    except SimulationDiverged as exc:
        print(f"  {scenario.name}: {exc}", file=sys.stderr)
        return exc.result, False


def _fmt(x: Any, scale: float = 1.0, unit: str = "") -> str:
    if x is None:
        return "never"
    if isinstance(x, bool):
        return "yes" if x else "NO"
    return f"{x * scale:.4g}{unit}"


def print_table(rows: dict[str, dict[str, Any]]) -> None:
    """A short table: one column per run."""
    names = list(rows)
    first = rows[names[0]]
    m = len(first["rms_error"])
    lines: list[tuple[str, list[str]]] = []
    for i in range(m):
        key = f"X{i + 1}"
        lines.append((f"settle <1 cm {key} [s]", [_fmt(rows[n]["settling_time"]["1cm"][key]) for n in names]))
        lines.append((f"settle <1 mm {key} [s]", [_fmt(rows[n]["settling_time"]["1mm"][key]) for n in names]))
    for i in range(m):
        key = f"X{i + 1}"
        lines.append((f"RMS error {key} [mm]", [_fmt(rows[n]["rms_error"][key], 1e3) for n in names]))
        lines.append((f"max error {key} [mm]", [_fmt(rows[n]["max_error"][key], 1e3) for n in names]))
    lines.append(("RMS error last 5 s [mm]", [_fmt(max(rows[n]["rms_error_last_5s"].values()), 1e3) for n in names]))
    lines.append(("max |tau| [N m]", [_fmt(max(rows[n]["max_torque"])) for n in names]))
    lines.append(("torque TV [N m/s]", [_fmt(rows[n]["torque_total_variation_per_s"]) for n in names]))
    lines.append(("Lyapunov ineq. held", [_fmt(rows[n].get("lyapunov_holds")) for n in names]))
    lines.append(("min(rho - |dA|)", [_fmt(rows[n].get("min_rho_minus_delta_A")) for n in names]))
    w0 = max(len(label) for label, _ in lines)
    w = max(12, *(len(n) for n in names))
    print(" " * w0 + "  " + "  ".join(n.rjust(w) for n in names))
    for label, vals in lines:
        print(label.ljust(w0) + "  " + "  ".join(v.rjust(w) for v in vals))


def write_figures(result: Result, baseline: Result | None, out: Path, labels: tuple[str, ...]) -> list[Path]:
    """The paper-style figures of a run (and its ρ = 0 contrast)."""
    import matplotlib

    matplotlib.use("Agg")
    from robust_ts.viz import plots

    files = []
    m = result.e.shape[1]
    for i in range(min(m, 2)):
        files.append(
            plots.save(plots.plot_tracking(result, i, labels=labels), out / f"fig{2 + i}_tracking_{labels[i]}.png")
        )
        files.append(plots.save(plots.plot_error(result, i, labels=labels), out / f"fig{4 + i}_error_{labels[i]}.png"))
    files.append(plots.save(plots.plot_torques(result), out / "torques.png"))
    if result.dV is not None:
        files.append(plots.save(plots.plot_lyapunov(result), out / "lyapunov.png"))
        files.append(plots.save(plots.plot_uncertainty(result), out / "uncertainty.png"))
    if baseline is not None:
        comp = plots.plot_error_comparison({"robust": result, "ρ = 0 (computed torque)": baseline})
        files.append(plots.save(comp, out / "error_robust_vs_rho0.png"))
        if m == 2:
            files.append(
                plots.save(plots.plot_path(result, (0, 1), baseline=baseline, labels=labels), out / "path.png")
            )
    return files


def cmd_paper(args: argparse.Namespace) -> int:
    """Run the paper's two-link case, with ρ = 0 for contrast, and write figures and numbers."""
    from robust_ts import scenarios

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    kw: dict[str, Any] = {"control_period": args.control_period}
    if args.duration is not None:
        kw["duration"] = args.duration
    mode = "continuous time" if args.control_period is None else f"sampled data, dt = {args.control_period} s"
    print(f"robust-ts paper: two-link elbow arm, {mode}, {kw.get('duration', 10.0)} s")
    robust_sc = scenarios.paper_two_link(**kw)
    baseline_sc = scenarios.paper_two_link(robust=False, **kw)
    result, ok = _run(robust_sc)
    baseline, _ = _run(baseline_sc)
    result.save(out / "result.npz")
    baseline.save(out / "result_rho0.npz")
    labels = ("X1", "X2")
    files = write_figures(result, baseline, out, labels)
    s_robust, s_base = summary(result), summary(baseline)
    report = {"scenario": robust_sc.name, "settings": robust_sc.settings, **s_robust, "rho0": s_base}
    (out / "summary.json").write_text(json.dumps(report, indent=2, default=str))
    print_table({"robust": s_robust, "rho = 0": s_base})
    print(f"wrote {len(files)} figures, result.npz, result_rho0.npz and summary.json to {out}/")
    if args.html or args.view:
        from robust_ts.viz import meshcat as viewer

        if args.html:
            page = viewer.export_html(result, robust_sc.plant.robot, args.html)
            print(f"wrote {page} (open it in a browser; it works offline)")
        if args.view:
            viewer.serve(result, robust_sc.plant.robot, interactive=sys.stdin.isatty())
    return 0 if ok else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="robust-ts", description="Robust task-space tracking control on Pinocchio.")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("paper", help="reproduce the paper's two-link case study")
    p.add_argument("--out", default="out/paper", help="output directory (default: out/paper)")
    p.add_argument("--control-period", type=float, default=None, metavar="DT",
                   help="sampled-data control at period DT [s] (default: continuous time)")  # fmt: skip
    p.add_argument("--duration", type=float, default=None, metavar="T", help="simulated time [s] (default: 10)")
    p.add_argument("--html", default=None, metavar="FILE",
                   help="also write an animated, self-contained Meshcat HTML view of the robust run")  # fmt: skip
    p.add_argument("--view", action="store_true",
                   help="replay the robust run in a live Meshcat viewer on 127.0.0.1 (needs meshcat)")  # fmt: skip
    p.set_defaults(func=cmd_paper)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except RobustTSError as exc:
        print(f"robust-ts: error: {exc}", file=sys.stderr)
        return 2
    except ImportError as exc:  # an optional dependency (meshcat) is missing; the message says what to install
        print(f"robust-ts: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
