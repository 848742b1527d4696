"""Parity of every shipped controller configuration with the textbook oracle (``tests/oracle.py``).

Random states (hypothesis) around each configuration's start; τ and the public
diagnostics ``ctrl.last`` of ``ctrl(t, q, v)`` (the compiled law, as users call it)
must equal the oracle's to ``RTOL = 1e-9``. Only public API is used (the call, ``.last``, public settings),
so the test keeps working while the internals change.

Tolerances: vectors by norm, ``‖a − b‖ ≤ RTOL ‖b‖ + ATOL`` (element-wise relative
errors are meaningless for entries that cancel to ~0); scalars
``|a − b| ≤ RTOL |b| + ATOL``. ``σ = √(λmin/λmax)`` gets an absolute 1e-7 in
:func:`test_parity_at_a_singular_pose` only: at an exact singularity λmin is
round-off (~1e-17 λmax). Random states are kept inside the joint limits and
away from rank loss (``σ > 1e-4``; a filter that practically never triggers);
a third of them lie within 1e-2 or 1e-3 of the spread around the start, so that
errors (and rotation errors) are small too.

Pose tasks: the oracle's ``J_log`` and ``d/dt J_log`` are closed forms, exact at every rotation error.
Pinocchio's ``Jlog3``/``Hlog3`` would not do as the reference: they lose digits for errors of
1e-4 … 2e-3 rad (τ off by up to ~1.5e-8 relative); the library uses neither (it matches the exact oracle
to ~1e-13).

``PARITY_EXAMPLES`` (default 25) sets the number of hypothesis examples per configuration.
"""

from __future__ import annotations

import functools
import os
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import robust_ts as rts
from oracle import jlog3, jlog3_dot, oracle, task_state
from robust_ts.scenarios import paper_uncertainty

RTOL = 1e-9
ATOL = 1e-12
NMAX = 9  # the largest nv of the configurations below
EXAMPLES = int(os.environ.get("PARITY_EXAMPLES", "25"))  # per configuration and path

VECTOR_FIELDS = ("e", "de", "r", "u_r", "f", "tau")
SCALAR_FIELDS = ("rho", "phi", "A_upper", "A_lower", "V", "gain", "sigma", "damping")
OSC_FIELDS = ("e", "de", "tau")

pytestmark = pytest.mark.filterwarnings("ignore::robust_ts.control.SingularityWarning")


@dataclass
class Case:
    """A controller and where to sample states: ``q = q0 ± q_spread``, ``|v_i| ≤ v_spread``, ``t ∈ [0, duration]``."""

    ctrl: Any
    q0: np.ndarray
    q_spread: float
    v_spread: float
    duration: float


# ------------------------------------------------------------------------------- configurations
@functools.cache
def _scenario(name: str, **kw: Any) -> rts.scenarios.Scenario:
    builders = {"paper": rts.scenarios.paper_two_link, "tuned": rts.scenarios.tuned_two_link,
                "panda": rts.scenarios.panda_pose, "ur5": rts.scenarios.ur5_pose,
                "ur10": functools.partial(rts.scenarios.any_arm, "ur10")}  # fmt: skip
    return builders[name](**kw)


def _from_scenario(name: str, q_spread: float, v_spread: float, **kw: Any) -> Case:
    sc = _scenario(name, **kw)
    return Case(sc.controller, sc.q0, q_spread, v_spread, sc.duration)


def _two_link() -> tuple[rts.RobotModel, rts.Circle, np.ndarray]:
    sc = _scenario("paper")
    return sc.controller.model, sc.controller.reference, sc.q0


def _arm(name: str) -> tuple[rts.RobotModel, np.ndarray]:
    sc = _scenario(name)
    return sc.controller.model, sc.q0


def _eigs(
    robot: rts.RobotModel,
    task: rts.tasks.Task,
    ref: Any,
    q: np.ndarray,
    S: np.ndarray | None = None,
) -> np.ndarray:
    J = task.state(robot.terms(q, np.zeros(robot.nv)), np.zeros(robot.nv), ref(0.0)).J
    J = J if S is None else S @ J
    return np.linalg.eigvalsh(J @ np.linalg.solve(robot.terms(q, np.zeros(robot.nv)).M, J.T))


def two_link_computed_torque() -> Case:
    robot, ref, q0 = _two_link()
    ctrl = rts.computed_torque(robot, rts.PositionTask("xz"), ref, K=4.0, alpha=2.0, epsilon=1.0)
    return Case(ctrl, q0, 0.3, 1.0, 10.0)


