"""Helpers for tests that run the SITL plant as a real process on loopback UDP."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class PlantProcess:
    """``longline plant`` in a child process; ``stats()`` reads its JSON counters after stop."""

    def __init__(self, tmp: Path, clock: str = "realtime", extra: list[str] | None = None,
                 port: int | None = None):
        self.port = port or free_udp_port()
        self.url = f"udpin://127.0.0.1:{self.port}"
        self.tlog = tmp / f"plant-{self.port}.tlog"
        self.stats_path = tmp / f"plant-{self.port}.json"
        self.stderr_path = tmp / f"plant-{self.port}.log"
        cmd = [sys.executable, "-m", "longline", "plant", "--mavlink", self.url, "--clock", clock,
               "--tlog", str(self.tlog), "--stats", str(self.stats_path), *(extra or [])]
        self._err = open(self.stderr_path, "w")
        self.proc = subprocess.Popen(cmd, stdout=self._err, stderr=subprocess.STDOUT)

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 10.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._err.close()
        return self.proc.returncode

    def stats(self) -> dict:
        return json.loads(self.stats_path.read_text())

    def log_text(self) -> str:
        return self.stderr_path.read_text()


def connect(port: int, timeout: float = 60.0, sysid: int = 255, compid: int = 190):
    """A pymavlink client (MAVLink 2) that has seen the plant's autopilot heartbeat."""
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=compid)
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if hb is not None and hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1:
            m.target_system, m.target_component = 1, 1
            return m
    raise TimeoutError(f"no heartbeat from the plant on port {port}")


@contextmanager
def running_plant(tmp: Path, clock: str = "realtime", extra: list[str] | None = None):
    p = PlantProcess(tmp, clock, extra)
    try:
        yield p
    finally:
        p.stop()
