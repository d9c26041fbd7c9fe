"""The companion process: flies a mission against a MAVLink autopilot.

State machine (``Companion.phase``)::

    connecting -> idle -(mission + start)-> starting -> flying -> landing -> idle | done
                      any flying phase -(abort)-> landing (hold, then land)   -(land)-> landing
    link-lost: no heartbeat for 3 s — stop commanding, report; when heartbeats return: idle
      (disarmed), landing (its land command was out) or vehicle-busy
    vehicle-busy: the vehicle is armed in a flight this process is not flying (found so at
      start-up, armed while idle, back from link-lost): report it, command nothing, refuse
      start, drop --start; land -> landing; abort -> landing (hold, then land), or a disarm on
      the ground; -> idle once it is disarmed (docs/companion.md "Restart mid-flight")

Time comes from the autopilot's stamps (``time_boot_ms`` / ``time_usec`` of the state it
reports), never from the companion's clock: the control law runs once per load report whose
stamp advanced by at least 0.9 control periods, with the measured dt. In ``starting`` the
setpoint for the vehicle at rest is streamed (the law is evaluated but its state is not
advanced) while the vehicle is armed and switched to offboard; the flight's t = 0 is the first
state after the offboard switch was acknowledged. While a command waits for its
acknowledgement the next setpoint is held back (at most 0.2 s), which makes lockstep flights
deterministic.

The mission's mass events become payload releases: when an event's trigger holds the companion
sends MAV_CMD_DO_GRIPPER (release, param3 = the amount in kg); a positive change cannot be flown.
"""

from __future__ import annotations

import math
import queue
import signal
import time
from pathlib import Path
from typing import Any, Callable

from companion import ground_ops
from companion.controller import Measurement, companion_init, companion_step
from companion.node import request as rq
from companion.node.ardupilot_flight import ArduPilotFlight
from companion.node.flights import ManyFlights
from companion.node.lifecycle import BootWatch, OverrunMonitor
from companion.node.mavlink_link import M, MavlinkLink
from companion.node.measure import LoadMeasurement
from companion.node.mission_download import DEFERRED, AutopilotMission
from companion.node.profiles import PROFILES, Profile, land_custom_mode, mode_name
from companion.node.record import FlightRecorder, companion_row
from companion.node.request import (BUSY, MIN_FLYABLE_LOAD_KG, START_TOLERANCE_M, Request,  # noqa: F401
                                    RequestError, mission_for_mavlink)  # (re-exported: companion.node.main)
from companion.node.vehicle import LinkSetup, vehicle_text
from companion.safety import is_within_envelope
from longline.base import vec as v
from longline.records.columns import C_EP, C_PSIQ, INDEX
from mission.compile import ControlSetup, control_setup
from mission.schema import Mission

HEARTBEAT_LOSS_S = 3.0
LANDING_TIMEOUT_S = 60.0  # vehicle time from the land command to the disarm
#: log columns published in every telemetry/state sample (None until flying)
STATE_FIELDS = ("t_s", "load_x_m", "load_y_m", "load_z_m", "load_vx_m_s", "load_vy_m_s", "load_vz_m_s",
                "quad_x_m", "quad_y_m", "quad_z_m", "ref_x_m", "ref_y_m", "ref_z_m", "q_x", "q_y", "q_z",
                "qd_x", "qd_y", "qd_z", "mass_est_kg", "mass_true_kg", "thrust_n", "psi_q", "psi_r",
                "load_pos_err_m", "tension_n", "cable_taut")
ACK_HOLD_S = 0.2
ABORT_HOLD_S = 2.0


