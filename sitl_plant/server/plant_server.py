"""The MAVLink 2 vehicle server: the emulated autopilot (``sitl_plant.autopilot``) on UDP.

A thin adapter: it decodes frames, turns them into calls of the pure autopilot, advances the
physics on the chosen clock, and encodes telemetry. Frames are converted at the wire by
``longline.base.frames`` (NED / FRD on the wire, the paper's z-up frames inside). What it speaks is
listed in ``docs/mavlink.md``.

System 1; component 1 is the autopilot, component 158 (MAV_COMP_ID_PERIPHERAL) the load
tracker (ODOMETRY of the load, NAMED_VALUE_FLOAT of tension and mass). Any number of clients
(a companion, a ground station): on a ``udpin`` link every address that sent a frame in the
last 10 s receives the telemetry; a ``udpout`` link sends to its target.

Clocks: ``realtime``; ``speedup=N`` (N × real time); ``lockstep`` — simulated time advances by
``lockstep_period_ms`` only when a SET_ATTITUDE_TARGET arrives whose ``time_boot_ms`` is the
current simulated time (the stamp of the state it answers); after each advance the plant sends
the state bundle (ATTITUDE_QUATERNION, LOCAL_POSITION_NED, load ODOMETRY) stamped with the new
time. While no client answers the plant re-sends the bundle once per wall second, and if the
vehicle is flying and no setpoint arrives for ``lockstep_timeout_s`` of wall time it runs in
real time until one does (so the offboard-loss failsafe can fly).
"""

from __future__ import annotations

import json
import math
import os
import select
import signal
import socket
import struct
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from longline.base import frames  # noqa: E402
from longline.base import signing as sg  # noqa: E402
from longline.base import vec as v  # noqa: E402
from sitl_plant import autopilot as ap  # noqa: E402
from collections import deque  # noqa: E402

from longline.base.rng import rng_init  # noqa: E402
from sitl_plant.dynamics import quad_position, quad_velocity, tension  # noqa: E402
from sitl_plant.params import (PlantConfig, attitude_const, plant_const, realism_const,  # noqa: E402
                               sensor_const, sensors_on)
from sitl_plant.realistic import SensorReading, real_reading, sense  # noqa: E402

SYSID = 1
AUTOPILOT_COMP = mavlink.MAV_COMP_ID_AUTOPILOT1
LOAD_COMP = mavlink.MAV_COMP_ID_PERIPHERAL
PEER_TIMEOUT_S = 10.0
PLANT_LINK_ID = 1  # MAVLink signing link id of everything the plant sends (one frame goes to every link)
TLOG_FLUSH_S = 0.5
RETRANSMIT_WINDOW_S = 5.0  # a command retransmission (confirmation > 0) this soon after the original

# telemetry streams: message id -> default rate [Hz] (the component is the one make() sends from)
DEFAULT_RATES_HZ: dict[int, float] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 50.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0,
    mavlink.MAVLINK_MSG_ID_ODOMETRY: 100.0,
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 10.0,
}
#: messages the plant can send once on MAV_CMD_REQUEST_MESSAGE
REQUESTABLE = set(DEFAULT_RATES_HZ) | {mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION}
LOCKSTEP_BUNDLE = (mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                   mavlink.MAVLINK_MSG_ID_ODOMETRY)

#: what lockstep sends once per wall second while no client drives the clock
IDLE_STREAMS = (mavlink.MAVLINK_MSG_ID_SYS_STATUS, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                mavlink.MAVLINK_MSG_ID_HOME_POSITION, mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT)

SENSORS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
           | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
           | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
           | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mavlink.MAV_SYS_STATUS_PREARM_CHECK)


class UrlError(ValueError):
    pass


def _crc16(b: bytes) -> int:
    return mavlink.x25crc(b).crc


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


@dataclass(frozen=True)
class Clock:
    mode: str  # realtime | speedup | lockstep
    speed: float = 1.0

    @classmethod
    def parse(cls, text: str) -> "Clock":
        t = text.strip().lower()
        if t in ("realtime", "lockstep"):
            return cls(t, 1.0)
        if t.startswith("speedup="):
            try:
                n = float(t.split("=", 1)[1])
            except ValueError:
                n = math.nan
            if not (math.isfinite(n) and 0.01 <= n <= 1000.0):
                raise ValueError(f"--clock {text!r}: speedup=N needs 0.01 <= N <= 1000")
            return cls("speedup", n)
        raise ValueError(f"--clock {text!r}: use realtime, speedup=N or lockstep")


# --------------------------------------------------------------------------- parameters

@dataclass(frozen=True)
class ParamDef:
    name: str  # <= 16 chars
    get: Callable[[PlantConfig], float]
    put: Callable[[PlantConfig, float], PlantConfig] | None  # None: read-only
    lo: float
    hi: float


def _put(section: str, key: str):
    def put(cfg: PlantConfig, x: float) -> PlantConfig:
        sub = getattr(cfg, section)
        return cfg.model_copy(update={section: sub.model_validate({**sub.model_dump(), key: x})})
    return put


