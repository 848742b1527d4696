"""Numbers that summarise a run: errors, settling, effort and the paper's inequalities."""

from __future__ import annotations

from typing import Any

import numpy as np

from robust_ts.simulation.health import assess, lyapunov_mask, one_line, status
from robust_ts.simulation.health import lyapunov_violations as lyapunov_violations  # lives with the run checks
from robust_ts.simulation.result import Result


def settling_time(t: np.ndarray, error: np.ndarray, threshold: float) -> float | None:
    """First time after which ``|error|`` stays below ``threshold`` to the end.

    ``error`` is ``(N,)`` (one coordinate or a norm). Returns ``None`` if the
    last sample is not below the threshold.
    """
    above = np.nonzero(np.abs(error) >= threshold)[0]
    if above.size == 0:
        return float(t[0])
    if above[-1] == len(t) - 1:
        return None
    return float(t[above[-1] + 1])


def rms(x: np.ndarray, axis: int = 0) -> np.ndarray:
    """Root mean square along ``axis``."""
    return np.sqrt(np.mean(np.square(x), axis=axis))


def window(result: Result, t_from: float = 0.0, t_to: float | None = None) -> np.ndarray:
    """Boolean mask of the samples with ``t_from ≤ t ≤ t_to``."""
    t_to = result.t[-1] if t_to is None else t_to
    return (result.t >= t_from - 1e-12) & (result.t <= t_to + 1e-12)


def torque_total_variation(result: Result) -> float:
    r"""Torque total variation per second, ``Σ_k ‖τ_{k+1} − τ_k‖₁ / T`` in [N·m/s].

    Smooth control keeps it near the torque's own bandwidth × amplitude;
    chattering (τ flipping between extremes each sample) makes it huge.
    """
    span = float(result.t[-1] - result.t[0]) if len(result) > 1 else 0.0
    if span <= 0.0:
        return 0.0
    return float(np.sum(np.abs(np.diff(result.tau, axis=0))) / span)


def high_frequency_share(result: Result, cutoff: float | None = None, t_from: float = 0.0) -> float:
    """Share of the torque's (mean-removed) energy above ``cutoff`` [Hz], from ``t_from`` [s] on.

    The default cutoff is a tenth of the control rate (of the sample rate in
    continuous time). Uses the periodogram of each joint's torque, summed. A
    start-up transient (a torque step at t = 0) is broadband too: skip it with
    ``t_from`` to see only sustained chattering.
    """
    keep = result.t >= t_from - 1e-12
    if np.count_nonzero(keep) < 4:
        return 0.0
    dt_s = float(result.t[1] - result.t[0])
    period = result.meta.get("control_period") or dt_s
    cutoff = 0.1 / period if cutoff is None else cutoff
    tau = result.tau[keep] - result.tau[keep].mean(axis=0)
    power = np.abs(np.fft.rfft(tau, axis=0)) ** 2
    freqs = np.fft.rfftfreq(tau.shape[0], dt_s)
    total = float(power[1:].sum())
    return float(power[freqs > cutoff].sum() / total) if total > 0 else 0.0


def task_errors(result: Result, t_from: float = 0.0) -> dict[str, float | None]:
    r"""RMS and max of the position and orientation error norms from ``t_from`` on.

    Position rows give ``‖e_p‖`` in [m]; rotation rows (of a
    :class:`~robust_ts.tasks.PoseTask`) give ``‖e_R‖ / L`` in [rad] (``L`` its
    ``rotation_scale``). Rows are read from ``result.meta`` (written by
    :func:`~robust_ts.simulation.simulate.simulate`); without it every row is a position.

    Returns:
        ``rms_position``, ``max_position`` [m], ``rms_orientation``,
        ``max_orientation`` [rad] (``None`` when the task has no such rows).
    """
    mask = window(result, t_from)
    e = result.e[mask]
    m = e.shape[1]
    pos = result.meta.get("position_rows", list(range(m)))
    rot = result.meta.get("rotation_rows", [])
    scale = float(result.meta.get("rotation_scale", 1.0))
    out: dict[str, float | None] = {"t_from": float(t_from)}
    for name, rows, unit_scale in (("position", pos, 1.0), ("orientation", rot, 1.0 / scale)):
        if len(rows) == 0 or e.shape[0] == 0:
            out[f"rms_{name}"] = out[f"max_{name}"] = None
            continue
        norm = np.linalg.norm(e[:, rows], axis=1) * unit_scale
        out[f"rms_{name}"] = float(np.sqrt(np.mean(norm**2)))
        out[f"max_{name}"] = float(np.max(norm))
    return out


