"""Limits inside the law (issue 29): the limits object, the viability bounds, the QP layer, the certificate under
limits, the design's prediction, and the Panda's limits case on the Pinocchio and MuJoCo plants and from the CLI.

Nothing here times anything (``benchmarks/test_limits_bench.py`` measures the step's cost as ratios).
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pinocchio as pin
import pytest

import robust_ts as rts
from robust_ts.analysis.metrics import constraint_report, limits_summary, summary
from robust_ts.control.constrained import LimitedStep
from robust_ts.control.limits import JointLimits
from robust_ts.errors import InvalidArgument
from robust_ts.kernels.limit_layout import LimitBit
from robust_ts.kernels.viability import viability_bounds
from robust_ts.simulation.health import assess
from robust_ts.simulation.result import Result
from robust_ts.simulation.simulate import _compiled_step

CASE = {}


def case() -> rts.scenarios.Scenario:
    """The Panda's limits case with the QP (built once: its design examines the path)."""
    if "qp" not in CASE:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the design says it cannot certify where the limits bind
            CASE["qp"] = rts.scenarios.panda_limits(constraints="qp")
    return CASE["qp"]


def law_of(ctrl):
    """The same controller without limits."""
    if "plain" not in CASE:
        CASE["plain"] = ctrl.replace(limits=None)
    return CASE["plain"]


def _one_joint(lo=-1.0, hi=1.0, vmax=2.0, a_stop=10.0, dt=1e-3, margin=0.0, v_margin=0.0) -> JointLimits:
    a = lambda x: np.array([float(x)])  # noqa: E731
    return JointLimits(names=("j",), effort_lower=a(-10), effort_upper=a(10), rate=a(np.inf), position_lower=a(lo),
                       position_upper=a(hi), velocity=a(vmax), stop_acceleration=a(a_stop), control_period=dt,
                       position_margin=margin, velocity_margin=v_margin)  # fmt: skip


# --------------------------------------------------------------------------------------------- the limits
def test_limits_from_the_model_with_overrides():
    robot = rts.RobotModel.from_example_robot_data("panda", locked_joints=rts.scenarios.LOCKED_JOINTS["panda"])
    urdf = robot.effort_limit
    L = JointLimits.from_model(robot, effort_scale=0.4, rate=1000.0, effort={"panda_joint7": 3.0},
                               upper={6: 2.5}, velocity=[1.0] * 7)  # fmt: skip
    assert L.names[0] == "panda_joint1" and L.n == 7
    np.testing.assert_allclose(L.effort_upper[:6], 0.4 * urdf[:6])
    assert L.effort_upper[6] == 3.0 and np.all(L.effort_lower == -L.effort_upper)  # an override is not scaled
    assert np.all(L.rate == 1000.0) and L.has_rate
    assert L.position_upper[6] == 2.5 and L.position_lower[6] == robot.model.lowerPositionLimit[6]
    assert np.all(L.velocity == 1.0)
    assert np.all(L.stop_acceleration > 0) and np.all(np.isfinite(L.stop_acceleration))
    back = JointLimits.from_dict(json.loads(json.dumps(L.as_dict())))
    for name in ("effort_upper", "rate", "position_lower", "position_upper", "velocity"):
        np.testing.assert_array_equal(getattr(back, name), getattr(L, name))
    assert not JointLimits.from_model(robot).has_rate  # no rate limit unless given
    with pytest.raises(InvalidArgument, match="no joint 'elbow'"):
        JointLimits.from_model(robot, effort={"elbow": 1.0})
    with pytest.raises(InvalidArgument, match="7 numbers"):
        JointLimits.from_model(robot, velocity=[1.0, 2.0])
    with pytest.raises(InvalidArgument, match="margin"):
        JointLimits.from_model(robot, lower={0: 0.0}, upper={0: 0.01})


def test_viability_bound_is_the_braking_curve_at_the_next_sample():
    """At the bound, the next state sits on q̇⁺ = sqrt(2ā(q_max − q⁺)); above it, past it (Del Prete 2018)."""
    hi, a_stop, dt = 1.0, 10.0, 1e-3
    for q, v in ((0.95, 0.8), (0.99, 0.3), (0.5, 2.0), (0.999, -0.5)):
        lower, upper = viability_bounds(q, v, -1.0, hi, a_stop, dt)
        for a, on in ((upper, True), (upper + 1.0, False)):
            q1, v1 = q + dt * v + 0.5 * dt * dt * a, v + dt * a
            gap = v1 - np.sqrt(max(2.0 * a_stop * (hi - q1), 0.0))
            if on:
                assert abs(gap) < 1e-9 or v1 <= 0.0
            else:
                assert gap > 0.0
        assert lower < upper
    lower, upper = viability_bounds(1.0, 5.0, -1.0, hi, a_stop, dt)  # past viability: the hardest braking
    assert upper == -a_stop


