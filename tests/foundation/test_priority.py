"""``longline.base.priority``: niceness per thread, set on the running threads and inherited by
new ones (Linux; read back from /proc)."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import pytest

from longline.base.priority import (at_normal_priority, lower_this_thread, lower_threads, realtime_this_thread,
                                    this_thread_policy)

pytestmark = pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")


def nice_of(tid: int) -> int:
    return int(Path(f"/proc/self/task/{tid}/stat").read_text().rsplit(")", 1)[1].split()[16])


def run_in_thread(fn):
    """Run ``fn`` in a new thread, hand back what it returned (and keep the thread alive until
    the caller has looked at it)."""
    out, done, go = {}, threading.Event(), threading.Event()

    def body():
        out["v"] = fn()
        done.set()
        go.wait(10)

    t = threading.Thread(target=body)
    t.start()
    assert done.wait(10)
    return out["v"], go, t


def test_lower_threads_sets_every_running_thread_but_kept_ones_and_new_threads_inherit():
    main = threading.main_thread().native_id
    base = nice_of(main)
    ready, hold = threading.Event(), threading.Event()
    tid = {}

    def worker():
        tid["w"] = threading.get_native_id()
        ready.set()
        hold.wait(10)
        # a thread started by a lowered thread starts lowered
        child, go, t = run_in_thread(lambda: nice_of(threading.get_native_id()))
        go.set()
        t.join()
        tid["child_nice"] = child

    w = threading.Thread(target=worker)
    w.start()
    ready.wait(10)
    try:
        assert nice_of(tid["w"]) == base
        n = lower_threads(3, keep={main})
        assert n >= 1
        assert nice_of(tid["w"]) == min(19, base + 3)
        assert nice_of(main) == base, "a kept thread keeps its niceness"
        assert lower_threads(3, keep={main}) >= 1 and nice_of(tid["w"]) == min(19, base + 3), "not cumulative"
    finally:
        hold.set()
        w.join()
    assert tid["child_nice"] == min(19, base + 3)
    assert lower_threads(0) == 0


def test_lower_this_thread_lowers_only_the_caller():
    main = threading.main_thread().native_id
    base = nice_of(main)
    got, go, t = run_in_thread(lambda: (lower_this_thread(2), nice_of(threading.get_native_id()))[1])
    go.set()
    t.join()
    assert got == min(19, base + 2)
    assert nice_of(main) == base
    assert os.getpriority(os.PRIO_PROCESS, main) == base


def policy_of(tid: int) -> int:
    return int(Path(f"/proc/self/task/{tid}/stat").read_text().rsplit(")", 1)[1].split()[38])


def test_realtime_this_thread_is_fifo_for_the_caller_only_and_lowered_threads_leave_it():
    """``--rt-priority``: the caller under SCHED_FIFO (or a reason why not); a thread it starts
    inherits FIFO, and ``lower_threads`` puts that one back under SCHED_OTHER at its niceness."""
    main = threading.main_thread().native_id
    base = nice_of(main)

    def body():
        why = realtime_this_thread(20)
        me = threading.get_native_id()
        seen = {"why": why, "policy": this_thread_policy(), "self": policy_of(me)}
        if why is None:  # the child inherits FIFO; lowering it puts it back under SCHED_OTHER
            child_policy, go, t = run_in_thread(lambda: (policy_of(threading.get_native_id()),
                                                         lower_this_thread(4),
                                                         policy_of(threading.get_native_id()),
                                                         nice_of(threading.get_native_id())))
            go.set()
            t.join()
            seen["child"] = child_policy
        return seen

    seen, go, t = run_in_thread(body)
    go.set()
    t.join()
    assert policy_of(main) == os.SCHED_OTHER, "the caller's thread only"
    if seen["why"] is not None:  # no privilege here: a reason a user can act on
        assert "CAP_SYS_NICE" in seen["why"] or "SCHED_FIFO" in seen["why"]
        assert seen["policy"].startswith("other")
        return
    assert seen["self"] == os.SCHED_FIFO and seen["policy"] == "fifo 20"
    inherited, after, nice = seen["child"][0], seen["child"][2], seen["child"][3]
    assert inherited == os.SCHED_FIFO and after == os.SCHED_OTHER and nice == min(19, base + 4)


def test_realtime_this_thread_zero_is_off_and_out_of_range_is_refused():
    assert realtime_this_thread(0) is None
    assert this_thread_policy().startswith("other")
    with pytest.raises(ValueError, match="1-99"):
        realtime_this_thread(100)


def test_at_normal_priority_leaves_fifo_for_the_block_only():
    """A real-time loop's long side work (a flight's files and plots) runs under SCHED_OTHER."""
    def body():
        if realtime_this_thread(15) is not None:
            return None  # no privilege here: nothing to leave
        with at_normal_priority():
            inside = this_thread_policy()
        return inside, this_thread_policy()

    seen, go, t = run_in_thread(body)
    go.set()
    t.join()
    if seen is not None:
        assert seen[0].startswith("other") and seen[1] == "fifo 15", seen
    with at_normal_priority():  # not real-time: nothing changes
        assert this_thread_policy().startswith("other")


def test_pin_this_process_to_an_allowed_cpu_and_refuse_another():
    import subprocess
    import sys

    from longline.base.priority import allowed_cpus, pin_this_process

    cpus = allowed_cpus()
    assert cpus and all(c >= 0 for c in cpus)
    with pytest.raises(ValueError, match=r"--cpu 4096: this process may run on CPU"):
        pin_this_process(4096)
    # in a child (this process keeps its mask): pinned, it and a thread it starts run on that CPU only
    code = ("import os, threading; from longline.base.priority import pin_this_process; "
            f"pin_this_process({cpus[-1]}); out = []; "
            "t = threading.Thread(target=lambda: out.append(sorted(os.sched_getaffinity(0)))); t.start(); t.join(); "
            "print(sorted(os.sched_getaffinity(0)), out[0])")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=dict(os.environ))
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [f"[{cpus[-1]}]", f"[{cpus[-1]}]"], r.stdout