def limit_report(result: Result) -> dict[str, Any]:
    """Saturation share and joint position / velocity limit excursions of a run.

    Returns:
        ``saturation_share`` (per joint, share of samples clipped; ``None``
        without saturation), ``velocity_limit_share`` (per joint, share of
        samples with ``|q̇| > limit``), ``max_velocity_ratio`` (max ``|q̇|/limit``),
        ``position_limit_share`` (per joint, share outside ``[lower, upper]``;
        only when nq = nv).
    """
    out: dict[str, Any] = {}
    n = max(len(result), 1)
    out["saturation_share"] = (
        None if result.saturated is None else [float(x) for x in np.count_nonzero(result.saturated, axis=0) / n]
    )
    vlim = np.asarray(result.meta.get("velocity_limit", []), float)
    if vlim.size == result.v.shape[1] and len(result):
        ok = np.isfinite(vlim) & (vlim > 0)
        ratio = np.where(ok, np.abs(result.v) / np.where(ok, vlim, 1.0), 0.0)
        out["velocity_limit_share"] = [float(x) for x in np.count_nonzero(ratio > 1.0, axis=0) / n]
        out["max_velocity_ratio"] = float(np.max(ratio))
    lo = np.asarray(result.meta.get("position_lower", []), float)
    hi = np.asarray(result.meta.get("position_upper", []), float)
    if lo.size == result.q.shape[1] and len(result):
        outside = (result.q < lo - 1e-9) | (result.q > hi + 1e-9)
        out["position_limit_share"] = [float(x) for x in np.count_nonzero(outside, axis=0) / n]
    return out


def run_limits(result: Result, limits: Any = None) -> Any:
    """The :class:`~robust_ts.control.limits.JointLimits` a run is judged against: ``limits`` (a ``JointLimits`` or
    its :meth:`~robust_ts.control.limits.JointLimits.as_dict`), else a constrained controller's (``meta["limits"]``),
    else ``None``."""
    from robust_ts.control.limits import JointLimits

    if isinstance(limits, JointLimits):
        return limits
    if limits is not None:
        return JointLimits.from_dict(limits)
    if "limits" in result.meta:
        return JointLimits.from_dict(result.meta["limits"])
    return None


def limit_violations(result: Result, limits: Any = None) -> dict[str, int] | None:
    """Samples that broke each limit (:meth:`~robust_ts.control.limits.JointLimits.violations`: torque, torque rate,
    joint position, joint velocity) against :func:`run_limits`; ``None`` when the run has none."""
    lim = run_limits(result, limits)
    if lim is None or len(result) == 0:
        return None
    return lim.violations(result.t, result.q, result.v, result.tau)


