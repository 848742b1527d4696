"""The compiled hot path returns what the readable reference computes."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robust_ts as rts


def _panda_controller(**kw):
    panda = rts.RobotModel.from_example_robot_data("panda")
    q = pin.neutral(panda.model)
    q[3], q[5] = -1.5, 1.5
    ref = rts.Circle(panda.frame_pose(q).translation, 0.05, 1.0, u=(0, 1, 0), w=(0, 0, 1))
    ctrl = rts.RobustTaskSpaceController(
        panda, rts.PositionTask("xyz"), ref, K=100.0, alpha=20.0, rho=rts.PolynomialBound(10.0, 1.0, 1.0),
        posture=rts.Posture(q + 0.1), **kw,
    )  # fmt: skip
    return ctrl, q


def _assert_same(ctrl, states):
    fast = ctrl.compiled()
    for t, q, v in states:
        tau_ref = ctrl(t, q, v).copy()
        tau_fast = fast(t, q, v).copy()
        np.testing.assert_allclose(tau_fast, tau_ref, rtol=1e-10, atol=1e-9)
        a, b = ctrl.last, fast.last
        for name in ("e", "de", "r", "u_r", "f"):
            np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=1e-10, atol=1e-11, err_msg=name)
        for name in ("rho", "phi", "A_upper", "A_lower", "V", "gain", "damping"):
            assert getattr(b, name) == pytest.approx(getattr(a, name), rel=1e-9, abs=1e-12), name
        # σ = √(λmin/λmax): at an exact singularity λmin is round-off (~1e-17 λmax), so σ agrees to ~1e-8
        assert b.sigma == pytest.approx(a.sigma, rel=1e-9, abs=1e-7)


@pytest.mark.parametrize("variant", ["paper", "rho0", "no_model", "fixed_bounds", "floored"])
def test_two_link_compiled_equals_reference(variant, rng):
    kw = {
        "paper": {},
        "rho0": {"robust": False},
        "no_model": {"known_dynamics": False},
        "fixed_bounds": {},
        "floored": {"controller_period": 1e-3},
    }[variant]
    sc = rts.scenarios.paper_two_link(**kw)
    ctrl = sc.controller
    if variant == "fixed_bounds":
        ctrl.bounds = rts.FixedBounds(upper=0.6, lower=0.04)
    states = [(float(rng.uniform(0, 10)), sc.q0 + rng.normal(0, 0.3, 2), rng.normal(0, 1, 2)) for _ in range(20)]
    states.append((0.5, np.array([0.3, 0.0]), np.zeros(2)))  # singular: damped
    _assert_same(ctrl, states)


def test_panda_null_space_compiled_equals_reference(rng):
    ctrl, q = _panda_controller()
    states = [(float(rng.uniform(0, 5)), q + rng.normal(0, 0.2, 9), rng.normal(0, 0.5, 9)) for _ in range(10)]
    _assert_same(ctrl, states)


@pytest.mark.filterwarnings("ignore::robust_ts.control.ChatteringWarning")
def test_compiled_simulation_matches_reference():
    sc = rts.scenarios.paper_two_link(duration=1.0)
    ref = sc.run(control_period=1e-3, compiled=False)
    fast = sc.run(control_period=1e-3)  # Scenario.run takes the compiled path when it can
    assert ref.meta["controller"] == "RobustTaskSpaceController" and fast.meta["controller"] == "CompiledController"
    np.testing.assert_allclose(fast.e, ref.e, atol=1e-12)
    np.testing.assert_allclose(fast.delta_A, ref.delta_A, rtol=1e-9)


@pytest.mark.parametrize("name", ["two_link", "panda"])
def test_batched_analysis_of_a_logged_run_equals_the_per_sample_one(name):
    """A compiled run's analysis (batched, from its log) equals the per-sample analysis of the reference run."""
    sc = rts.scenarios.paper_two_link(duration=0.3, controller_period=1e-3) if name == "two_link" else (
        rts.scenarios.pose_scenario(name, duration=0.3))  # fmt: skip
    fast = sc.run(control_period=1e-3)
    assert fast.meta["controller"] == "CompiledController"
    per_sample = sc.run(control_period=1e-3, compiled=False)  # the reference controller, analysed per sample
    for field in ("e", "de", "x", "V", "dV", "delta_A", "eig_min", "eig_max"):
        np.testing.assert_allclose(getattr(fast, field), getattr(per_sample, field), rtol=1e-8, atol=1e-10,
                                   err_msg=field)  # fmt: skip
    assert np.all(fast.dV <= fast.dV_bound + 1e-6 * np.abs(fast.dV_bound))  # the proof's inequality, sampled
    assert np.all(np.isfinite(fast.rho)) and np.all(fast.A_lower > 0)


