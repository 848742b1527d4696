"""Matplotlib figures of a run, one function per figure, made to be read at a glance.

Each function takes ``ax=None`` (a new figure is made) and returns what it drew,
with a title (``run=`` names the run and controller, e.g. ``"paper_two_link · robust"``).
Position rows are in [mm], orientation rows of a pose task in [mrad]: those rows are
``L·rad`` (``L`` = ``rotation_scale``), so they are divided by ``L`` (pass
``rotation_scale=``). Torque axes are scaled by the steady part of the run (1st–99th
percentile after :data:`STEADY_AFTER`), the start spike marked with its value.
Several runs are told apart by line style as well as colour.
Matplotlib is imported lazily, so importing robust_ts does not need a display.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from robust_ts.simulation.result import Result

if TYPE_CHECKING:
    from matplotlib.axes import Axes


def target_axes(ax: Axes | None, figsize: tuple[float, float] = (7.0, 3.2)) -> Axes:
    """``ax`` if given, else the axes of a new figure of ``figsize`` inches (constrained layout)."""
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    _, new = plt.subplots(figsize=figsize, layout="constrained")
    return new


#: Time [s] after which a run counts as steady, for the torque axis limits.
STEADY_AFTER = 0.1

#: Line styles (style, width) for several runs on one axes, in order: distinguishable without colour.
RUN_STYLES: tuple[tuple[Any, float], ...] = (("-", 1.6), ("--", 1.6), (":", 2.2), ("-.", 1.3), ((0, (5, 1, 1, 1)), 1.3))

_ROTATION_ROWS = ("rx", "ry", "rz")


def _label(i: int, labels: tuple[str, ...] | None) -> str:
    return labels[i] if labels and i < len(labels) else f"X{i + 1}"


def _title(ax: Axes, what: str, run: str | None) -> None:
    ax.set_title(f"{what} · {run}" if run else what, fontsize=10)


def row_scale(name: str, rotation_scale: float | None) -> tuple[float, str]:
    """Factor and unit that put a task row's error in [mm] (position) or [mrad] (orientation).

    Orientation rows (``rx``, ``ry``, ``rz``) of a :class:`~robust_ts.tasks.PoseTask` are
    ``L·log3`` in [m·rad]-like units; dividing by ``L`` = ``rotation_scale`` gives [rad].
    """
    if name in _ROTATION_ROWS:
        return 1e3 / (rotation_scale if rotation_scale else 1.0), "mrad"
    return 1e3, "mm"


def plot_tracking(
    result: Result,
    i: int = 0,
    ax: Axes | None = None,
    *,
    labels: tuple[str, ...] | None = None,
    run: str | None = None,
    rotation_scale: float | None = None,
) -> Axes:
    """Desired and actual task coordinate ``X_i`` over time (paper Figs 2–3); orientation rows in [rad]."""
    ax = target_axes(ax)
    name = _label(i, labels)
    k, unit = (1.0, "m") if name not in _ROTATION_ROWS else (1.0 / (rotation_scale or 1.0), "rad")
    ax.plot(result.t, result.x_des[:, i] * k, "k--", lw=1.2, label=f"desired {name}")
    ax.plot(result.t, result.x[:, i] * k, "C0", lw=1.5, label=f"actual {name}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{name} [{unit}]")
    _title(ax, f"{name}: desired and actual", run)
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return ax


def plot_error(
    result: Result,
    i: int = 0,
    ax: Axes | None = None,
    *,
    labels: tuple[str, ...] | None = None,
    baseline: Result | None = None,
    log: bool = False,
    baseline_label: str = "ρ = 0",
    run: str | None = None,
    label: str = "robust",
    rotation_scale: float | None = None,
) -> Axes:
    """Tracking error ``e_i = X_{d,i} − X_i`` over time (paper Figs 4–5), optionally beside a baseline.

    Position rows in [mm], orientation rows in [mrad] (see :func:`row_scale`).
    """
    ax = target_axes(ax)
    name = _label(i, labels)
    k, unit = row_scale(name, rotation_scale)
    y = np.abs(result.e[:, i]) if log else result.e[:, i]
    ax.plot(result.t, y * k, "C0", ls=RUN_STYLES[0][0], lw=RUN_STYLES[0][1], label=f"{label} e_{name}")
    if baseline is not None:
        yb = np.abs(baseline.e[:, i]) if log else baseline.e[:, i]
        ax.plot(baseline.t, yb * k, "C3", ls=RUN_STYLES[1][0], lw=RUN_STYLES[1][1], label=f"{baseline_label} e_{name}")
    if log:
        ax.set_yscale("log")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{'|e|' if log else 'e'} {name} [{unit}]")
    _title(ax, f"tracking error {name}" + (f", {label} vs {baseline_label}" if baseline is not None else ""), run)
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return ax


def plot_error_comparison(results: dict[str, Result], ax: Axes | None = None, *, run: str | None = None) -> Axes:
    """‖e(t)‖ of several runs (e.g. robust vs baselines) on one log axis, each with its own line style.

    Later runs are drawn over earlier ones with styles that leave gaps (dashed, dotted),
    so two runs that nearly coincide (computed torque and OSC) both stay visible.
    """
    ax = target_axes(ax)
    for k, (name, res) in enumerate(results.items()):
        ls, lw = RUN_STYLES[k % len(RUN_STYLES)]
        ax.semilogy(res.t, np.maximum(res.error_norm, 1e-6) * 1e3, color=f"C{k}", ls=ls, lw=lw, label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("‖e‖ [mm]")
    _title(ax, "task error norm: " + " vs ".join(results), run)
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3, which="both")
    return ax


def steady_limits(t: np.ndarray, y: np.ndarray, after: float = STEADY_AFTER) -> tuple[float, float]:
    """Axis limits from the 1st–99th percentile of ``y`` after ``t = after`` (with a 15 % margin)."""
    steady = y[t > after] if np.any(t > after) else y
    lo, hi = np.percentile(steady, [1.0, 99.0]) if steady.size else (-1.0, 1.0)
    pad = 0.15 * max(hi - lo, 1e-9)
    return float(lo - pad), float(hi + pad)


def plot_torques(result: Result, ax: Axes | None = None, *, run: str | None = None) -> Axes:
    """Joint torques τ(t), the axis set by the steady part, the start spike marked with its value.

    The limits come from :func:`steady_limits`; if the run's peak ``|τ|`` lies outside
    them it is annotated (value, joint and time) at the edge it leaves by.
    """
    ax = target_axes(ax)
    n = result.tau.shape[1]
    for j in range(n):
        ls, lw = RUN_STYLES[j % len(RUN_STYLES)]
        ax.plot(result.t, result.tau[:, j], color=f"C{j}", ls=ls, lw=lw * 0.7, label=f"τ{j + 1}")
    lo, hi = steady_limits(result.t, result.tau)
    ax.set_ylim(lo, hi)
    k, j = (int(a) for a in np.unravel_index(int(np.argmax(np.abs(result.tau))), result.tau.shape))
    peak, tp = float(result.tau[k, j]), float(result.t[k])
    if not lo <= peak <= hi:
        edge = hi if peak > hi else lo
        ax.annotate(
            f"peak τ{j + 1} = {peak:.0f} N·m at t = {tp:.3f} s (off scale)",
            xy=(tp, edge), xytext=(0.25, 0.9 if peak > hi else 0.1), textcoords="axes fraction",
            arrowprops={"arrowstyle": "->", "color": "k", "lw": 0.8}, fontsize=8, va="center",
            bbox={"boxstyle": "round", "fc": "w", "ec": "0.6"},
        )  # fmt: skip
    ax.set_xlabel("t [s]")
    ax.set_ylabel("τ [N·m]")
    ax.legend(loc="lower right", fontsize=8, ncol=min(4, n))
    ax.grid(alpha=0.3)
    _title(ax, f"joint torques (axis: steady part after {STEADY_AFTER:g} s)", run)
    return ax


def plot_lyapunov(result: Result, ax: Axes | None = None, *, run: str | None = None) -> Axes:
    """The Lyapunov check as a gap: ``bound − V̇ ≥ 0`` with ``bound = −α(K‖e‖² + ‖r‖²) + εφ`` (Eq. 47).

    ``V = ½K‖e‖² + ½‖r‖²`` is in [m²/s²] for position tasks, so the gap is in [m²/s³].
    On a log axis; samples where the gap is negative (the bound violated) are marked in red,
    and the smallest gap is given in the legend.
    """
    if result.dV is None or result.V is None or result.dV_bound is None:
        raise ValueError("result has no Lyapunov analysis")
    ax = target_axes(ax)
    gap = result.dV_bound - result.dV
    ax.semilogy(result.t, np.maximum(gap, 1e-12), "C0", lw=1.3, label=f"bound − dV/dt (min {gap.min():.3g})")
    bad = gap < 0
    if np.any(bad):
        ax.semilogy(result.t[bad], np.full(int(bad.sum()), 1e-12), "rx", ms=4, label=f"violated at {bad.sum()} samples")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("bound − dV/dt [m²/s³]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="best", fontsize=8)
    _title(ax, "Lyapunov bound (Eq. 47): the gap must stay ≥ 0", run)
    return ax


def plot_uncertainty(result: Result, ax: Axes | None = None, *, run: str | None = None) -> Axes:
    """True ‖ΔA‖ (Eq. 23) against the bound ρ(Z, t) the controller used."""
    if result.delta_A is None:
        raise ValueError("result has no ΔA analysis")
    ax = target_axes(ax)
    ax.semilogy(result.t, np.maximum(result.delta_A, 1e-12), "C0", lw=1.2, label="‖ΔA‖ (true)")
    if result.rho is not None and np.any(result.rho > 0):
        ax.semilogy(result.t, result.rho, "C3--", lw=1.2, label="ρ(Z, t)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("‖ΔA‖ and ρ, task-space force [N]")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3, which="both")
    _title(ax, "lumped uncertainty ‖ΔA‖ (Eq. 23) against its bound ρ", run)
    return ax


def plot_path(
    result: Result,
    axes: tuple[int, int] = (0, 1),
    ax: Axes | None = None,
    *,
    baseline: Result | None = None,
    labels: tuple[str, ...] | None = None,
    baseline_label: str = "ρ = 0",
    run: str | None = None,
) -> Axes:
    """The path in the task plane: desired vs actual (and a baseline)."""
    ax = target_axes(ax, (4.5, 4.5))
    a, b = axes
    ax.plot(result.x_des[:, a], result.x_des[:, b], "k--", lw=1.2, label="desired")
    ax.plot(result.x[:, a], result.x[:, b], "C0", lw=1.5, label="robust")
    if baseline is not None:
        ax.plot(baseline.x[:, a], baseline.x[:, b], "C3", ls=RUN_STYLES[1][0], lw=1.2, label=baseline_label)
    ax.plot(result.x[0, a], result.x[0, b], "ko", ms=4)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(f"{_label(a, labels)} [m]")
    ax.set_ylabel(f"{_label(b, labels)} [m]")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    _title(ax, "path in the task plane", run)
    return ax


def plot_task_errors(
    result: Result,
    labels: tuple[str, ...],
    *,
    baseline: Result | None = None,
    baseline_label: str = "computed torque",
    label: str = "robust",
    run: str | None = None,
    rotation_scale: float | None = None,
) -> list[Axes]:
    """Every task row's error in one figure, one axes per row: position in [mm], orientation in [mrad]."""
    import matplotlib.pyplot as plt

    m = result.e.shape[1]
    fig, axes = plt.subplots(m, 1, figsize=(7.0, 1.6 * m + 0.6), sharex=True, layout="constrained", squeeze=False)
    out = []
    for i in range(m):
        ax = plot_error(result, i, axes[i, 0], labels=labels, baseline=baseline, baseline_label=baseline_label,
                        label=label, rotation_scale=rotation_scale)  # fmt: skip
        if i < m - 1:
            ax.set_xlabel("")
        legend = ax.get_legend()
        if i > 0 and legend is not None:
            legend.remove()
        out.append(ax)
    fig.suptitle(f"tracking error, every task row · {run}" if run else "tracking error, every task row", fontsize=10)
    return out


def save(ax: Axes, path: str | Path, dpi: int = 120) -> Path:
    """Save the figure holding ``ax`` and close it."""
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = ax.get_figure(root=True)
    if fig is None:
        raise ValueError("`ax` belongs to no figure")
    fig.savefig(path, dpi=dpi)
    plt.close(fig)  # type: ignore[arg-type]
    return path