def constraint_report(result: Result) -> dict[str, Any] | None:
    """What a constrained controller's limits did over a run, and the certificate split by them.

    Returns ``None`` for a run without limits, else:

    - ``active_fraction``: the share of samples with some constraint active (their torque is not the law's:
      :attr:`~robust_ts.simulation.result.Result.constrained`); ``active_fraction_by_kind`` by
      :class:`~robust_ts.kernels.limit_layout.LimitBit` (torque, rate, position, velocity, viability, relaxed) and
      ``active_fraction_by_joint``;
    - ``lyapunov_held_unconstrained``: whether ``V̇ ≤ −α(K‖e‖² + ‖r‖²) + εφ`` (Eq. 47) held at every sample with no
      constraint active (the damped samples near a singularity excepted, as in the run's status); it must, since
      there the torque is the law's; ``lyapunov_failures_unconstrained`` the count (``None`` without the analysis);
    - ``lyapunov_failures_constrained``: the samples with a constraint active where it failed, and
      ``lyapunov_failure_spans`` (``[t_first, t_last]`` of each run of them), ``lyapunov_failure_kinds`` (the
      constraints active there);
    - ``rho_failures_unconstrained``, ``rho_failures_constrained``: likewise for ``‖ΔA‖ ≤ ρ``.
    """
    from robust_ts.control.limits import describe_bits
    from robust_ts.kernels.limit_layout import LimitBit
    from robust_ts.simulation.health import _damped, _spans

    if result.limits_active is None:
        return None
    active = np.asarray(result.limits_active, dtype=np.int64)
    n = max(len(result), 1)
    limited = result.constrained
    assert limited is not None  # limits_active is set
    names = result.meta.get("limits", {}).get("joints") or [f"joint {j + 1}" for j in range(active.shape[1])]
    by_kind = {b.name.lower(): float(np.count_nonzero(np.any(active & b, axis=1)) / n) for b in LimitBit}
    by_joint = {str(names[j]): float(np.count_nonzero(active[:, j]) / n) for j in range(active.shape[1])}
    out: dict[str, Any] = {
        "active_fraction": float(np.count_nonzero(limited) / n),
        "active_fraction_by_kind": by_kind,
        "active_fraction_by_joint": by_joint,
    }
    damped = _damped(result)
    out["lyapunov_held_unconstrained"] = None
    if result.dV is not None and result.dV_bound is not None and np.all(np.isfinite(result.dV_bound)):
        bad = lyapunov_mask(result) & ~damped
        free, bound = bad & ~limited, bad & limited
        out["lyapunov_failures_unconstrained"] = int(np.count_nonzero(free))
        out["lyapunov_held_unconstrained"] = not bool(np.any(free))
        out["lyapunov_failures_constrained"] = int(np.count_nonzero(bound))
        out["lyapunov_failure_spans"] = [list(span) for span in _spans(result.t, bound)]
        out["lyapunov_failure_kinds"] = describe_bits(int(np.bitwise_or.reduce(active[bound], axis=None))
                                                      if np.any(bound) else 0)  # fmt: skip
    if result.delta_A is not None and result.rho is not None and np.any(result.rho > 0):
        bad = ~(result.rho - result.delta_A >= 0) & ~damped
        out["rho_failures_unconstrained"] = int(np.count_nonzero(bad & ~limited))
        out["rho_failures_constrained"] = int(np.count_nonzero(bad & limited))
    return out


def limits_summary(result: Result, limits: Any = None, t_from: float = 1.0) -> dict[str, Any] | None:
    """The flat numbers of a run under limits (``None`` without any): ``rms_position_error_mm`` and
    ``rms_orientation_error_mrad`` after ``t_from``, the four violation counts (:func:`limit_violations`),
    ``constraint_active_fraction`` (0 for a run without constrained steps) and ``certificate_held_unconstrained``
    (Eq. 47 at every sample with no constraint active; ``None`` without the analysis)."""
    violations = limit_violations(result, limits)
    if violations is None:
        return None
    errors = task_errors(result, min(t_from, float(result.t[-1])) if len(result) else 0.0)
    report = constraint_report(result)
    held: bool | None = None
    if report is not None:
        held = report["lyapunov_held_unconstrained"]
    elif result.dV is not None and result.dV_bound is not None and np.all(np.isfinite(result.dV_bound)):
        from robust_ts.simulation.health import _damped

        held = not bool(np.any(lyapunov_mask(result) & ~_damped(result)))  # no limits inside the law: every sample
    pos, rot = errors.get("rms_position"), errors.get("rms_orientation")
    return {
        "rms_position_error_mm": None if pos is None else 1e3 * pos,
        "rms_orientation_error_mrad": None if rot is None else 1e3 * rot,
        **violations,
        "constraint_active_fraction": 0.0 if report is None else report["active_fraction"],
        "certificate_held_unconstrained": held,
    }


