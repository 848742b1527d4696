"""The compiled articulated-body pass (kernels/aba.py) against Pinocchio's ``aba`` on every shipped arm."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robust_ts as rts
from dynamics_models import MODELS, configuration, states
from robust_ts.kernels.aba import articulated_body_acceleration
from robust_ts.kernels.abi import N_BODY_WORK, RK4Row
from robust_ts.model.articulation import articulated_model
from robust_ts.plants import Friction, SinusoidalDisturbance
from robust_ts.plants.pinocchio import PinocchioSubstepper


def _compiled_aba(model: pin.Model):
    blocks = articulated_model(model)
    assert blocks is not None
    bodies, ints = blocks
    work, ddq, g = np.zeros((len(bodies), N_BODY_WORK)), np.zeros(model.nv), model.gravity.linear.copy()

    def aba(q, v, tau):
        articulated_body_acceleration(bodies, ints, g, q, v, tau, work, ddq)
        return ddq.copy()

    return aba


@pytest.mark.parametrize("name", list(MODELS))
def test_the_compiled_pass_is_pinocchios_aba(name):
    """q̈ from kernels/aba.py equals ``pin.aba`` (both conventions) to round-off over random states; a continuous
    joint's angle θ is ``q = (cos θ, sin θ)`` for Pinocchio."""
    model = MODELS[name]()
    data = model.createData()
    aba = _compiled_aba(model)
    rng = np.random.default_rng(0)
    for theta, v, tau in states(model, rng, 40):
        ours = aba(theta, v, tau)
        q = configuration(model, theta)
        scale = 1.0 + np.max(np.abs(ours))
        world = pin.aba(model, data, q, v, tau, pin.Convention.WORLD)
        np.testing.assert_allclose(ours, world, rtol=0, atol=1e-11 * scale)
        np.testing.assert_allclose(ours, pin.aba(model, data, q, v, tau), rtol=0, atol=1e-11 * scale)
    # and it is M⁻¹ (τ − h): one exact identity more, from CRBA and RNEA
    M = pin.crba(model, data, q)
    np.testing.assert_allclose(M @ ours, tau - pin.nonLinearEffects(model, data, q, v), rtol=0,
                               atol=1e-9 * (1.0 + np.max(np.abs(tau))))  # fmt: skip


def test_a_massless_subtree_gives_nan_as_pin_aba_does():
    """Bravo 7's massless fingers (not locked): a zero articulated inertia gives NaN, as ``pin.aba``, not an
    exception out of the compiled pass (the run's divergence check then names it)."""
    model = rts.RobotModel.from_example_robot_data("bravo7_gripper").model
    assert model.inertias[model.njoints - 1].mass == 0.0
    q, v = np.zeros(model.nv), np.zeros(model.nv)
    assert np.all(np.isnan(pin.aba(model, model.createData(), configuration(model, q), v, v)))
    assert not np.any(np.isfinite(_compiled_aba(model)(q, v, v)))


def test_joints_it_does_not_know_keep_pinocchio():
    """A spherical joint (nq = nv = 3): no compiled model, the substepper calls ``pin.aba`` and still steps."""
    model = pin.Model()
    jid = model.addJoint(0, pin.JointModelSphericalZYX(), pin.SE3.Identity(), "ball")
    model.appendBodyToJoint(jid, pin.Inertia(1.0, np.array([0.0, 0.0, -0.3]), np.eye(3) * 0.01), pin.SE3.Identity())
    model.addFrame(pin.Frame("tool", jid, 0, pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.3])), pin.FrameType.OP_FRAME))
    assert articulated_model(model) is None
    robot = rts.RobotModel(model, ee_frame="tool")
    stepper = PinocchioSubstepper(rts.Plant(robot), np.array([0.3, 0.1, 0.0]), np.zeros(3), 1e-3)
    assert not stepper.compiled_aba
    stepper.hold(0.0, np.zeros(3))
    stepper.step(0.0)
    assert np.all(np.isfinite(stepper.v)) and np.any(stepper.v != 0.0)  # it falls


@pytest.mark.parametrize("disturbance", ["sinusoid", "python"])
def test_the_compiled_substep_integrates_as_pin_aba_does(panda, disturbance):
    """200 substeps with friction and a disturbance: the one-call substep and four ``pin.aba`` calls agree."""
    if disturbance == "sinusoid":
        td = SinusoidalDisturbance(0.3, 0.2, 2.0, nv=panda.nv)
    else:
        td = lambda t: np.full(panda.nv, np.sin(t))  # noqa: E731
    plant = rts.Plant(panda, Friction(0.5, 0.2), td)
    q0 = pin.neutral(panda.model) + 0.1
    fast = PinocchioSubstepper(plant, q0, np.zeros(panda.nv), 1e-3)
    slow = PinocchioSubstepper(plant, q0, np.zeros(panda.nv), 1e-3, compiled_aba=False)
    assert fast.compiled_aba and not slow.compiled_aba
    tau = np.linspace(-5.0, 5.0, panda.nv)
    for k in range(200):
        t = 1e-3 * k
        for stepper in (fast, slow):
            if k % 4 == 0:
                stepper.hold(t, tau * np.cos(t))
            stepper.step(t)
    assert np.ptp(fast.q - q0) > 1e-2  # it moved
    np.testing.assert_allclose(fast.q, slow.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.v, slow.v, rtol=0, atol=1e-11)


