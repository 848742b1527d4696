r"""The robust law's per-step algebra as one compiled (numba) call.

:class:`~robust_ts.control.robust.RobustTaskSpaceController` is the readable
reference; this module is its hot path. After the single Pinocchio pass
(``computeAllTerms`` + the frame's placement, Jacobian and classical
acceleration), everything else — the Cholesky factorisation of ``M_k``,
``Φ = J M_k⁻¹ Jᵀ`` and its eigen-decomposition, the damped ``Λ_k``, Eq. 18, the
robust term Eq. 42 and the null-space projection — runs in :func:`robust_kernel`,
compiled once by numba (cached on disk) and fed preallocated buffers, so a step
makes no Python-level loop and almost no allocation. ``tests/test_compiled.py``
checks that it returns the same τ as the reference to round-off.
"""

from __future__ import annotations

from typing import Any

import numpy as np

try:  # numba is a dependency; keep import errors readable
    from numba import njit
except ImportError as exc:  # pragma: no cover
    raise ImportError("robust_ts.control.compiled needs numba: pip install numba") from exc

#: Layout of the parameter vector of the kernels.
PARAMS = (
    "K", "alpha", "epsilon", "phi", "c0", "c1", "c2", "lo", "hi", "known", "sigma0", "max_damping",
    "control_period", "max_loop_gain", "null", "fixed_upper", "fixed_lower", "kp", "kd", "payload_lower",
    "weighted", "rotation_scale",
)  # fmt: skip

#: Layout of the scalar diagnostics buffer written by :func:`robust_kernel`.
DIAG_SCALARS = ("rho", "phi", "A_upper", "A_lower", "V", "gain", "sigma", "damping")