def test_compiled_path_rejects_what_it_cannot_do(two_link):
    sc = rts.scenarios.paper_two_link(rho="derived")
    with pytest.raises(rts.InvalidArgument, match="PolynomialBound"):
        sc.controller.compiled()


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_pose_scenarios_compiled_equal_reference(name, rng):
    """6-D pose task, task metric, payload bounds, inertia-weighted posture and the sampled-data guard."""
    sc = rts.scenarios.pose_scenario(name, duration=1.0)
    ctrl = sc.controller
    nq, nv = ctrl.model.nq, ctrl.model.nv
    states = [(float(rng.uniform(0, 1)), sc.q0 + rng.normal(0, 0.05, nq), rng.normal(0, 0.3, nv)) for _ in range(8)]
    _assert_same(ctrl, states)


def test_compiled_log3_near_pi_and_zero():
    from robust_ts.kernels.so3 import hlog3_apply, jlog3_apply, jlog3_coefficient, log3_into

    def _log3(R):
        out = np.empty(3)
        log3_into(R, out)
        return out

    def _jlog3(theta):  # J_log column by column
        out = np.empty((3, 3))
        for k in range(3):
            jlog3_apply(theta, jlog3_coefficient(theta @ theta), np.eye(3)[k], out[:, k])
        return out

    def _hlog3(theta, dtheta):
        out = np.empty((3, 3))
        for k in range(3):
            hlog3_apply(theta, dtheta, np.eye(3)[k].copy(), out[:, k])
        return out

    rng = np.random.default_rng(5)
    for angle in (1e-9, 1e-5, 1e-3, 0.7, 2.5, np.pi - 1e-3, np.pi - 1e-5, np.pi - 1e-8):
        axis = rng.normal(size=3)
        R = pin.exp3(angle * axis / np.linalg.norm(axis))
        theta = _log3(R)
        np.testing.assert_allclose(pin.exp3(theta), R, atol=1e-10)
        np.testing.assert_allclose(theta, pin.log3(R), atol=1e-6 if np.pi - angle < 1e-4 else 1e-12)
        if angle < 3.0:
            np.testing.assert_allclose(_jlog3(theta), pin.Jlog3(R), atol=1e-9)
        if 1e-3 < angle < 3.0:
            w = rng.normal(size=3)
            np.testing.assert_allclose(_hlog3(theta, _jlog3(theta) @ w), pin.Hlog3(R, w), atol=1e-9)


def test_metric_and_weighted_posture_compiled_equal_reference(rng):
    """A position task with a task metric and an inertia-weighted posture (UR5 ``any_arm``)."""
    sc = rts.scenarios.any_arm("ur5", duration=1.0)
    ctrl = sc.controller
    assert ctrl.task_metric is not None and ctrl.compiled()._fused
    nq, nv = ctrl.model.nq, ctrl.model.nv
    states = [(float(rng.uniform(0, 1)), sc.q0 + rng.normal(0, 0.05, nq), rng.normal(0, 0.3, nv)) for _ in range(6)]
    _assert_same(ctrl, states)


class _DoubledPosition(rts.tasks.Task):
    """A user-defined task (twice the position error): not one the fused kernel knows."""

    def __init__(self):
        self.inner = rts.PositionTask("xyz")
        self.rows = self.inner.rows

    @property
    def m(self):
        return 3

    def coordinates(self, terms):
        return 2.0 * self.inner.coordinates(terms)

    def state(self, terms, v, reference):
        s = self.inner.state(terms, v, tuple(np.asarray(x) / 2.0 for x in reference))
        return rts.tasks.TaskState(x=2 * s.x, e=2 * s.e, de=2 * s.de, J=2 * s.J, drift=2 * s.drift)


