"""``longline.base.priority``: niceness per thread, set on the running threads and inherited by
new ones (Linux; read back from /proc)."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import pytest

from longline.base.priority import lower_this_thread, lower_threads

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
