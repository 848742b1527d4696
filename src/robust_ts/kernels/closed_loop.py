r"""The closed loop's hot loops in one compiled call each, with no Python between a step and the next: the
sampled-data control periods (the control step, its log row, the samples and the plant's RK4 substep) and a
continuous-time run's samples (the step at each sampled state, its log row and the samples).

With one substep per control period ``h``, period ``c`` is (as
:func:`~robust_ts.simulation.simulate.simulate`'s Python loop runs it, to the bit):
``τ = step(t, q, v)`` at ``t = c h`` (:func:`~robust_ts.kernels.step.task_step`), the step's out row
and ``t`` into the log's row ``c``, ``(q, v, τ)`` into the samples every ``every`` periods, then ``τ`` held over
``[t, t + h]`` and one RK4 substep of the plant (:func:`~robust_ts.kernels.plant.rk4_advance_at`).
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from numba import njit, types

from robust_ts.kernels.layout import Layout
from robust_ts.kernels.plant import bad_state
from robust_ts.kernels.step import AT_SIGNATURE

__all__ = ["BAD_STATE", "PROGRESS_LOGGED", "PROGRESS_PERIOD", "PROGRESS_SAMPLES", "control_periods", "record_samples"]

#: Where the compiled loop stands (int64, :func:`~robust_ts.kernels.layout.Layout.allocate`): the period in progress
#: (or the next one, once the call returns), the samples written and the log rows written.
PROGRESS_LAYOUT = Layout("closed-loop progress", [("period", 1), ("samples", 1), ("logged", 1)], dtype=np.int64)
PROGRESS_PERIOD, PROGRESS_SAMPLES, PROGRESS_LOGGED = (PROGRESS_LAYOUT.offset(k) for k in PROGRESS_LAYOUT.fields)
#: What :func:`record_samples`'s loop returns at a bad state (a status is never negative).
BAD_STATE = -1


@njit(cache=True, inline="always")
def _set_row(table: np.ndarray, k: int, x: np.ndarray) -> None:  # pragma: no cover - compiled
    """``table[k, :] = x`` as a loop (a slice assignment compiles numba's shape-mismatch message: seconds)."""
    for j in range(x.shape[0]):
        table[k, j] = x[j]


@njit(cache=True, inline="always")
def _check_tables(row: np.ndarray, rows: np.ndarray, nq: int, nv: int, Q: np.ndarray, V: np.ndarray,
                  TAU: np.ndarray) -> None:  # pragma: no cover - compiled  # fmt: skip
    """The tables' widths against what is copied into them (the loops copy without bounds checks)."""
    if rows.shape[1] != row.shape[0] or Q.shape[1] != nq or V.shape[1] != nv:
        raise ValueError("the loop's tables do not match the step's row or the state")
    if TAU.shape[1] != nv or row.shape[0] < nv:
        raise ValueError("the loop's torque table does not match the state")


def _control_periods(
    first: int,
    stop: int,
    h: float,
    every: int,
    stop_on: int,
    step: Any,
    block: np.ndarray,
    ints: np.ndarray,
    row: np.ndarray,
    advance: Any,
    plant: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    rows: np.ndarray,
    times: np.ndarray,
    Q: np.ndarray,
    V: np.ndarray,
    TAU: np.ndarray,
    progress: np.ndarray,
    max_velocity: float,
) -> int:  # pragma: no cover - compiled
    """Periods ``first ≤ c < stop``; returns the status of the last step taken. It stops after a period whose
    status has a bit of ``stop_on``, or whose sample is a bad state (:func:`~robust_ts.kernels.plant.bad_state`:
    not finite, or a speed over ``max_velocity``), so that the caller's divergence check finds it at once.

    Args:
        step, block, ints: The control step ``step(t, q, v, block, ints)`` (an entry of
            :func:`~robust_ts.kernels.step.task_step_at`) and its float and int blocks.
        row: The step's out row (τ first), copied into ``rows[c]`` (and ``t`` into ``times[c]``).
        advance, plant: The plant's substep ``advance(plant, τ, t)``
            (:func:`~robust_ts.kernels.plant.rk4_advance_at`) and its block (the array itself).
        q, v: The plant's state, advanced in place.
        Q, V, TAU: The samples, from row ``progress[PROGRESS_SAMPLES]`` on: ``(q, v)`` at ``t`` and the τ held
            from ``t``, for each ``c`` that ``every`` divides.
        progress: Kept current before each step and substep, so that a caller catching an exception of either
            knows where the loop stood (:data:`PROGRESS_PERIOD`, :data:`PROGRESS_SAMPLES`,
            :data:`PROGRESS_LOGGED`).
    """
    _check_tables(row, rows, q.shape[0], v.shape[0], Q, V, TAU)
    tau = row[: v.shape[0]]
    k = progress[PROGRESS_SAMPLES]
    status, bad = 0, False
    for c in range(first, stop):
        progress[PROGRESS_PERIOD] = c
        t = c * h
        status = step(t, q, v, block, ints)
        _set_row(rows, c, row)
        times[c] = t
        progress[PROGRESS_LOGGED] = c + 1
        if c % every == 0:
            _set_row(Q, k, q)
            _set_row(V, k, v)
            _set_row(TAU, k, tau)
            k += 1
            progress[PROGRESS_SAMPLES] = k
            bad = bad_state(q, v, max_velocity)
        advance(plant, tau, t)
        if status & stop_on or bad:
            progress[PROGRESS_PERIOD] = c + 1
            return status
    progress[PROGRESS_PERIOD] = stop
    return status


_INT, _FLOAT = types.int64, types.float64
_ROW, _TABLE = types.Array(_FLOAT, 1, "C"), types.Array(_FLOAT, 2, "C")
_VECTOR = AT_SIGNATURE.args[1]  # q, v as the step's entry takes them
_BLOCK, _INTS = AT_SIGNATURE.args[3], AT_SIGNATURE.args[4]  # its float and int blocks
#: The substep's signature (:func:`~robust_ts.kernels.plant.rk4_advance_at`): the plant's block, τ, t.
ADVANCE_SIGNATURE = types.none(_ROW, _ROW, _FLOAT)


@functools.cache
def control_periods() -> Any:
    """:func:`_control_periods`, compiled on first use (not at import: a run without the compiled loop never
    compiles it) for its one signature. The step and the substep are called as numba's first-class functions
    (code, not data), so neither is compiled again into the loop: it compiles once for every configuration. The
    step's blocks and the plant's block are passed as the arrays they are.
    """
    signature = _INT(_INT, _INT, _FLOAT, _INT, _INT, types.FunctionType(AT_SIGNATURE), _BLOCK, _INTS, _ROW,
                     types.FunctionType(ADVANCE_SIGNATURE), _ROW, _VECTOR, _VECTOR, _TABLE, _ROW, _TABLE, _TABLE,
                     _TABLE, types.Array(_INT, 1, "C"), _FLOAT)  # fmt: skip
    return njit(signature, cache=True)(_control_periods)


def _record_samples(
    first: int,
    at: np.ndarray,
    states: np.ndarray,
    q0: np.ndarray,
    stop_on: int,
    step: Any,
    block: np.ndarray,
    ints: np.ndarray,
    row: np.ndarray,
    rows: np.ndarray,
    times: np.ndarray,
    Q: np.ndarray,
    V: np.ndarray,
    TAU: np.ndarray,
    q: np.ndarray,
    max_velocity: float,
    progress: np.ndarray,
) -> int:  # pragma: no cover - compiled
    """Samples ``first + i`` of a continuous-time run at times ``at[i]`` and states ``states[:, i] = (δ, v)``
    (as :func:`~robust_ts.simulation.simulate.simulate`'s Python loop records them, to the bit): ``q = q₀ + δ``
    (into the scratch ``q``), the control step ``step(t, q, v, block, ints)``, its out ``row`` into ``rows[k]`` and
    ``t`` into ``times[k]``, and ``(q, v, τ)`` into row ``k`` of ``Q, V, TAU``.

    Returns the status of the last step, after a step whose status has a bit of ``stop_on``, or
    :data:`BAD_STATE` at a sample that is not finite or too fast (not recorded).
    ``progress[PROGRESS_SAMPLES]``: the samples recorded.
    """
    nv = q0.shape[0]
    if states.shape[0] != q.shape[0] + nv or q0.shape[0] != q.shape[0]:
        raise ValueError("record_samples: `states` must hold (delta, v) rows for `q0`'s size")
    _check_tables(row, rows, nv, nv, Q, V, TAU)
    tau = row[:nv]
    status = 0
    for i in range(at.shape[0]):
        k = first + i
        progress[PROGRESS_SAMPLES] = k
        for j in range(nv):
            q[j] = q0[j] + states[j, i]
        v = states[nv:, i]
        if bad_state(q, v, max_velocity):
            return BAD_STATE
        t = at[i]
        status = step(t, q, v, block, ints)
        _set_row(rows, k, row)
        times[k] = t
        _set_row(Q, k, q)
        _set_row(V, k, v)
        _set_row(TAU, k, tau)
        progress[PROGRESS_SAMPLES] = k + 1
        if status & stop_on:
            return status
    return status


@functools.cache
def record_samples() -> Any:
    """:func:`_record_samples`, compiled on first use for its one signature (the step as a first-class function,
    as in :func:`control_periods`)."""
    signature = _INT(_INT, _ROW, types.Array(_FLOAT, 2, "A"), _ROW, _INT, types.FunctionType(AT_SIGNATURE), _BLOCK,
                     _INTS, _ROW, _TABLE, _ROW, _TABLE, _TABLE, _TABLE, _ROW, _FLOAT,
                     types.Array(_INT, 1, "C"))  # fmt: skip
    return njit(signature, cache=True)(_record_samples)
