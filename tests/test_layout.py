"""Buffer layouts declared once (:mod:`robust_ts.kernels.layout`): offsets from shapes, one size, loud misfits."""

from __future__ import annotations

from enum import IntEnum

import numpy as np
import pytest
from numba import njit

from robust_ts.kernels.layout import Layout, LayoutError, field_matrix, field_vector
from robust_ts.kernels.pointers import matrix_view


class _Field(IntEnum):
    A = 0
    B = 1
    C = 2


def _layout() -> Layout:
    return Layout("probe", [("a", (2, 3)), ("b", 4), ("c", (1,))])


def test_offsets_are_running_sums_and_size_is_their_total() -> None:
    L = _layout()
    assert [L.offset(k) for k in "abc"] == [0, 6, 10]
    assert L.size == 11
    assert L.table(_Field).tolist() == [[0, 2, 3], [6, 4, 1], [10, 1, 1]]


def test_views_match_the_compiled_fields() -> None:
    L = _layout()
    buf = np.arange(float(L.size))

    @njit
    def read(buf: np.ndarray, table: np.ndarray) -> float:
        return field_matrix(buf, table, 0)[1, 2] + field_vector(buf, table, 1)[3] + field_vector(buf, table, 2)[0]

    assert read(buf, L.table(_Field)) == L.view(buf, "a")[1, 2] + L.view(buf, "b")[3] + L.view(buf, "c")[0] == 24.0


def test_a_short_buffer_is_a_loud_error_not_a_read() -> None:
    L = _layout()
    with pytest.raises(LayoutError, match="has 5 elements, the layout 11"):
        L.check(np.zeros(5))
    with pytest.raises(IndexError, match="outside its buffer"):
        field_matrix(np.zeros(5), L.table(_Field), 0)
    with pytest.raises(IndexError, match="outside its buffer"):
        matrix_view(np.zeros(8), 3, 2, 3)


def test_bad_declarations_are_refused() -> None:
    with pytest.raises(LayoutError, match="declared twice"):
        Layout("x", [("a", 2), ("a", 3)])
    with pytest.raises(LayoutError, match="no field 'z'"):
        _layout().offset("z")

    class Gapped(IntEnum):
        A = 0
        C = 2

    with pytest.raises(LayoutError, match="must number its members"):
        _layout().table(Gapped)


def test_matrix_view_bounds_a_two_dimensional_buffer_by_its_elements() -> None:
    """A 2-D buffer's bound is its element count, not its row count; an int64 buffer views as int64."""
    rows = np.arange(13.0 * 7).reshape(13, 7)

    @njit
    def corner(buf: np.ndarray, offset: int, r: int, c: int) -> float:
        return matrix_view(buf, offset, r, c)[r - 1, c - 1]

    assert corner(rows, 0, 6, 7) == 41.0
    assert corner(np.arange(12, dtype=np.int64), 2, 2, 5) == 11
    with pytest.raises(IndexError, match="outside its buffer"):
        corner(rows, 1, 13, 7)


def test_matrix_view_refuses_a_buffer_that_is_not_one_run() -> None:
    """A reversed or strided slice (an ``A`` array) is refused: its data pointer is not where a flat view starts."""

    @njit
    def first(buf: np.ndarray) -> float:
        return matrix_view(buf, 0, 1, 2)[0, 0]

    x = np.arange(10.0)
    assert first(x[2:]) == 2.0
    with pytest.raises(IndexError, match="not contiguous"):
        first(x[::-1])
    with pytest.raises(IndexError, match="not contiguous"):
        first(x[::2])


#: The control step's side: these files pass arrays to compiled code, never an address.
_NO_ADDRESSES = (
    "bench.py",
    "contracts.py",
    "control/engine.py",
    "kernels/body_shares.py",
    "kernels/closed_loop.py",
    "kernels/derived_rho.py",
    "kernels/general_rho.py",
    "kernels/kinematics.py",
    "kernels/layout.py",
    "kernels/limit_check.py",
    "kernels/limit_layout.py",
    "kernels/limit_qp.py",
    "kernels/viability.py",
    "control/constrained.py",
    "control/limits.py",
    "kernels/rnea.py",
    "kernels/step.py",
    "kernels/step_layout.py",
    "kernels/plant.py",
    "kernels/mujoco_rk4.py",
    "plants/pinocchio.py",
    "plants/mujoco.py",
    "simulation/faults.py",
)


