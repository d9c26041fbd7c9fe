"""Thread priorities: the control loop first, presentation and telemetry after it.

On Linux niceness belongs to a thread, not to the process, and a new thread starts with its
creator's. ``os.nice`` therefore lowers only the calling thread, and a thread some import
started earlier keeps its priority. These helpers set the niceness of every thread of the
process (``/proc/self/task``), or of one thread, to the main thread's niceness plus an amount
(with the main thread kept out, calling them twice does not add up). Raising a priority needs
a privilege; lowering one never does.
Used by the web monitor (the whole process) and the companion (every thread but the control
loop's), docs/webmonitor.md "Cost".
"""

from __future__ import annotations

import os
import threading
from typing import Iterable

MAX_NICE = 19
#: how much nicer than the control loop the work that must never delay it runs: the web monitor
#: (``longline monitor --web --nice``), the companion's zenoh and writer threads
BACKGROUND_NICE = 10


def _thread_ids() -> list[int]:
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:  # no /proc: only the calling thread is known
        return [threading.get_native_id()]


def set_thread_nice(tid: int, nice: int) -> bool:
    """Set thread ``tid``'s niceness to ``nice`` (clamped to 19); False when it cannot be set
    (the thread has ended, or raising it back needs a privilege this process lacks)."""
    try:
        os.setpriority(os.PRIO_PROCESS, tid, min(MAX_NICE, nice))
        return True
    except (ProcessLookupError, PermissionError):
        return False


def _main_nice() -> int:
    return os.getpriority(os.PRIO_PROCESS, threading.main_thread().native_id or os.getpid())


def lower_threads(by: int, keep: Iterable[int] = ()) -> int:
    """Every thread of this process but those in ``keep`` (native ids) to the main thread's
    niceness + ``by``; returns how many were set. ``by`` 0 changes nothing."""
    if by <= 0:
        return 0
    base, keep = _main_nice(), set(keep)
    return sum(set_thread_nice(tid, base + by) for tid in _thread_ids() if tid not in keep)


def lower_this_thread(by: int) -> None:
    """The calling thread to the main thread's niceness + ``by`` (a thread that starts after
    :func:`lower_threads` ran, from a thread that kept its priority)."""
    if by > 0:
        set_thread_nice(threading.get_native_id(), _main_nice() + by)


__all__ = ["BACKGROUND_NICE", "lower_threads", "lower_this_thread", "set_thread_nice"]
