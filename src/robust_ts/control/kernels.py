r"""Numba kernels of the compiled control step, with no allocation in the hot path.

:class:`~robust_ts.control.compiled.CompiledController` calls Pinocchio twice
per step — ``crba`` in the world convention (``M``, every joint placement
``oMi`` and the world joint Jacobians ``data.J``) and ``nonLinearEffects``
(``h``, and on the way each joint's velocity ``v_i`` and gravity-shifted
acceleration ``a_gf,i``) — then :func:`task_step_packed` once. Everything else is here:

* the frame's placement, ``LOCAL_WORLD_ALIGNED`` Jacobian and classical
  acceleration from its parent joint's quantities (:func:`frame_terms`),
* the task error of a position or SE(3) pose task (:func:`pose_error`,
  the math of :meth:`robust_ts.tasks.PoseTask.state`),
* Eq. 18 + 42 with the null-space posture (:func:`robust_law`): one Cholesky
  factorisation of ``M_k``, ``Φ = J M_k⁻¹ Jᵀ = XᵀX`` with ``X = L⁻¹Jᵀ`` (one
  triangular sweep), its extreme eigenvalues by Householder tridiagonalisation
  and Laguerre's iteration (:func:`extreme_eigvals`), the payload bound's
  ``J M_up⁻¹ Jᵀ`` by Woodbury from the same factor, and ``Λ_k w`` by a Cholesky
  solve with the damped ``Φ``.

All scratch space comes from one preallocated block; the kernel's arrays are
rebuilt from addresses (:func:`task_step_packed`, :func:`_matrix`), which keeps
numba's argument dispatch and view bookkeeping out of the step. The readable
reference is :class:`~robust_ts.control.robust.RobustTaskSpaceController`;
``tests/test_compiled.py`` checks both give the same τ to round-off.
"""

from __future__ import annotations

import numpy as np
from numba import carray, farray, njit

from robust_ts._kernels import as_int_pointer as _as_int_pointer
from robust_ts._kernels import as_pointer as _as_pointer
from robust_ts.trajectories import evaluate_packed_pose, evaluate_packed_position

#: Layout of the parameter block at the head of the constants vector ``fc``.
PARAMS = (
    "K", "alpha", "epsilon", "phi", "c0", "c1", "c2", "lo", "hi", "known", "sigma0", "max_damping",
    "control_period", "max_loop_gain", "null", "fixed_upper", "fixed_lower", "kp", "kd", "payload_mass",
    "weighted", "rotation_scale", "phi_scale", "phi_rate", "phi_floor",
)  # fmt: skip
NP = len(PARAMS)

#: Layout of the scalar diagnostics written by :func:`robust_law`.
DIAG_SCALARS = ("rho", "phi", "A_upper", "A_lower", "V", "gain", "sigma", "damping")

#: Integer layout head of ``ic``: ``[n, m, pose, reference kind, metric, payload bound]``, then rows, column mask.
IC_HEAD = 6


@njit(cache=True, inline="always")
def _matrix(buf: np.ndarray, offset: int, rows: int, cols: int) -> np.ndarray:  # pragma: no cover - compiled
    """A C-ordered ``(rows, cols)`` view of the contiguous ``buf[offset : offset + rows·cols]``.

    Built from the address: numba's ``reshape`` validates strides on every call (~70 cycles)
    and a view made this way carries no reference count. ``buf`` must outlive the view.
    """
    return carray(_as_pointer(buf.ctypes.data + 8 * offset), (rows, cols))


