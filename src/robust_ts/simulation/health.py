r"""Did a run do its job? The checks behind ``summary(result)["status"]`` and the :class:`RunFailedWarning`.

A finished run *fails* when

- **left_workspace**: the reference leaves the arm's reach. For a chain of revolute joints the frame
  is never farther than ``R = Σ ‖p_{i}‖ + ‖p_f‖`` (joint placements after the first joint, and the
  frame's) from the first joint's origin ``c``; a sample with ``‖x_d − c‖ > R`` on the task's position
  axes (a lower bound of the 3-D distance) cannot be tracked;
- **bound_violated**: a robust law (ρ > 0) whose certificate failed at some sample: ``‖ΔA‖ > ρ``
  (Eq. 23, 27) or ``V̇ > −α(K‖e‖² + ‖r‖²) + εφ`` (Eq. 47) beyond round-off;
- **saturated**: a joint's torque was clipped to its effort limit in more than half of the samples;
- **limits_bind**: a constrained law (``limits=``) whose certificate failed only at samples where a limit was active:
  there the torque is not the law's, and the limits made the inequality unattainable (a failure on a sample with
  no active constraint is a **bound_violated**, as for any law);

and it is **diverged** when the simulation stopped early (``SimulationDiverged``, the partial result).
A run that passed near a singularity (``σ`` below 0.05, or ``J M⁻¹ Jᵀ`` rank deficient where the analysis
used a pseudo-inverse) gets a *note*, not a failure; so does a law with no robust term (**uncertified**:
``ρ = 0`` at every sample, e.g. the paper's ρ = 0 contrast or a baseline), whose error nothing bounds.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from robust_ts.errors import RunFailedWarning

#: A joint saturated in more than this share of the samples fails the run.
SATURATION_SHARE = 0.5
#: σ below this is reported as a singular passage.
SINGULAR_SIGMA = 0.05


@dataclass(frozen=True)
class Finding:
    """One thing a run did wrong (or a note about it).

    Attributes:
        code: ``"diverged"``, ``"left_workspace"``, ``"bound_violated"``, ``"limits_bind"``, ``"saturated"``,
            ``"singular"`` or ``"uncertified"``.
        message: What happened, with the numbers.
        fix: The likely fix.
        failed: Whether it fails the run (notes do not).
    """

    code: str
    message: str
    fix: str
    failed: bool = True

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def lyapunov_violations(result: Any, rtol: float = 1e-7, atol: float = 1e-9) -> int:
    r"""Samples where ``V̇ > −α(K‖e‖² + ‖r‖²) + εφ`` (Eq. 47) beyond round-off.

    The tolerance is ``atol + rtol·(|V̇| + |bound| + εφ)``.
    """
    if result.dV is None or result.dV_bound is None:
        raise ValueError("result has no Lyapunov analysis (simulate a RobustTaskSpaceController)")
    return int(np.count_nonzero(lyapunov_mask(result, rtol, atol)))


def lyapunov_mask(result: Any, rtol: float = 1e-7, atol: float = 1e-9) -> np.ndarray:
    """The samples :func:`lyapunov_violations` counts. ``(N,)`` bool"""
    phi = np.zeros_like(result.dV) if result.phi is None else np.nan_to_num(result.phi)
    scale = np.abs(result.dV) + np.abs(result.dV_bound) + phi
    return np.asarray(result.dV > result.dV_bound + atol + rtol * scale)


def _damped(result: Any) -> np.ndarray:
    """Samples where the law was damped (σ below its ``singular_threshold``) or Φ was singular: the paper's
    certificate assumes a full-rank J and is not claimed there."""
    n = len(result)
    out = np.zeros(n, bool)
    threshold = result.meta.get("singular_threshold")
    if result.sigma is not None and threshold is not None:
        out |= np.nan_to_num(result.sigma, nan=np.inf) < threshold
    if result.eig_min is not None and result.eig_max is not None:
        out |= result.eig_min <= 1e-12 * np.maximum(result.eig_max, 1e-300)
    return out


def assess(result: Any) -> list[Finding]:
    """The findings of a run (failures first, then notes); empty when it did its job."""
    out: list[Finding] = []
    meta = result.meta
    if meta.get("status") not in (None, "ok"):
        out.append(Finding("diverged", str(meta.get("message") or "the simulation stopped early"),
                           _divergence_fix(meta)))  # fmt: skip
    n = len(result)
    if n == 0:
        return out
    out += _workspace(result)
    damped = _damped(result)
    robust = result.rho is not None and bool(np.any(result.rho > 0))
    limited = result.constrained if result.constrained is not None else np.zeros(n, bool)
    rho_at, lyap_at = np.zeros(n, bool), np.zeros(n, bool)  # where the certificate failed with a limit active
    if result.delta_A is not None and result.rho is not None and robust:
        bad = ~(result.rho - result.delta_A >= 0) & ~damped
        rho_at = bad & limited
        k = np.nonzero(bad & ~limited)[0]
        if k.size:
            ratio = result.delta_A[k] / np.maximum(result.rho[k], 1e-300)
            out.append(Finding(
                "bound_violated",
                f"the certified bound failed: ||dA|| > rho at {k.size} of {n} samples{_free(result)} (first at t = "
                f"{result.t[k[0]]:.3g} s, worst ||dA||/rho = {float(np.nanmax(ratio)):.3g})",
                "a rho that covers the uncertainty (DerivedRho from an UncertaintySet, or a larger constant), "
                "or a smaller uncertainty set",
            ))  # fmt: skip
    if result.dV is not None and result.dV_bound is not None and np.all(np.isfinite(result.dV_bound)) and robust:
        bad = lyapunov_mask(result) & ~damped
        lyap_at = bad & limited
        k = np.nonzero(bad & ~limited)[0]
        if k.size:
            out.append(Finding(
                "bound_violated",
                f"the Lyapunov inequality (Eq. 47) failed at {k.size} of {n} samples{_free(result)} (first at t = "
                f"{result.t[k[0]]:.3g} s)",
                "at a control period: build the controller with control_period=dt (boundary-layer floor) or "
                "use a shorter period; else a rho that covers ||dA||",
            ))  # fmt: skip
    if np.any(rho_at | lyap_at):
        out.append(_limits_bind(result, rho_at, lyap_at))
    if result.saturated is not None and result.saturated.size:
        share = np.count_nonzero(result.saturated, axis=0) / n
        j = int(np.argmax(share))
        if share[j] > SATURATION_SHARE:
            out.append(Finding(
                "saturated",
                f"joint {j + 1} was at its effort limit {share[j]:.0%} of the time",
                "softer gains (K, alpha, a smaller rho or larger epsilon), a slower reference, or an arm "
                "with larger effort limits",
            ))  # fmt: skip
    out += _singular(result)
    if result.rho is not None and not robust:
        out.append(Finding(
            "uncertified",
            "no robust term (rho = 0 at every sample): nothing certifies this run, and its tracking error is not "
            "bounded by the paper's Lemma",
            "a rho > 0 that covers the uncertainty (rho='derived', DerivedRho) for a certified run",
            failed=False,
        ))  # fmt: skip
    return out


def _free(result: Any) -> str:
    """`` with no active constraint`` for a constrained run (its failures there are the law's own)."""
    return "" if result.constrained is None else " with no limit active"


def _limits_bind(result: Any, rho_at: np.ndarray, lyap_at: np.ndarray) -> Finding:
    """The certificate failed (``‖ΔA‖ > ρ`` at ``rho_at``, Eq. 47 at ``lyap_at``) only at samples with a limit
    active: the limits made it unattainable there."""
    from robust_ts.control.limits import describe_bits

    failed = rho_at | lyap_at
    k = np.nonzero(failed)[0]
    parts = [
        f"||dA|| <= rho (Eq. 23) at {int(np.count_nonzero(rho_at))}" if np.any(rho_at) else "",
        f"the Lyapunov inequality (Eq. 47) at {int(np.count_nonzero(lyap_at))}" if np.any(lyap_at) else "",
    ]
    what = " and ".join(p for p in parts if p)
    n, active = len(result), np.asarray(result.limits_active)
    names = result.meta.get("limits", {}).get("joints") or [f"joint {j + 1}" for j in range(active.shape[1])]
    joints = np.any(active[k] != 0, axis=0)
    kinds = describe_bits(int(np.bitwise_or.reduce(active[k], axis=None)))
    spans = _spans(result.t, failed)
    shown = ", ".join(f"{a:.3g}–{b:.3g} s" for a, b in spans[:3]) + (", ..." if len(spans) > 3 else "")
    share = float(np.mean(result.constrained))
    return Finding(
        "limits_bind",
        f"the certificate failed because of the limits: {what} of {n} samples failed, each with a limit active "
        f"({', '.join(kinds)} on {', '.join(str(names[j]) for j in np.flatnonzero(joints))}; at {shown}); the "
        f"torque there is the limits', not the law's, and they made the certificate unattainable; it held wherever "
        f"no limit was active. Limits were active at {share:.1%} of the samples",
        "more torque (effort), a slower or smaller path, or softer gains; design_gains(..., limits=) predicts where "
        "the design's effort exceeds them",
    )


def _spans(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """The runs of ``mask`` as ``(t_first, t_last)``."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts, ends = np.r_[idx[0], idx[breaks + 1]], np.r_[idx[breaks], idx[-1]]
    return [(float(t[a]), float(t[b])) for a, b in zip(starts, ends)]


def _divergence_fix(meta: dict[str, Any]) -> str:
    if meta.get("stalled"):
        return "the law is too stiff for the integrator here: a control period (sampled data), softer gains, " \
            "or a larger max_steps / max_wall_time if the run is just long"  # fmt: skip
    return ("softer gains or a control_period= on the controller (boundary-layer floor); a start away from "
            "singular configurations; saturate=True to respect effort limits")  # fmt: skip


def _workspace(result: Any) -> list[Finding]:
    meta = result.meta
    reach, center = meta.get("reach"), meta.get("reach_center")
    axes = meta.get("position_axes")
    rows = meta.get("position_rows")
    if reach is None or center is None or not axes or rows is None or not np.isfinite(reach):
        return []
    if result.x_des.shape[1] == 0:
        return []
    c = np.asarray(center, float)[np.asarray(axes, int)]
    dist = np.linalg.norm(result.x_des[:, np.asarray(rows, int)] - c, axis=1)
    out_of_reach = dist > reach * (1 + 1e-9) + 1e-12
    if not np.any(out_of_reach):
        return []
    k = np.nonzero(out_of_reach)[0]
    return [Finding(
        "left_workspace",
        f"the reference leaves the arm's reach (R = {reach:.3g} m from its first joint) at {k.size / len(result):.0%} "
        f"of the samples, first at t = {result.t[k[0]]:.3g} s, by up to {float(np.max(dist - reach)):.3g} m",
        f"move or shrink the reference so that it stays within {reach:.3g} m of {np.round(c, 3).tolist()}",
    )]  # fmt: skip


def _singular(result: Any) -> list[Finding]:
    notes = []
    sigma = result.sigma
    if sigma is not None and np.any(np.isfinite(sigma)) and np.nanmin(sigma) < SINGULAR_SIGMA:
        low = np.nonzero(sigma < SINGULAR_SIGMA)[0]
        notes.append(f"sigma < {SINGULAR_SIGMA} at {low.size} samples (min {float(np.nanmin(sigma)):.3g}, first at "
                     f"t = {result.t[low[0]]:.3g} s): the law was damped there")  # fmt: skip
    damped = _damped(result)
    if np.any(damped) and result.delta_A is not None and result.rho is not None and np.any(result.rho > 0):
        k = int(np.count_nonzero(damped & ~(result.rho - result.delta_A >= 0)))
        if k:
            notes.append(f"||dA|| > rho at {k} damped samples (the certificate assumes a full-rank J: not claimed)")
    rank = int(result.meta.get("singular_samples", 0) or 0)
    if rank:
        notes.append(f"J M^-1 J^T rank deficient at {rank} samples: dA there used its pseudo-inverse")
    if not notes:
        return []
    return [Finding("singular", "; ".join(notes), "start and move away from singular configurations",
                    failed=False)]  # fmt: skip


def status(findings: list[Finding]) -> str:
    """``"diverged"``, ``"failed"`` or ``"ok"``."""
    if any(f.code == "diverged" for f in findings):
        return "diverged"
    return "failed" if any(f.failed for f in findings) else "ok"


def one_line(findings: list[Finding]) -> str:
    """The failures as one line: reasons, then the likely fix of the first."""
    bad = [f for f in findings if f.failed]
    if not bad:
        return ""
    return "; ".join(f.message for f in bad) + f" (likely fix: {bad[0].fix})"


def warn_if_failed(result: Any, stacklevel: int = 3) -> list[Finding]:
    """Assess ``result`` and issue one :class:`RunFailedWarning` when it failed; return the findings."""
    findings = assess(result)
    if status(findings) == "failed":
        import warnings

        warnings.warn(f"the run failed: {one_line(findings)}", RunFailedWarning, stacklevel=stacklevel)
    return findings