def two_link_fixed_bounds_minjerk() -> Case:
    """FixedBounds, ρ given as a number, a minimum-jerk reference."""
    robot, _, q0 = _two_link()
    ref = rts.MinimumJerk((1.5, 0.4), (1.2, 0.7), 3.0, t0=0.5)
    ctrl = rts.RobustTaskSpaceController(robot, rts.PositionTask("xz"), ref, K=25.0, alpha=5.0, epsilon=2.0,
                                         rho=50.0, bounds=rts.FixedBounds(upper=0.6, lower=0.04))  # fmt: skip
    return Case(ctrl, q0, 0.3, 1.0, 4.0)


def two_link_derived_rho_metric() -> Case:
    """DerivedRho in task-metric coordinates, with the sampled-data floor."""
    robot, ref, q0 = _two_link()
    task = rts.PositionTask("xz")
    S = rts.control.inertia_metric(robot, task, q0, ref)
    ctrl = rts.RobustTaskSpaceController(robot, task, ref, K=100.0, alpha=10.0, epsilon=0.5,
                                         rho=rts.DerivedRho(robot, paper_uncertainty(), margin=1.5),
                                         task_metric=S, control_period=1e-3)  # fmt: skip
    return Case(ctrl, q0, 0.3, 1.0, 10.0)


def two_link_callable_rho_custom_phi() -> Case:
    """ρ a plain callable ρ(Z, t), φ a plain callable, control_period set."""
    robot, ref, q0 = _two_link()
    ctrl = rts.RobustTaskSpaceController(robot, rts.PositionTask("xz"), ref, K=9.0, alpha=3.0, epsilon=5.0,
                                         rho=lambda Z, t: 20.0 + 5.0 * float(np.linalg.norm(Z)) + np.sin(t),
                                         phi=lambda t: 1.0 / (1.0 + t), control_period=2e-3,
                                         max_loop_gain=0.8)  # fmt: skip
    return Case(ctrl, q0, 0.3, 1.0, 10.0)


def two_link_damped_everywhere() -> Case:
    """σ₀ = 0.99: the damped operational-space inertia at (nearly) every state."""
    robot, ref, q0 = _two_link()
    ctrl = rts.RobustTaskSpaceController(robot, rts.PositionTask("xz"), ref, K=4.0, alpha=1.0, epsilon=3.0,
                                         rho=rts.PolynomialBound(30.0, 5.0, 5.0),
                                         bounds=rts.MassIntervalBounds(0.6, 1.4), singular_threshold=0.99,
                                         max_damping=0.05)  # fmt: skip
    return Case(ctrl, q0, 0.3, 1.0, 10.0)


def two_link_osc() -> Case:
    robot, ref, q0 = _two_link()
    return Case(rts.OperationalSpaceController(robot, rts.PositionTask("xz"), ref, Kp=100.0), q0, 0.3, 1.0, 10.0)


def panda_position_xyz() -> Case:
    """3-D position, m = 3 < n = 7, plain posture, no metric, default bounds."""
    robot, q0 = _arm("panda")
    p0 = robot.frame_pose(q0).translation
    ref = rts.Circle(p0 - (0.0, 0.05, 0.0), 0.05, 1.5, u=(0, 1, 0), w=(0, 0, 1))
    ctrl = rts.RobustTaskSpaceController(robot, rts.PositionTask("xyz"), ref, K=100.0, alpha=20.0, epsilon=1.0,
                                         rho=rts.PolynomialBound(10.0, 1.0, 1.0),
                                         posture=rts.Posture(q0 + 0.1, stiffness=30.0, damping=5.0))  # fmt: skip
    return Case(ctrl, q0, 0.15, 0.5, 5.0)


def panda_position_weighted_metric_payload() -> Case:
    """Position task with an inertia-weighted posture, a task metric, PayloadBounds and the floor."""
    robot, q0 = _arm("panda")
    p0 = robot.frame_pose(q0).translation
    ref = rts.MinimumJerk(p0, p0 + np.array([0.05, -0.03, 0.04]), 2.0, t0=0.2)
    task = rts.PositionTask("xyz")
    bounds = rts.PayloadBounds(robot, 0.8, 1.2, rts.Payload(1.0, (0.0, 0.0, 0.02)))
    ctrl = rts.RobustTaskSpaceController(robot, task, ref, K=100.0, alpha=20.0, epsilon=0.5,
                                         rho=rts.PolynomialBound(5.0, 1.0, 0.0), bounds=bounds,
                                         posture=rts.Posture(q0, 25.0, 10.0, inertia_weighted=True),
                                         task_metric=rts.control.inertia_metric(robot, task, q0, ref),
                                         control_period=1e-3, max_loop_gain=0.6)  # fmt: skip
    return Case(ctrl, q0, 0.15, 0.5, 2.5)


