r"""The control step's two blocks, declared once: every field, its shape, and so its place and the blocks' sizes.

A :class:`~robust_ts.control.engine.LawEngine` allocates the step's float ``block`` from :func:`float_layout` and its
int ``ints`` from :func:`int_layout` (:class:`~robust_ts.kernels.layout.Layout`: offsets are the running sums of
the shapes), writes both field tables into ``ints`` and checks both blocks (:meth:`StepBlocks.check`); the compiled
step (:func:`~robust_ts.kernels.step.task_step`) finds every field through those tables (:func:`float_table`,
:func:`int_table`, then :func:`~robust_ts.kernels.layout.field_vector` and
:func:`~robust_ts.kernels.layout.field_matrix`, bounds checked), so that the sizes the engine allocates and the
slices the step reads are the same numbers. No address travels: the step receives the two arrays.

The float fields, in :class:`StepField` order: the constants (parameters, frame placement, gravity, payload
offset, armature, posture, task metric, the bodies, the kinematics' model, the packed reference), the outputs
(:class:`~robust_ts.kernels.abi.OutLayout`), the dynamics the step computes or copies from ``data`` (the joint
state, :data:`~robust_ts.kernels.abi.JOINT_ROW`; ``M_k``, ``h_k``, the world joint Jacobians), the scratch of each
piece, and the derived ρ's constants, scratch and terms.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numba import njit

from robust_ts.kernels.abi import (
    BODY_CONSTANTS,
    JOINT_STATE_WIDTH,
    N_BODY_COLUMNS,
    N_FLAGS,
    N_JOINT_COLUMNS,
    N_PARAMS,
    OutLayout,
)
from robust_ts.kernels.body_shares import OUT_SIZE
from robust_ts.kernels.kinematics import WORK_WIDTH
from robust_ts.kernels.law import SPEC_SIZE, operational_space_work_size, payload_lower_bound_work_size
from robust_ts.kernels.layout import Layout, LayoutError, scratch_fill
from robust_ts.kernels.pointers import matrix_view
from robust_ts.kernels.rnea import rnea_work_size
from robust_ts.kernels.tasks import POSE_SCRATCH_SIZE

__all__ = ["StepBlocks", "StepField", "StepInt", "StepSizes", "float_layout", "float_table", "int_layout",
           "int_table"]  # fmt: skip


class StepField(IntEnum):
    """The float block's fields, in order (a field's name is its member's, lower-cased)."""

    PARAMS = 0  #: :class:`~robust_ts.kernels.abi.Param`
    FRAME_ROTATION = 1  #: the frame's placement in its parent joint: ``R_if`` (3 × 3, row-major) ...
    FRAME_TRANSLATION = 2  #: ... and ``p_if``
    GRAVITY = 3  #: the model's gravity (world frame)
    PAYLOAD_OFFSET = 4  #: the payload bound's point in the frame
    ARMATURE = 5  #: rotor armature (n)
    Q_REST = 6  #: the posture's ``q_rest`` (or ``q_rest ⊖ q``, written per step, :attr:`Flag.POSTURE_GIVEN`)
    METRIC = 7  #: the task metric S (m × m)
    BODIES = 8  #: the bias forces' bodies (nb × BODY_CONSTANTS; none without :attr:`Flag.BIAS`)
    MODEL = 9  #: the kinematics' model (nb × N_BODY_COLUMNS, :class:`BodyColumn`; none without KINEMATICS)
    REFERENCE = 10  #: the packed reference's constants
    OUT = 11  #: the outputs (:class:`~robust_ts.kernels.abi.OutLayout`)
    JOINTS = 12  #: the joint state (nb × JOINT_STATE_WIDTH, :data:`~robust_ts.kernels.abi.JOINT_ROW`)
    MASS_MATRIX = 13  #: ``M_k`` (n × n, both triangles)
    BIAS_FORCES = 14  #: ``h_k`` (n)
    #: the world joint Jacobians ``data.J`` stored column by column (n × 6: joint ``k``'s column is row ``k``, as
    #: Pinocchio keeps it); the kernels read its transpose, a 6 × n column-major view
    JACOBIANS = 15
    PASSES = 16  #: the kinematics' and bias forces' scratch (nb × WORK_WIDTH; none without BIAS)
    FRAME_JACOBIAN = 17  #: the frame's ``LOCAL_WORLD_ALIGNED`` Jacobian (6 × n)
    TASK_JACOBIAN = 18  #: the law's ``J`` after the task metric (m × n)
    TASK_ERROR = 19  #: the law's ``e`` (m) ...
    TASK_RATE = 20  #: ... ``ė`` ...
    TASK_DRIFT = 21  #: ... and ``ẍ_d − J̇q̇``
    TASK_SCRATCH = 22  #: the pose error's scratch
    PLACEMENT_ROTATION = 23  #: the frame's world placement: ``R`` (3 × 3) ...
    PLACEMENT_TRANSLATION = 24  #: ... and ``p``
    FRAME_ACCELERATION = 25  #: its classical acceleration (6)
    POSTURE_TORQUE = 26  #: ``τ₀`` (n)
    PAYLOAD_JACOBIAN = 27  #: the payload point's Jacobian ``J_c`` (3 × n)
    ACCELERATION = 28  #: the task acceleration ``w`` (m) ...
    NULL_ACCELERATION = 29  #: ... and the posture's ``w_n``
    SPEC = 30  #: the law's spectrum and damping (:data:`~robust_ts.kernels.law.SPEC_SIZE`)
    LAW = 31  #: the law's scratch (the operational space, or the payload bound's)
    RHO_CONSTANTS = 32  #: the derived ρ's float constants (none without a derived ρ)
    RHO_WORK = 33  #: its scratch
    RHO_TERMS = 34  #: its terms (:data:`~robust_ts.kernels.body_shares.OUT_SIZE`)


