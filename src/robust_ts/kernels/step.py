"""One whole control step after Pinocchio's ``crba`` and ``nonLinearEffects``, and its packed entry point."""

from __future__ import annotations

import numpy as np
from numba import carray, farray, njit

from robust_ts.kernels.abi import IC_HEAD, NP
from robust_ts.kernels.frames import frame_terms, point_jacobian
from robust_ts.kernels.law import law_work_size, payload_lower_bound, robust_law
from robust_ts.kernels.pointers import as_int_pointer, as_pointer, matrix_view
from robust_ts.kernels.tasks import apply_metric, pose_coordinates, pose_error, position_error
from robust_ts.trajectories import evaluate_packed_pose, evaluate_packed_position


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
    Rif = matrix_view(fc, o, 3, 3)
    pif = fc[o + 9 : o + 12]
    g = fc[o + 12 : o + 15]
    offset = fc[o + 15 : o + 18]
    o += 18
    armature = fc[o : o + n]
    q_rest = fc[o + n : o + 2 * n]
    o += 2 * n
    S = matrix_view(fc, o, m, m)
    o += m * m
    packed = fc[o:]
    tau = out[:n]
    vec = out[n : n + 5 * m]
    scal = out[n + 5 * m : n + 5 * m + 8]
    task = matrix_view(out, n + 5 * m + 8, 4, m)
    task_drift = out[n + 9 * m + 8 : n + 10 * m + 8]
    task_J = matrix_view(out, n + 10 * m + 8, m, n)
    refbuf = out[n + 10 * m + 8 + m * n :]
    # scratch
    w = 0
    J6 = matrix_view(work, w, 6, n)
    w += 6 * n
    J = matrix_view(work, w, m, n)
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
    R = matrix_view(work, w, 3, 3)
    p = work[w + 9 : w + 12]
    w += 12
    a6 = work[w : w + 6]
    w += 6
    tau0 = work[w : w + n]
    w += n
    Jc = matrix_view(work, w, 3, n)
    w += 3 * n
    rest = work[w:]

    frame_terms(Ri, pi, vi, agf, Jw, mask, Rif, pif, g, R, p, J6, a6)
    if pose:
        p_d, R_d, nu_d, acc_d = refbuf[0:3], matrix_view(refbuf, 3, 3, 3), refbuf[12:18], refbuf[18:24]
        if kind > 0:
            evaluate_packed_pose(kind, packed, t, p_d, R_d, nu_d, acc_d)
        pose_error(J6, a6, p, R, rows, p_d, R_d, nu_d, acc_d, v, params[21], e, de, J, drift, s)
        pose_coordinates(p, R, p_d, R_d, rows, params[21], task[0], task[1], s)
    else:
        ref = matrix_view(refbuf, 0, 3, m)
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
    ints = carray(as_int_pointer(ints.ctypes.data), ints.shape)
    n = ints[PACKED_HEAD]
    M = farray(as_pointer(ints[0]), (n, n))
    h = carray(as_pointer(ints[1]), (n,))
    Jw = farray(as_pointer(ints[2]), (6, n))
    Ri = farray(as_pointer(ints[3]), (3, 3))
    pi = carray(as_pointer(ints[4]), (3,))
    vi = carray(as_pointer(ints[5]), (6,))
    agf = carray(as_pointer(ints[6]), (6,))
    nf, no = ints[len(BUFFERS)], ints[len(BUFFERS) + 1]
    whole = carray(as_pointer(block.ctypes.data), block.shape)
    fc, out, work = whole[:nf], whole[nf : nf + no], whole[nf + no :]
    task_step(t, q, v, M, h, Jw, Ri, pi, vi, agf, fc, ints[PACKED_HEAD:], out, work)
