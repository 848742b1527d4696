r"""The limits layer's two blocks, declared once: every field, its shape, and so its place and the blocks' sizes.

:class:`~robust_ts.control.constrained.LimitedStep` allocates its float ``block`` from :func:`float_layout` and its
int ``ints`` from :func:`int_layout` (:class:`~robust_ts.kernels.layout.Layout`), writes both field tables into
``ints`` (:class:`LimitBlocks`, which checks them), and the compiled check and QP terms
(:mod:`~robust_ts.kernels.limit_check`, :mod:`~robust_ts.kernels.limit_qp`) find every field through those tables
(:func:`float_table`, :func:`int_table`, then :func:`~robust_ts.kernels.layout.field_vector` /
:func:`~robust_ts.kernels.layout.field_matrix`, bounds checked). No address travels: the kernels receive arrays.

The float fields, in :class:`LimitField` order: the constants (the limits with their margins, the period, gravity,
the metric's weights, the articulated-body model), the state kept from step to step (the last step's time and
torque), each step's terms (``τ_law``, its ``q̈``, the boxes and acceleration bounds and their sources), the QP's
factors and scratch, the QP itself (what ProxSuite reads: ``H, g, C, l, u``) and the QP's torque.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np
from numba import njit

from robust_ts.kernels.abi import N_BODY_COLUMNS, N_BODY_INTS, N_BODY_WORK
from robust_ts.kernels.layout import Layout, LayoutError
from robust_ts.kernels.pointers import matrix_view

__all__ = ["ACCELERATION_BITS", "J_FRAME", "J_GIVEN", "J_NONE", "J_WORLD", "LimitBit", "LimitBlocks", "LimitField",
           "LimitInt", "LimitSize", "float_layout", "float_table", "int_layout", "int_table"]  # fmt: skip


class LimitBit(IntEnum):
    """Bits of a joint's entry in the active set (and of the check's answer, OR-ed over the joints)."""

    TORQUE = 1  #: the torque box ``τ_min ≤ τ ≤ τ_max``
    RATE = 2  #: the rate box ``|τ − τ_prev| ≤ τ̇_max dt``
    POSITION = 4  #: ``q`` inside its limits at the next sample
    VELOCITY = 8  #: ``|q̇| ≤ q̇_max`` at the next sample
    VIABILITY = 16  #: able to stop before the position limit from the next sample
    RELAXED = 32  #: the acceleration bound could not be met within the torque box (the torque box won)


#: The three joint-acceleration bits.
ACCELERATION_BITS = int(LimitBit.POSITION | LimitBit.VELOCITY | LimitBit.VIABILITY)

#: No task share (a joint-space law): ``W = M⁻¹``.
J_NONE = 0
#: The task's rows span those of ``data.J`` (world, after ``pin.crba``) on the frame's support: take them.
J_WORLD = 1
#: The caller writes the task rows' Jacobian (``m × n``) into :attr:`LimitField.TASK_JACOBIAN`.
J_GIVEN = 2
#: The task's rows ``J_INDEX`` of the frame's world-aligned Jacobian the law's step computed (with
#: :attr:`LimitSize.STEP_DYNAMICS`: the step's ``FRAME_JACOBIAN``).
J_FRAME = 3


class LimitSize(IntEnum):
    """The int block's head (the field :attr:`LimitInt.SIZES`, which starts it): sizes and flags."""

    N = 0  #: joints
    M = 1  #: the task's rows (0 with :data:`J_NONE`)
    HAS_PREV = 2  #: whether ``PREV`` holds the last step's torque (else no rate box this step)
    COMPILED_ABA = 3  #: whether the check computes ``q̈`` itself (else the caller writes it to ``DDQ``)
    J_MODE = 4  #: the task rows' Jacobian: :data:`J_NONE`, :data:`J_WORLD` or :data:`J_GIVEN`
    SOLVED = 5  #: whether the last step's torque came from the QP (0: it is ``τ_law``)
    ROWS = 6  #: out of the QP terms: 2 if the QP needs its acceleration rows, else 1 (the box's only)
    #: 1: ``M_k``, ``h_k`` and the Jacobians are the law's step's (its block's fields at the state it just stepped:
    #: :mod:`~robust_ts.kernels.step_layout`), so the check factors ``M_k`` instead of an articulated-body pass and
    #: the QP needs no ``pin.crba``
    STEP_DYNAMICS = 7


N_SIZES = len(LimitSize)
#: Where the field tables start in ``ints``: right after the head.
TABLES = N_SIZES


