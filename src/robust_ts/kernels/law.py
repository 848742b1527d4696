r"""Eq. 18 + Eq. 42 with the m ≤ n generalisation: the one implementation of the law in the library.

With ``L Lᵀ = M_k`` (Cholesky) and ``X = L⁻¹ [Jᵀ | h_k | τ₀]`` (one triangular sweep):

.. math::
    \Phi &= J M_k^{-1} J^\top = X_J^\top X_J, \qquad
    \sigma = \sqrt{\lambda_{min}(\Phi)/\lambda_{max}(\Phi)}, \qquad
    \delta = \delta_{max}(1 - \sigma^2/\sigma_0^2)\ \text{if}\ \sigma < \sigma_0 \\
    \Lambda_k &= (\Phi + \delta\lambda_{max} I)^{-1}, \qquad
    \mu_k = \Lambda_k (J M_k^{-1} h_k - \dot J\dot q) \\
    f &= \Lambda_k(\ddot x_d + \alpha\dot e + K e + \alpha r) + \mu_k + u_r
       = \Lambda_k w + u_r &&\text{(Eq. 18)} \\
    u_r &= \frac{\gamma\,\rho\,\bar A}{\underline A(\|\gamma\| + \varepsilon\varphi)},\quad \gamma = \bar A\rho r
       &&\text{(Eq. 42)} \\
    \tau &= J^\top (f - \Lambda_k J M_k^{-1}\tau_0) + \tau_0 &&\text{(null space, m < n)}

in four steps that the control step (:mod:`robust_ts.kernels.step`) and the
controllers' Python path (a task, reference or bound with no compiled form) share:
:func:`task_acceleration` (``r`` and ``w``), :func:`operational_space` (the core:
factorisation, spectrum, damping, ``Λ_k w`` and ``Λ_k J M_k⁻¹ τ₀``; also the
baselines' core), :func:`robust_term` (the bounds, the sampled-data floor and
Eq. 42) and :func:`joint_torque`. The eigenvalues come from Householder
tridiagonalisation and Laguerre's iteration (:func:`~robust_ts.kernels.linalg.extreme_eigvals`),
the payload bound's ``J M_up⁻¹ Jᵀ`` by Woodbury from the same factor.
Every slot and flag is named in :mod:`robust_ts.kernels.abi`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from robust_ts.kernels.frames import point_jacobian
from robust_ts.kernels.linalg import cholesky, cholesky_solve, extreme_eigvals, forward_substitute, gram
from robust_ts.kernels.pointers import matrix_view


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
    L = matrix_view(work, o, n, n)
    o += n * n
    X = matrix_view(work, o, n, nc)
    o += n * nc
    Phi = matrix_view(work, o, m, m)
    o += m * m
    T = matrix_view(work, o, m, m)
    o += m * m
    Lp = matrix_view(work, o, m, m)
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
        W = matrix_view(work, o, 3, 3)
        Zt = matrix_view(work, o + 9, 3, m)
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
    Mu = matrix_view(work, o, n, n)
    o += n * n
    L = matrix_view(work, o, n, n)
    o += n * n
    Jc = matrix_view(work, o, 3, n)
    o += 3 * n
    X = matrix_view(work, o, n, m)
    o += n * m
    P = matrix_view(work, o, m, m)
    o += m * m
    T = matrix_view(work, o, m, m)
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
