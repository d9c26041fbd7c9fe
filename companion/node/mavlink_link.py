"""The companion's MAVLink link to its autopilot (pymavlink, MAVLink 2): a thin adapter.

It keeps the latest vehicle state decoded from the autopilot's telemetry, converted from the
wire's NED/FRD to the core's frames by ``longline.base.frames``, sends attitude setpoints and
commands, and tracks command acknowledgements without blocking (the control loop must keep
streaming setpoints while a command is in flight).

URLs (:func:`pymavlink_device`), in the forms the field writes them:

=================================  =====================================================
MAVSDK                             ``udpin://HOST:PORT`` (listen), ``udpout://HOST:PORT`` (send
                                   to), ``tcpout://HOST:PORT`` (connect), ``tcpin://HOST:PORT``,
                                   ``udp://:PORT`` / ``udp://HOST:PORT`` (listen; empty host:
                                   all interfaces), ``tcp://HOST:PORT`` (connect),
                                   ``serial:///dev/ttyUSB0:57600``
pymavlink / MAVProxy               ``tcp:HOST:PORT`` (connect: ArduPilot SITL's 5760),
                                   ``udpin:HOST:PORT``, ``udp:HOST:PORT`` (listen),
                                   ``udpout:HOST:PORT``, ``tcpin:HOST:PORT``
=================================  =====================================================
"""

from __future__ import annotations

import math
import os
import select
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from companion.ardupilot import terrain_data_replies  # noqa: E402
from longline.base import frames  # noqa: E402
from longline.base import mavwire as mw  # noqa: E402
from longline.base import signing as sg  # noqa: E402
from longline.base.spin import spin_recvfrom  # noqa: E402
from longline.base.geodetic import GeoOrigin, geodetic_to_ned_m  # noqa: E402

M = mavutil.mavlink
#: state messages unpacked by struct directly on the fast path (longline.base.mavwire). They
#: bypass pymavlink's ``post_message``: no ``message_hooks``, no ``conn.messages`` entry. The load
#: tracker's NAMED_VALUE_FLOATs (30 frames/s) stay on pymavlink's parser, which keeps both for
#: them (a hook sees every one; the fuzz rig's barrier is one)
_FAST_RX = {c.id: mw.WireCodec(c) for c in (M.MAVLink_attitude_quaternion_message, M.MAVLink_local_position_ned_message,
                                            M.MAVLink_odometry_message)}
_FAST_EXTRA = {i: c.crc_extra for i, c in _FAST_RX.items()}
_FAST_SIZE = {i: c.size for i, c in _FAST_RX.items()}
#: frames of the autopilot the companion does not read (ATTITUDE once ATTITUDE_QUATERNION comes)
_SKIP = frozenset((M.MAVLINK_MSG_ID_HIGHRES_IMU, M.MAVLINK_MSG_ID_BATTERY_STATUS, M.MAVLINK_MSG_ID_SYSTEM_TIME))
_SKIP_ATTITUDE = _SKIP | {M.MAVLINK_MSG_ID_ATTITUDE}
_SETPOINT = mw.WireCodec(M.MAVLink_set_attitude_target_message)
COMPANION_SYSID = 1
COMPANION_COMPID = M.MAV_COMP_ID_ONBOARD_COMPUTER
LOAD_TRACKER_COMPID = M.MAV_COMP_ID_PERIPHERAL
COMMAND_TRIES = 5  # sends of a command without an ack, 1 s apart (10 % loss each way: 0.19^5 = 2.5e-4 fail)
COMPANION_LINK_ID = 2  # MAVLink signing link id of what the companion sends (non-zero: see install_signing)


class LinkUrlError(ValueError):
    pass