def test_acceleration_bounds_take_the_tightest_and_keep_position_over_velocity():
    L = _one_joint(lo=-1.0, hi=1.0, vmax=2.0, a_stop=10.0)
    lo, hi = L.acceleration_bounds([0.0], [0.0])  # far from the position limits: the velocity's
    np.testing.assert_allclose((lo[0], hi[0]), (-2000.0, 2000.0))
    lo, hi = L.acceleration_bounds([0.999], [0.5])  # close, fast: the viability bound, braking
    assert hi[0] < 0.0 and hi[0] == pytest.approx(viability_bounds(0.999, 0.5, -1.0, 1.0, 10.0, 1e-3)[1])
    lo, hi = L.acceleration_bounds([0.0], [2.5])  # over the velocity limit, far from the stops: brake to it
    assert hi[0] == pytest.approx((2.0 - 2.5) / 1e-3) and lo[0] <= hi[0]


def test_the_layer_s_blocks_come_from_their_layouts_and_a_misfit_is_loud():
    """Every buffer the compiled check and QP read is a field of two blocks declared once
    (``kernels/limit_layout.py``): the sizes are the layouts', a wrong block is a LayoutError before any call, and a
    short one an IndexError in the kernel, never a read past its end."""
    from robust_ts.kernels.layout import LayoutError
    from robust_ts.kernels.limit_check import check_step
    from robust_ts.kernels.limit_layout import LimitBlocks, LimitField, float_layout, int_layout

    step = case().controller._limited
    blocks = step.blocks
    # a compiled law: the check reads the step's M_k, h_k (no articulated-body model of its own)
    assert blocks.block.size == float_layout(7, 6, 0).size and blocks.int_block.size == int_layout(7, 6, 0).size
    assert np.shares_memory(step._tau, blocks.block) and np.shares_memory(step._H, blocks.block)
    with pytest.raises(LayoutError):
        blocks.check(blocks.block[:-1].copy(), blocks.int_block)
    small = LimitBlocks(7, 0, 0)
    with pytest.raises(IndexError, match="outside its buffer"):
        check_step(0.0, small.block[:20].copy(), small.int_block, np.zeros(7), np.zeros(7), np.zeros(7), np.zeros(1),
                   np.zeros(1, dtype=np.int64))  # fmt: skip
    assert np.isneginf(small.field(LimitField.T_PREV)[0])  # no step yet: the first has no rate box


# --------------------------------------------------------------------------------------------- the QP layer
def test_a_feasible_law_torque_is_returned_as_it_is():
    """Where τ_law meets every limit the step is τ_law to the bit: the robust law, computed torque, OSC, joint PD."""
    sc = case()
    ctrl = sc.controller
    loose = JointLimits.from_model(ctrl.model, control_period=ctrl.control_period)  # the URDF's: far from binding
    d = sc.settings["design"]
    q0, v0 = sc.q0, np.zeros(7)
    robust = law_of(ctrl).replace(limits=loose)
    others = [
        rts.computed_torque(d.model, d.task, d.reference, K=d.K, alpha=d.alpha, posture=d.posture, limits=loose),
        rts.OperationalSpaceController(d.model, d.task, d.reference, Kp=2 * d.K, posture=d.posture, limits=loose),
        rts.scenarios.joint_pd_baseline(d.model, d.task, d.reference, q0, 1.0, 2 * d.K, limits=loose),
    ]
    for c in [robust, *others]:
        plain_tau = np.array(_plain(c)(0.0, q0, v0))
        tau = c(0.0, q0, v0)
        assert np.array_equal(tau, plain_tau), type(c).__name__
        report = c.last.constraints
        assert report.status == "feasible" and not report.solved and not report.any_active
        assert np.array_equal(c.last.tau, tau)


def _plain(c):
    """The law of a constrained controller ``c`` (its LimitedStep's)."""
    return c._limited.law


