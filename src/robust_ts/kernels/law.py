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

from typing import Any

import numpy as np
from numba import njit

from robust_ts.kernels.abi import BoundsKind, Diag, Flag, Gains, Param
from robust_ts.kernels.frames import point_jacobian
from robust_ts.kernels.layout import Layout
from robust_ts.kernels.linalg import (
    cholesky,
    cholesky_solve,
    cholesky_solve_two,
    extreme_eigvals,
    extreme_eigvals_two,
    forward_substitute,
    gram,
)
from robust_ts.kernels.pointers import check_scratch, matrix_view

#: The spectrum :func:`operational_space` writes: ``λ_min``, ``λ_max`` of ``Λ⁻¹``, the smallest singular value σ of
#: ``J``, the damping δ it chose, and the payload bound's lower eigenvalue (0 without one).
SPEC_LAYOUT = Layout(
    "law spectrum", [("lam_min", 1), ("lam_max", 1), ("sigma", 1), ("damping", 1), ("payload_lower", 1)]
)
SPEC_LAM_MIN, SPEC_LAM_MAX, SPEC_SIGMA, SPEC_DAMPING, SPEC_PAYLOAD_LOWER = (
    SPEC_LAYOUT.offset(name) for name in SPEC_LAYOUT.fields
)
SPEC_SIZE = SPEC_LAYOUT.size


