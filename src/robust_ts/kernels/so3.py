"""SO(3) for the pose error: ``log3``, its Jacobian ``J_log`` and the time derivative of ``J_log``, in vector form."""

from __future__ import annotations

import numpy as np
from numba import njit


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
def jlog3_coefficients(t2: float) -> tuple[float, float, float]:  # pragma: no cover - compiled
    r"""The coefficients of ``J_log(θ)`` and of its time derivative, from one sine and cosine.

    ``(c, c_h, k)``: ``c`` of :func:`jlog3_coefficient`; ``c_h`` the same coefficient and
    ``k = c'(‖θ‖)/‖θ‖`` as :func:`hlog3_apply` uses them (``c_h = 1/12``, ``k = 0`` below 1e-3 rad),
    with ``c' = −2/θ³ + (θ/sin²(θ/2) + 2/tan(θ/2))/(4θ²)``; the half angle's
    ``1/sin²(θ/2) = 2(1 + cos θ)/sin²θ = 2/(1 − cos θ)`` and ``1/tan(θ/2) = (1 + cos θ)/sin θ =
    sin θ/(1 − cos θ)``, each in the form that does not cancel (the first for ``cos θ ≥ 0``).
    """
    if t2 <= 1e-6:
        return jlog3_coefficient(t2), 1.0 / 12.0, 0.0
    t = np.sqrt(t2)
    sn, cs = np.sin(t), np.cos(t)
    c = 1.0 / t2 - (1.0 + cs) / (2.0 * t * sn)
    if cs >= 0.0:
        inv_sin2, inv_tan = 2.0 * (1.0 + cs) / (sn * sn), (1.0 + cs) / sn
    else:
        inv_sin2, inv_tan = 2.0 / (1.0 - cs), sn / (1.0 - cs)
    dc = -2.0 / (t2 * t) + (t * inv_sin2 + 2.0 * inv_tan) / (4.0 * t2)
    return c, c, dc / t


@njit(cache=True)
def jlog3_matrix(th: np.ndarray, c: float, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """``out = J_log(θ) = I + ½[θ]× + c(θθᵀ − ‖θ‖² I)`` (3 × 3), the matrix :func:`jlog3_apply` applies."""
    t2 = th[0] * th[0] + th[1] * th[1] + th[2] * th[2]
    for i in range(3):
        for j in range(3):
            out[i, j] = c * th[i] * th[j]
        out[i, i] += 1.0 - c * t2
    out[0, 1] -= 0.5 * th[2]
    out[0, 2] += 0.5 * th[1]
    out[1, 0] += 0.5 * th[2]
    out[1, 2] -= 0.5 * th[0]
    out[2, 0] -= 0.5 * th[1]
    out[2, 1] += 0.5 * th[0]


@njit(cache=True)
def hlog3_apply(th: np.ndarray, dth: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    r"""``out = (d/dt J_log(θ(t))) x``, with ``[a][b] = b aᵀ − (a·b) I``:

    ``½ θ̇×x + ċ(θ(θ·x) − ‖θ‖² x) + c(θ(θ̇·x) + θ̇(θ·x) − 2(θ·θ̇) x)``, ``ċ = c'(‖θ‖) θ·θ̇/‖θ‖``;
    below 1e-3 rad ``c = 1/12`` and ``ċ = 0`` (the series :meth:`~robust_ts.tasks.PoseTask.state` uses).
    """
    t2 = th[0] * th[0] + th[1] * th[1] + th[2] * th[2]
    _, c, k = jlog3_coefficients(t2)
    hlog3_apply_with(th, dth, x, c, k, out)


@njit(cache=True)
def hlog3_apply_with(
    th: np.ndarray, dth: np.ndarray, x: np.ndarray, c: float, k: float, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """:func:`hlog3_apply` with its coefficients ``c`` and ``k = c'(‖θ‖)/‖θ‖`` given (:func:`jlog3_coefficients`)."""
    t2 = th[0] * th[0] + th[1] * th[1] + th[2] * th[2]
    td = th[0] * dth[0] + th[1] * dth[1] + th[2] * dth[2]
    tx = th[0] * x[0] + th[1] * x[1] + th[2] * x[2]
    dx = dth[0] * x[0] + dth[1] * x[1] + dth[2] * x[2]
    cdot = k * td
    out[0] = 0.5 * (dth[1] * x[2] - dth[2] * x[1])
    out[1] = 0.5 * (dth[2] * x[0] - dth[0] * x[2])
    out[2] = 0.5 * (dth[0] * x[1] - dth[1] * x[0])
    for i in range(3):
        out[i] += cdot * (th[i] * tx - t2 * x[i]) + c * (th[i] * dx + dth[i] * tx - 2.0 * td * x[i])