def panda_pose_yaw_waypoints_fixed() -> Case:
    """PoseTask("position+yaw") (m = 4) on pose waypoints, FixedBounds, the default (neutral) posture."""
    robot, q0 = _arm("panda")
    X0 = robot.frame_pose(q0)
    X1 = pin.SE3(pin.exp3(np.array([0.0, 0.0, 0.4])) @ X0.rotation, X0.translation + np.array([0.05, 0.0, -0.03]))
    X2 = pin.SE3(pin.exp3(np.array([0.1, -0.2, -0.3])) @ X1.rotation, X1.translation + np.array([-0.02, 0.04, 0.0]))
    ref = rts.PoseWaypoints([X0, X1, X2], [1.0, 1.5])
    task = rts.PoseTask("position+yaw", rotation_scale=0.25)
    lam = _eigs(robot, task, ref, q0)
    ctrl = rts.RobustTaskSpaceController(robot, task, ref, K=50.0, alpha=10.0, epsilon=1.0, rho=5.0,
                                         bounds=rts.FixedBounds(upper=2.0 * lam[-1], lower=0.5 * lam[0]))  # fmt: skip
    return Case(ctrl, q0, 0.15, 0.5, 2.5)


def panda_pose_partial_no_model() -> Case:
    """PoseTask on rows x, z, rx, ry; figure-eight; known_dynamics=False; weighted posture; custom decay."""
    robot, q0 = _arm("panda")
    X0 = robot.frame_pose(q0)
    ref = rts.PoseFigureEight(X0, 0.08, 2.0 * np.pi / 3.0, axis=(1.0, 0.0, 0.0), rotation_amplitude=0.3, ramp=0.3)
    ctrl = rts.RobustTaskSpaceController(robot, rts.PoseTask(("x", "z", "rx", "ry"), rotation_scale=0.3), ref,
                                         K=50.0, alpha=10.0, epsilon=2.0, rho=rts.PolynomialBound(3.0, 0.5, 0.5),
                                         bounds=rts.MassIntervalBounds(0.7, 1.3), known_dynamics=False,
                                         phi=rts.ExponentialDecay(2.0, 1.0, floor=0.2),
                                         posture=rts.Posture(q0, 16.0, 8.0, inertia_weighted=True))  # fmt: skip
    return Case(ctrl, q0, 0.15, 0.5, 3.0)


def panda_pose_damped_everywhere() -> Case:
    """The shipped Panda pose controller rebuilt with σ₀ = 0.9 (damping, null space and payload bounds)."""
    c = _scenario("panda").controller
    ctrl = rts.RobustTaskSpaceController(c.model, c.task, c.reference, K=c.K, alpha=c.alpha, epsilon=c.epsilon,
                                         phi=c.phi, rho=c.rho, bounds=c.bounds, posture=c.posture,
                                         task_metric=c.task_metric, control_period=c.control_period,
                                         max_loop_gain=c.max_loop_gain, singular_threshold=0.9,
                                         max_damping=0.02)  # fmt: skip
    return Case(ctrl, _scenario("panda").q0, 0.1, 0.3, 4.0)


def panda_position_osc() -> Case:
    case = panda_position_xyz()
    c = case.ctrl
    ctrl = rts.OperationalSpaceController(c.model, c.task, c.reference, Kp=200.0, Kd=25.0,
                                          posture=rts.Posture(case.q0, 25.0, 10.0, inertia_weighted=True))  # fmt: skip
    return Case(ctrl, case.q0, 0.15, 0.5, 5.0)


