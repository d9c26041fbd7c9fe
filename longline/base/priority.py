"""Thread priorities: the control loop first, presentation and telemetry after it.

On Linux niceness belongs to a thread, not to the process, and a new thread starts with its
creator's. ``os.nice`` therefore lowers only the calling thread, and a thread some import
started earlier keeps its priority. These helpers set the niceness of every thread of the
process (``/proc/self/task``), or of one thread, to the main thread's niceness plus an amount
(with the main thread kept out, calling them twice does not add up). Raising a priority needs
a privilege; lowering one never does.
Used by the web monitor (the whole process) and the companion (every thread but the control
loop's), docs/webmonitor.md "Cost".

A real-time priority (``--rt-priority``, :func:`realtime_this_thread`) is the step beyond: the
control loop (and the plant's physics loop, which stands in for the autopilot's own hardware)
under ``SCHED_FIFO``, as PX4 and ArduPilot run their loops on Linux boards, so that no ordinary
process (a browser beside the companion, a compiler) can take the core from it while it has work.
A thread inherits its creator's policy, so every thread lowered here is also put back under
``SCHED_OTHER``: only the loop that asked for it runs real-time.
"""

from __future__ import annotations

import gc
import os
import threading
from contextlib import contextmanager
from typing import Iterable, Iterator

MAX_NICE = 19
#: the highest ``SCHED_FIFO`` priority Linux offers (``sched_get_priority_max``)
MAX_RT_PRIORITY = 99
#: how much nicer than the control loop the work that must never delay it runs: the web monitor
#: (``longline monitor --web --nice``), the companion's zenoh and writer threads
BACKGROUND_NICE = 10


def _thread_ids() -> list[int]:
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:  # no /proc: only the calling thread is known
        return [threading.get_native_id()]


def set_thread_nice(tid: int, nice: int) -> bool:
    """Set thread ``tid``'s niceness to ``nice`` (clamped to 19), under ``SCHED_OTHER`` (a thread
    started by a real-time loop inherits ``SCHED_FIFO``, on which niceness has no effect); False
    when it cannot be set (the thread has ended, or raising it back needs a privilege this
    process lacks)."""
    try:
        if _is_realtime(tid):
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        os.setpriority(os.PRIO_PROCESS, tid, min(MAX_NICE, nice))
        return True
    except (ProcessLookupError, PermissionError):
        return False


_RT_POLICIES = tuple(getattr(os, n) for n in ("SCHED_FIFO", "SCHED_RR") if hasattr(os, n))


def _is_realtime(tid: int = 0) -> bool:
    """Thread ``tid`` (0: the calling one) runs under a real-time policy (FIFO or RR)."""
    return hasattr(os, "sched_getscheduler") and os.sched_getscheduler(tid) in _RT_POLICIES


def realtime_this_thread(priority: int) -> str | None:
    """The calling thread under ``SCHED_FIFO`` at ``priority`` (1-99); 0 changes nothing.

    Returns None when granted (or not asked), else why not, in words a user can act on: the
    caller reports it and runs on at its normal priority (a flight is not refused for it)."""
    if priority <= 0:
        return None
    if not 1 <= priority <= MAX_RT_PRIORITY:
        raise ValueError(f"real-time priority {priority}: must be 1-{MAX_RT_PRIORITY} (0: off)")
    if not hasattr(os, "sched_setscheduler"):
        return "this system has no SCHED_FIFO (Linux only)"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))  # 0: the calling thread
        return None
    except PermissionError:
        return ("SCHED_FIFO refused: needs root, CAP_SYS_NICE (docker: cap_add SYS_NICE) or an "
                "rtprio limit (ulimit -r), and a real-time budget in its cgroup")
    except OSError as e:
        return f"SCHED_FIFO refused: {e.strerror or e}"


def allowed_cpus() -> list[int]:
    """The CPUs this process may run on (its affinity mask; every CPU where there is none)."""
    if hasattr(os, "sched_getaffinity"):
        return sorted(os.sched_getaffinity(0))
    return list(range(os.cpu_count() or 1))


def pin_this_process(cpu: int) -> None:
    """Run the calling thread, and every thread it starts after this, on CPU ``cpu`` only
    (``--cpu``: call it before any thread is started). In lockstep with ``--spin-us`` each of the
    two spinning processes then has a core of its own (docs/performance.md "Spinning"). Raises
    ``ValueError`` naming the CPUs allowed when ``cpu`` is not one of them."""
    cpus = allowed_cpus()
    if cpu not in cpus:
        raise ValueError(f"--cpu {cpu}: this process may run on CPU {', '.join(map(str, cpus))} only")
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {cpu})


@contextmanager
def at_normal_priority() -> Iterator[None]:
    """The calling thread under ``SCHED_OTHER`` for the block, then back under its real-time
    policy: a real-time loop's long work that is not the loop (writing a flight's files and
    plots after the landing, ~1 s) must not hold a core against everything else."""
    rt = _is_realtime()
    if rt:
        policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    try:
        yield
    finally:
        if rt:
            try:
                os.sched_setscheduler(0, policy, param)
            except OSError:
                pass  # the privilege went away meanwhile: the loop goes on at normal priority


def this_thread_policy() -> str:
    """``fifo N``, ``rr N`` or ``other`` (nice N): what the calling thread runs under now."""
    if _is_realtime():
        name = "fifo" if os.sched_getscheduler(0) == os.SCHED_FIFO else "rr"
        return f"{name} {os.sched_getparam(0).sched_priority}"
    return f"other (nice {os.getpriority(os.PRIO_PROCESS, threading.get_native_id())})"


def freeze_heap() -> int:
    """Collect, then move every object alive now out of the garbage collector's sight
    (``gc.freeze``): a loop that starts after its imports and warm-up never pays for a full
    collection of them. In the companion, ~160 000 objects (numba's dispatchers, pydantic,
    pymavlink's tables) took 60 ms to collect at rest and 25-135 ms in a flight's first seconds,
    6-30 control periods. Returns how many objects were frozen."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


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


__all__ = ["BACKGROUND_NICE", "MAX_RT_PRIORITY", "at_normal_priority", "freeze_heap", "lower_threads", "lower_this_thread", "realtime_this_thread",
           "set_thread_nice", "this_thread_policy"]