#: scheme -> (pymavlink prefix, an empty host allowed (listen on all interfaces))
_NET_SCHEMES = {
    "udpin://": ("udpin:", True), "udp://": ("udpin:", True), "udpout://": ("udpout:", False),
    "tcpout://": ("tcp:", False), "tcp://": ("tcp:", False), "tcpin://": ("tcpin:", True),
    "tcp:": ("tcp:", False), "udpin:": ("udpin:", True), "udp:": ("udpin:", True),
    "udpout:": ("udpout:", False), "tcpin:": ("tcpin:", True),
}
URL_FORMS = ("udpin://HOST:PORT, udpout://HOST:PORT, udp://[HOST]:PORT, tcpout://HOST:PORT, tcp://HOST:PORT, "
             "tcp:HOST:PORT, udpin:HOST:PORT, udpout:HOST:PORT or serial:///dev/DEVICE:BAUD")


def pymavlink_device(url: str) -> tuple[str, dict[str, Any]]:
    """The field's MAVLink URL forms (module docstring) -> pymavlink ``mavlink_connection``
    arguments ``(device, kwargs)``; :class:`LinkUrlError` names what is wrong and the forms."""
    u = url.strip()
    if u.startswith("serial:"):
        rest = u[len("serial://"):] if u.startswith("serial://") else u[len("serial:"):]
        dev, sep, baud = rest.rpartition(":")
        if not sep or not dev or not baud.isdigit() or int(baud) <= 0:
            raise LinkUrlError(f"--mavlink {url!r}: expected serial:///dev/DEVICE:BAUD (e.g. serial:///dev/ttyUSB0:57600)")
        return dev, {"baud": int(baud)}
    for scheme in sorted(_NET_SCHEMES, key=len, reverse=True):  # "udp://" before "udp:"
        if not u.startswith(scheme):
            continue
        pm, empty_host_ok = _NET_SCHEMES[scheme]
        rest = u[len(scheme):]
        host, sep, port = rest.rpartition(":")
        if host.startswith("[") and host.endswith("]"):
            host = host[1:-1]
        if not sep:
            raise LinkUrlError(f"--mavlink {url!r}: no port: expected {scheme}HOST:PORT")
        if not port.isdigit() or not 0 < int(port) < 65536:
            raise LinkUrlError(f"--mavlink {url!r}: port {port!r} is not a number in 1..65535")
        if not host:
            if not empty_host_ok:
                raise LinkUrlError(f"--mavlink {url!r}: {scheme} needs a host to connect or send to "
                                   f"(e.g. {scheme}127.0.0.1:{port})")
            host = "0.0.0.0"
        if "/" in host or ":" in host or " " in host:
            raise LinkUrlError(f"--mavlink {url!r}: host {host!r} is not a host name or IPv4 address")
        return f"{pm}{host}:{int(port)}", {}
    raise LinkUrlError(f"--mavlink {url!r}: unknown form; use {URL_FORMS}")


@dataclass
class VehicleView:
    """Latest decoded autopilot state, core frames (world z up, body FLU)."""

    heartbeat_wall: float = 0.0
    armed: bool = False
    custom_mode: int = 0
    system_status: int = 0
    sensors_ok: bool = False
    quat: tuple | None = None  # body -> world
    att_src: str = ""  # "quaternion" once ATTITUDE_QUATERNION came (then ATTITUDE is ignored)
    w_body: tuple | None = None
    att_t_us: int = -1
    p_q: tuple | None = None
    v_q: tuple | None = None
    pos_t_us: int = -1
    p_l: tuple | None = None
    v_l: tuple | None = None
    load_t_us: int = -1
    load_mass_true_kg: float = math.nan  # NAMED_VALUE_FLOAT LOAD_KG (SITL plant only)
    tension_n: float = math.nan
    landed_state: int = 0
    origin: tuple | None = None  # HOME_POSITION (lat_deg, lon_deg, alt_m)
    params: dict[str, float] = field(default_factory=dict)
    statustexts: deque = field(default_factory=lambda: deque(maxlen=200))  # (severity, text), the latest


@dataclass
class ArduPilotView:
    """What the ``ardupilot`` profile reads beyond the generic view (docs/ardupilot.md)."""

    ekf_flags: int | None = None  # EKF_STATUS_REPORT.flags
    ekf_origin: tuple | None = None  # GPS_GLOBAL_ORIGIN (lat_deg, lon_deg, alt_m)
    terrain_requests: int = 0
    terrain_replies: int = 0
    payload_heartbeat_wall: float = 0.0
    payload_reports: int = 0
    payload_lead_us: list = field(default_factory=list)  # payload stamp - newest quad stamp, on arrival


