"""robust_ts: robust nonlinear tracking control of robot arms in the task space, on Pinocchio.

Typical use::

    import robust_ts as rts
    sc = rts.scenarios.paper_two_link()
    res = sc.run()
    print(rts.summary(res))

The names here are the ones a first hour needs; everything else is importable from
its subpackage, along the data path ``model → plants → tasks, trajectories →
uncertainty → control → simulation → analysis`` (:mod:`robust_ts.contracts` has the
contracts between them).

The names load on first use (PEP 562), so ``import robust_ts`` and ``robust-ts --help`` do not
import Pinocchio or numba.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names for type checkers; at run time they load on first use
    from robust_ts import contracts, scenarios, trajectories
    from robust_ts.analysis import check_coverage, summary, sweep  # type: ignore[no-redef]
    from robust_ts.control import (
        ExponentialDecay,
        JointLimits,
        JointPDGravity,
        OperationalSpaceController,
        Posture,
        RobustTaskSpaceController,
        computed_torque,
        design_gains,
    )
    from robust_ts.errors import InvalidArgument, RobustTSError, RobustTSWarning, SimulationDiverged
    from robust_ts.model import RobotModel, bundled_urdf
    from robust_ts.plants import Friction, Plant
    from robust_ts.simulation import Result, apply_faults, simulate  # type: ignore[no-redef]
    from robust_ts.tasks import PoseTask, PositionTask
    from robust_ts.trajectories import Circle, MinimumJerk, PoseFigureEight, PoseWaypoints
    from robust_ts.uncertainty import (
        DerivedRho,
        FixedBounds,
        MassIntervalBounds,
        Payload,
        PayloadBounds,
        Perturbation,
        PolynomialBound,
        SplitModel,
        UncertaintySet,
    )

#: Subpackages and modules reachable as attributes (``rts.simulation.Latency``), imported on first use.
_SUBMODULES = ("analysis", "bench", "contracts", "control", "errors", "kernels", "model", "plants", "scenarios",
               "simulation", "tasks", "trajectories", "uncertainty", "viz")  # fmt: skip

_LAZY: dict[str, str] = {
    **{name: f"robust_ts.{name}" for name in _SUBMODULES},
    "contracts": "robust_ts.contracts",
    "scenarios": "robust_ts.scenarios",
    "trajectories": "robust_ts.trajectories",
    "check_coverage": "robust_ts.analysis",
    "summary": "robust_ts.analysis",
    "sweep": "robust_ts.analysis",
    "ExponentialDecay": "robust_ts.control",
    "JointLimits": "robust_ts.control",
    "JointPDGravity": "robust_ts.control",
    "OperationalSpaceController": "robust_ts.control",
    "Posture": "robust_ts.control",
    "RobustTaskSpaceController": "robust_ts.control",
    "computed_torque": "robust_ts.control",
    "design_gains": "robust_ts.control",
    "InvalidArgument": "robust_ts.errors",
    "RobustTSError": "robust_ts.errors",
    "RobustTSWarning": "robust_ts.errors",
    "SimulationDiverged": "robust_ts.errors",
    "RobotModel": "robust_ts.model",
    "bundled_urdf": "robust_ts.model",
    "Friction": "robust_ts.plants",
    "Plant": "robust_ts.plants",
    "Result": "robust_ts.simulation",
    "apply_faults": "robust_ts.simulation",
    "simulate": "robust_ts.simulation",
    "PoseTask": "robust_ts.tasks",
    "PositionTask": "robust_ts.tasks",
    "Circle": "robust_ts.trajectories",
    "MinimumJerk": "robust_ts.trajectories",
    "PoseFigureEight": "robust_ts.trajectories",
    "PoseWaypoints": "robust_ts.trajectories",
    "DerivedRho": "robust_ts.uncertainty",
    "FixedBounds": "robust_ts.uncertainty",
    "MassIntervalBounds": "robust_ts.uncertainty",
    "Payload": "robust_ts.uncertainty",
    "PayloadBounds": "robust_ts.uncertainty",
    "Perturbation": "robust_ts.uncertainty",
    "PolynomialBound": "robust_ts.uncertainty",
    "SplitModel": "robust_ts.uncertainty",
    "UncertaintySet": "robust_ts.uncertainty",
}


def __getattr__(name: str) -> Any:
    """Import a public name (or subpackage) of :data:`__all__` on first use."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'robust_ts' has no attribute {name!r}")
    mod = importlib.import_module(module)
    value = mod if module == f"robust_ts.{name}" else getattr(mod, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


__version__ = "0.1.0"

__all__ = [
    "Circle",
    "DerivedRho",
    "ExponentialDecay",
    "FixedBounds",
    "Friction",
    "InvalidArgument",
    "JointLimits",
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
    "RobustTSWarning",
    "RobustTaskSpaceController",
    "SimulationDiverged",
    "SplitModel",
    "UncertaintySet",
    "apply_faults",
    "bundled_urdf",
    "check_coverage",
    "computed_torque",
    "contracts",
    "design_gains",
    "scenarios",
    "simulate",
    "summary",
    "sweep",
    "trajectories",
]