def ur5_pose_waypoints_fixed() -> Case:
    """Full pose on waypoints (m = n = 6), task metric, FixedBounds, a polynomial ρ, the floor."""
    c = _scenario("ur5").controller
    robot, q0 = _arm("ur5")
    X0 = robot.frame_pose(q0)
    X1 = pin.SE3(pin.exp3(np.array([0.0, 0.0, 0.4])) @ X0.rotation, X0.translation + 0.05)
    ref = rts.PoseWaypoints([X0, X1], 1.0, t0=0.1)
    lam = _eigs(robot, c.task, ref, q0, c.task_metric)
    ctrl = rts.RobustTaskSpaceController(robot, c.task, ref, K=100.0, alpha=30.0, epsilon=0.3,
                                         rho=rts.PolynomialBound(5.0, 2.0, 1.0),
                                         bounds=rts.FixedBounds(upper=3.0 * lam[-1], lower=0.3 * lam[0]),
                                         task_metric=c.task_metric, phi=rts.ExponentialDecay(2.0, 1.0, 0.1),
                                         control_period=1e-3)  # fmt: skip
    return Case(ctrl, q0, 0.1, 0.3, 1.5)


def ur5_pose_derived_rho() -> Case:
    """Full pose (m = n = 6) with DerivedRho (mass interval, friction and disturbance per joint)."""
    c = _scenario("ur5").controller
    robot, q0 = _arm("ur5")
    effort = robot.effort_limit
    U = rts.UncertaintySet(0.8, 1.2, viscous_max=0.01 * effort, coulomb_max=0.005 * effort,
                           disturbance_max=0.02 * effort)  # fmt: skip
    ctrl = rts.RobustTaskSpaceController(robot, c.task, c.reference, K=100.0, alpha=30.0, epsilon=5.0,
                                         rho=rts.DerivedRho(robot, U, margin=1.2),
                                         bounds=rts.MassIntervalBounds(0.8, 1.2))  # fmt: skip
    return Case(ctrl, q0, 0.1, 0.3, 4.0)


def panda_position_derived_rho() -> Case:
    """3-D position (m = 3 < 7), DerivedRho (general form, compiled), no posture: no null-space torque (τ₀ = 0)."""
    robot, q0 = _arm("panda")
    p0 = robot.frame_pose(q0).translation
    ref = rts.Circle(p0 - (0.0, 0.04, 0.0), 0.04, 1.5, u=(0, 1, 0), w=(0, 0, 1))
    effort = robot.effort_limit
    U = rts.UncertaintySet(0.85, 1.15, viscous_max=0.01 * effort, disturbance_max=0.02 * effort)
    ctrl = rts.RobustTaskSpaceController(robot, rts.PositionTask("xyz"), ref, K=100.0, alpha=20.0, epsilon=2.0,
                                         rho=rts.DerivedRho(robot, U, margin=1.1),
                                         bounds=rts.MassIntervalBounds(0.85, 1.15))  # fmt: skip
    return Case(ctrl, q0, 0.15, 0.5, 4.0)


def panda_position_derived_rho_payload_posture() -> Case:
    """3-D position, DerivedRho with an unknown payload whose bound differs from PayloadBounds' (ρ forms its own
    λ_min(J M_up⁻¹ Jᵀ)), a plain null-space posture, a task metric."""
    robot, q0 = _arm("panda")
    p0 = robot.frame_pose(q0).translation
    ref = rts.MinimumJerk(p0, p0 + np.array([0.05, -0.03, 0.04]), 2.0, t0=0.2)
    task = rts.PositionTask("xyz")
    U = rts.UncertaintySet(0.8, 1.2, coulomb_max=0.5, payload_max=2.0, payload_offset=(0.0, 0.01, 0.05))
    bounds = rts.PayloadBounds(robot, 0.8, 1.2, rts.Payload(1.0, (0.0, 0.0, 0.02)))
    ctrl = rts.RobustTaskSpaceController(robot, task, ref, K=100.0, alpha=20.0, epsilon=0.5,
                                         rho=rts.DerivedRho(robot, U), bounds=bounds,
                                         posture=rts.Posture(q0 + 0.1, 25.0, 10.0),
                                         task_metric=rts.control.inertia_metric(robot, task, q0, ref),
                                         control_period=1e-3)  # fmt: skip
    return Case(ctrl, q0, 0.15, 0.5, 2.5)


def panda_pose_derived_rho_no_payload() -> Case:
    """The shipped Panda pose controller with a DerivedRho without payload and MassIntervalBounds (m = 6 < 7)."""
    c = _scenario("panda").controller
    U = c.rho.uncertainty
    U = rts.UncertaintySet(U.mass_lo, U.mass_hi, viscous_max=U.viscous_max, coulomb_max=U.coulomb_max,
                           disturbance_max=U.disturbance_max)  # fmt: skip
    ctrl = c.replace(rho=rts.DerivedRho(c.model, U), bounds=rts.MassIntervalBounds(U.mass_lo, U.mass_hi))
    return Case(ctrl, _scenario("panda").q0, 0.1, 0.3, 4.0)


