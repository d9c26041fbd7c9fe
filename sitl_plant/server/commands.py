"""What the plant does with the frames it acts on: SET_ATTITUDE_TARGET (offboard setpoints,
and the lockstep clock) and COMMAND_LONG / COMMAND_INT (arm, mode, land, gripper, message
intervals and requests). Each turns into a call of the pure autopilot (``sitl_plant.autopilot``);
a mixin of ``PlantServer`` (it uses the server's state, ``send``, ``event`` and the clock)."""

from __future__ import annotations

import math
import time
import os

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402
from typing import Any  # noqa: E402

from longline.base import frames  # noqa: E402
from sitl_plant import autopilot as ap  # noqa: E402
from sitl_plant.server.telemetry import AUTOPILOT_COMP, DEFAULT_RATES_HZ, REQUESTABLE, SYSID  # noqa: E402

RETRANSMIT_WINDOW_S = 5.0  # a command retransmission (confirmation > 0) this soon after the original


class Commands:
    """``PlantServer``'s setpoint and command handlers."""

    # setpoints -------------------------------------------------------------
    def _on_setpoint(self, msg: Any) -> None:
        if not (msg.target_system in (0, SYSID) and msg.target_component in (0, AUTOPILOT_COMP)):
            self._rejected("SET_ATTITUDE_TARGET for another vehicle")
            return
        mask = msg.type_mask
        q0, q1, q2, q3 = (float(x) for x in msg.q)  # (written out: this runs every control period)
        wr, wp, wy, thr = msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate, msg.thrust
        fin = math.isfinite
        if not (fin(q0) and fin(q1) and fin(q2) and fin(q3) and fin(wr) and fin(wp) and fin(wy) and fin(thr)):
            self._rejected("SET_ATTITUDE_TARGET with NaN/inf")
            return
        att_ignored = bool(mask & mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE)
        nq = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        if not att_ignored and not 0.9 <= nq <= 1.1:
            self._rejected(f"SET_ATTITUDE_TARGET |q| = {nq:.3g}")
            return
        if abs(wr) > 50.0 or abs(wp) > 50.0 or abs(wy) > 50.0:
            self._rejected("SET_ATTITUDE_TARGET body rate > 50 rad/s")
            return
        thr_ignored = bool(mask & mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE)
        if not thr_ignored and not 0.0 <= thr <= 1.0:
            self._rejected(f"SET_ATTITUDE_TARGET thrust {thr:.3g} outside 0..1")
            return
        w_frd = (0.0 if mask & mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE else wr,
                 0.0 if mask & mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE else wp,
                 0.0 if mask & mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE else wy)
        quat = None if att_ignored else frames.quat_world_flu_from_ned_frd((q0 / nq, q1 / nq, q2 / nq, q3 / nq))
        prev = self.st.sp
        thrust_n = (prev.thrust_n if prev else 0.0) if thr_ignored else thr * self.c.mp.max_thrust_n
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
            want = amount if amount is not None else self.c.mp.gripper_release_kg
            if self.st.real is None and (want <= 0.0 or want >= self.st.m_l):  # issue 12 item 3
                why = (f"release denied: a full release ({self.st.m_l:.3f} kg) needs a load to fall; "
                       "the paper plant's taut-cable model (realism.model: paper) cannot fly without "
                       "one: use realism.model: realistic, or release less than the whole load")
                self._last_release = (key, time.monotonic(), denied)
                self._ack(lk, addr, msg, denied)
                self.stats.events.append(f"{self.st.t_us / 1e6:.3f} {why}")
                self.log(f"[plant t={self.st.t_us / 1e6:.3f}s] {why}")
                self.statustext(M.MAV_SEVERITY_WARNING, "full release refused: needs model realistic")
                return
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
