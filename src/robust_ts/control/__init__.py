"""Controllers: callables ``controller(t, q, v) -> tau``."""

from robust_ts.control.baselines import (
    BaselineDiagnostics,
    IKJointTrajectory,
    JointPDGravity,
    OperationalSpaceController,
    computed_torque,
)
from robust_ts.control.robust import (
    ControllerDiagnostics,
    ExponentialDecay,
    Posture,
    RobustTaskSpaceController,
    SingularityWarning,
)

__all__ = [
    "BaselineDiagnostics",
    "ControllerDiagnostics",
    "ExponentialDecay",
    "IKJointTrajectory",
    "JointPDGravity",
    "OperationalSpaceController",
    "Posture",
    "RobustTaskSpaceController",
    "SingularityWarning",
    "computed_torque",
]
