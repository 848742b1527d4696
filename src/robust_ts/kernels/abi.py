r"""The control kernel's interface, named once: parameter slots, flags, the joint table, and the output layout.

A controller hands the kernel two blocks it allocates once, at construction, from their layouts
(:mod:`~robust_ts.kernels.step_layout`: every field, its shape and its place, declared once):

- the float ``block``: the parameters :class:`Param`, the constants (frame placement, gravity, payload
  offset, armature, posture, task metric, the bodies, the packed reference), the outputs ``out`` (laid out by
  :class:`OutLayout`), the joint state (:data:`JOINT_ROW`), ``M_k``, ``h_k``, the joint Jacobians and the scratch;
- the int ``ints``: the flags :class:`Flag` (sizes and the kind of each piece), the two blocks' field tables, the
  task rows (m), the frame's support mask (n) and the joint table (:class:`JointColumn`).

:class:`OutLayout` is what the Python side and :class:`~robust_ts.control.engine.DiagnosticsLog` read ``out``
with. The kernels index these arrays only through these names (numba compiles ``IntEnum`` members to constants):
no literal index anywhere, no memory address, and no boolean travels as a float.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

from numba import njit

from robust_ts.kernels.layout import Layout, LayoutError


class Param(IntEnum):
    """Float slots of the step's parameters (the field :attr:`~robust_ts.kernels.step_layout.StepField.PARAMS`)."""

    K = 0  #: position gain K [1/s²]
    ALPHA = 1  #: α [1/s]
    EPSILON = 2  #: ε of Eq. 42
    PHI = 3  #: φ(t), written per step when φ is evaluated in Python (:attr:`PhiKind.GIVEN`)
    RHO_C0 = 4  #: ρ = c0 + c1‖Z‖ + c2‖Z‖² (:attr:`RhoKind.POLYNOMIAL`)
    RHO_C1 = 5
    RHO_C2 = 6
    MASS_LO = 7  #: mass-factor interval [lo, hi] of the inertia bounds
    MASS_HI = 8
    SIGMA0 = 9  #: singular_threshold σ₀
    MAX_DAMPING = 10  #: δ_max
    CONTROL_PERIOD = 11  #: dt of the sampled-data guard (0: off)
    MAX_LOOP_GAIN = 12  #: g of the guard
    FIXED_UPPER = 13  #: Ā of :attr:`BoundsKind.FIXED`, or given per step (:attr:`BoundsKind.GIVEN`)
    FIXED_LOWER = 14  #: A̲ likewise
    POSTURE_KP = 15  #: posture stiffness
    POSTURE_KD = 16  #: posture damping
    PAYLOAD_MASS = 17  #: the payload bound's largest mass [kg]
    ROTATION_SCALE = 18  #: L of a pose task [m/rad]
    PHI_SCALE = 19  #: φ = max(a e^{−bt}, φ_min) (:attr:`PhiKind.EXPONENTIAL_DECAY`)
    PHI_RATE = 20
    PHI_FLOOR = 21
    OSC_KP = 22  #: K_p, K_d of the operational-space baseline (:attr:`Gains.OSC`)
    OSC_KD = 23
    RHO = 24  #: ρ given per step (:attr:`RhoKind.GIVEN`)
    MIN_SIGMA = 25  #: state kept by the kernel: the smallest σ so far (∞ at construction)


#: Number of :class:`Param` slots.
N_PARAMS = len(Param)


class Flag(IntEnum):
    """Integer slots at the head of the step's ``ints`` (the field :attr:`~robust_ts.kernels.step_layout.StepInt.FLAGS`,
    which starts it)."""

    N = 0  #: nv
    M = 1  #: task dimension m
    POSE = 2  #: 1: SE(3) pose task, 0: position task
    REFERENCE = 3  #: packed reference kind (0: the caller writes the reference buffer)
    METRIC = 4  #: 1: the task metric S is applied
    PAYLOAD = 5  #: :class:`PayloadMode`
    KNOWN_DYNAMICS = 6  #: 1: Λ_k, μ_k of the known model; 0: the paper's Λ_k = I, μ_k = 0
    NULL_SPACE = 7  #: 1: the posture acts in the null space (m < n)
    INERTIA_WEIGHTED = 8  #: 1: τ₀ = M_k (K_p Δq − K_d q̇)
    PHI = 9  #: :class:`PhiKind`
    RHO = 10  #: :class:`RhoKind`
    BOUNDS = 11  #: :class:`BoundsKind`
    GAINS = 12  #: :class:`Gains`
    POSTURE_GIVEN = 13  #: 1: the caller writes the posture error ``q_rest ⊖ q`` where ``q_rest`` is (nq ≠ nv)
    #: 1: the step computes ``h_k`` and the joints' motions itself (:mod:`~robust_ts.kernels.rnea`); 0: it copies
    #: ``data.nle``, ``data.v`` and ``data.a_gf`` (filled by ``pin.nonLinearEffects``)
    BIAS = 14
    FRAME_JOINT = 15  #: the frame's parent joint (1 … nb)
    #: 1: the step computes the joint placements, ``J`` and ``M`` itself (:mod:`~robust_ts.kernels.kinematics`,
    #: from the model field) instead of copying ``data.oMi``, ``data.J`` and ``data.M`` after ``pin.crba``; needs
    #: :attr:`BIAS` and joints the compiled passes know
    KINEMATICS = 16