class StepInt(IntEnum):
    """The int block's fields, in order; :attr:`FLAGS` first, then the two field tables (at the fixed offset
    :data:`TABLES`, where the compiled step finds them)."""

    FLAGS = 0  #: :class:`~robust_ts.kernels.abi.Flag`
    FLOAT_TABLE = 1  #: the float block's :meth:`~robust_ts.kernels.layout.Layout.table` (len(StepField) × 3)
    INT_TABLE = 2  #: this block's own (len(StepInt) × 3)
    ROWS = 3  #: the task rows (m)
    MASK = 4  #: the frame's support mask (n)
    JOINTS = 5  #: the joint table (nb × N_JOINT_COLUMNS; none without :attr:`Flag.BIAS`)
    RHO_CONSTANTS = 6  #: the derived ρ's int constants (none without a derived ρ)


N_STEP_FIELDS, N_STEP_INTS = len(StepField), len(StepInt)
#: Where the field tables start in ``ints``: right after the flags.
TABLES = N_FLAGS


@dataclass(frozen=True)
class StepSizes:
    """What the blocks' shapes depend on.

    Attributes:
        n, m, nb: ``nv``, the task dimension and the moving joints.
        pose: A pose task (its reference buffer holds 24 floats, a position task's 3m).
        bias, kinematics: The step's own bias forces and kinematics (:attr:`Flag.BIAS`, :attr:`Flag.KINEMATICS`).
        reference: Floats of the packed reference's constants.
        rho_constants, rho_ints, rho_work: The derived ρ's sizes (0 without one).
    """

    n: int
    m: int
    nb: int
    pose: bool
    bias: bool
    kinematics: bool
    reference: int = 0
    rho_constants: int = 0
    rho_ints: int = 0
    rho_work: int = 0


def float_layout(s: StepSizes) -> Layout:
    """The float block's layout for ``s`` (:class:`StepField`)."""
    n, m, nb = s.n, s.m, s.nb
    joints = nb if s.bias else 0
    shapes: dict[StepField, tuple[int, ...]] = {
        StepField.PARAMS: (N_PARAMS,),
        StepField.FRAME_ROTATION: (3, 3),
        StepField.FRAME_TRANSLATION: (3,),
        StepField.GRAVITY: (3,),
        StepField.PAYLOAD_OFFSET: (3,),
        StepField.ARMATURE: (n,),
        StepField.Q_REST: (n,),
        StepField.METRIC: (m, m),
        StepField.BODIES: (joints, BODY_CONSTANTS),
        StepField.MODEL: (nb if s.kinematics else 0, N_BODY_COLUMNS),
        StepField.REFERENCE: (s.reference,),
        StepField.OUT: (OutLayout(n, m, s.pose).size,),
        StepField.JOINTS: (nb, JOINT_STATE_WIDTH),
        StepField.MASS_MATRIX: (n, n),
        StepField.BIAS_FORCES: (n,),
        StepField.JACOBIANS: (n, 6),
        StepField.PASSES: (joints, max(WORK_WIDTH, int(rnea_work_size(1)))),
        StepField.FRAME_JACOBIAN: (6, n),
        StepField.TASK_JACOBIAN: (m, n),
        StepField.TASK_ERROR: (m,),
        StepField.TASK_RATE: (m,),
        StepField.TASK_DRIFT: (m,),
        StepField.TASK_SCRATCH: (POSE_SCRATCH_SIZE,),
        StepField.PLACEMENT_ROTATION: (3, 3),
        StepField.PLACEMENT_TRANSLATION: (3,),
        StepField.FRAME_ACCELERATION: (6,),
        StepField.POSTURE_TORQUE: (n,),
        StepField.PAYLOAD_JACOBIAN: (3, n),
        StepField.ACCELERATION: (m,),
        StepField.NULL_ACCELERATION: (m,),
        StepField.SPEC: (SPEC_SIZE,),
        StepField.LAW: (max(operational_space_work_size(n, m), payload_lower_bound_work_size(n, m)),),
        StepField.RHO_CONSTANTS: (s.rho_constants,),
        StepField.RHO_WORK: (s.rho_work,),
        StepField.RHO_TERMS: (OUT_SIZE if s.rho_constants else 0,),
    }
    return Layout("control step", [(f.name.lower(), shapes[f]) for f in StepField])


