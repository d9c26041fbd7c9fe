"""The plant's UDP endpoints: ``udpin://HOST:PORT`` (listen; every address that sent a frame in
the last ``PEER_TIMEOUT_S`` is a peer and receives the telemetry) or ``udpout://HOST:PORT``
(send to a target). One MAVLink parser per peer."""

from __future__ import annotations

import socket
from dataclasses import dataclass, field
from typing import Any

PEER_TIMEOUT_S = 10.0


class UrlError(ValueError):
    pass



@dataclass
class Peer:
    parser: Any
    last_rx: float


@dataclass
class Link:
    """One UDP endpoint, ``udpin://HOST:PORT`` (listen) or ``udpout://HOST:PORT`` (send to)."""

    url: str
    sock: socket.socket
    target: tuple[str, int] | None  # udpout
    peers: dict[tuple[str, int], Peer] = field(default_factory=dict)

    @classmethod
    def open(cls, url: str) -> "Link":
        scheme, host, port = parse_url(url)
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        if scheme == "udpin":
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((host, port))
            target = None
        else:
            s.bind(("0.0.0.0" if host != "127.0.0.1" else "127.0.0.1", 0))
            target = (host, port)
        s.setblocking(False)
        return cls(url, s, target)

    def destinations(self, now: float) -> list[tuple[str, int]]:
        if self.target is not None:
            return [self.target]
        return [a for a, p in self.peers.items() if now - p.last_rx < PEER_TIMEOUT_S]


def parse_url(url: str) -> tuple[str, str, int]:
    """``udpin://HOST:PORT`` or ``udpout://HOST:PORT`` (MAVSDK's spelling; ``udpin:HOST:PORT``
    as pymavlink writes it is accepted too)."""
    u = url.strip()
    for scheme in ("udpin", "udpout"):
        for prefix in (f"{scheme}://", f"{scheme}:"):
            if u.startswith(prefix):
                rest = u[len(prefix):]
                host, sep, port = rest.rpartition(":")
                if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
                    raise UrlError(f"{url!r}: expected {scheme}://HOST:PORT")
                try:
                    addr = socket.gethostbyname(host)
                except OSError:
                    raise UrlError(f"{url!r}: cannot resolve {host!r}") from None
                return scheme, addr, int(port)
    raise UrlError(f"{url!r}: unsupported; use udpin://HOST:PORT or udpout://HOST:PORT")

