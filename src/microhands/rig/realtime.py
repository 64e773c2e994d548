"""Real-time scheduling of the live loop's threads (Linux ``SCHED_FIFO``), as a control PC runs
its loop.

At normal priority the kernel shares a core between the loop and whatever else wants it, in
slices of a scheduler tick (4 ms here: ``benchmarks/host_jitter.py`` counts gaps of 4.0–4.1 ms
in a process spinning alone); one such gap in a frame's 4.76 ms is a missed deadline. A thread
under ``SCHED_FIFO`` runs until it blocks, ahead of every normal task. Threads inherit the
policy of the thread that starts them, so set on the main thread before the clock starts it
covers the loop, the camera's acquisition thread and the virtual rig's clock; the record's
writer process, started before, stays at its lowest priority. The kernel keeps 5 % of each
second for normal tasks (``/proc/sys/kernel/sched_rt_runtime_us``), so a runaway thread cannot
lock the machine.

Measured (``microhands live exp1 --rig virtual``, three alternating pairs, 2026-12-18): 0.1,
0.0 and 0.1 % of the frames missed under ``SCHED_FIFO`` against 0.5, 0.4 and 2.0 % at normal
priority (docs/rig.md). Setting it needs the right to (root, or ``CAP_SYS_NICE``, or an
``rtprio`` limit in ``/etc/security/limits.conf``); without it the loop runs at normal priority
and says so.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

REAL_TIME_PRIORITY = 10
"""``SCHED_FIFO`` priority of the loop (1–99; low: kernel threads at 50 stay ahead of it)."""


@contextlib.contextmanager
def real_time_scheduling(priority: int = REAL_TIME_PRIORITY) -> Iterator[str]:
    """``SCHED_FIFO`` at ``priority`` for the calling thread and the threads it starts inside;
    the policy before is restored on exit. Yields one line saying which policy the loop got
    (``normal priority (…why…)`` where real-time scheduling is not available or allowed)."""
    setter = getattr(os, "sched_setscheduler", None)
    if setter is None:
        yield "normal priority (this system has no SCHED_FIFO)"
        return
    policy, parameters = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        setter(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as error:
        reason = error.strerror or str(error)
        yield f"normal priority (real-time scheduling not permitted: {reason})"
        return
    try:
        yield f"real-time priority (SCHED_FIFO {priority})"
    finally:
        setter(0, policy, parameters)