def test_the_step_meets_the_torque_box_and_says_which_joints_bind():
    ctrl = case().controller
    q0, v0 = case().q0, np.zeros(7)
    tight = JointLimits.from_model(ctrl.model, effort_scale=0.05, control_period=1e-3, q_ref=q0)
    lim = law_of(ctrl).replace(limits=tight)
    tau_law = law_of(ctrl)(0.0, q0, v0).copy()
    tau = lim(0.0, q0, v0).copy()
    assert np.all(tau <= tight.effort_upper) and np.all(tau >= tight.effort_lower)
    report = lim.last.constraints
    assert report.solved and np.array_equal(report.tau_law, tau_law) and np.array_equal(report.tau, tau)
    binding = np.abs(tau) == tight.effort_upper
    assert np.any(binding)
    np.testing.assert_array_equal((report.active & LimitBit.TORQUE) != 0, binding)
    assert all("torque" in kinds for kinds in report.describe().values())


def test_a_square_task_and_a_joint_space_law_meet_the_box_too():
    """m = n (the UR5's 6-D pose: no null space, no posture share) and joint PD (no task: W = M⁻¹)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ur5 = rts.scenarios.pose_scenario("ur5", duration=1.0, constraints="qp", effort_scale=0.05)
    d = case().settings["design"]
    tight = JointLimits.from_model(d.model, effort_scale=0.05, control_period=1e-3)
    pd = rts.scenarios.joint_pd_baseline(d.model, d.task, d.reference, case().q0, 1.0, 2 * d.K, limits=tight)
    for ctrl, q in ((ur5.controller, ur5.q0), (pd, case().q0)):
        tau = ctrl(0.0, q, np.zeros(len(q))).copy()
        limits = ctrl.limits
        assert np.all(tau <= limits.effort_upper) and np.all(tau >= limits.effort_lower)
        report = ctrl.last.constraints
        assert report.solved and report.status == "solved" and np.any(report.active & LimitBit.TORQUE)


def test_a_position_task_takes_its_rows_of_the_world_aligned_jacobian():
    """A 3-D position task on the UR5: the rows are the frame's world-aligned Jacobian's (no rotation rows, so not
    data.J's), read from the law's step (its frame Jacobian at the state) for a compiled law, after ``pin.crba``
    otherwise; the box is met."""
    from robust_ts.kernels.limit_layout import J_FRAME, LimitField

    robot = rts.RobotModel.from_example_robot_data("ur5")
    q0 = np.array(rts.scenarios.HOME["ur5"])
    reference = rts.Circle(robot.frame_pose(q0).translation, 0.05, 1.0)
    limits = JointLimits.from_model(robot, effort_scale=0.02, control_period=1e-3)
    ctrl = rts.RobustTaskSpaceController(robot, rts.PositionTask("xyz"), reference, K=100.0, alpha=10.0, rho=5.0,
                                         control_period=1e-3, limits=limits)  # fmt: skip
    assert ctrl._limited._j_mode == J_FRAME  # the rows of the step's own frame Jacobian
    tau = ctrl(0.0, q0, np.zeros(6))
    assert np.all(np.abs(tau) <= limits.effort_upper) and ctrl.last.constraints.solved
    model = robot.model
    data = model.createData()
    pin.crba(model, data, q0, pin.Convention.WORLD)
    after_crba = pin.getFrameJacobian(model, data, robot.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
    exact = pin.computeFrameJacobian(model, model.createData(), q0, robot.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
    np.testing.assert_allclose(after_crba, exact, atol=1e-14)
    np.testing.assert_allclose(ctrl._limited.blocks.field(LimitField.TASK_JACOBIAN), exact[:3], atol=1e-12)


def test_a_constrained_controller_leaves_the_compiled_loop():
    ctrl = case().controller
    log = ctrl.new_log(8)
    assert ctrl.compiled_step(log) is None
    assert _compiled_step(ctrl, ctrl.compute, log) is None
    assert law_of(ctrl).compiled_step(law_of(ctrl).new_log(8)) is not None  # the same law without limits has one
    sc = case()
    res = rts.simulate(sc.plant, ctrl, sc.q0, sc.v0, 0.05, control_period=1e-3)
    assert res.limits_active is not None and res.tau_law.shape == res.tau.shape == (51, 7)
    assert res.meta["limits"]["joints"][6] == "panda_joint7"


def _shares(ctrl, q, v):
    """Known M, the task rows' J, and τ_law's task and null-space shares at (q, v) (numpy, the definitions)."""
    model = ctrl.model.model
    data = model.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    J = pin.computeFrameJacobian(model, data, q, ctrl.model.frame_id(ctrl.frame), pin.LOCAL_WORLD_ALIGNED)
    Minv = np.linalg.inv(M)
    Lam = np.linalg.inv(J @ Minv @ J.T)
    return M, J, Minv, Lam


def test_the_posture_gives_way_first_and_the_task_acceleration_is_kept():
    """A limit the posture's share can absorb: the task force and acceleration are the law's (the direction the task
    error moves in is unchanged), where clipping the same torque turns the task acceleration."""
    plain = law_of(case().controller)
    q0, v = case().q0, np.zeros(7)
    J0 = _shares(plain, q0, v)[1]
    null = np.linalg.svd(J0)[2][-1]  # the self-motion at the start: the pose barely moves, the posture pulls back
    q = q0 + 0.1 * null / np.max(np.abs(null))
    tau_law = plain(0.0, q, v).copy()
    _M, J, Minv, Lam = _shares(plain, q, v)
    tau_T = J.T @ Lam @ J @ Minv @ tau_law
    tau_N = tau_law - tau_T
    share = np.where(np.sign(tau_N) == np.sign(tau_law), np.abs(tau_N) / np.abs(tau_law), 0.0)
    j = int(np.argmax(share))  # the joint whose torque the posture's share pushes out most
    assert share[j] > 0.02
    effort = np.full(7, 1e3)  # only joint j binds
    effort[j] = abs(tau_law[j]) - 0.5 * abs(tau_N[j])
    limits = JointLimits.from_model(plain.model, effort=effort, control_period=1e-3)
    lim = plain.replace(limits=limits)
    tau = lim(0.0, q, v).copy()
    assert lim.last.constraints.status == "posture"
    assert abs(tau[j]) == pytest.approx(effort[j], rel=1e-12)
    np.testing.assert_allclose(tau, tau_T + 0.5 * tau_N, rtol=1e-8, atol=1e-9)  # half the posture's share left
    task = lambda x: J @ Minv @ x  # noqa: E731  (the task acceleration of a torque, up to −J M⁻¹h + J̇q̇)
    scale = np.linalg.norm(task(tau_law))
    assert np.linalg.norm(task(tau - tau_law)) <= 1e-7 * scale  # round-off (M⁻¹ spans 10⁴)
    clipped = np.clip(tau_law, limits.effort_lower, limits.effort_upper)
    assert np.linalg.norm(task(clipped - tau_law)) > 1e-3 * scale


def test_past_the_posture_the_task_force_keeps_its_direction():
    """Where removing the posture is not enough, the direction weight κ keeps the task force's direction better."""
    plain = law_of(case().controller)
    q, v = case().q0, np.zeros(7)
    tau_law = plain(0.0, q, v).copy()
    _M, J, Minv, Lam = _shares(plain, q, v)
    limits = JointLimits.from_model(plain.model, effort=np.maximum(np.abs(tau_law) * 0.6, 1e-3), control_period=1e-3)
    force = lambda x: Lam @ J @ Minv @ x  # noqa: E731
    angles = []
    for kappa in (1.0, 10.0):
        step = LimitedStep(plain, limits, plain.engine.compute, direction_weight=kappa)
        tau = step.compute(0.0, q, v).copy()
        assert step.report.status == "solved"
        assert np.all(np.abs(tau) <= limits.effort_upper * (1 + 1e-12))
        f, f_law = force(tau), force(tau_law)
        angles.append(np.arccos(np.clip(f @ f_law / np.linalg.norm(f) / np.linalg.norm(f_law), -1, 1)))
    assert angles[1] < angles[0]


def test_the_rate_box_holds_between_steps_and_a_new_run_starts_afresh():
    plain = law_of(case().controller)
    limits = JointLimits.from_model(plain.model, rate=1000.0, control_period=1e-3)
    lim = plain.replace(limits=limits)
    q, v = case().q0, np.zeros(7)
    first = lim(0.0, q, v).copy()
    jumped = lim(1e-3, q + 0.05, v + 0.5).copy()  # the law jumps; the step may not
    assert np.all(np.abs(jumped - first) <= 1000.0 * 1e-3 * (1 + 1e-12))
    assert lim.last.constraints.solved and np.any(lim.last.constraints.active & LimitBit.RATE)
    again = lim(0.0, q, v)  # back in time: a new run, no rate box
    assert np.array_equal(again, plain(0.0, q, v))


def test_a_joint_near_its_stop_brakes_in_time():
    """A law that drives q₇ towards its stop (0.05 rad away at 0.85 rad/s, ā = 10 rad/s²): the step brakes it to the
    viability bound, so that from the next sample the joint can still stop inside its limit."""
    plain = law_of(case().controller)
    model = plain.model.model
    data = model.createData()
    hi = model.upperPositionLimit[6]
    limits = JointLimits.from_model(plain.model, stop_acceleration={6: 10.0}, control_period=1e-3)
    q, v = case().q0.copy(), np.zeros(7)
    q[6], v[6] = hi - 0.05, 0.85
    push = np.zeros(7)
    push[6] = 200.0  # rad/s² on joint 7, through the known dynamics

    def law(t, q, v):
        return pin.rnea(model, data, q, v, push)

    step = LimitedStep(plain, limits, law)
    tau = step.compute(0.0, q, v).copy()
    report = step.report
    assert report.solved and report.active[6] & LimitBit.VIABILITY
    _a_lo, a_hi = limits.acceleration_bounds(q, v)
    ddq = pin.aba(model, data, q, v, tau)
    assert 0.0 < a_hi[6] < 200.0 and ddq[6] == pytest.approx(a_hi[6], rel=1e-4)
    q1, v1 = q[6] + 1e-3 * v[6] + 0.5e-6 * ddq[6], v[6] + 1e-3 * ddq[6]
    assert v1 <= np.sqrt(2 * 10.0 * (hi - limits.position_margin - q1)) * (1 + 1e-6)  # on the braking curve


# --------------------------------------------------------------------------------------------- the analysis
def _synthetic(n=20, bad=(), active=()) -> Result:
    """A result with a Lyapunov analysis: Eq. 47 fails at ``bad``, constraints are active at ``active``."""
    t = np.arange(n) * 1e-3
    z = np.zeros((n, 7))
    dV, bound = np.zeros(n), np.full(n, 1.0)
    dV[list(bad)] = 2.0
    acts = np.zeros((n, 7), dtype=np.int64)
    acts[list(active), 1] = int(LimitBit.TORQUE)
    limits = JointLimits.from_model(case().controller.model)
    return Result(t=t, q=z, v=z, tau=z, x=np.zeros((n, 6)), x_des=np.zeros((n, 6)), e=np.zeros((n, 6)),
                  de=np.zeros((n, 6)), V=np.zeros(n), dV=dV, dV_bound=bound, phi=np.ones(n), rho=np.ones(n),
                  delta_A=np.zeros(n), limits_active=acts, tau_law=z.copy(),
                  meta={"status": "ok", "limits": limits.as_dict()})  # fmt: skip


def test_a_certificate_that_fails_only_where_a_limit_binds_says_so():
    res = _synthetic(bad=(5, 6), active=(4, 5, 6, 7))
    findings = assess(res)
    codes = [f.code for f in findings if f.failed]
    assert codes == ["limits_bind"]
    assert "because of the limits" in findings[0].message and "panda_joint2" in findings[0].message
    report = constraint_report(res)
    assert report["lyapunov_held_unconstrained"] is True and report["lyapunov_failures_constrained"] == 2
    assert report["active_fraction"] == pytest.approx(4 / 20) and report["lyapunov_failure_kinds"] == ["torque"]
    assert report["lyapunov_failure_spans"] == [[5e-3, 6e-3]]
    s = summary(res)
    assert s["status"] == "failed" and "because of the limits" in s["reason"]
    assert s["certificate_held_unconstrained"] is True and s["constraint_active_fraction"] == pytest.approx(0.2)


def test_a_failure_with_no_limit_active_is_the_law_s_own():
    res = _synthetic(bad=(5, 12), active=(4, 5, 6))
    codes = [f.code for f in assess(res) if f.failed]
    assert "bound_violated" in codes and "limits_bind" in codes
    assert constraint_report(res)["lyapunov_held_unconstrained"] is False


# --------------------------------------------------------------------------------------------- the case
def _run(sc: rts.scenarios.Scenario, ctrl, **kwargs) -> Result:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return rts.simulate(sc.plant, ctrl, sc.q0, sc.v0, sc.duration, control_period=sc.control_period, **kwargs)


def test_the_design_predicts_where_the_effort_exceeds_the_limits():
    design = case().settings["design"]
    assert design.limits is case().settings["limits"]
    assert 0.0 < design.limit_share < 1.0 and design.limit_shares["effort"] > 0.0
    assert "exceeds them on" in design.report() and not design.certified


@pytest.mark.slow
def test_the_limits_case_qp_against_clipping():
    """The Panda's figure-eight at 40 % torque with the wrist near its stop: the QP breaks no limit it was given and
    tracks better than clipping, which breaks the joint limits; the certificate holds wherever no limit binds."""
    sc = case()
    limits = sc.settings["limits"]
    qp = _run(sc, sc.controller)
    clip = _run(sc, law_of(sc.controller), saturate=True)
    s_qp, s_clip = limits_summary(qp, limits), limits_summary(clip, limits)
    for key in ("torque_limit_violations", "torque_rate_violations", "joint_position_limit_violations",
                "joint_velocity_limit_violations"):  # fmt: skip
        assert s_qp[key] == 0, (key, s_qp)
    assert s_clip["joint_position_limit_violations"] > 0
    assert s_qp["rms_position_error_mm"] <= s_clip["rms_position_error_mm"]
    assert s_qp["rms_orientation_error_mrad"] <= s_clip["rms_orientation_error_mrad"]
    assert s_qp["certificate_held_unconstrained"] is True
    assert 0.0 < s_qp["constraint_active_fraction"] < 1.0
    full = summary(qp, limits=limits)
    assert all(f["code"] != "bound_violated" for f in full["reasons"])  # a failure is the limits', if any
    kinds = constraint_report(qp)["active_fraction_by_kind"]
    assert kinds["torque"] > 0 and kinds["viability"] + kinds["position"] > 0  # the wrist was held off its stop
    assert limits.closest_approach(qp.q)[1] >= 0 > limits.closest_approach(clip.q)[1]
    CASE["qp_summary"] = s_qp


@pytest.mark.slow
def test_the_limits_case_on_mujoco_with_the_engine_limits():
    pytest.importorskip("mujoco")
    sc = case()
    limits = sc.settings["limits"]
    on = sc.on_mujoco(limits=True)
    assert on.plant.options.limited and on.plant.options.torque_limits
    qp = _run(on, sc.controller)
    clip = _run(on, law_of(sc.controller), saturate=True)
    s_qp, s_clip = limits_summary(qp, limits), limits_summary(clip, limits)
    for key in ("torque_limit_violations", "torque_rate_violations", "joint_position_limit_violations",
                "joint_velocity_limit_violations"):  # fmt: skip
        assert s_qp[key] == 0, (key, s_qp)
    assert s_clip["joint_position_limit_violations"] > 0
    assert s_qp["rms_position_error_mm"] <= s_clip["rms_position_error_mm"]
    assert s_qp["certificate_held_unconstrained"] is True


@pytest.mark.slow
def test_robust_ts_run_with_constraints_writes_the_numbers(tmp_path):
    from robust_ts.cli import main

    out = tmp_path / "qp"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        code = main(["run", "--robot", "panda", "--effort-scale", "0.4", "--constraints", "qp", "--duration", "1.3",
                     "--out", str(out)])  # fmt: skip
    assert code in (0, 1)  # 1: the certificate failed because of the limits (the reason says so)
    report = json.loads((out / "summary.json").read_text())
    robust = report["robust"]
    for key in ("rms_position_error_mm", "rms_orientation_error_mrad", "torque_limit_violations",
                "torque_rate_violations", "joint_position_limit_violations", "joint_velocity_limit_violations",
                "constraint_active_fraction", "certificate_held_unconstrained"):  # fmt: skip
        assert key in robust, key
    assert robust["torque_limit_violations"] == 0 and robust["certificate_held_unconstrained"] is True
    assert report["constraints"] == "qp" and report["limits"]["effort_scale"] == 0.4
    assert report["limits"]["rate"][0] == 1000.0


def test_the_cli_refuses_constraints_without_a_pose_case(tmp_path, capsys):
    from robust_ts.cli import main

    assert main(["run", "--robot", "ur5", "--task", "circle", "--constraints", "qp", "--out", str(tmp_path)]) == 2
    assert "--constraints" in capsys.readouterr().err
