"""pytest-benchmark: the public call of a constrained law (issue 29) against the same law unconstrained.

The states are consecutive samples of the Panda's limits case (:func:`robust_ts.scenarios.panda_limits`, the QP
form, 2 s): a stretch where some constraint is active at every step (the QP, or the posture's share, gives way; the
solver warm-starts from the step before) and a stretch where none is (the check alone). Each call steps to the next
state of its stretch, so the rate box and the warm start see what a run gives them; the unconstrained law is
timed on the same states. :func:`test_ratios_to_the_unconstrained_step` times the cases interleaved
(:func:`robust_ts.bench.interleaved`, the :data:`~robust_ts.bench.QUANTILE` quantile of the batches), prints the
ratios and puts them in ``extra_info`` with the issue's targets (≤ 3× active, ≤ 1.2× none active), and the same
ratios in process CPU time (``time.process_time``: what a loaded, shared host's descheduling does not inflate).
Nothing here asserts a wall-clock time::

    python -m pytest benchmarks/test_limits_bench.py --benchmark-enable -n 0 -s
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import pytest

from robust_ts import bench, scenarios

#: The issue's targets: the constrained call over the unconstrained one.
TARGETS = {"active": 3.0, "none active": 1.2}
PLAIN_ACTIVE, PLAIN_FREE = "unconstrained, active stretch's states", "unconstrained, free stretch's states"
QP_ACTIVE, QP_FREE = "constrained, constraints active", "constrained, none active"
#: States per stretch.
STRETCH = 200

_BUILT: dict[str, object] = {}


def _longest(mask: np.ndarray) -> slice:
    """The longest run of ``mask`` (True) as a slice."""
    best, start, best_start = 0, None, 0
    for i, m in enumerate(np.r_[mask, False]):
        if m and start is None:
            start = i
        elif not m and start is not None:
            if i - start > best:
                best, best_start = i - start, start
            start = None
    return slice(best_start, best_start + best)


def _built() -> tuple[object, object, list, list]:
    """The constrained controller, its law unconstrained, and the two stretches of states (built once)."""
    if not _BUILT:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the design's notes: it cannot certify where the limits bind
            sc = scenarios.panda_limits(constraints="qp", duration=2.0)
            res = sc.run(analyse=False)
        active = np.any(res.limits_active != 0, axis=1)
        states = [(float(res.t[i]), res.q[i].copy(), res.v[i].copy()) for i in range(len(res))]
        on, off = _longest(active), _longest(~active)
        _BUILT.update(ctrl=sc.controller, plain=sc.controller.replace(limits=None),
                      active=states[on][:STRETCH], free=states[off][:STRETCH])  # fmt: skip
    b = _BUILT
    return b["ctrl"], b["plain"], b["active"], b["free"]  # type: ignore[return-value]


def _cycling(ctrl, states):
    """``ctrl(t, q, v)`` at the next state of ``states`` at each call (round and round)."""
    k = [0]

    def call():
        i = k[0]
        k[0] = i + 1 if i + 1 < len(states) else 0
        t, q, v = states[i]
        return ctrl(t, q, v)

    return call


def _cpu_us(fn, calls: int, rounds: int) -> float:
    """The least process CPU time per call [µs] over ``rounds`` batches of ``calls`` calls."""
    for _ in range(calls // 10 + 1):
        fn()
    best = float("inf")
    for _ in range(rounds):
        start = time.process_time_ns()
        for _ in range(calls):
            fn()
        best = min(best, (time.process_time_ns() - start) / calls / 1e3)
    return best


def _calls() -> dict[str, object]:
    ctrl, plain, active, free = _built()
    return {PLAIN_ACTIVE: _cycling(plain, active), QP_ACTIVE: _cycling(ctrl, active),
            PLAIN_FREE: _cycling(plain, free), QP_FREE: _cycling(ctrl, free)}  # fmt: skip


@pytest.mark.parametrize("case", [PLAIN_FREE, QP_FREE, PLAIN_ACTIVE, QP_ACTIVE])
def test_case(benchmark, case):
    ctrl, _, active, free = _built()
    assert len(active) >= 50 and len(free) >= 50
    call = _calls()[case]
    benchmark.group = "panda: limits inside the law"
    benchmark.name = case
    out = benchmark(call)
    assert out.shape == (7,) and np.all(np.isfinite(out))
    if case == QP_ACTIVE:
        assert ctrl._limited.solved or ctrl.last.constraints.status != "feasible"


def test_ratios_to_the_unconstrained_step(benchmark):
    """The constrained call over the unconstrained one on the same states, timed interleaved in this run
    (``extra_info``: the ratios, the times in µs, the targets, and how the active steps were met)."""
    ctrl, _, active, _ = _built()
    calls = _calls()
    samples = bench.interleaved(calls, number=STRETCH, rounds=100 if benchmark.enabled else 2)
    us = {case: bench.low_quantile(s) for case, s in samples.items()}
    ratios = {"active": us[QP_ACTIVE] / us[PLAIN_ACTIVE], "none active": us[QP_FREE] / us[PLAIN_FREE]}
    n_cpu = (5, 10 * STRETCH) if benchmark.enabled else (1, STRETCH)
    cpu = {case: _cpu_us(call, n_cpu[1], n_cpu[0]) for case, call in calls.items()}
    ratios_cpu = {"active": cpu[QP_ACTIVE] / cpu[PLAIN_ACTIVE], "none active": cpu[QP_FREE] / cpu[PLAIN_FREE]}
    how = {}
    for t, q, v in active:
        ctrl(t, q, v)
        status = ctrl.last.constraints.status
        how[status] = how.get(status, 0) + 1
    benchmark.group = "panda: limits inside the law"
    benchmark.name = f"{QP_ACTIVE} (ratios in extra_info)"
    benchmark.extra_info.update({"targets": TARGETS, "us": us, "ratio_to_unconstrained": ratios, "cpu_us": cpu,
                                 "ratio_to_unconstrained_cpu": ratios_cpu, "check_us": us[QP_FREE] - us[PLAIN_FREE],
                                 "active_steps_by_status": how})  # fmt: skip
    benchmark(calls[QP_ACTIVE])
    print("\npanda limits: " + ", ".join(f"{k} {us[k]:.2f} µs" for k in us)
          + f"; ratios {', '.join(f'{k} {r:.2f}x (target {TARGETS[k]:g}x)' for k, r in ratios.items())}; "
          f"in CPU time {', '.join(f'{k} {r:.2f}x' for k, r in ratios_cpu.items())} "
          f"({', '.join(f'{k} {cpu[k]:.2f} µs' for k in cpu)}); active steps by status {how}")  # fmt: skip
    assert all(np.isfinite(r) and r > 0.0 for r in [*ratios.values(), *ratios_cpu.values()])
