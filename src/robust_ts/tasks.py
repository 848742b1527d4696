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
from robust_ts.model import Terms

_AXES = {"x": 0, "y": 1, "z": 2}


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
    """

    x: np.ndarray
    e: np.ndarray
    de: np.ndarray
    J: np.ndarray
    drift: np.ndarray


class Task(ABC):
    """A task on one frame; ``m`` is its dimension."""

    #: Name of the frame the task acts on (``None``: the model's end effector).
    frame: str | None = None

    @property
    @abstractmethod
    def m(self) -> int:
        """Dimension of the task."""

    @abstractmethod
    def coordinates(self, terms: Terms) -> np.ndarray:
        """Task coordinates ``x`` of the frame. ``(m,)``"""

    @abstractmethod
    def state(self, terms: Terms, v: np.ndarray, reference: tuple) -> TaskState:
        """Error, its derivative, Jacobian and drift for ``reference = (x_d, ẋ_d, ẍ_d)``."""


class PositionTask(Task):
    """Position of a frame on chosen world axes.

    Args:
        axes: Which world axes, e.g. ``"xz"`` (m = 2, the paper's planar arm)
            or ``"xyz"`` (m = 3).
        frame: Frame name; ``None`` means the model's end effector.
    """

    def __init__(self, axes: str = "xyz", frame: str | None = None) -> None:
        if not axes or any(a not in _AXES for a in axes) or len(set(axes)) != len(axes):
            raise InvalidArgument(f"`axes` must be distinct letters of 'xyz', got {axes!r}")
        self.axes = axes
        self.frame = frame
        self.rows = np.array([_AXES[a] for a in axes])

    @property
    def m(self) -> int:
        return len(self.rows)

    def coordinates(self, terms: Terms) -> np.ndarray:
        return terms.pose.translation[self.rows]

    def state(self, terms: Terms, v: np.ndarray, reference: tuple) -> TaskState:
        x_d, dx_d, ddx_d = reference
        rows = self.rows
        x = terms.pose.translation[rows]
        J = terms.J[rows]
        return TaskState(x=x, e=x_d - x, de=dx_d - J @ v, J=J, drift=ddx_d - terms.dJv[rows])

    def __repr__(self) -> str:
        return f"PositionTask(axes={self.axes!r}, frame={self.frame!r})"
