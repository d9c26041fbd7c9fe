"""A seeded MAVLink fault-injection proxy: loss, duplication, reordering, latency and jitter.

Two parts, as everywhere in this tree:

- the **fault model** (pure, no I/O; ``longline.sim.faultmodel``): :class:`FaultSpec` declares the parameters of one
  direction once (unit, default, range), :class:`ProxySpec` the two directions and the seed, and
  :class:`FaultModel` decides the fate of each datagram from its seeded RNG and the time the
  datagram was injected — dropped, or delivered at one or two (duplicated) instants;
- the **UDP adapter** (:class:`FaultProxy`): a selector loop between a MAVLink client (the
  companion, a ground station) and a vehicle (the plant), applying the model in both
  directions and counting what it did.

Addressing (``docs/faults.md``)::

    companion --udpout://127.0.0.1:PX-->  proxy  --udpout://127.0.0.1:PP-->  plant (udpin://127.0.0.1:PP)
              <--------------------------        <--------------------------

The proxy listens on ``udpin://HOST:PX`` for clients; for each client address it opens its own
socket towards the vehicle, so the plant sees one peer per client (as without the proxy) and
answers it; what the plant sends to that socket goes back to that client. ``uplink`` is
client → vehicle, ``downlink`` vehicle → client.

The model per datagram, in this order, with six uniform draws whatever the outcome (so the loss
pattern of a seed does not depend on the other parameters):

1. lost with ``loss_probability``;
2. delayed by latency ± jitter:

   - ``fifo: true`` (the default; a radio link, a serial line, one network path): the delay is a
     smooth function of the injection time — a new value uniform in ``latency_ms ± jitter_ms``
     every ``2·jitter_ms``, linearly interpolated in between. Its slope is at most 1, so a
     datagram is never delivered before an earlier one: jitter without reordering;
   - ``fifo: false`` (netem's way): each datagram draws its own delay uniform in
     ``latency_ms ± jitter_ms``, so jitter larger than the gap between datagrams reorders them;

3. with ``reorder_probability`` it is held back a further ``reorder_window_ms · u`` and may be
   overtaken by later datagrams (in either mode);
4. with ``duplicate_probability`` a second copy is delivered right after it (``fifo``) or with its
   own delay (``fifo: false``), never before it.
"""

from __future__ import annotations

import heapq
import select
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

from longline.sim.faultmodel import DIRECTIONS, FaultModel, ProxySpec

# --------------------------------------------------------------------------- the UDP adapter

class ProxyUrlError(ValueError):
    pass


def parse_udp_url(url: str, scheme: str, what: str) -> tuple[str, int]:
    """``SCHEME://HOST:PORT`` (``udpin`` for where the proxy listens, ``udpout`` for the vehicle)."""
    u = url.strip()
    prefix = f"{scheme}://"
    if not u.startswith(prefix):
        raise ProxyUrlError(f"{what} {url!r}: expected {prefix}HOST:PORT")
    host, sep, port = u[len(prefix):].rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ProxyUrlError(f"{what} {url!r}: expected {prefix}HOST:PORT")
    try:
        return socket.gethostbyname(host), int(port)
    except OSError:
        raise ProxyUrlError(f"{what} {url!r}: cannot resolve {host!r}") from None


@dataclass
class DirectionStats:
    received: int = 0  # datagrams that entered the proxy
    lost: int = 0
    duplicated: int = 0  # extra copies made
    reordered: int = 0  # datagrams held back for reordering
    sent: int = 0  # datagrams sent on (received - lost + duplicated, less send errors / pending at exit)
    send_errors: int = 0
    overtaken: int = 0  # datagrams sent after a datagram that entered later (order changes observed)
    pending_at_exit: int = 0
    delay_ms: list[float] = field(default_factory=list)  # wall: received -> sent, per copy

    def as_dict(self) -> dict[str, Any]:
        d = sorted(self.delay_ms)

        def q(p: float) -> float | None:
            return round(d[min(len(d) - 1, int(p * len(d)))], 3) if d else None

        out = {k: getattr(self, k) for k in ("received", "lost", "duplicated", "reordered", "sent",
                                              "send_errors", "overtaken", "pending_at_exit")}
        out["loss_fraction"] = round(self.lost / self.received, 6) if self.received else None
        out["delay_ms_p50"], out["delay_ms_p99"] = q(0.5), q(0.99)
        out["delay_ms_max"] = round(d[-1], 3) if d else None
        return out