#: Number of :class:`Flag` slots; the field tables, the task rows (m), the support mask (n) and the joint table
#: (:class:`JointColumn`, read with :attr:`Flag.BIAS` only) follow (:mod:`~robust_ts.kernels.step_layout`).
N_FLAGS = len(Flag)


class JointColumn(IntEnum):
    """Columns of the joint table the compiled bias forces and kinematics read
    (:func:`~robust_ts.kernels.rnea.bias_forces`, :func:`~robust_ts.kernels.kinematics.joint_space_inertia`)."""

    PARENT = 0  #: the parent joint (0: the universe)
    VELOCITY = 1  #: the joint's velocity index
    KIND = 2  #: its :class:`JointKind` (read with :attr:`Flag.KINEMATICS` only)
    CONFIG = 3  #: its first index in q
    UNBOUNDED = 4  #: 1: a continuous joint, whose q holds ``(cos θ, sin θ)``; 0: q holds the angle or offset


N_JOINT_COLUMNS = len(JointColumn)

#: A joint's row of the step's joint state (one row per moving joint, :attr:`~robust_ts.kernels.step_layout.
#: StepField.JOINTS`): its placement ``⁰M_i = (R_i, p_i)`` (what ``data.oMi[i]`` holds; ``R_i`` row-major), written by
#: the step's kinematics (:func:`~robust_ts.kernels.kinematics.joint_space_inertia`) or copied from ``data`` after
#: ``pin.crba``; its local velocity and acceleration with gravity (``data.v[i]``, ``data.a_gf[i]``, linear first) and
#: its body's own wrench ``I a_gf + v ×* (I v)`` in the world frame at its origin (force first), written by the bias
#: forces (:func:`~robust_ts.kernels.rnea.bias_forces`) or copied from ``data`` after ``pin.nonLinearEffects`` (no
#: wrench then). The derived ρ's body shares read the same rows.
JOINT_ROW = Layout(
    "joint state row",
    [("rotation", (3, 3)), ("translation", 3), ("velocity", 6), ("acceleration", 6), ("wrench", 6)],
)


class JointState(IntEnum):
    """Offsets in a joint's row of the joint state (:data:`JOINT_ROW`'s fields, checked at import)."""

    ROTATION = 0  #: ``R_i`` (3 × 3, row-major)
    TRANSLATION = 9  #: ``p_i``
    VELOCITY = 12  #: ``data.v[i]`` (local, linear first): 6 floats
    ACCELERATION = 18  #: ``data.a_gf[i]``: 6 floats
    WRENCH = 24  #: the body's own wrench (world frame, at its origin, force first): 6 floats


def _check_offsets(enum: type[IntEnum], layout: Layout) -> None:
    """An ``IntEnum`` that names a row's offsets for compiled code agrees with the row's declared layout."""
    if [layout.offset(f.name.lower()) for f in enum] != [int(f) for f in enum]:  # pragma: no cover - import time
        raise ImportError(f"robust_ts.kernels.abi: {enum.__name__} and the layout {layout.name!r} disagree")


_check_offsets(JointState, JOINT_ROW)
#: Floats per joint of the joint state.
JOINT_STATE_WIDTH = JOINT_ROW.size
#: One body's constants of the bias forces and the derived ρ: mass, lever ``c`` (the COM in the joint frame) and the
#: rotational inertia about the COM (3 × 3, row-major); :data:`~robust_ts.kernels.body_shares.BODY_MASS` … read it.
BODY_ROW = Layout("body constants", [("mass", 1), ("lever", 3), ("inertia", (3, 3))])
#: Floats per body of those constants.
BODY_CONSTANTS = BODY_ROW.size


