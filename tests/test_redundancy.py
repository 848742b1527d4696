"""The general m ≤ n law: equals the paper's for m = n, its null-space term is invisible in the task."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robust_ts as rts
from robust_ts.control.task_metric import operational_space

Q_UR5 = np.array([0.3, -1.1, 1.5, -0.6, 1.1, 0.4])
V_UR5 = np.array([0.4, -0.3, 0.5, 0.2, -0.6, 0.3])


def test_general_lambda_mu_equal_the_papers_for_square_jacobian(ur5):
    t = ur5.terms(Q_UR5, V_UR5)
    Lam, mu = operational_space(t.M, t.h, t.J, t.dJv)
    Jinv = np.linalg.inv(t.J)
    A_k = Jinv.T @ t.M @ Jinv  # paper Eq. 14
    N_k = Jinv.T @ t.h - A_k @ t.dJv  # paper Eq. 15
    np.testing.assert_allclose(Lam, A_k, rtol=1e-9, atol=1e-9 * np.abs(A_k).max())
    np.testing.assert_allclose(mu, N_k, rtol=1e-9, atol=1e-9 * np.abs(N_k).max())


def _paper_torque(ctrl, t, q, v):
    """τ = Jᵀ(A_k(ẍ_d − J̇q̇ + αė + Ke + αr) + J⁻ᵀ h_k), the paper's Eq. 18 with A_k = J⁻ᵀ M_k J⁻¹."""
    terms = ctrl.model.terms(q, v)
    ts = ctrl.task.state(terms, v, ctrl.reference(t))
    Jinv = np.linalg.inv(ts.J)
    A_k = Jinv.T @ terms.M @ Jinv
    r = ctrl.alpha * ts.e + ts.de
    f = A_k @ (ts.drift + ctrl.alpha * ts.de + ctrl.K * ts.e + ctrl.alpha * r) + Jinv.T @ terms.h
    return ts.J.T @ f


def test_controller_equals_paper_law_on_two_link(two_link):
    ref = rts.Circle((1.2, 0.4), 0.3, 1.0)
    ctrl = rts.RobustTaskSpaceController(two_link, rts.PositionTask("xz"), ref, K=5.0, alpha=2.0, rho=0.0)
    q, v = np.array([0.9, -1.3]), np.array([0.3, -0.2])
    np.testing.assert_allclose(ctrl(0.7, q, v), _paper_torque(ctrl, 0.7, q, v), rtol=1e-9)


def test_controller_equals_paper_law_on_ur5_pose(ur5):
    center = pin.SE3(pin.rpy.rpyToMatrix(0.2, 0.1, -0.3), np.array([0.4, 0.2, 0.4]))
    ref = rts.PoseFigureEight(center, 0.1, 1.5, rotation_amplitude=0.4)
    task = rts.PoseTask("full", rotation_scale=0.3)
    ctrl = rts.RobustTaskSpaceController(ur5, task, ref, K=100.0, alpha=20.0, rho=0.0)
    tau = ctrl(0.3, Q_UR5, V_UR5)
    assert ctrl.last.damping == 0.0
    np.testing.assert_allclose(tau, _paper_torque(ctrl, 0.3, Q_UR5, V_UR5), rtol=1e-8, atol=1e-8)


def _panda_pose_controller(panda, posture):
    q = np.array([0.1, -0.3, 0.2, -2.0, 0.1, 1.8, 0.6, 0.02, 0.02])
    x0 = panda.frame_pose(q)
    ref = rts.PoseFigureEight(x0, 0.1, 1.0, rotation_amplitude=0.5)
    return q, rts.RobustTaskSpaceController(panda, rts.PoseTask("full", rotation_scale=0.2), ref, K=50.0,
                                            alpha=10.0, rho=0.0, posture=posture)  # fmt: skip


def test_null_space_torque_produces_no_task_acceleration(panda):
    """J M⁻¹ (I − Jᵀ J̄ᵀ) τ₀ = 0 with the exact model: the posture term only moves the null space."""
    q_rest = np.array([0.5, 0.4, -0.3, -1.5, 0.4, 1.2, -0.2, 0.03, 0.01])
    q, with_posture = _panda_pose_controller(panda, rts.Posture(q_rest, stiffness=40.0, damping=5.0))
    _, without = _panda_pose_controller(panda, rts.Posture(q_rest, stiffness=0.0, damping=0.0))
    v = np.linspace(-0.4, 0.4, panda.nv)
    dtau = with_posture(0.4, q, v) - without(0.4, q, v)  # (I − Jᵀ J̄ᵀ) τ₀
    assert with_posture.last.damping == 0.0
    terms = panda.terms(q, v)
    J = with_posture.task.state(terms, v, with_posture.reference(0.4)).J
    joint_acc = np.linalg.solve(terms.M, dtau)
    assert np.linalg.norm(joint_acc) > 1.0  # the posture torque does move the arm ...
    np.testing.assert_allclose(J @ joint_acc, 0.0, atol=1e-9 * np.linalg.norm(joint_acc))  # ... not the task