# ------------------------------------------------------------------------------------------ small dense algebra
@njit(cache=True)
def cholesky(A: np.ndarray, L: np.ndarray) -> bool:  # pragma: no cover - compiled
    """``L Lᵀ = A`` into the lower triangle of ``L``, **with the diagonal stored inverted** (``1/L_jj``).

    The solves below then multiply instead of divide. ``False`` if ``A`` is not positive definite.
    """
    n = A.shape[0]
    for j in range(n):
        acc = A[j, j]
        for k in range(j):
            acc -= L[j, k] * L[j, k]
        if acc <= 0.0:
            return False
        inv = 1.0 / np.sqrt(acc)
        L[j, j] = inv
        for i in range(j + 1, n):
            acc = A[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc * inv
    return True


@njit(cache=True)
def forward_substitute(L: np.ndarray, X: np.ndarray) -> None:  # pragma: no cover - compiled
    """``X ← L⁻¹ X`` in place for a factor of :func:`cholesky` (row by row, all columns at once)."""
    n = L.shape[0]
    c = X.shape[1]
    for i in range(n):
        for k in range(i):
            lik = L[i, k]
            for j in range(c):
                X[i, j] -= lik * X[k, j]
        inv = L[i, i]
        for j in range(c):
            X[i, j] *= inv


@njit(cache=True)
def cholesky_solve(L: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """``out = (L Lᵀ)⁻¹ b`` for a vector ``b`` and a factor of :func:`cholesky` (``out`` may be ``b``)."""
    n = L.shape[0]
    for i in range(n):
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * out[k]
        out[i] = acc * L[i, i]
    for i in range(n - 1, -1, -1):
        acc = out[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * out[k]
        out[i] = acc * L[i, i]


@njit(cache=True)
def gram(X: np.ndarray, first: int, count: int, G: np.ndarray) -> None:  # pragma: no cover - compiled
    """``G = YᵀY`` for the columns ``Y = X[:, first : first + count]`` (exactly symmetric)."""
    n = X.shape[0]
    for a in range(count):
        for b in range(a + 1):
            acc = 0.0
            for k in range(n):
                acc += X[k, first + a] * X[k, first + b]
            G[a, b] = acc
            G[b, a] = acc


@njit(cache=True)
def tridiagonalize(A: np.ndarray, T: np.ndarray, d: np.ndarray, e: np.ndarray) -> None:  # pragma: no cover
    """Householder reduction of a small symmetric ``A`` to tridiagonal ``(d, e)`` (``T``: scratch).

    ``T ← H T H`` with ``H = I − β v vᵀ``: ``p = β T v``, ``q = p − ½β(vᵀp) v``,
    ``T ← T − v qᵀ − q vᵀ``; ``e[i]`` couples ``i`` and ``i + 1``.
    """
    m = A.shape[0]
    for i in range(m):
        e[i] = 0.0
        for j in range(m):
            T[i, j] = A[i, j]
    for k in range(m - 2):
        s = 0.0
        for i in range(k + 1, m):
            s += T[i, k] * T[i, k]
        if s == 0.0:
            continue
        x0 = T[k + 1, k]
        alpha = -np.sqrt(s) if x0 >= 0.0 else np.sqrt(s)
        # v = x − α e₁ (kept in column k below the diagonal), vᵀv = 2(s − α x₀)
        T[k + 1, k] = x0 - alpha
        beta = 1.0 / (s - alpha * x0)
        vp = 0.0
        for i in range(k + 1, m):  # p = β T₂₂ v into e[k+1:]
            acc = 0.0
            for j in range(k + 1, m):
                acc += T[i, j] * T[j, k]
            e[i] = beta * acc
            vp += T[i, k] * e[i]
        half = 0.5 * beta * vp
        for i in range(k + 1, m):
            e[i] -= half * T[i, k]
        for i in range(k + 1, m):
            for j in range(k + 1, m):
                T[i, j] -= T[i, k] * e[j] + e[i] * T[j, k]
        e[k] = alpha
    if m >= 2:
        e[m - 2] = T[m - 1, m - 2]
    e[m - 1] = 0.0
    for i in range(m):
        d[i] = T[i, i]


@njit(cache=True)
def _laguerre_extreme(
    d: np.ndarray, e: np.ndarray, first: int, last: int, x: float, scale: float
) -> float:  # pragma: no cover - compiled
    r"""The eigenvalue of the tridiagonal block ``first..last`` of ``(d, e)`` nearest a start ``x`` outside it.

    Laguerre's iteration on ``p(x) = det(xI − T)`` (``p_k = (x − d_k) p_{k−1} − e_{k−1}² p_{k−2}``,
    with ``p'`` and ``p''`` by the same recurrence). For a polynomial with real roots it moves
    monotonically from outside to the extreme root, cubically once close (an unreduced block has
    simple eigenvalues); it stops when the step falls to round-off of the spectrum's ``scale`` or
    turns back (round-off of ``p``).
    """
    m = last - first + 1
    if m == 1:
        return d[first]
    direction = 0.0
    for _ in range(60):
        p0, p1, q1, r1 = 0.0, 1.0, 0.0, 0.0  # p_{k−2}, p_{k−1} and p', p'' of p_{k−1}
        q0, r0 = 0.0, 0.0
        b2 = 0.0
        for k in range(first, last + 1):
            t = x - d[k]
            p2 = t * p1 - b2 * p0
            q2 = p1 + t * q1 - b2 * q0
            r2 = 2.0 * q1 + t * r1 - b2 * r0
            p0, p1, q0, q1, r0, r1 = p1, p2, q1, q2, r1, r2
            b2 = e[k] * e[k]
        if p1 == 0.0:
            return x
        inv = 1.0 / p1
        G = q1 * inv
        H = G * G - r1 * inv
        disc = np.sqrt(max((m - 1) * (m * H - G * G), 0.0))
        den = G + disc if G >= 0.0 else G - disc
        if den == 0.0:
            return x
        step = m / den
        if direction == 0.0:
            direction = -step
        elif step * direction > 0.0:  # turned back: x is at the root to round-off
            return x
        x -= step
        if abs(step) <= 4e-16 * scale:
            return x
    return x


@njit(cache=True)
def extreme_eigvals(
    A: np.ndarray, T: np.ndarray, d: np.ndarray, e: np.ndarray, psd: bool = False, want_max: bool = True
) -> tuple[float, float]:  # pragma: no cover
    """``(λ_min, λ_max)`` of a small symmetric ``A``: :func:`tridiagonalize`, then Laguerre from Gershgorin's bounds.

    The tridiagonal matrix is split where an off-diagonal entry is below ``1e-13`` of the
    spectrum's scale (moving an eigenvalue by at most that much), so that each block has
    well-separated eigenvalues: a multiple one (round-off leaves ``e_k ~ 1e-14``) would slow
    Laguerre to linear convergence. ``psd``: ``A`` is known to be positive semi-definite (a Gram matrix),
    so λ_min is searched from 0 up. ``want_max = False`` skips λ_max (returned as NaN).
    """
    m = A.shape[0]
    tridiagonalize(A, T, d, e)
    scale = 1e-300
    for k in range(m):
        scale = max(scale, abs(d[k]) + abs(e[k]) + (abs(e[k - 1]) if k > 0 else 0.0))
    lam_min, lam_max = np.inf, -np.inf
    first = 0
    for k in range(m):
        if k < m - 1 and abs(e[k]) > 1e-13 * scale:
            continue
        lo, hi = np.inf, -np.inf  # Gershgorin bounds of the block first..k
        for i in range(first, k + 1):
            r = (abs(e[i]) if i < k else 0.0) + (abs(e[i - 1]) if i > first else 0.0)
            lo = min(lo, d[i] - r)
            hi = max(hi, d[i] + r)
        pad = 1e-12 * scale
        if psd:
            lo = max(lo, 0.0)
        lam_min = min(lam_min, _laguerre_extreme(d, e, first, k, lo - pad, scale))
        if want_max:
            lam_max = max(lam_max, _laguerre_extreme(d, e, first, k, hi + pad, scale))
        first = k + 1
    return lam_min, lam_max if want_max else np.nan


# ---------------------------------------------------------------------------------------------- SO(3) helpers
@njit(cache=True)
def log3_into(R: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """``out = log3(R)``, the rotation vector, accurate near 0 and π (as ``pin.log3``)."""
    c = (R[0, 0] + R[1, 1] + R[2, 2] - 1.0) * 0.5
    w0, w1, w2 = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]  # 2 sin θ · axis
    sn = 0.5 * np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    th = np.arctan2(sn, c)  # accurate at every angle, unlike arccos near 0 and π
    if th < 1e-6:
        k = 0.5 * (1.0 + th * th / 6.0)
        out[0], out[1], out[2] = k * w0, k * w1, k * w2
        return
    if np.pi - th < 1e-4:  # axis from the symmetric part (1 − cos θ) a aᵀ, sign from the skew part
        i = 0
        for k in range(1, 3):
            if R[k, k] > R[i, i]:
                i = k
        bii = R[i, i] - c
        scale = 1.0 / np.sqrt(max((1.0 - c) * bii, 1e-300))
        for k in range(3):
            out[k] = (0.5 * (R[k, i] + R[i, k]) - (c if k == i else 0.0)) * scale
        dot = out[0] * w0 + out[1] * w1 + out[2] * w2
        sign = -th if dot < 0.0 else th
        for k in range(3):
            out[k] *= sign
        return
    k = th / (2.0 * sn)
    out[0], out[1], out[2] = k * w0, k * w1, k * w2


@njit(cache=True)
def jlog3_coefficient(t2: float) -> float:  # pragma: no cover - compiled
    """``c(θ) = 1/θ² − (1 + cos θ)/(2θ sin θ)`` of ``J_log = I + ½[θ] + c [θ]²`` (series below 1e-4 rad)."""
    if t2 < 1e-8:
        return 1.0 / 12.0 + t2 / 720.0
    t = np.sqrt(t2)
    return 1.0 / t2 - (1.0 + np.cos(t)) / (2.0 * t * np.sin(t))


@njit(cache=True)
def jlog3_apply(th: np.ndarray, c: float, x: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """``out = J_log(θ) x = x + ½ θ×x + c (θ(θ·x) − ‖θ‖² x)`` (``[θ]² = θθᵀ − ‖θ‖² I``)."""
    t2 = th[0] * th[0] + th[1] * th[1] + th[2] * th[2]
    tx = th[0] * x[0] + th[1] * x[1] + th[2] * x[2]
    c0 = 0.5 * (th[1] * x[2] - th[2] * x[1])
    c1 = 0.5 * (th[2] * x[0] - th[0] * x[2])
    c2 = 0.5 * (th[0] * x[1] - th[1] * x[0])
    out[0] = x[0] + c0 + c * (th[0] * tx - t2 * x[0])
    out[1] = x[1] + c1 + c * (th[1] * tx - t2 * x[1])
    out[2] = x[2] + c2 + c * (th[2] * tx - t2 * x[2])


@njit(cache=True)
def hlog3_apply(th: np.ndarray, dth: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    r"""``out = (d/dt J_log(θ(t))) x``, with ``[a][b] = b aᵀ − (a·b) I``:

    ``½ θ̇×x + ċ(θ(θ·x) − ‖θ‖² x) + c(θ(θ̇·x) + θ̇(θ·x) − 2(θ·θ̇) x)``, ``ċ = c'(‖θ‖) θ·θ̇/‖θ‖``;
    below 1e-3 rad ``c = 1/12`` and ``ċ = 0`` (the series of the reference path).
    """
    t2 = th[0] * th[0] + th[1] * th[1] + th[2] * th[2]
    td = th[0] * dth[0] + th[1] * dth[1] + th[2] * dth[2]
    tx = th[0] * x[0] + th[1] * x[1] + th[2] * x[2]
    dx = dth[0] * x[0] + dth[1] * x[1] + dth[2] * x[2]
    if t2 <= 1e-6:
        c, cdot = 1.0 / 12.0, 0.0
    else:
        t = np.sqrt(t2)
        c = 1.0 / t2 - (1.0 + np.cos(t)) / (2.0 * t * np.sin(t))
        half = 0.5 * t
        dc = -2.0 / (t2 * t) + (t / np.sin(half) ** 2 + 2.0 / np.tan(half)) / (4.0 * t2)
        cdot = dc / t * td
    out[0] = 0.5 * (dth[1] * x[2] - dth[2] * x[1])
    out[1] = 0.5 * (dth[2] * x[0] - dth[0] * x[2])
    out[2] = 0.5 * (dth[0] * x[1] - dth[1] * x[0])
    for i in range(3):
        out[i] += cdot * (th[i] * tx - t2 * x[i]) + c * (th[i] * dx + dth[i] * tx - 2.0 * td * x[i])


# ------------------------------------------------------------------------------------------- frame kinematics
@njit(cache=True)
def frame_terms(
    Ri: np.ndarray,
    pi: np.ndarray,
    vi: np.ndarray,
    agf: np.ndarray,
    Jw: np.ndarray,
    mask: np.ndarray,
    Rif: np.ndarray,
    pif: np.ndarray,
    g: np.ndarray,
    R: np.ndarray,
    p: np.ndarray,
    J6: np.ndarray,
    a6: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r"""A frame's placement, ``LOCAL_WORLD_ALIGNED`` Jacobian and classical acceleration at ``q̈ = 0``.

    From its parent joint ``i`` (placement ``(R_i, p_i)``, local velocity
    ``v_i = (ν, ω)``, the RNEA's ``a_gf,i = a_i − X_i⁻¹ g``) and the frame's
    placement ``(R_if, p_if)`` in the joint:

    .. math::
        R = R_i R_{if},\quad p = p_i + R_i p_{if},\quad
        J = \begin{bmatrix} J_{O} + [J_\omega]^\times{}^{\!\top}\! p \\ J_\omega\end{bmatrix}
        \text{ (support columns of the world } J_O\text{: } v_p = v_O + \omega\times p) \\
        a = R_i\big(a_i + \dot\omega\times p_{if} + \omega\times(\nu + \omega\times p_{if})\big),
        \quad a_i = a_{gf,i} + R_i^\top g,\qquad \dot\omega_{world} = R_i\dot\omega
    """
    for r in range(3):
        acc = pi[r]
        for k in range(3):
            acc += Ri[r, k] * pif[k]
        p[r] = acc
        for c in range(3):
            s = 0.0
            for k in range(3):
                s += Ri[r, k] * Rif[k, c]
            R[r, c] = s
    for k in range(Jw.shape[1]):
        if mask[k]:
            wx, wy, wz = Jw[3, k], Jw[4, k], Jw[5, k]
            J6[0, k] = Jw[0, k] + wy * p[2] - wz * p[1]
            J6[1, k] = Jw[1, k] + wz * p[0] - wx * p[2]
            J6[2, k] = Jw[2, k] + wx * p[1] - wy * p[0]
            J6[3, k], J6[4, k], J6[5, k] = wx, wy, wz
        else:
            for r in range(6):
                J6[r, k] = 0.0
    nx, ny, nz, ox, oy, oz = vi[0], vi[1], vi[2], vi[3], vi[4], vi[5]
    ax, ay, az = agf[0], agf[1], agf[2]
    for k in range(3):  # a_i = a_gf + R_iᵀ g
        ax += Ri[k, 0] * g[k]
        ay += Ri[k, 1] * g[k]
        az += Ri[k, 2] * g[k]
    dx, dy, dz = agf[3], agf[4], agf[5]
    px, py, pz = pif[0], pif[1], pif[2]
    # velocity of the frame's origin in joint coordinates: ν + ω × p_if
    ux, uy, uz = nx + oy * pz - oz * py, ny + oz * px - ox * pz, nz + ox * py - oy * px
    bx = ax + dy * pz - dz * py + oy * uz - oz * uy
    by = ay + dz * px - dx * pz + oz * ux - ox * uz
    bz = az + dx * py - dy * px + ox * uy - oy * ux
    for r in range(3):
        a6[r] = Ri[r, 0] * bx + Ri[r, 1] * by + Ri[r, 2] * bz
        a6[3 + r] = Ri[r, 0] * dx + Ri[r, 1] * dy + Ri[r, 2] * dz


# ----------------------------------------------------------------------------------------------- task errors
@njit(cache=True)
def pose_error(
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
    e: np.ndarray,
    de: np.ndarray,
    J: np.ndarray,
    drift: np.ndarray,
    s: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r""":meth:`robust_ts.tasks.PoseTask.state` on ``rows`` into ``(e, ė, J, drift)`` (``s``: 33 + 3n floats scratch).

    ``R_e = R_d Rᵀ``, ``θ = log3(R_e)``, ``w_e = R_eᵀω_d − J_ω q̇``,
    ``e_R = Lθ``, ``ė_R = L J_log w_e``, ``J_R = L J_log J_ω``,
    ``drift_R = L(H_log w_e + J_log(R_eᵀω̇_d − w_e×R_eᵀω_d − (J̇q̇)_ω))``.
    """
    n = v.shape[0]
    Re = _matrix(s, 0, 3, 3)
    th, wd, we, dth, dwf, tmp, out, jw = s[9:12], s[12:15], s[15:18], s[18:21], s[21:24], s[24:27], s[27:30], s[30:33]
    JlJw = _matrix(s, 33, 3, n)
    rot = False
    c = 0.0
    for a in range(rows.shape[0]):
        if rows[a] >= 3:
            rot = True
    if rot:
        for i in range(3):
            for j in range(3):
                Re[i, j] = R_d[i, 0] * R[j, 0] + R_d[i, 1] * R[j, 1] + R_d[i, 2] * R[j, 2]
        log3_into(Re, th)
        c = jlog3_coefficient(th[0] * th[0] + th[1] * th[1] + th[2] * th[2])
        for i in range(3):
            wd[i] = Re[0, i] * nu_d[3] + Re[1, i] * nu_d[4] + Re[2, i] * nu_d[5]  # R_eᵀ ω_d
            acc = 0.0
            for k in range(n):
                acc += J6[3 + i, k] * v[k]
            we[i] = wd[i] - acc
        cr0 = we[1] * wd[2] - we[2] * wd[1]
        cr1 = we[2] * wd[0] - we[0] * wd[2]
        cr2 = we[0] * wd[1] - we[1] * wd[0]
        for i in range(3):
            dwf[i] = Re[0, i] * acc_d[3] + Re[1, i] * acc_d[4] + Re[2, i] * acc_d[5] - a6[3 + i]
        dwf[0] -= cr0
        dwf[1] -= cr1
        dwf[2] -= cr2
        jlog3_apply(th, c, we, dth)
        hlog3_apply(th, dth, we, tmp)
        jlog3_apply(th, c, dwf, out)
        for i in range(3):
            out[i] += tmp[i]  # drift_R / L
        for k in range(n):  # J_log J_ω, column by column
            jw[0], jw[1], jw[2] = J6[3, k], J6[4, k], J6[5, k]
            jlog3_apply(th, c, jw, tmp)
            JlJw[0, k], JlJw[1, k], JlJw[2, k] = tmp[0], tmp[1], tmp[2]
    for a in range(rows.shape[0]):
        r = rows[a]
        if r < 3:
            acc = 0.0
            for k in range(n):
                J[a, k] = J6[r, k]
                acc += J6[r, k] * v[k]
            e[a] = p_d[r] - p[r]
            de[a] = nu_d[r] - acc
            drift[a] = acc_d[r] - a6[r]
        else:
            i = r - 3
            e[a] = L_rot * th[i]
            de[a] = L_rot * dth[i]
            drift[a] = L_rot * out[i]
            for k in range(n):
                J[a, k] = L_rot * JlJw[i, k]


@njit(cache=True)
def pose_coordinates(
    p: np.ndarray,
    R: np.ndarray,
    p_d: np.ndarray,
    R_d: np.ndarray,
    rows: np.ndarray,
    L_rot: float,
    x: np.ndarray,
    x_des: np.ndarray,
    s: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """A pose task's coordinates on ``rows``: ``p`` and ``L log3(R)``, and those of the reference (``s``: 6 floats)."""
    log3_into(R, s[0:3])
    log3_into(R_d, s[3:6])
    for a in range(rows.shape[0]):
        r = rows[a]
        x[a] = p[r] if r < 3 else L_rot * s[r - 3]
        x_des[a] = p_d[r] if r < 3 else L_rot * s[r]


@njit(cache=True)
def position_error(
    J6: np.ndarray,
    a6: np.ndarray,
    p: np.ndarray,
    rows: np.ndarray,
    ref: np.ndarray,
    v: np.ndarray,
    e: np.ndarray,
    de: np.ndarray,
    J: np.ndarray,
    drift: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """:class:`~robust_ts.tasks.PositionTask` rows: ``e = x_d − p``, ``ė = ẋ_d − J q̇``, ``drift = ẍ_d − J̇q̇``."""
    n = v.shape[0]
    for a in range(rows.shape[0]):
        r = rows[a]
        acc = 0.0
        for k in range(n):
            J[a, k] = J6[r, k]
            acc += J6[r, k] * v[k]
        e[a] = ref[0, a] - p[r]
        de[a] = ref[1, a] - acc
        drift[a] = ref[2, a] - a6[r]


@njit(cache=True)
def apply_metric(
    S: np.ndarray, J: np.ndarray, e: np.ndarray, de: np.ndarray, drift: np.ndarray, tmp: np.ndarray
) -> None:  # pragma: no cover - compiled
    """``J, e, ė, drift ← S J, S e, S ė, S drift`` (the task metric's coordinates ``x' = S x``).

    Column by column, accumulating ``S[:, b] x_b`` so that the inner loop has no dependency chain.
    """
    m, n = J.shape
    for k in range(n + 3):
        for a in range(m):
            tmp[a] = 0.0
        for b in range(m):
            x = J[b, k] if k < n else (e[b] if k == n else (de[b] if k == n + 1 else drift[b]))
            for a in range(m):
                tmp[a] += S[a, b] * x
        for a in range(m):
            if k < n:
                J[a, k] = tmp[a]
            elif k == n:
                e[a] = tmp[a]
            elif k == n + 1:
                de[a] = tmp[a]
            else:
                drift[a] = tmp[a]


# ----------------------------------------------------------------------------------------------- the law
@njit(cache=True)
def robust_law(
    M: np.ndarray,
    h: np.ndarray,
    J: np.ndarray,
    drift: np.ndarray,
    e: np.ndarray,
    de: np.ndarray,
    tau0: np.ndarray,
    params: np.ndarray,
    phi: float,
    A_lower: float,
    Jc: np.ndarray,
    mu: float,
    tau: np.ndarray,
    vec: np.ndarray,
    scal: np.ndarray,
    work: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r"""Eq. 18 + Eq. 42 (+ null space) after the task error; ``vec`` receives ``[r, u_r, f]`` (3m).

    With ``L Lᵀ = M_k`` and ``X = L⁻¹ Jᵀ``: ``Φ = J M_k⁻¹ Jᵀ = XᵀX``,
    ``J M_k⁻¹ h = Xᵀ L⁻¹ h``, ``J M_k⁻¹ τ₀ = Xᵀ L⁻¹ τ₀``;
    ``Λ_k w = (Φ + δ λ_max I)⁻¹ w`` (``δ > 0`` only near rank loss, σ = √(λmin/λmax) < σ₀);
    ``Ā = λ_max/lo`` and ``A̲ = (λ_min + δ λ_max)/hi`` unless fixed (``params``), given
    (``A_lower > 0``) or the payload bound (``mu = m_max/hi > 0``, point-mass Jacobian ``Jc``):
    by Woodbury, with ``M_up = hi (M_k + μ J_cᵀJ_c)``, ``Y = L⁻¹J_cᵀ``, ``B = XᵀY``,
    ``W = I/μ + YᵀY = L_W L_Wᵀ`` and ``Z = L_W⁻¹ Bᵀ``:
    ``J M_up⁻¹ Jᵀ = (Φ − ZᵀZ)/hi`` and ``A̲`` is its λ_min.
    ``τ = Jᵀ(f − Λ_k J M_k⁻¹ τ₀) + τ₀``. ``work``: :func:`law_work_size` floats.
    """
    n = M.shape[0]
    m = J.shape[0]
    K, alpha, eps = params[0], params[1], params[2]
    c0, c1, c2, lo, hi = params[4], params[5], params[6], params[7], params[8]
    known, sig0, dmax, dt, cmargin, use_null = params[9], params[10], params[11], params[12], params[13], params[14]
    fixed_up, fixed_lo = params[15], params[16]
    nc = m + 5 if mu > 0.0 else m + 2
    o = 0
    L = _matrix(work, o, n, n)
    o += n * n
    X = _matrix(work, o, n, nc)
    o += n * nc
    Phi = _matrix(work, o, m, m)
    o += m * m
    T = _matrix(work, o, m, m)
    o += m * m
    Lp = _matrix(work, o, m, m)
    o += m * m
    lam, sub, r, w = work[o : o + m], work[o + m : o + 2 * m], work[o + 2 * m : o + 3 * m], work[o + 3 * m : o + 4 * m]
    wn, u_r, f = work[o + 4 * m : o + 5 * m], work[o + 5 * m : o + 6 * m], work[o + 6 * m : o + 7 * m]
    o += 7 * m
    if not cholesky(M, L):
        raise ValueError("the known model's M is not positive definite")
    for i in range(n):
        for j in range(m):
            X[i, j] = J[j, i]
        X[i, m] = h[i]
        X[i, m + 1] = tau0[i]
        if mu > 0.0:
            X[i, m + 2], X[i, m + 3], X[i, m + 4] = Jc[0, i], Jc[1, i], Jc[2, i]
    forward_substitute(L, X)
    gram(X, 0, m, Phi)
    lam_min, lam_max = extreme_eigvals(Phi, T, lam, sub, True)
    lam_min = max(lam_min, 0.0)
    if mu > 0.0:  # the payload bound, by Woodbury
        W = _matrix(work, o, 3, 3)
        Zt = _matrix(work, o + 9, 3, m)
        gram(X, m + 2, 3, W)  # YᵀY
        for a in range(3):
            W[a, a] += 1.0 / mu
            for c in range(m):  # Bᵀ = YᵀX
                acc = 0.0
                for k in range(n):
                    acc += X[k, m + 2 + a] * X[k, c]
                Zt[a, c] = acc
        cholesky(W, W)  # in place: reads only entries it has not overwritten yet
        forward_substitute(W, Zt)
        for a in range(m):
            for b in range(a + 1):
                x = (Phi[a, b] - (Zt[0, a] * Zt[0, b] + Zt[1, a] * Zt[1, b] + Zt[2, a] * Zt[2, b])) / hi
                Lp[a, b] = x
                Lp[b, a] = x
        A_lower = extreme_eigvals(Lp, T, lam, sub, True, False)[0]
    sigma = np.sqrt(lam_min / lam_max)
    damping = 0.0
    if sigma < sig0:
        damping = dmax * (1.0 - (sigma / sig0) ** 2)
    # w = drift + αė + Ke + αr (+ J M⁻¹ h); wn = J M⁻¹ τ₀
    for a in range(m):
        r[a] = alpha * e[a] + de[a]
        acc_h = 0.0
        acc_n = 0.0
        for k in range(n):
            acc_h += X[k, a] * X[k, m]
            acc_n += X[k, a] * X[k, m + 1]
        w[a] = drift[a] + alpha * de[a] + K * e[a] + alpha * r[a] + (acc_h if known > 0.5 else 0.0)
        wn[a] = acc_n if use_null > 0.5 else 0.0
    if known > 0.5 or use_null > 0.5:
        shift = damping * lam_max
        for a in range(m):
            Phi[a, a] += shift
        if not cholesky(Phi, Lp):
            raise ValueError("J M⁻¹ Jᵀ is singular: give the controller a singular_threshold > 0")
        if known > 0.5:
            cholesky_solve(Lp, w, w)
        if use_null > 0.5:
            cholesky_solve(Lp, wn, wn)
    # Eq. 42
    z2 = 0.0
    for a in range(m):
        z2 += e[a] * e[a] + de[a] * de[a]
    z = np.sqrt(z2)
    rho = c0 + z * (c1 + c2 * z)
    if fixed_up > 0.0:
        A_up, A_lo = fixed_up, fixed_lo
    elif A_lower > 0.0:
        A_up, A_lo = lam_max / lo, A_lower
    else:
        A_up, A_lo = lam_max / lo, (lam_min + damping * lam_max) / hi
    gain = 0.0
    rr = 0.0
    for a in range(m):
        rr += r[a] * r[a]
    scale = 0.0
    if rho > 0.0:
        if dt > 0.0:
            floor = dt * A_up**3 * rho**2 / (cmargin * A_lo * eps)
            if floor > phi:
                phi = floor
        gnorm = A_up * rho * np.sqrt(rr)
        scale = A_up * rho * rho * A_up / (A_lo * (gnorm + eps * phi))
        gain = (A_up * rho) ** 2 / (A_lo * eps * phi)
    for a in range(m):
        u_r[a] = scale * r[a]
        f[a] = w[a] + u_r[a]
    for i in range(n):
        acc = 0.0
        for a in range(m):
            acc += J[a, i] * (f[a] - wn[a])
        tau[i] = acc + (tau0[i] if use_null > 0.5 else 0.0)
    ee = 0.0
    for a in range(m):
        vec[a] = r[a]
        vec[m + a] = u_r[a]
        vec[2 * m + a] = f[a]
        ee += e[a] * e[a]
    scal[0] = rho
    scal[1] = phi
    scal[2] = A_up
    scal[3] = A_lo
    scal[4] = 0.5 * K * ee + 0.5 * rr
    scal[5] = gain
    scal[6] = sigma
    scal[7] = damping


@njit(cache=True)
def point_jacobian(J6: np.ndarray, R: np.ndarray, offset: np.ndarray, Jc: np.ndarray) -> None:  # pragma: no cover
    """World-aligned Jacobian of the point at ``offset`` in the frame: ``J_c = J_lin − [R o]_× J_ω`` (v + ω × r)."""
    rx = R[0, 0] * offset[0] + R[0, 1] * offset[1] + R[0, 2] * offset[2]
    ry = R[1, 0] * offset[0] + R[1, 1] * offset[1] + R[1, 2] * offset[2]
    rz = R[2, 0] * offset[0] + R[2, 1] * offset[1] + R[2, 2] * offset[2]
    for k in range(J6.shape[1]):
        wx, wy, wz = J6[3, k], J6[4, k], J6[5, k]
        Jc[0, k] = J6[0, k] + wy * rz - wz * ry
        Jc[1, k] = J6[1, k] + wz * rx - wx * rz
        Jc[2, k] = J6[2, k] + wx * ry - wy * rx


@njit(cache=True)
def payload_lower_bound(
    M: np.ndarray,
    J: np.ndarray,
    J6: np.ndarray,
    R: np.ndarray,
    hi: float,
    armature: np.ndarray,
    mass: float,
    offset: np.ndarray,
    work: np.ndarray,
) -> float:  # pragma: no cover - compiled
    r""":class:`~robust_ts.bounds.PayloadBounds`' ``A̲ = λ_min(J M_up⁻¹ Jᵀ)`` with no second CRBA (any armature).

    CRBA is linear in the inertias, so the heaviest model's inertia is
    ``M_up = hi (M_k − diag(armature)) + diag(armature) + m J_cᵀ J_c`` with
    ``J_c = J_lin − [R o]_× J_ω`` the Jacobian of the point mass at offset ``o``.
    ``work``: ``n² + 3n + n m + 2m² + 2m`` floats.
    """
    n = M.shape[0]
    m = J.shape[0]
    o = 0
    Mu = _matrix(work, o, n, n)
    o += n * n
    L = _matrix(work, o, n, n)
    o += n * n
    Jc = _matrix(work, o, 3, n)
    o += 3 * n
    X = _matrix(work, o, n, m)
    o += n * m
    P = _matrix(work, o, m, m)
    o += m * m
    T = _matrix(work, o, m, m)
    o += m * m
    lam, sub = work[o : o + m], work[o + m : o + 2 * m]
    point_jacobian(J6, R, offset, Jc)
    for i in range(n):
        for j in range(i + 1):
            x = hi * M[i, j] + mass * (Jc[0, i] * Jc[0, j] + Jc[1, i] * Jc[1, j] + Jc[2, i] * Jc[2, j])
            if i == j:
                x += (1.0 - hi) * armature[i]
            Mu[i, j] = x
            Mu[j, i] = x
    if not cholesky(Mu, L):
        raise ValueError("the payload bound's M_up is not positive definite")
    for i in range(n):
        for a in range(m):
            X[i, a] = J[a, i]
    forward_substitute(L, X)
    gram(X, 0, m, P)
    return extreme_eigvals(P, T, lam, sub, True, False)[0]


@njit(cache=True)
def law_work_size(n: int, m: int) -> int:  # pragma: no cover - compiled
    """Floats of scratch :func:`robust_law` needs."""
    return n * n + n * (m + 5) + 3 * m * m + 7 * m + 9 + 3 * m


@njit(cache=True)
def work_size(n: int, m: int) -> int:  # pragma: no cover - compiled
    """Floats of scratch :func:`task_step` needs."""
    bound = 2 * n * n + 3 * n + n * m + 2 * m * m + 2 * m
    return 6 * n + m * n + 4 * m + 33 + 3 * n + 12 + 6 + n + 3 * n + max(law_work_size(n, m), bound)


@njit(cache=True)
def task_step(
    t: float,
    q: np.ndarray,
    v: np.ndarray,
    M: np.ndarray,
    h: np.ndarray,
    Jw: np.ndarray,
    Ri: np.ndarray,
    pi: np.ndarray,
    vi: np.ndarray,
    agf: np.ndarray,
    fc: np.ndarray,
    ic: np.ndarray,
    out: np.ndarray,
    work: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r"""One whole control step after ``crba`` (world convention) and ``nonLinearEffects``.

    Args:
        t, q, v: Time and state.
        M, h, Jw: ``data.M``, ``data.nle``, ``data.J`` (world joint Jacobians).
        Ri, pi, vi, agf: The frame's parent joint: ``oMi`` rotation and translation,
            ``data.v`` and ``data.a_gf`` (6-vectors, linear first).
        fc: Constants: :data:`PARAMS`, then ``R_if`` (9, row-major), ``p_if`` (3), gravity (3),
            payload offset (3), armature (n), ``q_rest`` (n), the task metric (m², row-major)
            and the packed reference (see :func:`robust_ts.trajectories.evaluate_packed_position`).
        ic: ``[n, m, pose, reference kind, metric, payload bound]``, task rows (m), support mask (n).
        out: ``[τ (n) | e, ė, r, u_r, f (5m) | diagnostics (8) | x, x_d, e, ė, drift of the task (5m) |
            its Jacobian (m × n) | reference buffer (24 or 3m)]`` (``e``, ``ė`` first in the controller's coordinates,
            after the task metric, then in the task's); with reference kind 0 the caller writes
            the reference buffer first.
        work: Scratch of :func:`work_size` floats.
    """
    n, m, pose, kind, use_metric, use_payload = ic[0], ic[1], ic[2], ic[3], ic[4], ic[5]
    rows = ic[IC_HEAD : IC_HEAD + m]
    mask = ic[IC_HEAD + m : IC_HEAD + m + n]
    params = fc[:NP]
    o = NP
    Rif = _matrix(fc, o, 3, 3)
    pif = fc[o + 9 : o + 12]
    g = fc[o + 12 : o + 15]
    offset = fc[o + 15 : o + 18]
    o += 18
    armature = fc[o : o + n]
    q_rest = fc[o + n : o + 2 * n]
    o += 2 * n
    S = _matrix(fc, o, m, m)
    o += m * m
    packed = fc[o:]
    tau = out[:n]
    vec = out[n : n + 5 * m]
    scal = out[n + 5 * m : n + 5 * m + 8]
    task = _matrix(out, n + 5 * m + 8, 4, m)
    task_drift = out[n + 9 * m + 8 : n + 10 * m + 8]
    task_J = _matrix(out, n + 10 * m + 8, m, n)
    refbuf = out[n + 10 * m + 8 + m * n :]
    # scratch
    w = 0
    J6 = _matrix(work, w, 6, n)
    w += 6 * n
    J = _matrix(work, w, m, n)
    w += m * n
    e, de, drift, tmp = (
        work[w : w + m],
        work[w + m : w + 2 * m],
        work[w + 2 * m : w + 3 * m],
        work[w + 3 * m : w + 4 * m],
    )
    w += 4 * m
    s = work[w : w + 33 + 3 * n]
    w += 33 + 3 * n
    R = _matrix(work, w, 3, 3)
    p = work[w + 9 : w + 12]
    w += 12
    a6 = work[w : w + 6]
    w += 6
    tau0 = work[w : w + n]
    w += n
    Jc = _matrix(work, w, 3, n)
    w += 3 * n
    rest = work[w:]

    frame_terms(Ri, pi, vi, agf, Jw, mask, Rif, pif, g, R, p, J6, a6)
    if pose:
        p_d, R_d, nu_d, acc_d = refbuf[0:3], _matrix(refbuf, 3, 3, 3), refbuf[12:18], refbuf[18:24]
        if kind > 0:
            evaluate_packed_pose(kind, packed, t, p_d, R_d, nu_d, acc_d)
        pose_error(J6, a6, p, R, rows, p_d, R_d, nu_d, acc_d, v, params[21], e, de, J, drift, s)
        pose_coordinates(p, R, p_d, R_d, rows, params[21], task[0], task[1], s)
    else:
        ref = _matrix(refbuf, 0, 3, m)
        if kind > 0:
            evaluate_packed_position(kind, packed, t, ref)
        position_error(J6, a6, p, rows, ref, v, e, de, J, drift)
        for a in range(m):
            task[0, a] = p[rows[a]]
            task[1, a] = ref[0, a]
    for a in range(m):  # the task coordinates of the sample, before the task metric
        task[2, a] = e[a]
        task[3, a] = de[a]
        task_drift[a] = drift[a]
        for k in range(n):
            task_J[a, k] = J[a, k]
    if use_metric:
        apply_metric(S, J, e, de, drift, tmp)
    A_lower, mu = 0.0, 0.0
    if use_payload == 1:  # no armature: Woodbury inside the law
        point_jacobian(J6, R, offset, Jc)
        mu = params[19] / params[8]
    elif use_payload == 2:
        A_lower = payload_lower_bound(M, J, J6, R, params[8], armature, params[19], offset, rest)
    for k in range(n):
        tau0[k] = 0.0
    if params[14] > 0.5:
        for k in range(n):
            tau[k] = params[17] * (q_rest[k] - q[k]) - params[18] * v[k]
        if params[20] > 0.5:
            for i in range(n):
                acc = 0.0
                for k in range(n):
                    acc += M[i, k] * tau[k]
                tau0[i] = acc
        else:
            for k in range(n):
                tau0[k] = tau[k]
    phi = params[3]
    if params[22] > 0.0:
        phi = max(params[22] * np.exp(-params[23] * t), params[24])
    for a in range(m):
        vec[a] = e[a]
        vec[m + a] = de[a]
    robust_law(M, h, J, drift, e, de, tau0, params, phi, A_lower, Jc, mu, tau, vec[2 * m :], scal, rest)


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
    """:func:`pose_error` with fresh outputs, plus ``x`` and ``x_d`` (``p`` and ``L log3 R`` on ``rows``).

    For analysing long runs (:meth:`robust_ts.tasks.PoseTask.state_compiled`), not the control step.
    """
    n = v.shape[0]
    m = rows.shape[0]
    e, de, drift, x, x_des = np.empty(m), np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    J = np.empty((m, n))
    pose_error(J6, a6, p, R, rows, p_d, R_d, nu_d, acc_d, v, L_rot, e, de, J, drift, np.empty(33 + 3 * n))
    pose_coordinates(p, R, p_d, R_d, rows, L_rot, x, x_des, np.empty(6))
    return e, de, J, drift, x, x_des


# ------------------------------------------------------------------------------------ the packed entry point
#: Pinocchio buffers :func:`task_step_packed` reads through their addresses, in this order.
BUFFERS = ("M", "nle", "J", "oMi.rotation", "oMi.translation", "v", "a_gf")
#: Head of the integer vector of :func:`task_step_packed`: the buffer addresses, then the sizes of ``fc`` and ``out``.
PACKED_HEAD = len(BUFFERS) + 2


@njit(cache=True)
def task_step_packed(
    t: float, q: np.ndarray, v: np.ndarray, block: np.ndarray, ints: np.ndarray
) -> None:  # pragma: no cover - compiled
    """:func:`task_step` with its arguments packed into two arrays, so that a call unboxes 5 arguments, not 14.

    ``ints`` = the addresses of the Pinocchio buffers :data:`BUFFERS` (column-major ``M``,
    ``J`` and ``R_i``; they live as long as the ``Data`` the caller holds and never move),
    ``len(fc)``, ``len(out)``, then ``ic``; ``block`` = ``[fc | out | work]``. Every array
    is rebuilt from its address: views of such arrays carry no reference count, so the
    kernel's many small views cost no atomic increments (about 40 cycles each otherwise).
    """
    ints = carray(_as_int_pointer(ints.ctypes.data), ints.shape)
    n = ints[PACKED_HEAD]
    M = farray(_as_pointer(ints[0]), (n, n))
    h = carray(_as_pointer(ints[1]), (n,))
    Jw = farray(_as_pointer(ints[2]), (6, n))
    Ri = farray(_as_pointer(ints[3]), (3, 3))
    pi = carray(_as_pointer(ints[4]), (3,))
    vi = carray(_as_pointer(ints[5]), (6,))
    agf = carray(_as_pointer(ints[6]), (6,))
    nf, no = ints[len(BUFFERS)], ints[len(BUFFERS) + 1]
    whole = carray(_as_pointer(block.ctypes.data), block.shape)
    fc, out, work = whole[:nf], whole[nf : nf + no], whole[nf + no :]
    task_step(t, q, v, M, h, Jw, Ri, pi, vi, agf, fc, ints[PACKED_HEAD:], out, work)
