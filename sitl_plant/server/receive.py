"""What arrives at the plant: signing check, per-peer parsing (a fast path for a datagram of
setpoints, decoded by ``longline.base.mavwire``; pymavlink's parser for anything else) and the
dispatch of each message to the mission protocol, the setpoint and command handlers
(``commands``), the parameter table (``params_table``) and TIMESYNC.

A mixin of ``sitl_plant.server.plant_server.PlantServer`` (like ``Sensing``, ``Commands`` and
``Parameters``): it uses the server's links, stats, tlog, clock, verifier and state. A malformed
frame or a handler's error is counted and logged, never fatal.
"""

from __future__ import annotations

import math
import os
import time
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from longline.base import mavwire as mw  # noqa: E402
from longline.base import signing as sg  # noqa: E402
from sitl_plant.server.link import Link, Peer  # noqa: E402
from sitl_plant.server.params_table import PARAMS  # noqa: E402
from sitl_plant.server.telemetry import AUTOPILOT_COMP, IDLE_STREAMS, LOAD_COMP, SYSID  # noqa: E402

_SETPOINT = mw.WireCodec(mavlink.MAVLink_set_attitude_target_message)
_RX_EXTRA = {_SETPOINT.id: _SETPOINT.crc_extra}
_RX_SIZE = {_SETPOINT.id: _SETPOINT.size}


class Receive:
    """Decoding and dispatch of received datagrams (mixin of ``PlantServer``)."""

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
        fast = self._fast_decode(data) if self.verifier is None else None
        if fast is not None:
            for msg, frame in fast:
                self.stats.rx_frames += 1
                self._write_tlog(frame)
                try:
                    self._handle(lk, addr, msg)
                except Exception as e:  # noqa: BLE001 - counted and logged, never fatal
                    self.stats.rx_bad += 1
                    self.log(f"[plant] error handling {msg.get_type()}: {type(e).__name__}: {e}")
            return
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

    def _fast_decode(self, data: bytes) -> list[tuple[Any, bytes]] | None:
        """A datagram of setpoints only, decoded by ``longline.base.mavwire`` (``(message, frame)``
        each); None for anything else (pymavlink's parser then takes the whole datagram)."""
        parts = mw.split(data, _RX_EXTRA, _RX_SIZE)
        if any(p[0] < 0 for p in parts):
            return None
        return [(_SETPOINT.decode(payload, sysid, compid), frame) for _, sysid, compid, payload, frame in parts]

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
        if self.missions.handle(msg, (lk, addr)):  # the mission protocol (sitl_plant.server.missions)
            return
        name = msg.get_type()
        if name == "SET_ATTITUDE_TARGET":
            sent = self._state_sent.pop(msg.time_boot_ms, None)
            if sent is not None and len(self.setpoint_age_us) < 1_000_000:
                self.setpoint_age_us.append((time.perf_counter() - sent) * 1e6)
            if math.isnan(self._cpu_flight0) and self.st.armed and not self.st.pinned:
                self._cpu_flight0 = time.process_time()  # (slow in some sandboxes: read twice per run)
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