def test_null_space_term_leaves_task_dynamics_unchanged(panda):
    """With the exact model the task-space acceleration is the same with or without a posture torque."""
    q_rest = np.array([0.5, 0.4, -0.3, -1.5, 0.4, 1.2, -0.2, 0.03, 0.01])
    q, a = _panda_pose_controller(panda, rts.Posture(q_rest, stiffness=40.0, damping=5.0))
    _, b = _panda_pose_controller(panda, None)
    v = np.linspace(0.3, -0.3, panda.nv)
    terms = panda.terms(q, v)
    J = a.task.state(terms, v, a.reference(0.2)).J
    acc_a = J @ panda.forward_dynamics(q, v, a(0.2, q, v))
    acc_b = J @ panda.forward_dynamics(q, v, b(0.2, q, v))
    np.testing.assert_allclose(acc_a, acc_b, rtol=1e-7, atol=1e-7)


@pytest.mark.parametrize("task", [rts.PositionTask("xyz"), rts.PoseTask("full", rotation_scale=0.2)])
def test_payload_bounds_hold_on_random_plants(panda, task):
    """Ā ≥ λmax(J M⁻¹ Jᵀ) and A̲ ≤ λmin(J M⁻¹ Jᵀ) for link masses in [lo, hi] plus a payload up to m_max."""
    rng = np.random.default_rng(7)
    lo, hi, payload = 0.8, 1.2, rts.Payload(1.5, (0.0, 0.0, 0.05))
    bounds = rts.PayloadBounds(panda, lo, hi, payload)
    fid = panda.ee_frame_id
    plain_fails = 0
    for _ in range(12):
        plant = rts.Perturbation(
            mass_scale=rng.uniform(lo, hi, panda.model.njoints - 1),
            payload=rts.Payload(rng.uniform(0.0, payload.mass), payload.offset),
        ).apply(panda)
        for _ in range(3):
            q = pin.randomConfiguration(panda.model)
            tk, tt = panda.terms_at(q, np.zeros(panda.nv), fid), plant.terms_at(q, np.zeros(panda.nv), fid)
            ref = (tk.pose, np.zeros(6), np.zeros(6)) if isinstance(task, rts.PoseTask) else (np.zeros(3),) * 3
            J = task.state(tk, np.zeros(panda.nv), ref).J
            lam_k = np.linalg.eigvalsh(J @ np.linalg.solve(tk.M, J.T))
            lam = np.linalg.eigvalsh(J @ np.linalg.solve(tt.M, J.T))
            A_up, A_lo = bounds.at_state(q, J, lam_k[0], lam_k[-1])
            assert A_lo <= lam[0] * (1 + 1e-10)
            assert lam[-1] <= A_up * (1 + 1e-10)
            plain_fails += lam[0] < rts.MassIntervalBounds(lo, hi)(lam_k[0], lam_k[-1])[1]
    if isinstance(task, rts.PositionTask):
        assert plain_fails > 0  # the payload does break the bound that ignores it


def test_payload_bounds_need_the_state(panda):
    bounds = rts.PayloadBounds(panda, 0.8, 1.2, rts.Payload(1.0))
    with pytest.raises(rts.InvalidArgument, match="at_state"):
        bounds(1.0, 2.0)
    with pytest.raises(rts.InvalidArgument, match="lo"):
        rts.PayloadBounds(panda, 1.3, 1.2, rts.Payload(1.0))


def test_sampled_data_guard_caps_the_robust_loop_gain(ur5):
    """With control_period, φ is widened so that Ā³ρ²·dt/(A̲ εφ) ≤ max_loop_gain; without it φ is the paper's."""
    ref = rts.PoseFigureEight(ur5.frame_pose(Q_UR5), 0.05, 2.0, rotation_amplitude=0.2)
    kw = {"K": 100.0, "alpha": 20.0, "rho": 50.0, "epsilon": 1e-3, "phi": rts.ExponentialDecay(1.0, 0.2)}
    task = rts.PoseTask("full", rotation_scale=0.3)
    guarded = rts.RobustTaskSpaceController(ur5, task, ref, control_period=1e-3, max_loop_gain=0.5, **kw)
    paper = rts.RobustTaskSpaceController(ur5, task, ref, **kw)
    guarded(0.5, Q_UR5, V_UR5)
    paper(0.5, Q_UR5, V_UR5)
    d = guarded.last
    assert paper.last.phi == pytest.approx(np.exp(-0.1))
    assert d.phi > paper.last.phi  # widened ...
    gain = d.A_upper**3 * d.rho**2 * 1e-3 / (d.A_lower * guarded.epsilon * d.phi)
    assert gain == pytest.approx(0.5)  # ... exactly to the cap
    assert np.linalg.norm(d.u_r) < np.linalg.norm(paper.last.u_r)
