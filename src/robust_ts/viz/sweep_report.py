"""Matplotlib figures of a sweep table (:func:`robust_ts.analysis.sweep.sweep`), one function per figure.

Each function takes the table and ``ax=None`` (a new figure is made) and
returns what it drew. Several tables can be compared by passing a dict
``{label: table}`` (e.g. fault-free and with faults).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from robust_ts.errors import InvalidArgument
from robust_ts.viz import plots

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

_METRICS = {
    "rms_error": ("RMS task error [mm]", 1e3),
    "max_error": ("max task error [mm]", 1e3),
    "final_error": ("final task error [mm]", 1e3),
    "max_torque": ("max |τ| [N·m]", 1.0),
    "max_delta_A_over_rho": ("max ‖ΔA‖/ρ", 1.0),
}


def target_axes(ax: Axes | None, figsize: tuple[float, float] = (6.0, 3.2)) -> Axes:
    return plots.target_axes(ax, figsize)


def _tables(df: pd.DataFrame | Mapping[str, pd.DataFrame]) -> dict[str, pd.DataFrame]:
    if isinstance(df, Mapping):
        return dict(df)
    return {"": df}


def _column(df: pd.DataFrame, column: str) -> np.ndarray:
    if column not in df.columns:
        raise InvalidArgument(f"`column`: the table has no {column!r}; columns: {', '.join(df.columns)}")
    return df[column].to_numpy(dtype=float)


def plot_distribution(
    df: pd.DataFrame | Mapping[str, pd.DataFrame],
    column: str = "rms_error",
    ax: Axes | None = None,
    *,
    bins: int = 30,
    log: bool = True,
) -> Axes:
    """Histogram of one metric over the samples (log-spaced bins by default).

    Args:
        df: A sweep table, or ``{label: table}`` to overlay several.
        column: The metric (e.g. ``"rms_error"``, ``"max_torque"``).
        ax: Axes to draw in.
        bins: Number of bins.
        log: Log-spaced bins and a log x axis (for positive metrics).
    """
    ax = target_axes(ax)
    tables = _tables(df)
    label, scale = _METRICS.get(column, (column, 1.0))
    values = {k: _column(t, column) * scale for k, t in tables.items()}
    finite = np.concatenate([v[np.isfinite(v)] for v in values.values()])
    if finite.size == 0:
        raise InvalidArgument(f"`column` {column!r} has no finite values")
    lo, hi = float(finite.min()), float(finite.max())
    use_log = log and lo > 0
    if hi <= lo:
        hi = lo * 1.01 + 1e-12
    edges = np.geomspace(lo, hi, bins + 1) if use_log else np.linspace(lo, hi, bins + 1)
    for name, v in values.items():
        n_div = int(np.count_nonzero(~np.isfinite(v)))
        tag = name or "samples"
        ax.hist(
            v[np.isfinite(v)],
            bins=list(edges),
            alpha=0.6,
            label=f"{tag} (n = {v.size})" + (f", {n_div} NaN" if n_div else ""),
        )
    if use_log:
        ax.set_xscale("log")
    ax.set_xlabel(label)
    ax.set_ylabel("samples")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return ax


def plot_error_vs_torque(df: pd.DataFrame | Mapping[str, pd.DataFrame], ax: Axes | None = None) -> Axes:
    """RMS error against peak torque, one dot per sample; diverged samples as crosses."""
    ax = target_axes(ax)
    for i, (name, t) in enumerate(_tables(df).items()):
        div = t["diverged"].to_numpy(dtype=bool)
        x, y = _column(t, "max_torque"), _column(t, "rms_error") * 1e3
        ax.scatter(x[~div], y[~div], s=10, color=f"C{i}", alpha=0.7, label=name or "samples")
        if div.any():
            ax.scatter(x[div], y[div], s=30, color=f"C{i}", marker="x", label=f"{name} diverged".strip())
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("max |τ| [N·m]")
    ax.set_ylabel("RMS task error [mm]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return ax


def plot_coverage(df: pd.DataFrame | Mapping[str, pd.DataFrame], ax: Axes | None = None) -> Axes:
    """Sorted ``max ‖ΔA‖/ρ`` per sample with the bound at 1: the share of samples the bound covers."""
    ax = target_axes(ax)
    for i, (name, t) in enumerate(_tables(df).items()):
        r = np.sort(_column(t, "max_delta_A_over_rho"))
        share = np.arange(1, r.size + 1) / max(r.size, 1)
        covered = float(np.mean(r <= 1.0)) if r.size else float("nan")
        ax.step(r, share, where="post", color=f"C{i}", label=f"{name or 'samples'}: {covered:.1%} with ‖ΔA‖ ≤ ρ")
    ax.axvline(1.0, color="k", ls="--", lw=1, label="ρ (the bound)")
    ax.set_xlabel("max over the run of ‖ΔA‖/ρ")
    ax.set_ylabel("share of samples ≤ x")
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    return ax


def worst_samples(df: pd.DataFrame, column: str = "rms_error", k: int = 5) -> pd.DataFrame:
    """The ``k`` samples with the largest ``column`` (diverged samples first)."""
    _column(df, column)
    order = df.assign(_div=df["diverged"].astype(bool)).sort_values(["_div", column], ascending=False)
    return order.drop(columns="_div").head(k)


def plot_worst(
    df: pd.DataFrame, column: str = "rms_error", k: int = 5, ax: Axes | None = None, *, params: tuple[str, ...] = ()
) -> Axes:
    """Bar chart of the ``k`` worst samples by ``column``, labelled with their sample number and parameters.

    Args:
        df: A sweep table.
        column: The metric ranking the samples.
        k: How many.
        ax: Axes to draw in.
        params: Parameter columns to print on each bar (default the mass factors).
    """
    ax = target_axes(ax)
    worst = worst_samples(df, column, k)
    label, scale = _METRICS.get(column, (column, 1.0))
    params = params or tuple(c for c in df.columns if c.startswith("mass_scale_"))
    names = []
    for _, row in worst.iterrows():
        extra = ", ".join(f"{p.replace('mass_scale_', 's')}={row[p]:.2f}" for p in params)
        names.append(
            f"#{int(row['sample'])}" + (" (diverged)" if row["diverged"] else "") + (f"\n{extra}" if extra else "")
        )
    y = np.arange(len(worst))
    ax.barh(y, worst[column].to_numpy(dtype=float) * scale, color=["C3" if d else "C0" for d in worst["diverged"]])
    ax.set_yticks(y, names, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel(label)
    ax.set_title(f"worst {len(worst)} samples by {column}", fontsize=9)
    ax.grid(alpha=0.3, axis="x")
    return ax


def sweep_report(df: pd.DataFrame | Mapping[str, pd.DataFrame]) -> tuple[Figure, Any]:
    """One figure with the error and torque distributions, the coverage and the worst samples.

    Returns:
        ``(figure, axes)``; ``axes`` is the 2 × 2 array of axes.
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7), layout="constrained")
    plot_distribution(df, "rms_error", ax=axes[0, 0])
    plot_distribution(df, "max_torque", ax=axes[0, 1])
    plot_coverage(df, ax=axes[1, 0])
    first = next(iter(_tables(df).values()))
    plot_worst(first, "rms_error", ax=axes[1, 1])
    return fig, axes
