"""Small compiled helpers of the simulation hot loop (numba, cached on disk), and the RK4 plant's block.

An RK4 plant keeps its whole state in one float64 block laid out by :func:`rk4_layout` (its fields are
:class:`~robust_ts.kernels.abi.RK4Field`): the compiled entries receive the block itself, find the layout's table
at its start and slice every field by it (:func:`~robust_ts.kernels.layout.field_matrix`, bounds checked), so no
address is stored anywhere and a field outside the block is an error, never a read past its end.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from robust_ts.kernels.aba import articulated_body_acceleration
from robust_ts.kernels.abi import (
    N_BODY_COLUMNS,
    N_BODY_INTS,
    N_BODY_WORK,
    N_RK4_CONSTANTS,
    N_RK4_FIELDS,
    N_RK4_INTS,
    N_RK4_ROWS,
    BodyInt,
    RK4Constant,
    RK4Field,
    RK4Int,
    RK4Row,
)
from robust_ts.kernels.layout import COLS, OFFSET, ROWS, Layout, LayoutError, field_matrix, scratch_fill
from robust_ts.kernels.pointers import matrix_view


@njit(cache=True)
def axpy(x: np.ndarray, a: float, y: np.ndarray, out: np.ndarray) -> np.ndarray:  # pragma: no cover
    """``out = x + a y``."""
    for i in range(x.shape[0]):
        out[i] = x[i] + a * y[i]
    return out


@njit(cache=True)
def rk4_combine(
    x: np.ndarray, k1: np.ndarray, k2: np.ndarray, k3: np.ndarray, k4: np.ndarray, h: float, out: np.ndarray
) -> np.ndarray:  # pragma: no cover
    """``out = x + h/6 (k1 + 2 k2 + 2 k3 + k4)``."""
    c = h / 6.0
    for i in range(x.shape[0]):
        out[i] = x[i] + c * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return out


@njit(cache=True)
def friction_input(
    tau: np.ndarray,
    v: np.ndarray,
    viscous: np.ndarray,
    coulomb: np.ndarray,
    width: float,
    td: np.ndarray,
    out: np.ndarray,
) -> np.ndarray:  # pragma: no cover
    """``out = τ − (F_d q̇ + f_s tanh(q̇/w) + T_d)``: the torque the rigid body feels."""
    for i in range(v.shape[0]):
        out[i] = tau[i] - (viscous[i] * v[i] + coulomb[i] * np.tanh(v[i] / width) + td[i])
    return out


@njit(cache=True)
def bad_state(q: np.ndarray, v: np.ndarray, max_velocity: float) -> bool:  # pragma: no cover
    """True if ``q`` or ``v`` holds NaN/inf or ``|v_i| ≥ max_velocity``."""
    for i in range(q.shape[0]):
        if not np.isfinite(q[i]):
            return True
    for i in range(v.shape[0]):
        if not np.isfinite(v[i]) or abs(v[i]) >= max_velocity:
            return True
    return False


@njit(cache=True)
def first_bad_sample(
    Q: np.ndarray, V: np.ndarray, start: int, stop: int, max_velocity: float
) -> int:  # pragma: no cover - compiled
    """The first row ``k`` in ``[start, stop)`` where :func:`bad_state` ``(Q[k], V[k])`` holds, else −1."""
    for k in range(start, stop):
        if bad_state(Q[k], V[k], max_velocity):
            return k
    return -1


@njit(cache=True, inline="always")
def rk4_stage(k: int, X: np.ndarray, sizes: np.ndarray, a: np.ndarray) -> None:  # pragma: no cover
    r"""Finish RK4 stage ``k`` with its acceleration ``a`` and prepare stage ``k + 1``.

    Stages ``k = 0..3`` of ``(δ̇, v̇) = (v, q̈)`` with the stage states
    ``(δ, v)``, ``(δ + h/2 v₁, v + h/2 a₁)``, ``(δ + h/2 v₂, v + h/2 a₂)``,
    ``(δ + h v₃, v + h a₃)``; after the last, ``δ += h/6 (v₁ + 2v₂ + 2v₃ + v₄)``
    and ``v += h/6 (a₁ + 2a₂ + 2a₃ + a₄)``. ``k = −1`` only prepares stage 0 (call it
    first, after τ and the disturbance rows are set). Each prepared stage gets its net
    torque ``τ − (F_d v + f_s tanh(v/w) + T_d)``, with ``T_d`` at the stage time from the
    rows ``td_start/mid/end`` or, if ``sinusoid``, ``c + a sin(ω t + ψ)`` from the rows
    ``td_offset, …`` (:class:`~robust_ts.plants.SinusoidalDisturbance`).
    ``X`` holds the rows of :class:`~robust_ts.kernels.abi.RK4Row` (``X.shape[1] ≥ max(n, N_RK4_CONSTANTS)``), the
    last one the constants :class:`~robust_ts.kernels.abi.RK4Constant`; ``sizes`` the ints
    :class:`~robust_ts.kernels.abi.RK4Int`; ``a`` the stage's acceleration (the plant's ``data.ddq``, row ``ACC``
    of ``X`` or MuJoCo's ``data.qacc``; read for ``k ≥ 0``). The plants call it through :func:`plant_stage`
    (which also keeps a configuration of continuous joints, :func:`_stage`) or MuJoCo's stage.
    """
    R, C = RK4Row, RK4Constant
    n = sizes[RK4Int.N]
    if X.shape[0] < N_RK4_ROWS or X.shape[1] < max(n, N_RK4_CONSTANTS) or a.shape[0] < n:
        raise IndexError("an RK4 stage's state or acceleration is shorter than its velocities")
    t, h, width = X[R.CONSTANTS, C.T], X[R.CONSTANTS, C.H], X[R.CONSTANTS, C.WIDTH]
    sinusoid = sizes[RK4Int.SINUSOID] != 0
    if k >= 0:
        wk = 1.0 if (k == 0 or k == 3) else 2.0
        step = 0.5 * h if k < 2 else h
        for i in range(n):
            X[R.SUM_V, i] = (0.0 if k == 0 else X[R.SUM_V, i]) + wk * X[R.V_STAGE, i]
            X[R.SUM_A, i] = (0.0 if k == 0 else X[R.SUM_A, i]) + wk * a[i]
            if k < 3:
                X[R.Q_STAGE, i] = X[R.DELTA, i] + step * X[R.V_STAGE, i]
                X[R.V_STAGE, i] = X[R.V, i] + step * a[i]
            else:
                X[R.DELTA, i] += h / 6.0 * X[R.SUM_V, i]
                X[R.V, i] += h / 6.0 * X[R.SUM_A, i]
        if k == 3:
            return
    else:
        for i in range(n):
            X[R.Q_STAGE, i] = X[R.DELTA, i]
            X[R.V_STAGE, i] = X[R.V, i]
    nxt = k + 1
    row = R.TD_START if nxt == 0 else (R.TD_END if nxt == 3 else R.TD_MID)
    ts = t + (0.0 if nxt == 0 else (h if nxt == 3 else 0.5 * h))
    for i in range(n):
        vi = X[R.V_STAGE, i]
        if sinusoid:
            td = X[R.TD_OFFSET, i] + X[R.TD_AMPLITUDE, i] * np.sin(X[R.TD_OMEGA, i] * ts + X[R.TD_PHASE, i])
        else:
            td = X[row, i]
        X[R.NET, i] = X[R.TAU, i] - (X[R.VISCOUS, i] * vi + X[R.COULOMB, i] * np.tanh(vi / width) + td)


@njit(cache=True)
def _angles_from_configuration(X: np.ndarray, n: int, config: np.ndarray, qmap: np.ndarray) -> None:  # pragma: no cover
    """``θ`` (row ``DELTA``) from the configuration ``(2, nq)``: ``q[idx_q]`` for a 1-DoF joint, ``atan2(s, c)``
    for a continuous one whose ``(c, s)`` differ from what the last substep wrote (the caller set it; else θ is
    kept, to the bit). ``qmap`` ``(n, 2)``: per velocity index its ``idx_q`` and 1 if continuous
    (:func:`check_rk4_block` checked every ``idx_q`` at construction)."""
    if qmap.shape[0] < n or qmap.shape[1] < 2 or config.shape[0] < 2:
        raise IndexError("an RK4 block's configuration map does not cover its velocities")
    for i in range(n):
        iq = qmap[i, 0]
        if qmap[i, 1] == 0:
            X[RK4Row.DELTA, i] = config[0, iq]
            continue
        c, s = config[0, iq], config[0, iq + 1]
        if c != config[1, iq] or s != config[1, iq + 1]:
            X[RK4Row.DELTA, i] = np.arctan2(s, c)
            config[1, iq], config[1, iq + 1] = c, s


@njit(cache=True)
def _configuration_from_angles(X: np.ndarray, n: int, config: np.ndarray, qmap: np.ndarray) -> None:  # pragma: no cover
    """The configuration from ``θ`` (row ``DELTA``): ``q[idx_q] = θ``, or ``(cos θ, sin θ)`` for a continuous
    joint, whose θ is first brought back into ``[−π, π]`` (it would lose digits growing turn after turn)."""
    if qmap.shape[0] < n or qmap.shape[1] < 2 or config.shape[0] < 2:
        raise IndexError("an RK4 block's configuration map does not cover its velocities")
    for i in range(n):
        iq, th = qmap[i, 0], X[RK4Row.DELTA, i]
        if qmap[i, 1] == 0:
            config[0, iq] = th
            continue
        if abs(th) > np.pi:
            th -= 2.0 * np.pi * np.round(th / (2.0 * np.pi))
            X[RK4Row.DELTA, i] = th
        c, s = np.cos(th), np.sin(th)
        config[0, iq], config[0, iq + 1] = c, s
        config[1, iq], config[1, iq + 1] = c, s


# ------------------------------------------------------------------ the RK4 plant's block


def rk4_layout(nv: int, bodies: int = 0, nq: int | None = None) -> Layout:
    """The block of an RK4 plant with ``nv`` velocities (fields :class:`~robust_ts.kernels.abi.RK4Field`, in that
    order): ``bodies`` rows for the compiled articulated-body pass (0: the plant calls ``pin.aba``), and with
    ``nq`` a configuration field (continuous joints: :attr:`~robust_ts.kernels.abi.RK4Int.CONFIG`)."""
    F = RK4Field
    shapes = {
        F.TABLE: (N_RK4_FIELDS, 3),
        F.SIZES: (N_RK4_INTS,),
        F.X: (N_RK4_ROWS, max(nv, N_RK4_CONSTANTS)),
        F.BODY: (bodies, N_BODY_COLUMNS),
        F.BODY_INT: (bodies, N_BODY_INTS),
        F.BODY_WORK: (bodies, N_BODY_WORK),
        F.CONFIG: (2, 0 if nq is None else nq),
        F.CONFIG_MAP: (0 if nq is None else nv, 2),
    }
    return Layout("rk4", [(field.name.lower(), shapes[field]) for field in F])


def rk4_allocate(layout: Layout, nv: int, *, sinusoid: bool = False) -> np.ndarray:
    """A new block of ``layout`` (:func:`rk4_layout`): zeros, its table at its start and the sizes of ``nv``
    velocities (the configuration flag set when the layout has a configuration field); NaN instead of zeros under
    ``ROBUST_TS_POISON_SCRATCH`` (:func:`~robust_ts.kernels.layout.scratch_fill`)."""
    block = layout.allocate(scratch_fill())
    ints = block.view(np.int64)
    if layout.offset("table") != 0:  # the kernel reads the table at 0 (rk4_layout declares it first)
        raise LayoutError(f"{layout!r}: the table must be the first field")
    ints[layout.span("table")] = layout.table(RK4Field).ravel()
    sizes = ints[layout.span("sizes")]
    sizes[RK4Int.N], sizes[RK4Int.SINUSOID] = nv, int(sinusoid)
    sizes[RK4Int.CONFIG] = int(layout.shape("config")[1] > 0)
    return block


def int_field(layout: Layout, block: np.ndarray, name: str) -> np.ndarray:
    """The int64 field ``name`` of ``block`` (a view through the block's int64 words, shaped as declared)."""
    return layout.view(block, name).view(np.int64)


def check_rk4_block(layout: Layout, block: np.ndarray) -> np.ndarray:
    """``block`` if it is a whole block of ``layout`` whose table, sizes and indices the kernels may trust: its
    table is ``layout``'s, ``N`` fits the state, every body's parent comes before it and its ``idx_v`` and every
    ``idx_q`` of the configuration map lie inside their vectors; else :class:`~robust_ts.kernels.layout.LayoutError`
    (at construction, before any compiled call reads it)."""
    layout.check(block)
    if not np.array_equal(int_field(layout, block, "table"), layout.table(RK4Field)):
        raise LayoutError(f"{layout!r}: the block's table is not its layout's")
    sizes, (rows, cols) = int_field(layout, block, "sizes"), layout.shape("x")
    n, nq = int(sizes[RK4Int.N]), layout.shape("config")[1]
    if rows != N_RK4_ROWS or not 0 <= n <= cols or cols < N_RK4_CONSTANTS:
        raise LayoutError(f"{layout!r}: {n} velocities do not fit the state of {rows} × {cols}")
    body_int = int_field(layout, block, "body_int")
    parent, idx_v = body_int[:, BodyInt.PARENT], body_int[:, BodyInt.IDX_V]
    if np.any(parent < -1) or np.any(parent >= np.arange(len(parent))) or np.any((idx_v < 0) | (idx_v >= n)):
        raise LayoutError(f"{layout!r}: a body's parent or velocity index lies outside the model")
    qmap = int_field(layout, block, "config_map")
    if (sizes[RK4Int.CONFIG] != 0) != (nq > 0) or (nq > 0 and qmap.shape[0] != n):
        raise LayoutError(f"{layout!r}: the configuration flag and fields disagree")
    iq, continuous = qmap[:, 0], qmap[:, 1]
    if np.any(iq < 0) or np.any(iq + (continuous != 0) >= nq) or np.any((continuous < 0) | (continuous > 1)):
        raise LayoutError(f"{layout!r}: the configuration map points outside q ({nq})")
    return block


@njit(cache=True, inline="always")
def _flat(buf: np.ndarray, table: np.ndarray, k: int) -> np.ndarray:  # pragma: no cover - compiled
    """The field ``k`` of ``table`` as one flat row: :func:`~robust_ts.kernels.layout.field_vector`'s elements as
    a :func:`~robust_ts.kernels.layout.field_matrix` view (bounds checked, no reference count)."""
    return matrix_view(buf, table[k, OFFSET], 1, table[k, ROWS] * table[k, COLS])[0]


@njit(cache=True, inline="always")
def rk4_fields(block: np.ndarray) -> tuple[np.ndarray, ...]:  # pragma: no cover - compiled
    """Every field of the block a kernel uses, each a view of it checked against it (and no reference count): the
    state ``X``, the sizes, the configuration and its map, the bodies, their ints and their workspace. The block's
    table is its first field, read at 0 through the block's int64 words."""
    ints = block.view(np.int64)
    table = matrix_view(ints, 0, N_RK4_FIELDS, 3)
    X, sizes = field_matrix(block, table, RK4Field.X), _flat(ints, table, RK4Field.SIZES)
    if sizes.shape[0] < N_RK4_INTS or X.shape[0] < N_RK4_ROWS or X.shape[1] < max(sizes[RK4Int.N], N_RK4_CONSTANTS):
        raise IndexError("an RK4 block's state does not hold its velocities")
    config, qmap = field_matrix(block, table, RK4Field.CONFIG), field_matrix(ints, table, RK4Field.CONFIG_MAP)
    model, W = field_matrix(block, table, RK4Field.BODY), field_matrix(block, table, RK4Field.BODY_WORK)
    return X, sizes, config, qmap, model, field_matrix(ints, table, RK4Field.BODY_INT), W


@njit(cache=True, inline="always")
def _stage(k: int, X: np.ndarray, sizes: np.ndarray, config: np.ndarray, qmap: np.ndarray,
           a: np.ndarray) -> None:  # pragma: no cover - compiled  # fmt: skip
    """:func:`rk4_stage` with the configuration of :attr:`~robust_ts.kernels.abi.RK4Int.CONFIG`: before stage 0
    the angles from the configuration the caller may have written, after the last the configuration from them."""
    on = sizes[RK4Int.CONFIG] != 0
    if k < 0 and on:
        _angles_from_configuration(X, sizes[RK4Int.N], config, qmap)
    rk4_stage(k, X, sizes, a)
    if k == 3 and on:
        _configuration_from_angles(X, sizes[RK4Int.N], config, qmap)


@njit(cache=True)
def plant_stage(k: int, block: np.ndarray, a: np.ndarray) -> None:  # pragma: no cover - compiled
    """Stage ``k`` of the block's RK4 substep (:func:`rk4_stage`) with the acceleration ``a`` (``pin.aba``'s
    ``data.ddq``): what the plant calls between four ``pin.aba`` calls."""
    X, sizes, config, qmap, _, _, _ = rk4_fields(block)
    _stage(k, X, sizes, config, qmap, a)


@njit(cache=True, inline="always")
def _hold(X: np.ndarray, sizes: np.ndarray, config: np.ndarray, qmap: np.ndarray, tau: np.ndarray,
          t: float) -> None:  # pragma: no cover - compiled  # fmt: skip
    """Hold ``tau`` (row ``TAU`` of ``X``) from time ``t`` and prepare RK4 stage 0 (:func:`rk4_stage` ``(−1, …)``)."""
    n = sizes[RK4Int.N]
    if tau.shape[0] < n:
        raise IndexError("the held torque is shorter than the plant's velocities")
    X[RK4Row.CONSTANTS, RK4Constant.T] = t
    for i in range(n):
        X[RK4Row.TAU, i] = tau[i]
    _stage(-1, X, sizes, config, qmap, X[RK4Row.ACC])


@njit(cache=True)
def rk4_begin_at(block: np.ndarray, tau: np.ndarray, t: float) -> None:  # pragma: no cover - compiled
    """Hold ``tau`` from time ``t`` and prepare RK4 stage 0 of the block (:func:`_hold`)."""
    X, sizes, config, qmap, _, _, _ = rk4_fields(block)
    _hold(X, sizes, config, qmap, tau, t)


@njit(cache=True, inline="always")
def _compiled_substep(X: np.ndarray, sizes: np.ndarray, config: np.ndarray, qmap: np.ndarray, model: np.ndarray,
                      body_ints: np.ndarray, W: np.ndarray) -> None:  # pragma: no cover - compiled  # fmt: skip
    """Stage 0 prepared: four :func:`~robust_ts.kernels.aba.articulated_body_acceleration` passes into row
    ``ACC``, each finished by :func:`rk4_stage` (the fields of :func:`rk4_fields`)."""
    bodies = model.shape[0]
    if model.shape[1] != N_BODY_COLUMNS or body_ints.shape[0] != bodies or body_ints.shape[1] != N_BODY_INTS:
        raise IndexError("an RK4 block's bodies do not match their ints")
    if W.shape[0] != bodies or W.shape[1] != N_BODY_WORK:
        raise IndexError("an RK4 block's body workspace does not match its bodies")
    n, g = sizes[RK4Int.N], RK4Constant.GRAVITY
    gravity = X[RK4Row.CONSTANTS, g : g + 3]
    q, v, net, acc = X[RK4Row.Q_STAGE, :n], X[RK4Row.V_STAGE, :n], X[RK4Row.NET, :n], X[RK4Row.ACC, :n]
    for k in range(4):
        articulated_body_acceleration(model, body_ints, gravity, q, v, net, W, acc)
        _stage(k, X, sizes, config, qmap, acc)


@njit(cache=True)
def plant_substep(block: np.ndarray, prepare: bool) -> None:  # pragma: no cover - compiled
    """One whole RK4 substep of the block with the compiled articulated-body pass: stage 0 prepared first if
    ``prepare`` (as ``plant_stage(−1, …)``, the clock and the disturbance rows set), else by :func:`rk4_begin_at`."""
    X, sizes, config, qmap, model, body_ints, W = rk4_fields(block)
    if prepare:
        _stage(-1, X, sizes, config, qmap, X[RK4Row.ACC])
    _compiled_substep(X, sizes, config, qmap, model, body_ints, W)


@njit(cache=True)
def rk4_advance_at(block: np.ndarray, tau: np.ndarray, t: float) -> None:  # pragma: no cover - compiled
    """:func:`rk4_begin_at` then :func:`plant_substep`: hold ``tau`` from ``t`` and take one substep, in one call."""
    X, sizes, config, qmap, model, body_ints, W = rk4_fields(block)
    _hold(X, sizes, config, qmap, tau, t)
    _compiled_substep(X, sizes, config, qmap, model, body_ints, W)
