r"""Any robust_ts controller in a Franka's 1 kHz torque loop, through ``pylibfranka``, monitored online.

:func:`run` starts ``robot.start_torque_control()`` and runs ``readOnce()`` / ``writeOnce(Torques(...))`` until the
motion ends, one controller step per robot cycle:

- **State → ``(t, q, v)``.** ``q``, ``v`` are the measured ``RobotState.q``, ``dq`` (the FR3 model's joints, in
  the same order); ``t`` is the robot's clock (the sum of the ``Duration`` libfranka returns with each state), so
  the reference advances with the physics even when the loop is late.
- **The command is ``τ − g_k(q)``.** The robot (and franka-sim, through MuJoCo's gravity compensation) adds the
  weight of its links itself: libfranka's torque command is the torque *on top of* gravity compensation. The
  controller's τ contains its model's gravity ``g_k(q)`` (Pinocchio's ``computeGeneralizedGravity`` on
  ``ctrl.model``), which is taken out. franka-sim's ``model.gravity()`` returns zeros (it reports no gravity
  vector), so ``g`` always comes from the controller's own model, never from the robot.
- **Limits.** Every command is clipped to ``torque_margin`` × the FR3's torque limits and its change per cycle to
  ``rate_margin`` × 1000 N·m/s × 1 ms (``controller_torque_discontinuity`` otherwise); clipped cycles are counted.
  The motion starts continuous with the arm's own state (from the ``tau_J_d`` the robot reports, over a smooth
  ``ramp_in``) and ends at rest with a smooth ramp to zero.
- **Hot path.** One compiled controller step (``ctrl.compute``: its reused τ buffer), a gravity call, in-place
  NumPy on preallocated buffers; the garbage collector is off during the motion (restored after, also on an
  error). What still allocates per cycle is the binding's own: the ``RobotState`` and ``Torques`` objects and the
  lists ``state.q``/``dq`` return.
- **Online monitor** every ``monitor_every`` cycles (from ``ctrl.last``: ``V``, ``φ`` the law computed at the
  measured state, in its coordinates): the Lyapunov inequality of Eq. 47, ``V̇ ≤ −α(K‖e‖² + ‖r‖²) + εφ
  = −2αV + εφ``, integrated between monitor samples (the comparison lemma: ``V(t) ≤ w(t)``,
  ``ẇ = −2αw + εφ``, ``w`` started at ``V`` when the ramp ends), failed when ``V > (1 + lyapunov_rtol) w +
  lyapunov_atol``; the finite-difference ``V̇ = ΔV/Δ`` against the interval's mean bound is reported per
  interval (:attr:`RobotRun.monitor`); the task error against the design's ultimate bound (after ``settle``);
  torque and torque-rate clipping; joint position and speed margins; the deadline (:class:`LoopTiming`).
- **Fallback.** On a failed certificate, a blown deadline budget or a limit breach the loop switches smoothly to
  joint damping (``τ = −D q̇``, ``D = fallback_rate · diag M_k(q)``, blended in over ``fallback_blend`` from the
  last command), holds the configuration it came to rest at, ramps the torque out and ends the motion; the
  reason is one line (:attr:`RobotRun.fallback`). The normal end of a run takes the same path without a reason.
- **libfranka exceptions** (a reflex, the network): the loop stops, calls ``automatic_error_recovery()`` when it
  can, builds the run from every sample so far and raises :class:`RobotLoopAborted` carrying it (saved first to
  ``log_dir`` when given), so the log is never lost.
- **Scheduling.** The motion runs under ``SCHED_FIFO`` (:data:`LoopSettings.realtime`) where the machine permits
  it, else at a negative nice value, as libfranka's ``kEnforce`` would (:mod:`~robust_ts.robots.franka.realtime`);
  the thread's scheduling is restored after. What it got is in the summary (``realtime``).

:func:`move_to` gets the arm to a run's start with libfranka's joint position control. That move is not the
certified motion: a reflex during it (a stall of the machine, typically) is recovered with
``automatic_error_recovery()`` and the move retried, a bounded number of times, each logged and reported
(:class:`MoveResult`); a reflex during :func:`run` is never retried.

The result is the :class:`~robust_ts.simulation.result.Result` that ``simulate`` returns (its Lyapunov and ΔA
analysis from the measured state, with ``q̈`` by central differences of the measured ``q̇``), inside a
:class:`RobotRun` with the loop's timing, reflexes, fallback and clipping.
"""

from __future__ import annotations

import gc
import json
import logging
import math
import time
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from robust_ts.contracts import Controller, RobustLaw, SteppedController, TaskSpaceController
from robust_ts.control.diagnostics import ControllerDiagnostics
from robust_ts.errors import InvalidArgument, RobustTSError
from robust_ts.model.robot import RobotModel
from robust_ts.robots.franka.model import TORQUE_LIMIT, TORQUE_RATE_LIMIT
from robust_ts.robots.franka.realtime import LOOP_PRIORITY, realtime, set_realtime
from robust_ts.simulation.result import Result

#: Phases of a motion, as recorded per cycle in :attr:`RobotRun.phase`.
RAMP_IN, CONTROL, FALLBACK, HOLD, RAMP_OUT = 0, 1, 2, 3, 4
PHASES = ("ramp_in", "control", "fallback", "hold", "ramp_out")
#: The nominal control period [s].
DT = 1e-3