def ur5_position_xz_minjerk() -> Case:
    """A 2-D position task on a 6-DoF arm (m = 2), the default posture, a polynomial ρ."""
    robot, q0 = _arm("ur5")
    p0 = robot.frame_pose(q0).translation
    ref = rts.MinimumJerk(p0[[0, 2]], p0[[0, 2]] + (0.04, -0.05), 1.5)
    ctrl = rts.RobustTaskSpaceController(robot, rts.PositionTask("xz"), ref, K=64.0, alpha=16.0, epsilon=2.0,
                                         rho=rts.PolynomialBound(2.0, 0.0, 1.0),
                                         bounds=rts.MassIntervalBounds(0.7, 1.3))  # fmt: skip
    return Case(ctrl, q0, 0.1, 0.3, 2.0)


CASES: dict[str, Any] = {
    # shipped scenarios
    "paper_two_link": lambda: _from_scenario("paper", 0.3, 1.0),
    "paper_two_link_rho0": lambda: _from_scenario("paper", 0.3, 1.0, robust=False),
    "paper_two_link_no_model": lambda: _from_scenario("paper", 0.3, 1.0, known_dynamics=False),
    "paper_two_link_floored": lambda: _from_scenario("paper", 0.3, 1.0, controller_period=1e-3),
    "tuned_two_link": lambda: _from_scenario("tuned", 0.3, 1.0),
    "panda_pose": lambda: _from_scenario("panda", 0.1, 0.3),
    "panda_pose_computed_torque": lambda: _from_scenario("panda", 0.1, 0.3, controller="computed_torque"),
    "panda_pose_osc": lambda: _from_scenario("panda", 0.1, 0.3, controller="osc"),
    "ur5_pose": lambda: _from_scenario("ur5", 0.1, 0.3),
    "ur5_pose_osc": lambda: _from_scenario("ur5", 0.1, 0.3, controller="osc"),
    "ur10_circle": lambda: _from_scenario("ur10", 0.1, 0.3),
    "ur10_circle_computed_torque": lambda: _from_scenario("ur10", 0.1, 0.3, controller="computed_torque"),
    # built by hand
    "two_link_computed_torque": two_link_computed_torque,
    "two_link_fixed_bounds_minjerk": two_link_fixed_bounds_minjerk,
    "two_link_derived_rho_metric": two_link_derived_rho_metric,
    "two_link_callable_rho_custom_phi": two_link_callable_rho_custom_phi,
    "two_link_damped_everywhere": two_link_damped_everywhere,
    "two_link_osc": two_link_osc,
    "panda_position_xyz": panda_position_xyz,
    "panda_position_weighted_metric_payload": panda_position_weighted_metric_payload,
    "panda_pose_yaw_waypoints_fixed": panda_pose_yaw_waypoints_fixed,
    "panda_pose_partial_no_model": panda_pose_partial_no_model,
    "panda_pose_damped_everywhere": panda_pose_damped_everywhere,
    "panda_position_osc": panda_position_osc,
    "ur5_pose_waypoints_fixed": ur5_pose_waypoints_fixed,
    "ur5_pose_derived_rho": ur5_pose_derived_rho,
    "ur5_position_xz_minjerk": ur5_position_xz_minjerk,
    "panda_position_derived_rho": panda_position_derived_rho,
    "panda_position_derived_rho_payload_posture": panda_position_derived_rho_payload_posture,
    "panda_pose_derived_rho_no_payload": panda_pose_derived_rho_no_payload,
}


class _Cases:
    """Configurations built on first use, once per module (scenario construction is slow)."""

    def __init__(self) -> None:
        self._built: dict[str, Case] = {}

    def __getitem__(self, name: str) -> Case:
        if name not in self._built:
            self._built[name] = CASES[name]()
        return self._built[name]

    def runner(self, name: str, path: str) -> Any:
        """The callable under test: the controller itself, as a user calls it."""
        return self[name].ctrl


@pytest.fixture(scope="module")
def cases() -> _Cases:
    return _Cases()


