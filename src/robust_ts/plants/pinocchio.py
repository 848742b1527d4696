r"""The true robot on Pinocchio's dynamics: ``M q̈ + h + F_d q̇ + F_s(q̇) + T_d = τ``.

:class:`Plant` is a :class:`~robust_ts.contracts.SteppingPlant`: besides ``acceleration``
it offers its own compiled RK4 substep (:class:`PinocchioSubstepper`), which
:class:`~robust_ts.simulation.simulate.SampledLoop` uses instead of integrating
``acceleration`` in Python.
"""

from __future__ import annotations

import copy

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from robust_ts._validate import dynamics_choice, per_joint, vector
from robust_ts.errors import InvalidArgument
from robust_ts.kernels.abi import RK4Constant, RK4Row
from robust_ts.kernels.layout import Layout
from robust_ts.kernels.plant import (
    check_rk4_block,
    friction_input,
    int_field,
    plant_stage,
    plant_substep,
    rk4_advance_at,
    rk4_allocate,
    rk4_begin_at,
    rk4_layout,
)
from robust_ts.model.articulation import articulated_model, knows_every_joint
from robust_ts.model.robot import RobotModel
from robust_ts.plants.friction import Disturbance, Friction, SinusoidalDisturbance

_FLOAT64 = np.dtype(np.float64)
_NOT_HELD = float("nan")  # no time equals it: stage 0 is not prepared


