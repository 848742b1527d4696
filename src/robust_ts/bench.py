"""Timing cases shared by ``benchmarks/`` (pytest-benchmark) and ``robust-ts bench``.

Every case is measured against *the floor*: the minimal Pinocchio calls a
task-space step needs (``crba``, ``nonLinearEffects``, ``forwardKinematics`` with
``v``, the frame placement, Jacobian and classical acceleration), timed in the same
process, so that ratios survive a noisy, shared machine.
"""

from __future__ import annotations

import statistics
import timeit
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numba import njit

from robust_ts.control.robust import RobustTaskSpaceController
from robust_ts.model.robot import RobotModel
from robust_ts.plants.pinocchio import Plant
from robust_ts.simulation.simulate import SampledLoop, simulate


@dataclass
class Arm:
    """An arm set up for timing: model, a state, a controller and a plant."""

    name: str
    robot: RobotModel
    q: np.ndarray
    v: np.ndarray
    controller: Any
    plant: Plant


def make_arm(name: str) -> Arm:
    """The two-link (paper settings) or a 6-D pose scenario (:func:`~robust_ts.scenarios.pose_scenario`)."""
    from robust_ts import scenarios

    sc = scenarios.paper_two_link() if name == "two_link" else scenarios.pose_scenario(name)
    ctrl: Any = sc.controller
    if name == "two_link":
        return Arm(name, ctrl.model, sc.q0.copy(), np.array([0.1, -0.2]), ctrl, sc.plant)
    v: np.ndarray = np.random.default_rng(0).normal(0.0, 0.1, ctrl.model.nv)
    return Arm(name, ctrl.model, sc.q0.copy(), v, ctrl, sc.plant)


def floor_call(arm: Arm) -> Callable[[], Any]:
    """The floor: the Pinocchio calls a task-space step needs, called from Python, nothing else.

    ``crba + nonLinearEffects + forwardKinematics(q, v) + updateFramePlacement +
    getFrameJacobian + getFrameClassicalAcceleration``, the reference sequence
    of the benchmark issue (its classical acceleration would need the
    zero-acceleration kinematics to be exact; for timing it is the same work).
    """
    robot, q, v = arm.robot, arm.q, arm.v
    model, data, fid = robot.model, robot.model.createData(), robot.ee_frame_id
    frame = pin.LOCAL_WORLD_ALIGNED

    def floor() -> Any:
        pin.crba(model, data, q)
        pin.nonLinearEffects(model, data, q, v)
        pin.forwardKinematics(model, data, q, v)
        pin.updateFramePlacement(model, data, fid)
        pin.getFrameJacobian(model, data, fid, frame)
        return pin.getFrameClassicalAcceleration(model, data, fid, frame)

    return floor


def cases(arm: Arm) -> dict[str, Callable[[], Any]]:
    """Callables to time for one arm: floor, steps (compiled and reference, ρ and ρ = 0), tick, RK4 step."""
    q, v = arm.q, arm.v
    ctrl = arm.controller
    fast = ctrl.compiled()
    rho0 = RobustTaskSpaceController(ctrl.model, ctrl.task, ctrl.reference, K=ctrl.K, alpha=ctrl.alpha, rho=0.0,
                                     posture=ctrl.posture, task_metric=ctrl.task_metric).compiled()  # fmt: skip
    fast(0.3, q, v), rho0(0.3, q, v)  # compile before timing
    loop = SampledLoop(arm.plant, fast, q, v, control_period=1e-3)
    loop.control()
    x0, v0 = loop.delta.copy(), loop.v.copy()

    def plant_step() -> None:
        loop.delta[:], loop.v[:], loop.t = x0, v0, 0.0
        loop.plant_step()

    def tick() -> None:  # from the same state every time (the reset costs < 0.5 µs)
        loop.delta[:], loop.v[:], loop.t = x0, v0, 0.0
        loop.tick()

    return {
        "floor": floor_call(arm),
        "robust step": lambda: fast.compute(0.3, q, v),
        "robust step, rho = 0": lambda: rho0.compute(0.3, q, v),
        "plant RK4 step (1 ms)": plant_step,
        "1 kHz tick (control + RK4)": tick,
    }


def run_10s(arm: Arm) -> float:
    """Wall time of a 10 s sampled-data run at 1 kHz (compiled controller, no analysis)."""
    import time

    fast = arm.controller.compiled()
    fast(0.0, arm.q, arm.v)
    start = time.perf_counter()
    simulate(arm.plant, fast, arm.q, np.zeros(arm.robot.nv), 10.0, control_period=1e-3, analyse=False)
    return time.perf_counter() - start


@njit(cache=True)
def _no_op(t: float, q: np.ndarray, v: np.ndarray, block: np.ndarray, ints: np.ndarray) -> None:  # pragma: no cover
    """The compiled step's signature with no work: what calling into numba costs."""


def step_breakdown(arm: Arm) -> dict[str, float]:
    """Where a compiled step's time goes [µs]: the two Pinocchio calls, the kernel, its call, the rest.

    ``kernel`` is the compiled call minus the cost of calling an empty function with the same
    arguments (``call``); ``python`` is the step minus all of those. Empty for the generic branch.
    """
    from robust_ts.kernels.step import task_step_packed

    q, v = arm.q, arm.v
    fast = arm.controller.compiled()
    engine = fast.engine
    if not engine.fused:
        return {}
    fast.compute(0.3, q, v)
    model, data, world = engine._model, engine._data, pin.Convention.WORLD
    block, ints = engine._block, engine._ints
    _no_op(0.3, q, v, block, ints)
    step = median_time(lambda: fast.compute(0.3, q, v))
    pinocchio = median_time(lambda: (pin.crba(model, data, q, world), pin.nonLinearEffects(model, data, q, v)))
    kernel = median_time(lambda: task_step_packed(0.3, q, v, block, ints))
    call = median_time(lambda: _no_op(0.3, q, v, block, ints))
    return {"step": step, "pinocchio (crba + nonLinearEffects)": pinocchio, "kernel": kernel - call,
            "kernel call (argument dispatch)": call, "python": step - pinocchio - kernel}  # fmt: skip


def median_time(fn: Callable[[], Any], number: int = 200, repeat: int = 15) -> float:
    """Median over ``repeat`` runs of the per-call time of ``fn`` in [µs]."""
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def report(arms: tuple[str, ...] = ("two_link", "ur5", "panda"), *, with_runs: bool = True) -> list[dict[str, Any]]:
    """Measure every case of every arm; returns rows of name, µs and ratio to the same arm's floor."""
    rows = []
    for name in arms:
        arm = make_arm(name)
        timed = {case: median_time(fn) for case, fn in cases(arm).items()}
        floor = timed["floor"]
        for case, us in timed.items():
            rows.append({"arm": name, "case": case, "us": us, "ratio": us / floor})
        if with_runs:
            wall = run_10s(arm)
            rows.append({"arm": name, "case": "10 s run at 1 kHz [x real time]", "us": wall * 1e6,
                         "ratio": 10.0 / wall})  # fmt: skip
    return rows