PARAMS: tuple[ParamDef, ...] = (
    ParamDef("ATT_K5", lambda c: c.autopilot.k5, _put("autopilot", "k5"), 1e-9, 1.0),
    ParamDef("ATT_K6", lambda c: c.autopilot.k6, _put("autopilot", "k6"), 1e-9, 1.0),
    ParamDef("ATT_EPS", lambda c: c.autopilot.epsilon, _put("autopilot", "epsilon"), 1e-6, 1.0),
    ParamDef("ATT_RFF_TAU", lambda c: c.autopilot.rate_ff_tau_s, _put("autopilot", "rate_ff_tau_s"), 0.0, 1.0),
    ParamDef("COM_OF_LOSS_T", lambda c: c.modes.offboard_loss_timeout_s,
             _put("modes", "offboard_loss_timeout_s"), 0.01, 60.0),
    ParamDef("LL_FS_HOLD_S", lambda c: c.modes.failsafe_hold_s, _put("modes", "failsafe_hold_s"), 0.0, 600.0),
    ParamDef("MPC_LAND_SPEED", lambda c: c.modes.land_speed_m_s, _put("modes", "land_speed_m_s"), 0.01, 5.0),
    ParamDef("COM_DISARM_LAND", lambda c: c.modes.disarm_after_land_s,
             _put("modes", "disarm_after_land_s"), 0.0, 60.0),
    ParamDef("LL_GRIP_REL_KG", lambda c: c.modes.gripper_release_kg,
             _put("modes", "gripper_release_kg"), 0.0, 100.0),
    ParamDef("LL_THR_MAX_N", lambda c: c.modes.max_thrust_n, None, 0.0, 1e4),
    ParamDef("MPC_THR_HOVER", lambda c: (c.vehicle.quad_mass_kg + c.vehicle.load_mass_kg)
             * c.vehicle.gravity_m_s2 / c.modes.max_thrust_n, None, 0.0, 1.0),
)


# --------------------------------------------------------------------------- the server

@dataclass
class Stats:
    rx_frames: int = 0
    rx_bad: int = 0
    rx_unknown: int = 0
    rx_rejected: int = 0  # well-formed but refused (bad setpoint, wrong target, bad param)
    rx_setpoints: int = 0
    tx_frames: int = 0
    lockstep_steps: int = 0
    lockstep_stale: int = 0
    realtime_overruns: int = 0
    physics_steps: int = 0
    events: list[str] = field(default_factory=list)
    setpoint_latency_us: list[float] = field(default_factory=list)  # wall: rx -> first physics step


