"""Task errors of position and SE(3) pose tasks, and the task metric's change of coordinates."""

from __future__ import annotations

import numpy as np
from numba import njit

from robust_ts.kernels.layout import Layout
from robust_ts.kernels.pointers import matrix_view
from robust_ts.kernels.so3 import hlog3_apply_with, jlog3_coefficients, jlog3_matrix, log3_into

#: The scratch of :func:`pose_error` and :func:`pose_coordinates`: ``R_e`` (then ``J_log``, 3 × 3), ``θ``,
#: ``J_log w_e``, ``drift_R / L``, ``R_eᵀω_d``, ``w_e``, ``R_eᵀω̇_d − (J̇q̇)_ω − w_e × R_eᵀω_d``, ``H_log`` applied,
#: and the two ``log3`` of :func:`pose_coordinates`.
POSE_SCRATCH = Layout(
    "pose error scratch",
    [("jlog", (3, 3)), ("theta", 3), ("theta_rate", 3), ("drift", 3), ("w_d", 3), ("w_e", 3), ("dw", 3), ("hw", 3),
     ("log_r", 3), ("log_r_d", 3)],
)  # fmt: skip
PS_JLOG, PS_THETA, PS_THETA_RATE, PS_DRIFT, PS_W_D, PS_W_E, PS_DW, PS_HW, PS_LOG_R, PS_LOG_R_D = (
    POSE_SCRATCH.offset(k) for k in POSE_SCRATCH.fields
)
POSE_SCRATCH_SIZE = POSE_SCRATCH.size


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
    r""":meth:`robust_ts.tasks.PoseTask.state` on ``rows`` into ``(e, ė, J, drift)`` (``s``: :data:`POSE_SCRATCH`).

    ``R_e = R_d Rᵀ``, ``θ = log3(R_e)``, ``w_e = R_eᵀω_d − J_ω q̇``,
    ``e_R = Lθ``, ``ė_R = L J_log w_e``, ``J_R = L J_log J_ω``,
    ``drift_R = L(H_log w_e + J_log(R_eᵀω̇_d − w_e×R_eᵀω_d − (J̇q̇)_ω))``, with the 3 × 3 ``J_log``
    formed once (:func:`~robust_ts.kernels.so3.jlog3_matrix`).
    """
    n = v.shape[0]
    if s.shape[0] < POSE_SCRATCH_SIZE:
        raise IndexError("pose_error: the scratch is shorter than POSE_SCRATCH")
    th, dth, out = s[PS_THETA : PS_THETA + 3], s[PS_THETA_RATE : PS_THETA_RATE + 3], s[PS_DRIFT : PS_DRIFT + 3]
    rot = False
    for a in range(rows.shape[0]):
        if rows[a] >= 3:
            rot = True
    if rot:
        _rotation_error(J6, a6, R, R_d, nu_d, acc_d, v, th, dth, out, s)
    Jl = matrix_view(s, PS_JLOG, 3, 3)  # J_log, from _rotation_error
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
            l0, l1, l2 = L_rot * Jl[i, 0], L_rot * Jl[i, 1], L_rot * Jl[i, 2]
            for k in range(n):
                J[a, k] = l0 * J6[3, k] + l1 * J6[4, k] + l2 * J6[5, k]


