"""``longline.base.spin``: polling a real non-blocking UDP socket for a lockstep peer's datagram."""

from __future__ import annotations

import socket
import threading
import time

from longline.base.spin import LOCKSTEP_SPIN_US, MAX_SPIN_US, spin_recvfrom, spin_us_error


def _pair() -> tuple[socket.socket, socket.socket]:
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.setblocking(False)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx.bind(("127.0.0.1", 0))
    return rx, tx


def test_spin_returns_a_datagram_sent_while_it_polls_with_its_sender():
    rx, tx = _pair()
    try:
        t = threading.Timer(0.02, lambda: tx.sendto(b"state", rx.getsockname()))
        t.start()
        got = spin_recvfrom(rx, 5.0)  # far longer than the 20 ms it waits for
        t.join()
        assert got == (b"state", tx.getsockname())
    finally:
        rx.close()
        tx.close()


def test_spin_returns_what_is_already_there_and_none_after_its_time():
    rx, tx = _pair()
    try:
        tx.sendto(b"a", rx.getsockname())
        deadline = time.monotonic() + 5.0
        got = None
        while got is None and time.monotonic() < deadline:  # (the datagram crosses loopback)
            got = spin_recvfrom(rx, 0.001)
        assert got is not None and got[0] == b"a"
        assert spin_recvfrom(rx, 0.002) is None  # nothing left: the caller then sleeps in select
        assert spin_recvfrom(rx, 0.0) is None  # a zero spin tries once
    finally:
        rx.close()
        tx.close()


def test_spin_bounds():
    assert spin_us_error(0) is None and spin_us_error(LOCKSTEP_SPIN_US) is None and spin_us_error(MAX_SPIN_US) is None
    assert "--spin-us -1" in spin_us_error(-1)
    assert "--spin-us" in spin_us_error(MAX_SPIN_US + 1)
