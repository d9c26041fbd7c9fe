"""The MAVLink 2 vehicle server: the emulated autopilot (``sitl_plant.autopilot``) on UDP.

A thin adapter: it decodes frames, turns them into calls of the pure autopilot, advances the
physics on the chosen clock, and encodes telemetry. Frames are converted at the wire by
``longline.base.frames`` (NED / FRD on the wire, the paper's z-up frames inside). What it speaks is
listed in ``docs/mavlink.md``. The parts: ``link`` (UDP endpoints, URLs, peers), ``telemetry``
(streams and message encoding), ``commands`` (setpoints, COMMAND_LONG/INT), ``params_table``
(the parameter table, ranges from ``sitl_plant.params``), ``sensing`` (what the plant reports),
``stats`` (counters), ``receive`` (decoding and dispatch of what arrives); this module: the
server, its clocks and loops.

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

import math
import select
import signal
import struct
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import os

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from longline.base import signing as sg  # noqa: E402
from longline.base.mavwire import WireCodec  # noqa: E402
from longline.base.spin import spin_recvfrom, spin_us_error  # noqa: E402
from sitl_plant import autopilot as ap  # noqa: E402
from sitl_plant.params import PlantConfig, attitude_const, plant_const, realism_const  # noqa: E402
from sitl_plant.server.commands import RETRANSMIT_WINDOW_S, Commands  # noqa: E402,F401
from sitl_plant.server.link import PEER_TIMEOUT_S, Link, Peer, UrlError, parse_url  # noqa: E402,F401 (re-exported)
from sitl_plant.server.missions import Missions  # noqa: E402
from sitl_plant.server import physics_batch as pb  # noqa: E402
from sitl_plant.server.params_table import PARAMS, ParamDef, Parameters  # noqa: E402,F401
from sitl_plant.server.receive import Receive  # noqa: E402
from sitl_plant.server.sensing import Sensing  # noqa: E402
from sitl_plant.server.stats import Stats, write_stats  # noqa: E402
from sitl_plant.server.telemetry import (AUTOPILOT_COMP, DEFAULT_RATES_HZ, IDLE_STREAMS,  # noqa: E402,F401
                                         LOAD_COMP, LOCKSTEP_BUNDLE, REQUESTABLE, SENSORS,  # noqa: F401
                                         SYSID, make, named_values)
from sitl_plant.server.telemetry import CODECS, NAMED_VALUE, wire_values  # noqa: E402

PLANT_LINK_ID = 1  # MAVLink signing link id of everything the plant sends (one frame goes to every link)
TLOG_FLUSH_S = 0.5
BATCH_BYTES = 1400  # frames of one instant share a datagram up to this size (below a 1500-byte MTU)


def _crc16(b: bytes) -> int:
    return mavlink.x25crc(b).crc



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


# --------------------------------------------------------------------------- the server

class PlantServer(Receive, Sensing, Commands, Parameters):
    """The server: links, clock, the autopilot state; commands and parameters in their mixins."""

    def __init__(self, cfg: PlantConfig, urls: list[str], clock: Clock, tlog: Path | None = None,
                 duration_s: float | None = None, stats_path: Path | None = None,
                 start_unix_us: int | None = None, log: Callable[[str], None] | None = None,
                 signing_key: bytes | None = None, spin_us: int = 0):
        self.cfg = cfg
        self.clock = clock
        if spin_us and clock.mode != "lockstep":
            raise ValueError(f"--spin-us {spin_us}: only with --clock lockstep (in real time a report is due every period)")
        why = spin_us_error(spin_us)
        if why is not None:
            raise ValueError(why)
        self.spin_s = spin_us / 1e6  # lockstep: poll for the setpoint this long before select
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
        pb.warm_up(self.c)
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
        self._batch: list[bytes] | None = None  # frames collected by _batched
        # setpoint age (docs/performance.md): wall time from sending the load state stamped T to
        # receiving the first setpoint stamped T; and the CPU time of the flown part
        self._state_sent: dict[int, float] = {}  # time_boot_ms -> perf_counter at send
        self.setpoint_age_us: list[float] = []
        self._cpu_flight0 = math.nan  # process CPU time at the first airborne setpoint
        #: the mission store on the wire (docs/mission-protocol.md)
        self.missions = Missions(lambda m, dest: self.send(AUTOPILOT_COMP, m, dest), SYSID, AUTOPILOT_COMP, log=self.log)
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
        enc.seq = (enc.seq + 1) % 256  # (msg.pack reads the sequence number; MAVLink.send would step it)
        self._send_buf(buf, dest)

    def _send_buf(self, buf: bytes, dest: tuple[Link, tuple[str, int]] | None = None) -> None:
        """One frame to ``dest`` or to every peer; inside :meth:`_batched` the frames for every peer
        are collected and go out together (one datagram, docs/performance.md); they enter the
        tlog when they leave (after the lockstep peer has its state, not before)."""
        if dest is None and self._batch is not None:
            self._batch.append(buf)
            return
        self._write_tlog(buf)
        now = time.monotonic()
        targets = [dest] if dest else [(lk, a) for lk in self.links for a in lk.destinations(now)]
        for lk, addr in targets:
            try:
                lk.sock.sendto(buf, addr)
                self.stats.tx_frames += 1
            except OSError:
                pass

    def _batched(self, fn: Callable[..., Any], *args: Any) -> Any:
        """Run ``fn``; what it sends to every peer leaves at its end, whole frames packed into
        datagrams of at most ``BATCH_BYTES`` (a client reads the instant's frames in one read)."""
        if self._batch is not None:  # already collecting
            return fn(*args)
        self._batch = []
        try:
            return fn(*args)
        finally:
            frames_, self._batch = self._batch, None
            if frames_:
                now = time.monotonic()
                targets = [(lk, a) for lk in self.links for a in lk.destinations(now)]
                chunks, cur, size = [], [], 0
                for f in frames_:
                    if cur and size + len(f) > BATCH_BYTES:
                        chunks.append(cur)
                        cur, size = [], 0
                    cur.append(f)
                    size += len(f)
                chunks.append(cur)
                for chunk in chunks:
                    data = b"".join(chunk)
                    for lk, addr in targets:
                        try:
                            lk.sock.sendto(data, addr)
                            self.stats.tx_frames += len(chunk)
                        except OSError:
                            pass
                for f in frames_:
                    self._write_tlog(f)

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
        return make(mid, self.st, self.reading(), self.cfg, self.start_unix_us)

    def _send_named_values(self) -> None:
        t_ms = self._boot_ms()
        for name, val in named_values(self.st, self.reading()):
            self._send_values(NAMED_VALUE, LOAD_COMP, (t_ms, val, name))

    def _send_values(self, codec: WireCodec, comp: int, values: tuple, dest=None) -> None:
        """A frame of ``values`` (wire order), numbered as ``send``: packed by ``codec``
        (``longline.base.mavwire``) on an unsigned link, by pymavlink (``send``) on a signed one."""
        if self.verifier is not None:
            self.send(comp, codec.message(*values), dest)
            return
        enc = self.enc[comp]
        buf = codec.frame(SYSID, comp, enc.seq, *values)
        enc.seq = (enc.seq + 1) % 256
        self._send_buf(buf, dest)

    def send_stream(self, mid: int, dest=None) -> None:
        if dest is None:
            self._sent_at[mid] = self.st.t_us
            if mid == mavlink.MAVLINK_MSG_ID_ODOMETRY:  # the report a companion answers
                self._state_sent[self.st.t_us // 1000] = time.perf_counter()
                if len(self._state_sent) > 256:
                    del self._state_sent[next(iter(self._state_sent))]
        if mid == mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT:
            self._send_named_values()
            return
        if mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            hb_load = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GENERIC, mavlink.MAV_AUTOPILOT_INVALID,
                                                        0, 0, mavlink.MAV_STATE_ACTIVE, 3)
            self.send(LOAD_COMP, hb_load, dest)
        if mid in CODECS:
            comp, values = wire_values(mid, self.st, self.reading())
            self._send_values(CODECS[mid], comp, values, dest)
            return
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
    def poll(self, timeout: float, spin_s: float = 0.0) -> None:
        """Handle what the links received, waiting up to ``timeout`` s for it; ``spin_s``: first
        poll the (single) link's socket that long (lockstep, ``longline.base.spin``)."""
        socks = [lk.sock for lk in self.links]
        if spin_s > 0.0 and len(self.links) == 1:
            lk = self.links[0]
            try:
                got = spin_recvfrom(lk.sock, spin_s)
            except OSError:
                got = None
            if got is not None:
                self._batched(self._receive, lk, got[1], got[0])
                timeout = 0.0  # then whatever else is there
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
                self._batched(self._receive, lk, addr, data)

    # ------------------------------------------------------------------ physics
    def _batch_len(self, n: int) -> int:
        """How many of the next ``n`` physics steps may run as one compiled call
        (``physics_batch``): up to the first telemetry instant or the end of ``duration_s``."""
        t, dt = self.st.t_us, self.c.dt_us
        end = min((d for mid, d in self.next_due.items() if self.interval_us.get(mid, 0) > 0), default=t + n * dt)
        if self.duration_us is not None:
            end = min(end, self.duration_us)
        return max(1, min(n, -(-(end - t) // dt)))

    def _advance(self, n: int) -> None:
        while n > 0:
            k = self._batch_len(n) if self._delay is None else 1
            st = pb.advance_offboard(self.st, self.c, k)
            if st is None:
                k = 1
            n -= k
            mode0, armed0 = self.st.mode, self.st.armed
            if st is not None:
                self.st, events = st, ()
                self.stats.physics_steps += k - 1
            else:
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
        self.missions.lock(self.st.armed)  # the mission cannot be replaced under a flying vehicle
        self.missions.tick()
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
                self._batched(self._advance, n)
            self._housekeeping()

    def _run_lockstep(self) -> None:
        while self._running:
            self.poll(0.05, self.spin_s if self.st.armed else 0.0)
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
            write_stats(self.stats_path, self.stats, self.st, self.verifier)
            self._write_speed_stats(self.stats_path)

    def _write_speed_stats(self, path: Path) -> None:
        """Add the setpoint age percentiles and the CPU time to the stats file (docs/performance.md)."""
        import json

        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError):
            return
        age = sorted(self.setpoint_age_us)
        data["setpoint_age_us_p50"] = age[len(age) // 2] if age else None
        data["setpoint_age_us_p99"] = age[int(len(age) * 0.99)] if age else None
        data["setpoint_age_n"] = len(age)
        data["cpu_time_s"] = cpu = time.process_time()
        data["cpu_flight_s"] = None if math.isnan(self._cpu_flight0) else cpu - self._cpu_flight0  # to the end
        path.write_text(json.dumps(data, indent=2) + "\n")

def serve(cfg: PlantConfig, urls: list[str], clock: Clock, **kw: Any) -> Stats:
    return PlantServer(cfg, urls, clock, **kw).run()


