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
