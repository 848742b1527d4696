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
def hlog3_apply(th: np.ndarray, dth: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    r"""``out = (d/dt J_log(θ(t))) x``, with ``[a][b] = b aᵀ − (a·b) I``:

    ``½ θ̇×x + ċ(θ(θ·x) − ‖θ‖² x) + c(θ(θ̇·x) + θ̇(θ·x) − 2(θ·θ̇) x)``, ``ċ = c'(‖θ‖) θ·θ̇/‖θ‖``;
    below 1e-3 rad ``c = 1/12`` and ``ċ = 0`` (the series :meth:`~robust_ts.tasks.PoseTask.state` uses).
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
