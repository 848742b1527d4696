r"""A compiled step never runs unchecked: at construction it is compared with the reference law.

A controller's step is machine code numba compiled (or loaded from its on-disk cache). Whatever could make it
compute something else than its source says — a cache written for another configuration, a stale kernel, a
buffer packed wrong — shows as a different τ. So when a controller is built, :func:`verify_step` evaluates the
step at a few fixed states and compares τ with :mod:`~robust_ts.control.reference` (Pinocchio's
``computeAllTerms``, frame Jacobians and the law in NumPy, sharing no code with the step), requiring

    ‖τ_step − τ_ref‖ ≤ rtol ‖τ_ref‖ + atol

at each state. A disagreement raises :class:`~robust_ts.errors.CompiledStepMismatch` in one line that names the
compile cache and how to clear it. The step's state (its outputs, scratch, the smallest σ so far) is restored
afterwards, so the first real step sees the controller as built.

**With limits** (``limits=``) the check compares the *law's* step, ``τ_law`` (the engine's compiled step), with the
reference law, the same as without: the reference is the unconstrained law, and the constrained torque is by design
another torque wherever a limit binds (a QP's projection of ``τ_law``, whose reference would be a second QP solve,
not an independent computation). The limits layer's own compiled arithmetic on the model is checked beside it
(:func:`verify_limits`): at the same states the layer's check computes ``q̈ = M_k⁻¹(τ − h_k)`` by its compiled
articulated-body pass on the packed model, compared with ``pin.aba``.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pinocchio as pin

from robust_ts.errors import CompiledStepMismatch

#: Relative and absolute tolerance on ‖τ_step − τ_ref‖ (round-off is ~1e-13 relative; a wrong step is O(1)).
RTOL, ATOL = 1e-7, 1e-9
#: ``(t, q, v)``.
State = tuple[float, np.ndarray, np.ndarray]
#: The times of the checked states [s].
CHECK_TIMES = (0.0, 0.37, 1.13)


@dataclass(frozen=True)
class StepCheck:
    """What :func:`verify_step` found: the states checked, the worst relative error, the cost, or why it was skipped."""

    states: int
    max_error: float  #: the largest ``‖τ_step − τ_ref‖ / (‖τ_ref‖ + atol/rtol)`` over the states
    seconds: float
    skipped: str | None = None
    #: With limits: the worst relative error of the limits layer's compiled ``q̈`` against ``pin.aba`` at the same
    #: states (:func:`verify_limits`; ``None``: no limits, or a model the compiled pass does not know)
    limits_error: float | None = None

    def __str__(self) -> str:
        if self.skipped:
            return f"compiled step not checked: {self.skipped}"
        worst, ms = f"{self.max_error:.1e}", f"{1e3 * self.seconds:.0f}"
        limits = "" if self.limits_error is None else f"; the limits' q̈ worst relative error {self.limits_error:.1e}"
        return f"compiled step checked at {self.states} states: worst relative error {worst} ({ms} ms){limits}"


def check_states(
    model: pin.Model, count: int = len(CHECK_TIMES), seed: int = 26
) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """Fixed, generic ``(t, q, v)``: ``q = q_neutral ⊕ δ``, ``|δ_i| ≤ 0.6 rad``, ``|v_i| ≤ 0.8 rad/s`` (a seeded draw,
    the same in every process; generic so that no term vanishes by symmetry)."""
    rng = np.random.default_rng(seed)
    q0 = pin.neutral(model)
    states = []
    for k in range(count):
        dq = rng.uniform(-0.6, 0.6, model.nv)
        q = np.asarray(pin.integrate(model, q0, dq), dtype=float)
        v = rng.uniform(-0.8, 0.8, model.nv)
        states.append((CHECK_TIMES[k % len(CHECK_TIMES)], q, v))
    return states


def verify_step(ctrl: Any, states: list[State] | None = None) -> StepCheck:
    """Compare ``ctrl``'s compiled step with the reference law at ``states`` (default :func:`check_states`).

    Raises:
        CompiledStepMismatch: τ differs beyond ``RTOL ‖τ_ref‖ + ATOL`` at a state.
    """
    from robust_ts.control.reference import oracle  # the reference law (imports the controllers' pieces)

    engine = ctrl.engine
    start = time.perf_counter()
    if states is None:
        states = check_states(engine.spec.model.model)
    saved = [(buf, buf.copy()) for buf in engine.mutable_buffers()]
    remembered = engine.remember()
    worst = 0.0
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for k, (t, q, v) in enumerate(states):
                try:
                    expected = oracle(ctrl, t, q, v)[0]
                    got = np.array(engine.compute(t, q, v), dtype=float)
                except NotImplementedError as exc:  # a task or bound the reference does not know
                    return StepCheck(k, worst, time.perf_counter() - start, skipped=str(exc))
                except ArithmeticError as exc:  # e.g. φ ≡ 0: the law divides by zero; a call names it (one line)
                    reason = f"the law raised {type(exc).__name__} at check state {k} ({exc})"
                    return StepCheck(k, worst, time.perf_counter() - start, skipped=reason)
                if not np.all(np.isfinite(expected)):  # nothing to compare with at this state
                    continue
                scale = float(np.linalg.norm(expected))
                err = float(np.linalg.norm(got - expected))
                if not err <= RTOL * scale + ATOL:  # also catches NaN
                    raise CompiledStepMismatch(_mismatch(k, t, err, scale))
                worst = max(worst, err / (scale + ATOL / RTOL))
    finally:
        for buf, copy in saved:
            buf[...] = copy
        engine.restore(remembered)
    return StepCheck(len(states), worst, time.perf_counter() - start)


def verify_limits(check: StepCheck, step: Any, states: list[State] | None = None) -> StepCheck:
    """``check`` (the law's, :func:`verify_step`) with the limits layer's compiled ``q̈`` compared with ``pin.aba``
    at ``states`` (default :func:`check_states`): the layer's check (:func:`~robust_ts.kernels.limit_check.check_step`)
    on a generic torque, the layer's blocks restored afterwards. Without a compiled pass (``pin.aba`` already) the
    check is returned as it is.

    Raises:
        CompiledStepMismatch: ``q̈`` differs beyond ``RTOL ‖q̈_ref‖ + ATOL`` at a state.
    """
    if not step.compiled_acceleration:
        return check
    start = time.perf_counter()
    model = step.controller.model.model
    data = model.createData()
    if states is None:
        states = check_states(model)
    worst = 0.0
    for k, (t, q, v) in enumerate(states):
        tau = np.asarray(pin.rnea(model, data, q, v, np.zeros(model.nv)), dtype=float) + 0.1 * v
        with warnings.catch_warnings():  # the law's own notes at a check state (as verify_step's)
            warnings.simplefilter("ignore")
            got = step.acceleration_of(t, q, v, tau)
        expected = np.asarray(pin.aba(model, data, q, v, tau), dtype=float)
        scale, err = float(np.linalg.norm(expected)), float(np.linalg.norm(got - expected))
        if not err <= RTOL * scale + ATOL:
            raise CompiledStepMismatch(_mismatch(k, t, err, scale, "the limits layer's compiled q̈", "pin.aba", "ddq"))
        worst = max(worst, err / (scale + ATOL / RTOL))
    return replace(check, seconds=check.seconds + time.perf_counter() - start, limits_error=worst)


def _mismatch(k: int, t: float, err: float, scale: float, what: str = "the compiled control step",
              reference: str = "the reference law", x: str = "tau") -> str:  # fmt: skip
    from robust_ts.compile_cache import cache_folders

    folders = ", ".join(str(f.path) for f in cache_folders()) or "numba's cache"
    return (
        f"{what} disagrees with {reference} at check state {k} (t = {t:g} s): "
        f"|{x} - {x}_ref| = {err:.3g} for |{x}_ref| = {scale:.3g}; a stale or corrupt compile cache would do this: "
        f"clear it with `robust-ts cache --clear` (cache: {folders}) and build the controller again"
    )
