"""robust_ts: robust nonlinear tracking control of robot arms in the task space, on Pinocchio.

Typical use::

    import robust_ts as rts
    sc = rts.scenarios.paper_two_link()
    res = sc.run()
    print(rts.summary(res))
"""

from robust_ts import scenarios, trajectories
from robust_ts.bounds import (
    BoundContext,
    DerivedRho,
    FixedBounds,
    MassIntervalBounds,
    PayloadBounds,
    PolynomialBound,
    StateDependentBound,
)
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
from robust_ts.coverage import check_coverage, coverage
from robust_ts.errors import InvalidArgument, RobustTSError, SimulationDiverged, UnknownFrame
from robust_ts.faults import (
    EncoderNoise,
    Fault,
    FaultyController,
    Latency,
    MissedCycles,
    PayloadChange,
    SwitchedPlant,
    TaskNoise,
    TorqueSaturation,
    apply_faults,
)
from robust_ts.metrics import (
    high_frequency_share,
    limit_report,
    lyapunov_violations,
    settling_time,
    summary,
    task_errors,
    torque_total_variation,
)
from robust_ts.model import RobotModel, Terms, bundled_urdf
from robust_ts.result import Result
from robust_ts.sampling import (
    ChatteringWarning,
    predict_chattering,
    predicted_ultimate_bound,
    ultimate_error_bound,
)
from robust_ts.scenarios import Scenario
from robust_ts.simulate import simulate
from robust_ts.sweep import read_sweep, sweep
from robust_ts.tasks import PoseTask, PositionTask, Task, TaskState
from robust_ts.trajectories import Circle, MinimumJerk, PoseFigureEight, PoseWaypoints
from robust_ts.uncertainty import (
    Friction,
    Payload,
    Perturbation,
    Plant,
    SinusoidalDisturbance,
    SplitModel,
    UncertaintySet,
)

__version__ = "0.1.0"

__all__ = [
    "BaselineDiagnostics",
    "BoundContext",
    "ChatteringWarning",
    "Circle",
    "ControllerDiagnostics",
    "DerivedRho",
    "EncoderNoise",
    "ExponentialDecay",
    "Fault",
    "FaultyController",
    "FixedBounds",
    "Friction",
    "IKJointTrajectory",
    "InvalidArgument",
    "JointPDGravity",
    "Latency",
    "MassIntervalBounds",
    "MinimumJerk",
    "MissedCycles",
    "OperationalSpaceController",
    "Payload",
    "PayloadBounds",
    "PayloadChange",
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
    "SinusoidalDisturbance",
    "SplitModel",
    "StateDependentBound",
    "SwitchedPlant",
    "Task",
    "TaskNoise",
    "TaskState",
    "Terms",
    "TorqueSaturation",
    "UncertaintySet",
    "UnknownFrame",
    "apply_faults",
    "bundled_urdf",
    "check_coverage",
    "computed_torque",
    "coverage",
    "high_frequency_share",
    "limit_report",
    "lyapunov_violations",
    "predict_chattering",
    "predicted_ultimate_bound",
    "read_sweep",
    "scenarios",
    "settling_time",
    "simulate",
    "summary",
    "sweep",
    "task_errors",
    "torque_total_variation",
    "trajectories",
    "ultimate_error_bound",
]
