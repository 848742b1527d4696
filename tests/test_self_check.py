"""A compiled step never runs unchecked (:mod:`robust_ts.control.self_check`): every controller compares its step
with the reference law when it is built, raises one clear error when they disagree, and leaves no trace."""

from __future__ import annotations

import numpy as np
import pytest

import robust_ts as rts
from robust_ts.control.self_check import ATOL, RTOL, check_states, verify_step
from robust_ts.errors import CompiledStepMismatch
from robust_ts.kernels.abi import Param


@pytest.fixture(scope="module")
def paper() -> rts.scenarios.Scenario:
    return rts.scenarios.paper_two_link()


def test_every_controller_is_checked_when_built(paper: rts.scenarios.Scenario) -> None:
    ctrl = paper.controller
    osc = rts.OperationalSpaceController(ctrl.model, ctrl.task, ctrl.reference)
    for c in (ctrl, osc):
        check = c.step_check
        assert check.skipped is None and check.states == 3
        assert check.max_error < 1e-12  # round-off: the step and the reference share no code
        assert "checked at 3 states" in str(check)


def test_the_check_states_are_fixed_and_generic(paper: rts.scenarios.Scenario) -> None:
    model = paper.controller.model.model
    a, b = check_states(model), check_states(model)
    for (ta, qa, va), (tb, qb, vb) in zip(a, b):
        assert ta == tb and np.array_equal(qa, qb) and np.array_equal(va, vb)
    assert len({t for t, _, _ in a}) == len(a)  # different times, so φ(t) and the reference vary
    assert all(np.all(v != 0.0) for _, _, v in a)


def test_a_step_that_computes_something_else_is_refused(paper: rts.scenarios.Scenario) -> None:
    """The failure of issue 26: a step running other constants than its controller's. Here the packed gain K is
    changed behind the controller's back (what a cache compiled for another configuration did)."""
    ctrl = rts.scenarios.paper_two_link().controller
    params = ctrl.engine.mutable_buffers()[0]
    params[Param.K] *= 1.01
    with pytest.raises(CompiledStepMismatch) as info:
        verify_step(ctrl)
    message = str(info.value)
    assert "\n" not in message
    assert "robust-ts cache --clear" in message and "reference law" in message


def test_the_check_leaves_the_step_as_built(paper: rts.scenarios.Scenario) -> None:
    ctrl = rts.scenarios.paper_two_link().controller
    before = [b.copy() for b in ctrl.engine.mutable_buffers()]
    assert ctrl.last is None  # the check's steps are not the controller's
    verify_step(ctrl)
    after = ctrl.engine.mutable_buffers()
    assert all(np.array_equal(x, y, equal_nan=True) for x, y in zip(before, after))
    assert ctrl.last is None and ctrl.engine.min_sigma == np.inf


def test_tolerance_is_round_off_not_slack() -> None:
    assert RTOL <= 1e-7 and ATOL <= 1e-9


def test_a_constrained_controller_checks_its_law_and_the_limits_acceleration() -> None:
    """With ``limits=`` the check is the law's (τ_law against the reference law: the constrained τ is by design
    another torque wherever a limit binds), and the limits layer's compiled q̈ (here from the law's step's M_k, h_k)
    is compared with ``pin.aba``; a step whose M_k is another model's is refused the same way, and the check leaves
    every block as it was."""
    from robust_ts.control.self_check import verify_limits
    from robust_ts.kernels.abi import BodyColumn
    from robust_ts.kernels.step_layout import StepField

    sc = rts.scenarios.panda_pose()
    ctrl = sc.controller
    limits = rts.JointLimits.from_model(ctrl.model, effort_scale=0.4, control_period=ctrl.control_period or 1e-3)
    constrained = ctrl.replace(limits=limits)
    check = constrained.step_check
    assert check.skipped is None and check.states == 3 and check.max_error < 1e-10
    assert check.limits_error is not None and check.limits_error < 1e-10
    assert "the limits' q̈" in str(check)
    step, blocks = constrained._limited, constrained.engine.blocks
    before = step.blocks.block.copy(), step.blocks.int_block.copy(), blocks.block.copy()
    model = blocks.field(StepField.MODEL)
    model[:, BodyColumn.MASS] *= 1.5  # the step's kinematics on another model than the controller's
    with pytest.raises(CompiledStepMismatch, match=r"limits layer's compiled q̈ disagrees with pin\.aba"):
        verify_limits(ctrl.step_check, step)
    model[:, BodyColumn.MASS] /= 1.5
    assert np.array_equal(step.blocks.block, before[0], equal_nan=True)
    assert np.array_equal(step.blocks.int_block, before[1])
    assert np.allclose(blocks.block, before[2], rtol=1e-15, atol=0.0, equal_nan=True)