def test_generic_branch_equals_reference(rng):
    """A user-defined task takes the generic branch (task state in Python, law compiled)."""
    ctrl, q = _panda_controller()
    ctrl = rts.RobustTaskSpaceController(ctrl.model, _DoubledPosition(), ctrl.reference, K=100.0, alpha=20.0,
                                         rho=rts.PolynomialBound(10.0, 1.0, 1.0), posture=ctrl.posture)  # fmt: skip
    assert not ctrl.compiled()._fused
    states = [(float(rng.uniform(0, 5)), q + rng.normal(0, 0.2, 9), rng.normal(0, 0.5, 9)) for _ in range(6)]
    _assert_same(ctrl, states)


def test_references_and_phi_without_compiled_form_equal_reference(rng):
    """A minimum-jerk position reference, pose waypoints and a custom φ(t) are evaluated in Python."""
    ctrl, q = _panda_controller()
    p0 = ctrl.model.frame_pose(q).translation
    ctrl = rts.RobustTaskSpaceController(ctrl.model, ctrl.task, rts.MinimumJerk(p0, p0 + 0.05, 2.0), K=100.0,
                                         alpha=20.0, rho=rts.PolynomialBound(10.0, 1.0, 1.0), posture=ctrl.posture,
                                         phi=lambda t: 1.0 / (1.0 + t))  # fmt: skip
    assert ctrl.compiled()._ref_in_python and ctrl.compiled()._phi_in_python
    states = [(float(rng.uniform(0, 3)), q + rng.normal(0, 0.2, 9), rng.normal(0, 0.5, 9)) for _ in range(6)]
    _assert_same(ctrl, states)
    sc = rts.scenarios.pose_scenario("ur5", duration=1.0)
    X0 = sc.controller.model.frame_pose(sc.q0)
    X1 = pin.SE3(pin.exp3(np.array([0.0, 0.0, 0.4])) @ X0.rotation, X0.translation + 0.05)
    c = sc.controller
    waypoints = rts.PoseWaypoints([X0, X1], 1.0)
    pose = rts.RobustTaskSpaceController(c.model, c.task, waypoints, K=c.K, alpha=c.alpha, rho=c.rho,
                                         bounds=c.bounds, task_metric=c.task_metric)  # fmt: skip
    assert pose.compiled()._ref_in_python
    nv = c.model.nv
    _assert_same(pose, [(float(rng.uniform(0, 1)), sc.q0 + rng.normal(0, 0.05, nv), rng.normal(0, 0.3, nv))
                        for _ in range(6)])  # fmt: skip


@pytest.mark.parametrize("name", ["panda", "ur5", "two_link"])
def test_frame_terms_equal_pinocchio(name, rng):
    """Placement, LOCAL_WORLD_ALIGNED Jacobian and classical J̇q̇ from the parent joint's crba/nle buffers."""
    from robust_ts.kernels.frames import frame_terms

    robot = rts.scenarios.paper_two_link().controller.model if name == "two_link" else (
        rts.RobotModel.from_example_robot_data(name))  # fmt: skip
    model, data = robot.model, robot.model.createData()
    fid = robot.ee_frame_id
    frame = model.frames[fid]
    joint = frame.parentJoint
    mask = np.zeros(model.nv, dtype=np.int64)
    for j in model.supports[joint]:
        mask[model.idx_vs[j] : model.idx_vs[j] + model.nvs[j]] = 1
    lwa = pin.LOCAL_WORLD_ALIGNED
    for _ in range(5):
        q, v = pin.randomConfiguration(model), rng.normal(0, 1, model.nv)
        pin.crba(model, data, q, pin.Convention.WORLD)
        pin.nonLinearEffects(model, data, q, v)
        R, p, J6, a6 = np.empty((3, 3)), np.empty(3), np.empty((6, model.nv)), np.empty(6)
        frame_terms(data.oMi[joint].rotation, data.oMi[joint].translation, data.v[joint].vector,
                    data.a_gf[joint].vector, data.J, mask, frame.placement.rotation, frame.placement.translation,
                    model.gravity.linear, R, p, J6, a6)  # fmt: skip
        ref = model.createData()
        pin.forwardKinematics(model, ref, q, v, np.zeros(model.nv))
        pin.computeJointJacobians(model, ref, q)
        pin.updateFramePlacements(model, ref)
        np.testing.assert_allclose(R, ref.oMf[fid].rotation, atol=1e-12)
        np.testing.assert_allclose(p, ref.oMf[fid].translation, atol=1e-12)
        np.testing.assert_allclose(J6, pin.getFrameJacobian(model, ref, fid, lwa), atol=1e-12)
        np.testing.assert_allclose(a6, pin.getFrameClassicalAcceleration(model, ref, fid, lwa).vector, atol=1e-10)


