r"""The law's engine: every task-space controller runs Eq. 18 + 42 through it, compiled.

A :class:`LawSpec` says what to run (the model, task, reference, gains, ρ, the
bounds, the posture...). :class:`LawEngine` packs it once into the kernel's
arrays (named in :mod:`robust_ts.kernels.abi`) and then runs a step as

1. what ``pin.crba`` computes in the world convention: ``M_k``, every joint placement and the
   world joint Jacobians, compiled into the step's own fields for 1-DoF revolute and prismatic
   joints (:mod:`~robust_ts.kernels.kinematics`; any other model calls ``pin.crba`` first and the
   step copies what it needs of ``data``'s buffers, which it receives as arrays);
2. :func:`~robust_ts.kernels.step.task_step` on the step's two blocks (allocated from their layouts,
   :mod:`~robust_ts.kernels.step_layout`): ``h_k`` and each
   joint's velocity and bias acceleration from those kinematics
   (:mod:`~robust_ts.kernels.rnea`), the frame's terms, the reference, φ(t), the task
   error and metric, the payload bound, the posture and the law, into preallocated
   buffers. A model with a joint of several velocities (a ball or free joint) calls
   ``pin.nonLinearEffects`` for ``h_k`` before the kernel instead.

ρ, φ and the inertia bounds say themselves how the step runs them: the engine asks each for its
:class:`~robust_ts.contracts.CompiledPiece` (:class:`~robust_ts.contracts.CompilablePiece`), packs its kind
and numbers, and hands a user's compiled function (kind ``USER``) to the step's entry; it never looks at
their classes.

A piece with no compiled form (a user's own task, reference, φ, ρ or bounds in Python) runs
in Python on that piece only — the law itself stays compiled — and the engine
says so once, with a :class:`PythonPathWarning` naming the piece.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NoReturn

import numpy as np
import pinocchio as pin
from numba import typed, types

from robust_ts._validate import raise_not_finite, time, vector
from robust_ts.contracts import (
    CompilablePiece,
    CompiledPiece,
    CompiledStep,
    InertiaBounds,
    PackedReference,
    Reference,
    RhoBound,
)
from robust_ts.control.diagnostics import ControllerDiagnostics, SingularityWarning
from robust_ts.control.posture import Posture
from robust_ts.errors import InvalidArgument, NumericalBreakdown, RobustTSWarning
from robust_ts.kernels.abi import (
    DIAG_NAMES,
    N_JOINT_VIEWS,
    POSE_REF_ACC,
    POSE_REF_NU,
    POSE_REF_P,
    POSE_REF_R,
    BodyInt,
    BoundsKind,
    DataView,
    Diag,
    Flag,
    Gains,
    JointColumn,
    JointView,
    OutLayout,
    Param,
    PayloadMode,
    PhiKind,
    RhoKind,
    Status,
)
from robust_ts.kernels.body_shares import I_REUSE_PAYLOAD, I_WRENCH
from robust_ts.kernels.derived_rho import DerivedRhoKernel
from robust_ts.kernels.law import (
    SPEC_DAMPING,
    SPEC_LAM_MAX,
    SPEC_LAM_MIN,
    SPEC_SIZE,
    joint_torque,
    operational_space,
    operational_space_work_size,
    polynomial_rho,
    robust_term,
    task_acceleration,
)
from robust_ts.kernels.references import POSE_KINDS, POSITION_KINDS
from robust_ts.kernels.rnea import body_constants, joint_table
from robust_ts.kernels.step import task_step_at
from robust_ts.kernels.step_layout import StepBlocks, StepField, StepInt, StepSizes
from robust_ts.model.articulation import articulated_model
from robust_ts.model.robot import RobotModel
from robust_ts.tasks.base import Task, TaskState
from robust_ts.tasks.pose import PoseTask
from robust_ts.tasks.position import PositionTask
from robust_ts.uncertainty.rho import BoundContext, DerivedRho


class PythonPathWarning(RobustTSWarning, RuntimeWarning):
    """A piece of a controller has no compiled form and runs in Python (slower); the warning names it."""


@dataclass(frozen=True)
class LawSpec:
    """What a task-space controller runs: everything :class:`LawEngine` packs.

    ``gains`` selects the task acceleration (:class:`~robust_ts.kernels.abi.Gains`):
    the robust law's ``αė + Ke + αr`` or the operational-space baseline's ``K_d ė + K_p e``.
    """

    model: RobotModel
    task: Task
    reference: Reference
    frame: str
    K: float
    alpha: float
    epsilon: float
    phi: Callable[[float], float]
    rho: RhoBound
    bounds: InertiaBounds
    known_dynamics: bool
    posture: Posture | None
    singular_threshold: float
    max_damping: float
    task_metric: np.ndarray | None
    control_period: float | None
    max_loop_gain: float
    gains: Gains = Gains.ROBUST
    osc_kp: float = 0.0
    osc_kd: float = 0.0
    #: ``"compiled"``, ``"pinocchio"`` or ``None`` (compiled where every joint is one the compiled passes know)
    dynamics: str | None = None


#: The :func:`~robust_ts.kernels.abi.constants_offsets` blocks a :class:`CompiledPiece` may fill, by name: their
#: index in that tuple and their size.
_CONSTANT_BLOCKS = {"payload_offset": StepField.PAYLOAD_OFFSET}


def _compiled_form(piece: Any, model: RobotModel, m: int) -> CompiledPiece | None:
    """What ``piece`` runs as in the compiled step (its :meth:`~robust_ts.contracts.CompilablePiece.compiled_form`),
    ``None`` if it has none for this controller (then it runs in Python)."""
    return piece.compiled_form(model, m) if isinstance(piece, CompilablePiece) else None


def _piece_kind(form: CompiledPiece | None, kinds: Any, role: str, piece: Any) -> Any:
    """The kind of a piece's compiled form as a member of ``kinds`` (``GIVEN``: no compiled form); a kind the step
    does not know, or a ``USER`` kind without a compiled function, raises :class:`InvalidArgument`."""
    if form is None:
        return kinds.GIVEN
    try:
        kind = kinds(form.kind)
    except ValueError:
        message = f"`{role}` {piece!r}: compiled form of kind {form.kind!r}, not a {kinds.__name__}"
        raise InvalidArgument(message) from None
    if (kind.name == "USER") != (form.function is not None):
        raise InvalidArgument(f"`{role}` {piece!r}: a compiled form has a function exactly when its kind is USER")
    return kind


def _rho_kind(form: CompiledPiece | None, rho: RhoBound) -> RhoKind:
    """How the step gets ρ (:class:`~robust_ts.kernels.abi.RhoKind`): the bound's compiled form
    (a polynomial, Eq. 26–27, the general derived ρ or a user's compiled function), else given per step."""
    kind: RhoKind = _piece_kind(form, RhoKind, "rho", rho)
    if kind in (RhoKind.DERIVED, RhoKind.DERIVED_GENERAL) and not isinstance(rho, DerivedRho):
        raise InvalidArgument(f"`rho` {rho!r}: the derived kinds are DerivedRho's (the step reads its tables)")
    return kind


class LawEngine:
    """The compiled step of a :class:`LawSpec`.

    ``compute(t, q, v)`` (no input checks) returns the τ buffer, reused by the next call;
    ``status`` holds the :class:`~robust_ts.kernels.abi.Status` bits of the last step.
    """

    def __init__(self, spec: LawSpec) -> None:
        self.spec = spec
        robot, task = spec.model, spec.task
        model = robot.model
        self._model, self._data = model, model.createData()
        self._fid = robot.frame_id(spec.frame)
        frame = model.frames[self._fid]
        if frame.parentJoint == 0:  # J ≡ 0: Φ = 0, no task to control
            raise InvalidArgument(f"the task frame {frame.name!r} is fixed to the base: no joint moves it")
        n, m = robot.nv, task.m
        self.n, self.m = n, m
        self.pose = isinstance(task, PoseTask)
        self.layout = OutLayout(n, m, self.pose)
        #: The compiled forms of ρ, φ and the bounds (``None``: that piece runs in Python).
        self._forms = {role: _compiled_form(getattr(spec, role), robot, m) for role in ("rho", "phi", "bounds")}
        self._rho_kind = _rho_kind(self._forms["rho"], spec.rho)
        self._phi_kind: PhiKind = _piece_kind(self._forms["phi"], PhiKind, "phi", spec.phi)
        self._bounds_kind: BoundsKind = _piece_kind(self._forms["bounds"], BoundsKind, "bounds", spec.bounds)
        self._joint_tables()
        kind, packed = self._packed_reference()
        self.python_pieces = self._python_pieces(kind)
        #: Whether the whole step is one compiled call (else: a task, ρ or bounds in Python, the law compiled).
        self.fused = fused = not any(p in self.python_pieces for p in ("task", "rho", "bounds"))
        self._pack(kind, packed)
        ic = self._ic
        self.status = 0
        self._t: float | None = None
        self._singular_warned = False
        #: The compiled entry of this configuration: only the pieces it uses are compiled
        #: (:func:`~robust_ts.kernels.step.task_step_at`), ``entry(t, q, v, block, ints)``, or with ``data``'s
        #: buffers after ``pin.crba`` (:attr:`kinematics_compiled` false) ``entry(t, q, v, block, ints, views)``.
        self.entry = task_step_at(
            self.pose,
            self._rho_kind in (RhoKind.DERIVED, RhoKind.DERIVED_GENERAL),
            int(ic[Flag.PAYLOAD]) != PayloadMode.NONE,
            self._rho_kind == RhoKind.DERIVED_GENERAL,
            not self.kinematics_compiled,
            *(self._user_function(role) for role in ("rho", "phi")),
        )
        self.compute: Callable[[float, np.ndarray, np.ndarray], np.ndarray] = (
            self._fused_compute() if fused else self._python_compute
        )
        checked = self._checked()
        #: ``compute`` with the input checks of a controller's ``__call__`` (which is this); the fused step's fast
        #: path leaves to Pinocchio and to the kernel's signature what they check anyway (:meth:`_fused_compute`).
        self.call: Callable[[Any, Any, Any], np.ndarray] = self._fused_compute(checked) if fused else checked
        if self.python_pieces:
            pieces = ", ".join(f"{k} {v}" for k, v in self.python_pieces.items())
            warnings.warn(f"no compiled form for the {pieces}: evaluated in Python at every step (slower)",
                          PythonPathWarning, stacklevel=3)  # fmt: skip

    # ------------------------------------------------------------------ packing
    def _user_function(self, role: str) -> Any:
        """The user's compiled function of ρ or φ the step calls (kind ``USER``), else ``None``."""
        form = self._forms[role]
        return form.function if form is not None else None

    def _joint_tables(self) -> None:
        """The compiled passes' tables of the model's joints (``None`` where a joint is not one they know, or with
        ``dynamics="pinocchio"``: ``pin.crba`` and ``pin.nonLinearEffects`` then run before the step)."""
        if self.spec.dynamics == "pinocchio":
            self._joints = self._articulation = None
            self.bias_compiled = self.kinematics_compiled = False
            self.dynamics = "pinocchio"
            return
        #: The joint table of the step's own bias forces (``None``: a joint of several velocities, so
        #: ``pin.nonLinearEffects`` gives ``h_k``).
        self._joints = joint_table(self._model)
        #: Whether the kernel computes ``h_k`` itself (:mod:`~robust_ts.kernels.rnea`) instead of ``data.nle``.
        self.bias_compiled = self._joints is not None
        #: The joints' rows of the step's own kinematics and ``M`` (:mod:`~robust_ts.kernels.kinematics`), or
        #: ``None``: ``pin.crba`` before the step (a joint the compiled passes do not know).
        self._articulation = articulated_model(self._model) if self._joints is not None else None
        #: Whether the kernel fills ``data.oMi``, ``data.J`` and ``data.M`` itself instead of ``pin.crba``.
        self.kinematics_compiled = self._articulation is not None
        if self._articulation is not None and self._joints is not None:
            self._joints[:, JointColumn.KIND] = self._articulation[1][:, BodyInt.KIND]
        #: Which implementation computes ``M``, ``h``, the frame's placement, ``J`` and ``J̇q̇``: ``"compiled"``
        #: (:mod:`~robust_ts.kernels.kinematics`, :mod:`~robust_ts.kernels.rnea` inside the step) or ``"pinocchio"``.
        self.dynamics = "compiled" if self.kinematics_compiled and self.bias_compiled else "pinocchio"
        if self.spec.dynamics == "compiled" and self.dynamics != "compiled":
            kinds = sorted({self._model.joints[j].shortname() for j in range(1, self._model.njoints)})
            raise InvalidArgument(
                f"dynamics='compiled': the compiled passes know 1-DoF revolute and prismatic joints, and this model "
                f"has {', '.join(kinds)}; use dynamics='pinocchio' (or None)"
            )

    def _pack(self, kind: int, packed: np.ndarray) -> None:
        """The step's float block (constants, outputs, dynamics, scratch) and int block (flags, field tables, task
        rows, support mask, joint table), allocated from their layouts (:class:`StepBlocks`, which checks them),
        with the derived ρ's buffers as their fields and, where ``pin.crba`` runs first, views of ``data``'s
        buffers (:meth:`pinocchio_views`)."""
        derived = self._rho_kind in (RhoKind.DERIVED, RhoKind.DERIVED_GENERAL)
        rho_sizes = DerivedRhoKernel.sizes(self.spec.rho) if derived else (0, 0, 0)
        sizes = StepSizes(self.n, self.m, self._model.njoints - 1, self.pose, self._joints is not None,
                          self.kinematics_compiled, packed.size, *rho_sizes)  # fmt: skip
        blocks = self._blocks = StepBlocks(sizes)  # outputs and scratch: 0, or NaN (scratch_fill)
        self._block, self._ints = blocks.block, blocks.int_block
        for f in StepField:  # the constants start at 0
            if f <= StepField.REFERENCE:
                blocks.field(f)[...] = 0.0
        self._params = blocks.field(StepField.PARAMS)
        self._out = blocks.field(StepField.OUT)
        self._tau = self._out[: self.n]
        #: The int block; the :class:`Flag` slots head it.
        self._ic = self._ints
        self._fill_flags(blocks, kind)
        self._fill_constants(blocks, packed)
        self._derived_rho(blocks)
        self._views = None if self.kinematics_compiled else self.pinocchio_views()

    def _checked(self) -> Callable[[Any, Any, Any], np.ndarray]:
        """``compute`` behind the public call's input checks (``InvalidArgument`` for a wrong shape or value)."""
        compute, n, nq, f64 = self.compute, self.n, self.spec.model.nq, np.dtype(np.float64)
        nonfinite, breakdown = int(Status.NONFINITE_INPUT), int(Status.NONFINITE_TORQUE)

        def checked(t: Any, q: Any, v: Any) -> np.ndarray:
            if type(q) is not np.ndarray or q.dtype is not f64 or q.shape != (nq,):
                q = vector(q, nq, "q")
            if type(v) is not np.ndarray or v.dtype is not f64 or v.shape != (n,):
                v = vector(v, n, "v")
            try:
                tau = compute(time(t), q, v)
            except ZeroDivisionError:
                self._raise_breakdown(t, v, "a division by zero")
            if self.status & nonfinite:
                raise_not_finite(t, q, v)
            if self.status & breakdown:
                self._raise_breakdown(t, v)
            return tau

        return checked

    def _packed_reference(self) -> tuple[int, np.ndarray]:
        reference = self.spec.reference
        kind, constants = reference.packed() if isinstance(reference, PackedReference) else (0, np.zeros(0))
        if kind not in (POSE_KINDS if self.pose else POSITION_KINDS):
            return 0, np.zeros(0)
        return int(kind), np.asarray(constants, float)

    def _python_pieces(self, kind: int) -> dict[str, str]:
        """The pieces that run in Python, by role (empty: everything compiled)."""
        s, out = self.spec, {}
        if not isinstance(s.task, (PositionTask, PoseTask)) or self._data.J.shape[1] != self.n:
            out["task"] = repr(s.task)
        if kind == 0:
            out["reference"] = repr(s.reference)
        if self._phi_kind == PhiKind.GIVEN:
            out["phi"] = repr(s.phi)
        if self._rho_kind == RhoKind.GIVEN:
            out["rho"] = repr(s.rho)
        if self._bounds_kind == BoundsKind.GIVEN:
            out["bounds"] = repr(s.bounds)
        return out

    def _fill_constants(self, blocks: StepBlocks, packed: np.ndarray) -> None:
        """The constant fields of the float block: the :class:`Param` slots, the frame, gravity, payload, armature,
        posture, task metric, bodies, the kinematics' model and the packed reference."""
        s, n = self.spec, self.n
        posture = s.posture
        field = blocks.field
        P = field(StepField.PARAMS)
        P[Param.K], P[Param.ALPHA], P[Param.EPSILON] = s.K, s.alpha, s.epsilon
        for role, form in self._forms.items():  # ρ's, φ's and the bounds' own numbers
            if form is None:
                continue
            for slot, value in form.params.items():
                P[Param(slot)] = float(value)
            for name, values in form.constants.items():
                if name not in _CONSTANT_BLOCKS:
                    raise InvalidArgument(f"`{role}`: no constant block {name!r} (known: {sorted(_CONSTANT_BLOCKS)})")
                target = field(_CONSTANT_BLOCKS[name])
                target.ravel()[:] = np.asarray(values, float).reshape(target.size)
        P[Param.SIGMA0], P[Param.MAX_DAMPING] = s.singular_threshold, s.max_damping
        P[Param.CONTROL_PERIOD], P[Param.MAX_LOOP_GAIN] = s.control_period or 0.0, s.max_loop_gain
        if posture is not None:
            P[Param.POSTURE_KP], P[Param.POSTURE_KD] = posture.stiffness, posture.damping
            q_rest = self._q_rest = np.asarray(posture.q_rest, float)
            if q_rest.size == n:
                field(StepField.Q_REST)[:] = q_rest
        P[Param.ROTATION_SCALE] = s.task.rotation_scale if isinstance(s.task, PoseTask) else 1.0
        P[Param.OSC_KP], P[Param.OSC_KD] = s.osc_kp, s.osc_kd
        P[Param.MIN_SIGMA] = np.inf
        frame = self._model.frames[self._fid]
        if self._joints is not None:
            field(StepField.BODIES).ravel()[:] = body_constants(self._model)
        if self._articulation is not None and self.kinematics_compiled:
            field(StepField.MODEL)[...] = self._articulation[0]
        field(StepField.FRAME_ROTATION)[...] = frame.placement.rotation
        field(StepField.FRAME_TRANSLATION)[:] = frame.placement.translation
        field(StepField.GRAVITY)[:] = self._model.gravity.linear
        armature = np.asarray(self._model.armature, float)
        if armature.size == n:
            field(StepField.ARMATURE)[:] = armature
        if s.task_metric is not None:
            field(StepField.METRIC)[...] = np.asarray(s.task_metric, float)
        field(StepField.REFERENCE)[:] = packed

    def _fill_flags(self, blocks: StepBlocks, kind: int) -> None:
        """The int block's :class:`Flag` slots, task rows, the frame's support mask and the joint table."""
        s, n, m = self.spec, self.n, self.m
        flags = blocks.int_field(StepInt.FLAGS)
        payload = PayloadMode.NONE
        if self._bounds_kind == BoundsKind.PAYLOAD:
            payload = PayloadMode.FORMED if np.any(np.asarray(self._model.armature) != 0.0) else PayloadMode.WOODBURY
        flags[Flag.N], flags[Flag.M], flags[Flag.POSE], flags[Flag.REFERENCE] = n, m, int(self.pose), kind
        flags[Flag.METRIC], flags[Flag.PAYLOAD] = int(s.task_metric is not None), payload
        flags[Flag.KNOWN_DYNAMICS] = int(s.known_dynamics)
        flags[Flag.NULL_SPACE] = int(m < n and s.posture is not None)
        flags[Flag.INERTIA_WEIGHTED] = int(s.posture is not None and s.posture.inertia_weighted)
        flags[Flag.POSTURE_GIVEN] = int(flags[Flag.NULL_SPACE] != 0 and s.model.nq != n)
        flags[Flag.PHI] = self._phi_kind
        flags[Flag.RHO], flags[Flag.BOUNDS], flags[Flag.GAINS] = self._rho_kind, self._bounds_kind, s.gains
        blocks.int_field(StepInt.ROWS)[:] = np.asarray(s.task.rows, dtype=np.int64)
        joint = self._model.frames[self._fid].parentJoint
        flags[Flag.FRAME_JOINT] = joint
        mask = blocks.int_field(StepInt.MASK)
        for j in self._model.supports[joint]:
            start = self._model.idx_vs[j]
            mask[start : start + self._model.nvs[j]] = 1
        if self._joints is not None:
            flags[Flag.BIAS] = 1
            flags[Flag.KINEMATICS] = int(self.kinematics_compiled)
            blocks.int_field(StepInt.JOINTS)[...] = self._joints

    def _derived_rho(self, blocks: StepBlocks) -> None:
        """The compiled derived ρ on the blocks' fields (its constants, scratch and terms; the step's joint state
        for the shares): :attr:`_rho_kernel`, or ``None`` when ρ is of another kind."""
        self._rho_kernel: DerivedRhoKernel | None = None
        if self._rho_kind not in (RhoKind.DERIVED, RhoKind.DERIVED_GENERAL):
            return
        general = self._rho_kind == RhoKind.DERIVED_GENERAL
        rho = self.spec.rho
        assert isinstance(rho, DerivedRho)  # _rho_kind
        field = blocks.field
        buffers = (field(StepField.RHO_CONSTANTS), blocks.int_field(StepInt.RHO_CONSTANTS), field(StepField.RHO_WORK),
                   field(StepField.RHO_TERMS), field(StepField.JOINTS))  # fmt: skip
        k = self._rho_kernel = DerivedRhoKernel(rho, self._data, general=general, buffers=buffers)
        k.ic[I_WRENCH] = int(self._joints is not None)  # the step's bias forces leave each body's wrench
        bounds, U = self._forms["bounds"], rho.uncertainty
        if (general and bounds is not None and self._bounds_kind == BoundsKind.PAYLOAD and rho.payload_max > 0
                and rho.frame_id == self._fid
                and not np.any(np.asarray(self._model.armature) != 0.0)  # the law's Woodbury form (PayloadMode)
                and (bounds.params.get(Param.MASS_LO), bounds.params.get(Param.MASS_HI)) == (U.mass_lo, U.mass_hi)
                and bounds.params.get(Param.PAYLOAD_MASS) == rho.payload_max
                and np.array_equal(np.asarray(bounds.constants.get("payload_offset"), float),
                                   np.asarray(U.payload_offset, float))
                ):  # fmt: skip
            k.ic[I_REUSE_PAYLOAD] = 1  # the law's λ_min(J M_up⁻¹ Jᵀ) is the ρ's λ_up: the step hands it over

    def pinocchio_views(self) -> Any:
        """Flat views of the ``data`` buffers ``pin.crba`` (and ``pin.nonLinearEffects``) fill, for a step that reads
        them (:attr:`kinematics_compiled` false), as one typed list: ``data.M``, ``data.J`` (column by column, as
        Pinocchio stores them), ``data.nle``, then each moving joint's ``oMi`` rotation (column by column) and
        translation, ``v`` and ``a_gf`` (:func:`~robust_ts.kernels.step.copy_data` copies them into the step's
        fields, checking their sizes).

        They are arrays over ``data``'s own memory (checked here; Pinocchio updates it in place and never reallocates
        it while ``self._data`` lives): the step receives them as arrays, never as addresses."""
        data, nb = self._data, self._model.njoints - 1
        buffers: list[Any] = [None] * (DataView.JOINTS + N_JOINT_VIEWS * nb)
        buffers[DataView.M], buffers[DataView.J], buffers[DataView.NLE] = data.M, data.J, data.nle
        for b in range(1, nb + 1):
            o = DataView.JOINTS + N_JOINT_VIEWS * (b - 1)
            buffers[o + JointView.ROTATION] = data.oMi[b].rotation
            buffers[o + JointView.TRANSLATION] = data.oMi[b].translation
            buffers[o + JointView.VELOCITY], buffers[o + JointView.ACCELERATION] = data.v[b].vector, data.a_gf[b].vector
        views = typed.List.empty_list(types.Array(types.float64, 1, "C"))
        for buf in buffers:
            flat = np.asarray(buf).T.reshape(-1)  # column-major buffers: their transposes are C-ordered
            if flat.dtype != np.float64 or not np.shares_memory(flat, buf):
                raise InvalidArgument("the compiled step expects data's buffers column-major float64")
            views.append(flat)
        return views

    @property
    def blocks(self) -> StepBlocks:
        """The step's two blocks (:class:`~robust_ts.kernels.step_layout.StepBlocks`); after a step their dynamics
        fields hold ``M_k``, ``h_k`` and the Jacobians at its state (what the limits layer reads)."""
        return self._blocks

    def mutable_buffers(self) -> list[np.ndarray]:
        """Every array a step writes: the float block (parameters the step keeps, outputs, scratch, and the derived
        ρ's work and terms, which are its fields): what :func:`~robust_ts.control.self_check.verify_step` saves and
        restores."""
        return [self._block]

    def remember(self) -> tuple[Any, ...]:
        """The Python-side state a step changes (last time, status, whether σ was warned about)."""
        return self._t, self.status, self._singular_warned

    def restore(self, state: tuple[Any, ...]) -> None:
        """Undo the steps since :meth:`remember` on the Python side (the buffers are the caller's to restore)."""
        self._t, self.status, self._singular_warned = state

    # ------------------------------------------------------------------ stepping
    def _fused_compute(
        self, checked: Callable[[Any, Any, Any], np.ndarray] | None = None
    ) -> Callable[[Any, Any, Any], np.ndarray]:
        """The hot path as a closure (no attribute lookups): one kernel call (``crba`` before it only for a model
        the kernel's kinematics do not handle, :attr:`kinematics_compiled`, ``nonLinearEffects`` only for one its
        bias forces do not handle, :attr:`bias_compiled`).

        Without ``checked``: the step, no input checks (``compute``). With it (the step behind the full input
        checks): the public call, whose fast path checks nothing itself. The kernel's one signature
        (:func:`~robust_ts.kernels.step.task_step_at`) rejects what is not a float64 vector, the kernel (or
        Pinocchio, where it is called) a ``q`` or ``v`` of the wrong size, by raising; the call then hands its
        arguments to ``checked``, which raises the ``InvalidArgument`` that says what is wrong (or converts, e.g. a
        list, and steps).
        """
        crba, nle, at = pin.crba, pin.nonLinearEffects, self.entry
        model, data, world, tau, params = self._model, self._data, pin.Convention.WORLD, self._tau, self._params
        block, ints = self._block, self._ints  # the kernel finds every field in them through ints' tables
        views = self._views
        phi = self.spec.phi if self._phi_kind == PhiKind.GIVEN else None
        fill = self._fill_reference if "reference" in self.python_pieces else None
        posture = self._posture_difference if self._ic[Flag.POSTURE_GIVEN] else None
        python = phi is not None or fill is not None or posture is not None
        asarray = np.asarray
        # plain ints: `int & IntEnum member` looks the member up every step
        singular, nonfinite, breakdown = int(Status.SINGULAR), int(Status.NONFINITE_INPUT), int(Status.NONFINITE_TORQUE)
        me = self
        bias_in_python, crba_in_python = not self.bias_compiled, not self.kinematics_compiled
        if views is not None:  # data's buffers, read after pin.crba: the entry takes them too
            entry = at

            def with_data(t: float, q: np.ndarray, v: np.ndarray, block: np.ndarray, ints: np.ndarray) -> int:
                return int(entry(t, q, v, block, ints, views))

            at = with_data

        def pieces(t: float, q: np.ndarray) -> None:
            """The step's pieces that run in Python (φ, the reference, ``q_rest ⊖ q``), before the kernel."""
            t = float(t)
            if phi is not None:
                params[Param.PHI] = phi(t)
            if fill is not None:
                fill(t)
            if posture is not None:
                posture(q)

        def compute(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
            """One step, no input checks (hot path); returns the reused τ buffer."""
            me._t = t
            if python:
                pieces(t, q)
            if crba_in_python:
                crba(model, data, q, world)
            if bias_in_python:
                nle(model, data, q, v)
            try:
                status = at(t, q, v, block, ints)
            except TypeError:  # not float64 vectors (no checks here): as float64, if they convert
                status = at(t, asarray(q, float), asarray(v, float), block, ints)
            me.status = status
            if status & singular:
                me._warn_singular(t)
            return tau

        if checked is None:
            return compute
        slow = checked

        def call(t: Any, q: Any, v: Any) -> np.ndarray:
            """``ctrl(t, q, v)``: the step, with the input checks (see above); returns the reused τ buffer."""
            try:
                if python:
                    pieces(t, q)
                if crba_in_python:
                    crba(model, data, q, world)
                if bias_in_python:
                    nle(model, data, q, v)
                status = at(t, q, v, block, ints)
            except Exception:  # not arrays, or a size, dtype or dimension Pinocchio or the signature rejects
                return slow(t, q, v)
            me._t, me.status = t, status
            if status:
                if status & singular:
                    me._warn_singular(t)
                if status & nonfinite:
                    raise_not_finite(t, q, v)
                if status & breakdown:
                    me._raise_breakdown(t, v)
            return tau

        return call

    def _posture_difference(self, q: np.ndarray) -> None:
        """``q_rest ⊖ q`` for the kernel's posture (a configuration space with nq ≠ nv, e.g. continuous joints)."""
        self._blocks.field(StepField.Q_REST)[:] = pin.difference(self._model, q, self._q_rest)

    def _fill_reference(self, t: float) -> None:
        """Evaluate a reference with no compiled form into the kernel's reference buffer."""
        ref = self._out[self.layout.reference :]
        if self.pose:
            X_d, nu_d, acc_d = self.spec.reference(t)
            ref[POSE_REF_P : POSE_REF_P + 3] = X_d.translation
            ref[POSE_REF_R : POSE_REF_R + 9] = np.asarray(X_d.rotation).ravel()
            ref[POSE_REF_NU : POSE_REF_NU + 6] = nu_d
            ref[POSE_REF_ACC : POSE_REF_ACC + 6] = acc_d
        else:
            sample = ref.reshape(3, self.m)
            sample[0], sample[1], sample[2] = self.spec.reference(t)

    def _python_compute(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """A task, ρ or bounds with no compiled form: that piece in Python, the law compiled."""
        s, n, m, params, ic, L = self.spec, self.n, self.m, self._params, self._ic, self.layout
        self._t = t
        phi = float(s.phi(t))  # handed to robust_term directly (the fused step reads Param.PHI)
        terms = s.model.terms_at(q, v, self._fid)
        ts = s.task.state(terms, v, s.reference(t))
        e, de, J, drift = ts.e, ts.de, ts.J, ts.drift
        if s.task_metric is not None:
            S = s.task_metric
            e, de, J, drift = S @ e, S @ de, S @ J, S @ drift
        e, de, J, drift = (np.ascontiguousarray(a, dtype=float) for a in (e, de, J, drift))
        M, h = np.ascontiguousarray(terms.M), np.ascontiguousarray(terms.h)
        out = self._out
        vec = out[L.vector(0) : L.vector(5)]
        vec[:m], vec[m : 2 * m] = e, de
        r, u_r, f = vec[2 * m : 3 * m], vec[3 * m : 4 * m], vec[4 * m :]
        w, wn, spec = np.zeros(m), np.zeros(m), np.zeros(SPEC_SIZE)
        tau0 = np.zeros(n)
        if s.posture is not None and m < n:
            tau0 = np.asarray(s.posture.torque(self._model, q, v, M), float)
        work = np.zeros(operational_space_work_size(n, m))
        task_acceleration(e, de, drift, params, ic, r, w)
        no_payload = ic.copy()  # the payload bound's A̲ comes from PayloadBounds.at_state on this path
        no_payload[Flag.PAYLOAD] = PayloadMode.NONE
        operational_space(M, h, J, tau0, None, 0.0, params, no_payload, w, wn, spec, work)
        lam_min, lam_max = spec[SPEC_LAM_MIN], spec[SPEC_LAM_MAX]
        if self._rho_kind == RhoKind.POLYNOMIAL:
            rho = polynomial_rho(e, de, params)
        else:
            ctx = BoundContext(t, q, v, terms, TaskState(x=ts.x, e=e, de=de, J=J, drift=drift), r.copy(), s.K,
                               s.alpha, lam_min, tau0 if m < n and s.posture is not None else None)  # fmt: skip
            rho = float(s.rho.at(ctx))
        damped_min = lam_min + spec[SPEC_DAMPING] * lam_max
        A_lower_formed = 0.0
        if self._bounds_kind == BoundsKind.PAYLOAD:  # robust_term adds the damping shift, as in the fused step
            A_lower_formed = s.bounds.at_state(q, J, damped_min, lam_max)[1]
        elif self._bounds_kind == BoundsKind.GIVEN:
            params[Param.FIXED_UPPER], params[Param.FIXED_LOWER] = s.bounds.at_state(q, J, damped_min, lam_max)
        scal = out[L.diag : L.diag + len(Diag)]
        robust_term(e, r, rho, phi, spec, A_lower_formed, params, no_payload, u_r, scal)
        joint_torque(J, w, u_r, wn, tau0, ic, f, self._tau)
        self.status = Status.SINGULAR if scal[Diag.SIGMA] < s.singular_threshold else Status.OK
        if not (np.isfinite(t) and np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            self.status |= Status.NONFINITE_INPUT
        elif not np.all(np.isfinite(self._tau)):
            self.status |= Status.NONFINITE_TORQUE
        if self.status & Status.SINGULAR:
            self._warn_singular(t)
        return self._tau

    def _raise_breakdown(self, t: float, v: np.ndarray, cause: str = "an overflow") -> NoReturn:
        """Raise :class:`NumericalBreakdown` for a non-finite τ from a finite ``t, q, v``
        (:attr:`~robust_ts.kernels.abi.Status.NONFINITE_TORQUE`; ``compute``, the simulators' entry, leaves it to
        their divergence checks on the state) or a division by zero in the step."""
        raise NumericalBreakdown(
            f"the control step's torque is not finite at t = {float(t):.6g} s although t, q and v are (max |v| = "
            f"{float(np.max(np.abs(v))):.3g}): {cause} in the law"
        ) from None

    def compiled_step(self, log: DiagnosticsLog) -> CompiledStep | None:
        """The step for the simulator's compiled loop (:class:`~robust_ts.contracts.CompiledStep`), logging into
        ``log``; ``None`` unless every piece of it is compiled (the kernel's own kinematics and bias forces, no φ,
        reference or posture difference in Python)."""
        if not (self.fused and not self.python_pieces and not self._ic[Flag.POSTURE_GIVEN]
                and self.kinematics_compiled and self.bias_compiled):  # fmt: skip
            return None
        singular, failed = int(Status.SINGULAR), int(Status.NONFINITE_INPUT | Status.NONFINITE_TORQUE)

        def report(logged: int, t: float, status: int) -> int:
            log.resize(logged)
            if logged:
                self._t, self.status = t, status
            if status & singular:
                self._warn_singular(t)
            return failed if self._singular_warned else failed | singular

        return CompiledStep(self.entry, self._block, self._ints, log.row, *log.storage(), report)

    def _warn_singular(self, t: float) -> None:
        if self._singular_warned:
            return
        self._singular_warned = True
        sigma = float(self._out[self.layout.diag + Diag.SIGMA])
        warnings.warn(
            f"task Jacobian near singular at t = {t:.4g} s: sigma = {sigma:.3g} < singular_threshold = "
            f"{self.spec.singular_threshold:g}; damping the operational-space inertia",
            SingularityWarning,
            stacklevel=4,
        )

    # ------------------------------------------------------------------ results
    @property
    def min_sigma(self) -> float:
        """The smallest ``σ`` seen so far (``inf`` before the first step)."""
        return float(self._params[Param.MIN_SIGMA])

    @property
    def rho_terms(self) -> dict[str, float]:
        """The terms of a :class:`~robust_ts.uncertainty.rho.DerivedRho` at the last step (A_u, inertia, ξ_c,
        ξ_g, ξ_f + ξ_t, ρ, and ξ_n, β of the general form, keyed as ``DerivedRho.last``); empty for other bounds."""
        if self._rho_kernel is not None and self.fused:
            return self._rho_kernel.last
        return dict(self.spec.rho.last) if isinstance(self.spec.rho, DerivedRho) else {}

    @property
    def last(self) -> ControllerDiagnostics | None:
        """Diagnostics of the last step (fresh arrays), ``None`` before the first."""
        if self._t is None:
            return None
        return diagnostics_from_row(self._t, self._out, self.layout)

    @property
    def task_coordinates_logged(self) -> bool:
        """Whether a step logs the task's own ``x, x_d, e, ė, drift, J`` (the compiled step does)."""
        return self.fused


def diagnostics_from_row(t: float, row: np.ndarray, layout: OutLayout) -> ControllerDiagnostics:
    """A :class:`ControllerDiagnostics` (fresh arrays) from a row of the out buffer."""
    m = layout.m
    vec, s = row[layout.vector(0) : layout.vector(5)], row[layout.diag : layout.diag + len(Diag)]
    return ControllerDiagnostics(
        t=float(t), e=vec[:m].copy(), de=vec[m : 2 * m].copy(), r=vec[2 * m : 3 * m].copy(),
        u_r=vec[3 * m : 4 * m].copy(), f=vec[4 * m :].copy(), tau=row[: layout.n].copy(),
        **{name: float(s[i]) for i, name in enumerate(DIAG_NAMES)},
    )  # fmt: skip


class DiagnosticsLog:
    """The diagnostics of many steps of a :class:`LawEngine`, as rows of one array.

    :func:`~robust_ts.simulation.simulate.simulate` appends one row per control step
    (τ, ``e, ė, r, u_r, f``, the :class:`~robust_ts.kernels.abi.Diag` scalars and, for
    compiled tasks, the task coordinates ``x, x_d, e, ė, drift, J``) instead of building a
    :class:`ControllerDiagnostics` per step. Indexing gives those objects on demand;
    :meth:`column` gives one quantity for all rows.
    """

    def __init__(self, engine: LawEngine, capacity: int) -> None:
        self.layout = engine.layout
        self._row = engine._out[: self.layout.row]
        self._data = np.empty((int(capacity), self.layout.row))
        self._t = np.empty(int(capacity))
        self._count = 0
        self.has_task_coordinates = engine.task_coordinates_logged

    def append(self, t: float) -> None:
        """Copy the engine's last step as row ``len(self)`` (time ``t``)."""
        k = self._count
        self._data[k] = self._row
        self._t[k] = t
        self._count = k + 1

    @property
    def row(self) -> np.ndarray:
        """The engine's out row that :meth:`append` copies (τ first)."""
        return self._row

    def storage(self) -> tuple[np.ndarray, np.ndarray]:
        """The rows and times to the log's capacity, for a compiled writer (then :meth:`resize`)."""
        return self._data, self._t

    def resize(self, count: int) -> None:
        """The log holds its first ``count`` rows (written through :meth:`storage`)."""
        if not 0 <= count <= self._data.shape[0]:
            raise ValueError(f"a log of capacity {self._data.shape[0]} cannot hold {count} rows")
        self._count = int(count)

    def take(self, index: Any) -> DiagnosticsLog:
        """The rows ``index`` (an integer array or slice) as a new log."""
        out = object.__new__(DiagnosticsLog)
        out.layout, out._row, out.has_task_coordinates = self.layout, self._row, self.has_task_coordinates
        out._data = self._data[: self._count][index]
        out._t = self._t[: self._count][index]
        out._count = out._data.shape[0]
        return out

    def __len__(self) -> int:
        return self._count

    def __getitem__(self, i: Any) -> Any:
        if isinstance(i, slice):
            return self.take(i)
        if not -self._count <= i < self._count:
            raise IndexError(f"row {i} of a log of {self._count}")
        return diagnostics_from_row(self._t[i], self._data[i], self.layout)

    def column(self, name: str) -> np.ndarray:
        """One quantity for every row: ``"t"``, ``"tau"``, ``"e"``, ``"de"``, ``"r"``, ``"u_r"``, ``"f"``, a name
        of :data:`~robust_ts.kernels.abi.DIAG_NAMES`, or the task's ``"x"``, ``"x_des"``, ``"task_e"``,
        ``"task_de"``, ``"task_drift"`` and ``"task_J"`` (rows × m × n) before the task metric."""
        L, d = self.layout, self._data[: self._count]
        if name == "t":
            return self._t[: self._count]
        if name == "tau":
            return d[:, : L.n]
        if name == "task_J":
            return d[:, L.task_J : L.task_J + L.m * L.n].reshape(-1, L.m, L.n)
        controller = ("e", "de", "r", "u_r", "f")
        task = ("x", "x_des", "task_e", "task_de", "task_drift")
        if name in controller:
            start = L.vector(controller.index(name))
        elif name in task:
            start = L.task(task.index(name))
        elif name in DIAG_NAMES:
            return d[:, L.diag + DIAG_NAMES.index(name)]
        else:
            raise KeyError(f"no column {name!r}")
        return d[:, start : start + L.m]


__all__ = ["DiagnosticsLog", "LawEngine", "LawSpec", "PythonPathWarning"]
