r"""The limits inside the law: each step's torque as the small QP closest to the law's.

With ``τ_law`` the controller's torque at ``(t, q, q̇)`` and :class:`~robust_ts.control.limits.JointLimits`,

.. math::
    \tau = \arg\min_\tau \tfrac12 \|\tau - \tau_{law}\|_W^2 \quad\text{s.t.}\quad
    \tau_{min} \le \tau \le \tau_{max},\quad |\tau - \tau_{prev}| \le \dot\tau_{max}\,dt,\quad
    a_{lo} \le M_k^{-1}(\tau - h_k) \le a_{hi}

(``a_lo, a_hi``: the position, velocity and viability bounds of :mod:`robust_ts.control.limits`; ``M_k``,
``h_k``: the controller's known model). The first two are one box on ``τ``; the third is ``n`` rows ``C = M_k⁻¹``.

**The order in which the command gives way.** Every torque splits uniquely into a task share and a null-space
share, ``τ = Jᵀ J̄ᵀ τ + (I − Jᵀ J̄ᵀ) τ`` with ``J̄ = M⁻¹ Jᵀ Λ``, ``Λ = (J M⁻¹ Jᵀ)⁻¹``: the task share
``τ_T = Jᵀ Λ J M⁻¹ τ`` sets the task acceleration (``J M⁻¹ τ = J M⁻¹ τ_T``), the null-space share none. Of
``τ_law``, the null-space share ``τ_N`` is the posture's (:mod:`robust_ts.control.posture`).

1. **The posture's share gives way first**, exactly: every constraint is linear along ``τ(s) = τ_T + s τ_N``, so
   the largest ``s ∈ [0, 1]`` that meets them all is a ratio test per row
   (:func:`~robust_ts.kernels.limit_qp.qp_terms`). Where one exists the step is ``τ(s)``: the task force,
   hence the task acceleration and the direction the task error moves in, is the law's to round-off
   (``tests/test_limits.py`` checks it against clipping, which turns it). No QP is solved.
2. **Then the QP**, around ``τ_T`` (the posture's share gone), in the metric

   .. math::  W = M^{-1} + (\beta\kappa - 1)\,P - \beta(\kappa - 1)\,\frac{p\,p^\top}{\tau_{law}^\top P\,\tau_{law}},
              \qquad P = M^{-1} J^\top \Lambda J M^{-1},\quad p = P\,\tau_{law}

   ``M⁻¹`` weighs a change by the acceleration energy it causes (``δτᵀ M⁻¹ δτ = δq̈ᵀ M δq̈``, Gauss's
   principle; the task and null-space shares are orthogonal in it), ``δτᵀ P δτ`` is its task share's part and
   ``pᵀ δτ`` the change of the task force along its own direction. So a change of the task force's size costs
   ``β`` times, of its direction ``βκ`` times, a null-space torque of the same acceleration energy: the task
   force shrinks along its direction before it turns. Defaults ``β = 1``, ``κ = 10``.

Why ``β = 1`` and not a strong task priority: with ``β = 10⁴`` (a null-space torque 10⁴ times cheaper) the QP met a
saturated shoulder's box by pushing torque into the self-motion, step after step, and nothing brakes the
self-motion once the posture is gone: on the Panda's 3 s figure-eight at 40 % torque the arm ran away (271 mm
RMS, joint position and velocity limits broken) where ``β = 1`` tracks to 8 mm with none broken; runs went away
whenever ``βκ`` reached about 300. A controller with no task (joint PD) skips step 1 and uses ``W = M⁻¹``.

**The solver**: ProxSuite's dense ProxQP (``proxsuite.proxqp.dense``, from the Pinocchio group), ``n`` variables,
warm-started from the last solve. It solves in the scaled torque ``y`` with ``τ = L y + h_k``, ``M_k = L Lᵀ``,
where ``H = LᵀWL`` has eigenvalues 1, ``β`` and ``βκ`` whatever the arm (in torques they spanned 10⁶ on the Panda);
the box becomes ``n`` rows and the acceleration bounds ``n`` more, left out where no torque in the box can break
them (an interval test through ``M⁻¹``). Where the rows cannot be met inside the torque box (a joint that cannot
brake hard enough within its torque limits) a second QP with a slack per row keeps the box and meets the rows as
closely as it can; those joints are marked ``RELAXED`` (a :class:`LimitsWarning`, once). ProxSuite's ``ρ`` and
``μ_in`` are held at :data:`PROXIMAL` (see there).

**When τ_law is feasible nothing is done** and the step returns ``τ_law`` itself, bit for bit. The check is
one compiled call (:func:`~robust_ts.kernels.limit_check.check_step`) on the layer's two blocks
(:mod:`~robust_ts.kernels.limit_layout`): the two boxes, ``q̈ = M_k⁻¹(τ_law − h_k)`` and the acceleration bounds.
For a compiled law ``M_k`` and ``h_k`` are the ones its step just computed (read from the step's block, factored
once and the factor kept for the QP, which then needs no ``pin.crba``), and the check and the QP's terms are one
compiled call (:func:`~robust_ts.kernels.limit_qp.check_terms`); for a law in Python (joint PD) ``q̈`` is the
known model's articulated-body pass. On the Panda it adds about 1 µs to an 8 µs step
(``benchmarks/test_limits_bench.py`` measures it as a ratio).

A constrained controller runs its step in Python around the compiled law (its ``compiled_step`` is ``None``, so
the simulators' compiled loop hands it back to the Python loop).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from robust_ts.control.engine import LawEngine
from robust_ts.control.limits import JointLimits, describe_bits
from robust_ts.errors import InvalidArgument, RobustTSWarning
from robust_ts.kernels.layout import scratch_fill
from robust_ts.kernels.limit_check import check_step
from robust_ts.kernels.limit_layout import (
    ACCELERATION_BITS,
    J_FRAME,
    J_GIVEN,
    J_NONE,
    J_WORLD,
    LimitBit,
    LimitBlocks,
    LimitField,
    LimitInt,
    LimitSize,
)
from robust_ts.kernels.limit_qp import active_set, check_terms, finish_qp, qp_terms
from robust_ts.model.articulation import articulated_model
from robust_ts.tasks.pose import PoseTask
from robust_ts.tasks.position import PositionTask

#: ``β``: a change of the task force's size costs this many times a null-space torque of the same acceleration
#: energy, once the posture's share is gone (1: Gauss's principle; see the module docstring for why not more).
TASK_WEIGHT = 1.0
#: ``κ``: a change of the task force's direction costs this many times a change of its size.
DIRECTION_WEIGHT = 10.0
#: The slack QP's weight on a row's violation, relative to the torque metric.
SLACK_WEIGHT = 1e6
#: A constraint within ``ACTIVE_TOL (10 + |bound|)`` of its bound at the solution is active (and a torque that close
#: to the box is put on it); the solves are accurate to about 1e-8 (at ProxSuite's 1e-6 they returned "solved" up to
#: 2e-4 away in warm-started steps, torques a few mN·m inside a bound they should sit on).
ACTIVE_TOL = 1e-6
#: ProxSuite's proximal step ``ρ`` and inverse penalty ``μ_in``, set at every update: the smallest it allows
#: (``mu_min_in``). ``H``'s eigenvalues are at least 1 and the rows of unit norm, so the problem needs no
#: regularisation; left to itself a warm-started run's ``μ_in`` settled at 10⁻⁶ (2.25 iterations a solve on the
#: benchmark's active steps) where at 10⁻⁸ a solve takes 1.55 and lands nearer the exact solution.
PROXIMAL = 1e-8
_RELAXED = int(LimitBit.RELAXED)
_ROWS = int(LimitSize.ROWS)


class LimitsWarning(RobustTSWarning, RuntimeWarning):
    """A constrained step could not meet a joint's acceleration bound within its torque limits (reported once)."""