@dataclass
class PendingCommand:
    command: int
    params: tuple
    sent_wall: float
    tries: int = 1
    result: int | None = None  # MAV_RESULT once acknowledged


def install_signing(conn: Any, secret: bytes, link_id: int = COMPANION_LINK_ID,
                    params: sg.SigningParams | None = None) -> sg.Verifier:
    """MAVLink 2 signing on a pymavlink connection (docs/security.md), for every transport.

    Outgoing: pymavlink signs each frame it packs; before each send the timestamp is brought up
    to the wall clock (pymavlink only adds one per frame, so a long session would fall behind
    and a restarted receiver would take it for a replay). Incoming: every frame pymavlink has
    cut out of the byte stream goes through our :class:`longline.base.signing.Verifier` first —
    signature, then timestamp — and only an accepted frame is decoded; a refused one becomes
    BAD_DATA with reason ``signing: <why>``. pymavlink's own check is bypassed while decoding
    (it records the timestamp before checking the signature: one forged frame would lock a
    stream out). The link id is non-zero so that pymavlink never adopts one from a received
    frame (``mavfile.post_message``)."""
    mav = conn.mav
    sg.pymavlink_sign_outgoing(mav, secret, link_id, sg.timestamp_from_unix(time.time()))
    verifier = sg.Verifier(secret, params)
    decode, send = mav.decode, mav.send
    # the parser catches its own dialect's MAVError (a process may have switched the global one)
    mav_error = sys.modules[type(mav).__module__].MAVError

    def verified_decode(msgbuf: bytearray) -> Any:
        why = verifier.check(msgbuf, sg.timestamp_from_unix(time.time()))
        if why != "ok":
            raise mav_error(f"signing: {why}")
        key, mav.signing.secret_key = mav.signing.secret_key, None
        try:
            msg = decode(msgbuf)
        finally:
            mav.signing.secret_key = key
        msg._signed, msg._link_id = True, msgbuf[-13]
        return msg

    def stamped_send(msg: Any, force_mavlink1: bool = False) -> None:
        mav.signing.timestamp = sg.outgoing_timestamp(mav.signing.timestamp, sg.timestamp_from_unix(time.time()))
        send(msg, force_mavlink1=force_mavlink1)

    mav.decode, mav.send = verified_decode, stamped_send
    # mavutil replaces conn.mav (and with it this verifying decode) when a first MAVLink 2 byte
    # arrives on a MAVLink 1 connection: never let a frame of anyone's choosing do that
    conn.first_byte = False
    return verifier