class PayloadMode(IntEnum):
    """How the payload bound's ``A̲ = λ_min(J M_up⁻¹ Jᵀ)`` is formed."""

    NONE = 0
    WOODBURY = 1  #: from the factor of M_k (no rotor armature)
    FORMED = 2  #: M_up formed and factorised (rotor armature)


class PhiKind(IntEnum):
    GIVEN = 0  #: φ(t) evaluated in Python, written to :attr:`Param.PHI`
    EXPONENTIAL_DECAY = 1
    USER = 2  #: a user's compiled ``φ(t)``, called by the step (:mod:`~robust_ts.kernels.pieces`)


class RhoKind(IntEnum):
    GIVEN = 0  #: ρ evaluated by the caller, written to :attr:`Param.RHO`
    POLYNOMIAL = 1
    DERIVED = 2  #: Eq. 26–27 from the uncertainty set (:class:`~robust_ts.uncertainty.rho.DerivedRho`, m = n)
    DERIVED_GENERAL = 3  #: the same bound for m ≤ n and an unknown payload (``DerivedRho.general_terms``)
    USER = 4  #: a user's compiled ``ρ(Z, t)``, ``Z = [e; ė]``, called by the step (:mod:`~robust_ts.kernels.pieces`)


class BoundsKind(IntEnum):
    GIVEN = 0  #: (Ā, A̲) evaluated by the caller, written to FIXED_UPPER / FIXED_LOWER
    MASS_INTERVAL = 1
    PAYLOAD = 2
    FIXED = 3


class Gains(IntEnum):
    """The task-space acceleration ``w`` the law feeds through Λ_k."""

    ROBUST = 0  #: ẍ_d − J̇q̇ + αė + Ke + αr (Eq. 18)
    OSC = 1  #: ẍ_d − J̇q̇ + K_d ė + K_p e (operational-space baseline)


class Status(IntEnum):
    """Bits of the value :func:`~robust_ts.kernels.step.task_step` returns."""

    OK = 0
    NONFINITE_INPUT = 1  #: t, q or v is not finite (the step is computed anyway; the caller raises)
    SINGULAR = 2  #: σ < σ₀: the operational-space inertia was damped
    #: τ is not finite from a finite t, q, v (an overflow); ``ctrl(t, q, v)`` raises
    NONFINITE_TORQUE = 4


class Diag(IntEnum):
    """Scalar diagnostics of one step, in ``out`` at :attr:`OutLayout.diag`."""

    RHO = 0
    PHI = 1
    A_UPPER = 2
    A_LOWER = 3
    V = 4
    GAIN = 5
    SIGMA = 6
    DAMPING = 7


#: :class:`Diag` as the fields of :class:`~robust_ts.control.diagnostics.ControllerDiagnostics`.
DIAG_NAMES = ("rho", "phi", "A_upper", "A_lower", "V", "gain", "sigma", "damping")
if [d.name for d in Diag] != [name.upper() for name in DIAG_NAMES]:  # pragma: no cover - import-time consistency
    raise ImportError("robust_ts.kernels.abi: Diag and DIAG_NAMES disagree")
N_DIAG = len(Diag)


@njit(cache=True)
def out_offsets(n: int, m: int) -> tuple[int, int, int, int, int]:  # pragma: no cover - compiled
    """Offsets in ``out`` of ``e`` (then ``ė, r, u_r, f``), the diagnostics, the task's ``x`` (then ``x_d, e,
    ė, drift``), its Jacobian and the reference buffer: ``[τ (n) | e, ė, r, u_r, f (m each) | diagnostics |
    x, x_d, e, ė, drift (m each, before the task metric) | J (m × n) | reference]``."""
    diag = n + 5 * m
    task = diag + N_DIAG
    task_J = task + 5 * m
    return n, diag, task, task_J, task_J + m * n


class DataView(IntEnum):
    """The list of views of Pinocchio's ``data`` a step takes on the ``dynamics="pinocchio"`` path
    (:func:`~robust_ts.kernels.step.copy_data`): ``data.M``, ``data.J``, ``data.nle``, then :class:`JointView` for
    each moving joint."""

    M = 0
    J = 1
    NLE = 2
    JOINTS = 3  #: the first joint's first view


