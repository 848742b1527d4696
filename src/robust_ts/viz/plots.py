"""Matplotlib figures of a run, one function per figure.

Each function takes ``ax=None`` (a new figure is made) and returns what it drew.
Matplotlib is imported lazily, so importing robust_ts does not need a display.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from robust_ts.simulation.result import Result

if TYPE_CHECKING:
    from matplotlib.axes import Axes


def _axes(ax: Axes | None, figsize: tuple[float, float] = (7.0, 3.2)) -> Axes:
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    _, new = plt.subplots(figsize=figsize, layout="constrained")
    return new


def _label(i: int, labels: tuple[str, ...] | None) -> str:
    return labels[i] if labels and i < len(labels) else f"X{i + 1}"


def plot_tracking(result: Result, i: int = 0, ax: Axes | None = None, *, labels: tuple[str, ...] | None = None) -> Axes:
    """Desired and actual task coordinate ``X_i`` over time (paper Figs 2–3)."""
    ax = _axes(ax)
    name = _label(i, labels)
    ax.plot(result.t, result.x_des[:, i], "k--", lw=1.2, label=f"desired {name}")
    ax.plot(result.t, result.x[:, i], "C0", lw=1.5, label=f"actual {name}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{name} [m]")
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
) -> Axes:
    """Tracking error ``e_i = X_{d,i} − X_i`` over time (paper Figs 4–5), optionally beside a baseline."""
    ax = _axes(ax)
    name = _label(i, labels)
    y = np.abs(result.e[:, i]) if log else result.e[:, i]
    ax.plot(result.t, y * 1e3, "C0", lw=1.5, label=f"robust e_{name}")
    if baseline is not None:
        yb = np.abs(baseline.e[:, i]) if log else baseline.e[:, i]
        ax.plot(baseline.t, yb * 1e3, "C3", lw=1.2, label=f"{baseline_label} e_{name}")
    if log:
        ax.set_yscale("log")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{'|e|' if log else 'e'} {name} [mm]")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return ax


def plot_error_comparison(results: dict[str, Result], ax: Axes | None = None) -> Axes:
    """‖e(t)‖ of several runs (e.g. robust vs baselines) on one log axis."""
    ax = _axes(ax)
    for k, (name, res) in enumerate(results.items()):
        ax.semilogy(res.t, np.maximum(res.error_norm, 1e-6) * 1e3, f"C{k}", lw=1.3, label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("‖e‖ [mm]")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3, which="both")
    return ax


def plot_torques(result: Result, ax: Axes | None = None) -> Axes:
    """Joint torques τ(t)."""
    ax = _axes(ax)
    for j in range(result.tau.shape[1]):
        ax.plot(result.t, result.tau[:, j], f"C{j}", lw=1.0, label=f"τ{j + 1}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("τ [N·m]")
    ax.legend(loc="best", fontsize=8, ncol=min(4, result.tau.shape[1]))
    ax.grid(alpha=0.3)
    return ax


def plot_lyapunov(result: Result, ax: Axes | None = None) -> Axes:
    """``V̇`` against its bound ``−α(K‖e‖² + ‖r‖²) + εφ`` (Eq. 47), and V on a twin axis."""
    if result.dV is None or result.V is None or result.dV_bound is None:
        raise ValueError("result has no Lyapunov analysis")
    ax = _axes(ax)
    ax.plot(result.t, result.dV, "C0", lw=1.2, label="dV/dt (true plant)")
    ax.plot(result.t, result.dV_bound, "C3--", lw=1.2, label="−α(K‖e‖²+‖r‖²)+εφ")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("dV/dt")
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.grid(alpha=0.3)
    twin = ax.twinx()
    twin.semilogy(result.t, np.maximum(result.V, 1e-16), "C2", lw=1.0, label="V")
    twin.set_ylabel("V")
    lines = ax.get_lines() + twin.get_lines()
    ax.legend(lines, [str(ln.get_label()) for ln in lines], loc="best", fontsize=8)
    return ax


def plot_uncertainty(result: Result, ax: Axes | None = None) -> Axes:
    """True ‖ΔA‖ (Eq. 23) against the bound ρ(Z, t) the controller used."""
    if result.delta_A is None:
        raise ValueError("result has no ΔA analysis")
    ax = _axes(ax)
    ax.semilogy(result.t, np.maximum(result.delta_A, 1e-12), "C0", lw=1.2, label="‖ΔA‖ (true)")
    if result.rho is not None and np.any(result.rho > 0):
        ax.semilogy(result.t, result.rho, "C3--", lw=1.2, label="ρ(Z, t)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("[N]")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3, which="both")
    return ax


def plot_path(result: Result, axes: tuple[int, int] = (0, 1), ax: Axes | None = None, *, baseline: Result | None = None,
              labels: tuple[str, ...] | None = None, baseline_label: str = "ρ = 0") -> Axes:  # fmt: skip
    """The path in the task plane: desired vs actual (and a baseline)."""
    ax = _axes(ax, (4.5, 4.5))
    a, b = axes
    ax.plot(result.x_des[:, a], result.x_des[:, b], "k--", lw=1.2, label="desired")
    ax.plot(result.x[:, a], result.x[:, b], "C0", lw=1.5, label="robust")
    if baseline is not None:
        ax.plot(baseline.x[:, a], baseline.x[:, b], "C3", lw=1.0, label=baseline_label)
    ax.plot(result.x[0, a], result.x[0, b], "ko", ms=4)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(f"{_label(a, labels)} [m]")
    ax.set_ylabel(f"{_label(b, labels)} [m]")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return ax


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