class FaultProxy:
    """The selector loop: ``run()`` until ``stop()`` (or a signal when run from the CLI)."""

    MAX_CLIENTS = 32

    def __init__(self, listen_url: str, vehicle_url: str, spec: ProxySpec,
                 log: Callable[[str], None] | None = None):
        self.listen_addr = parse_udp_url(listen_url, "udpin", "--listen")
        self.vehicle_addr = parse_udp_url(vehicle_url, "udpout", "--to")
        self.spec = spec
        self.log = log or (lambda s: None)
        self.models = {d: FaultModel(getattr(spec, d), spec.seed, d) for d in DIRECTIONS}
        self.stats = {d: DirectionStats() for d in DIRECTIONS}
        self.listen = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.listen.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            self.listen.bind(self.listen_addr)
        except OSError as e:
            self.listen.close()
            raise OSError(f"--listen udpin://{self.listen_addr[0]}:{self.listen_addr[1]}: {e.strerror or e}") from None
        self.listen.setblocking(False)
        self.upstream: dict[tuple[str, int], socket.socket] = {}  # client address -> socket to the vehicle
        self.client_of: dict[socket.socket, tuple[str, int]] = {}
        self._queue: list[tuple[float, int, str, int, socket.socket, tuple[str, int], bytes, float]] = []
        self._seq = 0
        self._in_seq = {d: 0 for d in DIRECTIONS}
        self._max_sent = {d: -1 for d in DIRECTIONS}
        self._stop = threading.Event()
        self.t0 = time.monotonic()

    # --------------------------------------------------------------- the loop
    def stop(self, *_: Any) -> None:
        self._stop.set()

    def _upstream_for(self, client: tuple[str, int]) -> socket.socket | None:
        s = self.upstream.get(client)
        if s is None:
            if len(self.upstream) >= self.MAX_CLIENTS:
                return None
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            s.bind(("127.0.0.1" if self.vehicle_addr[0].startswith("127.") else "0.0.0.0", 0))
            s.setblocking(False)
            self.upstream[client] = s
            self.client_of[s] = client
            self.log(f"[proxy] client {client[0]}:{client[1]} -> vehicle via port {s.getsockname()[1]}")
        return s

    def _inject(self, direction: str, data: bytes, out_sock: socket.socket, dest: tuple[str, int],
                now: float) -> None:
        st = self.stats[direction]
        st.received += 1
        fate = self.models[direction].decide(now - self.t0)
        n_in = self._in_seq[direction]
        self._in_seq[direction] = n_in + 1
        if fate.lost:
            st.lost += 1
            return
        st.duplicated += int(fate.duplicated)
        st.reordered += int(fate.reordered)
        for at in fate.deliver_at_s:
            self._seq += 1
            heapq.heappush(self._queue, (self.t0 + at, self._seq, direction, n_in, out_sock, dest, data, now))

    def _receive(self, sock: socket.socket, now: float) -> None:
        for _ in range(1000):
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. ICMP port unreachable from a vanished peer
                continue
            if sock is self.listen:
                up = self._upstream_for(addr)
                if up is not None:
                    self._inject("uplink", data, up, self.vehicle_addr, now)
            else:
                self._inject("downlink", data, self.listen, self.client_of[sock], now)

    def _deliver_due(self, now: float) -> None:
        q = self._queue
        while q and q[0][0] <= now:
            _, _, direction, n_in, sock, dest, data, t_in = heapq.heappop(q)
            st = self.stats[direction]
            try:
                sock.sendto(data, dest)
            except OSError:
                st.send_errors += 1
                continue
            st.sent += 1
            st.delay_ms.append((time.monotonic() - t_in) * 1e3)
            if n_in < self._max_sent[direction]:
                st.overtaken += 1
            else:
                self._max_sent[direction] = n_in

    def run(self, duration_s: float | None = None) -> dict[str, Any]:
        t_end = None if duration_s is None else time.monotonic() + duration_s
        while not self._stop.is_set():
            now = time.monotonic()
            if t_end is not None and now >= t_end:
                break
            wait = 0.05 if not self._queue else max(0.0, min(0.05, self._queue[0][0] - now))
            try:
                ready, _, _ = select.select([self.listen, *self.client_of], [], [], wait)
            except InterruptedError:
                ready = []
            now = time.monotonic()
            for sock in ready:
                self._receive(sock, now)
            self._deliver_due(time.monotonic())
        for entry in self._queue:
            self.stats[entry[2]].pending_at_exit += 1
        self._queue.clear()
        self.close()
        return self.report()

    def report(self) -> dict[str, Any]:
        return {"schema": "longline.tools.faultproxy/1", "seed": self.spec.seed,
                "listen": f"udpin://{self.listen_addr[0]}:{self.listen_addr[1]}",
                "vehicle": f"udpout://{self.vehicle_addr[0]}:{self.vehicle_addr[1]}",
                "clients": len(self.upstream), "wall_time_s": round(time.monotonic() - self.t0, 3),
                "spec": self.spec.model_dump(),
                **{d: self.stats[d].as_dict() for d in DIRECTIONS}}

    def close(self) -> None:
        for s in (self.listen, *self.upstream.values()):
            try:
                s.close()
            except OSError:
                pass