class JointView(IntEnum):
    """A moving joint's views in a :class:`DataView` list: ``oMi``'s rotation and translation, ``v``, ``a_gf``."""

    ROTATION = 0
    TRANSLATION = 1
    VELOCITY = 2
    ACCELERATION = 3


#: Views per moving joint.
N_JOINT_VIEWS = len(JointView)

#: The pose reference buffer: ``p_d`` (3), ``R_d`` (3 × 3, row-major), ``ν_d`` (6), ``a_d`` (6).
POSE_REFERENCE_LAYOUT = Layout("pose reference", [("p", 3), ("rotation", (3, 3)), ("nu", 6), ("acc", 6)])
POSE_REF_P, POSE_REF_R, POSE_REF_NU, POSE_REF_ACC = (
    POSE_REFERENCE_LAYOUT.offset(k) for k in POSE_REFERENCE_LAYOUT.fields
)
#: The step's m-vectors after τ, ``e, ė, r, u_r, f`` (in :func:`out_offsets`' order), and the task's, before the metric.
OUT_VECTORS = ("e", "e_dot", "r", "u_r", "f")
OUT_TASK_VECTORS = ("x", "x_d", "task_e", "task_e_dot", "drift")


def out_layout(n: int, m: int, pose: bool) -> Layout:
    """The outputs ``out``: ``[τ (n) | e, ė, r, u_r, f (m each) | diagnostics | x, x_d, e, ė, drift (m each, before
    the task metric) | J (m × n) | reference (the pose reference buffer, or ``[x_d; ẋ_d; ẍ_d]``, 3m)]``."""
    return Layout(
        "step outputs",
        [("tau", n), *((k, m) for k in OUT_VECTORS), ("diag", N_DIAG), *((k, m) for k in OUT_TASK_VECTORS),
         ("task_j", (m, n)), ("reference", POSE_REFERENCE_LAYOUT.size if pose else 3 * m)],
    )  # fmt: skip


@dataclass(frozen=True)
class OutLayout:
    """:func:`out_layout` for the Python side, checked against :func:`out_offsets` (which compiled code computes the
    same offsets with) at construction: a disagreement is a :class:`~robust_ts.kernels.layout.LayoutError`.

    A step's *row* (what a :class:`~robust_ts.control.engine.DiagnosticsLog` keeps) is ``out[:row]``.
    """

    n: int
    m: int
    pose: bool

    def __post_init__(self) -> None:
        layout = out_layout(self.n, self.m, self.pose)
        declared = tuple(layout.offset(k) for k in ("e", "diag", "x", "task_j", "reference"))
        if tuple(int(o) for o in out_offsets(self.n, self.m)) != declared:
            raise LayoutError(f"out_offsets({self.n}, {self.m}) disagrees with out_layout: {declared}")
        object.__setattr__(self, "fields", layout)

    #: The declared layout (set at construction).
    fields: Layout = field(init=False, repr=False, compare=False)

    def vector(self, k: int) -> int:
        """Offset of the k-th m-vector ``e, ė, r, u_r, f`` (k = 0..4; 5: the end of the last), consecutive fields."""
        return self.fields.offset(OUT_VECTORS[0]) + k * self.m

    @property
    def diag(self) -> int:
        return self.fields.offset("diag")

    def task(self, k: int) -> int:
        """Offset of the task's k-th m-vector ``x, x_d, e, ė, drift`` (k = 0..4; 5: the end of the last)."""
        return self.fields.offset(OUT_TASK_VECTORS[0]) + k * self.m

    @property
    def task_J(self) -> int:
        return self.fields.offset("task_j")

    @property
    def reference(self) -> int:
        return self.fields.offset("reference")

    @property
    def row(self) -> int:
        """Length of a logged row (everything before the reference buffer)."""
        return self.reference

    @property
    def size(self) -> int:
        return self.fields.size


class RK4Row(IntEnum):
    """Rows of the RK4 state block ``X`` of :func:`~robust_ts.kernels.plant.rk4_stage` (one per joint column)."""

    DELTA = 0  #: position state (q itself when nq = nv)
    V = 1  #: velocity
    Q_STAGE = 2  #: the stage's position, then velocity: aba's inputs
    V_STAGE = 3
    NET = 4  #: the stage's net torque τ − F_d v − f_s tanh(v/w) − T_d: aba's torque
    TAU = 5  #: the held τ
    SUM_V = 6  #: v₁ + 2v₂ + 2v₃ + v₄ so far
    SUM_A = 7  #: a₁ + 2a₂ + 2a₃ + a₄ so far
    VISCOUS = 8  #: F_d per joint
    COULOMB = 9  #: f_s per joint
    TD_START = 10  #: T_d at t, t + h/2, t + h (a constant, or a Python function's values)
    TD_MID = 11
    TD_END = 12
    TD_OFFSET = 13  #: a SinusoidalDisturbance c + a sin(ω t + ψ), evaluated in the stage
    TD_AMPLITUDE = 14
    TD_OMEGA = 15
    TD_PHASE = 16
    CONSTANTS = 17  #: the columns of :class:`RK4Constant`
    ACC = 18  #: the compiled articulated-body pass's q̈ (the stage's acceleration on that path)


