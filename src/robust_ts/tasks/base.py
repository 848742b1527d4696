r"""Task-space coordinates ``x(q)`` of a frame and their tracking errors.

A task turns the model's :class:`~robust_ts.model.Terms` and a reference
sample ``(x_d, ẋ_d, ẍ_d)`` into a :class:`TaskState`:

.. math::  e = x_d - x,\qquad \dot e = \dot x_d - J_x \dot q,
           \qquad \ddot e = \underbrace{\ddot x_d - \dot J_x \dot q}_{\text{drift}} - J_x \ddot q

so every controller can write its law with the same four quantities.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from robust_ts.errors import InvalidArgument
from robust_ts.model.robot import Terms


@dataclass(frozen=True)
class TaskState:
    """Error and its derivatives for one task at one instant.

    Attributes:
        x: Task coordinates of the frame. ``(m,)``
        e: Error ``x_d − x``. ``(m,)``
        de: Its time derivative ``ė``. ``(m,)``
        J: Task Jacobian ``J_x`` with ``ė = ẋ_d − J_x q̇``. ``(m, nv)``
        drift: The part of ``ë`` that does not depend on ``q̈``:
            ``ë = drift − J_x q̈``. ``(m,)``
        x_des: Task coordinates of the reference, when they are not simply
            ``x + e`` (orientation errors); ``None`` means ``x + e``. ``(m,)``
    """

    x: np.ndarray
    e: np.ndarray
    de: np.ndarray
    J: np.ndarray
    drift: np.ndarray
    x_des: np.ndarray | None = None


class Task(ABC):
    """A task on one frame; ``m`` is its dimension."""

    #: Name of the frame the task acts on (``None``: the model's end effector).
    frame: str | None = None

    @property
    @abstractmethod
    def m(self) -> int:
        """Dimension of the task."""

    @property
    def labels(self) -> tuple[str, ...]:
        """One name per task row (e.g. ``("x", "z")``)."""
        return tuple(f"X{i + 1}" for i in range(self.m))

    @property
    def rows(self) -> np.ndarray:
        """The frame coordinates the task's rows take (0–2 position, 3–5 rotation); a generic task: ``0..m−1``."""
        return np.arange(self.m)

    @property
    def position_rows(self) -> np.ndarray:
        """Rows of ``e`` that are positions in [m]."""
        return np.arange(self.m)

    @property
    def rotation_rows(self) -> np.ndarray:
        """Rows of ``e`` that are (scaled) rotation-vector components."""
        return np.zeros(0, dtype=int)

    #: Length [m] the rotation rows are multiplied by (``e_rows = L · e_R``).
    rotation_scale: float = 1.0

    def check_reference(self, sample: tuple) -> None:
        """Raise :class:`~robust_ts.errors.InvalidArgument` if a reference sample ``(x_d, ẋ_d, ẍ_d)`` does not
        fit this task (checked once, at the controller's construction, on ``reference(0)``); a generic task
        accepts any sample."""
        return None

    @abstractmethod
    def coordinates(self, terms: Terms) -> np.ndarray:
        """Task coordinates ``x`` of the frame. ``(m,)``"""

    @abstractmethod
    def state(self, terms: Terms, v: np.ndarray, reference: tuple) -> TaskState:
        """Error, its derivative, Jacobian and drift for ``reference = (x_d, ẋ_d, ẍ_d)``."""


class AxesTask(Task):
    """A task on named coordinates of one frame: ``axes`` names its rows (the :attr:`labels`), ``rows`` says
    which of the frame's coordinates each takes (0–2 position, 3–5 rotation)."""

    def __init__(self, axes: str | tuple[str, ...], rows: list[int], frame: str | None) -> None:
        self.axes = axes
        self.frame = frame
        self._rows = np.array(rows, dtype=np.int64)

    @property
    def rows(self) -> np.ndarray:
        """The frame coordinates the task's rows take (0–2 position, 3–5 rotation)."""
        return self._rows

    @property
    def m(self) -> int:
        return len(self._rows)

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(self.axes)


def check_vectors(task: Task, sample: tuple, sizes: tuple[int, int, int], expected: str) -> None:
    """Check that the entries of ``sample`` that are vectors have ``sizes`` and are finite; ``expected`` says what
    the task wants (for the message)."""
    if not isinstance(sample, tuple | list) or len(sample) != 3:
        raise InvalidArgument(f"the reference must return (x_d, dx_d, ddx_d) for {task!r}, got {type(sample).__name__}")
    for name, value, size in zip(("x_d", "dx_d", "ddx_d"), sample, sizes, strict=True):
        if size == 0:
            continue
        arr = np.asarray(value, dtype=float)
        if arr.shape != (size,):
            raise InvalidArgument(
                f"the reference's {name} has shape {arr.shape} but {task!r} needs {expected} (shape ({size},)); "
                f"e.g. a Circle centre with {size} entries"
            )
        if not np.all(np.isfinite(arr)):
            raise InvalidArgument(f"the reference's {name} at t = 0 is not finite: {arr}")