class Plant:
    r"""The simulated robot: a (true) model plus friction and a disturbance.

    Its forward dynamics are ``q̈ = aba(q, q̇, τ − F_d q̇ − F_s(q̇) − T_d(t))``
    (``aba`` ignores URDF damping; friction is modelled here).

    Args:
        robot: The true rigid-body model.
        friction: Joint friction; ``None`` for none.
        disturbance: ``T_d``: a constant (scalar or per joint) or a function of
            time returning an ``(nv,)`` torque in [N·m].
        dynamics: Who computes ``q̈`` in the compiled RK4 substep: ``"compiled"`` (the compiled articulated-body
            pass, equal to ``pin.aba`` to round-off), ``"pinocchio"`` (``pin.aba``, the reference) or ``None``
            (compiled where the pass knows every joint).
    """

    def __init__(
        self,
        robot: RobotModel,
        friction: Friction | None = None,
        disturbance: float | npt.ArrayLike | Disturbance | None = None,
        *,
        dynamics: str | None = None,
    ) -> None:
        self.robot = robot
        #: ``"compiled"``: the RK4 substep runs the compiled articulated-body pass (:mod:`robust_ts.kernels.aba`);
        #: ``"pinocchio"``: ``pin.aba``; ``None``: compiled where the pass knows every joint.
        self.dynamics = dynamics_choice(dynamics)
        if self.dynamics == "compiled" and not knows_every_joint(robot.model):
            kinds = sorted({robot.model.joints[j].shortname() for j in range(1, robot.model.njoints)})
            raise InvalidArgument(
                f"dynamics='compiled': the compiled articulated-body pass knows 1-DoF revolute (also continuous) and "
                f"prismatic joints, and this model has {', '.join(kinds)}; use dynamics='pinocchio' (or None)"
            )
        self._friction = friction
        nv = robot.nv
        self._disturbance_fn: Disturbance | None
        if disturbance is None:
            self._disturbance_fn, self._disturbance_const = None, np.zeros(nv)
        elif callable(disturbance):
            self._disturbance_fn, self._disturbance_const = disturbance, np.zeros(nv)
            vector(disturbance(0.0), nv, "disturbance(t)")  # checked once; the hot path trusts it
        else:
            self._disturbance_fn, self._disturbance_const = None, per_joint(disturbance, nv, "disturbance")
        self._viscous = np.zeros(nv) if friction is None else per_joint(friction.viscous, nv, "viscous")
        self._coulomb = np.zeros(nv) if friction is None else per_joint(friction.coulomb, nv, "coulomb")
        self._width = 1.0 if friction is None else friction.width
        self._net = np.zeros(nv)  # buffer of the net joint torque

    @property
    def nq(self) -> int:
        return self.robot.nq

    @property
    def nv(self) -> int:
        return self.robot.nv

    @property
    def friction(self) -> Friction | None:
        """The joint friction ``F_d q̇ + F_s(q̇)`` as given (``None`` for none); read-only."""
        return self._friction

    @property
    def disturbance_spec(self) -> Disturbance | np.ndarray:
        """``T_d`` as given: its function of time, or the per-joint constant ``(nv,)`` in [N·m]
        (zeros for none; a read-only view). ``Plant(robot, p.friction, p.disturbance_spec)``
        has ``p``'s friction and disturbance."""
        if self._disturbance_fn is not None:
            return self._disturbance_fn
        out = self._disturbance_const.view()
        out.flags.writeable = False
        return out

    def with_robot(self, robot: RobotModel) -> Plant:
        """A copy of this plant on another rigid-body model (e.g. with a payload): the same
        friction and the same disturbance object (a function of time is shared, not called again).

        Raises:
            InvalidArgument: if ``robot`` has another number of joints.
        """
        if robot.nq != self.nq or robot.nv != self.nv:
            raise InvalidArgument(f"`robot` must have nq = {self.nq}, nv = {self.nv} like the plant's")
        out = copy.copy(self)  # shares the (never written) friction and disturbance arrays
        out.robot = robot
        out._net = np.zeros(self.nv)
        return out

    def disturbance(self, t: float) -> np.ndarray:
        """``T_d(t)`` in [N·m]."""
        if self._disturbance_fn is None:
            return self._disturbance_const
        return vector(self._disturbance_fn(t), self.nv, "disturbance(t)")

    def friction_torque(self, v: np.ndarray) -> np.ndarray:
        """``F_d q̇ + F_s(q̇)`` in [N·m]."""
        return self._viscous * v + self._coulomb * np.tanh(v / self._width)

    def external_torque(self, t: float, v: np.ndarray) -> np.ndarray:
        """Everything the rigid-body model leaves out: ``F_d q̇ + F_s(q̇) + T_d(t)``."""
        return self.friction_torque(v) + self.disturbance(t)

    def acceleration(self, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``q̈`` of the plant under torque ``tau`` (no input checks: hot path)."""
        rob = self.robot
        fn = self._disturbance_fn  # called unchecked here (hot path); `disturbance(t)` validates
        td = self._disturbance_const if fn is None else np.asarray(fn(t), dtype=float)
        net = friction_input(tau, v, self._viscous, self._coulomb, self._width, td, self._net)
        return pin.aba(rob.model, rob.data, q, v, net, pin.Convention.WORLD)

    def substepper(self, q0: np.ndarray, v0: np.ndarray, h: float) -> PinocchioSubstepper | None:
        """This plant's compiled RK4 substep of length ``h`` from ``(q0, v0)``
        (:class:`PinocchioSubstepper`), or ``None`` when nq ≠ nv through a joint the compiled pass does not know
        (anything but continuous revolute joints): the caller then integrates :meth:`acceleration` on ``q₀ ⊕ δ``."""
        if self.dynamics == "pinocchio":  # pin.aba in each stage; nq ≠ nv needs the compiled pass's angle state
            return None if self.nq != self.nv else PinocchioSubstepper(self, q0, v0, h, compiled_aba=False)
        if self.nq != self.nv and not knows_every_joint(self.robot.model):
            return None
        return PinocchioSubstepper(self, q0, v0, h)

    def __repr__(self) -> str:
        disturbance = self._disturbance_fn or self._disturbance_const
        return f"Plant({self.robot!r}, friction={self._friction}, disturbance={disturbance})"


def rk4_block(
    plant: Plant, q0: np.ndarray, v0: np.ndarray, h: float, *, bodies: int = 0, nq: int | None = None
) -> tuple[Layout, np.ndarray, Disturbance | None]:
    """The RK4 block (:func:`~robust_ts.kernels.plant.rk4_layout` of ``bodies`` and ``nq``) of a substep of length
    ``h`` from ``(q0, v0)`` with ``plant``'s friction and ``T_d``, its layout, and the ``T_d`` left to Python
    (``None`` when the compiled stage evaluates it: a constant or a :class:`~robust_ts.plants.SinusoidalDisturbance`).
    Every substepper of a plant with these torques (Pinocchio's, MuJoCo's) starts from it."""
    nv, R = plant.nv, RK4Row
    fn = plant._disturbance_fn
    sinusoid = isinstance(fn, SinusoidalDisturbance)
    layout = rk4_layout(nv, bodies, nq)
    block = rk4_allocate(layout, nv, sinusoid=sinusoid)
    X = layout.view(block, "x")
    X[R.DELTA, :nv], X[R.V, :nv] = q0, v0
    X[R.VISCOUS, :nv], X[R.COULOMB, :nv] = plant._viscous, plant._coulomb
    X[R.TD_START, :nv] = X[R.TD_MID, :nv] = X[R.TD_END, :nv] = plant._disturbance_const
    if isinstance(fn, SinusoidalDisturbance):  # evaluated in the compiled stage (isinstance: for mypy)
        X[R.TD_OFFSET, :nv], X[R.TD_AMPLITUDE, :nv] = fn.offset, fn.amplitude
        X[R.TD_OMEGA, :nv], X[R.TD_PHASE, :nv] = fn.omega, fn.phase
        fn = None
    X[R.CONSTANTS, RK4Constant.H], X[R.CONSTANTS, RK4Constant.WIDTH] = h, float(plant._width)
    return layout, block, fn


def disturbance_rows(X: np.ndarray, fn: Disturbance, t: float, h: float, nv: int) -> None:
    """A Python ``T_d`` at the stage times ``t, t + h/2, t + h`` into the rows of :func:`rk4_block`'s ``X``."""
    X[RK4Row.TD_START, :nv], X[RK4Row.TD_MID, :nv] = fn(t), fn(t + 0.5 * h)
    X[RK4Row.TD_END, :nv] = fn(t + h)


def _set_configuration(layout: Layout, block: np.ndarray, model: pin.Model, q0: np.ndarray) -> np.ndarray:
    """The configuration field ``(2, nq)`` of the block (row 0: ``q0``; row 1: NaN, so that the first stage takes
    every angle from ``q0``) and its map ``(nv, 2)`` (``idx_q``, 1 for a continuous joint) of
    :attr:`~robust_ts.kernels.abi.RK4Int.CONFIG`; returns the configuration field."""
    if q0.shape != (model.nq,):
        raise InvalidArgument(f"`q0` must have shape ({model.nq},), got {q0.shape}")
    config, qmap = layout.view(block, "config"), int_field(layout, block, "config_map")
    config[0], config[1] = q0, np.nan
    for j in range(1, model.njoints):
        joint = model.joints[j]
        qmap[joint.idx_v] = joint.idx_q, int(joint.nq == 2)
    return config


class PinocchioSubstepper:
    r"""The compiled RK4 substep of a :class:`Plant` (a :class:`~robust_ts.contracts.Substepper`).

    With τ held (zero-order hold) over ``[t, t + h]``, one substep integrates

    .. math::  \dot q = v, \qquad \dot v = \ddot q(t, q, v, τ)
               = \mathrm{aba}\big(q, v, τ − F_d v − f_s \tanh(v / w) − T_d(t)\big)

    with classical RK4: stages ``k_i = (v_i, a_i)`` at ``(t, q, v)``,
    ``(t + h/2, q + h/2 v₁, v + h/2 a₁)``, ``(t + h/2, q + h/2 v₂, v + h/2 a₂)``,
    ``(t + h, q + h v₃, v + h a₃)``, then ``q += h/6 (v₁ + 2v₂ + 2v₃ + v₄)`` and
    ``v += h/6 (a₁ + 2a₂ + 2a₃ + a₄)``. ``q̇ = v`` holds exactly because nq = nv
    (the position state is ``q`` itself). With continuous joints (nq ≠ nv, ``q = (cos θ, sin θ)``) the
    position state is every joint's angle or offset, the articulated-body pass takes the angles, and ``q``
    is written from them after each substep (a joint's rotation depends on its angle alone, so this is
    the RK4 of ``q₀ ⊕ δ``); such plants need the compiled pass.

    All state lives in one block (:func:`~robust_ts.kernels.plant.rk4_layout`: the state ``X``, rows
    :class:`~robust_ts.kernels.abi.RK4Row`, and the articulated-body model and workspace), checked when it is
    built. When every joint is 1-DoF revolute or prismatic (every shipped arm), a substep is one compiled call,
    :func:`~robust_ts.kernels.plant.plant_substep`: four passes of the compiled articulated-body algorithm
    (:mod:`robust_ts.kernels.aba`, equal to ``pin.aba`` to round-off) and their stages. Otherwise (or with
    ``compiled_aba=False``) it is four ``pin.aba`` calls (world convention) and four compiled
    :func:`~robust_ts.kernels.plant.plant_stage` calls, each taking the block and ``aba``'s result
    ``data.ddq`` (two arrays: the layout's table inside the block says where each field lies). A
    :class:`~robust_ts.plants.SinusoidalDisturbance` or a constant ``T_d`` is evaluated in the
    compiled stage; any other function of time is called three times per substep
    (at ``t``, ``t + h/2``, ``t + h``).

    :meth:`hold` also prepares stage 0 from the current state (one compiled call with the
    copy of τ), and the :meth:`step` that follows at the same ``t`` reuses it (unless ``T_d`` is a
    Python function, whose rows each step fills first): write ``q`` or ``v`` only before
    :meth:`hold`, or between substeps.

    Args:
        plant: The plant; its ``robot.data`` is the workspace of ``aba``.
        q0, v0: Initial state.
        h: Substep length in [s].
        compiled_aba: ``False`` keeps ``pin.aba`` even where the compiled pass knows every joint (the oracle).

    Attributes:
        q, v: The state ``(nq,)``, ``(nv,)``: views, updated in place (copy to keep them).
        tau: The held torque ``(nv,)``.
        h: The substep length in [s].
    """

    def __init__(self, plant: Plant, q0: np.ndarray, v0: np.ndarray, h: float, *, compiled_aba: bool = True) -> None:
        nq, nv = plant.nq, plant.nv
        robot = plant.robot
        blocks = articulated_model(robot.model) if compiled_aba else None
        if nq != nv and blocks is None:
            raise InvalidArgument("the RK4 substep of a plant with nq ≠ nv needs the compiled articulated-body pass "
                                  "(continuous revolute joints; not `compiled_aba=False`)")  # fmt: skip
        self.h = float(h)
        R = RK4Row
        q0 = np.asarray(q0, dtype=float)
        bodies = 0 if blocks is None else len(blocks[0])
        layout, block, fn = rk4_block(plant, q0 if nq == nv else np.zeros(nv), v0, self.h, bodies=bodies,
                                      nq=None if nq == nv else nq)  # fmt: skip
        #: The substep's one block (:func:`~robust_ts.kernels.plant.rk4_layout`): every compiled call takes it.
        self._layout, self._block, self._disturbance_fn = layout, block, fn  # fn: a Python T_d(t), or None
        self._X = X = layout.view(block, "x")
        self.v, self.tau = X[R.V, :nv], X[R.TAU, :nv]
        self._nv = nv
        data = robot.data
        # continuous joints: X holds the angles, the configuration has its own field (kernels.plant)
        self.q = X[R.DELTA, :nv] if nq == nv else _set_configuration(layout, block, robot.model, q0)[0]
        #: True when a substep is one compiled call (the articulated-body pass in numba), False: four ``pin.aba``.
        self.compiled_aba = blocks is not None
        if blocks is not None:
            g = RK4Constant.GRAVITY
            X[R.CONSTANTS, g : g + 3] = robot.model.gravity.linear
            layout.view(block, "body")[:], int_field(layout, block, "body_int")[:] = blocks
        check_rk4_block(layout, block)  # a wrong size or index fails here, not in a compiled read
        # rk4_stage reads pin.aba's result from data.ddq itself (Data never reallocates it; unused when compiled)
        self._ddq = data.ddq
        # Everything a substep touches, in one tuple (one attribute load): aba's arguments are rows of X.
        self._views = (block, self._ddq, pin.aba, robot.model, data, X[R.Q_STAGE, :nv], X[R.V_STAGE, :nv],
                       X[R.NET, :nv], pin.Convention.WORLD)  # fmt: skip
        self._held_at = _NOT_HELD  # the time of the hold() whose stage 0 is prepared
        self._shape = self.tau.shape
        self._fused = self.compiled_aba and fn is None  # advance() is one compiled call

    def hold(self, t: float, tau: np.ndarray) -> None:
        """Hold ``tau`` from time ``t`` on and prepare stage 0 at the current state, in one compiled call.

        ``tau``: any array-like assignable to ``(nv,)`` (as ``self.tau[:] = tau``; a wrong shape raises).
        """
        if type(tau) is not np.ndarray or tau.dtype is not _FLOAT64 or tau.shape != self._shape:
            self.tau[:] = tau  # any array-like τ; the compiled copy then reads the checked buffer
            tau = self.tau
        rk4_begin_at(self._block, tau, t)
        # Stage 0 is ready unless T_d is a Python function (its rows are filled per step).
        self._held_at = t if self._disturbance_fn is None else _NOT_HELD

    def advance(self, t: float, tau: np.ndarray) -> None:
        """:meth:`hold` then :meth:`step` at ``t``: one compiled call when the articulated-body pass is compiled
        and ``T_d`` is not a Python function (the 1 kHz loop's tick when a control period is one substep)."""
        if not self._fused:
            self.hold(t, tau)
            self.step(t)
            return
        if type(tau) is not np.ndarray or tau.dtype is not _FLOAT64 or tau.shape != self._shape:
            self.tau[:] = tau
            tau = self.tau
        rk4_advance_at(self._block, tau, t)
        self._held_at = _NOT_HELD

    def advance_block(self) -> np.ndarray | None:
        """The block :func:`~robust_ts.kernels.plant.rk4_advance_at` advances when :meth:`advance` is one compiled
        call (the articulated-body pass compiled, ``T_d`` not a Python function), else ``None``."""
        return self._block if self._fused else None

    def step(self, t: float) -> None:
        """One RK4 substep over ``[t, t + h]`` of ``(q̇, v̇) = (v, q̈)`` with the held τ (``q``, ``v`` in place)."""
        block, ddq, aba, model, data, q_stage, v_stage, net, world = self._views
        prepare = self._held_at != t  # else hold() set the clock and prepared stage 0 from this state
        if prepare:
            X = self._X
            if self._disturbance_fn is not None:
                disturbance_rows(X, self._disturbance_fn, t, self.h, self._nv)
            X[RK4Row.CONSTANTS, RK4Constant.T] = t
        self._held_at = _NOT_HELD
        if self.compiled_aba:
            plant_substep(block, prepare)  # stage 0 prepared in the same call when it is not yet
            return
        if prepare:
            plant_stage(-1, block, ddq)
        aba(model, data, q_stage, v_stage, net, world)
        plant_stage(0, block, ddq)
        aba(model, data, q_stage, v_stage, net, world)
        plant_stage(1, block, ddq)
        aba(model, data, q_stage, v_stage, net, world)
        plant_stage(2, block, ddq)
        aba(model, data, q_stage, v_stage, net, world)
        plant_stage(3, block, ddq)
