r"""Buffer layouts declared once: a buffer's named fields and their shapes give every offset and the size.

A kernel's scratch or state block is one flat ``float64`` (or ``int64``) array carved into fields. A
:class:`Layout` lists the fields in order with their shapes; their offsets are the running sums of their
sizes and :attr:`Layout.size` is the total, so the code that allocates a block and the code that slices it
read the same numbers::

    work = Layout("rk4", [("x", (N_RK4_ROWS, n)), ("ddq", (n,))])
    block = work.allocate()                 # work.size floats
    X, ddq = work.view(block, "x"), work.view(block, "ddq")
    table = work.table(RK4Field)           # (len(RK4Field), 3) int64: offset, rows, cols per field

Compiled code receives the block and its :meth:`Layout.table` (an ``int64`` array, never an address) and
slices it with :func:`field_vector` / :func:`field_matrix`, which check the field lies inside the block: a
wrong size or offset raises at construction (:meth:`Layout.check`) or at the first slice, never reads past
the end. The only pointer formed anywhere is inside :func:`~robust_ts.kernels.pointers.matrix_view`, from
the array it views, after that bounds check, and it is never stored or passed on.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from enum import IntEnum
from math import prod

import numpy as np
from numba import njit

from robust_ts.kernels.pointers import matrix_view, vector_view

#: Columns of a :meth:`Layout.table` row.
OFFSET, ROWS, COLS = 0, 1, 2


class LayoutError(ValueError):
    """A buffer does not match its declared layout (size, dtype or a field's place)."""


#: Environment variable: when set (to anything but ``""`` or ``0``), :func:`scratch_fill` is NaN, so that the blocks
#: allocated with it (the control step's, :class:`~robust_ts.kernels.step_layout.StepBlocks`, and the plant's RK4
#: block, :func:`~robust_ts.kernels.plant.rk4_allocate`) hold NaN wherever their builders write nothing, and a kernel
#: that reads a float before it writes it puts NaN in τ (``tests/test_cache_order.py`` runs the shipped
#: configurations so). The one switch: nothing else reads it.
POISON_SCRATCH = "ROBUST_TS_POISON_SCRATCH"


def scratch_fill() -> float:
    """What a new block holds before its builder writes it: 0, or NaN under :data:`POISON_SCRATCH`."""
    return np.nan if os.environ.get(POISON_SCRATCH, "") not in ("", "0") else 0.0


@dataclass(frozen=True)
class Field:
    """One named field of a :class:`Layout`: ``shape`` is ``(k,)`` or ``(rows, cols)`` (C order)."""

    name: str
    shape: tuple[int, ...]
    offset: int

    @property
    def size(self) -> int:
        return int(prod(self.shape))


class Layout:
    """A flat buffer's fields, in order: offsets are computed from the shapes, :attr:`size` is their sum."""

    def __init__(self, name: str, fields: Iterable[tuple[str, Sequence[int] | int]], dtype: type = np.float64):
        self.name = name
        self.dtype = np.dtype(dtype)
        self.fields: dict[str, Field] = {}
        offset = 0
        for fname, shape in fields:
            dims = (int(shape),) if isinstance(shape, int | np.integer) else tuple(int(s) for s in shape)
            if not 1 <= len(dims) <= 2 or any(d < 0 for d in dims):
                raise LayoutError(f"layout {name!r}: field {fname!r} has shape {dims}; expected (k,) or (rows, cols)")
            if fname in self.fields:
                raise LayoutError(f"layout {name!r}: field {fname!r} is declared twice")
            self.fields[fname] = f = Field(fname, dims, offset)
            offset += f.size
        #: Elements of the whole buffer.
        self.size = offset

    def __repr__(self) -> str:
        inner = ", ".join(f"{f.name}{list(f.shape)}@{f.offset}" for f in self.fields.values())
        return f"Layout({self.name!r}, size={self.size}: {inner})"

    def __contains__(self, name: object) -> bool:
        return name in self.fields

    def offset(self, name: str) -> int:
        return self._field(name).offset

    def shape(self, name: str) -> tuple[int, ...]:
        return self._field(name).shape

    def span(self, name: str) -> slice:
        """``buf[span]`` is the field's elements (flat)."""
        f = self._field(name)
        return slice(f.offset, f.offset + f.size)

    def _field(self, name: str) -> Field:
        try:
            return self.fields[name]
        except KeyError:
            raise LayoutError(
                f"layout {self.name!r} has no field {name!r} (fields: {', '.join(self.fields)})"
            ) from None

    def allocate(self, fill: float = 0.0) -> np.ndarray:
        """A new buffer of this layout, every element ``fill`` (NaN makes a read before write visible)."""
        return np.full(self.size, fill, dtype=self.dtype)

    def check(self, buf: np.ndarray) -> np.ndarray:
        """``buf`` itself if it is a contiguous 1-D buffer of this layout's dtype and size (else LayoutError)."""
        if not isinstance(buf, np.ndarray) or buf.ndim != 1 or buf.dtype != self.dtype:
            raise LayoutError(f"layout {self.name!r}: expected a 1-D {self.dtype} buffer, got "
                              f"{getattr(buf, 'shape', type(buf).__name__)} {getattr(buf, 'dtype', '')}")  # fmt: skip
        if buf.size != self.size:
            raise LayoutError(f"layout {self.name!r}: the buffer has {buf.size} elements, the layout {self.size}")
        if not buf.flags.c_contiguous:
            raise LayoutError(f"layout {self.name!r}: the buffer is not contiguous")
        return buf

    def view(self, buf: np.ndarray, name: str) -> np.ndarray:
        """The field ``name`` of ``buf`` (a view, shaped as declared)."""
        f = self._field(name)
        return self.check(buf)[f.offset : f.offset + f.size].reshape(f.shape)

    def views(self, buf: np.ndarray) -> dict[str, np.ndarray]:
        """Every field of ``buf``, by name."""
        return {name: self.view(buf, name) for name in self.fields}

    def table(self, order: type[IntEnum] | Sequence[str]) -> np.ndarray:
        """``(k, 3)`` int64 ``[offset, rows, cols]`` of the fields in ``order`` (an ``IntEnum`` whose member names are
        the fields' names upper-cased and whose values are 0..k−1, or a list of names): what compiled code slices by
        (:func:`field_vector`, :func:`field_matrix`). A vector field has ``cols = 1``."""
        if isinstance(order, type) and issubclass(order, IntEnum):
            members = list(order)
            if [int(m) for m in members] != list(range(len(members))):
                raise LayoutError(
                    f"layout {self.name!r}: {order.__name__} must number its members 0..{len(members) - 1}"
                )
            names = [m.name.lower() for m in members]
        else:
            names = list(order)
        rows = np.zeros((len(names), 3), dtype=np.int64)
        for k, name in enumerate(names):
            f = self._field(name)
            rows[k] = (f.offset, f.shape[0], f.shape[1] if len(f.shape) == 2 else 1)
        return rows


def concatenate(name: str, parts: Mapping[str, Layout]) -> tuple[Layout, dict[str, int]]:
    """One layout holding ``parts`` one after another (each as a flat field), and where each part starts."""
    layout = Layout(name, [(key, (part.size,)) for key, part in parts.items()])
    return layout, {key: layout.offset(key) for key in parts}


@njit(cache=True, inline="always")
def field_vector(buf: np.ndarray, table: np.ndarray, k: int) -> np.ndarray:  # pragma: no cover - compiled
    """The field ``k`` of ``table`` (:meth:`Layout.table`) as a flat view of ``buf`` (bounds checked; like
    :func:`field_matrix`'s, it carries no reference count)."""
    return vector_view(buf, table[k, OFFSET], table[k, ROWS] * table[k, COLS])


@njit(cache=True, inline="always")
def field_matrix(buf: np.ndarray, table: np.ndarray, k: int) -> np.ndarray:  # pragma: no cover - compiled
    """The field ``k`` of ``table`` as a C-ordered ``(rows, cols)`` view of ``buf`` (bounds checked)."""
    return matrix_view(buf, table[k, OFFSET], table[k, ROWS], table[k, COLS])