# ----------------------------------------------------------------------------------- comparison
def _state(case: Case, s: float, u: list[float], near: float = 1.0) -> tuple[float, np.ndarray, np.ndarray]:
    """``t = s · duration``, ``q = q0 + near · q_spread · u[:nq]`` (in the limits), ``v = v_spread · u[NMAX:]``."""
    model = case.ctrl.model.model
    nq, nv = model.nq, model.nv
    lo, hi = np.array(model.lowerPositionLimit, float), np.array(model.upperPositionLimit, float)
    q = np.asarray(case.q0, float) + near * case.q_spread * np.asarray(u[:nq])
    q = np.clip(q, np.where(np.isfinite(lo), lo + 0.05, -np.inf), np.where(np.isfinite(hi), hi - 0.05, np.inf))
    v = case.v_spread * np.asarray(u[NMAX : NMAX + nv])
    return s * case.duration, q, v


def _close(a: Any, b: Any, rtol: float, atol: float) -> tuple[bool, float]:
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape:
        return False, np.inf
    err = float(np.linalg.norm(a - b))
    scale = float(np.linalg.norm(b))
    return bool(err <= rtol * scale + atol), err / scale if scale > 0 else err


def _atol(name: str, diag: dict, ctrl: Any) -> float:
    """The absolute floor of a field: ``ATOL`` on ``e, ė, r`` (round-off of the pose), amplified by the robust
    term's gain ``κ`` (``u_r ≈ κ r`` in the boundary layer) for ``u_r``, ``f`` and, times ``‖J‖ ≤ 1e2``, ``τ``.

    It only matters where ``r`` is round-off itself (a state exactly on the reference, e.g. the start).
    """
    kappa = float(diag.get("gain", 0.0))
    if name in ("u_r", "f"):
        return ATOL * (1.0 + kappa)
    if name == "tau":
        return 1e2 * ATOL * (1.0 + kappa)
    return ATOL


def compare(runner: Any, ctrl: Any, t: float, q: np.ndarray, v: np.ndarray, *, sigma_atol: float = 0.0) -> dict:
    """Call ``runner`` and the oracle at one state; assert every field agrees; return the relative errors."""
    tau = np.array(runner(t, q, v), copy=True)
    return _compare(tau, runner.last, ctrl, t, q, v, sigma_atol)


def _compare(tau: np.ndarray, last: Any, ctrl: Any, t: float, q: np.ndarray, v: np.ndarray,
             sigma_atol: float) -> dict:  # fmt: skip
    tau_o, diag = oracle(ctrl, t, q, v)
    osc = isinstance(ctrl, rts.OperationalSpaceController)
    errors: dict[str, float] = {}
    bad = []
    ok, errors["returned tau"] = _close(tau, tau_o, RTOL, _atol("tau", diag, ctrl))
    if not ok:
        bad.append("returned tau")
    assert last.t == pytest.approx(t, rel=1e-15, abs=0.0)
    for name in OSC_FIELDS if osc else VECTOR_FIELDS:
        ok, errors[name] = _close(getattr(last, name), diag[name], RTOL, _atol(name, diag, ctrl))
        if not ok:
            bad.append(name)
    for name in ("sigma",) if osc else SCALAR_FIELDS:
        atol = max(ATOL, sigma_atol) if name == "sigma" else ATOL
        ok, errors[name] = _close(getattr(last, name), diag[name], RTOL, atol)
        if not ok:
            bad.append(name)
    if bad:
        lib = {n: tau if n == "returned tau" else getattr(last, n) for n in bad}
        detail = "; ".join(f"{n}: rel err {errors[n]:.3g} (library {lib[n]!r} vs oracle "
                           f"{diag['tau' if n == 'returned tau' else n]!r})" for n in bad)  # fmt: skip
        raise AssertionError(f"disagrees with the oracle at t={t!r}, q={q.tolist()!r}, v={v.tolist()!r}: {detail}")
    return errors


