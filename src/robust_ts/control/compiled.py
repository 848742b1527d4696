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
    for c in range(m + 2):
        for i in range(n):
            acc = S[i, c]
            for k in range(i):
                acc -= L[i, k] * S[k, c]
            S[i, c] = acc / L[i, i]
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
    tau0 = np.zeros(n)
    if params[14] > 0.5:
        for k in range(n):
            tau0[k] = params[17] * (q_rest[k] - q[k]) - params[18] * v[k]
    out = np.empty(3 * m)
    robust_kernel(M, h, J, drift, e, de, tau0, params, tau, out, scal)
    vec[:m] = e
    vec[m : 2 * m] = de
    vec[2 * m :] = out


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
        from robust_ts.tasks import PositionTask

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
        self._position = (
            isinstance(self.task, PositionTask)
            and self.task_metric is None
            and not weighted
            and not self._payload_bounds
        )
        self._rows = np.asarray(self.task.rows, dtype=np.int64) if self._position else np.zeros(0, np.int64)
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
        m = self.task.m
        out = np.empty(3 * m)
        robust_kernel(self._M, self._h, J, drift, e, de, tau0, params, self._tau, out, self._scal)
        self._vec[:m], self._vec[m : 2 * m], self._vec[2 * m :] = e, de, out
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