@dataclass(frozen=True)
class LimitReport:
    """What the limits did at one step (:attr:`LimitedStep.report`; a controller's ``last.constraints``).

    Attributes:
        t: Time of the step [s].
        tau_law: The law's torque. ``(nv,)``
        tau: The torque returned. ``(nv,)``
        active: Per joint, the :class:`~robust_ts.kernels.limit_layout.LimitBit` bits of its active constraints
            (0 everywhere: ``tau`` is ``tau_law``). ``(nv,)``
        solved: Whether the QP ran (``τ_law`` was not feasible).
        status: ``"feasible"`` (skipped), ``"solved"``, or ``"relaxed"`` (the slack QP: some row could not be met).
        iterations: The solver's iterations (0 when skipped).
    """

    t: float
    tau_law: np.ndarray
    tau: np.ndarray
    active: np.ndarray
    solved: bool
    status: str
    iterations: int = 0

    @property
    def any_active(self) -> bool:
        """Whether some constraint is active."""
        return bool(np.any(self.active))

    def describe(self) -> dict[str, list[str]]:
        """The active constraints by joint index (only joints with one)."""
        return {str(j): describe_bits(int(b)) for j, b in enumerate(self.active) if b}


def _task_rows(controller: Any) -> tuple[int, np.ndarray | None]:
    """How the step gets the task rows' Jacobian: ``(J_NONE, None)`` (a joint-space law), ``(J_WORLD, rows)`` (the
    rows of ``data.J`` on the frame's support span the task's), ``(J_GIVEN, rows)`` (the rows of the frame's
    world-aligned Jacobian, ``pin.getFrameJacobian``) or ``(J_GIVEN, None)`` (the task's own ``J``)."""
    if getattr(controller, "joint_space", False):
        return J_NONE, None
    task = getattr(controller, "task", None)
    if isinstance(task, PoseTask | PositionTask):
        rows = np.asarray(task.rows, dtype=np.int64)
        if set(int(r) for r in rows) >= {3, 4, 5}:
            # J_x = [J_p rows; L J_log(R_e) J_ω] with J_log invertible: the rows span those of [J_p rows; J_ω], and
            # J_p = J_v − [p]× J_ω (world-aligned from the world origin's) adds rows of J_ω only: data.J's rows do
            return J_WORLD, rows
        return J_GIVEN, rows
    return J_GIVEN, None


