"""Fault wrappers: each fault does exactly what it says, and results stay analysable."""

from __future__ import annotations

import numpy as np
import pytest

import robust_ts as rts
from robust_ts.simulation.faults import parse_faults

DT = 0.01


class Recorder:
    """A controller stub: records the state it sees, returns ``q`` (or a counter)."""

    def __init__(self, output=None) -> None:
        self.seen: list[tuple[float, np.ndarray, np.ndarray]] = []
        self.output = output

    def __call__(self, t, q, v):
        self.seen.append((t, np.array(q), np.array(v)))
        if self.output is not None:
            return np.asarray(self.output(len(self.seen)), dtype=float)
        return np.array(q, dtype=float)


def run_clock(ctrl, n, state=lambda t: (np.array([t, -t]), np.array([2 * t, 0.0]))):
    out = []
    for k in range(n):
        t = k * DT
        q, v = state(t)
        out.append(ctrl(t, q, v))
    return np.array(out)


@pytest.mark.parametrize("d", [0, 1, 3])
def test_latency_delays_the_measured_state_by_exactly_d_periods(d):
    inner = Recorder()
    ctrl = rts.simulation.FaultyController(inner, DT, 1.0, latency=d)
    run_clock(ctrl, 20)
    for k, (t, q, v) in enumerate(inner.seen):
        t_seen = max(k - d, 0) * DT  # before d samples exist, the oldest (the first) is used
        assert t == pytest.approx(k * DT)
        np.testing.assert_allclose(q, [t_seen, -t_seen], atol=1e-15)
        np.testing.assert_allclose(v, [2 * t_seen, 0.0], atol=1e-15)
    assert inner.seen[10][1][0] == pytest.approx(10 * DT - d * DT)


def test_missed_cycles_hold_the_previous_torque():
    inner = Recorder(output=lambda calls: [float(calls), -float(calls)])
    ctrl = rts.simulation.FaultyController(inner, DT, 10.0, missed_probability=0.3, rng=np.random.default_rng(1))
    taus = run_clock(ctrl, 1000)
    missed = ctrl.missed[:1000]
    assert not missed[0]
    assert 0.25 < missed.mean() < 0.35
    assert len(inner.seen) == 1000 - missed.sum()  # a missed cycle does not call the controller
    for k in range(1, 1000):
        if missed[k]:
            np.testing.assert_array_equal(taus[k], taus[k - 1])
        else:
            assert taus[k][0] == taus[k - 1][0] + 1  # a fresh computation
    # Same generator seed: the same missed cycles.
    again = rts.simulation.FaultyController(Recorder(), DT, 10.0, missed_probability=0.3, rng=np.random.default_rng(1))
    np.testing.assert_array_equal(again.missed, ctrl.missed)


def test_saturation_clips_each_joint():
    inner = Recorder(output=lambda calls: [500.0, -500.0, 3.0])
    ctrl = rts.simulation.FaultyController(inner, DT, 1.0, torque_limit=np.array([100.0, 50.0, 10.0]))
    taus = run_clock(ctrl, 3, state=lambda t: (np.zeros(3), np.zeros(3)))
    np.testing.assert_array_equal(taus, [[100.0, -50.0, 3.0]] * 3)
    with pytest.raises(rts.InvalidArgument, match="limit"):
        rts.simulation.TorqueSaturation(-1.0)
    np.testing.assert_array_equal(rts.simulation.TorqueSaturation(7.0).limits(2), [7.0, 7.0])


@pytest.fixture(scope="module")
def tuned():
    return rts.scenarios.tuned_two_link(duration=0.2)


def test_encoder_noise_has_its_size_and_is_held_per_period(tuned):
    inner = Recorder()
    ctrl = rts.simulation.FaultyController(inner, DT, 10.0, encoder_std=1e-3, rng=np.random.default_rng(2), nv=2)
    run_clock(ctrl, 800)
    noise = np.array([q - [t, -t] for t, q, _ in inner.seen])
    assert noise.std() == pytest.approx(1e-3, rel=0.08)
    assert abs(noise.mean()) < 2e-4
    # Within one period the noise is the same (order-independent draws).
    q_a, _ = ctrl.measure(0.0301, np.zeros(2), np.zeros(2))
    q_b, _ = ctrl.measure(0.0302, np.zeros(2), np.zeros(2))
    np.testing.assert_array_equal(q_a, q_b)


