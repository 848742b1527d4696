"""The robust law: Eq. 18 and 42 exactly, the exact-model closed loop, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

import robust_ts as rts


def _exact_split(robot):
    return rts.SplitModel(robot)  # known = true, no friction, no disturbance


def test_exact_model_without_robust_term_gives_the_linear_error_dynamics(two_link):
    """ë + 2αė + (K + α²)e = 0: with the exact model Eq. 18 cancels all dynamics."""
    split = _exact_split(two_link)
    ref = rts.Circle((1.2, 0.4), 0.3, 1.0)
    K, alpha = 4.0, 0.7
    ctrl = rts.RobustTaskSpaceController(split.known, rts.PositionTask("xz"), ref, K=K, alpha=alpha, rho=0.0)
    x0 = ref(0.0)[0] + np.array([0.05, -0.03])
    q0 = two_link.inverse_kinematics((x0[0], 0, x0[1]), q_seed=(1.0, -1.4), axes=(0, 2))
    res = rts.simulate(split.true, ctrl, q0, np.zeros(2), 3.0, rtol=1e-10, atol=1e-12)
    e0, de0 = res.e[0], res.de[0]
    np.testing.assert_allclose(e0, [-0.05, 0.03], atol=1e-9)
    # Closed form of the damped oscillator, roots −α ± i√K.
    w = np.sqrt(K)
    t = res.t[:, None]
    e_exact = np.exp(-alpha * t) * (e0 * np.cos(w * t) + (de0 + alpha * e0) / w * np.sin(w * t))
    np.testing.assert_allclose(res.e, e_exact, atol=2e-7)
    # And pointwise, from the true q̈ at every sample: V̇ equals the nominal −α(K‖e‖² + ‖r‖²).
    r = alpha * res.e + res.de
    nominal = -alpha * (K * np.sum(res.e**2, axis=1) + np.sum(r**2, axis=1))
    np.testing.assert_allclose(res.dV, nominal, atol=1e-8)
    assert np.max(res.delta_A) < 1e-8  # exact model: no lumped uncertainty


def test_robust_term_is_equation_42(two_link, rng):
    ref = rts.Circle((1.2, 0.4), 0.3, 1.0)
    rho = rts.PolynomialBound(300.0, 65.0, 65.0)
    ctrl = rts.RobustTaskSpaceController(
        two_link, rts.PositionTask("xz"), ref, K=1.0, alpha=0.3, epsilon=30.0, rho=rho,
        bounds=rts.MassIntervalBounds(0.5, 1.5),
    )  # fmt: skip
    q, v, t = np.array([0.9, -1.3]), rng.normal(size=2), 1.7
    tau = ctrl(t, q, v)
    d = ctrl.last
    terms = two_link.terms(q, v)
    J = terms.J[[0, 2]]
    Phi = J @ np.linalg.inv(terms.M) @ J.T
    lam = np.linalg.eigvalsh(Phi)
    A_up, A_lo = lam[-1] / 0.5, lam[0] / 1.5
    x_d, dx_d, ddx_d = ref(t)
    x = terms.pose.translation[[0, 2]]
    e = x_d - x
    de = dx_d - J @ v
    r = 0.3 * e + de
    Z = np.concatenate((e, de))
    rho_v = 300 + 65 * (np.linalg.norm(Z) + np.linalg.norm(Z) ** 2)
    phi = np.exp(-0.2 * t)
    gamma = r * A_up * rho_v
    u_r = gamma * rho_v * A_up / (A_lo * (np.linalg.norm(gamma) + 30.0 * phi))
    # Eq. 18 written with the paper's A_k = J⁻ᵀ M J⁻¹ and N_k = J⁻ᵀ h − A_k J̇q̇ (m = n).
    Jinv = np.linalg.inv(J)
    A_k = Jinv.T @ terms.M @ Jinv
    N_k = Jinv.T @ terms.h - A_k @ terms.dJv[[0, 2]]
    f = A_k @ ddx_d + N_k + 0.3 * A_k @ de + A_k @ e + 0.3 * A_k @ r + u_r
    np.testing.assert_allclose(d.u_r, u_r, rtol=1e-10)
    np.testing.assert_allclose(d.f, f, rtol=1e-9)
    np.testing.assert_allclose(tau, J.T @ f, rtol=1e-9)
    assert d.rho == pytest.approx(rho_v) and d.phi == pytest.approx(phi)
    assert d.A_upper == pytest.approx(A_up) and d.A_lower == pytest.approx(A_lo)
    assert d.V == pytest.approx(0.5 * e @ e + 0.5 * r @ r)
    np.testing.assert_allclose(d.e, e)
    np.testing.assert_allclose(d.de, de)
    np.testing.assert_allclose(d.r, r)


def test_no_model_option_uses_identity_inertia(two_link):
    ref = rts.Circle((1.2, 0.4), 0.3, 1.0)
    ctrl = rts.RobustTaskSpaceController(two_link, rts.PositionTask("xz"), ref, K=2.0, alpha=0.5,
                                         rho=0.0, known_dynamics=False)  # fmt: skip
    q, v = np.array([0.9, -1.3]), np.array([0.1, 0.2])
    tau = ctrl(0.5, q, v)
    terms = two_link.terms(q, v)
    J = terms.J[[0, 2]]
    x_d, dx_d, ddx_d = ref(0.5)
    e = x_d - terms.pose.translation[[0, 2]]
    de = dx_d - J @ v
    f = ddx_d - terms.dJv[[0, 2]] + 0.5 * de + 2.0 * e + 0.5 * (0.5 * e + de)
    np.testing.assert_allclose(tau, J.T @ f, rtol=1e-12)


def test_damped_inverse_keeps_torque_finite_at_a_singular_pose(two_link):
    ref = rts.Circle((1.2, 0.4), 0.3, 1.0)
    ctrl = rts.RobustTaskSpaceController(two_link, rts.PositionTask("xz"), ref, rho=0.0)
    tau = ctrl(0.0, np.array([0.3, 0.0]), np.zeros(2))  # stretched: J has rank 1
    assert np.all(np.isfinite(tau))
    assert ctrl.last.sigma < 1e-6 and ctrl.last.damping == pytest.approx(2.5e-3, rel=1e-3)
    robust = rts.scenarios.paper_two_link().controller  # with the paper's ρ and Eq. 42
    tau = robust(0.0, np.array([0.3, 0.0]), np.zeros(2))
    assert np.all(np.isfinite(tau)) and robust.last.A_lower > 0
    # Away from the singularity the law is undamped.
    ctrl(0.0, np.array([0.9, -1.3]), np.zeros(2))
    assert ctrl.last.damping == 0.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"K": 0.0}, "`K` must be positive"),
        ({"alpha": -0.3}, "`alpha` must be positive"),
        ({"epsilon": 0.0}, "`epsilon` must be positive"),
        ({"rho": -1.0}, "`rho` must be non-negative"),
        ({"phi": 3.0}, "`phi` must be callable"),
    ],
)
def test_non_positive_gains_raise(two_link, kwargs, match):
    ref = rts.Circle((1.2, 0.4), 0.3)
    with pytest.raises(rts.InvalidArgument, match=match):
        rts.RobustTaskSpaceController(two_link, rts.PositionTask("xz"), ref, **kwargs)


def test_bad_task_and_state_raise(two_link):
    ref = rts.Circle((1.2, 0.4), 0.3)
    with pytest.raises(rts.InvalidArgument, match="exceeds"):
        rts.RobustTaskSpaceController(two_link, rts.PositionTask("xyz"), rts.Circle((0, 0, 0), 0.1))
    with pytest.raises(rts.InvalidArgument, match="axes"):
        rts.PositionTask("xq")
    with pytest.raises(rts.errors.UnknownFrame, match="hand"):
        rts.RobustTaskSpaceController(two_link, rts.PositionTask("xz", frame="hand"), ref)
    ctrl = rts.RobustTaskSpaceController(two_link, rts.PositionTask("xz"), ref)
    with pytest.raises(rts.InvalidArgument, match="`q`"):
        ctrl(0.0, np.zeros(3), np.zeros(2))
    with pytest.raises(rts.InvalidArgument, match="`v` must be finite"):
        ctrl(0.0, np.zeros(2), np.array([np.nan, 0.0]))
    with pytest.raises(rts.InvalidArgument, match="lo ≤ hi"):
        rts.MassIntervalBounds(1.5, 0.5)
    with pytest.raises(rts.InvalidArgument, match="lower ≤ upper"):
        rts.FixedBounds(upper=1.0, lower=2.0)


def test_exponential_decay_floor():
    phi = rts.ExponentialDecay(1.0, 0.2, floor=0.05)
    assert phi(0.0) == 1.0
    assert phi(5.0) == pytest.approx(np.exp(-1.0))
    assert phi(100.0) == 0.05