@njit(cache=True)
def task_acceleration(
    e: np.ndarray,
    de: np.ndarray,
    drift: np.ndarray,
    params: np.ndarray,
    flags: np.ndarray,
    r: np.ndarray,
    w: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """``r = αe + ė`` and the task acceleration ``w`` fed through ``Λ_k``: ``ẍ_d − J̇q̇ + αė + Ke + αr``
    (Eq. 18) or, for the operational-space baseline, ``ẍ_d − J̇q̇ + K_d ė + K_p e``."""
    K, alpha = params[Param.K], params[Param.ALPHA]
    osc = flags[Flag.GAINS] == Gains.OSC
    kp, kd = params[Param.OSC_KP], params[Param.OSC_KD]
    for a in range(e.shape[0]):
        r[a] = alpha * e[a] + de[a]
        if osc:
            w[a] = drift[a] + kd * de[a] + kp * e[a]
        else:
            w[a] = drift[a] + alpha * de[a] + K * e[a] + alpha * r[a]


def operational_space_work_size(n: int, m: int) -> int:
    """Floats of scratch :func:`operational_space` needs (it checks)."""
    return n * n + n * (m + 5) + 3 * m * m + 4 * m + 9 + 3 * m


@njit(cache=True, inline="always")
def scratch_offsets(n: int, m: int, woodbury: bool) -> tuple[int, int, int, int]:  # pragma: no cover - compiled
    """How :func:`operational_space` carves its scratch: the columns ``nc`` of ``X`` (after ``L``, n × n, at 0
    and ``X``, n × nc, at n²), then the offsets of ``Φ, T, L_Φ`` (m × m each), of the four spectra (m each)
    and of the payload bound's Woodbury block (``W``, 3 × 3, then ``Z``, 3 × m). The one place it is written."""
    nc = m + 5 if woodbury else m + 2
    o_phi = n * n + n * nc
    o_spectra = o_phi + 3 * m * m
    return nc, o_phi, o_spectra, o_spectra + 4 * m


@njit(cache=True)
def operational_factors(
    work: np.ndarray, n: int, m: int, woodbury: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """Views of what :func:`operational_space` left in its scratch ``work``: ``L`` (the Cholesky factor of
    ``M_k``, diagonal inverted), ``X = L⁻¹[Jᵀ | h | τ₀ (| J_cᵀ)]``, with its payload bound (``woodbury``)
    ``Z = L_W⁻¹ X_cᵀ X_J`` of ``J M_up⁻¹ Jᵀ = (Φ − ZᵀZ)/hi``, and ``L_Φ``, the factor of ``Φ + δλ_max I`` (of
    ``Φ`` itself when the damping ``δ`` is 0; none when the law neither knows the dynamics nor has a null
    space). The general derived ρ reads them instead of forming them again; ``tests/test_derived_rho_kernel.py``
    checks them."""
    nc, o_phi, _, o_woodbury = scratch_offsets(n, m, woodbury)
    L, X = matrix_view(work, 0, n, n), matrix_view(work, n * n, n, nc)
    return L, X, matrix_view(work, o_woodbury + 9, 3, m), matrix_view(work, o_phi + 2 * m * m, m, m)


@njit(cache=True)
def operational_space(
    M: np.ndarray,
    h: np.ndarray,
    J: np.ndarray,
    tau0: np.ndarray,
    Jc: Any,
    mu: float,
    params: np.ndarray,
    flags: np.ndarray,
    w: np.ndarray,
    wn: np.ndarray,
    spec: np.ndarray,
    work: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r"""The operational-space core: ``w ← Λ_k (w + J M_k⁻¹ h_k)`` and ``wn = Λ_k J M_k⁻¹ τ₀``, in place.

    With :attr:`Flag.KNOWN_DYNAMICS` off, ``w`` is left as it is (the paper's ``Λ_k = I, μ_k = 0``);
    ``wn`` is 0 without a null-space posture. ``spec`` receives ``λ_min, λ_max`` of ``Φ``, ``σ``,
    the damping ``δ`` and, when ``mu = m_max/hi > 0`` (payload bound, point-mass Jacobian ``Jc``),
    ``A̲ = λ_min(J M_up⁻¹ Jᵀ)`` by Woodbury: with ``M_up = hi (M_k + μ J_cᵀJ_c)``, ``Y = L⁻¹J_cᵀ``,
    ``W = I/μ + YᵀY = L_W L_Wᵀ`` and ``Z = L_W⁻¹ YᵀX_J``: ``J M_up⁻¹ Jᵀ = (Φ − ZᵀZ)/hi``.
    ``Jc = None`` (no payload bound) compiles none of that.
    """
    n, m = M.shape[0], J.shape[0]
    known, use_null = flags[Flag.KNOWN_DYNAMICS] != 0, flags[Flag.NULL_SPACE] != 0
    woodbury = False
    if Jc is not None:
        woodbury = mu > 0.0
    nc, o_phi, o_spectra, o = scratch_offsets(n, m, woodbury)
    L = matrix_view(work, 0, n, n)
    X = matrix_view(work, n * n, n, nc)
    Phi, T = matrix_view(work, o_phi, m, m), matrix_view(work, o_phi + m * m, m, m)
    Lp = matrix_view(work, o_phi + 2 * m * m, m, m)
    lam, sub = work[o_spectra : o_spectra + m], work[o_spectra + m : o_spectra + 2 * m]
    lam2, sub2 = work[o_spectra + 2 * m : o_spectra + 3 * m], work[o_spectra + 3 * m : o_spectra + 4 * m]
    check_scratch(o + (9 + 3 * m if woodbury else 0), work)
    if not cholesky(M, L):
        raise ValueError("the known model's M is not positive definite")
    for i in range(n):
        for j in range(m):
            X[i, j] = J[j, i]
        X[i, m] = h[i]
        X[i, m + 1] = tau0[i]
        if Jc is not None:
            if woodbury:
                X[i, m + 2], X[i, m + 3], X[i, m + 4] = Jc[0, i], Jc[1, i], Jc[2, i]
    forward_substitute(L, X)
    gram(X, 0, m, Phi)
    lam_min, lam_max = 0.0, 0.0
    spec[SPEC_PAYLOAD_LOWER] = 0.0
    if Jc is not None:
        if woodbury:  # the payload bound's J M_up⁻¹ Jᵀ (in Lp until Φ's factor), both spectra at once
            _woodbury_matrix(X, Phi, mu, params[Param.MASS_HI], Lp, work[o:])
            lam_min, lam_max, spec[SPEC_PAYLOAD_LOWER] = extreme_eigvals_two(Phi, Lp, T, lam, sub, lam2, sub2)
    if not woodbury:
        lam_min, lam_max = extreme_eigvals(Phi, T, lam, sub, True, True)
    lam_min = max(lam_min, 0.0)
    sigma = np.sqrt(lam_min / lam_max)
    sig0 = params[Param.SIGMA0]
    damping = params[Param.MAX_DAMPING] * (1.0 - (sigma / sig0) ** 2) if sigma < sig0 else 0.0
    spec[SPEC_LAM_MIN], spec[SPEC_LAM_MAX], spec[SPEC_SIGMA], spec[SPEC_DAMPING] = lam_min, lam_max, sigma, damping
    for a in range(m):
        acc_h = 0.0
        acc_n = 0.0
        for k in range(n):
            acc_h += X[k, a] * X[k, m]
            acc_n += X[k, a] * X[k, m + 1]
        w[a] = w[a] + (acc_h if known else 0.0)
        wn[a] = acc_n if use_null else 0.0
    if known or use_null:
        shift = damping * lam_max
        for a in range(m):
            Phi[a, a] += shift
        if not cholesky(Phi, Lp):
            raise ValueError("J M⁻¹ Jᵀ is singular: give the controller a singular_threshold > 0")
        if known and use_null:
            cholesky_solve_two(Lp, w, wn)
        elif known:
            cholesky_solve(Lp, w, w)
        elif use_null:
            cholesky_solve(Lp, wn, wn)


@njit(cache=True)
def _woodbury_matrix(
    X: np.ndarray, Phi: np.ndarray, mu: float, hi: float, P: np.ndarray, work: np.ndarray
) -> None:  # pragma: no cover - compiled
    """``P = (Φ − ZᵀZ)/hi = J M_up⁻¹ Jᵀ`` of :func:`operational_space` (``work``: 9 + 3m floats)."""
    n, m = X.shape[0], Phi.shape[0]
    W = matrix_view(work, 0, 3, 3)
    Zt = matrix_view(work, 9, 3, m)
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
            P[a, b] = x
            P[b, a] = x


@njit(cache=True)
def polynomial_rho(e: np.ndarray, de: np.ndarray, params: np.ndarray) -> float:  # pragma: no cover - compiled
    """``ρ = c₀ + c₁‖Z‖ + c₂‖Z‖²`` with ``Z = [e; ė]`` (paper Eq. 27, 55)."""
    z2 = 0.0
    for a in range(e.shape[0]):
        z2 += e[a] * e[a] + de[a] * de[a]
    z = np.sqrt(z2)
    return params[Param.RHO_C0] + z * (params[Param.RHO_C1] + params[Param.RHO_C2] * z)


@njit(cache=True)
def robust_term(
    e: np.ndarray,
    r: np.ndarray,
    rho: float,
    phi: float,
    spec: np.ndarray,
    A_lower_formed: float,
    params: np.ndarray,
    flags: np.ndarray,
    u_r: np.ndarray,
    scal: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r"""Eq. 42 with its eigenvalue bounds, the sampled-data floor and the step's scalar diagnostics.

    ``Ā = λ_max/lo``; ``A̲ = (λ_min + δλ_max)/hi`` (mass interval; near rank loss the damped
    ``λ_min`` stands in, and the proof's bound is not claimed), the payload bound's
    ``λ_min(J M_up⁻¹ Jᵀ) + δλ_max/hi`` (from ``spec`` or ``A_lower_formed``), fixed, or given per
    step. With a control period ``dt`` the floor ``φ ≥ dt Ā³ρ²/(g A̲ ε)`` keeps the layer's loop gain ``dt Ā κ ≤ g``.
    ``scal`` receives the :class:`~robust_ts.kernels.abi.Diag` scalars.
    """
    m = e.shape[0]
    K, eps = params[Param.K], params[Param.EPSILON]
    lam_min, lam_max, damping = spec[SPEC_LAM_MIN], spec[SPEC_LAM_MAX], spec[SPEC_DAMPING]
    kind = flags[Flag.BOUNDS]
    if kind == BoundsKind.FIXED or kind == BoundsKind.GIVEN:
        A_up, A_lo = params[Param.FIXED_UPPER], params[Param.FIXED_LOWER]
    elif kind == BoundsKind.PAYLOAD:  # near rank loss the mass interval's damping shift δλ_max/hi keeps A̲ > 0
        A_up = lam_max / params[Param.MASS_LO]
        A_lo = (A_lower_formed if A_lower_formed > 0.0 else spec[SPEC_PAYLOAD_LOWER]) + damping * lam_max / params[
            Param.MASS_HI
        ]
    else:
        A_up, A_lo = lam_max / params[Param.MASS_LO], (lam_min + damping * lam_max) / params[Param.MASS_HI]
    rr = 0.0
    ee = 0.0
    for a in range(m):
        rr += r[a] * r[a]
        ee += e[a] * e[a]
    gain = 0.0
    scale = 0.0
    if rho > 0.0:
        dt = params[Param.CONTROL_PERIOD]
        if dt > 0.0:
            floor = dt * A_up**3 * rho**2 / (params[Param.MAX_LOOP_GAIN] * A_lo * eps)
            if floor > phi:
                phi = floor
        gnorm = A_up * rho * np.sqrt(rr)
        scale = A_up * rho * rho * A_up / (A_lo * (gnorm + eps * phi))
        gain = (A_up * rho) ** 2 / (A_lo * eps * phi)
    for a in range(m):
        u_r[a] = scale * r[a]
    scal[Diag.RHO] = rho
    scal[Diag.PHI] = phi
    scal[Diag.A_UPPER] = A_up
    scal[Diag.A_LOWER] = A_lo
    scal[Diag.V] = 0.5 * K * ee + 0.5 * rr
    scal[Diag.GAIN] = gain
    scal[Diag.SIGMA] = spec[SPEC_SIGMA]
    if spec[SPEC_SIGMA] < params[Param.MIN_SIGMA]:
        params[Param.MIN_SIGMA] = spec[SPEC_SIGMA]
    scal[Diag.DAMPING] = damping


@njit(cache=True)
def joint_torque(
    J: np.ndarray,
    w: np.ndarray,
    u_r: np.ndarray,
    wn: np.ndarray,
    tau0: np.ndarray,
    flags: np.ndarray,
    f: np.ndarray,
    tau: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """``f = Λ_k w + u_r`` (Eq. 18) and ``τ = Jᵀ(f − Λ_k J M_k⁻¹ τ₀) + τ₀``."""
    n, m = J.shape[1], J.shape[0]
    use_null = flags[Flag.NULL_SPACE] != 0
    for a in range(m):
        f[a] = w[a] + u_r[a]
    for i in range(n):
        acc = 0.0
        for a in range(m):
            acc += J[a, i] * (f[a] - wn[a])
        tau[i] = acc + (tau0[i] if use_null else 0.0)


def payload_lower_bound_work_size(n: int, m: int) -> int:
    """Floats of scratch :func:`payload_lower_bound` carves (it checks)."""
    return 2 * n * n + 3 * n + n * m + 2 * m * m + 2 * m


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
    r""":class:`~robust_ts.uncertainty.bounds.PayloadBounds`' ``A̲ = λ_min(J M_up⁻¹ Jᵀ)`` with no second CRBA.

    CRBA is linear in the inertias, so the heaviest model's inertia is
    ``M_up = hi (M_k − diag(armature)) + diag(armature) + m J_cᵀ J_c`` with
    ``J_c = J_lin − [R o]_× J_ω`` the Jacobian of the point mass at offset ``o``.
    ``work``: :func:`payload_lower_bound_work_size` floats (checked).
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
    check_scratch(o + 2 * m, work)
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