class LimitField(IntEnum):
    """The float block's fields, in order (a field's name is its member's, lower-cased)."""

    TAU_LO = 0  #: the torque limits (n each)
    TAU_HI = 1
    RATE = 2  #: ``τ̇_max dt`` (n; inf: none)
    Q_LO = 3  #: position limits with the margin taken off (n each; ±inf: none)
    Q_HI = 4
    V_MAX = 5  #: velocity limit with the margin taken off (n; inf: none)
    A_STOP = 6  #: the stopping deceleration ``ā`` (n)
    DT = 7  #: the control period (1)
    GRAVITY = 8  #: the model's gravity (3)
    WEIGHTS = 9  #: ``β, κ`` of the metric (2)
    BODIES = 10  #: the articulated-body model (nb × N_BODY_COLUMNS; 0 rows: the caller writes ``DDQ``)
    T_PREV = 11  #: state: the time of the last step (1; −inf before the first)
    PREV = 12  #: state: the last step's torque (n; read only with ``HAS_PREV``)
    LAW = 13  #: ``τ_law`` of the last step that broke a limit (n)
    DDQ = 14  #: ``q̈`` of ``τ_law`` (n)
    BOX_LO = 15  #: the box on τ this step (torque ∩ rate) (n each)
    BOX_HI = 16
    A_LO = 17  #: the joint-acceleration bounds this step (n each)
    A_HI = 18
    SOURCE_LO = 19  #: which :class:`LimitBit` gives each acceleration bound (n each, as floats)
    SOURCE_HI = 20
    BODY_WORK = 21  #: the articulated-body pass's workspace (nb × N_BODY_WORK)
    FACTOR = 22  #: ``L`` with ``M_k = L Lᵀ`` (n × n; lower triangle, the upper zero)
    INVERSE = 23  #: ``L⁻¹`` (n × n)
    BIAS = 24  #: ``h_k = τ_law − M_k q̈_law`` (n)
    TASK_JACOBIAN = 25  #: the task rows' Jacobian (m × n)
    TASK_COLUMNS = 26  #: ``L⁻¹ Jᵀ = Bᵀ``, then ``Bᵀ R⁻ᵀ`` (n × m)
    GRAM = 27  #: ``B Bᵀ`` and its factor ``R`` (m × m, lower triangle)
    SCALED_LAW = 28  #: ``u = L⁻¹ τ_law`` (n)
    TASK_PART = 29  #: ``p̃ = Π u`` (n)
    TASK_TORQUE = 30  #: ``τ_T = L p̃`` (n)
    TASK_DOTS = 31  #: ``(Bᵀ R⁻ᵀ)ᵀ u`` (m)
    TARGET = 32  #: ``y_T = L⁻¹(τ_T − h_k)`` (n)
    DELTA = 33  #: ``L⁻¹(τ − τ_law)`` of the active set (n)
    QP_H = 34  #: the QP: ``H`` (n × n) ...
    QP_G = 35  #: ... ``g`` (n) ...
    QP_C = 36  #: ... the rows ``C`` (2n × n: the box's n, then the acceleration's n) ...
    QP_LOWER = 37  #: ... and their bounds (2n each)
    QP_UPPER = 38
    TAU = 39  #: the torque of a step whose ``τ_law`` broke a limit (n)


class LimitInt(IntEnum):
    """The int block's fields, in order; :attr:`SIZES` first, then the two field tables (at :data:`TABLES`)."""

    SIZES = 0  #: :class:`LimitSize`
    FLOAT_TABLE = 1  #: the float block's :meth:`~robust_ts.kernels.layout.Layout.table` (len(LimitField) × 3)
    INT_TABLE = 2  #: this block's own (len(LimitInt) × 3)
    ACTIVE = 3  #: out: the active set, one :class:`LimitBit` mask per joint (n)
    BODY_INTS = 4  #: the articulated-body model's ints (nb × N_BODY_INTS)
    J_INDEX = 5  #: with :data:`J_WORLD`: the rows of ``data.J`` to take (m); with :data:`J_FRAME`: the frame's
    MASK = 6  #: with :data:`J_WORLD`: the frame's support mask (n; 1 where a joint moves the frame)


N_LIMIT_FIELDS, N_LIMIT_INTS = len(LimitField), len(LimitInt)