@njit(cache=True)
def _cholesky(M: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Lower-triangular ``L`` with ``L Lᵀ = M`` (plain loops: no LAPACK call overhead at n ≤ 10)."""
    n = M.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        acc = M[j, j]
        for k in range(j):
            acc -= L[j, k] * L[j, k]
        if acc <= 0.0:
            raise ValueError("M is not positive definite")
        L[j, j] = np.sqrt(acc)
        for i in range(j + 1, n):
            acc = M[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc / L[j, j]
    return L


@njit(cache=True)
def _jacobi_eigh(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """Eigenvalues (ascending) and eigenvectors of a small symmetric matrix, cyclic Jacobi."""
    m = A.shape[0]
    a = A.copy()
    V = np.eye(m)
    for _sweep in range(50):
        off = 0.0
        diag = 0.0
        for i in range(m):
            diag += a[i, i] * a[i, i]
            for j in range(i + 1, m):
                off += a[i, j] * a[i, j]
        if off <= 1e-30 * diag:
            break
        for p in range(m - 1):
            for q in range(p + 1, m):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + np.sqrt(theta * theta + 1.0))
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for k in range(m):
                    akp, akq = a[k, p], a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(m):
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
                for k in range(m):
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    lam = np.empty(m)
    for i in range(m):
        lam[i] = a[i, i]
    order = np.argsort(lam)
    return lam[order], V[:, order]


@njit(cache=True)
def _eig_apply(U: np.ndarray, inv_lam: np.ndarray, w: np.ndarray) -> np.ndarray:  # pragma: no cover
    """``U diag(inv_lam) Uᵀ w`` with plain loops (no BLAS call for tiny sizes)."""
    m = w.shape[0]
    c = np.empty(m)
    for j in range(m):
        acc = 0.0
        for i in range(m):
            acc += U[i, j] * w[i]
        c[j] = acc * inv_lam[j]
    out = np.zeros(m)
    for i in range(m):
        acc = 0.0
        for j in range(m):
            acc += U[i, j] * c[j]
        out[i] = acc
    return out


@njit(cache=True)
def _dot(a: np.ndarray, b: np.ndarray) -> float:  # pragma: no cover
    acc = 0.0
    for i in range(a.shape[0]):
        acc += a[i] * b[i]
    return acc


@njit(cache=True, fastmath=False)
def robust_kernel(
    M: np.ndarray,
    h: np.ndarray,
    J: np.ndarray,
    drift: np.ndarray,
    e: np.ndarray,
    de: np.ndarray,
    tau0: np.ndarray,
    params: np.ndarray,
    tau: np.ndarray,
    vec: np.ndarray,
    scal: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """One step of Eq. 18 + 42 (+ null space) after the Pinocchio pass.

    Args:
        M, h: Known-model inertia and non-linear effects. ``(n, n)``, ``(n,)``
        J, drift, e, de: Task Jacobian, ``ẍ_d − J̇q̇``, error and its derivative. ``(m, n)``, ``(m,)``
        tau0: Null-space torque (zeros when unused). ``(n,)``
        params: ``[K, α, ε, φ(t), c0, c1, c2, lo, hi, known, σ0, δmax, dt, c, null, upper, lower, ...]``
            (``upper > 0`` selects fixed bounds ``(upper, lower)``; ``dt = 0``: no φ floor;
            see :data:`PARAMS`).
        tau: Output torque. ``(n,)``
        vec: Output ``[r, u_r, f]``. ``(3m,)``
        scal: Output scalars, :data:`DIAG_SCALARS`.
    """
    n = M.shape[0]
    m = J.shape[0]
    K, alpha, eps, phi = params[0], params[1], params[2], params[3]
    c0, c1, c2, lo, hi = params[4], params[5], params[6], params[7], params[8]
    known, sig0, dmax, dt, cmargin, use_null = params[9], params[10], params[11], params[12], params[13], params[14]
    fixed_up, fixed_lo = params[15], params[16]

    # Cholesky M = L Lᵀ, then S = M⁻¹ [Jᵀ | h | τ₀] by two triangular sweeps.
    L = _cholesky(M)
    S = np.empty((n, m + 2))
    for i in range(n):
        for j in range(m):
            S[i, j] = J[j, i]
        S[i, m] = h[i]
        S[i, m + 1] = tau0[i]
    _forward_substitute(L, S)
    for c in range(m + 2):
        for i in range(n - 1, -1, -1):
            acc = S[i, c]
            for k in range(i + 1, n):
                acc -= L[k, i] * S[k, c]
            S[i, c] = acc / L[i, i]

    # Φ = J M⁻¹ Jᵀ and its eigen-decomposition.
    Phi = np.empty((m, m))
    for a in range(m):
        for b in range(m):
            acc = 0.0
            for k in range(n):
                acc += J[a, k] * S[k, b]
            Phi[a, b] = acc
    lam, U = _jacobi_eigh(Phi)
    lam_min = max(lam[0], 0.0)
    lam_max = lam[m - 1]
    sigma = np.sqrt(lam_min / lam_max)
    damping = 0.0
    if sigma < sig0:
        damping = dmax * (1.0 - (sigma / sig0) ** 2)

    # w = drift + αė + Ke + αr (+ J M⁻¹ h), and the null-space part J M⁻¹ τ₀.
    r = alpha * e + de
    w = drift + alpha * de + K * e + alpha * r
    wn = np.zeros(m)
    for a in range(m):
        acc_h = 0.0
        acc_n = 0.0
        for k in range(n):
            acc_h += J[a, k] * S[k, m]
            acc_n += J[a, k] * S[k, m + 1]
        if known > 0.5:
            w[a] += acc_h
        wn[a] = acc_n
    # Λ_k w through the eigenbasis, damped near rank loss; Λ_k J M⁻¹ τ₀ likewise.
    inv_lam = 1.0 / (lam + damping * lam_max)
    Lw = _eig_apply(U, inv_lam, w) if known > 0.5 else w
    Ln = _eig_apply(U, inv_lam, wn) if use_null > 0.5 else np.zeros(m)

    # Eq. 42.
    z2 = 0.0
    for a in range(m):
        z2 += e[a] * e[a] + de[a] * de[a]
    z = np.sqrt(z2)
    rho = c0 + z * (c1 + c2 * z)
    if fixed_up > 0.0:
        A_up, A_lo = fixed_up, fixed_lo
    elif params[19] > 0.0:  # PayloadBounds: A̲ computed outside (needs M_up), Ā = λmax/lo
        A_up, A_lo = lam_max / lo, params[19]
    else:
        A_up, A_lo = lam_max / lo, (lam_min + damping * lam_max) / hi
    u_r = np.zeros(m)
    gain = 0.0
    if rho > 0.0:
        if dt > 0.0:
            floor = dt * A_up**3 * rho**2 / (cmargin * A_lo * eps)
            if floor > phi:
                phi = floor
        gnorm = A_up * rho * np.sqrt(_dot(r, r))
        scale = A_up * rho * rho * A_up / (A_lo * (gnorm + eps * phi))
        u_r = scale * r
        gain = (A_up * rho) ** 2 / (A_lo * eps * phi)
    f = Lw + u_r
    fn = f - Ln
    for i in range(n):
        acc = 0.0
        for a in range(m):
            acc += J[a, i] * fn[a]
        tau[i] = acc + (tau0[i] if use_null > 0.5 else 0.0)
    for a in range(m):
        vec[a] = r[a]
        vec[m + a] = u_r[a]
        vec[2 * m + a] = f[a]
    scal[0] = rho
    scal[1] = phi
    scal[2] = A_up
    scal[3] = A_lo
    scal[4] = 0.5 * K * _dot(e, e) + 0.5 * _dot(r, r)
    scal[5] = gain
    scal[6] = sigma
    scal[7] = damping


@njit(cache=True)
def _forward_substitute(L: np.ndarray, X: np.ndarray) -> None:  # pragma: no cover - compiled
    """``X ← L⁻¹ X`` in place, ``L`` lower triangular."""
    n = L.shape[0]
    for c in range(X.shape[1]):
        for i in range(n):
            acc = X[i, c]
            for k in range(i):
                acc -= L[i, k] * X[k, c]
            X[i, c] = acc / L[i, i]


@njit(cache=True)
def _posture_torque(params: np.ndarray, M: np.ndarray, q_rest: np.ndarray, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``τ₀ = k_p (q_rest − q) − k_d q̇`` (times ``M_k`` when inertia weighted); zeros without null space."""
    n = v.shape[0]
    tau0 = np.zeros(n)
    if params[14] > 0.5:
        for k in range(n):
            tau0[k] = params[17] * (q_rest[k] - q[k]) - params[18] * v[k]
        if params[20] > 0.5:
            tau0 = M @ tau0
    return tau0


@njit(cache=True)
def _robust_step(
    M: np.ndarray,
    h: np.ndarray,
    J: np.ndarray,
    drift: np.ndarray,
    e: np.ndarray,
    de: np.ndarray,
    tau0: np.ndarray,
    params: np.ndarray,
    tau: np.ndarray,
    vec: np.ndarray,
    scal: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """:func:`robust_kernel`, with ``vec`` receiving ``[e, ė, r, u_r, f]`` (5m)."""
    m = e.shape[0]
    out = np.empty(3 * m)
    robust_kernel(M, h, J, drift, e, de, tau0, params, tau, out, scal)
    vec[:m] = e
    vec[m : 2 * m] = de
    vec[2 * m :] = out


@njit(cache=True)
def position_kernel(
    M: np.ndarray,
    h: np.ndarray,
    J6: np.ndarray,
    a6: np.ndarray,
    p: np.ndarray,
    rows: np.ndarray,
    ref: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    q_rest: np.ndarray,
    params: np.ndarray,
    tau: np.ndarray,
    vec: np.ndarray,
    scal: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """A :class:`~robust_ts.tasks.PositionTask` step: the task rows, then :func:`robust_kernel`.

    ``ref`` holds ``[x_d; ẋ_d; ẍ_d]`` (3, m); ``vec`` receives ``[e, ė, r, u_r, f]`` (5m); the posture torque
    ``τ₀ = k_p (q_rest − q) − k_d q̇`` is formed here when ``null`` is set
    (Euclidean configurations only).
    """
    m = rows.shape[0]
    n = v.shape[0]
    J = np.empty((m, n))
    e = np.empty(m)
    de = np.empty(m)
    drift = np.empty(m)
    for a in range(m):
        row = rows[a]
        acc = 0.0
        for k in range(n):
            J[a, k] = J6[row, k]
            acc += J6[row, k] * v[k]
        e[a] = ref[0, a] - p[row]
        de[a] = ref[1, a] - acc
        drift[a] = ref[2, a] - a6[row]
    _robust_step(M, h, J, drift, e, de, _posture_torque(params, M, q_rest, q, v), params, tau, vec, scal)


class CompiledController:
    """The hot path of a :class:`~robust_ts.control.robust.RobustTaskSpaceController`.

    Same call ``ctrl(t, q, v) -> tau``, same ``.model``, ``.task``,
    ``.reference``, gains and ``.last`` diagnostics; one Pinocchio pass and one
    compiled call per step into preallocated buffers. Built by
    :meth:`RobustTaskSpaceController.compiled`. Supports ρ given as a
    :class:`~robust_ts.bounds.PolynomialBound` (or 0) and, for the posture
    term, Euclidean configurations (nq = nv); anything else stays on the
    reference path.

    The returned ``tau`` is a buffer reused by the next call: copy it to keep it.
    """

    def __init__(self, reference_controller: object) -> None:
        import pinocchio as pin

        from robust_ts._validate import vector
        from robust_ts.bounds import FixedBounds, MassIntervalBounds, PayloadBounds, PolynomialBound
        from robust_ts.errors import InvalidArgument
        from robust_ts.tasks import PoseTask, PositionTask

        c: Any = reference_controller
        self._pin, self._vector = pin, vector
        self.source = c
        # The reference controller's settings, readable under the same names.
        self.model: Any = c.model
        self.task: Any = c.task
        self.reference: Any = c.reference
        self.frame: str = c.frame
        self.K: float = c.K
        self.alpha: float = c.alpha
        self.epsilon: float = c.epsilon
        self.phi: Any = c.phi
        self.rho: Any = c.rho
        self.bounds: Any = c.bounds
        self.known_dynamics: bool = c.known_dynamics
        self.posture: Any = c.posture
        self.robust: bool = c.robust
        self.control_period: float | None = c.control_period
        self.max_loop_gain: float = c.max_loop_gain
        self.task_metric: np.ndarray | None = c.task_metric
        if not isinstance(self.rho, PolynomialBound):
            raise InvalidArgument(f"the compiled path needs rho as a PolynomialBound or a number, got {self.rho!r}")
        if not isinstance(self.bounds, (MassIntervalBounds, FixedBounds, PayloadBounds)):
            raise InvalidArgument(
                f"the compiled path needs mass-interval, payload or fixed bounds, got {self.bounds!r}"
            )
        self._payload_bounds = isinstance(self.bounds, PayloadBounds)
        robot = self.model
        if c.posture is not None and robot.nq != robot.nv:
            raise InvalidArgument("the compiled path's posture term needs nq == nv")
        self._model, self._data = robot.model, robot.model.createData()
        self._fid = c._fid
        weighted = c.posture is not None and getattr(c.posture, "inertia_weighted", False)
        # Position tasks run wholly in the kernel; a task metric, an inertia-weighted posture or
        # another task take the generic branch (task state and τ₀ in Python, the algebra compiled).
        generic = self.task_metric is not None or weighted or self._payload_bounds
        self._position = isinstance(self.task, PositionTask) and not generic
        # Pose tasks run wholly in pose_kernel (metric, weighted posture and payload bounds included);
        # the configuration is Euclidean here (checked above), so the posture difference is q_rest − q.
        self._pose = isinstance(self.task, PoseTask)
        self._metric = np.zeros((0, 0)) if self.task_metric is None else np.ascontiguousarray(self.task_metric)
        upper: Any = self.bounds
        self._upper = (upper._model, upper._data) if self._payload_bounds else None
        self._no_upper = np.zeros((0, 0))
        self._fill_pose = getattr(self.reference, "fill_pose", None)
        self._pose_ref = (np.zeros(3), np.zeros((3, 3)), np.zeros(6), np.zeros(6))
        self._rows = np.asarray(getattr(self.task, "rows", ()), dtype=np.int64)
        n, m = robot.nv, self.task.m
        bounds: Any = self.bounds
        fixed = isinstance(bounds, FixedBounds)
        params = dict.fromkeys(PARAMS, 0.0)
        params.update(
            K=c.K, alpha=c.alpha, epsilon=c.epsilon, c0=self.rho.c0, c1=self.rho.c1, c2=self.rho.c2,
            lo=0.0 if fixed else bounds.lo, hi=0.0 if fixed else bounds.hi,
            known=float(c.known_dynamics), sigma0=c.singular_threshold, max_damping=c.max_damping,
            control_period=c.control_period or 0.0, max_loop_gain=c.max_loop_gain,
            null=float(c.redundant and c.posture is not None),
            fixed_upper=bounds.upper if fixed else 0.0, fixed_lower=bounds.lower if fixed else 0.0,
            kp=c.posture.stiffness if c.posture is not None else 0.0,
            kd=c.posture.damping if c.posture is not None else 0.0,
            weighted=float(weighted), rotation_scale=getattr(self.task, "rotation_scale", 1.0),
        )  # fmt: skip
        self._params = np.array([params[k] for k in PARAMS])
        self._q_rest = np.asarray(c.posture.q_rest, float) if c.posture is not None else np.zeros(robot.nq)
        self._tau = np.zeros(n)
        self._vec = np.zeros(5 * m)
        self._scal = np.zeros(len(DIAG_SCALARS))
        self._tau0 = np.zeros(n)
        self._ref = np.zeros((3, m))
        self._zero = np.zeros(n)
        self._world, self._lwa = pin.Convention.WORLD, pin.LOCAL_WORLD_ALIGNED
        # Views into Data that Pinocchio updates in place.
        self._M, self._h, self._p = self._data.M, self._data.nle, self._data.oMf[self._fid].translation
        self._fill = getattr(self.reference, "fill", None)
        self._t = 0.0
        self._called = False

    @property
    def m(self) -> int:
        """Task dimension."""
        return int(self.task.m)

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        q = self._vector(q, self.model.nq, "q")
        v = self._vector(v, self.model.nv, "v")
        return self.compute(float(t), q, v)

    def compute(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """One step, no input checks (hot path)."""
        if not (q.flags.c_contiguous and v.flags.c_contiguous):  # e.g. a column of an ODE solution
            q, v = np.ascontiguousarray(q), np.ascontiguousarray(v)
        pin, model, data, fid = self._pin, self._model, self._data, self._fid
        # One pass: kinematics with q̈ = 0 (placements, velocities, bias accelerations),
        # CRBA (M and the world joint Jacobians), RNEA at q̈ = 0 (h).
        pin.forwardKinematics(model, data, q, v, self._zero)
        pin.crba(model, data, q, self._world)
        pin.nonLinearEffects(model, data, q, v)
        pin.updateFramePlacement(model, data, fid)
        J6 = pin.getFrameJacobian(model, data, fid, self._lwa)
        a6 = pin.getFrameClassicalAcceleration(model, data, fid, self._lwa).vector
        params = self._params
        params[3] = self.phi(t)
        self._t, self._called = t, True
        if self._position:
            ref = self._ref
            if self._fill is not None:
                self._fill(t, ref)
            else:
                ref[0], ref[1], ref[2] = self.reference(t)
            position_kernel(self._M, self._h, J6, a6, self._p, self._rows, ref, q, v, self._q_rest, params,
                            self._tau, self._vec, self._scal)  # fmt: skip
            return self._tau
        if self._pose:
            fill = self._fill_pose
            if fill is not None:
                p_d, R_d, nu_d, acc_d = self._pose_ref
                fill(t, p_d, R_d, nu_d, acc_d)
            else:
                X_d, nu_d, acc_d = self.reference(t)
                p_d, R_d = X_d.translation, X_d.rotation
            M_up = self._no_upper
            if self._upper is not None:  # PayloadBounds: the heaviest model's inertia, one CRBA
                M_up = pin.crba(self._upper[0], self._upper[1], q)
            oMf = data.oMf[fid]
            pose_kernel(self._M, self._h, J6, a6, self._p, oMf.rotation, self._rows, p_d, R_d, nu_d, acc_d,
                        self._metric, M_up, q, v, self._q_rest, params, self._tau, self._vec, self._scal)  # fmt: skip
            return self._tau
        from robust_ts.model import Terms

        terms = Terms(M=self._M, h=self._h, J=J6, dJv=a6, pose=data.oMf[fid])
        ts = self.task.state(terms, v, self.reference(t))
        e, de, J, drift = ts.e, ts.de, ts.J, ts.drift
        S = self.task_metric
        if S is not None:
            e, de, J, drift = S @ e, S @ de, S @ J, S @ drift
        if self._payload_bounds:  # A̲ = λmin(J M_up⁻¹ Jᵀ): one CRBA of the heaviest model
            params[19] = self.bounds.at_state(q, J, 0.0, 1.0)[1]  # type: ignore[union-attr]
        tau0 = self._tau0
        if params[14] > 0.5:
            tau0 = self.posture.torque(model, q, v, self._M)  # type: ignore[union-attr]
        e, de, J, drift = (np.ascontiguousarray(a, dtype=float) for a in (e, de, J, drift))
        _robust_step(self._M, self._h, J, drift, e, de, tau0, params, self._tau, self._vec, self._scal)
        return self._tau

    @property
    def last(self) -> object:
        """Diagnostics of the last call (a fresh :class:`ControllerDiagnostics`)."""
        if not self._called:
            return None
        from robust_ts.control.robust import ControllerDiagnostics

        m, vec, s = self.task.m, self._vec, self._scal
        return ControllerDiagnostics(
            t=self._t, e=vec[:m].copy(), de=vec[m : 2 * m].copy(), r=vec[2 * m : 3 * m].copy(),
            u_r=vec[3 * m : 4 * m].copy(), f=vec[4 * m :].copy(), rho=float(s[0]), phi=float(s[1]),
            A_upper=float(s[2]), A_lower=float(s[3]), V=float(s[4]), gain=float(s[5]), sigma=float(s[6]),
            damping=float(s[7]), tau=self._tau.copy(),
        )  # fmt: skip

    def __repr__(self) -> str:
        return f"CompiledController({self.source!r})"


# ---------------------------------------------------------------------------------------------- SE(3) tasks
@njit(cache=True)
def _skew(a: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    S = np.zeros((3, 3))
    S[0, 1], S[0, 2], S[1, 0], S[1, 2], S[2, 0], S[2, 1] = -a[2], a[1], a[2], -a[0], -a[1], a[0]
    return S


@njit(cache=True)
def _log3(R: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """``log3(R)``, the rotation vector (also near 0 and π), as ``pin.log3``."""
    c = (R[0, 0] + R[1, 1] + R[2, 2] - 1.0) * 0.5
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])  # 2 sin θ · axis
    sn = 0.5 * np.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    th = np.arctan2(sn, c)  # accurate at every angle, unlike arccos near 0 and π
    if th < 1e-6:
        return 0.5 * (1.0 + th * th / 6.0) * w
    if np.pi - th < 1e-4:  # axis from the symmetric part (1 − cos θ) a aᵀ, sign from the skew part
        B = 0.5 * (R + R.T) - c * np.eye(3)
        i = 0
        for k in range(1, 3):
            if B[k, k] > B[i, i]:
                i = k
        a = B[:, i] / np.sqrt(max((1.0 - c) * B[i, i], 1e-300))
        if a[0] * w[0] + a[1] * w[1] + a[2] * w[2] < 0.0:
            a = -a
        return th * a
    return (th / (2.0 * sn)) * w


@njit(cache=True)
def _jlog3(theta: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    r"""``J_log = I + ½[θ] + (1/θ² − (1 + cos θ)/(2θ sin θ)) [θ]²`` (``pin.Jlog3``)."""
    t2 = theta @ theta
    t = np.sqrt(t2)
    c = 1.0 / 12.0 + t2 / 720.0 if t < 1e-4 else 1.0 / t2 - (1.0 + np.cos(t)) / (2.0 * t * np.sin(t))
    S = _skew(theta)
    return np.eye(3) + 0.5 * S + c * (S @ S)


@njit(cache=True)
def _hlog3(theta: np.ndarray, dtheta: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    r"""``d/dt J_log(θ(t))``: ``½[θ̇] + ċ[θ]² + c([θ̇][θ] + [θ][θ̇])`` with ``ċ = c'(‖θ‖) θ·θ̇/‖θ‖``.

    Below 1e-3 rad the series of :func:`robust_ts.tasks._hlog3` (``c = 1/12``, no ``ċ``), as the
    reference path.
    """
    t2 = theta @ theta
    S, Sd = _skew(theta), _skew(dtheta)
    if t2 <= 1e-6:
        return 0.5 * Sd + (Sd @ S + S @ Sd) / 12.0
    t = np.sqrt(t2)
    c = 1.0 / t2 - (1.0 + np.cos(t)) / (2.0 * t * np.sin(t))
    half = 0.5 * t
    dc = -2.0 / (t2 * t) + (t / np.sin(half) ** 2 + 2.0 / np.tan(half)) / (4.0 * t2)
    cdot = dc / t * (theta @ dtheta)
    return 0.5 * Sd + cdot * (S @ S) + c * (Sd @ S + S @ Sd)


@njit(cache=True)
def _lambda_min_upper(M_up: np.ndarray, J: np.ndarray) -> float:  # pragma: no cover - compiled
    """``λmin(J M_up⁻¹ Jᵀ)`` (the payload bound's ``A̲``)."""
    L = _cholesky(M_up)
    X = J.T.copy()
    _forward_substitute(L, X)
    # J M⁻¹ Jᵀ = (L⁻¹Jᵀ)ᵀ (L⁻¹Jᵀ)
    P = X.T @ X
    lam, _ = _jacobi_eigh(P)
    return lam[0]


@njit(cache=True)
def pose_state(
    J6: np.ndarray,
    a6: np.ndarray,
    p: np.ndarray,
    R: np.ndarray,
    rows: np.ndarray,
    p_d: np.ndarray,
    R_d: np.ndarray,
    nu_d: np.ndarray,
    acc_d: np.ndarray,
    v: np.ndarray,
    L_rot: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
    """:meth:`robust_ts.tasks.PoseTask.state`, compiled: ``(e, ė, J, drift, x, x_d)`` on ``rows``."""
    n = v.shape[0]
    m = rows.shape[0]
    e6 = np.empty(6)
    de6 = np.empty(6)
    dr6 = np.empty(6)
    Jt = np.empty((6, n))
    for i in range(3):
        e6[i] = p_d[i] - p[i]
        acc = 0.0
        for k in range(n):
            Jt[i, k] = J6[i, k]
            acc += J6[i, k] * v[k]
        de6[i] = nu_d[i] - acc
        dr6[i] = acc_d[i] - a6[i]
    R_e = R_d @ R.T
    theta = _log3(R_e)
    Jl = _jlog3(theta)
    Jw = J6[3:].copy()
    Rt_wd = R_e.T @ nu_d[3:].copy()
    w_e = Rt_wd - Jw @ v
    cr = np.empty(3)  # w_e × (R_eᵀ ω_d)
    cr[0] = w_e[1] * Rt_wd[2] - w_e[2] * Rt_wd[1]
    cr[1] = w_e[2] * Rt_wd[0] - w_e[0] * Rt_wd[2]
    cr[2] = w_e[0] * Rt_wd[1] - w_e[1] * Rt_wd[0]
    dw_free = R_e.T @ acc_d[3:].copy() - cr - a6[3:]
    dtheta = Jl @ w_e
    JlJw = Jl @ Jw
    drift_rot = _hlog3(theta, dtheta) @ w_e + Jl @ dw_free
    for i in range(3):
        e6[3 + i] = L_rot * theta[i]
        de6[3 + i] = L_rot * dtheta[i]
        dr6[3 + i] = L_rot * drift_rot[i]
        for k in range(n):
            Jt[3 + i, k] = L_rot * JlJw[i, k]
    e = np.empty(m)
    de = np.empty(m)
    drift = np.empty(m)
    J = np.empty((m, n))
    for a in range(m):
        r = rows[a]
        e[a], de[a], drift[a] = e6[r], de6[r], dr6[r]
        J[a] = Jt[r]
    x = np.empty(m)
    x_des = np.empty(m)
    th_R = _log3(R)
    th_d = _log3(R_d)
    for a in range(m):
        r = rows[a]
        x[a] = p[r] if r < 3 else L_rot * th_R[r - 3]
        x_des[a] = p_d[r] if r < 3 else L_rot * th_d[r - 3]
    return e, de, J, drift, x, x_des


@njit(cache=True)
def pose_kernel(
    M: np.ndarray,
    h: np.ndarray,
    J6: np.ndarray,
    a6: np.ndarray,
    p: np.ndarray,
    R: np.ndarray,
    rows: np.ndarray,
    p_d: np.ndarray,
    R_d: np.ndarray,
    nu_d: np.ndarray,
    acc_d: np.ndarray,
    metric: np.ndarray,
    M_up: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    q_rest: np.ndarray,
    params: np.ndarray,
    tau: np.ndarray,
    vec: np.ndarray,
    scal: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """A :class:`~robust_ts.tasks.PoseTask` step (its ``state`` math, compiled), then :func:`robust_kernel`.

    ``metric`` is the task metric S (an empty array for none); ``M_up`` the heaviest
    model's inertia of :class:`~robust_ts.bounds.PayloadBounds` (empty for other bounds).
    """
    n = v.shape[0]
    m = rows.shape[0]
    e, de, J, drift, _, _ = pose_state(J6, a6, p, R, rows, p_d, R_d, nu_d, acc_d, v, params[21])
    if metric.shape[0] == m:
        e, de, drift, J = metric @ e, metric @ de, metric @ drift, metric @ J
    if M_up.shape[0] == n:
        params[19] = _lambda_min_upper(M_up, J)
    _robust_step(M, h, J, drift, e, de, _posture_torque(params, M, q_rest, q, v), params, tau, vec, scal)
