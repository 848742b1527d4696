"""Tasks: the task coordinates ``x(q)`` of a frame and their tracking errors ``e, ė``."""

from robust_ts.tasks.base import AxesTask, Task, TaskState
from robust_ts.tasks.pose import PoseTask
from robust_ts.tasks.position import PositionTask

__all__ = ["AxesTask", "PoseTask", "PositionTask", "Task", "TaskState"]