log = logging.getLogger("robust_ts.robots.franka")


@dataclass(frozen=True)
class LoopSettings:
    """The loop's ramps, limits, monitor tolerances, deadline budget and fallback.

    Attributes:
        ramp_in: Seconds over which the command blends (smoothstep) from the robot's ``tau_J_d`` to the law's.
        ramp_out: Seconds over which the hold torque goes to zero at the end.
        torque_margin: Commands are clipped to this fraction of the torque limits.
        rate_margin: Command changes are clipped to this fraction of 1000 N·m/s.
        monitor_every: Cycles between two monitor samples (Δ = 10 ms at the default).
        lyapunov_rtol, lyapunov_atol: The certificate fails when ``V > (1 + rtol) w + atol`` (``w`` the
            comparison bound of Eq. 47 integrated from the end of the ramp). ``rtol`` covers the monitor's
            piecewise-constant φ and the command's one-cycle delay; ``atol`` [V's units] the floor of V at rest.
        error_factor: The task error fails its certificate above ``error_factor`` × the design's ultimate bound
            (``‖e‖`` in task units) once ``settle`` seconds have passed.
        settle: Seconds after the ramp before the ultimate bound is enforced.
        max_gap_cycles: Deadline budget: more robot cycles than this between two of our reads (the robot's
            clock; its own reflex comes at 20 lost cycles) engages the fallback (15: a loaded 2-core machine stalls
            10–18 ms now and then).
        max_missed_per_s: Deadline budget: more missed cycles than this within one second engages it (500: half
            the cycles; a real-time kernel misses about none, this loaded 2-core machine up to a third).
        clip_budget: Consecutive clipped cycles (torque or rate) that count as a limit breach (100 ms: the rate
            limiter catching up after a stall is not one).
        position_margin: A joint closer than this to its position limit [rad] is a limit breach.
        velocity_fraction: A joint faster than this fraction of its velocity limit is a limit breach.
        fallback_rate: ``D = fallback_rate · diag M_k(q)`` [1/s] of the joint damping.
        fallback_blend: Seconds over which the damping replaces the last command.
        rest_speed: The arm is at rest below this joint speed [rad/s] (then it holds).
        rest_timeout: Seconds of damping after which it holds whatever its speed.
        hold_time: Seconds it holds before the torque ramps out.
        hold_rate: The hold's PD bandwidth [1/s] (``K_p = rate² diag M``, ``K_d = D``).
        stall: A test aid: ``(t, seconds)`` sleeps that long once, in the cycle where the robot's time reaches
            ``t``, between the read and the write (a stalled loop as the robot sees it).
        realtime: The loop thread's ``SCHED_FIFO`` priority during the motion (``None``: leave its scheduling
            alone); refused, a negative nice value, else nothing (:func:`~robust_ts.robots.franka.realtime.
            set_realtime`); restored after.
    """

    ramp_in: float = 0.1
    ramp_out: float = 0.3
    torque_margin: float = 0.9
    rate_margin: float = 0.9
    monitor_every: int = 10
    lyapunov_rtol: float = 1.0
    lyapunov_atol: float = 1e-4
    error_factor: float = 1.0
    settle: float = 0.5
    max_gap_cycles: int = 15
    max_missed_per_s: int = 500
    clip_budget: int = 100
    position_margin: float = 0.05
    velocity_fraction: float = 0.9
    fallback_rate: float = 10.0
    fallback_blend: float = 0.2
    rest_speed: float = 0.01
    rest_timeout: float = 3.0
    hold_time: float = 0.5
    hold_rate: float = 3.0
    stall: tuple[float, float] | None = None
    realtime: int | None = LOOP_PRIORITY

    def __post_init__(self) -> None:
        for name in ("ramp_in", "ramp_out", "fallback_blend"):
            if not getattr(self, name) > 0:
                raise InvalidArgument(f"`{name}` must be > 0, got {getattr(self, name)!r}")
        if not (0 < self.torque_margin <= 1 and 0 < self.rate_margin <= 1):
            raise InvalidArgument("`torque_margin` and `rate_margin` must be in (0, 1]")
        if int(self.monitor_every) < 1:
            raise InvalidArgument("`monitor_every` must be a positive number of cycles")


@dataclass
class LoopTiming:
    """The loop's timing: wall-clock periods between our reads and the robot's missed cycles.

    Attributes:
        periods: Wall-clock time between two consecutive reads [s]. ``(N − 1,)``
        compute: Wall-clock time from a read's return to the write [s] (the library's part). ``(N,)``
        robot_cycles: Robot cycles elapsed between two reads (1 normally; ``k > 1``: ``k − 1`` missed). ``(N,)``
    """

    periods: np.ndarray
    compute: np.ndarray
    robot_cycles: np.ndarray

    @property
    def missed_cycles(self) -> int:
        """Robot cycles that passed without a command of ours (by the robot's clock)."""
        return int(np.sum(np.maximum(self.robot_cycles[1:] - 1, 0))) if len(self.robot_cycles) > 1 else 0

    def stats(self) -> dict[str, Any]:
        """Median, p99 and max of the period and the compute time [ms], and the missed cycles."""

        def ms(x: np.ndarray) -> dict[str, float | None]:
            if len(x) == 0:
                return {"median": None, "p99": None, "max": None}
            return {"median": float(np.median(x) * 1e3), "p99": float(np.percentile(x, 99) * 1e3),
                    "max": float(np.max(x) * 1e3)}  # fmt: skip

        return {"period_ms": ms(self.periods), "compute_ms": ms(self.compute), "missed_cycles": self.missed_cycles,
                "cycles": int(len(self.compute))}  # fmt: skip


