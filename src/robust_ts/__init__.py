"""robust_ts: robust nonlinear tracking control of robot arms in the task space, on Pinocchio.

Typical use::

    import robust_ts as rts
    sc = rts.scenarios.paper_two_link()
    res = sc.run()
    print(rts.summary(res))
"""

from robust_ts import scenarios, trajectories
from robust_ts.bounds import FixedBounds, MassIntervalBounds, PayloadBounds, PolynomialBound
from robust_ts.control import (
    BaselineDiagnostics,
    ControllerDiagnostics,
    ExponentialDecay,
    IKJointTrajectory,
    JointPDGravity,
    OperationalSpaceController,
    Posture,
    RobustTaskSpaceController,
    SingularityWarning,
    computed_torque,
)
from robust_ts.errors import InvalidArgument, RobustTSError, SimulationDiverged, UnknownFrame
from robust_ts.metrics import limit_report, lyapunov_violations, settling_time, summary, task_errors
from robust_ts.model import RobotModel, Terms, bundled_urdf
from robust_ts.result import Result
from robust_ts.scenarios import Scenario
from robust_ts.simulate import simulate
from robust_ts.tasks import PoseTask, PositionTask, Task, TaskState
from robust_ts.trajectories import Circle, MinimumJerk, PoseFigureEight, PoseWaypoints
from robust_ts.uncertainty import Friction, Payload, Perturbation, Plant, SplitModel

__version__ = "0.1.0"

__all__ = [
    "BaselineDiagnostics",
    "Circle",
    "ControllerDiagnostics",
    "ExponentialDecay",
    "FixedBounds",
    "Friction",
    "IKJointTrajectory",
    "InvalidArgument",
    "JointPDGravity",
    "MassIntervalBounds",
    "MinimumJerk",
    "OperationalSpaceController",
    "Payload",
    "PayloadBounds",
    "Perturbation",
    "Plant",
    "PolynomialBound",
    "PoseFigureEight",
    "PoseTask",
    "PoseWaypoints",
    "PositionTask",
    "Posture",
    "Result",
    "RobotModel",
    "RobustTSError",
    "RobustTaskSpaceController",
    "Scenario",
    "SimulationDiverged",
    "SingularityWarning",
    "SplitModel",
    "Task",
    "TaskState",
    "Terms",
    "UnknownFrame",
    "bundled_urdf",
    "computed_torque",
    "limit_report",
    "lyapunov_violations",
    "scenarios",
    "settling_time",
    "simulate",
    "summary",
    "task_errors",
    "trajectories",
]