def int_layout(s: StepSizes) -> Layout:
    """The int block's layout for ``s`` (:class:`StepInt`)."""
    shapes: dict[StepInt, tuple[int, ...]] = {
        StepInt.FLAGS: (N_FLAGS,),
        StepInt.FLOAT_TABLE: (N_STEP_FIELDS, 3),
        StepInt.INT_TABLE: (N_STEP_INTS, 3),
        StepInt.ROWS: (s.m,),
        StepInt.MASK: (s.n,),
        StepInt.JOINTS: (s.nb if s.bias else 0, N_JOINT_COLUMNS),
        StepInt.RHO_CONSTANTS: (s.rho_ints,),
    }
    layout = Layout("control step ints", [(f.name.lower(), shapes[f]) for f in StepInt], dtype=np.int64)
    if (layout.offset("float_table"), layout.offset("int_table")) != (TABLES, TABLES + 3 * N_STEP_FIELDS):
        raise LayoutError("the step's field tables must follow its flags")  # pragma: no cover - a declaration error
    return layout


class StepBlocks:
    """The step's two blocks for ``sizes``, allocated from their layouts with the field tables written; the float
    block's elements are ``fill``, by default :func:`~robust_ts.kernels.layout.scratch_fill` (0, or NaN under
    ``ROBUST_TS_POISON_SCRATCH``)."""

    def __init__(self, sizes: StepSizes, fill: float | None = None) -> None:
        self.sizes = sizes
        self.floats, self.ints = float_layout(sizes), int_layout(sizes)
        fill = scratch_fill() if fill is None else fill
        #: The float block (every element ``fill``) and the int block (zeros but for the tables).
        self.block, self.int_block = self.floats.allocate(fill), self.ints.allocate(0)
        self.ints.view(self.int_block, "float_table")[:] = self.floats.table(StepField)
        self.ints.view(self.int_block, "int_table")[:] = self.ints.table(StepInt)
        self.check(self.block, self.int_block)

    def check(self, block: np.ndarray, ints: np.ndarray) -> None:
        """Raise :class:`~robust_ts.kernels.layout.LayoutError` unless ``block`` and ``ints`` are of these layouts,
        with these tables."""
        self.floats.check(block)
        self.ints.check(ints)
        tables = (("float_table", self.floats.table(StepField)), ("int_table", self.ints.table(StepInt)))
        for name, table in tables:
            if not np.array_equal(self.ints.view(ints, name), table):
                raise LayoutError(f"the step's {name} does not match its layout")

    def field(self, f: StepField) -> np.ndarray:
        """The float field ``f`` of the block (a view, shaped as declared)."""
        return self.floats.view(self.block, f.name.lower())

    def int_field(self, f: StepInt) -> np.ndarray:
        """The int field ``f`` of the int block (a view)."""
        return self.ints.view(self.int_block, f.name.lower())


@njit(cache=True, inline="always")
def float_table(ints: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """The float block's field table in ``ints`` (:attr:`StepInt.FLOAT_TABLE`)."""
    return matrix_view(ints, TABLES, N_STEP_FIELDS, 3)


@njit(cache=True, inline="always")
def int_table(ints: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """The int block's own field table (:attr:`StepInt.INT_TABLE`)."""
    return matrix_view(ints, TABLES + 3 * N_STEP_FIELDS, N_STEP_INTS, 3)