class MavlinkLink:
    def __init__(self, url: str, target_system: int = 1, load_source: str = "odometry",
                 payload_sysid: int = 2, payload_compid: int = 35, signing_key: bytes | None = None,
                 source_system: int = COMPANION_SYSID):
        device, kw = pymavlink_device(url)
        self.url = url
        self.source_system = source_system  # ArduPilot: 255 (MAV_GCS_SYSID) so its GCS failsafe sees us
        if device.startswith("tcp:"):
            kw.setdefault("retries", 30)  # a SITL started just before us may not listen yet (1 s apart)
        self.conn = mavutil.mavlink_connection(device, source_system=source_system,
                                               source_component=COMPANION_COMPID, autoreconnect=True, **kw)
        self.verifier = install_signing(self.conn, signing_key) if signing_key is not None else None
        self.target_system = target_system
        self.load_source = load_source
        self.payload = (payload_sysid, payload_compid)
        self.view = VehicleView()
        self.ap = ArduPilotView()
        self.pending: dict[int, PendingCommand] = {}
        self.rx_bad = 0
        self.rx_unknown = 0  # frames of message ids the dialect does not know
        self.rx_rejected = 0  # well-formed but refused: non-finite telemetry, an ack for someone else
        # control is triggered by each load report (a load source at the control rate) or, for a
        # low-rate source, by each quad position report (the load is then estimated in between)
        self.trigger_on_position = load_source != "odometry"
        self.new_load = False  # a trigger report arrived since the control loop last looked
        self.quad_history: deque = deque(maxlen=64)  # (t_us, p_q, v_q) for matching load reports
        self.stream_step_us: dict[int, int] = {}  # message id -> smallest stamp step seen (its rate)
        self._stream_t_us: dict[int, int] = {}
        #: the fast receive and send paths (unsigned UDP; docs/performance.md)
        self._fast = signing_key is None and isinstance(self.conn, mavutil.mavudp)
        #: a spin reads the socket itself: only where mavudp.recv keeps no peer bookkeeping (udpout)
        self._spinnable = self._fast and not self.conn.udp_server and not self.conn.broadcast

    # ------------------------------------------------------------------ receive
    def poll(self, timeout: float, spin_s: float = 0.0) -> list[Any]:
        """Receive what is there (waiting up to ``timeout`` s for the first frame). ``spin_s``: on
        an unsigned ``udpout`` link, first poll the socket that long (lockstep,
        ``longline.base.spin``); elsewhere it is ignored."""
        if self._fast:
            return self._poll_fast(timeout, spin_s if self._spinnable else 0.0)
        out = []
        msg = self.conn.recv_match(blocking=True, timeout=max(0.0, timeout))
        while msg is not None:
            out.append(msg)
            self._digest(msg)
            msg = self.conn.recv_match(blocking=False)
        self._retry_commands()
        return out

    def _poll_fast(self, timeout: float, spin_s: float = 0.0) -> list[Any]:
        """``poll`` on an unsigned UDP link (docs/performance.md): a blocking ``select`` for the first
        datagram, then every datagram there; the state messages (``_FAST_RX``) are unpacked by
        ``longline.base.mavwire``, the frames the companion never reads (``_SKIP``) are dropped
        unparsed, everything else goes through pymavlink's parser as before."""
        conn, out = self.conn, []
        first = None
        if timeout > 0 and spin_s > 0:
            try:
                first = spin_recvfrom(conn.port, spin_s)
            except OSError:  # (ECONNREFUSED while the peer is away: select and mavudp.recv take it as before)
                first = None
        if timeout > 0 and first is None:
            try:
                select.select([conn.port], [], [], timeout)
            except InterruptedError:
                pass
        mav = conn.mav
        skip = _SKIP_ATTITUDE if self.view.att_src == "quaternion" else _SKIP
        for _ in range(1000):
            data, first = (conn.recv() if first is None else first[0]), None
            if not data:
                break
            for msgid, sysid, compid, payload, frame in mw.split(data, _FAST_EXTRA, _FAST_SIZE):
                if msgid >= 0:
                    msg = _FAST_RX[msgid].decode(payload, sysid, compid)
                elif mw.frame_id(frame, self.target_system, M.MAV_COMP_ID_AUTOPILOT1) in skip:
                    continue  # not read by the companion (the full parser would check its CRC)
                else:
                    for msg in mav.parse_buffer(frame) or ():
                        conn.post_message(msg)
                        out.append(msg)
                        self._digest(msg)
                    continue
                out.append(msg)
                self._digest(msg)
        self._retry_commands()
        return out

    def _digest(self, msg: Any) -> None:
        t = msg.get_type()
        if t == "BAD_DATA":
            if not str(getattr(msg, "reason", "")).startswith("signing:"):  # those are counted by the verifier
                self.rx_bad += 1
            return
        if t.startswith("UNKNOWN"):
            self.rx_unknown += 1
            return
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        v = self.view
        if sysid == self.target_system and compid == M.MAV_COMP_ID_AUTOPILOT1:
            if not self._acceptable(t, msg):
                self.rx_rejected += 1
                return
            if t == "HEARTBEAT":
                v.heartbeat_wall = time.monotonic()
                v.armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
                v.custom_mode = msg.custom_mode
                v.system_status = msg.system_status
            elif t == "SYS_STATUS":
                v.sensors_ok = bool(msg.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK)
            elif t == "ATTITUDE_QUATERNION":
                q = (msg.q1, msg.q2, msg.q3, msg.q4)
                n = math.sqrt(sum(x * x for x in q))
                if abs(n - 1.0) > 1e-6:  # beyond float32 rounding: normalise (|q| is within [0.9, 1.1])
                    q = tuple(x / n for x in q)
                v.quat = frames.quat_world_flu_from_ned_frd(q)
                v.w_body = frames.flu_from_frd((msg.rollspeed, msg.pitchspeed, msg.yawspeed))
                v.att_t_us = msg.time_boot_ms * 1000
                v.att_src = "quaternion"
                self._stream_seen(M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, v.att_t_us)
            elif t == "LOCAL_POSITION_NED":
                v.p_q = frames.world_from_ned((msg.x, msg.y, msg.z))
                v.v_q = frames.world_from_ned((msg.vx, msg.vy, msg.vz))
                v.pos_t_us = msg.time_boot_ms * 1000
                self._stream_seen(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, v.pos_t_us)
                self.quad_history.append((v.pos_t_us, v.p_q, v.v_q))
                if self.trigger_on_position:
                    self.new_load = True
            elif t == "ATTITUDE" and v.att_src != "quaternion":  # ArduPilot streams ATTITUDE (euler)
                v.quat = frames.quat_world_flu_from_ned_frd(frames.quat_from_euler(msg.roll, msg.pitch, msg.yaw))
                v.w_body = frames.flu_from_frd((msg.rollspeed, msg.pitchspeed, msg.yawspeed))
                v.att_t_us = msg.time_boot_ms * 1000
            elif t == "HOME_POSITION":
                v.origin = (msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
            elif t == "GPS_GLOBAL_ORIGIN":
                self.ap.ekf_origin = (msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
            elif t == "EKF_STATUS_REPORT":
                self.ap.ekf_flags = msg.flags
            elif t == "TERRAIN_REQUEST":
                self._terrain(msg)
            elif t == "EXTENDED_SYS_STATE":
                v.landed_state = msg.landed_state
            elif t == "COMMAND_ACK":
                pc = self.pending.get(msg.command)
                if pc is not None and msg.result != M.MAV_RESULT_IN_PROGRESS:
                    pc.result = msg.result
            elif t == "PARAM_VALUE":
                pid = msg.param_id.decode() if isinstance(msg.param_id, bytes) else msg.param_id
                v.params[pid.rstrip("\x00")] = float(msg.param_value)
            elif t == "STATUSTEXT":
                text = msg.text.decode(errors="replace") if isinstance(msg.text, bytes) else msg.text
                v.statustexts.append((msg.severity, text.rstrip("\x00")))
        elif sysid == self.target_system and compid == LOAD_TRACKER_COMPID:
            if t == "ODOMETRY" and self.load_source == "odometry":
                if msg.frame_id == M.MAV_FRAME_LOCAL_NED and all(
                        math.isfinite(x) for x in (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)):
                    v.p_l = frames.world_from_ned((msg.x, msg.y, msg.z))
                    v.v_l = frames.world_from_ned((msg.vx, msg.vy, msg.vz))
                    v.load_t_us = msg.time_usec
                    self._stream_seen(M.MAVLINK_MSG_ID_ODOMETRY, v.load_t_us)
                    if not self.trigger_on_position:
                        self.new_load = True
            elif t == "NAMED_VALUE_FLOAT":
                if not math.isfinite(msg.value):
                    self.rx_rejected += 1
                    return
                name = msg.name.decode() if isinstance(msg.name, bytes) else msg.name
                name = name.rstrip("\x00")
                if name == "LOAD_KG":
                    v.load_mass_true_kg = float(msg.value)
                elif name == "TENSION_N":
                    v.tension_n = float(msg.value)
        elif (sysid, compid) == self.payload and t == "GLOBAL_POSITION_INT" and self.load_source == "payload":
            self._payload_report(msg)
        elif (sysid, compid) == self.payload and t == "HEARTBEAT":
            self.ap.payload_heartbeat_wall = time.monotonic()

    def _acceptable(self, t: str, msg: Any) -> bool:
        """Refuse autopilot telemetry the view must not hold (the core takes finite numbers and a
        unit attitude quaternion) and acknowledgements addressed to another system/component."""
        if t == "ATTITUDE":
            return all(math.isfinite(x) for x in (msg.roll, msg.pitch, msg.yaw, msg.rollspeed, msg.pitchspeed,
                                                   msg.yawspeed))
        if t == "ATTITUDE_QUATERNION":
            q = (msg.q1, msg.q2, msg.q3, msg.q4)
            if not all(math.isfinite(x) for x in (*q, msg.rollspeed, msg.pitchspeed, msg.yawspeed)):
                return False
            return 0.9 <= math.sqrt(sum(x * x for x in q)) <= 1.1  # the window the plant takes setpoints in
        if t == "LOCAL_POSITION_NED":
            return all(math.isfinite(x) for x in (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz))
        if t == "PARAM_VALUE":
            return math.isfinite(msg.param_value)
        if t == "COMMAND_ACK":  # target fields 0: an autopilot that does not fill them in
            return (msg.target_system in (0, self.source_system)
                    and msg.target_component in (0, COMPANION_COMPID))
        return True

    def _payload_report(self, msg: Any) -> None:
        """ArduPilot's SITL slung payload: its own MAVLink system, GLOBAL_POSITION_INT at 10 Hz.

        Converted about the EKF origin (GPS_GLOBAL_ORIGIN, else HOME) with ArduPilot's own
        projection (``longline.base.geodetic``), so that it lands in the frame of the vehicle's
        LOCAL_POSITION_NED. Its stamp is on the vehicle's clock but arrives ahead of the
        vehicle's streams (docs/ardupilot.md): ``quad_at`` waits for the quad state of that stamp."""
        o = self.ap.ekf_origin or self.view.origin
        if o is None:
            return
        vals = (msg.lat, msg.lon, msg.alt, msg.vx, msg.vy, msg.vz)
        if not all(math.isfinite(x) for x in vals):
            self.rx_rejected += 1
            return
        p_ned = geodetic_to_ned_m(GeoOrigin(*o), msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)
        self.view.p_l = frames.world_from_ned(p_ned)
        self.view.v_l = frames.world_from_ned((msg.vx / 100.0, msg.vy / 100.0, msg.vz / 100.0))
        self.view.load_t_us = msg.time_boot_ms * 1000
        self.ap.payload_reports += 1
        if self.view.pos_t_us >= 0 and len(self.ap.payload_lead_us) < 100000:
            self.ap.payload_lead_us.append(self.view.load_t_us - self.view.pos_t_us)

    def _terrain(self, msg: Any) -> None:
        """TERRAIN_REQUEST: flat terrain at the EKF origin's (else HOME's) altitude, one
        TERRAIN_DATA per bit of the mask (the SITL payload falls only when these are answered)."""
        o = self.ap.ekf_origin or self.view.origin
        if o is None:
            return
        self.ap.terrain_requests += 1
        for lat, lon, spacing, bit, data in terrain_data_replies(msg.lat, msg.lon, msg.grid_spacing, msg.mask, o[2]):
            self.conn.mav.terrain_data_send(lat, lon, spacing, bit, list(data))
            self.ap.terrain_replies += 1

    def _stream_seen(self, msg_id: int, t_us: int) -> None:
        """Track the smallest step between stamps of a state stream: its rate, as it arrives."""
        last = self._stream_t_us.get(msg_id)
        self._stream_t_us[msg_id] = t_us
        if last is not None and t_us > last:
            self.stream_step_us[msg_id] = min(t_us - last, self.stream_step_us.get(msg_id, t_us - last))

    def external_load(self, t_us: int, p_world: tuple, v_world: tuple) -> None:
        """A load report from outside MAVLink (the Zenoh load source), core frames."""
        self.view.p_l, self.view.v_l, self.view.load_t_us = p_world, v_world, t_us

    def quad_at(self, t_us: int) -> tuple | None:
        """The quad's (p, v) at ``t_us``: a report within 5 ms, else interpolated between the two
        reports around it (at most 60 ms apart); None when ``t_us`` is not covered yet."""
        hist = self.quad_history
        best = None
        for t, p, vv in hist:
            if best is None or abs(t - t_us) < abs(best[0] - t_us):
                best = (t, p, vv)
        if best is not None and abs(best[0] - t_us) <= 5000:
            return best[1], best[2]
        for (ta, pa, va), (tb, pb, vb) in zip(list(hist), list(hist)[1:]):
            if ta <= t_us <= tb and 0 < tb - ta <= 60000:
                w = (t_us - ta) / (tb - ta)
                return (tuple(a + w * (b - a) for a, b in zip(pa, pb)), tuple(a + w * (b - a) for a, b in zip(va, vb)))
        return None

    # ------------------------------------------------------------------ send
    def heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                     M.MAV_STATE_ACTIVE)

    def send_setpoint(self, t_ms: int, quat_world_flu: tuple, w_body_flu: tuple, thrust01: float,
                      ignore_rates: bool = False) -> None:
        """SET_ATTITUDE_TARGET; ``ignore_rates``: type_mask 7, attitude and thrust only (ArduPilot:
        its own attitude controller makes the rates; a feed-forward from eq (29)'s filtered
        derivative of the attitude setpoint kicked the SITL into a flip at a location switch)."""
        q = frames.quat_ned_frd_from_world_flu(quat_world_flu)
        w = (0.0, 0.0, 0.0) if ignore_rates else frames.frd_from_flu(w_body_flu)
        # time_boot_ms is a uint32 that wraps (after 49.7 days; sooner if the stamps are Unix time)
        if self._fast:  # the bytes pymavlink would send, packed by longline.base.mavwire
            mav = self.conn.mav
            buf = _SETPOINT.frame(mav.srcSystem, mav.srcComponent, mav.seq, int(t_ms) % 2**32, *q, w[0], w[1], w[2],
                                  thrust01, self.target_system, M.MAV_COMP_ID_AUTOPILOT1, 7 if ignore_rates else 0)
            self.conn.write(buf)
            mav.seq = (mav.seq + 1) % 256
            mav.total_packets_sent += 1
            mav.total_bytes_sent += len(buf)
            return
        self.conn.mav.set_attitude_target_send(int(t_ms) % 2**32, self.target_system, M.MAV_COMP_ID_AUTOPILOT1,
                                               7 if ignore_rates else 0, list(q), w[0], w[1], w[2], thrust01)

    def command(self, command: int, *params: float) -> PendingCommand:
        """Send COMMAND_LONG; the returned record gets ``result`` when the ack arrives."""
        p = tuple(float(x) for x in params) + (0.0,) * (7 - len(params))
        self.conn.mav.command_long_send(self.target_system, M.MAV_COMP_ID_AUTOPILOT1, command, 0, *p)
        pc = PendingCommand(command, p, time.monotonic())
        self.pending[command] = pc
        return pc

    def _retry_commands(self) -> None:
        now = time.monotonic()
        for pc in list(self.pending.values()):
            if pc.result is None and now - pc.sent_wall > 1.0 and pc.tries < COMMAND_TRIES:
                self.conn.mav.command_long_send(self.target_system, M.MAV_COMP_ID_AUTOPILOT1, pc.command,
                                                pc.tries, *pc.params)
                pc.tries += 1
                pc.sent_wall = now

    def request_param(self, name: str) -> None:
        self.conn.mav.param_request_read_send(self.target_system, M.MAV_COMP_ID_AUTOPILOT1, name.encode(), -1)

    def set_param(self, name: str, value: float) -> None:
        self.conn.mav.param_set_send(self.target_system, M.MAV_COMP_ID_AUTOPILOT1, name.encode(), float(value),
                                     M.MAV_PARAM_TYPE_REAL32)

    def set_interval(self, msg_id: int, rate_hz: float) -> PendingCommand:
        return self.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate_hz)

    def close(self) -> None:
        try:
            self.conn.close()
        except Exception:  # noqa: BLE001
            pass