def test_task_noise_moves_the_measured_task_position_by_its_size(tuned):
    ctrl0 = tuned.controller
    ctrl = rts.simulation.FaultyController(ctrl0, DT, 10.0, task_std=2e-3, rng=np.random.default_rng(3))
    model, task = ctrl0.model, ctrl0.task
    q, v = tuned.q0, np.zeros(2)
    fid = model.frame_id(ctrl0.frame)
    x_true = task.state(model._terms(q, v, fid), v, ctrl0.reference(0.0)).x
    dx = []
    for k in range(400):
        qm, _ = ctrl.measure(k * DT, q, v)
        dx.append(task.state(model._terms(qm, v, fid), v, ctrl0.reference(0.0)).x - x_true)
    dx = np.array(dx)
    assert dx.std() == pytest.approx(2e-3, rel=0.1)
    n = ctrl._x_noise[:400]
    # dx = n to first order: the rest is second order in ‖n‖ (link curvature ~ 1/m).
    assert np.all(np.linalg.norm(dx - n, axis=1) <= 2.0 * np.linalg.norm(n, axis=1) ** 2 + 1e-12)


def test_payload_change_switches_the_plant_at_its_time(tuned):
    rng = np.random.default_rng(0)
    sc = rts.apply_faults(tuned, [rts.simulation.PayloadChange(time=0.1, mass=3.0)], rng)
    plant = sc.plant
    assert isinstance(plant, rts.plants.SwitchedPlant)
    assert (plant.nq, plant.nv, plant.robot) == (2, 2, tuned.plant.robot)
    q, v, tau = tuned.q0, np.array([0.1, -0.2]), np.array([10.0, 5.0])
    before = tuned.plant.acceleration(0.05, q, v, tau)
    np.testing.assert_array_equal(plant.acceleration(0.05, q, v, tau), before)
    after = plant.acceleration(0.1, q, v, tau)
    assert np.linalg.norm(after - before) > 1e-2
    np.testing.assert_array_equal(plant.external_torque(0.2, v), tuned.plant.external_torque(0.2, v))
    assert sc.controller is tuned.controller  # a plant fault only


def test_wrapper_forwards_what_result_analysis_needs(tuned):
    faults = [
        rts.simulation.Latency(2),
        rts.simulation.EncoderNoise(1e-4),
        rts.simulation.MissedCycles(0.1),
        rts.simulation.TorqueSaturation(500.0),
    ]
    sc = rts.apply_faults(tuned, faults, np.random.default_rng(0))
    ctrl, inner = sc.controller, tuned.controller
    assert isinstance(ctrl, rts.simulation.FaultyController)
    for name in ("task", "reference", "model", "K", "alpha", "epsilon"):
        assert getattr(ctrl, name) is getattr(inner, name)
    res = sc.run(sample_period=0.01)
    assert ctrl.last is not None and ctrl.last.t == inner.last.t
    np.testing.assert_array_equal(ctrl.last.tau, inner.last.tau)
    assert res.delta_A is not None and np.all(np.isfinite(res.delta_A))
    assert res.meta["K"] == inner.K
    assert tuned.plant is sc.plant and tuned.controller is inner  # the input scenario is unchanged


def test_apply_faults_checks_its_input(tuned):
    rng = np.random.default_rng(0)
    assert rts.apply_faults(tuned, None, rng) is tuned
    paper = rts.scenarios.paper_two_link(duration=0.1)
    with pytest.raises(rts.InvalidArgument, match="Latency need a control period"):
        rts.apply_faults(paper, [rts.simulation.Latency(1)], rng)
    rts.apply_faults(paper, [rts.simulation.TorqueSaturation(100.0)], rng)  # no clock needed
    assert rts.apply_faults(paper, [rts.simulation.Latency(1)], rng, period=1e-3).controller.period == 1e-3
    with pytest.raises(rts.InvalidArgument, match="two Latency"):
        rts.apply_faults(tuned, [rts.simulation.Latency(1), rts.simulation.Latency(2)], rng)
    with pytest.raises(rts.InvalidArgument, match="Fault objects"):
        rts.apply_faults(tuned, ["latency"], rng)
    with pytest.raises(rts.InvalidArgument, match="non-negative integer"):
        rts.simulation.Latency(1.5)
    with pytest.raises(rts.InvalidArgument, match=r"\[0, 1\)"):
        rts.simulation.MissedCycles(1.0)


def test_parse_faults():
    faults = parse_faults("latency=2, noise=1e-3,task_noise=0.002,missed=0.05,saturation=80,payload=2@5")
    assert faults == [
        rts.simulation.Latency(2),
        rts.simulation.EncoderNoise(1e-3),
        rts.simulation.TaskNoise(0.002),
        rts.simulation.MissedCycles(0.05),
        rts.simulation.TorqueSaturation(80.0),
        rts.simulation.PayloadChange(5.0, 2.0),
    ]
    assert parse_faults(None) == [] == parse_faults("")
    with pytest.raises(rts.InvalidArgument, match="KEY=VALUE"):
        parse_faults("jitter=3")
    with pytest.raises(rts.InvalidArgument, match="bad value"):
        parse_faults("latency=two")