def test_extreme_eigvals_equal_lapack(rng):
    """Householder + Laguerre extreme eigenvalues against LAPACK, with repeated, clustered and zero ones."""
    from robust_ts.kernels.linalg import extreme_eigvals

    cases = []
    for m in range(1, 7):
        A = rng.normal(size=(m, m))
        cases += [A + A.T, A @ A.T, np.diag(rng.normal(size=m)), np.eye(m), np.zeros((m, m))]
        U = np.linalg.qr(rng.normal(size=(m, m)))[0]
        cases.append(U @ np.diag(np.repeat([1e-9, 3.0], m)[:m]) @ U.T)  # repeated, near-singular
        cases.append(U @ np.diag(1.0 + 1e-7 * rng.normal(size=m)) @ U.T)  # a tight cluster
        cases.append(U @ np.diag(np.geomspace(1e-6, 1e3, m)) @ U.T)  # badly conditioned
        cases.append(U @ np.diag(np.r_[1.0, 1.0, 1.0, 2.0, 3.0, 3.0][:m]) @ U.T)  # exact multiple extremes
    for A in cases:
        m = A.shape[0]
        lam = np.linalg.eigvalsh(A)
        tol = 1e-12 * max(1.0, np.abs(A).max())
        for psd in (False, True) if lam[0] >= -tol else (False,):
            lo, hi = extreme_eigvals(A, np.empty((m, m)), np.empty(m), np.empty(m), psd)
            assert abs(lo - lam[0]) <= tol and abs(hi - lam[-1]) <= tol, (A, psd, lo, hi, lam)


def test_payload_bound_with_armature_equals_reference(rng):
    """With rotor armature the payload bound forms M_up = hi(M_k − A) + A + m J_cᵀJ_c (not Woodbury)."""
    sc = rts.scenarios.pose_scenario("ur5", duration=1.0)
    ctrl = sc.controller
    ctrl.model.model.armature = np.full(ctrl.model.nv, 0.05)
    b = ctrl.bounds
    ctrl.bounds = rts.PayloadBounds(ctrl.model, b.lo, b.hi, b.payload)
    assert ctrl.compiled()._ic[5] == 2
    nv = ctrl.model.nv
    states = [(float(rng.uniform(0, 1)), sc.q0 + rng.normal(0, 0.05, nv), rng.normal(0, 0.3, nv)) for _ in range(6)]
    _assert_same(ctrl, states)


def test_compiled_copy_gets_its_own_buffers(rng):
    """The kernel reads Pinocchio's buffers by address: a copy or an unpickled controller must use its own."""
    import copy
    import pickle

    sc = rts.scenarios.pose_scenario("ur5", duration=1.0)
    fast = sc.controller.compiled()
    q, v = sc.q0 + rng.normal(0, 0.05, 6), rng.normal(0, 0.3, 6)
    tau = fast(0.2, q, v).copy()
    addresses = [b.ctypes.data for b in fast._buffers]
    for other in (copy.deepcopy(fast), pickle.loads(pickle.dumps(fast))):
        assert not set(addresses) & {b.ctypes.data for b in other._buffers}
        np.testing.assert_array_equal(other(0.2, q, v), tau)
    fast(0.4, q + 0.1, v)  # Pinocchio updates its buffers in place: the addresses hold
    assert [b.ctypes.data for b in fast._buffers] == addresses
    assert [b.ctypes.data for b in (fast._data.M, fast._data.nle, fast._data.J)] == addresses[:3]