#: Rows of the RK4 state block.
N_RK4_ROWS = len(RK4Row)


class RK4Constant(IntEnum):
    """Columns of the row :attr:`RK4Row.CONSTANTS` (the block has at least 4 columns)."""

    T = 0  #: time at the substep's start [s]
    H = 1  #: substep length [s]
    WIDTH = 2  #: the Coulomb term's smoothing width w [rad/s]
    GRAVITY = 3  #: the model's gravity g (3 columns: 3, 4, 5) [m/s²], for the compiled articulated-body pass


#: The constants row, declared: :class:`RK4Constant` is checked against it (gravity takes three columns).
RK4_CONSTANTS_ROW = Layout("rk4 constants row", [("t", 1), ("h", 1), ("width", 1), ("gravity", 3)])
_check_offsets(RK4Constant, RK4_CONSTANTS_ROW)
#: Columns the constants row needs.
N_RK4_CONSTANTS = RK4_CONSTANTS_ROW.size


class RK4Int(IntEnum):
    """Slots of the int64 field :attr:`RK4Field.SIZES` of an RK4 plant's block
    (:func:`~robust_ts.kernels.plant.rk4_layout`)."""

    N = 0  #: nv
    SINUSOID = 1  #: 1: T_d from the sinusoid rows, 0: from TD_START/MID/END
    #: 1: the state row ``DELTA`` holds joint angles and the configuration (nq ≠ nv: continuous joints,
    #: ``q = (cos θ, sin θ)``) lives in the field :attr:`RK4Field.CONFIG`; 0: ``DELTA`` is the configuration itself
    CONFIG = 2


#: Slots of the RK4 ``sizes`` field.
N_RK4_INTS = len(RK4Int)


class RK4Field(IntEnum):
    """Fields of an RK4 plant's one float64 block, in :func:`~robust_ts.kernels.plant.rk4_layout`'s order (its
    table's rows). A field marked int64 holds int64 words, read through the block's int64 view; every shape is
    declared once, there, and the compiled stage slices each field by the table (bounds checked)."""

    #: int64 ``(N_RK4_FIELDS, 3)``: every field's offset, rows, cols (:meth:`~robust_ts.kernels.layout.Layout.table`);
    #: the first field, so that the kernel finds it at 0
    TABLE = 0
    SIZES = 1  #: int64 ``(N_RK4_INTS,)``: :class:`RK4Int`
    X = 2  #: the state ``(N_RK4_ROWS, max(nv, N_RK4_CONSTANTS))``: :class:`RK4Row`
    BODY = 3  #: ``(bodies, N_BODY_COLUMNS)``: the compiled articulated-body pass's model (0 rows: ``pin.aba``)
    BODY_INT = 4  #: int64 ``(bodies, N_BODY_INTS)``: its :class:`BodyInt` columns
    BODY_WORK = 5  #: ``(bodies, N_BODY_WORK)``: its workspace
    #: ``(2, nq)`` with :attr:`RK4Int.CONFIG`, else ``(2, 0)``: row 0 ``q`` (the caller reads and writes it), row 1
    #: the ``q`` the last substep wrote (a row 0 that differs from it was written by the caller)
    CONFIG = 6
    #: int64 ``(nv, 2)`` with :attr:`RK4Int.CONFIG`, else ``(0, 2)``: per velocity index its ``idx_q``, 1 if continuous
    CONFIG_MAP = 7


#: Fields of an RK4 plant's block (rows of its table).
N_RK4_FIELDS = len(RK4Field)


