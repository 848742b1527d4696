"""Position tasks: chosen axes of a frame's origin in the world."""

from __future__ import annotations

import numpy as np

from robust_ts.errors import InvalidArgument
from robust_ts.model.robot import Terms
from robust_ts.tasks.base import AxesTask, TaskState, check_vectors

_AXES = {"x": 0, "y": 1, "z": 2}


class PositionTask(AxesTask):
    """Position of a frame on chosen world axes.

    Args:
        axes: Which world axes, e.g. ``"xz"`` (m = 2, the paper's planar arm)
            or ``"xyz"`` (m = 3).
        frame: Frame name; ``None`` means the model's end effector.
    """

    def __init__(self, axes: str = "xyz", frame: str | None = None) -> None:
        if not axes or any(a not in _AXES for a in axes) or len(set(axes)) != len(axes):
            raise InvalidArgument(f"`axes` must be distinct letters of 'xyz', got {axes!r}")
        super().__init__(axes, [_AXES[a] for a in axes], frame)

    def check_reference(self, sample: tuple) -> None:
        """``x_d``, ``ẋ_d``, ``ẍ_d`` must be finite vectors of length ``m`` (one entry per axis)."""
        m = self.m
        check_vectors(self, sample, (m, m, m), f"{m} coordinates ({', '.join(self.axes)})")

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
