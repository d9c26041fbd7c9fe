"""Waiting for a lockstep peer's next datagram by polling the socket (docs/performance.md).

In lockstep the plant and the companion take turns every control period, and each waits for
the other's answer, which comes within ~0.1-0.3 ms. Sleeping in ``select`` for it costs a
wake-up per hop (the scheduler, a cold cache): measured on a 2-core machine, the companion
spent ~110 µs of each ~420 µs period in that sleep and its return. Polling the non-blocking
socket for a bounded time first (``spin_s``; then the caller sleeps in ``select`` as before)
keeps both processes on their cores: the lockstep real-time factor went from ~10x to ~19x on
the same machine. It costs a core while it waits, so it is for lockstep only (in real time a
report comes every period and the wait is most of the period), and it gives the core away
(``sched_yield``) between tries, so that a process of the same priority that needs it runs.
"""

from __future__ import annotations

import os
import socket
import time
from typing import Any

#: the default spin of ``longline fly`` in lockstep [µs]: ~10 control replies' time, then ``select``
LOCKSTEP_SPIN_US = 2000
#: the largest spin a command accepts [µs]
MAX_SPIN_US = 100_000

_yield = getattr(os, "sched_yield", lambda: None)


def spin_recvfrom(sock: socket.socket, spin_s: float) -> tuple[bytes, Any] | None:
    """The first datagram on the non-blocking ``sock`` within ``spin_s`` seconds, with its
    sender's address; None when nothing came (the caller then waits in ``select``)."""
    t_end = time.perf_counter() + spin_s
    while True:
        try:
            return sock.recvfrom(65535)
        except (BlockingIOError, InterruptedError):
            if time.perf_counter() > t_end:
                return None
            _yield()


def spin_us_error(spin_us: int) -> str | None:
    """Why ``spin_us`` is not a valid spin (None: it is)."""
    if not 0 <= spin_us <= MAX_SPIN_US:
        return f"--spin-us {spin_us}: use 0 (off) to {MAX_SPIN_US} µs"
    return None
