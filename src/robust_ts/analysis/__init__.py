"""What a run or a study of many runs says: metrics, bound coverage and sweeps."""

from robust_ts.analysis.coverage import coverage
from robust_ts.analysis.metrics import (
    high_frequency_share,
    limit_report,
    lyapunov_violations,
    settling_time,
    summary,
    task_errors,
    torque_total_variation,
)
from robust_ts.analysis.sweep import check_coverage, read_sweep, sweep

__all__ = [
    "check_coverage",
    "coverage",
    "high_frequency_share",
    "limit_report",
    "lyapunov_violations",
    "read_sweep",
    "settling_time",
    "summary",
    "sweep",
    "task_errors",
    "torque_total_variation",
]