@pytest.mark.parametrize("path", _NO_ADDRESSES)
def test_the_control_step_forms_no_pointer_from_an_address(path: str) -> None:
    """No memory address is taken or turned back into an array on the step's side: the one pointer formed is
    ``matrix_view``'s (``kernels/pointers.py``), from the array it views."""
    from pathlib import Path

    import robust_ts

    source = (Path(robust_ts.__file__).parent / path).read_text()
    for needle in ("ctypes.data", "as_int_pointer", "as_pointer", "carray(", "farray("):
        assert needle not in source, f"{path} uses {needle}"


def test_a_view_of_a_matrix_is_checked_against_all_its_elements() -> None:
    """The general derived ρ views a contiguous (rows, cols) matrix again: its bound is rows·cols, not rows."""
    M = np.arange(13.0 * 7.0).reshape(13, 7)
    assert matrix_view(M, 0, 6, 7)[5, 6] == M.ravel()[41]
    with pytest.raises(IndexError, match="outside its buffer"):
        matrix_view(M, 1, 13, 7)


def test_a_view_of_an_int_buffer_is_int() -> None:
    """The view has its buffer's dtype: an int64 field is read as its ints, not as their bits taken for floats."""
    ints = np.arange(12, dtype=np.int64)
    table = np.array([[2, 2, 3]], dtype=np.int64)

    @njit
    def read(ints: np.ndarray, table: np.ndarray) -> np.ndarray:
        return field_matrix(ints, table, 0)

    view = read(ints, table)
    assert view.dtype == np.int64 and view.tolist() == [[2, 3, 4], [5, 6, 7]]


# ------------------------------------------------------------------ no bare slot constants
#: Module-level int constants in the compiled side that are not offsets into a buffer, with why.
_NOT_SLOTS = {
    "kernels/abi.py": set(),
    "kernels/closed_loop.py": {"BAD_STATE"},  # a status the loop returns
    "kernels/layout.py": {"OFFSET", "ROWS", "COLS"},  # the columns of Layout.table itself
    "kernels/limit_layout.py": {"J_NONE", "J_WORLD", "J_GIVEN", "J_FRAME"},  # where the task rows come from: codes
    "kernels/references.py": {"CIRCLE", "FIGURE_EIGHT", "MINIMUM_JERK", "POSE_WAYPOINTS"},  # kinds: codes
    "simulation/faults.py": {"_MODE_COMPUTE", "_MODE_CHECKED", "_MODE_MEASURE"},  # modes: codes
}


def _int_literal(node: object) -> bool:
    import ast

    if isinstance(node, ast.Constant):
        return type(node.value) is int
    if isinstance(node, ast.UnaryOp):
        return _int_literal(node.operand)
    if isinstance(node, ast.Tuple):
        return all(_int_literal(e) for e in node.elts)
    if isinstance(node, ast.BinOp):
        return _int_literal(node.left) or _int_literal(node.right)
    return False


def _literal_constants(path: str) -> set[str]:
    import ast
    from pathlib import Path

    import robust_ts

    tree = ast.parse((Path(robust_ts.__file__).parent / path).read_text())
    names: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.Assign) and _int_literal(node.value):
            for target in node.targets:
                for name in target.elts if isinstance(target, ast.Tuple) else [target]:
                    if isinstance(name, ast.Name):
                        names.add(name.id)
    return names


def _compiled_side() -> list[str]:
    from pathlib import Path

    import robust_ts

    root = Path(robust_ts.__file__).parent
    paths = sorted(str(p.relative_to(root)) for p in (root / "kernels").glob("*.py"))
    return [*paths, "simulation/faults.py", "plants/pinocchio.py", "plants/mujoco.py"]


@pytest.mark.parametrize("path", _compiled_side())
def test_every_slot_is_an_offset_of_a_declared_layout(path: str) -> None:
    """No module of the compiled side sets an index by a literal (``F_HEAD = 11``, ``A, B = 0, 1``) or a size by a
    literal sum: offsets and sizes come from a :class:`Layout` (or an ``IntEnum`` checked against one at import)."""
    bare = _literal_constants(path) - _NOT_SLOTS.get(path, set())
    assert not bare, f"{path}: literal slot constants {sorted(bare)}; declare them in a Layout"