def float_layout(n: int, m: int = 0, bodies: int = 0) -> Layout:
    """The float block's layout for ``n`` joints, ``m`` task rows and ``bodies`` rows of the articulated-body model."""
    F = LimitField
    vectors = (F.TAU_LO, F.TAU_HI, F.RATE, F.Q_LO, F.Q_HI, F.V_MAX, F.A_STOP, F.PREV, F.LAW, F.DDQ, F.BOX_LO, F.BOX_HI,
               F.A_LO, F.A_HI, F.SOURCE_LO, F.SOURCE_HI, F.BIAS, F.SCALED_LAW, F.TASK_PART, F.TASK_TORQUE, F.TARGET,
               F.DELTA, F.QP_G, F.TAU)  # fmt: skip
    shapes: dict[LimitField, tuple[int, ...]] = {f: (n,) for f in vectors}
    shapes.update({
        F.DT: (1,), F.GRAVITY: (3,), F.WEIGHTS: (2,), F.BODIES: (bodies, N_BODY_COLUMNS), F.T_PREV: (1,),
        F.BODY_WORK: (bodies, N_BODY_WORK), F.FACTOR: (n, n), F.INVERSE: (n, n), F.TASK_JACOBIAN: (m, n),
        F.TASK_COLUMNS: (n, m), F.GRAM: (m, m), F.TASK_DOTS: (m,), F.QP_H: (n, n), F.QP_C: (2 * n, n),
        F.QP_LOWER: (2 * n,), F.QP_UPPER: (2 * n,),
    })  # fmt: skip
    return Layout("limits", [(f.name.lower(), shapes[f]) for f in F])


def int_layout(n: int, m: int = 0, bodies: int = 0) -> Layout:
    """The int block's layout (:class:`LimitInt`)."""
    shapes = {
        LimitInt.SIZES: (N_SIZES,),
        LimitInt.FLOAT_TABLE: (N_LIMIT_FIELDS, 3),
        LimitInt.INT_TABLE: (N_LIMIT_INTS, 3),
        LimitInt.ACTIVE: (n,),
        LimitInt.BODY_INTS: (bodies, N_BODY_INTS),
        LimitInt.J_INDEX: (m,),
        LimitInt.MASK: (n,),
    }
    layout = Layout("limits ints", [(f.name.lower(), shapes[f]) for f in LimitInt], dtype=np.int64)
    if (layout.offset("float_table"), layout.offset("int_table")) != (TABLES, TABLES + 3 * N_LIMIT_FIELDS):
        raise LayoutError("the limits' field tables must follow its sizes")  # pragma: no cover - a declaration error
    return layout


class LimitBlocks:
    """The limits layer's two blocks, allocated from their layouts with the field tables and sizes written.

    Args:
        n, m, bodies: joints, task rows, rows of the articulated-body model (0: ``q̈`` comes from the caller).
        fill: what every float field holds before it is written (NaN makes a read before write visible; the
            constants are the caller's to write).
    """

    def __init__(self, n: int, m: int = 0, bodies: int = 0, fill: float = 0.0) -> None:
        self.n, self.m, self.bodies = int(n), int(m), int(bodies)
        self.floats, self.ints = float_layout(n, m, bodies), int_layout(n, m, bodies)
        self.block, self.int_block = self.floats.allocate(fill), self.ints.allocate(0)
        self.ints.view(self.int_block, "float_table")[:] = self.floats.table(LimitField)
        self.ints.view(self.int_block, "int_table")[:] = self.ints.table(LimitInt)
        sizes = self.int_field(LimitInt.SIZES)
        sizes[LimitSize.N], sizes[LimitSize.M] = self.n, self.m
        self.field(LimitField.T_PREV)[0] = -np.inf
        self.check(self.block, self.int_block)

    def check(self, block: np.ndarray, ints: np.ndarray) -> None:
        """Raise :class:`~robust_ts.kernels.layout.LayoutError` unless ``block`` and ``ints`` are of these layouts,
        with these tables and sizes."""
        self.floats.check(block)
        self.ints.check(ints)
        tables = (("float_table", self.floats.table(LimitField)), ("int_table", self.ints.table(LimitInt)))
        for name, table in tables:
            if not np.array_equal(self.ints.view(ints, name), table):
                raise LayoutError(f"the limits' {name} does not match its layout")
        sizes = self.ints.view(ints, "sizes")
        if (sizes[LimitSize.N], sizes[LimitSize.M]) != (self.n, self.m):
            raise LayoutError(f"the limits' sizes say n={sizes[LimitSize.N]}, m={sizes[LimitSize.M]}; the layout "
                              f"n={self.n}, m={self.m}")  # fmt: skip

    def field(self, f: LimitField) -> np.ndarray:
        """The float field ``f`` of the block (a view, shaped as declared)."""
        return self.floats.view(self.block, f.name.lower())

    def int_field(self, f: LimitInt) -> np.ndarray:
        """The int field ``f`` of the int block (a view)."""
        return self.ints.view(self.int_block, f.name.lower())


@njit(cache=True, inline="always")
def float_table(ints: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """The float block's field table in ``ints`` (:attr:`LimitInt.FLOAT_TABLE`)."""
    return matrix_view(ints, TABLES, N_LIMIT_FIELDS, 3)


@njit(cache=True, inline="always")
def int_table(ints: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """The int block's own field table (:attr:`LimitInt.INT_TABLE`)."""
    return matrix_view(ints, TABLES + 3 * N_LIMIT_FIELDS, N_LIMIT_INTS, 3)