@dataclass
class RobotRun:
    """One motion on a robot: the :class:`Result`, the loop's timing and what happened.

    Attributes:
        result: The same :class:`~robust_ts.simulation.result.Result` as ``simulate`` returns (every cycle).
        timing: :class:`LoopTiming`.
        status: ``"ok"``, ``"fallback"`` (the fallback engaged; :attr:`fallback` says when and why) or
            ``"aborted"`` (a libfranka exception ended it; :attr:`reflexes`, :attr:`message`).
        fallback: ``None`` or ``{"t": seconds, "reason": one line}``.
        reflexes: The libfranka errors that ended or interrupted the motion (names), recovered or not.
        recovered: Whether ``automatic_error_recovery()`` returned the robot to Idle after an exception.
        message: The exception's text (aborted runs).
        phase: The phase of each cycle (:data:`PHASES`). ``(N,)``
        command: The torque commanded to the robot (``τ − g_k``, after ramps and limits). ``(N, 7)``
        clipped: ``{"torque": cycles, "rate": cycles}`` clipped.
        monitor: The monitor's samples: ``t``, ``V``, ``w`` (the integrated bound), ``dV`` (finite
            difference), ``dV_bound`` (the interval's mean bound), ``error`` (‖e‖, task units).
        meta: Settings, the libfranka version, the controller.
    """

    result: Result
    timing: LoopTiming
    status: str
    fallback: dict[str, Any] | None
    reflexes: list[str]
    recovered: bool | None
    message: str
    phase: np.ndarray
    command: np.ndarray
    clipped: dict[str, int]
    monitor: dict[str, np.ndarray]
    meta: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """``summary.json``'s content: status, RMS errors after 1 s, timing, reflexes, fallback, and
        :func:`robust_ts.analysis.metrics.summary` of the result under ``"analysis"``."""
        from robust_ts.analysis.metrics import summary, task_errors

        res = self.result
        analysis = summary(res) if len(res) > 1 and res.e.shape[1] else {}
        end = self.meta.get("control_end")
        errs: dict[str, Any] = {}
        if analysis and end is not None and end > 1.0:  # the controller's phase after 1 s (not the fallback's)
            cut = Result(**{**{f: getattr(res, f) for f in ("t", "q", "v", "tau", "x", "x_des", "e", "de")},
                            "meta": res.meta})  # fmt: skip
            mask = res.t <= end
            for name in ("t", "q", "v", "tau", "x", "x_des", "e", "de"):
                setattr(cut, name, getattr(res, name)[mask])
            errs = task_errors(cut, 1.0)
        stats = self.timing.stats()
        mon = self.monitor
        margin = None
        if len(mon.get("V", ())):
            margin = float(np.min((1 + self.meta["lyapunov_rtol"]) * mon["w"] + self.meta["lyapunov_atol"] - mon["V"]))
        out = {
            "status": self.status,
            "rms_position_error_mm": _scaled(errs.get("rms_position"), 1e3),
            "rms_window_s": [1.0, end],
            "rms_orientation_error_mrad": _scaled(errs.get("rms_orientation"), 1e3),
            "period_ms": stats["period_ms"],
            "compute_ms": stats["compute_ms"],
            "missed_cycles": stats["missed_cycles"],
            "cycles": stats["cycles"],
            "reflexes": list(self.reflexes),
            "recovered": self.recovered,
            "fallback": self.fallback,
            "message": self.message,
            "clipped_cycles": dict(self.clipped),
            "certificate_checked": bool(self.meta.get("certificate")),
            "min_certificate_margin": margin,
            "max_error_over_bound": _ratio(mon.get("error"), self.meta.get("ultimate_bound_task")),
            "libfranka_version": self.meta.get("libfranka_version"),
            "realtime": self.meta.get("realtime"),
            "move_to": self.meta.get("move_to"),
            "duration": float(res.t[-1]) if len(res) else 0.0,
            "controller": self.meta.get("controller"),
            "analysis": analysis,
        }
        return out

    def save(self, out: str | Path) -> Path:
        """Write ``result.npz`` (the Result, with the loop's arrays in its meta) and ``summary.json`` to ``out``."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        self.result.meta["robot_loop"] = {
            "phase": self.phase.tolist(), "command": self.command.tolist(),
            "periods": self.timing.periods.tolist(), "robot_cycles": self.timing.robot_cycles.tolist(),
            "monitor": {k: np.asarray(v).tolist() for k, v in self.monitor.items()},
        }  # fmt: skip
        self.result.save(out / "result.npz")
        (out / "summary.json").write_text(json.dumps(self.summary(), indent=2, default=_json))
        return out


class RobotLoopAborted(RobustTSError, RuntimeError):
    """A libfranka exception (a reflex, the network) ended the motion; ``.run`` holds every sample so far."""

    def __init__(self, message: str, run: RobotRun) -> None:
        super().__init__(message)
        self.run = run


def _scaled(x: Any, s: float) -> float | None:
    return None if x is None else float(x) * s


def _ratio(err: Any, bound: Any) -> float | None:
    if err is None or bound is None or len(err) == 0 or not bound:
        return None
    return float(np.max(err) / bound)


def _json(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.floating | np.integer):
        return obj.item()
    return repr(obj)


def libfranka_version() -> str | None:
    """The installed pylibfranka's version (it bundles the libfranka of the same number)."""
    try:
        from importlib.metadata import version

        return version("pylibfranka")
    except Exception:
        return None