def test_advance_is_hold_then_step(panda):
    """The fused ``advance(t, τ)`` (one compiled call) gives hold(t, τ); step(t) bit for bit."""
    plant = rts.Plant(panda, Friction(0.5, 0.2), SinusoidalDisturbance(0.3, 0.2, 2.0, nv=panda.nv))
    q0 = pin.neutral(panda.model) + 0.1
    fused = PinocchioSubstepper(plant, q0, np.zeros(panda.nv), 1e-3)
    apart = PinocchioSubstepper(plant, q0, np.zeros(panda.nv), 1e-3)
    for k in range(50):
        t, tau = 1e-3 * k, np.linspace(-5.0, 5.0, panda.nv) * np.cos(1e-3 * k)
        fused.advance(t, tau)
        apart.hold(t, tau)
        apart.step(t)
    np.testing.assert_array_equal(fused.q, apart.q)
    np.testing.assert_array_equal(fused.v, apart.v)
    np.testing.assert_array_equal(fused.tau, apart.tau)
    assert np.ptp(fused.q - q0) > 1e-3


def _continuous_plant() -> rts.Plant:
    """Kinova's arm (three continuous joints, nq = 9, nv = 6) with friction and a sinusoidal disturbance."""
    robot = rts.RobotModel.from_example_robot_data("kinova")
    return rts.Plant(robot, Friction(0.5, 0.2), SinusoidalDisturbance(0.3, 0.2, 2.0, nv=robot.nv))


class _LoopIntegrated(rts.Plant):
    """The same plant without a substepper of its own: the loop integrates ``q₀ ⊕ δ`` with ``pin.integrate``."""

    def substepper(self, q0, v0, h):
        return None


def test_continuous_joints_step_in_one_compiled_call_as_the_loop_integrates_them():
    """nq ≠ nv (continuous joints): the compiled substep keeps the angles and writes ``q = (cos θ, sin θ)``; a 1 kHz
    run of 0.5 s equals the loop's own RK4 on ``q₀ ⊕ δ`` with ``pin.aba`` (1e-12), ``q`` stays on the circles."""
    plant = _continuous_plant()
    robot, nv = plant.robot, plant.nv
    stepper = plant.substepper(pin.neutral(robot.model), np.zeros(nv), 1e-3)
    assert isinstance(stepper, PinocchioSubstepper) and stepper.compiled_aba and stepper.q.shape == (robot.nq,)
    slow = _LoopIntegrated(robot, Friction(0.5, 0.2), SinusoidalDisturbance(0.3, 0.2, 2.0, nv=nv))
    rng = np.random.default_rng(1)
    q0 = configuration(robot.model, rng.uniform(-np.pi, np.pi, nv))
    phase = np.arange(nv)

    def ctrl(t, q, v):  # open loop: the arm swings under gravity, friction and this
        return 0.5 * np.sin(3.0 * t + phase)

    a = rts.simulate(plant, ctrl, q0, np.zeros(nv), 0.5, control_period=1e-3, analyse=False)
    b = rts.simulate(slow, ctrl, q0, np.zeros(nv), 0.5, control_period=1e-3, analyse=False)
    assert np.ptp(b.v) > 1.0  # it moved
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.v, b.v, rtol=0, atol=1e-11)
    for j in range(1, robot.model.njoints):
        joint = robot.model.joints[j]
        if joint.nq == 2:
            c, s = a.q[:, joint.idx_q], a.q[:, joint.idx_q + 1]
            np.testing.assert_allclose(c * c + s * s, 1.0, rtol=0, atol=4e-16)


def test_a_written_configuration_is_where_the_next_substep_starts():
    """The caller may write ``q`` between substeps (the contract): the next substep starts from it, as a new
    substepper from that state does, to the bit; turn after turn the angles stay within [−π, π]."""
    robot = rts.RobotModel.from_example_robot_data("kinova")
    robot.model.gravity.linear = np.zeros(3)  # spinning freely: every joint goes round and round
    plant = rts.Plant(robot)
    nv, tau = plant.nv, np.zeros(plant.nv)
    stepper = plant.substepper(pin.neutral(robot.model), np.full(nv, 3.0), 1e-3)
    turns = np.zeros(nv)
    for k in range(1500):
        stepper.advance(1e-3 * k, tau)
        turns += np.abs(stepper.v) * 1e-3 / (2.0 * np.pi)
    angles = stepper._X[RK4Row.DELTA, :nv]
    assert np.all(turns[[3, 5]] > 1.5) and np.all(np.abs(angles[[0, 3, 5]]) <= np.pi)  # continuous joints: round
    q1 = configuration(robot.model, np.linspace(-3.0, 3.0, nv))
    stepper.q[:] = q1
    stepper.v[:] = 0.5
    fresh = plant.substepper(q1, np.full(nv, 0.5), 1e-3)
    tau = np.linspace(-0.5, 0.5, nv)
    for k in range(5):
        stepper.advance(1e-3 * k, tau)
        fresh.advance(1e-3 * k, tau)
    np.testing.assert_array_equal(stepper.q, fresh.q)
    np.testing.assert_array_equal(stepper.v, fresh.v)
    with pytest.raises(rts.InvalidArgument, match="compiled articulated-body pass"):
        PinocchioSubstepper(plant, q1, np.zeros(nv), 1e-3, compiled_aba=False)