class LimitedStep:
    """The QP layer around a controller's law (see the module docstring).

    Args:
        controller: The controller (its ``model`` is the known model; its ``task``, ``frame`` give the task share).
        limits: The limits (:class:`~robust_ts.control.limits.JointLimits`, of the controller's model).
        law: The law's step without input checks, ``law(t, q, v) -> τ_law``.
        task_weight, direction_weight: ``β`` and ``κ`` of ``W``.
    """

    def __init__(
        self,
        controller: Any,
        limits: JointLimits,
        law: Callable[[float, np.ndarray, np.ndarray], np.ndarray],
        *,
        task_weight: float = TASK_WEIGHT,
        direction_weight: float = DIRECTION_WEIGHT,
    ) -> None:
        import proxsuite  # the solver (a dependency); imported here so that `import robust_ts` stays light

        if not isinstance(limits, JointLimits):
            raise InvalidArgument(f"`limits` must be a JointLimits (JointLimits.from_model(model)), got {limits!r}")
        robot = controller.model
        n = robot.nv
        if limits.n != n:
            raise InvalidArgument(f"`limits` are for {limits.n} joints, the controller's model has {n}")
        period = getattr(controller, "control_period", None)
        if period is not None and abs(float(period) - limits.control_period) > 1e-12 * float(period):
            raise InvalidArgument(
                f"the limits are stated at control_period={limits.control_period:g} s and the controller runs at "
                f"{float(period):g} s; build them with JointLimits.from_model(..., control_period={float(period):g})"
            )
        self.controller, self.limits, self.law = controller, limits, law
        self.beta, self.kappa = float(task_weight), float(direction_weight)
        self.n = n
        self._model, self._data = robot.model, robot.model.createData()
        self._j_mode, rows = _task_rows(controller)
        engine = getattr(controller, "engine", None)
        #: The law's compiled step when the law is its ``compute`` (its block holds ``M_k``, ``h_k`` and the Jacobians
        #: at the state it just stepped: the check and the QP read them there), else ``None``.
        self._engine = engine if isinstance(engine, LawEngine) and law == engine.compute else None
        if self._engine is not None and self._j_mode == J_GIVEN and rows is not None:
            self._j_mode = J_FRAME  # the rows of the step's own world-aligned frame Jacobian
        self._rows = rows
        m = 0 if self._j_mode == J_NONE else len(rows) if rows is not None else int(controller.task.m)
        # the compiled pass for q̈ where no step's M_k, h_k serve (a law in Python, e.g. joint PD)
        model_blocks = articulated_model(robot.model) if robot.nq == n and self._engine is None else None
        bodies = 0 if model_blocks is None else model_blocks[0].shape[0]
        #: The two blocks every compiled part of the layer reads (:mod:`~robust_ts.kernels.limit_layout`).
        self.blocks = blocks = LimitBlocks(n, m, bodies, scratch_fill())
        self._F, self._I = blocks.block, blocks.int_block
        limits.pack(blocks)
        blocks.field(LimitField.GRAVITY)[:] = robot.model.gravity.linear
        blocks.field(LimitField.WEIGHTS)[:] = self.beta, self.kappa
        sizes = blocks.int_field(LimitInt.SIZES)
        sizes[LimitSize.HAS_PREV], sizes[LimitSize.SOLVED], sizes[LimitSize.J_MODE] = 0, 0, self._j_mode
        if self._engine is not None:
            sizes[LimitSize.STEP_DYNAMICS] = 1
            self._S, self._SI = self._engine.blocks.block, self._engine.blocks.int_block
        else:  # (not read: the check's pass or pin.crba give the dynamics)
            self._S, self._SI = np.zeros(1), np.zeros(1, dtype=np.int64)
        if model_blocks is not None:
            blocks.field(LimitField.BODIES)[:] = model_blocks[0]
            blocks.int_field(LimitInt.BODY_INTS)[:] = model_blocks[1]
            sizes[LimitSize.COMPILED_ABA] = 1
        self._ddq = blocks.field(LimitField.DDQ)
        self._active = blocks.int_field(LimitInt.ACTIVE)
        self._box_lo, self._box_hi = blocks.field(LimitField.BOX_LO), blocks.field(LimitField.BOX_HI)
        if self._j_mode != J_NONE:
            self._fid = robot.frame_id(controller.frame)
            joint = robot.model.frames[self._fid].parentJoint
            mask = blocks.int_field(LimitInt.MASK)
            mask[:] = 0
            for j in robot.model.supports[joint]:
                mask[robot.model.idx_vs[j] : robot.model.idx_vs[j] + robot.model.nvs[j]] = 1
            if self._j_mode in (J_WORLD, J_FRAME) and rows is not None:
                blocks.int_field(LimitInt.J_INDEX)[:] = rows
        #: ``J_GIVEN``: the task rows' Jacobian, written before each QP.
        self._J = blocks.field(LimitField.TASK_JACOBIAN)
        self._H, self._g = blocks.field(LimitField.QP_H), blocks.field(LimitField.QP_G)
        self._C = blocks.field(LimitField.QP_C)
        self._l, self._u = blocks.field(LimitField.QP_LOWER), blocks.field(LimitField.QP_UPPER)
        self._tau = blocks.field(LimitField.TAU)
        self._law_tau = blocks.field(LimitField.LAW)  # written by the check when τ_law breaks a limit
        self._t_prev = blocks.field(LimitField.T_PREV)
        self._M, self._Jw = self._data.M, self._data.J  # views Pinocchio updates in place (as the engine's)
        dense = proxsuite.proxqp.dense
        # the QP with the box's rows and the acceleration rows, and with the box's only (qp_terms says which serves)
        self._qps = {2: dense.QP(n, 0, 2 * n, False), 1: dense.QP(n, 0, n, False)}
        for qp in self._qps.values():
            self._settings(qp.settings, proxsuite)
        self._started = [False, False, False]  # by ROWS
        self._rows_views = {2: (self._C, self._l, self._u), 1: (self._C[:n], self._l[:n], self._u[:n])}
        #: By ROWS (1, 2): the QP, its rows' views and its ``results.info`` (a member of the QP's results: read
        #: after each solve, no lookups in the step).
        self._by_rows: list[Any] = [None, *((self._qps[r], *self._rows_views[r], self._qps[r].results.info)
                                            for r in (1, 2))]  # fmt: skip
        self._slack: Any = None
        self._proxsuite = proxsuite
        self._solved_status = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        self._warned = False
        # the step's record: the law's torque when it was feasible (the law's own buffer: the step's torque), the
        # solver's status and iterations when it was not (the time and whether it was solved are in the blocks)
        self._last_law: np.ndarray = self._law_tau
        self._status = "feasible"
        self._iterations = 0
        self._solver: Any = None  # the QP whose solve gave the last step's torque (its iterations)
        self._qidx = self._q_index()
        self.compute = self._make_compute()

    @staticmethod
    def _settings(settings: Any, proxsuite: Any) -> None:
        """The solver's settings: ``y`` is unit scaled (``H``'s eigenvalues 1, β, βκ; rows of unit norm), so an
        absolute 10⁻⁸ is a torque to about 10⁻⁸ N·m (the box is then met exactly by the clip of
        :func:`~robust_ts.kernels.limit_qp.active_set`) and no preconditioner is needed (it would be stale
        anyway: the matrices change every step)."""
        settings.eps_abs = 1e-8
        settings.eps_rel = 0.0
        settings.verbose = False
        settings.max_iter = 200
        settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        settings.default_rho = PROXIMAL
        settings.default_mu_in = PROXIMAL

    # ------------------------------------------------------------------ stepping
    def _make_compute(self) -> Callable[[float, np.ndarray, np.ndarray], np.ndarray]:
        """The step as a closure: the law, one compiled check, and the QP only if the check fails."""
        law, check, solve, F, I, S, SI = self.law, check_step, self._solve, self._F, self._I, self._S, self._SI
        me = self
        if self._one_call:  # the hot path: the law and one compiled call (the check, and the QP's terms if needed)
            terms, after_terms = check_terms, self._after_terms

            def compute_one(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
                """τ at ``(t, q, v)``: the law's, or the QP's when the law's breaks a limit."""
                tau = law(t, q, v)
                how = terms(t, F, I, q, v, tau, S, SI)
                if how == 0:
                    me._last_law = tau
                    return tau
                return after_terms(t, how)

            return compute_one
        if self._fast:  # the hot path: nothing but the law and the check

            def compute(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
                """τ at ``(t, q, v)``: the law's, or the QP's when the law's breaks a limit."""
                tau = law(t, q, v)
                broken = check(t, F, I, q, v, tau, S, SI)
                if broken == 0:
                    me._last_law = tau
                    return tau
                return solve(t, q, v, tau, broken)

            return compute
        return self._after_law_step(law)

    @property
    def _one_call(self) -> bool:
        """Whether the check and the QP's terms are one compiled call: :attr:`_fast`, with the law's step's
        ``M_k``, ``h_k`` and task rows (nothing from Python between them)."""
        return self._fast and bool(self._I[LimitSize.STEP_DYNAMICS]) and self._j_mode != J_GIVEN

    @property
    def _fast(self) -> bool:
        """Whether the check needs nothing from Python: ``q̈`` from the step's ``M_k``, ``h_k`` or the compiled pass,
        and one coordinate per joint."""
        return bool(self._I[LimitSize.STEP_DYNAMICS] or self._I[LimitSize.COMPILED_ABA]) and self._qidx is None

    def _after_law_step(self, law: Callable[..., np.ndarray]) -> Callable[..., np.ndarray]:
        """The step of a model the compiled pass does not know (``pin.aba`` for ``q̈``) or with nq ≠ nv."""
        after = self._after_law

        def compute(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
            return after(t, q, v, law(t, q, v))

        return compute

    def _q_index(self) -> np.ndarray | None:
        """For nq ≠ nv: the configuration index of each velocity index's joint (a 1-DoF joint's angle; a joint of
        several coordinates has no position limits here)."""
        model = self._model
        if model.nq == model.nv:
            return None
        idx = np.zeros(model.nv, dtype=np.int64)
        for j in range(1, model.njoints):
            for k in range(model.nvs[j]):
                idx[model.idx_vs[j] + k] = model.idx_qs[j] + k
        return idx

    def _python_acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> None:
        """``q̈`` of ``τ_law`` by ``pin.aba`` (a model the compiled pass does not know) into the check's block."""
        self._ddq[:] = pin.aba(self._model, self._data, q, v, tau)

    def _solve(self, t: float, q: np.ndarray, v: np.ndarray, tau_law: np.ndarray, broken: int = 1) -> np.ndarray:
        """The QP at a step whose ``τ_law`` breaks a limit (``broken``: the check's answer)."""
        F, I = self._F, self._I  # the check copied τ_law to its LAW field
        if broken < 0:
            raise InvalidArgument(f"the known model's M is not positive definite at t = {t:g} s")
        model, data = self._model, self._data
        if self._engine is None:  # else the step's M_k, h_k and Jacobians at this state serve
            pin.crba(model, data, q, pin.Convention.WORLD)
        if self._j_mode == J_GIVEN:
            J = self._J
            if self._rows is not None:
                J[:] = pin.getFrameJacobian(model, data, self._fid, pin.LOCAL_WORLD_ALIGNED)[self._rows]
            else:
                J[:] = self._task_jacobian(t, q, v)
        return self._after_terms(t, 4 + qp_terms(F, I, self._M, self._Jw, self._S, self._SI))

    def _after_terms(self, t: float, how: int) -> np.ndarray:
        """The step once the QP's terms are written (``how``: :func:`~robust_ts.kernels.limit_qp.check_terms`'s
        answer, ``4 +`` that of :func:`~robust_ts.kernels.limit_qp.qp_terms`, or −1 from the check)."""
        F, I = self._F, self._I
        if how == 6:  # the QP
            rows = I[_ROWS]
            qp, C, lo, hi, info = self._by_rows[rows]
            if self._started[rows]:
                qp.update(self._H, self._g, None, None, C, lo, hi, False, PROXIMAL, None, PROXIMAL)
            else:
                qp.init(self._H, self._g, None, None, C, lo, hi, compute_preconditioner=False)
                self._started[rows] = True
            qp.solve()
            if info.status == self._solved_status:
                y = qp.results.x
                self._status, self._solver = "solved", qp  # (its iterations are read when a report asks)
            else:  # the rows cannot all be met inside the box: keep the box, meet the rows as closely as possible
                y, self._iterations = self._solve_slack()
                self._status, self._solver = "relaxed", None
            if finish_qp(F, I, y, ACTIVE_TOL) & _RELAXED:
                self._relaxed(t)
            return self._tau
        if how == 5:  # the posture's share gave way, the task share is the law's
            self._status, self._iterations, self._solver = "posture", 0, None
            if active_set(F, I, ACTIVE_TOL) & _RELAXED:
                self._relaxed(t)
            return self._tau
        if how < 0:
            raise InvalidArgument(f"the known model's M is not positive definite at t = {t:g} s")
        raise InvalidArgument(f"the known model's M (or J M⁻¹ Jᵀ) is not positive definite at t = {t:g} s")

    def _relaxed(self, t: float) -> None:
        """A joint's acceleration bound was not met inside the torque box: say so (once)."""
        self._status = "relaxed"
        if self._warned:
            return
        self._warned = True
        joints = [self.limits.names[j] for j in np.flatnonzero(self._active & _RELAXED)]
        warnings.warn(
            f"at t = {t:.4g} s the torque limits cannot meet the joint-acceleration bounds of {', '.join(joints)} "
            "(position, velocity or viability): the torque limits kept, those bounds relaxed; a smaller "
            "stop_acceleration, larger margins or a slower path keep them feasible",
            LimitsWarning, stacklevel=4,
        )  # fmt: skip

    def _solve_slack(self) -> tuple[np.ndarray, int]:
        """The QP with a slack ``σ`` per acceleration row, ``+ ½ w ‖σ‖²``: the box rows hard, always feasible."""
        n, H, g, C, lo, hi = self.n, self._H, self._g, self._C, self._l, self._u
        dense = self._proxsuite.proxqp.dense
        if self._slack is None:
            self._slack = dense.QP(2 * n, 0, 2 * n, False)
            self._settings(self._slack.settings, self._proxsuite)
            self._slack_started = False
        Hs = np.zeros((2 * n, 2 * n))
        Hs[:n, :n], Hs[n:, n:] = H, SLACK_WEIGHT * np.eye(n)
        gs = np.concatenate((g, np.zeros(n)))
        Cs = np.zeros((2 * n, 2 * n))
        Cs[:, :n], Cs[n:, n:] = C, np.eye(n)
        qp = self._slack
        if self._slack_started:
            qp.update(H=Hs, g=gs, C=Cs, l=lo, u=hi, rho=PROXIMAL, mu_in=PROXIMAL)
        else:
            qp.init(Hs, gs, None, None, Cs, lo, hi, compute_preconditioner=False)
            self._slack_started = True
        qp.solve()
        return np.array(qp.results.x[:n]), int(qp.results.info.iter)

    def _task_jacobian(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The task's own ``J`` (a task whose rows are not the frame Jacobian's)."""
        c = self.controller
        terms = c.model.terms_at(q, v, self._fid)
        return np.asarray(c.task.state(terms, v, c.reference(float(t))).J, float)

    def call(self, law_call: Callable[[Any, Any, Any], np.ndarray]) -> Callable[[Any, Any, Any], np.ndarray]:
        """The public step: ``law_call`` (the law with its input checks), then the limits."""
        after, check, F, I, S, SI = self._after_law, check_step, self._F, self._I, self._S, self._SI
        f64 = np.dtype(np.float64)
        me = self
        fast = self._fast
        if self._one_call:
            terms, after_terms = check_terms, self._after_terms

            def call_one(t: Any, q: Any, v: Any) -> np.ndarray:
                tau = law_call(t, q, v)  # checks t, q, v (raises InvalidArgument for a wrong one)
                if type(q) is np.ndarray and type(v) is np.ndarray and q.dtype is f64 and v.dtype is f64:
                    how = terms(float(t), F, I, q, v, tau, S, SI)
                    if how == 0:
                        me._last_law = tau
                        return tau
                    return after_terms(float(t), how)
                return after(float(t), np.asarray(q, dtype=float), np.asarray(v, dtype=float), tau)

            return call_one

        def call(t: Any, q: Any, v: Any) -> np.ndarray:
            tau = law_call(t, q, v)  # checks t, q, v (raises InvalidArgument for a wrong one)
            if fast and type(q) is np.ndarray and type(v) is np.ndarray and q.dtype is f64 and v.dtype is f64:
                broken = check(float(t), F, I, q, v, tau, S, SI)
                if broken == 0:
                    me._last_law = tau
                    return tau
                return me._solve(float(t), q, v, tau, broken)
            return after(float(t), np.asarray(q, dtype=float), np.asarray(v, dtype=float), tau)

        return call

    def _after_law(self, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """The limits on a ``τ_law`` already computed."""
        q_index = self._qidx
        qv = np.ascontiguousarray(q if q_index is None else q[q_index])
        if not (self._I[LimitSize.COMPILED_ABA] or self._I[LimitSize.STEP_DYNAMICS]):
            self._python_acceleration(q, v, tau)
        broken = check_step(t, self._F, self._I, qv, np.ascontiguousarray(v), tau, self._S, self._SI)
        if broken == 0:
            self._last_law = tau
            return tau
        return self._solve(t, q, v, tau, broken)

    def reset(self) -> None:
        """Forget the last torque (the next step has no rate box)."""
        self._I[LimitSize.HAS_PREV] = 0
        self.blocks.field(LimitField.T_PREV)[0] = -np.inf

    # ------------------------------------------------------------------ the self-check's
    @property
    def compiled_acceleration(self) -> bool:
        """Whether the check computes ``q̈`` in compiled code (from the step's ``M_k``, ``h_k``, or by its
        articulated-body pass; else ``pin.aba``)."""
        return self._fast

    def acceleration_of(self, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``q̈`` of ``tau`` at ``(q, v)`` as the layer's compiled check computes it (a copy; after the law's step at
        ``(t, q, v)`` where the check reads the step's ``M_k``, ``h_k``), every block and the law's state left as they
        were (:func:`~robust_ts.control.self_check.verify_limits`)."""
        engine = self._engine
        saved = [(buf, buf.copy()) for buf in (self._F, self._I, *(engine.mutable_buffers() if engine else []))]
        remembered = engine.remember() if engine is not None else None
        q, v, tau = (np.ascontiguousarray(x, dtype=float) for x in (q, v, tau))
        try:
            if engine is not None:
                self.law(float(t), q, v)
            check_step(float(t), self._F, self._I, q, v, tau, self._S, self._SI)
            return self._ddq.copy()
        finally:
            for buf, copy in saved:
                buf[...] = copy
            if engine is not None and remembered is not None:
                engine.restore(remembered)

    # ------------------------------------------------------------------ results
    @property
    def solved(self) -> bool:
        """Whether the last step's torque came from the QP (else it is the law's)."""
        return bool(self._I[LimitSize.SOLVED])

    @property
    def t(self) -> float:
        """The time of the last step (``-inf`` before the first)."""
        return float(self._t_prev[0])

    @property
    def tau(self) -> np.ndarray:
        """The last step's torque (a copy)."""
        return np.array(self._tau if self.solved else self._last_law)

    @property
    def report(self) -> LimitReport | None:
        """What the limits did at the last step (fresh arrays), ``None`` before the first."""
        t = self.t
        if not np.isfinite(t):
            return None
        if not self.solved:
            law = np.array(self._last_law)
            return LimitReport(t, law, law.copy(), np.zeros(self.n, np.int64), False, "feasible")
        iterations = self._iterations if self._solver is None else int(self._solver.results.info.iter)
        return LimitReport(t, self._law_tau.copy(), self._tau.copy(), self._active.copy(), True, self._status,
                           iterations)  # fmt: skip

    def record(self, tau_law: np.ndarray, tau: np.ndarray, active: np.ndarray) -> bool:
        """Copy the last step into a log's rows; returns whether it was solved."""
        if self._I[LimitSize.SOLVED]:
            tau_law[:] = self._law_tau
            tau[:] = self._tau
            active[:] = self._active
            return True
        tau_law[:] = tau[:] = self._last_law
        active[:] = 0
        return False

    def new_log(self, inner: Any, capacity: int) -> ConstrainedLog:
        """A log of this step's constraints over ``inner`` (the law's own log, or ``None``)."""
        return ConstrainedLog(self, inner, capacity)


class ConstrainedLog:
    """The rows of a constrained controller's steps: the law's own log (``inner``: its columns) and, per step,
    ``tau_law``, the applied ``tau``, the ``active`` bits per joint and whether the QP ran (``solved``).

    It reads like :class:`~robust_ts.control.engine.DiagnosticsLog` (``append``, ``column``, ``take``, ``len``,
    indexing), with ``tau`` the applied torque."""

    def __init__(self, step: LimitedStep | None, inner: Any, capacity: int, n: int | None = None) -> None:
        n = step.n if step is not None else int(n or 0)
        self._step, self.inner = step, inner
        cap = int(capacity)
        self._tau_law, self._tau = np.zeros((cap, n)), np.zeros((cap, n))
        self._active = np.zeros((cap, n), dtype=np.int64)
        self._solved = np.zeros(cap, bool)
        self._times = np.zeros(cap)
        self._count = 0
        self.has_task_coordinates = bool(getattr(inner, "has_task_coordinates", False))

    def append(self, t: float) -> None:
        """Copy the last step as row ``len(self)`` (time ``t``)."""
        k = self._count
        if self.inner is not None:
            self.inner.append(t)
        assert self._step is not None
        self._solved[k] = self._step.record(self._tau_law[k], self._tau[k], self._active[k])
        self._times[k] = t
        self._count = k + 1

    def __len__(self) -> int:
        return self._count

    def take(self, index: Any) -> ConstrainedLog:
        """The rows ``index`` (an integer array or slice) as a new log."""
        out = object.__new__(ConstrainedLog)
        out._step = self._step
        out.inner = self.inner.take(index) if self.inner is not None else None
        k = self._count
        out._tau_law, out._tau = self._tau_law[:k][index], self._tau[:k][index]
        out._active, out._solved, out._times = self._active[:k][index], self._solved[:k][index], self._times[:k][index]
        out._count = out._tau.shape[0]
        out.has_task_coordinates = self.has_task_coordinates
        return out

    def __getitem__(self, i: Any) -> Any:
        if isinstance(i, slice):
            return self.take(i)
        if self.inner is None:
            raise IndexError("a constrained joint-space controller's log has no per-step diagnostics")
        return self.inner[i]

    def column(self, name: str) -> np.ndarray:
        """``"tau"`` (applied), ``"tau_law"``, ``"active"`` (rows × n bits), ``"solved"``, ``"t"``, or a column of the
        law's own log (NaN where the law keeps none)."""
        k = self._count
        own = {"tau": self._tau, "tau_law": self._tau_law, "active": self._active, "solved": self._solved,
               "t": self._times}  # fmt: skip
        if name in own:
            return own[name][:k]
        if self.inner is not None:
            return np.asarray(self.inner.column(name))
        return np.full(k, np.nan)


def acceleration_rows_active(active: np.ndarray) -> np.ndarray:
    """Rows of ``active`` (steps × joints bits) with a joint-acceleration constraint active."""
    return np.any(np.asarray(active) & ACCELERATION_BITS, axis=-1)


__all__ = ["ConstrainedLog", "LimitReport", "LimitedStep", "LimitsWarning", "acceleration_rows_active"]