@pytest.mark.parametrize("name", ["panda", "two_link"])
def test_logged_task_coordinates_equal_recomputed(name):
    """A compiled run's result takes x, x_d, e, ė from the controller's log: the same as recomputing them."""
    sc = rts.scenarios.paper_two_link(duration=0.3) if name == "two_link" else rts.scenarios.pose_scenario(
        name, duration=0.3)  # fmt: skip
    ctrl = sc.controller
    fast = ctrl.compiled()
    logged = rts.simulate(sc.plant, fast, sc.q0, np.zeros(ctrl.model.nv), 0.3, control_period=1e-3, analyse=False)
    recomputed = rts.simulate(sc.plant, ctrl, sc.q0, np.zeros(ctrl.model.nv), 0.3, control_period=1e-3,
                              analyse=False)  # fmt: skip
    for field in ("x", "x_des", "e", "de", "sigma"):
        np.testing.assert_allclose(getattr(logged, field), getattr(recomputed, field), rtol=1e-9, atol=1e-11)
    slow = rts.simulate(
        sc.plant, fast, sc.q0, np.zeros(ctrl.model.nv), 0.3, control_period=2e-3, sample_period=1e-3, analyse=False
    )  # samples between control instants: recomputed
    assert np.all(np.isfinite(slow.e))


def test_logged_task_coordinates_not_used_when_kinematics_differ():
    """With a length error the controller's x is not the plant's: the result recomputes it on the plant."""
    base = rts.scenarios.paper_two_link(duration=0.2)
    split = rts.SplitModel(base.split.nominal, known=rts.Perturbation(mass_scale=0.75),
                           true=rts.Perturbation(length_scale=1.05))  # fmt: skip
    assert not split.true.robot.same_kinematics(split.known)
    assert base.split.true.robot.same_kinematics(base.split.known)
    c = base.controller
    ctrl = rts.RobustTaskSpaceController(split.known, c.task, c.reference, K=c.K, alpha=c.alpha, rho=c.rho,
                                         bounds=c.bounds)  # fmt: skip
    kw = dict(control_period=1e-3, analyse=False)
    fast = rts.simulate(split.true, ctrl.compiled(), base.q0, np.zeros(2), 0.2, **kw)
    slow = rts.simulate(split.true, ctrl, base.q0, np.zeros(2), 0.2, **kw)
    np.testing.assert_allclose(fast.x, slow.x, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(fast.e, slow.e, rtol=1e-9, atol=1e-11)
    known_x = np.array([ctrl.model.frame_pose(q).translation[[0, 2]] for q in fast.q])
    assert np.abs(known_x - fast.x).max() > 1e-3  # the kinematics differ, visibly


def test_log_rows_are_the_steps_diagnostics(rng):
    """A DiagnosticsLog row gives the same ControllerDiagnostics as `last` did right after that step."""
    sc = rts.scenarios.pose_scenario("ur5", duration=1.0)
    fast = sc.controller.compiled()
    log = fast.new_log(3)
    lasts = []
    for t in (0.1, 0.2, 0.3):
        fast(t, sc.q0 + rng.normal(0, 0.05, 6), rng.normal(0, 0.3, 6))
        log.append(t)
        lasts.append(fast.last)
    assert len(log) == 3 and len(log[1:]) == 2
    for i, d in enumerate(lasts):
        row = log[i]
        assert row.t == d.t and row.rho == d.rho and row.sigma == d.sigma
        for name in ("e", "de", "r", "u_r", "f", "tau"):
            np.testing.assert_array_equal(getattr(row, name), getattr(d, name))
    np.testing.assert_array_equal(log.column("rho"), [d.rho for d in lasts])
    with pytest.raises(IndexError):
        log[3]