class JointKind(IntEnum):
    """The joints the compiled articulated-body pass knows (1-DoF: ``nv = 1``), along a unit axis ``a``."""

    #: rotation by q about ``a``: Pinocchio's RX, RY, RZ, RevoluteUnaligned; also the continuous (unbounded)
    #: RUBX, RUBY, RUBZ, whose angle θ the RK4 state holds (``q = (cos θ, sin θ)``)
    REVOLUTE = 0
    PRISMATIC = 1  #: translation by q along ``a``: PX, PY, PZ, PrismaticUnaligned


class BodyColumn(IntEnum):
    """Columns of the model block of :func:`~robust_ts.kernels.aba.articulated_body_acceleration` (row ``i``:
    Pinocchio's joint ``i + 1``): its placement ``(R_λi, p_λi)`` in the parent joint's frame with the joint's
    motion folded in, its axis, body inertia and armature.

    A revolute joint's frame in its parent's is ``R_λi exp(q [a]×) = B₂ + cos q B₀ + sin q B₁`` (Rodrigues)
    with the constants ``B₀ = R_λi (I − a aᵀ)``, ``B₁ = R_λi [a]×``, ``B₂ = R_λi a aᵀ``; a prismatic joint's is
    ``(R_λi, p_λi + q R_λi a)`` (``B₀ = R_λi``)."""

    B0 = 0  #: ``R_λi (I − a aᵀ)``, or ``R_λi`` for a prismatic joint (9, row-major)
    B1 = 9  #: ``R_λi [a]×`` (9)
    B2 = 18  #: ``R_λi a aᵀ`` (9)
    P = 27  #: placement translation ``p_λi`` (3)
    PARENT_AXIS = 30  #: ``R_λi a``: the axis in the parent joint's frame (3)
    MASS = 33  #: body mass m [kg]
    LEVER = 34  #: centre of mass c in the joint frame (3) [m]
    INERTIA = 37  #: rotational inertia about the centre of mass, in the joint frame (9, row-major) [kg m²]
    ARMATURE = 46  #: rotor armature added to the joint's articulated inertia D [kg m²]


#: A row of the articulated-body model block, declared: :class:`BodyColumn` is checked against it.
BODY_COLUMNS_ROW = Layout(
    "articulated-body model row",
    [("b0", (3, 3)), ("b1", (3, 3)), ("b2", (3, 3)), ("p", 3), ("parent_axis", 3), ("mass", 1), ("lever", 3),
     ("inertia", (3, 3)), ("armature", 1)],
)  # fmt: skip
_check_offsets(BodyColumn, BODY_COLUMNS_ROW)
#: Columns of the articulated-body model block.
N_BODY_COLUMNS = BODY_COLUMNS_ROW.size


class BodyInt(IntEnum):
    """Int columns of the articulated-body model (one row per joint)."""

    PARENT = 0  #: row of the parent joint, −1 for the base
    KIND = 1  #: :class:`JointKind`
    IDX_V = 2  #: the joint's index in q and v


#: Int columns of the articulated-body model.
N_BODY_INTS = len(BodyInt)


class BodyWork(IntEnum):
    """Columns of the articulated-body workspace (one row per joint): world-frame quantities at the origin,
    spatial vectors as (linear, angular)."""

    R = 0  #: the joint frame's rotation ``R_i`` (9, row-major)
    P = 9  #: its origin ``p_i`` (3)
    S = 12  #: the motion subspace ``S_i`` (6)
    V = 18  #: the body's spatial velocity ``v_i`` (6)
    C = 24  #: the bias acceleration ``c_i = v_i × S_i q̇_i`` (6)
    IA = 30  #: the articulated inertia ``I^A_i`` (36, row-major)
    PA = 66  #: the articulated bias force ``p^A_i`` (6)
    U = 72  #: ``U_i = I^A_i S_i`` (6)
    D_INV = 78  #: ``1 / D_i``, ``D_i = S_iᵀ U_i + armature``
    U_BIAS = 79  #: ``u_i = τ_i − S_iᵀ p^A_i``
    A = 80  #: the body's spatial acceleration ``a_i`` (6)


#: A row of the articulated-body workspace, declared: :class:`BodyWork` is checked against it.
BODY_WORK_ROW = Layout(
    "articulated-body workspace row",
    [("r", (3, 3)), ("p", 3), ("s", 6), ("v", 6), ("c", 6), ("ia", (6, 6)), ("pa", 6), ("u", 6), ("d_inv", 1),
     ("u_bias", 1), ("a", 6)],
)  # fmt: skip
_check_offsets(BodyWork, BODY_WORK_ROW)
#: Columns of the articulated-body workspace.
N_BODY_WORK = BODY_WORK_ROW.size
