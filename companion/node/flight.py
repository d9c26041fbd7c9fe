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

from companion.controller import Measurement, companion_init, companion_step
from companion.node.ardupilot_flight import ArduPilotFlight
from companion.node.flight_busy import BusyMixin
from companion.node.flight_commands import CommandsMixin
from companion.node.flight_outcome import FlightEndMixin
from companion.node.flights import ManyFlights
from companion.node.law_box import LawBox
from companion.node.lifecycle import BootWatch, OverrunMonitor
from companion.node.mavlink_link import M, MavlinkLink
from companion.node.measure import CABLE_ESTIMATORS, LoadMeasurement
from companion.node.mission_download import DEFERRED, AutopilotMission
from companion.node.profiles import PROFILES, Profile, mode_name
from companion.node.record import FlightRecorder
from companion.node.request import (  # noqa: F401
    BUSY,
    MIN_FLYABLE_LOAD_KG,
    START_TOLERANCE_M,
    Request,
    RequestError,  # (re-exported: companion.node.main)
    mission_for_mavlink,
)
from companion.node.timing import (  # noqa: F401
    ABORT_HOLD_S,
    ACK_HOLD_S,
    HEARTBEAT_LOSS_S,
    LANDING_TIMEOUT_S,
    STATE_FIELDS,
)
from companion.node.vehicle import LinkSetup, vehicle_text
from mission.compile import ControlSetup
from mission.schema import Mission


#: the phases in which the autopilot's reports are answered one by one (lockstep: spin for them)
SPIN_PHASES = ("starting", "calibrating", "flying", "landing")


class Companion(ManyFlights, CommandsMixin, BusyMixin, FlightEndMixin):
    def __init__(self, link: MavlinkLink, vehicle: str, profile: str = "longline",
                 rate_hz: float | None = None, out_dir: Path | None = None,
                 bus: Any = None, exit_when_done: bool = False,
                 log: Callable[[str], None] | None = None, load_rate_hz: float | None = None,
                 load_key: str | None = None, set_params: bool = False, cable_estimator: str = "bridge",
                 spin_s: float = 0.0):
        self.link = link
        #: lockstep: poll the link this long for the next report before sleeping (longline.base.spin)
        self.spin_s = spin_s
        self.vehicle = vehicle
        self.load_rate_hz = load_rate_hz
        if cable_estimator not in CABLE_ESTIMATORS:
            raise ValueError(f"cable estimator {cable_estimator!r}: use {' or '.join(CABLE_ESTIMATORS)}")
        self.cable_estimator = cable_estimator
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
        self.law: LawBox | None = None  # the flight's controller state, in compiled code (law_box)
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
        self._meas = self._new_measurement()  # the law's measurement from the link's reports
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

    def request_stop(self, *_: Any) -> None:
        self._stop = True

    # ---------------------------------------------------------------- the loop
    def step(self, timeout: float = 0.01) -> None:
        """One pass of the loop: receive (waiting up to ``timeout`` s), serve requests, tick."""
        msgs = self.link.poll(timeout, self.spin_s if self.phase in SPIN_PHASES else 0.0)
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
            value = self.link.view.params[self.profile.thrust_param]
            self.max_thrust_n = self.profile.max_thrust_n(value, m.quad_mass_kg, m.gravity_m_s2)
        except ValueError as e:
            self.event("error", str(e))
            return
        self.event("link", f"thrust scale: {self.profile.thrust_param} = {value:.6g} -> "
                           f"{self.max_thrust_n:.4g} N at full thrust")

    # ---------------------------------------------------------------- control
    def _measure(self) -> Measurement | None:
        """The measurement for the latest quad state (``companion.node.measure``)."""
        f = self._last_sp.thrust_n if self._last_sp is not None else 0.0
        m_hat = self.law.m_hat if self.law is not None else self.setup.m_hat0
        meas = self._meas.measure(self.link, self.mission.companion.model, f, m_hat)
        return meas if self.ap is None else self.ap.measurement(meas, f)

    def _new_measurement(self) -> LoadMeasurement:
        """A fresh measurement (nothing of an earlier flight or boot), with this process's cable
        estimator between low-rate load reports, at the flight's control rate."""
        rate = 1.0 / self.setup.control_dt_s if self.setup is not None else 250.0
        ground = self.mission.start.z_m if self.mission is not None else -math.inf
        return LoadMeasurement(self.cable_estimator == "ekf", rate, ground)

    def _commands_pending(self) -> bool:
        """A command sent less than ``ACK_HOLD_S`` ago is still unanswered: the arming and mode
        sequence waits for it. Never in flight: the loop keeps streaming setpoints while an ack
        is outstanding (on a lossy link a lost ack held the loop for 0.2 s, right after a payload
        release; docs/faults.md)."""
        if self.phase == "flying":
            return False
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
        dt = (t_us - self.t_ctrl_us) / 1e6 if self.law is not None else dt_c
        if self.law is None:
            self.t0_us = t_us
            self.law = LawBox(meas, su.m_hat0, su.cc)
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
        sp, dg = self.law.step(meas, dt)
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
        # in the mode: its ack, or the heartbeat that shows it (an ack lost on the link must not
        # leave the vehicle flying the at-rest setpoint until the retry's ack comes back)
        in_mode = (pc is not None and pc.result == M.MAV_RESULT_ACCEPTED) or \
            view.custom_mode == self.profile.offboard_custom_mode
        if not in_mode and (pc is None or pc.result is not None):  # none sent, or refused: (again)
            self.link.command(M.MAV_CMD_DO_SET_MODE, 1 | 128, *self.profile.offboard_mode)
        elif in_mode and self.ap is not None:
            self.phase = "calibrating"  # the thrust scale from a hover of the quad alone, then t = 0
            self.ap.start_calibration(self.max_thrust_n)
        elif in_mode:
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

    def _send(self, t_us: int, sp: Any) -> None:
        self._last_sp = sp
        self._sp_wall = time.monotonic()
        thrust01 = min(1.0, max(0.0, sp.thrust_n / self.max_thrust_n))
        self.link.send_setpoint(t_us // 1000, sp.quat_d, sp.w_qd, thrust01, ignore_rates=self.ap is not None)








