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
def backward_substitute(L: np.ndarray, X: np.ndarray) -> None:  # pragma: no cover - compiled
    """``X ← L⁻ᵀ X`` in place for a factor of :func:`cholesky` (row by row from the last, all columns at once)."""
    n = L.shape[0]
    c = X.shape[1]
    for i in range(n - 1, -1, -1):
        for k in range(i + 1, n):
            lki = L[k, i]
            for j in range(c):
                X[i, j] -= lki * X[k, j]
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
def cholesky_solve_two(L: np.ndarray, b: np.ndarray, c: np.ndarray) -> None:  # pragma: no cover - compiled
    """:func:`cholesky_solve` of two vectors in place, in one pair of sweeps (the same arithmetic for each)."""
    n = L.shape[0]
    for i in range(n):
        acc, acc2 = b[i], c[i]
        for k in range(i):
            acc -= L[i, k] * b[k]
            acc2 -= L[i, k] * c[k]
        b[i], c[i] = acc * L[i, i], acc2 * L[i, i]
    for i in range(n - 1, -1, -1):
        acc, acc2 = b[i], c[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * b[k]
            acc2 -= L[k, i] * c[k]
        b[i], c[i] = acc * L[i, i], acc2 * L[i, i]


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
    """Householder reduction of a small symmetric ``A`` to tridiagonal ``(d, e)`` (``T``: scratch; ``T`` may be ``A``).

    ``T ← H T H`` with ``H = I − β v vᵀ``: ``p = β T v``, ``q = p − ½β(vᵀp) v``,
    ``T ← T − v qᵀ − q vᵀ``; ``e[i]`` couples ``i`` and ``i + 1``. Only the lower triangle of ``A``
    is read and only that of ``T`` is kept (``T v`` reads each entry below the diagonal for both
    of its places).
    """
    m = A.shape[0]
    for i in range(m):
        e[i] = 0.0
        for j in range(i + 1):
            T[i, j] = A[i, j]
    for k in range(m - 2):
        s = 0.0
        for i in range(k + 1, m):
            s += T[i, k] * T[i, k]
        if s == 0.0:  # column k is reduced already: e[k] = T[k+1, k] = 0 (not the scratch left in e[k])
            e[k] = 0.0
            continue
        x0 = T[k + 1, k]
        alpha = -np.sqrt(s) if x0 >= 0.0 else np.sqrt(s)
        # v = x − α e₁ (kept in column k below the diagonal), vᵀv = 2(s − α x₀)
        T[k + 1, k] = x0 - alpha
        beta = 1.0 / (s - alpha * x0)
        for i in range(k + 1, m):  # T₂₂ v into e[k+1:], from the lower triangle
            e[i] = 0.0
        for j in range(k + 1, m):
            vj = T[j, k]
            acc = T[j, j] * vj
            for i in range(j + 1, m):
                acc += T[i, j] * T[i, k]
                e[i] += T[i, j] * vj
            e[j] += acc
        vp = 0.0
        for i in range(k + 1, m):  # p = β T₂₂ v
            e[i] *= beta
            vp += T[i, k] * e[i]
        half = 0.5 * beta * vp
        for i in range(k + 1, m):
            e[i] -= half * T[i, k]
        for i in range(k + 1, m):
            vi, qi = T[i, k], e[i]
            for j in range(k + 1, i + 1):
                T[i, j] -= vi * e[j] + qi * T[j, k]
        e[k] = alpha
    if m >= 2:
        e[m - 2] = T[m - 1, m - 2]
    e[m - 1] = 0.0
    for i in range(m):
        d[i] = T[i, i]


@njit(cache=True, inline="always")
def _recurrence(
    t: float, b2: float, p0: float, p1: float, q0: float, q1: float, r0: float, r1: float
) -> tuple[float, float, float, float, float, float]:  # pragma: no cover - compiled
    """One row of ``p_k = t p_{k−1} − b² p_{k−2}`` (``t = x − d_k``, ``b = e_{k−1}``) with ``p'`` and ``p''``:
    ``(p_{k−1}, p_k, p'_{k−1}, p'_k, p''_{k−1}, p''_k)``."""
    return p1, t * p1 - b2 * p0, q1, p1 + t * q1 - b2 * q0, r1, 2.0 * q1 + t * r1 - b2 * r0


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
            p0, p1, q0, q1, r0, r1 = _recurrence(x - d[k], b2, p0, p1, q0, q1, r0, r1)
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
            p0, p1, q0, q1, r0, r1 = _recurrence(lo - d[k], b2, p0, p1, q0, q1, r0, r1)
            u0, u1, v0, v1, w0, w1 = _recurrence(hi - d[k], b2, u0, u1, v0, v1, w0, w1)
            b2 = e[k] * e[k]
        if not done_lo:
            lo, dir_lo, done_lo = _laguerre_step(p1, q1, r1, m, lo, dir_lo, scale)
        if not done_hi:
            hi, dir_hi, done_hi = _laguerre_step(u1, v1, w1, m, hi, dir_hi, scale)
        if done_lo and done_hi:
            break
    return lo, hi


@njit(cache=True)
def _laguerre_three(
    d: np.ndarray,
    e: np.ndarray,
    first: int,
    last: int,
    lo: float,
    hi: float,
    d2: np.ndarray,
    e2: np.ndarray,
    first2: int,
    last2: int,
    lo2: float,
    scale: float,
    scale2: float,
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """:func:`_laguerre_pair` on the block ``first..last`` of ``(d, e)`` and :func:`_laguerre_extreme` from
    ``lo2`` on the block ``first2..last2`` of ``(d2, e2)``, all three in lockstep (a block of fewer than
    two rows gives back its start unchanged)."""
    m, m2 = last - first + 1, last2 - first2 + 1
    dir_lo, dir_hi, dir_lo2 = 0.0, 0.0, 0.0
    done, done2 = m < 2, m2 < 2
    done_lo, done_hi, done_lo2 = done, done, done2
    for _ in range(60):
        if done_lo and done_hi and done_lo2:
            break
        p0, p1, q1, r1, q0, r0 = 0.0, 1.0, 0.0, 0.0, 0.0, 0.0  # at lo
        u0, u1, v1, w1, v0, w0 = 0.0, 1.0, 0.0, 0.0, 0.0, 0.0  # at hi
        f0, f1, g1, h1, g0, h0 = 0.0, 1.0, 0.0, 0.0, 0.0, 0.0  # at lo2
        b2, c2 = 0.0, 0.0
        for j in range(max(m, m2)):
            if j < m:
                k = first + j
                p0, p1, q0, q1, r0, r1 = _recurrence(lo - d[k], b2, p0, p1, q0, q1, r0, r1)
                u0, u1, v0, v1, w0, w1 = _recurrence(hi - d[k], b2, u0, u1, v0, v1, w0, w1)
                b2 = e[k] * e[k]
            if j < m2:
                k = first2 + j
                f0, f1, g0, g1, h0, h1 = _recurrence(lo2 - d2[k], c2, f0, f1, g0, g1, h0, h1)
                c2 = e2[k] * e2[k]
        if not done_lo:
            lo, dir_lo, done_lo = _laguerre_step(p1, q1, r1, m, lo, dir_lo, scale)
        if not done_hi:
            hi, dir_hi, done_hi = _laguerre_step(u1, v1, w1, m, hi, dir_hi, scale)
        if not done_lo2:
            lo2, dir_lo2, done_lo2 = _laguerre_step(f1, g1, h1, m2, lo2, dir_lo2, scale2)
    return lo, hi, lo2


@njit(cache=True)
def _spectral_scale(d: np.ndarray, e: np.ndarray) -> float:  # pragma: no cover - compiled
    """The tridiagonal matrix's largest Gershgorin radius about 0 (the scale of round-off and of splitting)."""
    m = d.shape[0]
    scale = 1e-300
    for k in range(m):
        scale = max(scale, abs(d[k]) + abs(e[k]) + (abs(e[k - 1]) if k > 0 else 0.0))
    return scale


@njit(cache=True)
def _block_start(
    d: np.ndarray, e: np.ndarray, first: int, last: int, scale: float, psd: bool
) -> tuple[float, float]:  # pragma: no cover - compiled
    """Laguerre's starts for the block ``first..last``: its Gershgorin bounds, padded by ``1e-12`` of ``scale``
    (a lower bound of 0 if ``psd``)."""
    lo, hi = np.inf, -np.inf
    for i in range(first, last + 1):
        r = (abs(e[i]) if i < last else 0.0) + (abs(e[i - 1]) if i > first else 0.0)
        lo = min(lo, d[i] - r)
        hi = max(hi, d[i] + r)
    pad = 1e-12 * scale
    if psd:
        lo = max(lo, 0.0)
    return lo - pad, hi + pad


@njit(cache=True)
def _splits(d: np.ndarray, e: np.ndarray, scale: float) -> tuple[int, int, int, float, float]:  # pragma: no cover
    """Where :func:`extreme_eigvals` splits ``(d, e)``: ``(first, last)`` of the first block of two rows or
    more, how many such blocks there are, and the smallest and largest one-row block (their eigenvalues)."""
    m = d.shape[0]
    first, count, f0, l0 = 0, 0, 0, -1
    lo1, hi1 = np.inf, -np.inf
    for k in range(m):
        if k < m - 1 and abs(e[k]) > 1e-13 * scale:
            continue
        if k == first:
            lo1, hi1 = min(lo1, d[k]), max(hi1, d[k])
        else:
            count += 1
            if count == 1:
                f0, l0 = first, k
        first = k + 1
    return f0, l0, count, lo1, hi1


@njit(cache=True)
def extreme_eigvals_two(
    A: np.ndarray,
    B: np.ndarray,
    T: np.ndarray,
    d: np.ndarray,
    e: np.ndarray,
    d2: np.ndarray,
    e2: np.ndarray,
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """``(λ_min(A), λ_max(A), λ_min(B))`` of two small positive semi-definite matrices; ``B`` is overwritten.

    :func:`extreme_eigvals` of each, but when each tridiagonal form has at most one block of two
    rows or more (the usual case: none or one-row blocks split off), the three Laguerre iterations
    run in lockstep (:func:`_laguerre_three`), their dependency chains overlapping.
    """
    tridiagonalize(A, T, d, e)
    tridiagonalize(B, B, d2, e2)  # in place: the copy is the identity
    scale, scale2 = _spectral_scale(d, e), _spectral_scale(d2, e2)
    first, last, count, lo1, hi1 = _splits(d, e, scale)
    first2, last2, count2, lo12, _ = _splits(d2, e2, scale2)
    if count > 1 or count2 > 1:
        lam_min, lam_max = _tridiagonal_extremes(d, e, scale, True, True)
        return lam_min, lam_max, _tridiagonal_extremes(d2, e2, scale2, True, False)[0]
    lo, hi = _block_start(d, e, first, last, scale, True) if count == 1 else (np.inf, -np.inf)
    lo2 = _block_start(d2, e2, first2, last2, scale2, True)[0] if count2 == 1 else np.inf
    lo, hi, lo2 = _laguerre_three(d, e, first, last, lo, hi, d2, e2, first2, last2, lo2, scale, scale2)
    return min(lo, lo1), max(hi, hi1), min(lo2, lo12)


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
    tridiagonalize(A, T, d, e)
    return _tridiagonal_extremes(d, e, _spectral_scale(d, e), psd, want_max)


@njit(cache=True)
def largest_eigval_3(A: np.ndarray, T: np.ndarray, d: np.ndarray, e: np.ndarray) -> float:  # pragma: no cover
    r"""``λ_max`` of a symmetric 3 × 3 ``A`` (lower triangle read), in closed form (Smith, *Comm. ACM* 4(4), 1961).

    With ``q = tr A/3``, ``B = A − qI``, ``p = √(tr B²/6)`` and ``r = det B/(2p³) ∈ [−1, 1]``:
    ``λ_max = q + 2p cos(arccos(r)/3)``, to ~10⁻¹³ of ``‖A‖`` while ``r > −1 + 10⁻³`` (``cos(arccos(r)/3)``
    amplifies an error in ``r`` at most 7.5 times there). Towards ``r = −1`` (the two largest eigenvalues meet) it
    loses half the digits of ``r``: there :func:`extreme_eigvals` takes over (``T, d, e``: its scratch).
    """
    a, b, c = A[0, 0], A[1, 1], A[2, 2]
    d10, d21, d20 = A[1, 0], A[2, 1], A[2, 0]
    q = (a + b + c) / 3.0
    aq, bq, cq = a - q, b - q, c - q
    p2 = (aq * aq + bq * bq + cq * cq + 2.0 * (d10 * d10 + d21 * d21 + d20 * d20)) / 6.0
    if p2 == 0.0:  # A = qI
        return q
    p = np.sqrt(p2)
    det = aq * (bq * cq - d21 * d21) - d10 * (d10 * cq - d21 * d20) + d20 * (d10 * d21 - bq * d20)
    r = min(det / (2.0 * p2 * p), 1.0)
    if r <= -1.0 + 1e-3:
        return extreme_eigvals(A, T, d, e, False, True)[1]
    return q + 2.0 * p * np.cos(np.arccos(r) / 3.0)


@njit(cache=True)
def _tridiagonal_extremes(
    d: np.ndarray, e: np.ndarray, scale: float, psd: bool, want_max: bool
) -> tuple[float, float]:  # pragma: no cover - compiled
    """:func:`extreme_eigvals` of the tridiagonal ``(d, e)``, block by block."""
    m = d.shape[0]
    lam_min, lam_max = np.inf, -np.inf
    first = 0
    for k in range(m):
        if k < m - 1 and abs(e[k]) > 1e-13 * scale:
            continue
        lo, hi = _block_start(d, e, first, k, scale, psd)
        if want_max:
            lo, hi = _laguerre_pair(d, e, first, k, lo, hi, scale)
            lam_min, lam_max = min(lam_min, lo), max(lam_max, hi)
        else:
            lam_min = min(lam_min, _laguerre_extreme(d, e, first, k, lo, scale))
        first = k + 1
    return lam_min, lam_max if want_max else np.nan
