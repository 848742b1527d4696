r"""One whole control step at ``q, q̇``: Pinocchio's ``crba`` (world convention) and ``nonLinearEffects`` compiled
where the model allows (:mod:`~robust_ts.kernels.kinematics`, :mod:`~robust_ts.kernels.rnea`), then the law.

:func:`task_step` turns the step's dynamics (its own, or ``data``'s copied in) into the frame's terms
(:mod:`~robust_ts.kernels.frames`), the task error (:mod:`~robust_ts.kernels.tasks`), the reference
(:mod:`~robust_ts.kernels.references`) and the law (:mod:`~robust_ts.kernels.law`). It receives two arrays, the
float ``block`` and the int ``ints`` of :mod:`~robust_ts.kernels.step_layout`, and finds every field through the
tables ``ints`` holds (bounds checked): no address reaches it. Slots and flags are named in
:mod:`~robust_ts.kernels.abi`.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from numba import njit, types

from robust_ts.kernels.abi import (
    N_DIAG,
    N_JOINT_VIEWS,
    POSE_REF_ACC,
    POSE_REF_NU,
    POSE_REF_P,
    POSE_REF_R,
    DataView,
    Flag,
    JointColumn,
    JointState,
    JointView,
    Param,
    PayloadMode,
    PhiKind,
    RhoKind,
    Status,
    out_offsets,
)
from robust_ts.kernels.body_shares import I_REUSE_PAYLOAD
from robust_ts.kernels.caching import content_named
from robust_ts.kernels.derived_rho import derived_rho_kernel
from robust_ts.kernels.frames import frame_terms, point_jacobian
from robust_ts.kernels.general_rho import general_rho_kernel
from robust_ts.kernels.kinematics import joint_space_inertia
from robust_ts.kernels.law import (
    SPEC_DAMPING,
    SPEC_LAM_MAX,
    SPEC_LAM_MIN,
    SPEC_PAYLOAD_LOWER,
    SPEC_SIGMA,
    joint_torque,
    operational_factors,
    operational_space,
    payload_lower_bound,
    polynomial_rho,
    robust_term,
    task_acceleration,
)
from robust_ts.kernels.layout import field_matrix, field_vector
from robust_ts.kernels.pieces import PHI_FUNCTION, RHO_FUNCTION, user_entry
from robust_ts.kernels.pointers import matrix_view, vector_view
from robust_ts.kernels.references import evaluate_packed_pose, evaluate_packed_position
from robust_ts.kernels.rnea import bias_forces
from robust_ts.kernels.step_layout import StepField, StepInt, float_table, int_table
from robust_ts.kernels.tasks import apply_metric, pose_coordinates, pose_error, position_error


@njit(cache=True, inline="always")
def frame_task_error(
    t: float,
    v: np.ndarray,
    block: np.ndarray,
    F: np.ndarray,
    ints: np.ndarray,
    I: np.ndarray,
    params: np.ndarray,
    out: np.ndarray,
    state: np.ndarray,
    Jw: np.ndarray,
    J6: np.ndarray,
    a6: np.ndarray,
    R: np.ndarray,
    p: np.ndarray,
    pose: Any,
) -> None:  # pragma: no cover - compiled
    """The frame's terms, the reference at ``t`` and the task's coordinates and error ``(e, ė, J, ẍ_d − J̇q̇)``,
    into their places in ``out`` (the task's own, before the task metric). ``pose``: ``None`` for a position
    task (numba then compiles no pose code), anything else for a pose task."""
    n, m = ints[Flag.N], ints[Flag.M]
    rows, mask = field_vector(ints, I, StepInt.ROWS), field_vector(ints, I, StepInt.MASK)
    _, _, o_task, o_task_J, o_ref = out_offsets(n, m)
    task, J = matrix_view(out, o_task, 5, m), matrix_view(out, o_task_J, m, n)
    e, de, drift = task[2], task[3], task[4]
    refbuf, packed, kind = out[o_ref:], field_vector(block, F, StepField.REFERENCE), ints[Flag.REFERENCE]
    joint = state[ints[Flag.FRAME_JOINT] - 1]  # its parent joint's row
    ROT, TR, V, A = JointState.ROTATION, JointState.TRANSLATION, JointState.VELOCITY, JointState.ACCELERATION
    frame_terms(matrix_view(joint, ROT, 3, 3), joint[TR : TR + 3], joint[V : V + 6], joint[A : A + 6], Jw, mask,
                field_matrix(block, F, StepField.FRAME_ROTATION), field_vector(block, F, StepField.FRAME_TRANSLATION),
                field_vector(block, F, StepField.GRAVITY), R, p, J6, a6)  # fmt: skip
    if pose is not None:
        s = field_vector(block, F, StepField.TASK_SCRATCH)
        p_d, R_d = refbuf[POSE_REF_P : POSE_REF_P + 3], matrix_view(refbuf, POSE_REF_R, 3, 3)
        nu_d, acc_d = refbuf[POSE_REF_NU : POSE_REF_NU + 6], refbuf[POSE_REF_ACC : POSE_REF_ACC + 6]
        if kind > 0:
            evaluate_packed_pose(kind, packed, t, p_d, R_d, nu_d, acc_d)
        L_rot = params[Param.ROTATION_SCALE]
        pose_error(J6, a6, p, R, rows, p_d, R_d, nu_d, acc_d, v, L_rot, e, de, J, drift, s)
        pose_coordinates(p, R, p_d, R_d, rows, L_rot, task[0], task[1], s)
    else:
        ref = matrix_view(refbuf, 0, 3, m)
        if kind > 0:
            evaluate_packed_position(kind, packed, t, ref)
        position_error(J6, a6, p, rows, ref, v, e, de, J, drift)
        for a in range(m):
            task[0, a] = p[rows[a]]
            task[1, a] = ref[0, a]


@njit(cache=True, inline="always")
def posture_torque(
    q: np.ndarray,
    v: np.ndarray,
    M: np.ndarray,
    q_rest: np.ndarray,
    params: np.ndarray,
    ints: np.ndarray,
    tmp: np.ndarray,
    tau0: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """``τ₀ = K_p (q_rest ⊖ q) − K_d q̇``, times ``M_k`` when inertia weighted; 0 without a null-space posture.

    ``q_rest ⊖ q = q_rest − q`` when nq = nv; otherwise the caller writes it in ``q_rest``'s place
    (:attr:`~robust_ts.kernels.abi.Flag.POSTURE_GIVEN`)."""
    n = ints[Flag.N]
    for k in range(n):
        tau0[k] = 0.0
    if ints[Flag.NULL_SPACE] == 0:
        return
    given = ints[Flag.POSTURE_GIVEN] != 0
    for k in range(n):
        dq = q_rest[k] if given else q_rest[k] - q[k]
        tmp[k] = params[Param.POSTURE_KP] * dq - params[Param.POSTURE_KD] * v[k]
    if ints[Flag.INERTIA_WEIGHTED] != 0:
        for i in range(n):
            acc = 0.0
            for k in range(n):
                acc += M[i, k] * tmp[k]
            tau0[i] = acc
    else:
        for k in range(n):
            tau0[k] = tmp[k]


@njit(cache=True, inline="always")
def _copy_columns(src: np.ndarray, dst: np.ndarray) -> None:  # pragma: no cover - compiled
    """``dst[:, :] = src`` for a ``src`` holding the matrix column by column (Pinocchio's order), sizes checked."""
    rows, cols = dst.shape[0], dst.shape[1]
    if src.shape[0] != rows * cols:
        raise ValueError("a Pinocchio buffer does not have the size the step expects")
    for j in range(cols):
        for i in range(rows):
            dst[i, j] = src[j * rows + i]


@njit(cache=True, inline="always")
def _copy_vector(src: np.ndarray, dst: np.ndarray) -> None:  # pragma: no cover - compiled
    """``dst[:] = src`` as a loop, after checking the sizes agree."""
    if src.shape[0] != dst.shape[0]:
        raise ValueError("a Pinocchio buffer does not have the size the step expects")
    for i in range(dst.shape[0]):
        dst[i] = src[i]


#: :class:`~robust_ts.kernels.abi.DataView` and :class:`~robust_ts.kernels.abi.JointView` as plain ints: numba indexes
#: a typed list by an integer, not by an ``IntEnum`` member.
_VIEW_M, _VIEW_J, _VIEW_NLE, _VIEW_JOINTS = (int(k) for k in (DataView.M, DataView.J, DataView.NLE, DataView.JOINTS))
_VIEW_ROTATION, _VIEW_TRANSLATION, _VIEW_VELOCITY, _VIEW_ACCELERATION = (int(k) for k in JointView)
_VIEWS_PER_JOINT = int(N_JOINT_VIEWS)


@njit(cache=True, inline="always")
def copy_data(
    views: Any, M: np.ndarray, h: np.ndarray, Jw: np.ndarray, state: np.ndarray, motions: bool
) -> None:  # pragma: no cover - compiled
    """What ``pin.crba`` (and, with ``motions``, ``pin.nonLinearEffects``) left in ``data``, into the step's fields.

    ``views``: flat views of ``data``'s own buffers, matrices column by column (Pinocchio's order): ``data.M``,
    ``data.J``, ``data.nle``, then each moving joint's ``oMi`` rotation and translation, ``v`` and ``a_gf``
    (:meth:`~robust_ts.control.engine.LawEngine.pinocchio_views`). Sizes checked.
    """
    nb = state.shape[0]
    if len(views) != _VIEW_JOINTS + _VIEWS_PER_JOINT * nb:
        raise ValueError("the step's Pinocchio buffers do not match its joints")
    _copy_columns(views[_VIEW_M], M)
    _copy_columns(views[_VIEW_J], Jw)
    ROT, TR, V, A = JointState.ROTATION, JointState.TRANSLATION, JointState.VELOCITY, JointState.ACCELERATION
    for b in range(nb):
        row, o = state[b], _VIEW_JOINTS + _VIEWS_PER_JOINT * b
        _copy_columns(views[o + _VIEW_ROTATION], matrix_view(row, ROT, 3, 3))
        _copy_vector(views[o + _VIEW_TRANSLATION], row[TR : TR + 3])
        if motions:
            _copy_vector(views[o + _VIEW_VELOCITY], row[V : V + 6])
            _copy_vector(views[o + _VIEW_ACCELERATION], row[A : A + 6])
    if motions:
        _copy_vector(views[_VIEW_NLE], h)


@njit(cache=True, inline="always")
def own_dynamics(
    q: np.ndarray,
    v: np.ndarray,
    block: np.ndarray,
    F: np.ndarray,
    ints: np.ndarray,
    I: np.ndarray,
    data: Any,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    r"""``M_k``, ``h_k``, the world joint Jacobians and the joint state at ``q, q̇``, in their fields.

    ``data``: ``None`` where the step computes them all, else views of ``data``'s buffers (:func:`copy_data`),
    which ``pin.crba`` (and ``pin.nonLinearEffects`` without :attr:`Flag.BIAS`) filled before the step. With
    :attr:`Flag.KINEMATICS`: the placements, ``J`` and ``M`` at ``q``
    (:func:`~robust_ts.kernels.kinematics.joint_space_inertia`, instead of ``pin.crba``). With :attr:`Flag.BIAS`:
    ``h = C q̇ + g`` and the joints' ``v``, ``a_gf`` and wrenches (:func:`~robust_ts.kernels.rnea.bias_forces`,
    instead of ``pin.nonLinearEffects``).
    """
    M, h = field_matrix(block, F, StepField.MASS_MATRIX), field_vector(block, F, StepField.BIAS_FORCES)
    # J's columns contiguous, as every pass reads them (S_i, the frame's columns, the body shares)
    Jw, state = field_matrix(block, F, StepField.JACOBIANS).T, field_matrix(block, F, StepField.JOINTS)
    bias = ints[Flag.BIAS] != 0
    if data is not None:
        copy_data(data, M, h, Jw, state, not bias)
    joints = field_matrix(ints, I, StepInt.JOINTS)
    if ints[Flag.KINEMATICS] != 0:  # the placements, J and M at q, instead of pin.crba (its scratch: the pass's)
        last = joints[joints.shape[0] - 1]  # the last joint's coordinates end q (Pinocchio orders them)
        if q.shape[0] != last[JointColumn.CONFIG] + 1 + last[JointColumn.UNBOUNDED]:
            raise ValueError("the step's `q` has the wrong size")
        joint_space_inertia(q, field_matrix(block, F, StepField.MODEL), joints,
                            field_matrix(block, F, StepField.PASSES), Jw, M, state)  # fmt: skip
    if bias:  # h_k and the joints' v, a_gf from the kinematics, instead of data.nle, data.v, data.a_gf
        bias_forces(v, Jw, joints, field_vector(block, F, StepField.BODIES), field_vector(block, F, StepField.GRAVITY),
                    state, field_vector(block, F, StepField.PASSES), h)  # fmt: skip
    return M, h, Jw, state


@njit(cache=True, inline="always")
def step_rho(
    Jw: np.ndarray,
    J: np.ndarray,
    M: np.ndarray,
    h: np.ndarray,
    tau0: np.ndarray,
    e: np.ndarray,
    de: np.ndarray,
    drift: np.ndarray,
    r: np.ndarray,
    v: np.ndarray,
    params: np.ndarray,
    ints: np.ndarray,
    spec: np.ndarray,
    rest: np.ndarray,
    mu: float,
    derived: Any,
    general: Any,
    t: float = 0.0,
    Z: Any = None,
    user: Any = None,
) -> float:  # pragma: no cover - compiled
    r"""The step's ρ (:class:`~robust_ts.kernels.abi.RhoKind`): given (:attr:`Param.RHO`), the polynomial
    ``ρ(‖e‖, ‖ė‖)``, Eq. 26–27 (:func:`~robust_ts.kernels.derived_rho.derived_rho_kernel`) or the general
    derived ρ (:func:`~robust_ts.kernels.general_rho.general_rho_kernel`, which reuses the law's factors of ``Φ``).
    ``derived``: ``None``, or the derived ρ's ``(constants, int constants, joint state, scratch, terms)``. Or a
    user's compiled ``ρ = user(Z, t)`` with ``Z = [e; ė]`` (:mod:`~robust_ts.kernels.pieces`; ``user`` ``None``: not
    compiled in).
    """
    n, m = ints[Flag.N], ints[Flag.M]
    rho_kind = ints[Flag.RHO]
    rho = params[Param.RHO]
    if rho_kind == RhoKind.POLYNOMIAL:
        rho = polynomial_rho(e, de, params)
    if user is not None:
        if rho_kind == RhoKind.USER:
            rho = user(Z, t)
    if derived is not None:
        if general is not None:
            if rho_kind == RhoKind.DERIVED_GENERAL:
                up_min = spec[SPEC_PAYLOAD_LOWER] if derived[1][I_REUSE_PAYLOAD] != 0 else -1.0
                # the law factored Φ itself (not damped), so the bound may read L_Φ
                factored = (ints[Flag.KNOWN_DYNAMICS] != 0 or ints[Flag.NULL_SPACE] != 0) and spec[SPEC_DAMPING] == 0.0
                L_law, X_law, Z_law, L_phi = operational_factors(rest, n, m, mu > 0.0)
                rho = general_rho_kernel(Jw, derived[2], J, M, h, tau0, e, de, drift, r, v, params[Param.K],
                                         params[Param.ALPHA], spec[SPEC_LAM_MIN], spec[SPEC_LAM_MAX], up_min,
                                         derived[0], derived[1], derived[3], derived[4],
                                         (L_law, X_law, Z_law, L_phi, factored))  # fmt: skip
        elif rho_kind == RhoKind.DERIVED:
            rho = derived_rho_kernel(Jw, derived[2], J, e, de, drift, r, v, params[Param.K], params[Param.ALPHA],
                                     spec[SPEC_LAM_MIN], derived[0], derived[1], derived[3], derived[4])  # fmt: skip
    return rho


@njit(cache=True, inline="always")
def step_phi(t: float, params: np.ndarray, ints: np.ndarray, user: Any) -> float:  # pragma: no cover - compiled
    r"""The step's φ(t) (:class:`~robust_ts.kernels.abi.PhiKind`): given (:attr:`Param.PHI`), the paper's
    ``max(a e^{−bt}, φ_min)`` or a user's compiled ``φ = user(t)`` (``user`` ``None``: not compiled in)."""
    phi = params[Param.PHI]
    if ints[Flag.PHI] == PhiKind.EXPONENTIAL_DECAY:
        phi = max(params[Param.PHI_SCALE] * np.exp(-params[Param.PHI_RATE] * t), params[Param.PHI_FLOOR])
    if user is not None:
        if ints[Flag.PHI] == PhiKind.USER:
            phi = user(t)
    return phi


@njit(cache=True)
def task_step(
    t: float,
    q: np.ndarray,
    v: np.ndarray,
    block: np.ndarray,
    ints: np.ndarray,
    derived: Any,
    pose: Any,
    payload: Any,
    general: Any = None,
    data: Any = None,
    user_rho: Any = None,
    user_phi: Any = None,
) -> int:  # pragma: no cover - compiled
    r"""One whole control step.

    Args:
        t, q, v: Time and state.
        block, ints: The step's float and int blocks (:class:`~robust_ts.kernels.step_layout.StepBlocks`): every
            field found through the tables in ``ints`` (:func:`~robust_ts.kernels.step_layout.float_table`), bounds
            checked. Its outputs land in the field ``OUT`` (:func:`~robust_ts.kernels.abi.out_offsets`; ``e``,
            ``ė`` first in the controller's coordinates, after the task metric); with reference kind 0 the caller
            writes the reference buffer first.
        derived: ``None`` or anything: whether the derived ρ runs (on its fields ``RHO_*``).
        pose, payload: ``None`` for a position task, for no payload bound; anything else otherwise.
        user_rho, user_phi: A user's compiled ``ρ(Z, t)`` and ``φ(t)`` as first-class functions
            (:mod:`~robust_ts.kernels.pieces`), called when :attr:`Flag.RHO` or :attr:`Flag.PHI` is ``USER``;
            ``None``: not compiled in.
        general: With ``derived``: ``None`` for Eq. 26–27 (m = n, no payload, :attr:`RhoKind.DERIVED`), anything
            else for the general derived ρ (:func:`~robust_ts.kernels.general_rho.general_rho_kernel`, m ≤ n and
            a payload, :attr:`RhoKind.DERIVED_GENERAL`; it reuses the law's ``λ_min, λ_max`` of ``Φ`` and ``τ₀``).
        data: ``None`` where the step computes its dynamics itself (:attr:`~robust_ts.kernels.abi.Flag.KINEMATICS`),
            else ``data``'s buffers after ``pin.crba`` (and ``pin.nonLinearEffects`` without
            :attr:`~robust_ts.kernels.abi.Flag.BIAS`): :func:`copy_data`.

    ``None`` arguments are pruned before typing: a step compiles only the pieces its
    configuration uses (:func:`task_step_at` has one entry per combination).

    Returns:
        :class:`~robust_ts.kernels.abi.Status` bits.
    """
    # views carved from these carry no reference count (each view of the block would otherwise cost an increment)
    block, ints = vector_view(block, 0, block.shape[0]), vector_view(ints, 0, ints.shape[0])
    F, I = float_table(ints), int_table(ints)
    n, m = ints[Flag.N], ints[Flag.M]
    if v.shape[0] != n:
        raise ValueError("the step's `v` has the wrong size")
    params = field_vector(block, F, StepField.PARAMS)
    out = field_vector(block, F, StepField.OUT)
    o_vec, o_diag, o_task, o_task_J, _ = out_offsets(n, m)
    M, h, Jw, state = own_dynamics(q, v, block, F, ints, I, data)
    J6, J = field_matrix(block, F, StepField.FRAME_JACOBIAN), field_matrix(block, F, StepField.TASK_JACOBIAN)
    e, de = field_vector(block, F, StepField.TASK_ERROR), field_vector(block, F, StepField.TASK_RATE)
    drift = field_vector(block, F, StepField.TASK_DRIFT)
    R, p = field_matrix(block, F, StepField.PLACEMENT_ROTATION), field_vector(block, F, StepField.PLACEMENT_TRANSLATION)
    a6, tau0 = field_vector(block, F, StepField.FRAME_ACCELERATION), field_vector(block, F, StepField.POSTURE_TORQUE)
    Jc = field_matrix(block, F, StepField.PAYLOAD_JACOBIAN)
    acc_w, acc_n = field_vector(block, F, StepField.ACCELERATION), field_vector(block, F, StepField.NULL_ACCELERATION)
    spec, rest = field_vector(block, F, StepField.SPEC), field_vector(block, F, StepField.LAW)

    frame_task_error(t, v, block, F, ints, I, params, out, state, Jw, J6, a6, R, p, pose)
    task = matrix_view(out, o_task, 5, m)
    if ints[Flag.METRIC] != 0:  # the law's coordinates: S times the task's (in out); else the task's themselves
        apply_metric(field_matrix(block, F, StepField.METRIC), matrix_view(out, o_task_J, m, n), task[2], task[3],
                     task[4], J, e, de, drift)  # fmt: skip
    else:
        J, e, de, drift = matrix_view(out, o_task_J, m, n), task[2], task[3], task[4]
    A_lower, mu = 0.0, 0.0
    hi, mass = params[Param.MASS_HI], params[Param.PAYLOAD_MASS]
    if payload is not None:
        offset = field_vector(block, F, StepField.PAYLOAD_OFFSET)
        if ints[Flag.PAYLOAD] == PayloadMode.WOODBURY:
            point_jacobian(J6, R, offset, Jc)
            mu = mass / hi
        elif ints[Flag.PAYLOAD] == PayloadMode.FORMED:
            A_lower = payload_lower_bound(M, J, J6, R, hi, field_vector(block, F, StepField.ARMATURE), mass, offset,
                                          rest)  # fmt: skip
    tau = out[:n]
    posture_torque(q, v, M, field_vector(block, F, StepField.Q_REST), params, ints, tau, tau0)
    phi = step_phi(t, params, ints, user_phi)
    vec = out[o_vec : o_vec + 5 * m]
    for a in range(m):
        vec[a] = e[a]
        vec[m + a] = de[a]
    r, u_r, f = vec[2 * m : 3 * m], vec[3 * m : 4 * m], vec[4 * m : 5 * m]
    task_acceleration(e, de, drift, params, ints, r, acc_w)
    if payload is not None:
        operational_space(M, h, J, tau0, Jc, mu, params, ints, acc_w, acc_n, spec, rest)
    else:
        operational_space(M, h, J, tau0, None, 0.0, params, ints, acc_w, acc_n, spec, rest)
    if derived is not None:
        arrays = (field_vector(block, F, StepField.RHO_CONSTANTS), field_vector(ints, I, StepInt.RHO_CONSTANTS), state,
                  field_vector(block, F, StepField.RHO_WORK), field_vector(block, F, StepField.RHO_TERMS))  # fmt: skip
        rho = step_rho(Jw, J, M, h, tau0, e, de, drift, r, v, params, ints, spec, rest, mu, arrays, general, t,
                       vec[: 2 * m], user_rho)  # fmt: skip
    else:
        rho = step_rho(Jw, J, M, h, tau0, e, de, drift, r, v, params, ints, spec, rest, mu, None, None, t,
                       vec[: 2 * m], user_rho)  # fmt: skip
    robust_term(e, r, rho, phi, spec, A_lower, params, ints, u_r, out[o_diag : o_diag + N_DIAG])
    joint_torque(J, acc_w, u_r, acc_n, tau0, ints, f, tau)
    return step_status(t, q, v, tau, spec, params)


@njit(cache=True, inline="always")
def step_status(
    t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray, spec: np.ndarray, params: np.ndarray
) -> int:  # pragma: no cover
    """:class:`~robust_ts.kernels.abi.Status` of a step: non-finite input, a non-finite τ from finite input, σ below
    the singular threshold."""
    status = 0
    finite = np.isfinite(t)
    for k in range(q.shape[0]):
        finite = finite and np.isfinite(q[k])
    for k in range(v.shape[0]):
        finite = finite and np.isfinite(v[k])
    if not finite:
        status |= Status.NONFINITE_INPUT
    else:
        for k in range(tau.shape[0]):
            finite = finite and np.isfinite(tau[k])
        if not finite:
            status |= Status.NONFINITE_TORQUE
    if spec[SPEC_SIGMA] < params[Param.SIGMA0]:
        status |= Status.SINGULAR
    return status


def _configured(pose: bool, derived: bool, payload: bool, general: bool, pinocchio: bool) -> Any:
    """The entry of one configuration: :func:`task_step` with its pieces fixed as the closure's constants (``None``
    prunes a piece before typing, so each entry compiles only the pieces it uses). ``entry(t, q, v, block, ints)``,
    or with ``pinocchio`` ``entry(t, q, v, block, ints, views)`` (``data``'s buffers, :func:`copy_data`).

    Named by those constants (e.g. ``entry__bound_true__general_rho_none__is_pose_true__rho_none``,
    :func:`~robust_ts.kernels.caching.content_named`): its compiled symbol and its cache file are its
    configuration's, so that entries of two configurations compiled in two processes never define one symbol
    (issue 26)."""
    is_pose, rho, bound, general_rho = (True if flag else None for flag in (pose, derived, payload, general))
    if pinocchio:

        def entry_data(t: float, q: np.ndarray, v: np.ndarray, block: np.ndarray, ints: np.ndarray,
                       views: Any) -> int:  # pragma: no cover - compiled  # fmt: skip
            return task_step(t, q, v, block, ints, rho, is_pose, bound, general_rho, views)

        return content_named(entry_data)

    def entry(t: float, q: np.ndarray, v: np.ndarray, block: np.ndarray, ints: np.ndarray) -> int:  # pragma: no cover
        return task_step(t, q, v, block, ints, rho, is_pose, bound, general_rho, None)

    return content_named(entry)


#: :func:`task_step_at`'s one signature: ``q`` and ``v`` any 1-D float64 arrays (strided or read-only too), the
#: float block and the int block (C-contiguous, :class:`~robust_ts.kernels.step_layout.StepBlocks`).
_VECTOR = types.Array(types.float64, 1, "A", readonly=True)
_BLOCK, _INTS = types.Array(types.float64, 1, "C"), types.Array(types.int64, 1, "C")
AT_SIGNATURE = types.int64(types.float64, _VECTOR, _VECTOR, _BLOCK, _INTS)
#: The signature of an entry that reads ``data``'s buffers (``pin.crba`` before the step): one typed list of flat
#: views of them (:meth:`~robust_ts.control.engine.LawEngine.pinocchio_views`; one list unboxes in about 0.85 µs,
#: a second would cost as much again).
DATA_SIGNATURE = types.int64(*AT_SIGNATURE.args, types.ListType(types.Array(types.float64, 1, "C")))


#: The step of a configuration with a user's compiled ρ or φ: :data:`AT_SIGNATURE`'s (or :data:`DATA_SIGNATURE`'s)
#: arguments, then ρ and φ as first-class functions (:data:`~robust_ts.kernels.pieces.RHO_FUNCTION`, ``PHI_FUNCTION``).
USER_SIGNATURE = types.int64(*AT_SIGNATURE.args, RHO_FUNCTION, PHI_FUNCTION)
DATA_USER_SIGNATURE = types.int64(*DATA_SIGNATURE.args, RHO_FUNCTION, PHI_FUNCTION)


@functools.cache
def task_step_at(
    pose: bool = True,
    derived: bool = True,
    payload: bool = True,
    general: bool = False,
    pinocchio: bool = False,
    user_rho: Any = None,
    user_phi: Any = None,
) -> Any:
    """The hot path's entry for a configuration: ``task_step_at(pose, derived, payload, general)(t, q, v, block,
    ints)`` runs :func:`task_step` with only the pieces that configuration uses compiled (a position task compiles no
    pose error, a polynomial ρ no derived ρ, no payload bound no Woodbury, Eq. 26–27's derived ρ not the general one
    and the other way round; ``general`` implies ``derived``). With ``pinocchio`` (``pin.crba`` runs before the
    step) the entry also takes ``data``'s buffers (:data:`DATA_SIGNATURE`).

    Compiled for :data:`AT_SIGNATURE` (or :data:`DATA_SIGNATURE`) only, on first use (not at import): anything else
    (another dtype, a 2-D ``q``) raises ``TypeError`` instead of compiling a new specialisation, so that a caller
    can leave dtype and layout checks to it.

    ``user_rho``, ``user_phi``: a user's compiled ρ and φ (numba dispatchers of
    :data:`~robust_ts.kernels.pieces.RHO_SIGNATURE`, :data:`~robust_ts.kernels.pieces.PHI_SIGNATURE`), called by
    the step for :attr:`~robust_ts.kernels.abi.RhoKind.USER`, :attr:`~robust_ts.kernels.abi.PhiKind.USER`: the
    configuration's step for them (:data:`USER_SIGNATURE`) is cached, the entry that closes over them is compiled in
    each process, never cached (:func:`~robust_ts.kernels.pieces.user_entry`).
    """
    flags = (bool(pose), bool(derived) or bool(general), bool(payload), bool(general), bool(pinocchio))
    signature = DATA_SIGNATURE if pinocchio else AT_SIGNATURE
    if user_rho is not None or user_phi is not None:
        step = _step_for_users(*flags)
        user_signature = DATA_USER_SIGNATURE if pinocchio else USER_SIGNATURE
        return njit(signature)(user_entry(step, user_signature, user_rho, user_phi, bool(pinocchio)))  # no cache
    return njit(signature, cache=True)(_configured(*flags))


@functools.cache
def _step_for_users(pose: bool, derived: bool, payload: bool, general: bool, pinocchio: bool) -> Any:
    """The cached step of a configuration with a user's pieces (:data:`USER_SIGNATURE`), compiled on first use."""
    signature = DATA_USER_SIGNATURE if pinocchio else USER_SIGNATURE
    return njit(signature, cache=True)(_configured_for_users(pose, derived, payload, general, pinocchio))


def _configured_for_users(pose: bool, derived: bool, payload: bool, general: bool, pinocchio: bool) -> Any:
    """:func:`_configured`'s entry that also takes a user's ρ and φ as first-class functions
    (:data:`USER_SIGNATURE`, :mod:`~robust_ts.kernels.pieces`): one per configuration, named by it, whatever the
    functions (they are arguments)."""
    is_pose, rho, bound, general_rho = (True if flag else None for flag in (pose, derived, payload, general))
    if pinocchio:

        def users_entry_data(t: float, q: np.ndarray, v: np.ndarray, block: np.ndarray, ints: np.ndarray, views: Any,
                             user_rho: Any, user_phi: Any) -> int:  # pragma: no cover - compiled  # fmt: skip
            return task_step(t, q, v, block, ints, rho, is_pose, bound, general_rho, views, user_rho, user_phi)

        return content_named(users_entry_data)

    def users_entry(t: float, q: np.ndarray, v: np.ndarray, block: np.ndarray, ints: np.ndarray, user_rho: Any,
                    user_phi: Any) -> int:  # pragma: no cover - compiled  # fmt: skip
        return task_step(t, q, v, block, ints, rho, is_pose, bound, general_rho, None, user_rho, user_phi)

    return content_named(users_entry)
