"""Controllers: callables ``controller(t, q, v) -> tau`` (:class:`robust_ts.contracts.Controller`)."""

from robust_ts.control.baselines import (
    BaselineDiagnostics,
    IKJointTrajectory,
    JointPDGravity,
    OperationalSpaceController,
    computed_torque,
)
from robust_ts.control.constrained import ConstrainedLog, LimitedStep, LimitReport, LimitsWarning
from robust_ts.control.design import GainDesign, GainDesignWarning, design_gains, robust_gains_for
from robust_ts.control.diagnostics import ControllerDiagnostics, SingularityWarning
from robust_ts.control.limits import JointLimits
from robust_ts.control.phi import CompiledPhi, ExponentialDecay
from robust_ts.control.posture import Posture
from robust_ts.control.robust import RobustTaskSpaceController
from robust_ts.control.sampling import (
    ChatteringWarning,
    predict_chattering,
    predicted_ultimate_bound,
    ultimate_error_bound,
)
from robust_ts.control.task_metric import inertia_metric
from robust_ts.kernels.limit_layout import LimitBit

__all__ = [
    "BaselineDiagnostics",
    "ChatteringWarning",
    "CompiledPhi",
    "ConstrainedLog",
    "ControllerDiagnostics",
    "ExponentialDecay",
    "GainDesign",
    "GainDesignWarning",
    "IKJointTrajectory",
    "JointLimits",
    "JointPDGravity",
    "LimitBit",
    "LimitReport",
    "LimitedStep",
    "LimitsWarning",
    "OperationalSpaceController",
    "Posture",
    "RobustTaskSpaceController",
    "SingularityWarning",
    "computed_torque",
    "design_gains",
    "inertia_metric",
    "predict_chattering",
    "predicted_ultimate_bound",
    "robust_gains_for",
    "ultimate_error_bound",
]