PATHS = ("call",)
_u = st.lists(st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False), min_size=2 * NMAX, max_size=2 * NMAX)


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("name", list(CASES))
def test_parity_with_oracle(name: str, path: str, cases: _Cases) -> None:
    case = cases[name]
    runner = cases.runner(name, path)

    @settings(max_examples=EXAMPLES, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
    @given(s=st.floats(0.0, 1.0), u=_u, near=st.sampled_from([1.0, 1e-2, 1e-3]))
    def check(s: float, u: list[float], near: float) -> None:
        t, q, v = _state(case, s, u, near)  # `near` < 1: close to the start (small errors, small rotations)
        _, diag = oracle(case.ctrl, t, q, v)
        assume(diag["sigma"] > 1e-4)
        compare(runner, case.ctrl, t, q, v)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", rts.control.SingularityWarning)
        check()


#: Two-link configurations whose law stays finite at rank loss (not DerivedRho: its Ā_u = c_M/λmin is infinite).
SINGULAR_OK = [n for n in CASES if n.startswith(("paper_two_link", "two_link")) and "derived" not in n]


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("name", SINGULAR_OK)
def test_parity_at_a_singular_pose(name: str, path: str, cases: _Cases) -> None:
    """The stretched arm (J of rank 1): the damped law, σ to an absolute 1e-7 (λmin is round-off there)."""
    runner = cases.runner(name, path)
    ctrl = cases[name].ctrl
    for t, q, v in ((0.5, np.array([0.3, 0.0]), np.zeros(2)), (2.0, np.array([-1.1, 0.0]), np.array([0.2, -0.4]))):
        compare(runner, ctrl, t, q, v, sigma_atol=1e-7)
        assert runner.last.sigma < 1e-6
        if not isinstance(ctrl, rts.OperationalSpaceController):
            assert runner.last.damping > 0.0


# --------------------------------------------------------------------------- the oracle's own checks
@pytest.mark.parametrize("angle", [1e-7, 1e-3, 0.05, 0.19, 0.21, 0.7, 2.0, 3.0])
def test_oracle_jlog3_and_its_time_derivative(angle: float) -> None:
    """``jlog3`` is Pinocchio's ``Jlog3``; ``jlog3_dot`` is the derivative of ``jlog3`` along θ(t) (central FD)."""
    rng = np.random.default_rng(int(angle * 1e6))
    axis = rng.normal(size=3)
    theta = angle * axis / np.linalg.norm(axis)
    np.testing.assert_allclose(jlog3(theta), pin.Jlog3(pin.exp3(theta)), atol=1e-9)  # Pinocchio's series: ~6e-11
    dtheta = rng.normal(size=3)
    h = 1e-6 * min(1.0, angle) if angle > 1e-5 else 1e-9
    fd = (jlog3(theta + h * dtheta) - jlog3(theta - h * dtheta)) / (2 * h)
    np.testing.assert_allclose(jlog3_dot(theta, dtheta), fd, atol=1e-7)


#: One configuration per task kind and reference class (the metric is a constant linear map: not needed here).
FD_CASES = ["paper_two_link", "two_link_fixed_bounds_minjerk", "ur10_circle", "panda_pose",
            "panda_pose_yaw_waypoints_fixed", "panda_pose_partial_no_model", "ur5_pose_waypoints_fixed",
            "ur5_position_xz_minjerk"]  # fmt: skip


@pytest.mark.parametrize("name", FD_CASES)
def test_oracle_task_derivatives_by_finite_differences(name: str, cases: _Cases) -> None:
    """Along q(t) = q_c + a sin(ωt + ψ): ė = d/dt e and drift − J q̈ = d/dt ė (central differences, h = 1e-5)."""
    case = cases[name]
    ctrl = case.ctrl
    nv = ctrl.model.nv
    rng = np.random.default_rng(7)
    amp = 0.5 * case.q_spread * rng.uniform(0.5, 1.0, nv)
    om, psi = rng.uniform(0.5, 2.0, nv), rng.uniform(0, 2 * np.pi, nv)

    def state(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        qc = case.q0 + amp * np.sin(om * t + psi)
        return qc, amp * om * np.cos(om * t + psi), -amp * om**2 * np.sin(om * t + psi)

    h = 1e-5
    for t in np.array([0.137, 0.411, 0.733, 0.952]) * case.duration:
        q, v, a = state(t)
        ts = task_state(ctrl, t, q, v)
        plus, minus = task_state(ctrl, t + h, *state(t + h)[:2]), task_state(ctrl, t - h, *state(t - h)[:2])
        de_fd = (plus["e"] - minus["e"]) / (2 * h)
        dde_fd = (plus["de"] - minus["de"]) / (2 * h)
        np.testing.assert_allclose(ts["de"], de_fd, rtol=0, atol=1e-7 * (1 + np.linalg.norm(de_fd)))
        dde = ts["drift"] - ts["J"] @ a
        np.testing.assert_allclose(dde, dde_fd, rtol=0, atol=1e-6 * (1 + np.linalg.norm(dde_fd)))
        # J is the Jacobian of e: d/dq e · a direction = −J · direction (ė = ẋ_d − J q̇ at fixed t)
        d = rng.normal(size=nv)
        e_p = task_state(ctrl, t, pin.integrate(ctrl.model.model, q, h * d), v)["e"]
        e_m = task_state(ctrl, t, pin.integrate(ctrl.model.model, q, -h * d), v)["e"]
        np.testing.assert_allclose(-(e_p - e_m) / (2 * h), ts["J"] @ d, rtol=0,
                                   atol=1e-7 * (1 + np.linalg.norm(ts["J"] @ d)))  # fmt: skip


@pytest.mark.parametrize("name", ["tuned_two_link", "ur5_pose_derived_rho"])
def test_oracle_body_shares_are_per_body_dynamics(name: str, cases: _Cases) -> None:
    """The regressor shares the oracle's DerivedRho uses: h_i = RNEA of a model holding body i's inertia only."""
    model = cases[name].ctrl.model.model
    rng = np.random.default_rng(3)
    q, v = pin.randomConfiguration(model), rng.normal(0, 1, model.nv)
    zero = np.zeros(model.nv)
    Y = pin.computeJointTorqueRegressor(model, model.createData(), q, v, zero)
    total = np.zeros(model.nv)
    for i in range(1, model.njoints):
        h_i = Y[:, 10 * (i - 1) : 10 * i] @ model.inertias[i].toDynamicParameters()
        only = model.copy()
        for j in range(1, model.njoints):
            if j != i:
                only.inertias[j] = pin.Inertia.Zero()
        np.testing.assert_allclose(h_i, pin.rnea(only, only.createData(), q, v, zero), atol=1e-10)
        total += h_i
    np.testing.assert_allclose(total, pin.nonLinearEffects(model, model.createData(), q, v), atol=1e-9)


def test_payload_upper_model_is_hi_m_plus_point_mass(cases: _Cases) -> None:
    """PayloadBounds' heaviest model (whose CRBA the oracle uses) has M_up = hi M_k + m J_cᵀ J_c (no armature)."""
    ctrl = cases["panda_pose"].ctrl
    B, robot = ctrl.bounds, ctrl.model
    model = robot.model
    assert not np.any(np.asarray(model.armature))
    fid = robot.frame_id(ctrl.frame)
    for q in (cases["panda_pose"].q0, cases["panda_pose"].q0 + 0.2):
        data = model.createData()
        M = pin.crba(model, data, q)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J6 = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        arm = data.oMf[fid].rotation @ np.asarray(B.payload.offset, float)
        Jc = J6[:3] - pin.skew(arm) @ J6[3:]  # linear velocity of the payload point
        expected = B.hi * M + B.payload.mass * Jc.T @ Jc
        M_up = pin.crba(B.upper_model.model, B.upper_model.model.createData(), q)
        np.testing.assert_allclose(np.triu(M_up) + np.triu(M_up, 1).T, expected, rtol=1e-10, atol=1e-10)


def test_payload_bounds_keep_the_torque_bounded_at_rank_loss(cases: _Cases) -> None:
    """UR5 pose scenario (PayloadBounds) at the wrist singularity q5 = 0: A̲ > 0 (the damped form, as the oracle)
    and a finite, moderate τ."""
    case = cases["ur5_pose"]
    q = np.array(case.q0, float)
    q[4] = 0.0
    tau = case.ctrl(0.3, q, np.zeros(6))
    assert case.ctrl.last.damping > 0.0 and case.ctrl.last.A_lower > 0.0 and np.linalg.norm(tau) < 1e6
    # the derived ρ is ~1e13 there (Φ_k floored at 1e-12 λmax): compare with the oracle just off the singularity
    q[4] = 0.02
    compare(case.ctrl, case.ctrl, 0.3, q, np.zeros(6), sigma_atol=1e-7)


#: The configurations whose ρ is the general derived one (m < n or a payload): compiled, as every shipped one.
GENERAL_DERIVED = ["panda_pose", "ur5_pose", "ur10_circle", "panda_pose_damped_everywhere",
                   "panda_position_derived_rho", "panda_position_derived_rho_payload_posture",
                   "panda_pose_derived_rho_no_payload"]  # fmt: skip


@pytest.mark.parametrize("name", GENERAL_DERIVED)
def test_general_derived_rho_configurations_run_compiled(name: str, cases: _Cases) -> None:
    """Their parity above is the compiled step's (``general_rho_kernel``), not ``DerivedRho.general_terms``'."""
    from robust_ts.kernels.abi import RhoKind

    engine = cases[name].ctrl.engine
    assert isinstance(cases[name].ctrl.rho, rts.DerivedRho)
    assert engine.fused and not engine.python_pieces and engine._rho_kind == RhoKind.DERIVED_GENERAL
