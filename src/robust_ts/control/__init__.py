"""Controllers: callables ``controller(t, q, v) -> tau``."""

from robust_ts.control.robust import (
    ControllerDiagnostics,
    ExponentialDecay,
    Posture,
    RobustTaskSpaceController,
    SingularityWarning,
)

__all__ = ["ControllerDiagnostics", "ExponentialDecay", "Posture", "RobustTaskSpaceController", "SingularityWarning"]