class PlantServer:
    def __init__(self, cfg: PlantConfig, urls: list[str], clock: Clock, tlog: Path | None = None,
                 duration_s: float | None = None, stats_path: Path | None = None,
                 start_unix_us: int | None = None, log: Callable[[str], None] | None = None,
                 signing_key: bytes | None = None):
        self.cfg = cfg
        self.clock = clock
        self.links = [Link.open(u) for u in urls]
        self.duration_us = None if duration_s is None else int(duration_s * 1e6)
        self.stats_path = stats_path
        self.stats = Stats()
        self.log = log or (lambda s: print(s, file=sys.stderr, flush=True))
        self.tlog = open(tlog, "ab") if tlog else None
        self._tlog_flushed = time.monotonic()
        self.enc = {c: mavlink.MAVLink(None, srcSystem=SYSID, srcComponent=c)
                    for c in (AUTOPILOT_COMP, LOAD_COMP)}
        # MAVLink 2 signing (docs/security.md): every frame sent is signed; incoming datagrams
        # pass our verifier (signature first, then the timestamp) before any parser sees them
        self.verifier = sg.Verifier(signing_key) if signing_key is not None else None
        self._signing_logged = 0.0  # monotonic time of the last log line about dropped frames
        if signing_key is not None:
            for enc in self.enc.values():
                sg.pymavlink_sign_outgoing(enc, signing_key, PLANT_LINK_ID, sg.timestamp_from_unix(time.time()))
        self.start_unix_us = int(time.time() * 1e6) if start_unix_us is None else start_unix_us
        self.interval_us: dict[int, int] = {}
        self.next_due: dict[int, int] = {}
        self._build(cfg)
        ap.warm_up(self.c)
        self.st = ap.initial(self.c, cfg.vehicle.load_mass_kg)
        self._init_sensors(cfg)
        for mid in DEFAULT_RATES_HZ:
            self.interval_us[mid] = self._default_interval_us(mid)
            self.next_due[mid] = 0
        self._running = True
        self._pending_latency: float | None = None
        self._last_wall_beat = 0.0
        self._last_setpoint_wall = time.monotonic()
        self._statustext_budget = (0.0, 0)
        self._sent_at: dict[int, int] = {}
        for mid in REQUESTABLE:  # load the compiled helpers the telemetry uses before serving
            self.make(mid)

    def _default_interval_us(self, mid: int) -> int:
        rate = self.cfg.load_odometry_rate_hz if mid == mavlink.MAVLINK_MSG_ID_ODOMETRY else DEFAULT_RATES_HZ[mid]
        return int(round(1e6 / rate))

    def _build(self, cfg: PlantConfig) -> None:
        dt_us = int(round(1e6 / cfg.physics_rate_hz))
        rc = (realism_const(cfg.realism, cfg.vehicle, cfg.modes.ground_z_m)
              if cfg.realism.model == "realistic" else None)
        self.c = ap.Consts(plant_const(cfg.vehicle), attitude_const(cfg.autopilot, cfg.vehicle),
                           cfg.modes, dt_us, rc, cfg.realism.wind.seed)

    # ------------------------------------------------------------------ what the plant reports
    def _init_sensors(self, cfg: PlantConfig) -> None:
        """The sensor model (realistic plant only): noise and bias drawn per report instant from
        its own seeded stream, latency as a delay line of exact readings, one per physics step."""
        self._sensing = self.c.rc is not None and sensors_on(cfg.realism.sensors)
        self.sc = sensor_const(cfg.realism.sensors)
        self._sensor_rng = rng_init(cfg.realism.sensors.seed)
        n_delay = int(round(self.sc.latency_s * 1e6 / self.c.dt_us))
        self._delay: deque | None = deque(maxlen=n_delay + 1) if self._sensing and n_delay > 0 else None
        if self._delay is not None:
            self._delay.append(self._exact_reading())
        self._reading_of: tuple[Any, SensorReading] | None = None

    def _exact_reading(self) -> SensorReading:
        st, c = self.st, self.c
        if st.real is not None:
            return real_reading(st.real, st.m_l, c.rc)
        s = st.plant
        # specific force on the quad: (u - T q) / m_q, in the body frame
        r = v.quat_to_mat(s.quat)
        f = st.last_thrust_n
        t_n = tension(s, f, st.m_l, c.pc)
        force = v.sub(v.scale(f, v.mat_col(r, 2)), v.scale(t_n, s.q))
        acc_b = v.scale(1.0 / c.pc.m_q, v.mat_t_vec(r, force))
        return SensorReading(quad_position(s, c.pc), quad_velocity(s, c.pc), s.quat, s.w_q, acc_b, s.p_l, s.v_l,
                             t_n)

    def reading(self) -> SensorReading:
        """What the telemetry reports now: exact (paper plant, sensors off), else the reading
        ``latency_s`` old with bias and noise. One reading per vehicle state, so every message of
        an instant agrees."""
        if self._reading_of is not None and self._reading_of[0] is self.st:
            return self._reading_of[1]
        rd = self._delay[0] if self._delay is not None else self._exact_reading()
        if self._sensing:
            self._sensor_rng, rd = sense(self._sensor_rng, rd, self.sc)
        self._reading_of = (self.st, rd)
        return rd

    # ------------------------------------------------------------------ output
    def _write_tlog(self, buf: bytes) -> None:
        if self.tlog is not None:
            if self.verifier is not None and len(buf) > 9 and buf[0] == 0xFD:  # no signatures in logs
                t = mavlink.mavlink_map.get(buf[7] | buf[8] << 8 | buf[9] << 16)
                buf = sg.unsigned_copy(buf, _crc16, t.crc_extra) if t is not None else buf
            self.tlog.write(struct.pack(">Q", int(time.time() * 1e6)) + buf)

    def send(self, comp: int, msg: Any, dest: tuple[Link, tuple[str, int]] | None = None) -> None:
        enc = self.enc[comp]
        if self.verifier is not None:  # signing timestamps follow the wall clock, never simulated time
            enc.signing.timestamp = sg.outgoing_timestamp(enc.signing.timestamp, sg.timestamp_from_unix(time.time()))
        buf = msg.pack(enc)
        now = time.monotonic()
        targets = [dest] if dest else [(lk, a) for lk in self.links for a in lk.destinations(now)]
        for lk, addr in targets:
            try:
                lk.sock.sendto(buf, addr)
                self.stats.tx_frames += 1
            except OSError:
                pass
        self._write_tlog(buf)

    def statustext(self, severity: int, text: str) -> None:
        self.send(AUTOPILOT_COMP, mavlink.MAVLink_statustext_message(severity, text[:50].encode()))

    def event(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        self.stats.events.append(f"{self.st.t_us / 1e6:.3f} {text}")
        self.log(f"[plant t={self.st.t_us / 1e6:.3f}s] {text}")
        self.statustext(severity, text)

    def _rejected(self, why: str) -> None:
        """Count a refused input; tell the link at most once per second."""
        self.stats.rx_rejected += 1
        now = time.monotonic()
        last, n = self._statustext_budget
        if now - last >= 1.0:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, f"rejected: {why}"[:50])
            self.log(f"[plant] rejected input ({n + 1} since last report): {why}")
            self._statustext_budget = (now, 0)
        else:
            self._statustext_budget = (last, n + 1)

    # ------------------------------------------------------------------ telemetry
    def _boot_ms(self) -> int:
        return self.st.t_us // 1000

    def make(self, mid: int) -> tuple[int, Any] | None:
        st, cfg = self.st, self.cfg
        rd = self.reading()
        t_ms = self._boot_ms()
        M = mavlink
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (M.MAV_MODE_FLAG_SAFETY_ARMED if st.armed else 0)
            status = (M.MAV_STATE_CRITICAL if st.failsafe else
                      M.MAV_STATE_ACTIVE if st.armed else M.MAV_STATE_STANDBY)
            return AUTOPILOT_COMP, M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4,
                                                                base, st.mode, status, 3)
        if mid == M.MAVLINK_MSG_ID_SYS_STATUS:
            return AUTOPILOT_COMP, M.MAVLink_sys_status_message(SENSORS, SENSORS, SENSORS, 200, 16200, -1,
                                                                 100, 0, 0, 0, 0, 0, 0, 0, 0, 0)
        if mid == M.MAVLINK_MSG_ID_SYSTEM_TIME:
            return AUTOPILOT_COMP, M.MAVLink_system_time_message(self.start_unix_us + st.t_us, t_ms)
        quat_ned = frames.quat_ned_frd_from_world_flu(rd.quat)
        w_frd = frames.frd_from_flu(rd.w_q)
        if mid == M.MAVLINK_MSG_ID_ATTITUDE:
            r, p, y = frames.euler_from_quat(quat_ned)
            return AUTOPILOT_COMP, M.MAVLink_attitude_message(t_ms, r, p, y, *w_frd)
        if mid == M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            return AUTOPILOT_COMP, M.MAVLink_attitude_quaternion_message(t_ms, *quat_ned, *w_frd, [0.0] * 4)
        pq = frames.ned_from_world(rd.p_q)
        vq = frames.ned_from_world(rd.v_q)
        if mid == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return AUTOPILOT_COMP, M.MAVLink_local_position_ned_message(t_ms, *pq, *vq)
        if mid == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat, lon, alt = frames.geodetic_from_ned(pq, cfg.origin_lat_deg, cfg.origin_lon_deg, cfg.origin_alt_m)
            yaw = frames.euler_from_quat(quat_ned)[2]
            hdg = int(round(math.degrees(yaw) % 360.0 * 100)) % 36000
            return AUTOPILOT_COMP, M.MAVLink_global_position_int_message(
                t_ms, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
                int(round(-pq[2] * 1000)), *(int(round(x * 100)) for x in vq), hdg)
        if mid == M.MAVLINK_MSG_ID_HOME_POSITION:
            return AUTOPILOT_COMP, M.MAVLink_home_position_message(
                int(round(cfg.origin_lat_deg * 1e7)), int(round(cfg.origin_lon_deg * 1e7)),
                int(round(cfg.origin_alt_m * 1000)), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                st.t_us)
        if mid == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            landed = (M.MAV_LANDED_STATE_ON_GROUND if st.pinned else
                      M.MAV_LANDED_STATE_LANDING if st.mode == ap.MODE_LAND else M.MAV_LANDED_STATE_IN_AIR)
            return AUTOPILOT_COMP, M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, landed)
        if mid == M.MAVLINK_MSG_ID_BATTERY_STATUS:
            cells = [4050] * 4 + [65535] * 6
            return AUTOPILOT_COMP, M.MAVLink_battery_status_message(
                0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 2500, cells, -1, -1, -1, 100)
        if mid == M.MAVLINK_MSG_ID_HIGHRES_IMU:
            acc_frd = frames.frd_from_flu(rd.acc_b)  # specific force, body (see _exact_reading)
            return AUTOPILOT_COMP, M.MAVLink_highres_imu_message(
                st.t_us, *acc_frd, *w_frd, 0.2, 0.0, 0.4, 1013.25 - 0.12 * (-pq[2]), 0.0, -pq[2], 25.0,
                0b111111 | (1 << 9) | (1 << 11) | (1 << 12))
        if mid == M.MAVLINK_MSG_ID_ODOMETRY:
            p = frames.ned_from_world(rd.p_l)
            vl = frames.ned_from_world(rd.v_l)
            nan = float("nan")
            cov = [nan] + [0.0] * 20  # NaN first element: covariance unknown
            return LOAD_COMP, M.MAVLink_odometry_message(
                st.t_us, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_NED, *p, [nan, nan, nan, nan], *vl,
                nan, nan, nan, cov, cov, 0, M.MAV_ESTIMATOR_TYPE_UNKNOWN, 100)
        if mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            caps = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET)
            return AUTOPILOT_COMP, M.MAVLink_autopilot_version_message(
                caps, (1 << 24) | (15 << 16) | (0xFF), 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 1)
        return None

    def _send_named_values(self) -> None:
        st, t_ms = self.st, self._boot_ms()
        t_n = self.reading().tension_n
        for name, val in ((b"TENSION_N", t_n), (b"LOAD_KG", st.m_l), (b"RELEASE_KG", st.released_kg)):
            self.send(LOAD_COMP, mavlink.MAVLink_named_value_float_message(t_ms, name, val))
        if st.real is not None:  # the realistic plant's contact state (truth, for tests and logs)
            for name, val in ((b"LOAD_GND", st.real.load_on_ground), (b"CABLE_TAUT", st.real.taut)):
                self.send(LOAD_COMP, mavlink.MAVLink_named_value_float_message(t_ms, name, val))

    def send_stream(self, mid: int, dest=None) -> None:
        if dest is None:
            self._sent_at[mid] = self.st.t_us
        if mid == mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT:
            self._send_named_values()
            return
        if mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            hb_load = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GENERIC, mavlink.MAV_AUTOPILOT_INVALID,
                                                        0, 0, mavlink.MAV_STATE_ACTIVE, 3)
            self.send(LOAD_COMP, hb_load, dest)
        made = self.make(mid)
        if made is not None:
            self.send(made[0], made[1], dest)

    def telemetry_due(self) -> None:
        t = self.st.t_us
        for mid, iv in self.interval_us.items():
            if iv > 0 and t >= self.next_due[mid]:
                self.send_stream(mid)
                nd = self.next_due[mid] + iv
                self.next_due[mid] = nd if nd > t else (t // iv + 1) * iv

    # ------------------------------------------------------------------ input
    def poll(self, timeout: float) -> None:
        socks = [lk.sock for lk in self.links]
        try:
            ready, _, _ = select.select(socks, [], [], max(0.0, timeout))
        except InterruptedError:
            return
        for lk in self.links:
            if lk.sock not in ready:
                continue
            for _ in range(1000):
                try:
                    data, addr = lk.sock.recvfrom(65535)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break
                self._receive(lk, addr, data)

    def _receive(self, lk: Link, addr: tuple[str, int], data: bytes) -> None:
        if self.verifier is not None:  # only verified frames go on; an address that sent none is no peer
            n0 = self.verifier.counters.rejected
            data = self.verifier.filter_datagram(data, sg.timestamp_from_unix(time.time()))
            if self.verifier.counters.rejected != n0:
                self._signing_rejected(addr)
            if not data:
                return
        now = time.monotonic()
        peer = lk.peers.get(addr)
        if peer is None:
            parser = mavlink.MAVLink(None)
            parser.robust_parsing = True
            peer = lk.peers[addr] = Peer(parser, now)
            peer.last_rx = now
            if self.clock.mode == "lockstep":  # a new client gets what it needs to start at once
                for mid in (mavlink.MAVLINK_MSG_ID_HEARTBEAT, *IDLE_STREAMS):
                    self.send_stream(mid, (lk, addr))
                self._send_bundle(force=True)
        peer.last_rx = now
        try:
            msgs = peer.parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - a malformed frame must never stop the vehicle
            self.stats.rx_bad += 1
            msgs = []
        if msgs is None or peer.parser.buf_len() > 0:
            # a UDP datagram carries whole frames: a partial frame left over is garbage and must
            # not swallow the next datagram's frame
            if peer.parser.buf_len() > 0:
                self.stats.rx_bad += 1
            peer.parser = mavlink.MAVLink(None)
            peer.parser.robust_parsing = True
        for msg in msgs:
            name = msg.get_type()
            if name == "BAD_DATA":
                self.stats.rx_bad += 1
                continue
            if name.startswith("UNKNOWN"):
                self.stats.rx_unknown += 1
                continue
            self.stats.rx_frames += 1
            self._write_tlog(msg.get_msgbuf())
            try:
                self._handle(lk, addr, msg)
            except Exception as e:  # noqa: BLE001 - counted and logged, never fatal
                self.stats.rx_bad += 1
                self.log(f"[plant] error handling {name}: {type(e).__name__}: {e}")

    def _signing_rejected(self, addr: tuple[str, int]) -> None:
        """Log dropped frames at most once per second (a flood must not flood the log)."""
        now = time.monotonic()
        if now - self._signing_logged >= 1.0:
            self._signing_logged = now
            self.log(f"[plant] signing: dropped frames (last from {addr[0]}:{addr[1]}); "
                     f"{self.verifier.counters.as_dict()}")

    def _for_us(self, msg: Any) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, SYSID) and tc in (0, AUTOPILOT_COMP, LOAD_COMP)

    def _handle(self, lk: Link, addr, msg: Any) -> None:
        name = msg.get_type()
        if name == "SET_ATTITUDE_TARGET":
            self._on_setpoint(msg)
        elif name in ("COMMAND_LONG", "COMMAND_INT"):
            if self._for_us(msg):
                self._on_command(lk, addr, msg)
        elif name == "PARAM_REQUEST_LIST":
            if self._for_us(msg):
                for i in range(len(PARAMS)):
                    self._param_value(i, (lk, addr))
        elif name == "PARAM_REQUEST_READ":
            if self._for_us(msg):
                i = self._param_index(msg.param_id, msg.param_index)
                if i is None:
                    self._rejected(f"PARAM_REQUEST_READ unknown {msg.param_id!r}")
                else:
                    self._param_value(i, (lk, addr))
        elif name == "PARAM_SET":
            if self._for_us(msg):
                self._on_param_set(lk, addr, msg)
        elif name == "TIMESYNC":
            if msg.tc1 == 0:
                # the target fields are a newer extension: pass them only if this dialect has them
                # (pymavlink 2.4.50's has not; passing them raised TypeError on every request)
                extra = (msg.get_srcSystem(), msg.get_srcComponent())
                extra = extra[:len(mavlink.MAVLink_timesync_message.fieldnames) - 2]
                self.send(AUTOPILOT_COMP, mavlink.MAVLink_timesync_message(self.st.t_us * 1000, msg.ts1, *extra),
                          (lk, addr))

    # setpoints -------------------------------------------------------------
    def _on_setpoint(self, msg: Any) -> None:
        if not (msg.target_system in (0, SYSID) and msg.target_component in (0, AUTOPILOT_COMP)):
            self._rejected("SET_ATTITUDE_TARGET for another vehicle")
            return
        mask = msg.type_mask
        q = tuple(float(x) for x in msg.q)
        rates = (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate)
        if not all(math.isfinite(x) for x in (*q, *rates, msg.thrust)):
            self._rejected("SET_ATTITUDE_TARGET with NaN/inf")
            return
        att_ignored = bool(mask & mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE)
        nq = math.sqrt(sum(x * x for x in q))
        if not att_ignored and not 0.9 <= nq <= 1.1:
            self._rejected(f"SET_ATTITUDE_TARGET |q| = {nq:.3g}")
            return
        if any(abs(x) > 50.0 for x in rates):
            self._rejected("SET_ATTITUDE_TARGET body rate > 50 rad/s")
            return
        thr_ignored = bool(mask & mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE)
        if not thr_ignored and not 0.0 <= msg.thrust <= 1.0:
            self._rejected(f"SET_ATTITUDE_TARGET thrust {msg.thrust:.3g} outside 0..1")
            return
        w_frd = tuple(0.0 if mask & bit else r for bit, r in zip(
            (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE,
             mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE,
             mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE), rates))
        quat = None if att_ignored else frames.quat_world_flu_from_ned_frd(tuple(x / nq for x in q))
        prev = self.st.sp
        thrust_n = (prev.thrust_n if prev else 0.0) if thr_ignored else msg.thrust * self.c.mp.max_thrust_n
        sp = ap.Setpoint(quat, frames.flu_from_frd(w_frd), thrust_n, self.st.t_us)
        self.st = ap.set_setpoint(self.st, sp)
        self.stats.rx_setpoints += 1
        self._last_setpoint_wall = time.monotonic()
        self._pending_latency = time.perf_counter()
        if self.clock.mode == "lockstep":
            if msg.time_boot_ms >= self._boot_ms():
                self._advance(max(1, int(self.cfg.lockstep_period_ms * 1000 // self.c.dt_us)))
                self.stats.lockstep_steps += 1
                self._send_bundle()
            else:
                self.stats.lockstep_stale += 1

    # commands --------------------------------------------------------------
    def _ack(self, lk, addr, msg, result: int) -> None:
        self.send(AUTOPILOT_COMP, mavlink.MAVLink_command_ack_message(
            msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()), (lk, addr))

    def _on_command(self, lk, addr, msg) -> None:
        M = mavlink
        cmd = msg.command
        # unused parameters may be NaN (MAVSDK sends NaN for them): read those as 0, except
        # where NaN means "default" (DO_GRIPPER's amount)
        raw = [msg.param1, msg.param2, msg.param3, msg.param4]
        p = [x if math.isfinite(x) else 0.0 for x in raw]
        selectors = {M.MAV_CMD_COMPONENT_ARM_DISARM: (0,), M.MAV_CMD_DO_SET_MODE: (0, 1, 2),
                     M.MAV_CMD_DO_GRIPPER: (1,)}.get(cmd, ())
        if any(not math.isfinite(raw[i]) for i in selectors):  # NaN must never pick an action
            self._rejected(f"command {cmd} with a non-finite parameter")
            self._ack(lk, addr, msg, M.MAV_RESULT_DENIED)
            return
        ok_, denied, unsupported = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] not in (0.0, 1.0):
                self._ack(lk, addr, msg, M.MAV_RESULT_DENIED)
                return
            self.st, ok, why = ap.arm(self.st, p[0] == 1.0, force=int(p[1]) == 21196)
            self._ack(lk, addr, msg, ok_ if ok else denied)
            self.send_stream(M.MAVLINK_MSG_ID_HEARTBEAT)
            self.event(why, M.MAV_SEVERITY_INFO if ok else M.MAV_SEVERITY_WARNING)
        elif cmd == M.MAV_CMD_DO_SET_MODE:
            if not int(p[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                self._ack(lk, addr, msg, denied)
                return
            mode = ap.custom_mode(int(p[1]), int(p[2]))
            self.st, ok, why = ap.set_mode(self.st, mode, self.c)
            self._ack(lk, addr, msg, ok_ if ok else denied)
            self.send_stream(M.MAVLINK_MSG_ID_HEARTBEAT)
            self.event(f"mode {why}" if ok else why, M.MAV_SEVERITY_INFO if ok else M.MAV_SEVERITY_WARNING)
        elif cmd == M.MAV_CMD_NAV_LAND:
            self.st, ok, why = ap.land(self.st, self.c)
            self._ack(lk, addr, msg, ok_ if ok else denied)
            self.send_stream(M.MAVLINK_MSG_ID_HEARTBEAT)
            self.event(why)
        elif cmd == M.MAV_CMD_NAV_TAKEOFF:
            self._ack(lk, addr, msg, denied)
            self.statustext(M.MAV_SEVERITY_WARNING, "takeoff denied: fly offboard")
        elif cmd == M.MAV_CMD_DO_GRIPPER:
            if int(p[1]) != M.GRIPPER_ACTION_RELEASE:
                self._ack(lk, addr, msg, denied)
                self.statustext(M.MAV_SEVERITY_WARNING, "gripper: only release is supported")
                return
            # a release is not idempotent: a retransmission (confirmation > 0) of the release just
            # executed, sent because its ack was lost, is acknowledged again, not executed again
            key = (msg.get_srcSystem(), msg.get_srcComponent(), *(x if math.isfinite(x) else None for x in raw))
            last = getattr(self, "_last_release", None)
            if (getattr(msg, "confirmation", 0) > 0 and last is not None and last[0] == key
                    and time.monotonic() - last[1] < RETRANSMIT_WINDOW_S):
                self._ack(lk, addr, msg, last[2])
                self.log(f"[plant t={self.st.t_us / 1e6:.3f}s] gripper: retransmission acknowledged, not repeated")
                return
            amount = raw[2] if math.isfinite(raw[2]) and raw[2] > 0.0 else None
            self.st, ok, why = ap.release(self.st, self.c, amount)
            self._last_release = (key, time.monotonic(), ok_ if ok else denied)
            self._ack(lk, addr, msg, ok_ if ok else denied)
            self.event(why)
        elif cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid = int(p[0]) if math.isfinite(raw[0]) else -1
            if mid not in DEFAULT_RATES_HZ or not math.isfinite(raw[1]) or (p[1] < 0 and p[1] != -1):
                self._ack(lk, addr, msg, unsupported if mid not in DEFAULT_RATES_HZ else denied)
                return
            if p[1] == 0:
                self.interval_us[mid] = self._default_interval_us(mid)
            elif p[1] == -1:
                self.interval_us[mid] = 0
            else:
                self.interval_us[mid] = max(1000, int(p[1]))
            iv = self.interval_us[mid]
            # streams at the same rate go out in the same physics step (aligned phases), so a
            # client combining them sees one instant
            self.next_due[mid] = -(-self.st.t_us // iv) * iv if iv > 0 else self.st.t_us
            self._ack(lk, addr, msg, ok_)
        elif cmd == M.MAV_CMD_REQUEST_MESSAGE:
            mid = int(p[0]) if math.isfinite(raw[0]) else -1
            if mid not in REQUESTABLE:
                self._ack(lk, addr, msg, unsupported)
                return
            self._ack(lk, addr, msg, ok_)
            self.send_stream(mid, (lk, addr))
        elif cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._ack(lk, addr, msg, ok_)
            self.send_stream(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, (lk, addr))
        else:
            self._ack(lk, addr, msg, unsupported)

    # parameters ------------------------------------------------------------
    def _param_index(self, pid: Any, index: int) -> int | None:
        if isinstance(pid, bytes):
            pid = pid.decode("ascii", "replace")
        pid = (pid or "").rstrip("\x00")
        if index >= 0:
            return index if index < len(PARAMS) else None
        for i, pd in enumerate(PARAMS):
            if pd.name == pid:
                return i
        return None

    def _param_value(self, i: int, dest=None) -> None:
        pd = PARAMS[i]
        self.send(AUTOPILOT_COMP, mavlink.MAVLink_param_value_message(
            pd.name.encode(), float(pd.get(self.cfg)), mavlink.MAV_PARAM_TYPE_REAL32, len(PARAMS), i), dest)

    def _on_param_set(self, lk, addr, msg) -> None:
        i = self._param_index(msg.param_id, -1)
        if i is None:
            self._rejected(f"PARAM_SET unknown {msg.param_id!r}")
            return
        pd = PARAMS[i]
        x = float(msg.param_value)
        if pd.put is None or not math.isfinite(x) or not pd.lo <= x <= pd.hi:
            self._rejected(f"PARAM_SET {pd.name}={x:g} refused")
            self._param_value(i, (lk, addr))  # the unchanged value, as PX4 answers a refused set
            return
        try:
            cfg = pd.put(self.cfg, x)
        except ValueError as e:
            self._rejected(f"PARAM_SET {pd.name}: {e}"[:80])
            self._param_value(i, (lk, addr))
            return
        self.cfg = cfg
        self._build(cfg)
        self._param_value(i)

    # ------------------------------------------------------------------ physics
    def _advance(self, n: int) -> None:
        for _ in range(n):
            mode0, armed0 = self.st.mode, self.st.armed
            self.st, events = ap.step(self.st, self.c)
            if self._delay is not None:
                self._delay.append(self._exact_reading())
            self.stats.physics_steps += 1
            if self._pending_latency is not None:
                self.stats.setpoint_latency_us.append((time.perf_counter() - self._pending_latency) * 1e6)
                self._pending_latency = None
            for e in events:
                self.event(e, mavlink.MAV_SEVERITY_CRITICAL if e.startswith("failsafe") else mavlink.MAV_SEVERITY_INFO)
            if self.st.mode != mode0 or self.st.armed != armed0:
                self.send_stream(mavlink.MAVLINK_MSG_ID_HEARTBEAT)
            self.telemetry_due()
            if self.duration_us is not None and self.st.t_us >= self.duration_us:
                self._running = False
                return

    def _send_bundle(self, force: bool = False) -> None:
        """The lockstep state bundle; a message already sent at this instant is not repeated
        (unless ``force``: the once-a-second re-send while no client answers)."""
        for mid in LOCKSTEP_BUNDLE:
            if force or self._sent_at.get(mid) != self.st.t_us:
                self.send_stream(mid)

    def stop(self, *_: Any) -> None:
        self._running = False

    def run(self) -> Stats:
        """Serve until stopped (SIGINT/SIGTERM, ``duration_s`` of simulated time)."""
        old = {s: signal.signal(s, self.stop) for s in (signal.SIGINT, signal.SIGTERM)}
        self.log(f"[plant] serving {', '.join(lk.url for lk in self.links)}, clock {self.clock.mode}"
                 + (f" x{self.clock.speed:g}" if self.clock.mode == "speedup" else "")
                 + (", MAVLink signing on" if self.verifier is not None else ", MAVLink signing off"))
        self.send_stream(mavlink.MAVLINK_MSG_ID_HEARTBEAT)
        try:
            if self.clock.mode == "lockstep":
                self._run_lockstep()
            else:
                self._run_realtime(self.clock.speed)
        finally:
            for s, h in old.items():
                signal.signal(s, h)
            self.close()
        return self.stats

    def _housekeeping(self) -> None:
        now = time.monotonic()
        if self.tlog is not None and now - self._tlog_flushed >= TLOG_FLUSH_S:
            self.tlog.flush()
            self._tlog_flushed = now

    def _run_realtime(self, speed: float, keep_going: Callable[[], bool] = lambda: True) -> None:
        """Follow the wall clock (× ``speed``) while ``keep_going()``."""
        dt_us = self.c.dt_us
        wall0, sim0 = time.monotonic(), self.st.t_us
        while self._running and keep_going():
            target = sim0 + (time.monotonic() - wall0) * speed * 1e6
            due_in = (self.st.t_us + dt_us - target) / (speed * 1e6)
            self.poll(min(0.05, due_in))
            target = sim0 + (time.monotonic() - wall0) * speed * 1e6
            n = int((target - self.st.t_us) // dt_us)
            if n > 200:  # fell behind by 0.2 s of simulated time: skip, count it
                self.stats.realtime_overruns += 1
                wall0, sim0 = time.monotonic(), self.st.t_us
                n = 1
            if n > 0:
                self._advance(n)
            self._housekeeping()

    def _run_lockstep(self) -> None:
        while self._running:
            self.poll(0.05)
            now = time.monotonic()
            flying = self.st.armed and not self.st.pinned
            if flying and now - self._last_setpoint_wall > self.cfg.lockstep_timeout_s:
                self.event("lockstep: client silent, running in real time", mavlink.MAV_SEVERITY_WARNING)
                self._run_realtime(1.0, lambda: self.st.armed and time.monotonic() - self._last_setpoint_wall
                                   >= self.cfg.lockstep_timeout_s)
            if now - self._last_wall_beat >= 1.0:
                self._last_wall_beat = now
                self.send_stream(mavlink.MAVLINK_MSG_ID_HEARTBEAT)
                if now - self._last_setpoint_wall >= 1.0:  # idle: what a client needs to start
                    for mid in IDLE_STREAMS:
                        self.send_stream(mid)
                    self._send_bundle(force=True)
            self._housekeeping()

    def close(self) -> None:
        if self.tlog is not None:
            self.tlog.flush()
            self.tlog.close()
            self.tlog = None
        for lk in self.links:
            lk.sock.close()
        if self.verifier is not None:
            self.log(f"[plant] signing counters: {self.verifier.counters.as_dict()}")
        if self.stats_path is not None:
            s = self.stats
            lat = sorted(s.setpoint_latency_us)
            data = {k: getattr(s, k) for k in ("rx_frames", "rx_bad", "rx_unknown", "rx_rejected", "rx_setpoints",
                                               "tx_frames", "lockstep_steps", "lockstep_stale",
                                               "realtime_overruns", "physics_steps", "events")}
            data["sim_time_s"] = self.st.t_us / 1e6
            data["signing"] = self.verifier is not None
            if self.verifier is not None:
                data.update(self.verifier.counters.as_dict())
            data["setpoint_latency_us_p50"] = lat[len(lat) // 2] if lat else None
            data["setpoint_latency_us_p99"] = lat[int(len(lat) * 0.99)] if lat else None
            data["final"] = {"armed": self.st.armed, "mode": ap.MODE_NAMES.get(self.st.mode),
                             "pinned": self.st.pinned, "load_mass_kg": self.st.m_l,
                             "released_kg": self.st.released_kg}
            if self.st.real is not None:
                r = self.st.real
                data["final"].update(model="realistic", quad_on_ground=bool(r.quad_on_ground),
                                     load_on_ground=bool(r.load_on_ground), cable_taut=bool(r.taut),
                                     quad_z_m=r.p_q[2], load_z_m=r.p_l[2])
            self.stats_path.write_text(json.dumps(data, indent=2) + "\n")


def serve(cfg: PlantConfig, urls: list[str], clock: Clock, **kw: Any) -> Stats:
    return PlantServer(cfg, urls, clock, **kw).run()