@njit(cache=True)
def _rotation_error(
    J6: np.ndarray,
    a6: np.ndarray,
    R: np.ndarray,
    R_d: np.ndarray,
    nu_d: np.ndarray,
    acc_d: np.ndarray,
    v: np.ndarray,
    th: np.ndarray,
    dth: np.ndarray,
    out: np.ndarray,
    s: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """:func:`pose_error`'s rotation part: ``θ``, ``J_log w_e``, ``drift_R / L`` and ``J_log`` (in ``s``'s ``jlog``)."""
    n = v.shape[0]
    Re = matrix_view(s, PS_JLOG, 3, 3)
    wd, we = s[PS_W_D : PS_W_D + 3], s[PS_W_E : PS_W_E + 3]
    dwf, hw = s[PS_DW : PS_DW + 3], s[PS_HW : PS_HW + 3]
    for i in range(3):
        for j in range(3):
            Re[i, j] = R_d[i, 0] * R[j, 0] + R_d[i, 1] * R[j, 1] + R_d[i, 2] * R[j, 2]
    log3_into(Re, th)
    c, c_h, k_h = jlog3_coefficients(th[0] * th[0] + th[1] * th[1] + th[2] * th[2])
    for i in range(3):
        wd[i] = Re[0, i] * nu_d[3] + Re[1, i] * nu_d[4] + Re[2, i] * nu_d[5]  # R_eᵀ ω_d
        acc = 0.0
        for k in range(n):
            acc += J6[3 + i, k] * v[k]
        we[i] = wd[i] - acc
    for i in range(3):
        dwf[i] = Re[0, i] * acc_d[3] + Re[1, i] * acc_d[4] + Re[2, i] * acc_d[5] - a6[3 + i]
    dwf[0] -= we[1] * wd[2] - we[2] * wd[1]
    dwf[1] -= we[2] * wd[0] - we[0] * wd[2]
    dwf[2] -= we[0] * wd[1] - we[1] * wd[0]
    Jl = Re  # R_e is used up
    jlog3_matrix(th, c, Jl)
    for i in range(3):
        dth[i] = Jl[i, 0] * we[0] + Jl[i, 1] * we[1] + Jl[i, 2] * we[2]
    hlog3_apply_with(th, dth, we, c_h, k_h, hw)
    for i in range(3):
        out[i] = Jl[i, 0] * dwf[0] + Jl[i, 1] * dwf[1] + Jl[i, 2] * dwf[2] + hw[i]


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
    """A pose task's coordinates on ``rows``: ``p`` and ``L log3(R)``, and those of the reference (``s``:
    :data:`POSE_SCRATCH`)."""
    log_r, log_r_d = s[PS_LOG_R : PS_LOG_R + 3], s[PS_LOG_R_D : PS_LOG_R_D + 3]
    log3_into(R, log_r)
    log3_into(R_d, log_r_d)
    for a in range(rows.shape[0]):
        r = rows[a]
        x[a] = p[r] if r < 3 else L_rot * log_r[r - 3]
        x_des[a] = p_d[r] if r < 3 else L_rot * log_r_d[r - 3]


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
    S: np.ndarray,
    J0: np.ndarray,
    e0: np.ndarray,
    de0: np.ndarray,
    drift0: np.ndarray,
    J: np.ndarray,
    e: np.ndarray,
    de: np.ndarray,
    drift: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """``J, e, ė, drift = S J₀, S e₀, S ė₀, S drift₀`` (the task metric's coordinates ``x' = S x``).

    Each entry sums ``S[a, b] x_b`` over ``b`` in order, in a register (the m·(n + 3) sums are
    independent chains).
    """
    m, n = J0.shape
    for a in range(m):
        for k in range(n):
            acc = 0.0
            for b in range(m):
                acc += S[a, b] * J0[b, k]
            J[a, k] = acc
        ea, da, fa = 0.0, 0.0, 0.0
        for b in range(m):
            sab = S[a, b]
            ea += sab * e0[b]
            da += sab * de0[b]
            fa += sab * drift0[b]
        e[a], de[a], drift[a] = ea, da, fa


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

    :meth:`robust_ts.tasks.PoseTask.state` (user code, the analysis of runs), not the control step.
    """
    n = v.shape[0]
    m = rows.shape[0]
    e, de, drift, x, x_des = np.empty(m), np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    J = np.empty((m, n))
    s = np.empty(POSE_SCRATCH_SIZE)
    pose_error(J6, a6, p, R, rows, p_d, R_d, nu_d, acc_d, v, L_rot, e, de, J, drift, s)
    pose_coordinates(p, R, p_d, R_d, rows, L_rot, x, x_des, s)
    return e, de, J, drift, x, x_des