def summary(result: Result, *, thresholds: tuple[float, ...] = (1e-2, 1e-3), tail: float = 5.0,
            limits: Any = None) -> dict[str, Any]:  # fmt: skip
    """A JSON-ready summary: settling times, RMS / max errors, torque and the paper's inequalities.

    ``status`` is ``"ok"``, ``"failed"`` (the run finished but left the workspace, broke its certified bound or
    saturated most of the time) or ``"diverged"`` (:mod:`robust_ts.simulation.health`); ``reasons`` lists the
    failures (``code``, ``message``, ``fix``), ``notes`` what is worth knowing but not a failure (a singular
    passage), ``reason`` the failures as one line with the likely fix (empty when ok).

    Args:
        result: A simulation result.
        thresholds: Error levels in [m] for the settling times.
        tail: Length in [s] of the final window for the tail RMS (``tail_window`` says what it covered:
            the whole run when that is shorter). Rows are in task units (rotation rows of a pose task in
            ``L·rad``, ``rotation_rows`` and ``rotation_scale`` say which and ``L``).
        limits: The :class:`~robust_ts.control.limits.JointLimits` to judge the run against (default: a
            constrained controller's own). With limits, the summary has :func:`limits_summary`'s keys at its top
            level and ``constraints`` (:func:`constraint_report`, for a constrained controller).
    """
    t, e = result.t, result.e
    m = e.shape[1]
    names = [f"X{i + 1}" for i in range(m)]
    out: dict[str, Any] = {
        "duration": float(t[-1]) if len(t) else 0.0,
        "samples": len(result),
        "status": "ok",
        "mode": result.meta.get("mode"),
        "control_period": result.meta.get("control_period"),
    }
    settle: dict[str, dict[str, float | None]] = {}
    for thr in thresholds:
        key = f"{thr * 1e3:g}mm" if thr < 1e-2 else f"{thr * 1e2:g}cm"
        settle[key] = {n: settling_time(t, e[:, i], thr) for i, n in enumerate(names)}
        settle[key]["norm"] = settling_time(t, result.error_norm, thr)
    out["settling_time"] = settle
    tail_mask = window(result, t[-1] - tail) if len(t) else np.zeros(0, bool)
    out["rms_error"] = {n: float(v) for n, v in zip(names, rms(e))}
    out["max_error"] = {n: float(v) for n, v in zip(names, np.max(np.abs(e), axis=0))}
    out[f"rms_error_last_{tail:g}s"] = {n: float(v) for n, v in zip(names, rms(e[tail_mask]))}
    out["tail_window"] = float(min(tail, t[-1] - t[0])) if len(t) else 0.0  # what "last 5 s" really covers
    out["final_error"] = {n: float(v) for n, v in zip(names, e[-1])}
    out["max_torque"] = [float(v) for v in np.max(np.abs(result.tau), axis=0)]
    out["torque_total_variation_per_s"] = torque_total_variation(result)
    out["torque_high_frequency_share"] = high_frequency_share(result)
    out["torque_high_frequency_share_after_1s"] = high_frequency_share(result, t_from=1.0)
    if result.dV is not None and result.dV_bound is not None and np.all(np.isfinite(result.dV_bound)):
        out["lyapunov_violations"] = lyapunov_violations(result)
        out["lyapunov_holds"] = out["lyapunov_violations"] == 0
        out["min_lyapunov_margin"] = float(np.min(result.dV_bound - result.dV))
    rho = result.rho
    has_rho = rho is not None and bool(np.all(np.isfinite(rho))) and bool(np.any(rho > 0))
    if result.delta_A is not None and rho is not None and has_rho:
        gap = rho - result.delta_A
        out["min_rho_minus_delta_A"] = float(np.min(gap))
        out["max_delta_A_over_rho"] = float(np.max(result.delta_A / np.maximum(rho, 1e-300)))
        out["rho_bound_holds"] = bool(np.all(gap >= 0))
    A_up, A_lo, e_max, e_min = result.A_upper, result.A_lower, result.eig_max, result.eig_min
    if A_up is not None and A_lo is not None and e_max is not None and e_min is not None and np.all(np.isfinite(A_up)):
        out["eigen_bounds_hold"] = bool(np.all(e_max <= A_up * (1 + 1e-12)) and np.all(e_min >= A_lo * (1 - 1e-12)))
    if result.sigma is not None and np.any(np.isfinite(result.sigma)):
        out["min_sigma"] = float(np.nanmin(result.sigma))
    out["task_labels"] = result.meta.get("task_labels")
    out["rotation_rows"] = result.meta.get("rotation_rows", [])
    out["rotation_scale"] = result.meta.get("rotation_scale", 1.0)
    out["errors_after_1s"] = task_errors(result, min(1.0, float(t[-1]) if len(t) else 0.0))
    out["limits"] = limit_report(result)
    flat = limits_summary(result, limits)
    if flat is not None:
        out.update(flat)
        out["constraints"] = constraint_report(result)
    out["wall_time"] = result.meta.get("wall_time")
    findings = assess(result)
    out["status"] = status(findings)
    out["reasons"] = [f.as_dict() for f in findings if f.failed]
    out["notes"] = [f.as_dict() for f in findings if not f.failed]
    out["reason"] = one_line(findings)
    return out