class Companion(ManyFlights):
    def __init__(self, link: MavlinkLink, vehicle: str, profile: str = "longline",
                 rate_hz: float | None = None, out_dir: Path | None = None,
                 bus: Any = None, exit_when_done: bool = False,
                 log: Callable[[str], None] | None = None, load_rate_hz: float | None = None,
                 load_key: str | None = None, set_params: bool = False):
        self.link = link
        self.vehicle = vehicle
        self.load_rate_hz = load_rate_hz
        self.load_key = load_key or f"longline/{vehicle}/load"
        self.profile: Profile = PROFILES[profile]
        self.rate_hz = rate_hz
        self.out_dir = out_dir
        self.bus = bus
        self.exit_when_done = exit_when_done
        self.log = log or (lambda s: print(s, flush=True))
        self.requests: queue.Queue[Request] = queue.Queue()
        self.phase = "connecting"
        self.mission: Mission | None = None
        self.setup: ControlSetup | None = None  # the mission's compiled law (mission.compile)
        self.max_thrust_n: float | None = None
        self.cst = None
        self.t0_us: int | None = None
        self.t_ctrl_us = -1
        # --out: one folder per flight and OUT/flights.csv; OUT itself for a one-flight process
        self.record = FlightRecorder(out_dir, on_error=lambda text: self.event("error", text),
                                     per_flight=not exit_when_done)
        self.uploaded: Mission | None = None  # the mission as uploaded (self.mission: as placed)
        self.reason = ""  # why the flight in progress ended as it did (summary.json "reason")
        self._overrun: OverrunMonitor | None = None  # the flight's lost periods (lifecycle)
        self._boot = BootWatch()  # the autopilot's clock going back: it rebooted
        self._lost_phase = ""  # the phase when the heartbeat was lost
        self.fired: list[bool] = []
        self.in8_since_us: int | None = None
        self.location = 0
        self.status = "idle"
        self.landing_cmd_sent = False
        self.abort_land_at: float | None = None
        self._stop = False
        self.autostart = False  # start the mission as soon as the autopilot is ready
        self._landing_since_us: int | None = None
        self._meas = LoadMeasurement()  # the law's measurement from the link's reports
        self.link_setup = LinkSetup(link, self.profile, self.event)
        self.load_samples: queue.Queue = queue.Queue()  # Zenoh load source -> control loop
        self._last_sp = None
        self._last_hb_sent = 0.0
        self._last_state_pub_us = -10**12
        self._offboard_ack = False
        self._link_lost = False
        self._wall0 = time.perf_counter()
        self.deadline_misses = 0
        self.ctrl_periods = 0
        self._busy_seen: tuple | None = None  # vehicle-busy: the vehicle state last reported
        self._busy_landing = False  # landing (or abort) commanded for a vehicle found busy
        #: the ardupilot profile's hooks (docs/ardupilot.md); None on the other profiles
        self.ap = ArduPilotFlight(self, set_params) if profile == "ardupilot" else None
        #: the autopilot's mission: download, progress, route releases, geofence (mission_download)
        self.apm = AutopilotMission(self)

    @property
    def rows(self) -> list[list[float]]:
        """Log rows of the flight in progress (or the last one)."""
        return self.record.rows

    @property
    def result(self) -> dict | None:
        """``summary.json`` of the latest flight (None before one ended)."""
        return self.record.result

    # ---------------------------------------------------------------- requests (any thread)
    def submit(self, kind: str, payload: Any, timeout: float = 5.0) -> tuple[bool, str]:
        """Hand a request to the control loop and wait for its answer (thread-safe)."""
        r = Request(kind, payload)
        self.requests.put(r)
        try:
            return r.done.get(timeout=timeout)
        except queue.Empty:
            r.abandoned = True
            return False, "companion busy: no answer within the timeout"

    def _serve_requests(self) -> None:
        while True:
            try:
                r = self.requests.get_nowait()
            except queue.Empty:
                return
            try:
                msg = self._apply(r)
                if msg is not DEFERRED:  # (a mission download answers when it ends)
                    r.done.put((True, msg))
            except RequestError as e:
                r.done.put((False, str(e)))
            except Exception as e:  # noqa: BLE001 - a request must never stop the flight
                r.done.put((False, f"internal error: {type(e).__name__}: {e}"))

    def _apply(self, r: Request) -> str:
        """Serve one request: the checks of ``companion.node.request`` refuse (nothing changed),
        then the loop acts."""
        view = self.link.view
        if r.kind == "mission":
            m = r.payload
            rq.check_mission(self.phase, m)
            self.setup = control_setup(m)
            self.mission = self.uploaded = m
            note = " (kept: start is refused until the busy vehicle is disarmed)" if self.phase == BUSY else ""
            self.event("mission", f"mission {m.name!r} accepted{note}")
            return f"mission {m.name!r} accepted{note}"
        cmd, args = r.payload
        if cmd == "status":
            return self.status_text()
        if cmd == "start" and self.apm.wanted(args):
            if self.phase != "idle" or view.armed:
                raise RequestError(f"start refused: the vehicle is {self.phase}"
                                   + (" and armed" if view.armed else ""))
            return self.apm.start_download(r, "start command")
        if cmd == "start":
            self._place_for_start()
            rq.check_start(self.phase, view, self.vehicle_text(), self.mission, self.max_thrust_n,
                           self.profile.thrust_param, self.params_verified(),
                           tuple(n for n, _, _ in self.profile.required_params))
            if self.ap is not None:
                self.ap.check_start()
            self._begin_start()
            return "start accepted"
        if cmd == "release-load":
            amount = rq.check_release(self.phase, args, self.cst.m_hat if self.cst is not None else None,
                                      self.mission, self.fired)  # 0.0: a full release
            self._release(amount, "command")
            self.record.mark_release(None)
            return "release-load accepted"
        if cmd == "abort" and self.phase == BUSY:
            return self._busy_abort()
        if cmd == "land" and self.phase == BUSY:
            rq.check_busy_land(view.landed_state == M.MAV_LANDED_STATE_ON_GROUND)
            self._busy_landing = True
            self._land("land command for the vehicle found busy")
            return "land accepted"
        if cmd == "abort":
            rq.check_abort(self.phase)
            self._abort("abort command")
            return "abort accepted: hold, then land"
        if cmd == "land":
            rq.check_land(self.phase)
            if self.status == "flying":  # before the mission's end: summary.json says so
                self.status = "landed-early"
                self.reason = f"land command in location {self.location}"
            self._land("land command")
            return "land accepted"
        raise rq.unknown_command(cmd)

    def status_text(self) -> str:
        return (f"phase={self.phase} mission={self.mission.name if self.mission else None} "
                f"location={self.location} armed={self.link.view.armed} "
                f"mode={mode_name(self.profile, self.link.view.custom_mode)}")

    def vehicle_text(self) -> str:
        """The vehicle as its autopilot reports it: armed, mode, system status, landed state."""
        return vehicle_text(self.link.view, self.profile)

    # ---------------------------------------------------------------- events / telemetry
    def event(self, kind: str, text: str) -> None:
        self.log(f"[companion {self._t_s():.3f}s] {text}")
        if self.bus is not None:
            self.bus.publish_event({"kind": kind, "text": text, "phase": self.phase,
                                    "t_us": self._stamp_us()})

    def _stamp_us(self) -> int:
        return max(self.link.view.load_t_us, self.link.view.att_t_us, 0)

    def _t_s(self) -> float:
        return 0.0 if self.t0_us is None else (self._stamp_us() - self.t0_us) / 1e6

    # ---------------------------------------------------------------- phases
    def _begin_start(self) -> None:
        self.link.pending.clear()  # acknowledgements of an earlier flight say nothing about this one
        self.phase = "starting"
        self._offboard_ack = False
        self.cst = None
        self.t0_us = None
        # nothing of an earlier flight (or of an earlier boot of the autopilot) is carried over
        self.t_ctrl_us = -1
        self._meas = LoadMeasurement()
        self._overrun = None
        self.reason = ""
        self.location = 0
        self.record.clear(self.mission)
        self._choose_heading()
        self.fired = [False] * len(self.mission.events)
        self.in8_since_us = None
        self.landing_cmd_sent = False
        self.abort_land_at = None
        self.status = "flying"
        self.apm.begin_flight(self.mission)
        self.event("phase", "starting: streaming setpoints, arming")

    def _land(self, why: str) -> None:
        if self.profile.land_mode is None:
            self.link.command(M.MAV_CMD_NAV_LAND)
        else:
            self.link.command(M.MAV_CMD_DO_SET_MODE, 1, *self.profile.land_mode)
        self.landing_cmd_sent = True
        self.phase = "landing"
        self._landing_since_us = self._stamp_us()
        self.event("phase", f"landing ({why})")

    def _abort(self, why: str) -> None:
        self.link.command(M.MAV_CMD_DO_SET_MODE, 1, *self.profile.hold_mode)
        self.phase = "landing"
        self._landing_since_us = self._stamp_us()
        self.status = "diverged" if self.status == "diverged" else "aborted"
        self.reason = self.reason or why
        self.abort_land_at = time.monotonic() + ABORT_HOLD_S
        self.event("phase", f"{why}: hold, then land")

    def _release(self, amount_kg: float, why: str) -> None:
        if self.ap is not None and amount_kg and self.ap.release(amount_kg):
            self.event("release", f"release {amount_kg:.3f} kg: SIM_SLUP_WEIGHT lowered by PARAM_SET ({why})")
            return
        self.link.command(M.MAV_CMD_DO_GRIPPER, 1, M.GRIPPER_ACTION_RELEASE, amount_kg)
        self.event("release", f"release-load {amount_kg:.3f} kg ({why})" if amount_kg else
                   f"release-load: gripper open, the whole load ({why})")

    def _busy_key(self) -> tuple:
        view = self.link.view
        return view.armed, view.custom_mode, view.system_status, view.landed_state

    def _enter_busy(self, why: str) -> None:
        """The vehicle is armed in a flight this process is not flying. It has no state of that
        flight (estimate, mission clock, location), so it takes no control, offboard or other,
        not even of a vehicle in failsafe hold: it reports, and obeys only land and abort."""
        self.phase = BUSY
        self._last_sp = None  # nothing of an earlier flight is ever sent again
        self.landing_cmd_sent = False
        self.abort_land_at = None
        self._landing_since_us = None
        self._busy_landing = False
        self._busy_seen = self._busy_key()
        dropped = ""
        if self.autostart:
            self.autostart = False
            dropped = "; --start dropped: a mission starts only on a start command"
        self.event("phase", f"vehicle-busy ({why}): the vehicle is {self.vehicle_text()}; not resuming or "
                            f"sending any mission, not taking control; land and abort accepted{dropped}")

    def _busy_tick(self) -> None:
        if not self.link.view.armed:
            # --exit-when-done: a flight of this process that ended busy (a lost link) is over too
            self.phase = "done" if self.exit_when_done and self.record.result is not None else "idle"
            self.event("phase", f"{self.phase}: the vehicle found busy is disarmed ({self.vehicle_text()})")
            return
        key = self._busy_key()
        if key != self._busy_seen:
            self._busy_seen = key
            self.event("vehicle", f"vehicle-busy: the vehicle is {self.vehicle_text()}")

    def _busy_abort(self) -> str:
        """abort for a vehicle found busy: disarm on the ground; nothing while it lands; else
        hold, then land."""
        view = self.link.view
        if view.landed_state == M.MAV_LANDED_STATE_ON_GROUND:
            self.link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
            self.event("phase", "abort: the vehicle found busy is on the ground: disarming")
            return "abort accepted: disarming (the vehicle is on the ground)"
        if view.custom_mode == land_custom_mode(self.profile):
            return "abort accepted: the vehicle is already landing; nothing changed"
        status = self.status  # the status of this process's last flight, not of this one
        self._busy_landing = True
        self._abort("abort command for the vehicle found busy")
        self.status = status
        return "abort accepted: hold, then land"

    def request_stop(self, *_: Any) -> None:
        self._stop = True

    # ---------------------------------------------------------------- the loop
    def step(self, timeout: float = 0.01) -> None:
        """One pass of the loop: receive (waiting up to ``timeout`` s), serve requests, tick."""
        msgs = self.link.poll(timeout)
        self._count_reports(msgs)  # the overrun monitor's reports (flights.py)
        self.apm.feed(msgs)
        self._serve_requests()
        self.apm.tick()
        self._tick()

    def run(self) -> dict | None:
        old = {s: signal.signal(s, self.request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            while not self._stop:
                self.step(0.01)
                if self.phase == "done":
                    break
            if self._stop and self.phase in ("starting", "flying"):
                self._abort("stopped (signal)")
                t_end = time.monotonic() + 1.0
                while time.monotonic() < t_end:  # let the commands go out and be acknowledged
                    self.link.poll(0.05)
                    if self.abort_land_at is not None and time.monotonic() >= self.abort_land_at:
                        break
                self._land("stopped (signal)")
                self.link.poll(0.2)
        finally:
            for s, h in old.items():
                signal.signal(s, h)
            self._finish_outputs()
        return self.result

    def _tick(self) -> None:
        view, now = self.link.view, time.monotonic()
        if now - self._last_hb_sent >= 1.0:
            self.link.heartbeat()
            self._last_hb_sent = now
        hb_age = now - view.heartbeat_wall
        if self.phase == "connecting":
            if view.heartbeat_wall > 0:
                self._connected()
            return
        if hb_age > HEARTBEAT_LOSS_S:
            if not self._link_lost:
                self._link_lost = True
                self._lost_phase = self.phase
                self.phase = "link-lost"
                self.event("error", f"autopilot heartbeat lost for {hb_age:.1f} s: not commanding")
            return
        if self._link_lost:
            self._link_lost = False
            self.event("link", f"autopilot heartbeat back: vehicle {'armed' if view.armed else 'disarmed'}, "
                               f"mode {mode_name(self.profile, view.custom_mode)}; not resuming the mission")
            why = self._boot_check()
            if why is not None:  # a new boot behind the lost link (a restarted plant)
                if self._lost_phase in ("starting", "flying", "landing"):
                    self.phase = self._lost_phase
                self._vehicle_rebooted(why)
                return
            if not view.armed and self._lost_phase in ("starting", "flying", "landing"):
                if self._lost_phase != "landing" and self.status == "flying":
                    self.status, self.reason = "link-lost", "autopilot heartbeat lost in flight"
                self._complete()  # the flight's record is written; idle for the next one
                if self.phase == "done":
                    return
            elif not view.armed:
                self.phase = "idle"
            elif self.landing_cmd_sent or self.abort_land_at is not None:
                self.phase = "landing"  # its own land (or hold, then land) is under way
            else:
                if self.status == "flying":
                    self.status, self.reason = "link-lost", "autopilot heartbeat lost in flight"
                self._enter_busy("back after the lost link")
                if self.rows and self.record.result is None:  # the flight ended here: its record now
                    self.record.finish(self.status, time.perf_counter() - self._wall0, self._record_extra())
        why = self._boot_check()
        if why is not None:
            self._vehicle_rebooted(why)
            return
        if self.phase == "idle" and view.armed:
            self._enter_busy("armed while idle")
        if self.phase == BUSY:
            self._busy_tick()
        if self.phase == "idle":
            self.link_setup.check(now)
            if self.ap is not None:
                self.ap.idle_tick(now)
                if self.ap.refused is not None and self.autostart:
                    self.autostart = False
                    self.status = "refused"
                    if self.exit_when_done:
                        self.phase = "done"
                        return
        if self.max_thrust_n is None and self.profile.thrust_param in view.params and self.setup is not None:
            self._thrust_scale()
        if self.phase != BUSY:  # never change the parameters of a vehicle in someone else's flight
            self.link_setup.set_required()
        if (self.autostart and self.phase == "idle" and self.mission is not None and view.sensors_ok
                and self.max_thrust_n is not None and self.params_verified()
                and (self.ap is None or self.ap.ready())):
            self.autostart = False
            self._begin_start()
        while not self.load_samples.empty():
            self.link.external_load(*self.load_samples.get_nowait())
        if self.phase in ("starting", "calibrating", "flying"):
            self._control()
        if self.phase == "landing":
            if self.abort_land_at is not None and now >= self.abort_land_at and not self.landing_cmd_sent:
                self._land("after hold")
            if not view.armed and self.landing_cmd_sent and self._stamp_us() > 0:
                self.event("phase", "landed and disarmed")
                self._complete()
            elif self._landing_since_us is not None and (
                    self._stamp_us() - self._landing_since_us) / 1e6 > LANDING_TIMEOUT_S:
                self.status = "landing-timeout"
                self.event("error", f"no disarm {LANDING_TIMEOUT_S:g} s after the land command")
                self._complete()
            else:
                self._keepalive()
        if self.phase != "flying":
            self._publish_state(self._stamp_us())

    def _connected(self) -> None:
        self.phase = "idle"
        rate = self.rate_hz or (self.mission.companion.rate_hz if self.mission else 250.0)
        self.link_setup.connected(rate, self.load_rate_hz, time.monotonic())
        if self.ap is not None:
            self.ap.connected(rate)
        self.event("link", f"autopilot connected on {self.link.url}")
        if self.link.view.armed:
            self._enter_busy("found armed at start-up")

    def params_verified(self) -> bool:
        return self.link_setup.verified()

    def _thrust_scale(self) -> None:
        m = self.mission.companion.model
        try:
            self.max_thrust_n = self.profile.max_thrust_n(self.link.view.params[self.profile.thrust_param],
                                                          m.quad_mass_kg, m.gravity_m_s2)
        except ValueError as e:
            self.event("error", str(e))

    # ---------------------------------------------------------------- control
    def _measure(self) -> Measurement | None:
        """The measurement for the latest quad state (``companion.node.measure``)."""
        f = self._last_sp.thrust_n if self._last_sp is not None else 0.0
        meas = self._meas.measure(self.link, self.mission.companion.model, f)
        return meas if self.ap is None else self.ap.measurement(meas, f)

    def _commands_pending(self) -> bool:
        now = time.monotonic()
        return any(pc.result is None and now - pc.sent_wall < ACK_HOLD_S for pc in self.link.pending.values())

    def _control(self) -> None:
        link, view = self.link, self.link.view
        if not link.new_load or self._commands_pending():
            return
        if self.phase == "calibrating":
            self._calibrate()
            return
        t_us = view.pos_t_us if link.trigger_on_position else view.load_t_us
        su = self.setup
        period_us = su.control_dt_s * 1e6
        if self.t_ctrl_us >= 0 and t_us - self.t_ctrl_us < 0.9 * period_us:
            link.new_load = False
            return
        meas = self._measure()
        if meas is None:
            return
        link.new_load = False
        dt_c = su.control_dt_s
        if self.phase == "starting":
            self._starting_step(meas, t_us, dt_c)
            return
        dt = (t_us - self.t_ctrl_us) / 1e6 if self.cst is not None else dt_c
        if self.cst is None:
            self.t0_us = t_us
            self.cst = companion_init(meas, su.m_hat0, su.cc)
            self.record.open(self.mission, su.control_dt_s)
            self._overrun = OverrunMonitor(dt_c)
            self._overrun.start(t_us, time.monotonic())
            self._cpu0 = time.process_time()  # the flight's CPU time (docs/performance.md)
            self.event("phase", f"flying: offboard engaged, mission clock started (vehicle t = {t_us / 1e6:.6f} s)"
                       + (f"; flight folder {self.record.out_dir}" if self.record.per_flight else ""))
        else:
            self.ctrl_periods += 1
            if dt > 1.5 * dt_c:
                self.deadline_misses += int(round(dt / dt_c)) - 1  # periods lost
            warning = self._overrun.step(dt, t_us, time.monotonic(), self._reports_rx)
            if warning is not None:
                self._warn_overrun(warning)
        self.t_ctrl_us = t_us
        self._reports_rx = 0
        self.cst, sp, dg = companion_step(self.cst, meas, dt, su.cc)
        sp = self._headed(sp)  # a vehicle resting off the track keeps its heading (flights.py)
        self._send(t_us, sp)
        self._log_row(t_us, meas, sp, dg)
        self._mission_logic(t_us, meas, dg)
        self._safety(dg)
        self._publish_state(t_us)

    def _starting_step(self, meas: Measurement, t_us: int, dt_c: float) -> None:
        """Stream the at-rest setpoint; arm; switch to offboard once armed."""
        su, view = self.setup, self.link.view
        st0 = companion_init(meas, su.m_hat0, su.cc)
        _, sp, _ = companion_step(st0, meas, dt_c, su.cc)
        sp = self._headed(sp)
        self.t_ctrl_us = t_us
        self._send(t_us, sp)
        pend = self.link.pending
        if not view.armed and self.ap is not None and not self.ap.before_arming():
            return  # ArduPilot arms in the mode it flies: GUIDED_NOGPS first
        if not view.armed:
            pc = pend.get(M.MAV_CMD_COMPONENT_ARM_DISARM)
            stale = pc is not None and pc.result == M.MAV_RESULT_ACCEPTED and time.monotonic() - pc.sent_wall > 1.5
            if pc is None or stale or pc.result not in (None, M.MAV_RESULT_ACCEPTED):
                if pc is not None and pc.result is not None:
                    self.event("error", f"arming refused (MAV_RESULT {pc.result}); retrying")
                self.link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            return
        pc = pend.get(M.MAV_CMD_DO_SET_MODE)
        if pc is None or (pc.result is not None and pc.result != M.MAV_RESULT_ACCEPTED):
            self.link.command(M.MAV_CMD_DO_SET_MODE, 1 | 128, *self.profile.offboard_mode)
        elif pc.result == M.MAV_RESULT_ACCEPTED and self.ap is not None:
            self.phase = "calibrating"  # the thrust scale from a hover of the quad alone, then t = 0
            self.ap.start_calibration(self.max_thrust_n)
        elif pc.result == M.MAV_RESULT_ACCEPTED:
            self.phase = "flying"  # the next state is the flight's t = 0

    def _calibrate(self) -> None:
        """ArduPilot: the hover of the quad alone that gives the thrust scale; then t = 0."""
        r = self.ap.calibration_step()
        if r is None:
            return
        t_us, quat_d, thr01 = r
        self.t_ctrl_us = t_us
        self.link.send_setpoint(t_us // 1000, quat_d, (0.0, 0.0, 0.0), thr01, ignore_rates=True)
        t_max = self.ap.calibrated()
        if t_max is not None:
            self.max_thrust_n = t_max
            self._last_sp = None
            self.phase = "flying"  # the next state is the flight's t = 0

    def _keepalive(self) -> None:
        """While the autopilot lands, answer each new state with the last setpoint (it ignores it
        outside offboard) so that a lockstep plant keeps its clock on the vehicle's stamps."""
        link = self.link
        if self._last_sp is None or not link.new_load or self._commands_pending():
            return
        link.new_load = False
        t_us = link.view.pos_t_us if link.trigger_on_position else link.view.load_t_us
        if t_us > self.t_ctrl_us:
            self.t_ctrl_us = t_us
            self._send(t_us, self._last_sp)

    def _safety(self, dg: Any) -> None:
        """Abort (hold, then land) when the flight leaves the envelope `summarize` calls stable."""
        row = self.rows[-1]
        lim = self.mission.sim.stable_max_load_err_m
        if self.phase == "flying" and not is_within_envelope(row[C_PSIQ], row[C_EP], lim):
            self.status = "diverged"
            self.reason = (f"safety: load position error {row[C_EP]:.2f} m / psi_q {row[C_PSIQ]:.2f} out of "
                           "bounds")
            self.event("error", f"load position error {row[C_EP]:.2f} m / psi_q {row[C_PSIQ]:.2f} out of "
                                "bounds: aborting")
            self._abort("safety")

    def _send(self, t_us: int, sp: Any) -> None:
        self._last_sp = sp
        self._sp_wall = time.monotonic()
        thrust01 = min(1.0, max(0.0, sp.thrust_n / self.max_thrust_n))
        self.link.send_setpoint(t_us // 1000, sp.quat_d, sp.w_qd, thrust01, ignore_rates=self.ap is not None)

    def _mission_logic(self, t_us: int, meas: Measurement, dg: Any) -> None:
        m, su = self.mission, self.setup
        tc = su.cc.traj
        along = v.dot(v.sub(meas.p_l, tc.start), tc.t)
        t_s = (t_us - self.t0_us) / 1e6
        for i, ev in enumerate(m.events):
            if not self.fired[i]:
                x = t_s if ev.at_time_s is not None else along
                if x >= (ev.at_time_s if ev.at_time_s is not None else ev.at_load_along_m):
                    self.fired[i] = True
                    self.record.mark_release(i)
                    left = m.vehicle.load_mass_kg + sum(e.mass_change_kg for j, e in enumerate(m.events)
                                                        if self.fired[j])
                    # the whole load (mission.schema's rule allowed it): open the gripper (param3 0)
                    self._release(0.0 if left <= 1e-9 else -ev.mass_change_kg, f"mission event {i}")
        loc = dg.ref.loc
        if loc != self.location:
            self.event("location", f"location {self.location} -> {loc}")
            self.location = loc
        if self.ap is not None:
            self.ap.on_location(loc)
        self.apm.flight_step(self.cst.auto.leg, loc, meas.p_l)
        if self.ap is not None and su.cc.ground.enabled and loc == ground_ops.QL:
            # the quad is ~0.3 m over the ground, beside the payload it set down: ArduPilot lands it
            self.status = "completed"
            self._land("quad beside the payload it set down (location 13): ArduPilot LAND")
        elif su.cc.ground.enabled and loc == ground_ops.OFF:
            # the ground operations landed the quad beside its load: motors off by a disarm
            self.status = "completed"
            self.link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
            self.landing_cmd_sent = True
            self.phase = "landing"
            self._landing_since_us = self._stamp_us()
            self.event("phase", "quad landed beside the load (location 14): disarming")
        elif m.phases == "full" and loc == 8 and not su.cc.ground.enabled:
            if self.in8_since_us is None:
                self.in8_since_us = t_us
            if (t_us - self.in8_since_us) / 1e6 > m.sim.hold_after_touchdown_s:
                self.status = "completed"
                self._land("mission complete")
        elif m.phases == "transit" and along >= m.betas.transit_end_m:
            self.status = "completed"
            self._land("transit complete")
        if t_s >= m.sim.max_duration_s and self.phase == "flying":
            self.status = "timeout"
            self.reason = "max_duration_s reached"
            self._land("max_duration_s reached")

    # ---------------------------------------------------------------- the record
    def _log_row(self, t_us: int, meas: Measurement, sp: Any, dg: Any) -> None:
        view = self.link.view
        m_true = view.load_mass_true_kg if self.ap is None else self.ap.true_mass_kg()
        tension = view.tension_n if self.ap is None else meas.tension_n
        self.record.add(companion_row((t_us - self.t0_us) / 1e6, meas, sp, dg, view.p_q, view.v_q, view.w_body,
                                      m_true, tension))

    def _record_extra(self) -> dict[str, Any]:
        extra = {"harness": "mavlink", "deadline_misses": self.deadline_misses,
                 "control_periods": self.ctrl_periods, "reason": self.reason or None}
        if self._overrun is not None:  # this flight's own counts (lifecycle.OverrunMonitor)
            extra.update(self._overrun.figures())
        if getattr(self, "_cpu0", None) is not None:
            extra["cpu_time_s"] = round(time.process_time() - self._cpu0, 3)
        if self.ap is not None:
            extra.update(self.ap.summary_extra())
        return extra

    def _end_status(self) -> str:
        status = self.status if self.status != "flying" else "completed"
        if status == "completed" and self._overrun is not None and self._overrun.overran():
            self.reason = self.reason or (f"{100 * self._overrun.late_fraction:.1f} % of the control periods "
                                          "skipped: the loop fell behind (limit 5 %)")
            return "overran"
        return status

    def _complete(self) -> None:
        if self._busy_landing:  # a vehicle found busy has landed: no flight of this process to sum up
            self._busy_landing = False
            self.phase = "idle"
            self.event("phase", f"idle: the vehicle found busy has landed ({self.vehicle_text()})")
            return
        self.record.finish(self._end_status(), time.perf_counter() - self._wall0, self._record_extra())
        self.phase = "done" if self.exit_when_done else "idle"
        if self.result is None:  # it ended before its t = 0: nothing flown, no record
            self.event("phase", f"flight finished before its t = 0 ({self._end_status()}): no record")
        else:
            where = f" ({self.record.out_dir})" if self.record.out_dir is not None else ""
            self.event("phase", f"flight finished: {self.result.get('status')}{where}")

    def _finish_outputs(self) -> None:
        """On exit: the flight in progress (or the last one, if it was not written yet)."""
        self.record.close(self.phase in ("starting", "flying", "landing", "link-lost"), self._end_status(),
                          time.perf_counter() - self._wall0, self._record_extra())

    def _publish_state(self, t: int) -> None:
        if self.bus is None:
            return
        if t - self._last_state_pub_us < self.bus.state_period_us:
            return
        self._last_state_pub_us = t
        row = self.rows[-1] if self.rows and self.phase == "flying" else None
        view = self.link.view
        state = {"phase": self.phase, "armed": view.armed, "custom_mode": view.custom_mode,
                 "mode": mode_name(self.profile, view.custom_mode), "location": self.location,
                 "mission": self.mission.name if self.mission else None}
        for key in STATE_FIELDS:
            x = row[INDEX[key]] if row is not None else math.nan
            state[key] = x if math.isfinite(x) else None
        if state.get("cable_taut") is None and state.get("tension_n") is not None:
            state["cable_taut"] = 1.0 if state["tension_n"] > 0.0 else 0.0  # the companion's row has no taut flag
        sp_wall = getattr(self, "_sp_wall", None)  # wall time since the last setpoint went to the autopilot
        state["setpoint_age_ms"] = None if sp_wall is None else round(1000.0 * (time.monotonic() - sp_wall), 1)
        self.bus.publish_state(state, t)

