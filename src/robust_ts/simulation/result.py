r"""The record of one simulation: arrays over time, analysed with the true plant.

For a :class:`~robust_ts.control.RobustTaskSpaceController` each sample also
carries the paper's closed-loop quantities, computed from the *true* plant
(``A = (J M⁻¹ Jᵀ)⁻¹`` with the true ``M`` and ``ë = drift − J q̈`` with the
true ``q̈``):

.. math::
    r = \alpha e + \dot e,\quad \Delta A = A(\dot r + K e + \alpha r) + u_r \ \text{(Eq. 24)},\quad
    \dot V = K e^\top \dot e + r^\top \dot r \ \text{(Eq. 29)}

and the bound ``V̇ ≤ −α(K‖e‖² + ‖r‖²) + εφ(t)`` it is checked against (Eq. 30, 47).
For a controller with a ``task_metric`` ``S`` these are computed in its
coordinates ``x' = S x`` (``e' = S e``, ...), where its proof applies; ``e``,
``x`` and ``x_des`` stay in the task's own coordinates.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from robust_ts.contracts import Controller, Plant, RobustLaw, TaskSpaceController
from robust_ts.control.baselines import BaselineDiagnostics
from robust_ts.control.constrained import ConstrainedLog
from robust_ts.control.diagnostics import ControllerDiagnostics
from robust_ts.control.engine import DiagnosticsLog
from robust_ts.control.robust import RobustTaskSpaceController
from robust_ts.model.robot import RobotModel

#: ``Φ = J M⁻¹ Jᵀ`` with ``λmin ≤ SINGULAR_RCOND · λmax`` is treated as singular by the analysis.
SINGULAR_RCOND = 1e-12

#: Scalars a result takes from the controller's diagnostics.
_LOGGED = ("rho", "phi", "A_upper", "A_lower")


@dataclass
class Result:
    """Arrays over the ``N`` samples of a run.

    Attributes:
        t: Sample times in [s]. ``(N,)``
        q, v: Joint positions and velocities. ``(N, nq)``, ``(N, nv)``
        tau: Applied torque (held value in sampled-data mode). ``(N, nv)``
        x, x_des: True task coordinates and the reference. ``(N, m)``
        e, de: True task error ``x_d − x`` and its derivative. ``(N, m)``
        V: Lyapunov function ``½K‖e‖² + ½‖r‖²`` (Eq. 28). ``(N,)``
        dV: Its exact time derivative from the true q̈. ``(N,)``
        dV_bound: ``−α(K‖e‖² + ‖r‖²) + εφ(t)`` (Eq. 47). ``(N,)``
        u_r: Robust term (Eq. 42). ``(N, m)``
        rho: ρ(Z, t) used. ``(N,)``
        phi: φ(t). ``(N,)``
        delta_A: True ‖ΔA‖ (Eq. 23). ``(N,)``
        A_upper, A_lower: ``Ā``, ``A̲`` used by the controller. ``(N,)``
        eig_min, eig_max: Extreme eigenvalues of the true ``J M⁻¹ Jᵀ``. ``(N,)``
        sigma: The controller's conditioning monitor ``sqrt(λmin/λmax)``
            (from its diagnostics, when it reports one). ``(N,)``
        saturated: Samples where the applied torque was clipped to the
            effort limit (``simulate(saturate=True)``). ``(N, nv)`` bool
        tau_law: A constrained controller's (``limits=``) own law's torque at each sample (``tau`` is what it
            applied). ``(N, nv)``
        limits_active: Its active constraints at each sample, per joint, as
            :class:`~robust_ts.kernels.limit_layout.LimitBit` bits (0: none; ``tau`` is then ``tau_law``).
            ``(N, nv)`` int
        meta: Mode, periods, wall time, status and the controller's settings (and ``limits``, a constrained
            controller's :meth:`~robust_ts.control.limits.JointLimits.as_dict`).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    x: np.ndarray
    x_des: np.ndarray
    e: np.ndarray
    de: np.ndarray
    V: np.ndarray | None = None
    dV: np.ndarray | None = None
    dV_bound: np.ndarray | None = None
    u_r: np.ndarray | None = None
    rho: np.ndarray | None = None
    phi: np.ndarray | None = None
    delta_A: np.ndarray | None = None
    A_upper: np.ndarray | None = None
    A_lower: np.ndarray | None = None
    eig_min: np.ndarray | None = None
    eig_max: np.ndarray | None = None
    sigma: np.ndarray | None = None
    saturated: np.ndarray | None = None
    tau_law: np.ndarray | None = None
    limits_active: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    # ------------------------------------------------------------ properties
    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def error_norm(self) -> np.ndarray:
        """‖e(t)‖ in task units. ``(N,)``"""
        return np.linalg.norm(self.e, axis=1)

    @property
    def constrained(self) -> np.ndarray | None:
        """Samples where a constrained controller's torque was not its law's: a constraint active, or ``tau`` ≠
        ``tau_law`` (``None``: no limits). ``(N,)`` bool"""
        if self.limits_active is None:
            return None
        out = np.any(np.asarray(self.limits_active) != 0, axis=1)
        if self.tau_law is not None:
            law = np.asarray(self.tau_law)
            out |= np.any((law != self.tau) & np.isfinite(law), axis=1)
        return out

    @property
    def lyapunov_margin(self) -> np.ndarray | None:
        """``dV_bound − dV`` (≥ 0 where the inequality of Eq. 47 holds). ``(N,)``"""
        if self.dV is None or self.dV_bound is None:
            return None
        return self.dV_bound - self.dV

    # ------------------------------------------------------------------- I/O
    def save(self, path: str | os.PathLike) -> Path:
        """Write to ``.npz`` atomically (a temporary file renamed into place)."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        arrays = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "meta"}
        arrays = {k: v for k, v in arrays.items() if v is not None}
        arrays["meta_json"] = np.array(json.dumps(self.meta, default=_jsonable))
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.name, suffix=".tmp.npz", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez_compressed(fh, **arrays)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> Result:
        """Read a result written by :meth:`save`."""
        with np.load(Path(path), allow_pickle=False) as data:
            kwargs: dict[str, Any] = {k: data[k] for k in data.files if k != "meta_json"}
            kwargs["meta"] = json.loads(str(data["meta_json"])) if "meta_json" in data.files else {}
        return cls(**kwargs)

    # --------------------------------------------------------------- analysis
    @classmethod
    def from_samples(
        cls,
        *,
        t: np.ndarray,
        q: np.ndarray,
        v: np.ndarray,
        tau: np.ndarray,
        diagnostics: Any,
        plant: Plant,
        controller: Controller,
        analyse: bool = True,
        meta: dict[str, Any] | None = None,
        saturated: np.ndarray | None = None,
    ) -> Result:
        """Build a result from raw samples, analysing each with the true plant.

        ``diagnostics`` is a :class:`~robust_ts.control.engine.DiagnosticsLog` (a logging controller's columns)
        or a sequence with one diagnostics object (or ``None``) per sample.
        """
        meta = dict(meta or {})
        n = len(t)
        log = diagnostics if isinstance(diagnostics, DiagnosticsLog | ConstrainedLog) else None
        sigma = _sigma(diagnostics, log, n)
        tau_law, active = _constraint_columns(diagnostics, log, n, tau.shape[1] if tau.ndim == 2 else 0)
        limits = getattr(controller, "limits", None)
        if limits is not None and hasattr(limits, "as_dict"):
            meta["limits"] = limits.as_dict()
        if not isinstance(controller, TaskSpaceController):
            empty = np.zeros((n, 0))
            return cls(t=t, q=q, v=v, tau=tau, x=empty, x_des=empty, e=empty, de=empty, meta=meta,
                       sigma=sigma, saturated=saturated, tau_law=tau_law, limits_active=active)  # fmt: skip
        task = controller.task
        meta.update(_controller_settings(controller))
        meta["task_labels"] = list(task.labels)
        meta["position_rows"] = [int(i) for i in task.position_rows]
        meta["rotation_rows"] = [int(i) for i in task.rotation_rows]
        meta["rotation_scale"] = float(task.rotation_scale)
        law = controller if isinstance(controller, RobustLaw) else None
        full = analyse and law is not None
        x, x_des, e, de, J, drift, M = _task_samples(t, q, v, log, plant.robot, controller, full)
        result = cls(t=t, q=q, v=v, tau=tau, x=x, x_des=x_des, e=e, de=de, meta=meta, sigma=sigma,
                     saturated=saturated, tau_law=tau_law, limits_active=active)  # fmt: skip
        if law is None or not full:
            return result
        nv = plant.robot.nv
        qdd = np.array([plant.acceleration(float(t[i]), q[i], v[i], tau[i]) for i in range(n)]).reshape(n, nv)
        u_r, used = _logged_terms(diagnostics, log, n, task.m)
        opt = _analyse(e, de, J, drift, M, qdd, u_r, used, law.task_metric, law.K, law.alpha, law.epsilon)
        for name, arr in opt.items():
            setattr(result, name, arr)
        lam = opt["eig_min"] / np.maximum(opt["eig_max"], 1e-300)
        result.meta["singular_samples"] = int(np.count_nonzero(lam <= SINGULAR_RCOND))
        return result


def _constraint_columns(diagnostics: Any, log: Any, n: int, nv: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """A constrained controller's ``tau_law`` and active bits per sample, from its log or its diagnostics'
    ``constraints`` (``None, None`` for a controller without limits)."""
    if isinstance(log, ConstrainedLog):
        return np.array(log.column("tau_law")[:n], float), np.array(log.column("active")[:n], dtype=np.int64)
    if log is not None:
        return None, None
    reports = [getattr(d, "constraints", None) for d in diagnostics[:n]]
    if not any(r is not None for r in reports):
        return None, None
    tau_law, active = np.full((n, nv), np.nan), np.zeros((n, nv), dtype=np.int64)
    for i, r in enumerate(reports):
        if r is not None:
            tau_law[i], active[i] = r.tau_law, r.active
    return tau_law, active


def _sigma(diagnostics: Any, log: DiagnosticsLog | ConstrainedLog | None, n: int) -> np.ndarray | None:
    """σ per sample (NaN where a sample has none), or ``None`` if no sample reports one."""
    if log is not None:
        return np.array(log.column("sigma")[:n], float)
    sig = [d.sigma if isinstance(d, ControllerDiagnostics | BaselineDiagnostics) else None for d in diagnostics[:n]]
    if all(s is None for s in sig):
        return None
    return np.array([np.nan if s is None else s for s in sig], float)


def _task_samples(t: np.ndarray, q: np.ndarray, v: np.ndarray, log: Any, robot: RobotModel,
                  controller: TaskSpaceController, full: bool) -> tuple[np.ndarray, ...]:  # fmt: skip
    """``x, x_des, e, de`` per sample ``(n, m)``, and for the analysis (``full``) ``J, J̇q̇`` and the true ``M``
    (else empty): from the log when every sample is a control instant, else from the plant's kinematics."""
    n, m, nv = len(t), controller.task.m, robot.nv
    size = n if full else 0
    J, drift, M = np.zeros((size, m, nv)), np.zeros((size, m)), np.zeros((size, nv, nv))
    if log is not None and log.has_task_coordinates and len(log) >= n:
        # every sample is a control instant: the controller computed the task terms at this very state
        # (with the plant's kinematics); only the true inertia is left to compute
        x, x_des, e, de = (np.array(log.column(name)[:n]) for name in ("x", "x_des", "task_e", "task_de"))
        if full:
            J, drift = np.array(log.column("task_J")[:n]), np.array(log.column("task_drift")[:n])
            model, data = robot.model, robot.model.createData()
            for i in range(n):
                M[i] = pin.crba(model, data, q[i])
        return x, x_des, e, de, J, drift, M
    x, x_des, e, de = (np.zeros((n, m)) for _ in range(4))
    state, reference, fid = controller.task.state, controller.reference, robot.frame_id(controller.frame)
    for i in range(n):
        terms = robot.terms_at(q[i], v[i], fid)
        ts = state(terms, v[i], reference(float(t[i])))
        x[i], e[i], de[i] = ts.x, ts.e, ts.de
        x_des[i] = ts.x + ts.e if ts.x_des is None else ts.x_des
        if full:
            J[i], drift[i], M[i] = ts.J, ts.drift, terms.M
    return x, x_des, e, de, J, drift, M


def _logged_terms(diagnostics: Any, log: Any, n: int, m: int) -> tuple[np.ndarray, dict]:
    """The robust term ``u_r`` ``(n, m)`` and the logged ρ, Ā, A̲, ... the law used at each sample."""
    used = {name: np.full(n, np.nan) for name in _LOGGED}
    u_r = np.zeros((n, m))
    if log is not None:
        u_r[:] = log.column("u_r")[:n]
        for name in _LOGGED:
            used[name][:] = log.column(name)[:n]
        return u_r, used
    for i, d in enumerate(diagnostics[:n]):
        if isinstance(d, ControllerDiagnostics):
            u_r[i] = d.u_r
            for name in _LOGGED:
                used[name][i] = getattr(d, name)
    return u_r, used


def _analyse(e: np.ndarray, de: np.ndarray, J: np.ndarray, drift: np.ndarray, M: np.ndarray, qdd: np.ndarray,
             u_r: np.ndarray, used: dict[str, np.ndarray], S: np.ndarray | None, K: float, alpha: float,
             epsilon: float | None) -> dict[str, np.ndarray]:  # fmt: skip
    r"""The Lyapunov and ΔA analysis of every sample at once (Eq. 24, 29), with the true plant's ``M`` and ``q̈``.

    ``e, ė, J, drift`` are the task's ``(n, m)``, ``(n, m)``, ``(n, m, nv)``, ``(n, m)``; ``ë = drift − J q̈``.
    In the controller's coordinates ``x' = S x``: ``r = αe + ė``, ``ṙ = αė + ë``,
    ``ΔA = ‖(J M⁻¹ Jᵀ)⁻¹(ṙ + Ke + αr) + u_r‖``, ``V = ½K‖e‖² + ½‖r‖²``, ``V̇ = K eᵀė + rᵀṙ``
    and its bound ``−α(K‖e‖² + ‖r‖²) + εφ``. ``used`` holds the controller's ρ, φ, Ā, A̲ (NaN where unknown).
    Where ``Φ = J M⁻¹ Jᵀ`` is singular (``λmin ≤ 10⁻¹² λmax``: a stretched arm) ``A = Φ⁻¹`` does not exist and
    ``Φ⁺`` (pseudo-inverse) is used; :func:`robust_ts.simulation.health.assess` notes those samples.
    """
    dde = drift - np.einsum("smn,sn->sm", J, qdd)
    if S is not None:  # the controller's coordinates x' = S x
        e, de, dde, J = e @ S.T, de @ S.T, dde @ S.T, np.einsum("ab,sbn->san", S, J)
    r = alpha * e + de
    dr = alpha * de + dde
    Phi = J @ np.linalg.solve(M, np.swapaxes(J, 1, 2))  # true J M⁻¹ Jᵀ = A⁻¹
    lam = np.linalg.eigvalsh(Phi)
    ee, rr = np.einsum("sm,sm->s", e, e), np.einsum("sm,sm->s", r, r)
    rhs = (dr + K * e + alpha * r)[..., None]
    singular = lam[:, 0] <= SINGULAR_RCOND * np.maximum(lam[:, -1], 1e-300) if len(lam) else np.zeros(0, bool)
    A_dr = np.empty(rhs.shape)
    ok = ~singular
    A_dr[ok] = np.linalg.solve(Phi[ok], rhs[ok])
    if np.any(singular):  # A = Φ⁻¹ is unbounded there: the pseudo-inverse (the part of ΔA that is defined)
        A_dr[singular] = np.linalg.pinv(Phi[singular], rcond=SINGULAR_RCOND, hermitian=True) @ rhs[singular]
    out = {
        "u_r": u_r,
        "delta_A": np.linalg.norm(A_dr[..., 0] + u_r, axis=1),
        "V": 0.5 * K * ee + 0.5 * rr,
        "dV": K * np.einsum("sm,sm->s", e, de) + np.einsum("sm,sm->s", r, dr),
        "eig_min": lam[:, 0],
        "eig_max": lam[:, -1],
        **used,
    }
    out["dV_bound"] = -alpha * (K * ee + rr) + epsilon * used["phi"] if epsilon is not None else np.full(len(e), np.nan)
    return out


def _controller_settings(controller: TaskSpaceController) -> dict[str, Any]:
    out: dict[str, Any] = {"controller": type(controller).__name__}
    if isinstance(controller, RobustLaw):
        out.update(K=float(controller.K), alpha=float(controller.alpha), epsilon=float(controller.epsilon))
        out.update(rho=repr(controller.rho), phi=repr(controller.phi), bounds=repr(controller.bounds))
    if isinstance(controller, RobustTaskSpaceController):  # below it the law is damped (no certificate there)
        out["singular_threshold"] = float(controller.singular_threshold)
    out["task"] = repr(controller.task)
    return out


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    return repr(obj)
