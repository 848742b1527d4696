"""Small dense linear algebra for the control step: Cholesky, triangular solves, Gram matrices, extreme eigenvalues."""

from __future__ import annotations

import numpy as np
from numba import njit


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
def _laguerre_step(
    p: float, dp: float, ddp: float, m: int, x: float, direction: float, scale: float
) -> tuple[float, float, bool]:  # pragma: no cover - compiled
    r"""One step of Laguerre's iteration from ``x`` given ``p(x), p'(x), p''(x)`` of a degree-``m`` polynomial.

    ``G = p'/p``, ``H = G² − p''/p``, ``x ← x − m/(G ± √((m−1)(mH − G²)))`` (the sign of ``G``).
    Returns ``(x, direction, done)``: done when ``p(x) = 0``, when the step falls to round-off of
    ``scale`` (then it is taken) or when it turns back against the first step's ``direction`` (then
    it is not: ``x`` is at the root to round-off of ``p``).
    """
    if p == 0.0:
        return x, direction, True
    inv = 1.0 / p
    G = dp * inv
    H = G * G - ddp * inv
    disc = np.sqrt(max((m - 1) * (m * H - G * G), 0.0))
    den = G + disc if G >= 0.0 else G - disc
    if den == 0.0:
        return x, direction, True
    step = m / den
    if direction == 0.0:
        direction = -step
    elif step * direction > 0.0:
        return x, direction, True
    return x - step, direction, abs(step) <= 4e-16 * scale


@njit(cache=True)
def _laguerre_extreme(
    d: np.ndarray, e: np.ndarray, first: int, last: int, x: float, scale: float
) -> float:  # pragma: no cover - compiled
    r"""The eigenvalue of the tridiagonal block ``first..last`` of ``(d, e)`` nearest a start ``x`` outside it.

    Laguerre's iteration (:func:`_laguerre_step`) on ``p(x) = det(xI − T)``
    (``p_k = (x − d_k) p_{k−1} − e_{k−1}² p_{k−2}``, with ``p'`` and ``p''`` by the same recurrence).
    For a polynomial with real roots it moves monotonically from outside to the extreme root,
    cubically once close (an unreduced block has simple eigenvalues).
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
        x, direction, done = _laguerre_step(p1, q1, r1, m, x, direction, scale)
        if done:
            return x
    return x


@njit(cache=True)
def _laguerre_pair(
    d: np.ndarray, e: np.ndarray, first: int, last: int, lo: float, hi: float, scale: float
) -> tuple[float, float]:  # pragma: no cover - compiled
    """Both extreme eigenvalues of a block: :func:`_laguerre_extreme` from ``lo`` and from ``hi``, in lockstep.

    The two iterations are independent: one pass of the recurrence evaluates both polynomials, so
    that their dependency chains overlap instead of following each other (the arithmetic of each is
    that of :func:`_laguerre_extreme`, to the bit).
    """
    m = last - first + 1
    if m == 1:
        return d[first], d[first]
    dir_lo, dir_hi = 0.0, 0.0
    done_lo, done_hi = False, False
    for _ in range(60):
        p0, p1, q1, r1, q0, r0 = 0.0, 1.0, 0.0, 0.0, 0.0, 0.0  # at lo
        u0, u1, v1, w1, v0, w0 = 0.0, 1.0, 0.0, 0.0, 0.0, 0.0  # at hi
        b2 = 0.0
        for k in range(first, last + 1):
            t = lo - d[k]
            p2 = t * p1 - b2 * p0
            q2 = p1 + t * q1 - b2 * q0
            r2 = 2.0 * q1 + t * r1 - b2 * r0
            p0, p1, q0, q1, r0, r1 = p1, p2, q1, q2, r1, r2
            s = hi - d[k]
            u2 = s * u1 - b2 * u0
            v2 = u1 + s * v1 - b2 * v0
            w2 = 2.0 * v1 + s * w1 - b2 * w0
            u0, u1, v0, v1, w0, w1 = u1, u2, v1, v2, w1, w2
            b2 = e[k] * e[k]
        if not done_lo:
            lo, dir_lo, done_lo = _laguerre_step(p1, q1, r1, m, lo, dir_lo, scale)
        if not done_hi:
            hi, dir_hi, done_hi = _laguerre_step(u1, v1, w1, m, hi, dir_hi, scale)
        if done_lo and done_hi:
            break
    return lo, hi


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
        if want_max:
            lo, hi = _laguerre_pair(d, e, first, k, lo - pad, hi + pad, scale)
            lam_min, lam_max = min(lam_min, lo), max(lam_max, hi)
        else:
            lam_min = min(lam_min, _laguerre_extreme(d, e, first, k, lo - pad, scale))
        first = k + 1
    return lam_min, lam_max if want_max else np.nan
