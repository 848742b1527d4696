"""Closed-loop simulation: continuous time or sampled data, faults, and the recorded :class:`Result`."""

from robust_ts.simulation.faults import (
    EncoderNoise,
    Fault,
    FaultyController,
    Latency,
    MissedCycles,
    PayloadChange,
    TaskNoise,
    TorqueSaturation,
    apply_faults,
    parse_faults,
)
from robust_ts.simulation.result import Result
from robust_ts.simulation.simulate import SampledLoop, simulate

__all__ = [
    "EncoderNoise",
    "Fault",
    "FaultyController",
    "Latency",
    "MissedCycles",
    "PayloadChange",
    "Result",
    "SampledLoop",
    "TaskNoise",
    "TorqueSaturation",
    "apply_faults",
    "parse_faults",
    "simulate",
]
