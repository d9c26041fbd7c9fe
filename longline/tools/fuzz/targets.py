"""The fuzz's targets as processes (docs/fuzzing.md): a ``longline plant`` child on a free
loopback port (the process harness) and :class:`PlantProbe`, a client on its own socket that
checks the vehicle answers and reads its state."""

from __future__ import annotations

import socket
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from longline.tools import harness
from longline.tools.fuzz.generators import M, plant_param_table


def _msgid(datagram: bytes) -> int:
    """Message id of a datagram the plant sent (one MAVLink 2 frame each), or -1."""
    if len(datagram) >= 12 and datagram[0] == 0xFD:
        return datagram[7] | datagram[8] << 8 | datagram[9] << 16
    if len(datagram) >= 8 and datagram[0] == 0xFE:
        return datagram[5]
    return -1


class PlantProbe:
    """A client of a plant on its own UDP socket: checks that the vehicle answers and reads its
    state. Its acknowledgements are its own (the plant answers a command to its sender only), so
    a fuzzer on another socket cannot fake them; a command from this socket is processed after
    every datagram that reached the plant before it (one receive queue), which makes it a barrier."""

    BARRIER_CMD = 31000  # MAV_CMD_WAYPOINT_USER_1: the plant answers UNSUPPORTED

    def __init__(self, port: int, sysid: int = 254, compid: int = 190):
        self.dest = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.enc = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.parser = M.MAVLink(None)
        self.parser.robust_parsing = True
        self.n_barrier = 0

    def close(self) -> None:
        self.sock.close()

    def send(self, msg: Any) -> None:
        self.sock.sendto(msg.pack(self.enc), self.dest)

    def recv_until(self, want: Callable[[Any], bool], ids: set[int], timeout: float) -> Any | None:
        """The first message with an id in ``ids`` for which ``want`` holds (others are skipped
        without decoding: the plant may be streaming at 1 kHz)."""
        end = time.monotonic() + timeout
        while (left := end - time.monotonic()) > 0:
            self.sock.settimeout(min(left, 0.2))
            try:
                data = self.sock.recv(65535)
            except (TimeoutError, socket.timeout):
                continue
            if _msgid(data) not in ids:
                continue
            for m in self.parser.parse_buffer(data) or []:
                if m.get_type() != "BAD_DATA" and m.get_srcSystem() == 1 and want(m):
                    return m
        return None

    def command(self, cmd: int, *params: float, timeout: float = 5.0, tries: int = 3) -> int | None:
        """The result of a COMMAND_LONG to the autopilot (None: no answer)."""
        p = list(params) + [0.0] * (7 - len(params))
        for i in range(tries):
            self.send(self.enc.command_long_encode(1, 1, cmd, i, *p))
            ack = self.recv_until(lambda m: m.command == cmd, {M.MAVLINK_MSG_ID_COMMAND_ACK}, timeout / tries)
            if ack is not None:
                return ack.result
        return None

    def barrier(self, timeout: float = 10.0) -> bool:
        """Whether the vehicle answers a command sent now (after everything sent before it)."""
        self.n_barrier += 1
        return self.command(self.BARRIER_CMD, float(self.n_barrier), timeout=timeout) == M.MAV_RESULT_UNSUPPORTED

    def request(self, msgid: int, want: Callable[[Any], bool] = lambda m: True, timeout: float = 5.0) -> Any | None:
        for _ in range(3):
            self.send(self.enc.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, msgid, 0, 0, 0, 0, 0, 0))
            m = self.recv_until(lambda m: m.get_msgId() == msgid and want(m), {msgid}, timeout / 3)
            if m is not None:
                return m
        return None

    def params(self, timeout: float = 5.0) -> dict[str, float] | None:
        out: dict[str, float] = {}
        self.send(self.enc.param_request_list_encode(1, 1))
        end = time.monotonic() + timeout
        n = len(plant_param_table().names)
        while len(out) < n and time.monotonic() < end:
            m = self.recv_until(lambda m: True, {M.MAVLINK_MSG_ID_PARAM_VALUE}, end - time.monotonic())
            if m is not None:
                out[m.param_id] = m.param_value
        return out if len(out) == n else None

    def snapshot(self, timeout: float = 5.0) -> dict[str, Any]:
        """The vehicle's observable state: mode, arming, status, pose and rates (exact floats),
        load mass and released mass, every parameter; None for what did not arrive."""
        hb = self.request(M.MAVLINK_MSG_ID_HEARTBEAT, lambda m: m.get_srcComponent() == 1, timeout)
        lpn = self.request(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, timeout=timeout)
        att = self.request(M.MAVLINK_MSG_ID_ATTITUDE, timeout=timeout)
        nv: dict[str, float] = {}
        for name in ("LOAD_KG", "RELEASE_KG"):
            m = self.request(M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, lambda m, n=name: m.name == n, timeout)
            nv[name] = None if m is None else m.value
        return {
            "heartbeat": None if hb is None else (hb.custom_mode, hb.base_mode, hb.system_status),
            "local_position_ned": None if lpn is None else (lpn.x, lpn.y, lpn.z, lpn.vx, lpn.vy, lpn.vz),
            "attitude": None if att is None else (att.roll, att.pitch, att.yaw, att.rollspeed, att.pitchspeed,
                                                  att.yawspeed),
            **nv, "params": self.params(timeout)}

    def offboard_refused(self) -> bool:
        """OFFBOARD needs a setpoint stream: DENIED proves no setpoint was taken (in the last second)."""
        return self.command(M.MAV_CMD_DO_SET_MODE, 1.0, 6.0, 0.0) == M.MAV_RESULT_DENIED



class PlantProcess(harness.PlantProcess):
    """``longline plant`` as a child process on a free loopback port, with ``--stats`` (no tlog)."""

    def __init__(self, workdir: Path, clock: str = "realtime", extra: Sequence[str] = ()):
        super().__init__(workdir, clock, extra, tlog=False)

    def stop(self, timeout: float = 15.0) -> int | None:  # type: ignore[override]
        return super().stop(timeout=timeout)

    def stats(self) -> dict | None:  # type: ignore[override]
        return self.stats_or_none()


def wait_for_vehicle(probe: PlantProbe, plant: PlantProcess, timeout: float = 120.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end and plant.alive():
        if probe.request(M.MAVLINK_MSG_ID_HEARTBEAT, lambda m: m.get_srcComponent() == 1, 1.0) is not None:
            return True
    return False