def test_the_scan_finds_a_literal_slot() -> None:
    """The scan above is not blind: a module-level ``X = 3`` and ``A, B = 0, 1`` are found."""
    import ast

    tree = ast.parse("X = 3\nA, B = 0, 1\nY = Layout('l', [('a', 1)]).size\n")
    found = {n.id for node in tree.body if isinstance(node, ast.Assign) and _int_literal(node.value)
             for t in node.targets for n in (t.elts if isinstance(t, ast.Tuple) else [t])}  # fmt: skip
    assert found == {"X", "A", "B"}


def test_the_packed_references_fill_their_declared_layouts() -> None:
    """Every packed reference is exactly its layout's size, and its fields read back what it was built from."""
    import pinocchio as pin

    from robust_ts.kernels.references import (
        FIGURE_EIGHT_LAYOUT,
        circle_layout,
        minimum_jerk_layout,
        pose_waypoints_layout,
    )
    from robust_ts.trajectories import Circle, MinimumJerk, PoseFigureEight, PoseWaypoints

    circle = Circle(center=np.array([0.3, 0.1, 0.2]), radius=0.05, omega=2.0)
    packed = circle.packed()[1]
    assert packed.size == circle_layout(3).size
    assert circle_layout(3).view(packed, "center").tolist() == [0.3, 0.1, 0.2]
    jerk = MinimumJerk(start=np.array([0.1, 0.2]), goal=np.array([0.2, 0.4]), duration=1.5, t0=0.2)
    packed = jerk.packed()[1]
    assert packed.size == minimum_jerk_layout(2).size
    assert np.allclose(minimum_jerk_layout(2).view(packed, "delta"), [0.1, 0.2])
    R = pin.rpy.rpyToMatrix(0.1, 0.2, 0.3)
    poses = [pin.SE3(R, np.array([0.3, 0.1, 0.4])), pin.SE3(np.eye(3), np.array([0.35, 0.1, 0.4]))]
    packed = PoseWaypoints(poses, [1.0]).packed()[1]
    assert packed.size == pose_waypoints_layout(1).size
    eight = PoseFigureEight(center=pin.SE3(R, np.array([0.4, 0.0, 0.5])), amplitude=0.1)
    packed = eight.packed()[1]
    assert packed.size == FIGURE_EIGHT_LAYOUT.size
    assert np.array_equal(FIGURE_EIGHT_LAYOUT.view(packed, "rotation"), R)


def test_the_derived_rho_constants_fill_their_declared_layouts() -> None:
    """``fc`` and ``ic`` of a derived ρ are their layouts' sizes, and their named fields hold the bound's values."""
    from robust_ts.kernels.body_shares import derived_rho_constants, float_layout, int_layout
    from robust_ts.scenarios import tuned_two_link

    rho = tuned_two_link().controller.rho
    fc, ic = derived_rho_constants(rho)
    nv, ns = rho.model.nv, int(int_layout(0, 0).view(ic[:6], "ns")[0])
    floats, ints = float_layout(ns, nv), int_layout(ns, nv)
    floats.check(fc), ints.check(ic)
    assert floats.view(fc, "c_m")[0] == rho.uncertainty.mass_deviation
    assert ints.view(ic, "nv")[0] == nv and ints.view(ic, "masks").shape == (ns, nv)


def test_the_outputs_layout_agrees_with_the_compiled_offsets() -> None:
    """:class:`OutLayout` is built on the declared outputs layout and checked against ``out_offsets`` (which the
    compiled step computes the same offsets with)."""
    from robust_ts.kernels.abi import OutLayout, out_layout, out_offsets

    for n, m, pose in ((2, 2, False), (7, 6, True), (6, 3, False)):
        layout = OutLayout(n, m, pose)
        assert layout.size == out_layout(n, m, pose).size
        assert (layout.vector(0), layout.diag, layout.task(0), layout.task_J, layout.reference) == tuple(
            int(o) for o in out_offsets(n, m)
        )
        for k in range(5):
            assert layout.vector(k) == layout.fields.offset(("e", "e_dot", "r", "u_r", "f")[k])
            assert layout.task(k) == layout.fields.offset(("x", "x_d", "task_e", "task_e_dot", "drift")[k])
        assert layout.vector(5) == layout.diag and layout.task(5) == layout.task_J
