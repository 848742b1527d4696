r"""Real-time scheduling for the 1 kHz loop and the simulated robot, where the machine permits it.

libfranka's ``RealtimeConfig.kEnforce`` runs its thread under ``SCHED_FIFO`` (and needs a PREEMPT_RT kernel); the
loop connects with ``kIgnore`` so that it runs anywhere, and asks for the same scheduling itself:

- :func:`set_realtime` gives a thread (or every thread of a process) ``SCHED_FIFO`` at a priority, else a
  negative nice value, else nothing, and says which in one line (also logged on ``robust_ts.robots.franka``);
- :func:`realtime` does it for the calling thread for the length of a ``with`` block and restores its
  scheduling after (also on an error).

Under ``SCHED_FIFO`` a thread that is ready runs before every ordinary (``SCHED_OTHER``) thread on its core, so
other jobs on the machine (a test suite, a compiler, a CPU burner) no longer delay the loop's or the sim's
next cycle; both sleep or block most of each millisecond, so they take only the CPU they use. It needs
``CAP_SYS_NICE`` (root, or ``ulimit -r`` > 0 for the user) and a non-zero ``kernel.sched_rt_runtime_us``; a
negative nice needs the same capability (or ``ulimit -e``). Where neither is permitted the loop runs as before
and the summary says so (``realtime``).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

log = logging.getLogger("robust_ts.robots.franka")

#: The loop's ``SCHED_FIFO`` priority (1–99; the kernel's own per-CPU threads run at 99).
LOOP_PRIORITY = 80
#: The simulated robot's: above the loop's, as a robot is never delayed by its client.
SIM_PRIORITY = 85
#: The nice value asked for where ``SCHED_FIFO`` is refused.
FALLBACK_NICE = -10


def _threads(pid: int) -> list[int]:
    """The thread ids of process ``pid`` (just ``pid`` where ``/proc`` does not list them)."""
    try:
        return sorted(int(t.name) for t in Path(f"/proc/{pid}/task").iterdir() if t.name.isdigit())
    except OSError:
        return [pid]


def set_realtime(priority: int | None, pid: int = 0, *, all_threads: bool = False, nice: int = FALLBACK_NICE,
                 quiet: bool = False) -> str:  # fmt: skip
    """Give thread ``pid`` (``0``: the caller; ``all_threads``: every thread of process ``pid``) ``SCHED_FIFO``
    at ``priority``, else nice ``nice``; returns what it got in one line (``"SCHED_FIFO 80"``, ``"nice -10
    (SCHED_FIFO refused: ...)"``, ``"none (...)"``), which is also logged (unless ``quiet``). ``priority=None``
    asks for nothing.

    Threads a process starts later inherit its scheduling, so setting a process right after it is started
    covers the threads it makes afterwards.
    """
    if priority is None:
        return "none (not asked for)"
    if not hasattr(os, "sched_setscheduler"):
        got = "none (no sched_setscheduler on this platform)"
        if not quiet:
            log.info("real-time scheduling: %s", got)
        return got
    tids = _threads(pid) if all_threads and pid else [pid]
    why = ""
    try:
        for tid in tids:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(int(priority)))
        got = f"SCHED_FIFO {int(priority)}"
        if not quiet:
            log.info("real-time scheduling of %s: %s", pid or "the loop", got)
        return got
    except ProcessLookupError:
        return "none (the process is gone)"
    except OSError as exc:
        why = f"SCHED_FIFO refused: {exc.strerror or exc}"
    try:
        for tid in tids:
            os.setpriority(os.PRIO_PROCESS, tid, int(nice))
        got = f"nice {int(nice)} ({why})"
    except OSError as exc:
        got = f"none ({why}; nice {int(nice)} refused: {exc.strerror or exc})"
    if not quiet:
        log.warning("real-time scheduling of %s: %s", pid or "the loop", got)
    return got


@contextmanager
def realtime(priority: int | None = LOOP_PRIORITY) -> Iterator[str]:
    """``SCHED_FIFO`` at ``priority`` (else a negative nice) for the calling thread inside the block; yields
    what it got (:func:`set_realtime`) and restores the thread's policy, priority and nice value after, also
    when the block changed them itself (libfranka's calls do: see :func:`~robust_ts.robots.franka.command.
    connect`). ``priority=None`` sets nothing and only restores."""
    if not hasattr(os, "sched_getscheduler"):
        yield set_realtime(priority)
        return
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    niceness = os.getpriority(os.PRIO_PROCESS, 0)
    got = set_realtime(priority)
    try:
        yield got
    finally:
        try:
            os.sched_setscheduler(0, policy, param)
            os.setpriority(os.PRIO_PROCESS, 0, niceness)
        except OSError as exc:  # pragma: no cover - restoring one's own scheduling is always permitted
            log.warning("could not restore the thread's scheduling: %s", exc)


__all__ = ["FALLBACK_NICE", "LOOP_PRIORITY", "SIM_PRIORITY", "realtime", "set_realtime"]