def _smooth(s: float) -> float:
    """Smoothstep ``3s² − 2s³`` on [0, 1] (zero slope at both ends)."""
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


class _MeasuredPlant:
    """The analysis's "true plant" for a robot run: the controller's model for the kinematics and inertia, and
    the measured acceleration (central differences of the measured ``q̇`` on the robot's clock)."""

    def __init__(self, robot: RobotModel, t: np.ndarray, v: np.ndarray) -> None:
        self.robot = robot
        self._t = t
        self._a = np.gradient(v, t, axis=0) if len(t) > 2 else np.zeros_like(v)

    @property
    def nq(self) -> int:
        return self.robot.nq

    @property
    def nv(self) -> int:
        return self.robot.nv

    def acceleration(self, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        i = int(np.clip(np.searchsorted(self._t, t), 0, len(self._t) - 1))
        return self._a[i]

    def external_torque(self, t: float, v: np.ndarray) -> np.ndarray:
        return np.zeros(self.robot.nv)


def _error_name(exc: BaseException) -> str:
    """The libfranka errors an exception names (e.g. ``communication_constraints_violation``), else its type."""
    import re

    names = re.findall(r"[a-z]+(?:_[a-z]+)*_(?:violation|discontinuity|reflex|detected|invalid|timeout|reading)",
                       str(exc))  # fmt: skip
    return ",".join(dict.fromkeys(names)) if names else type(exc).__name__


def run(
    robot: Any,
    controller: Controller,
    duration: float,
    *,
    design: Any = None,
    settings: LoopSettings | None = None,
    certificate: bool | None = None,
    log_dir: str | Path | None = None,
    analyse: bool = True,
    clock: str = "robot",
) -> RobotRun:
    """Run ``controller`` on ``robot`` (a connected ``pylibfranka.Robot``) for ``duration`` seconds of robot time.

    Args:
        robot: ``pylibfranka.Robot`` (connected, Idle; a robot in Reflex is recovered first).
        controller: Any robust_ts controller for the FR3 model (``ctrl(t, q, v)``, its ``compute``, ``last`` and
            ``model`` are used); its reference starts at ``t = 0``, the start of the motion.
        duration: Seconds of the controller's phase (after it the run damps to rest, holds and ramps out).
        design: The :class:`~robust_ts.control.design.GainDesign` the controller came from (its ultimate bound
            is monitored); ``None``: no error bound.
        settings: :class:`LoopSettings`.
        certificate: Monitor the Lyapunov inequality (Eq. 47); default: for a robust law with ρ > 0.
        log_dir: Where an aborted run is saved before :class:`RobotLoopAborted` is raised.
        analyse: Build the result's Lyapunov and ΔA analysis after the run.
        clock: ``"robot"``: ``t`` advances by the ``Duration`` libfranka returns (the robot's clock: right for a
            real robot). ``"sim"``: by the physics steps the state shows (:func:`_physics_steps`): franka-sim's
            physics thread and its state stream run on two unsynchronised 1 kHz clocks, so under load a state
            repeats (no step: the command is held, the controller not called) or hides several steps, while
            its ``Duration`` always says 1 ms.

    Returns:
        The :class:`RobotRun` (status ``"ok"`` or ``"fallback"``).

    Raises:
        RobotLoopAborted: a libfranka exception ended the motion; ``.run`` has every sample so far.
    """
    import pylibfranka as pf

    s = settings or LoopSettings()
    model: RobotModel = controller.model  # type: ignore[attr-defined]
    if model.nv != 7:
        raise InvalidArgument(f"the controller's model has {model.nv} joints; a Franka arm has 7")
    compute = controller.compute if isinstance(controller, SteppedController) else controller
    pmodel, pdata = model.model, model.model.createData()
    nv = 7
    lim = s.torque_margin * TORQUE_LIMIT
    rate = s.rate_margin * TORQUE_RATE_LIMIT * DT
    vlim = s.velocity_fraction * np.asarray(model.velocity_limit, float)
    qlo = np.asarray(pmodel.lowerPositionLimit, float) + s.position_margin
    qhi = np.asarray(pmodel.upperPositionLimit, float) - s.position_margin
    law = controller if isinstance(controller, RobustLaw) else None
    K = float(law.K) if law is not None else 0.0
    alpha = float(law.alpha) if law is not None else 0.0
    eps = float(law.epsilon) if law is not None else 0.0
    bound = float(design.ultimate_bound_task) if design is not None else None
    metric = getattr(controller, "task_metric", None)
    S_inv = np.linalg.inv(metric) if metric is not None else None

    extra = s.fallback_blend + s.rest_timeout + s.hold_time + s.ramp_out + 1.0
    cap = int(math.ceil((duration + s.ramp_in + extra) / DT)) + 10
    T, Q, V = np.zeros(cap), np.zeros((cap, nv)), np.zeros((cap, nv))
    TAU, CMD = np.zeros((cap, nv)), np.zeros((cap, nv))
    PHASE, CYC = np.zeros(cap, np.int8), np.zeros(cap, np.int64)
    WALL, COMP = np.zeros(cap), np.zeros(cap)
    n_mon = cap // s.monitor_every + 2
    MON = {k: np.full(n_mon, np.nan) for k in ("t", "V", "w", "dV", "dV_bound", "error")}
    q, v, cmd, prev = np.zeros(nv), np.zeros(nv), np.zeros(nv), np.zeros(nv)
    q_new, v_new = np.zeros(nv), np.zeros(nv)
    sim_clock = clock == "sim"
    if clock not in ("robot", "sim"):
        raise InvalidArgument(f"`clock` must be 'robot' or 'sim', got {clock!r}")
    raw, tau_switch, damp, q_hold = np.zeros(nv), np.zeros(nv), np.zeros(nv), np.zeros(nv)

    state = robot.read_once()
    if state.robot_mode == pf.RobotMode.Reflex:
        robot.automatic_error_recovery()
        state = robot.read_once()
    if state.robot_mode != pf.RobotMode.Idle:
        raise RobustTSError(f"the robot is in mode {state.robot_mode.name}, not Idle: release the user stop / "
                            "finish the other motion first")  # fmt: skip
    if certificate is None:
        certificate = law is not None and _rho_positive(controller, state)

    fallback: dict[str, Any] | None = None
    reflexes: list[str] = []
    message, recovered, status = "", None, "ok"
    clipped = {"torque": 0, "rate": 0}
    k = m = 0
    phase = RAMP_IN
    t = 0.0
    t_phase = 0.0  # when the current phase began
    w = V_last = b_last = math.nan
    clip_run = 0
    missed_window: list[int] = []  # cycles (by the robot clock) with a missed cycle, last second
    stalled = False
    gc_was = gc.isenabled()
    gc.collect()
    gc.disable()
    scheduling = ExitStack()
    rt_got = scheduling.enter_context(realtime(s.realtime))
    wall0 = time.perf_counter()
    control: Any = None

    def engage(reason: str | None) -> None:
        nonlocal phase, t_phase, fallback
        if reason is not None and fallback is None:
            fallback = {"t": round(t, 6), "reason": reason}
        phase, t_phase = FALLBACK, t
        tau_switch[:] = prev
        M = model.terms(q, np.zeros(nv)).M
        damp[:] = s.fallback_rate * np.diag(M)

    try:
        control = robot.start_torque_control()
        set_realtime(s.realtime, quiet=True)  # libfranka may have raised it to 99 (as its constructor does)
        st, dur = control.readOnce()
        prev[:] = st.tau_J_d
        tau0 = prev.copy()
        while True:
            w_read = time.perf_counter()
            q_new[:] = st.q
            v_new[:] = st.dq
            if k == 0:
                cycles = 1
            elif sim_clock:
                cycles = _physics_steps(q, v, q_new, v_new)
            else:
                cycles = max(1, int(round(dur.to_sec() / DT)))
            t += cycles * DT if k else 0.0
            q[:] = q_new
            v[:] = v_new
            g = pin.computeGeneralizedGravity(pmodel, pdata, q)
            # ---------------------------------------------------------------- the command of this cycle
            if cycles == 0:  # the simulated physics did not step since the last state: hold the command
                raw[:] = prev
            elif phase <= CONTROL:
                tau = compute(t, q, v)
                np.subtract(tau, g, out=raw)
                if phase == RAMP_IN:
                    a = _smooth(t / s.ramp_in)
                    raw *= a
                    raw += (1.0 - a) * tau0
                    if t >= s.ramp_in:
                        phase, t_phase = CONTROL, t
            elif phase == FALLBACK and cycles:
                a = _smooth((t - t_phase) / s.fallback_blend)
                np.multiply(damp, v, out=raw)
                raw *= -a
                raw += (1.0 - a) * tau_switch
                speed = float(np.max(np.abs(v)))
                if (speed < s.rest_speed and a >= 1.0) or t - t_phase > s.rest_timeout:
                    phase, t_phase = HOLD, t
                    q_hold[:] = q
            if phase >= HOLD and cycles:
                np.subtract(q_hold, q, out=raw)
                raw *= (s.hold_rate * s.hold_rate) * damp / max(s.fallback_rate, 1e-9)
                raw -= damp * v
                if phase == HOLD and t - t_phase >= s.hold_time:
                    phase, t_phase = RAMP_OUT, t
                if phase == RAMP_OUT:
                    raw *= 1.0 - _smooth((t - t_phase) / s.ramp_out)
            # ---------------------------------------------------------------- limits
            np.clip(raw, -lim, lim, out=cmd)
            torque_clip = bool(np.any(cmd != raw))
            np.subtract(cmd, prev, out=raw)
            rate_clip = bool(np.any(np.abs(raw) > rate))
            if rate_clip:
                np.clip(raw, -rate, rate, out=raw)
                np.add(prev, raw, out=cmd)
            clipped["torque"] += torque_clip
            clipped["rate"] += rate_clip
            clip_run = clip_run + 1 if (torque_clip or rate_clip) and phase == CONTROL else 0
            finished = phase == RAMP_OUT and t - t_phase >= s.ramp_out
            if finished:
                cmd[:] = 0.0 if np.all(np.abs(prev) <= rate) else prev  # the ramp ends at zero
            # ---------------------------------------------------------------- record, stall, write
            T[k], Q[k], V[k], CMD[k], PHASE[k], CYC[k], WALL[k] = t, q, v, cmd, phase, cycles, w_read - wall0
            np.add(cmd, g, out=TAU[k])
            if s.stall is not None and not stalled and t >= s.stall[0]:
                stalled = True
                time.sleep(s.stall[1])
            command = pf.Torques(cmd.tolist())
            if finished:
                command.motion_finished = True
            COMP[k] = time.perf_counter() - w_read
            control.writeOnce(command)
            prev[:] = cmd
            k += 1
            if finished or k >= cap:
                break
            # ---------------------------------------------------------------- monitor (between write and read)
            reason = None
            if cycles > 1:
                missed_window.append(k)
                if cycles - 1 > s.max_gap_cycles:
                    reason = f"deadline: {cycles - 1} robot cycles missed at once (budget {s.max_gap_cycles})"
            while missed_window and missed_window[0] < k - 1000:
                missed_window.pop(0)
            if reason is None and len(missed_window) > s.max_missed_per_s:
                reason = f"deadline: {len(missed_window)} cycles missed within 1 s (budget {s.max_missed_per_s})"
            if phase == CONTROL:
                if clip_run >= s.clip_budget:
                    which = "torque" if torque_clip else "torque-rate"
                    reason = reason or f"limit: the {which} limit clipped the command for {clip_run} cycles"
                out_q = np.flatnonzero((q < qlo) | (q > qhi))
                if reason is None and len(out_q):
                    reason = f"limit: joint {out_q[0] + 1} within {s.position_margin} rad of its position limit"
                fast = np.flatnonzero(np.abs(v) > vlim)
                if reason is None and len(fast):
                    j = int(fast[0])
                    reason = f"limit: joint {j + 1} at {abs(v[j]):.2f} rad/s (> {s.velocity_fraction:g} of its limit)"
                if reason is None and cycles and k % s.monitor_every == 0:
                    reason = _monitor(controller, t, MON, m, certificate, K, alpha, eps, bound, S_inv, s, t_phase,
                                      (w, V_last, b_last))  # fmt: skip
                    if not math.isnan(MON["w"][m]):
                        w = float(MON["w"][m])
                    V_last, b_last = float(MON["V"][m]), float(MON["dV_bound"][m]) if not math.isnan(
                        MON["dV_bound"][m]) else -2 * alpha * float(MON["V"][m])  # fmt: skip
                    m += 1
                if reason is None and t >= duration:
                    engage(None)
            if reason is not None and phase <= CONTROL:
                engage(reason)
            try:
                st, dur = control.readOnce()
            except KeyboardInterrupt:
                if phase <= CONTROL:
                    engage("interrupted (Ctrl-C): stopping smoothly")
                st, dur = control.readOnce()
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # a reflex or the network: stop, recover, keep the log
        status, message = "aborted", f"{type(exc).__name__}: {exc}"
        reflexes.append(_error_name(exc))
        control = None
        try:
            robot.automatic_error_recovery()
            recovered = robot.read_once().robot_mode == pf.RobotMode.Idle
        except Exception as again:
            recovered = False
            message += f" (automatic_error_recovery failed: {again})"
    finally:
        control = None
        scheduling.close()
        if gc_was:
            gc.enable()
    wall = time.perf_counter() - wall0
    if status == "ok" and fallback is not None:
        status = "fallback"
    n = k
    periods = np.diff(WALL[:n])
    timing = LoopTiming(periods=periods, compute=COMP[:n].copy(), robot_cycles=CYC[:n].copy())
    monitor = {key: arr[:m].copy() for key, arr in MON.items()}
    meta = {"libfranka_version": libfranka_version(), "controller": type(controller).__name__,
            "certificate": bool(certificate), "ultimate_bound_task": bound, "lyapunov_rtol": s.lyapunov_rtol,
            "lyapunov_atol": s.lyapunov_atol, "settings": repr(s), "realtime": rt_got,
            "control_end": float(fallback["t"]) if fallback is not None else (min(duration, t) if status == "ok"
                                                                              else t),
            }  # fmt: skip
    keep = np.flatnonzero(np.r_[True, np.diff(T[:n]) > 0]) if n else np.zeros(0, np.int64)  # one sample per time
    result = _result(controller, model, T[keep], Q[keep], V[keep], TAU[keep], duration, wall, status, message,
                     analyse)  # fmt: skip
    result.meta.update(robot=meta, timing=timing.stats(), fallback=fallback, reflexes=reflexes)
    out = RobotRun(result=result, timing=timing, status=status, fallback=fallback, reflexes=reflexes,
                   recovered=recovered, message=message, phase=PHASE[:n].copy(), command=CMD[:n].copy(),
                   clipped=clipped, monitor=monitor, meta=meta)  # fmt: skip
    if status == "aborted":
        if log_dir is not None:
            out.save(log_dir)
        where = f"; the log is in {log_dir}" if log_dir is not None else "; the run is in .run"
        rec = "recovered to Idle" if recovered else "NOT recovered (check the robot)"
        raise RobotLoopAborted(f"the motion ended at t = {T[n - 1] if n else 0.0:.3f} s with {message}; robot "
                               f"{rec}{where}", out)  # fmt: skip
    return out


@dataclass(frozen=True)
class MoveResult:
    """How :func:`move_to` went: the duration of the move that arrived [s], the attempts it took and the
    reflexes that interrupted the earlier ones (each recovered with ``automatic_error_recovery()``)."""

    duration: float
    attempts: int
    reflexes: tuple[str, ...] = ()

    def as_dict(self) -> dict[str, Any]:
        return {"duration": self.duration, "attempts": self.attempts, "reflexes": list(self.reflexes)}


class MoveFailed(RobustTSError, RuntimeError):
    """:func:`move_to` did not arrive: its reflexes were not recovered, or recurred on every attempt."""

    def __init__(self, message: str, reflexes: tuple[str, ...]) -> None:
        super().__init__(message)
        self.reflexes = reflexes


def move_to(
    robot: Any,
    q_target: Any,
    *,
    speed: float = 0.4,
    min_time: float = 1.0,
    retries: int = 2,
    realtime_priority: int | None = LOOP_PRIORITY,
    stall: tuple[float, float] | None = None,
) -> MoveResult:
    """Move the arm to ``q_target`` with libfranka's joint position control (a quintic in time: zero velocity
    and acceleration at both ends, peak joint speed ``speed`` rad/s at most).

    It is how a run gets to its start configuration (the robot's own joint impedance controller tracks it); it
    is not the certified motion. A reflex during it (``ControlException``: on a loaded machine, a stall of the
    client) is recovered with ``automatic_error_recovery()`` and the move started again from where the arm is,
    up to ``retries`` times, each logged (``robust_ts.robots.franka``) and reported in the
    :class:`MoveResult`. The garbage collector is paused and the thread scheduled as :func:`run`'s
    (``realtime_priority``) during each attempt. ``stall`` is a test aid: ``(t, seconds)`` sleeps once, in the
    first attempt, when the move's time reaches ``t``.

    Raises:
        RobustTSError: the robot is not Idle (and not in a recoverable Reflex).
        MoveFailed: the reflexes recurred on every attempt, or recovery failed.
    """
    import pylibfranka as pf

    target = np.asarray(q_target, float)
    state = robot.read_once()
    if state.robot_mode == pf.RobotMode.Reflex:
        robot.automatic_error_recovery()
        state = robot.read_once()
    if state.robot_mode != pf.RobotMode.Idle:
        raise RobustTSError(f"the robot is in mode {state.robot_mode.name}, not Idle: cannot move it to the start")
    reflexes: list[str] = []
    for attempt in range(1, int(retries) + 2):
        try:
            T = _move_once(robot, pf, target, speed, min_time, realtime_priority, stall if attempt == 1 else None)
            return MoveResult(duration=T, attempts=attempt, reflexes=tuple(reflexes))
        except pf.ControlException as exc:
            name = _error_name(exc)
            reflexes.append(name)
            try:
                robot.automatic_error_recovery()
                mode = robot.read_once().robot_mode
            except Exception as again:
                raise MoveFailed(f"move to the start: {name} (attempt {attempt}), and automatic_error_recovery "
                                 f"failed: {again}", tuple(reflexes)) from exc  # fmt: skip
            if mode != pf.RobotMode.Idle:
                raise MoveFailed(f"move to the start: {name} (attempt {attempt}); after recovery the robot is in "
                                 f"mode {mode.name}", tuple(reflexes)) from exc  # fmt: skip
            if attempt > retries:
                why = f"a reflex in each of {attempt} attempts ({', '.join(reflexes)}); the robot is recovered to Idle"
                raise MoveFailed(f"move to the start: {why}", tuple(reflexes)) from exc
            log.warning("move to the start: %s (attempt %d of %d); recovered to Idle, moving again", name, attempt,
                        retries + 1)  # fmt: skip
    raise AssertionError("unreachable")  # pragma: no cover


def _move_once(robot: Any, pf: Any, target: np.ndarray, speed: float, min_time: float, priority: int | None,
               stall: tuple[float, float] | None) -> float:  # fmt: skip
    """One joint position motion to ``target``; returns its duration. The control object is dropped before an
    exception leaves (libfranka needs that before ``automatic_error_recovery()``)."""
    gc_was = gc.isenabled()
    gc.collect()
    gc.disable()
    control: Any = None
    try:
        with realtime(priority):
            control = robot.start_joint_position_control(pf.ControllerMode.JointImpedance)
            set_realtime(priority, quiet=True)  # libfranka may have raised it to 99 (as its constructor does)
            st, _ = control.readOnce()
            start = np.asarray(st.q_d if any(st.q_d) else st.q, float)
            delta = target - start
            T = max(min_time, 1.875 * float(np.max(np.abs(delta))) / speed)  # quintic peak speed 1.875 Δ/T
            t = 0.0
            while True:
                s = min(t / T, 1.0)
                blend = s**3 * (10.0 - 15.0 * s + 6.0 * s * s)
                command = pf.JointPositions((start + blend * delta).tolist())
                if stall is not None and t >= stall[0]:
                    time.sleep(stall[1])
                    stall = None
                if s >= 1.0:
                    command.motion_finished = True
                    control.writeOnce(command)
                    break
                control.writeOnce(command)
                st, dur = control.readOnce()
                t += max(dur.to_sec(), DT)
            return T
    except BaseException:
        control = None  # a traceback's frames would keep it (and the robot in Move) alive
        raise
    finally:
        control = None
        if gc_was:
            gc.enable()


def _physics_steps(q: np.ndarray, v: np.ndarray, q_new: np.ndarray, v_new: np.ndarray) -> int:
    """Physics steps between two simulated states: 0 when the state repeats; else from MuJoCo's semi-implicit
    Euler step ``q⁺ = q + dt v⁺`` (``Δq ≈ n dt v̄``, least squares over the joints) when the arm moves, else 1."""
    dq = q_new - q
    if not np.any(dq) and not np.any(v_new - v):
        return 0
    vbar = 0.5 * (v + v_new)
    vv = float(vbar @ vbar)
    if vv < 1e-6:  # slower than 1 mrad/s: one step
        return 1
    return int(min(50, max(1, round(float(dq @ vbar) / (DT * vv)))))


def _rho_positive(controller: Controller, state: Any) -> bool:
    """Whether the law's robust term is on (ρ > 0 at the start state): the certificate needs it."""
    try:
        controller(0.0, np.asarray(state.q, float), np.asarray(state.dq, float))
        d = controller.last  # type: ignore[attr-defined]
    except Exception:
        return False
    return isinstance(d, ControllerDiagnostics) and d.rho > 0


def _monitor(controller: Any, t: float, MON: dict[str, np.ndarray], m: int, certificate: bool, K: float,
             alpha: float, eps: float, bound: float | None, S_inv: np.ndarray | None, s: LoopSettings,
             t_control: float, last: tuple[float, float, float]) -> str | None:  # fmt: skip
    """One monitor sample (from ``ctrl.last`` at this cycle's state); returns the reason to fall back, if any."""
    d = controller.last
    if not isinstance(d, ControllerDiagnostics):
        MON["t"][m] = t
        if d is not None and getattr(d, "e", None) is not None:
            MON["error"][m] = float(np.linalg.norm(d.e))
        return None
    MON["t"][m] = t
    e_task = S_inv @ d.e if S_inv is not None else d.e
    err = float(np.linalg.norm(e_task))
    MON["error"][m] = err
    MON["V"][m] = d.V
    b = -2.0 * alpha * d.V + eps * d.phi
    w, V_last, b_last = last
    if math.isnan(w):
        w_new = d.V  # the comparison bound starts at the first sample of the control phase
    else:
        dt = max(t - float(MON["t"][m - 1]), DT)
        decay = math.exp(-2.0 * alpha * dt)
        w_new = w * decay + eps * d.phi * (1.0 - decay) / (2.0 * alpha)
        MON["dV"][m] = (d.V - V_last) / dt
        MON["dV_bound"][m] = 0.5 * (b + b_last)
    MON["w"][m] = w_new
    if certificate and d.V > (1.0 + s.lyapunov_rtol) * w_new + s.lyapunov_atol:
        return (f"certificate: V = {d.V:.3g} exceeds the bound of Eq. 47 integrated from the ramp "
                f"({w_new:.3g}, tolerance ×{1 + s.lyapunov_rtol:g} + {s.lyapunov_atol:g})")  # fmt: skip
    if bound is not None and t - t_control > s.settle and err > s.error_factor * bound:
        return f"certificate: task error {err * 1e3:.2f} mm·rad exceeds the design's ultimate bound {bound * 1e3:.2f}"
    return None


def _result(controller: Controller, model: RobotModel, t: np.ndarray, q: np.ndarray, v: np.ndarray,
            tau: np.ndarray, duration: float, wall: float, status: str, message: str,
            analyse: bool) -> Result:  # fmt: skip
    """The run's :class:`Result`: the controller replayed at every measured state for its diagnostics."""
    diags: list[Any] = []
    if isinstance(controller, SteppedController) and isinstance(controller, TaskSpaceController):
        for i in range(len(t)):
            controller(float(t[i]), q[i], v[i])
            diags.append(controller.last)
    else:
        diags = [None] * len(t)
    meta = {
        "mode": "robot", "control_period": DT, "sample_period": DT, "duration": duration, "method": "libfranka",
        "wall_time": wall, "status": "ok" if status != "aborted" else "diverged", "message": message,
        "stalled": False, "steps": len(t), "saturate": True,
        "effort_limit": [float(x) for x in TORQUE_LIMIT],
        "velocity_limit": [float(x) for x in model.model.velocityLimit],
        "position_lower": [float(x) for x in model.model.lowerPositionLimit],
        "position_upper": [float(x) for x in model.model.upperPositionLimit],
    }  # fmt: skip
    plant = _MeasuredPlant(model, t, v)
    return Result.from_samples(t=t, q=q, v=v, tau=tau, diagnostics=diags, plant=plant, controller=controller,
                               analyse=analyse and len(t) > 2, meta=meta)  # fmt: skip


__all__ = ["PHASES", "LoopSettings", "LoopTiming", "MoveFailed", "MoveResult", "RobotLoopAborted", "RobotRun",
           "libfranka_version", "move_to", "run"]  # fmt: skip
