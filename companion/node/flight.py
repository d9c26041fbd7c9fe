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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from companion import ground_ops
from companion.controller import Measurement, companion_init, companion_step
from companion.node.mavlink_link import M, MavlinkLink
from companion.node.profiles import PROFILES, Profile, land_custom_mode, mode_name
from longline.sim import kernel as K
from longline.base import vec as v
from mission.schema import Mission

HEARTBEAT_LOSS_S = 3.0
START_TOLERANCE_M = 0.5
#: the paper's law with Table 3 gains and our derivative filters loses the cable loop below
#: ~0.045 kg (measured: docs/control.md); releases must leave at least this much
MIN_FLYABLE_LOAD_KG = 0.05
LANDING_TIMEOUT_S = 60.0  # vehicle time from the land command to the disarm  # the load must rest this close (horizontally) to the mission's start
#: log columns published in every telemetry/state sample (None until flying)
STATE_FIELDS = ("t_s", "load_x_m", "load_y_m", "load_z_m", "load_vx_m_s", "load_vy_m_s", "load_vz_m_s",
                "quad_x_m", "quad_y_m", "quad_z_m", "ref_x_m", "ref_y_m", "ref_z_m", "q_x", "q_y", "q_z",
                "qd_x", "qd_y", "qd_z", "mass_est_kg", "mass_true_kg", "thrust_n", "psi_q", "psi_r",
                "load_pos_err_m")
ACK_HOLD_S = 0.2
ABORT_HOLD_S = 2.0
BUSY = "vehicle-busy"  # the phase of an armed vehicle this process is not flying


class RequestError(ValueError):
    """A command or mission the companion refuses; the message says why."""


@dataclass
class Request:
    kind: str  # "mission" | "cmd"
    payload: Any
    done: Any = field(default_factory=lambda: queue.Queue(maxsize=1))  # receives (ok, message)


def mission_for_mavlink(m: Mission) -> None:
    """Refuse what a MAVLink flight cannot do (raises ``RequestError`` naming the field)."""
    left = m.vehicle.load_mass_kg
    for i, ev in enumerate(m.events):
        if ev.mass_change_kg >= 0.0:
            raise RequestError(f"events.{i}.mass_change_kg: only releases (negative changes) can be "
                               "flown over MAVLink (MAV_CMD_DO_GRIPPER)")
        left += ev.mass_change_kg
    if left < MIN_FLYABLE_LOAD_KG:
        raise RequestError(f"events: the releases leave {left:.3f} kg of the vehicle.load_mass_kg "
                           f"{m.vehicle.load_mass_kg} kg, below the flyable minimum {MIN_FLYABLE_LOAD_KG} kg "
                           "(docs/control.md)")


class Companion:
    def __init__(self, link: MavlinkLink, vehicle: str, profile: str = "longline",
                 rate_hz: float | None = None, out_dir: Path | None = None,
                 bus: Any = None, exit_when_done: bool = False,
                 log: Callable[[str], None] | None = None, load_rate_hz: float | None = None,
                 load_key: str | None = None):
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
        self.setup = None  # longline.sim.run.Setup of the mission (the compiled law's constants)
        self.max_thrust_n: float | None = None
        self.cst = None
        self.t0_us: int | None = None
        self.t_ctrl_us = -1
        self.rows: list[list[float]] = []
        self.fired: list[bool] = []
        self.in8_since_us: int | None = None
        self.location = 0
        self.status = "idle"
        self.result: dict | None = None
        self.landing_cmd_sent = False
        self.abort_land_at: float | None = None
        self._stop = False
        self.autostart = False  # start the mission as soon as the autopilot is ready
        self._landing_since_us: int | None = None
        self._report_t = -1
        self._est = None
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
        self._journal = None  # companion.node.journal.CsvJournal of the flight in progress

    # ---------------------------------------------------------------- requests (any thread)
    def submit(self, kind: str, payload: Any, timeout: float = 5.0) -> tuple[bool, str]:
        """Hand a request to the control loop and wait for its answer (thread-safe)."""
        r = Request(kind, payload)
        self.requests.put(r)
        try:
            return r.done.get(timeout=timeout)
        except queue.Empty:
            return False, "companion busy: no answer within the timeout"

    def _serve_requests(self) -> None:
        while True:
            try:
                r = self.requests.get_nowait()
            except queue.Empty:
                return
            try:
                msg = self._apply(r)
                r.done.put((True, msg))
            except RequestError as e:
                r.done.put((False, str(e)))
            except Exception as e:  # noqa: BLE001 - a request must never stop the flight
                r.done.put((False, f"internal error: {type(e).__name__}: {e}"))

    def _apply(self, r: Request) -> str:
        if r.kind == "mission":
            if self.phase in ("starting", "flying", "landing"):
                raise RequestError(f"mission refused: the vehicle is {self.phase}; a mission cannot be "
                                   "replaced in flight")
            m = r.payload
            mission_for_mavlink(m)
            from longline.sim.run import build

            self.setup = build(m)
            self.mission = m
            note = " (kept: start is refused until the busy vehicle is disarmed)" if self.phase == BUSY else ""
            self.event("mission", f"mission {m.name!r} accepted{note}")
            return f"mission {m.name!r} accepted{note}"
        cmd, args = r.payload
        if cmd == "status":
            return self.status_text()
        if cmd == "start":
            if self.phase == BUSY or (self.phase == "idle" and self.link.view.armed):
                raise RequestError(f"start refused: the vehicle is already armed ({self.vehicle_text()}) in a "
                                   "flight this companion did not start; land it (land) and let it disarm first")
            if self.mission is None:
                raise RequestError("start refused: no mission uploaded")
            if self.phase == "connecting":
                raise RequestError("start refused: autopilot not connected")
            if self.phase == "link-lost":
                raise RequestError("start refused: autopilot link lost")
            if self.phase != "idle":
                raise RequestError(f"start refused: already {self.phase}")
            if not self.link.view.sensors_ok:
                raise RequestError("start refused: autopilot not healthy (pre-arm check)")
            if self.max_thrust_n is None:
                raise RequestError(f"start refused: {self.profile.thrust_param} not read yet")
            p_l = self.link.view.p_l
            st = self.mission.start
            if p_l is None:
                raise RequestError("start refused: no load position from the autopilot yet")
            off = math.hypot(p_l[0] - st.x_m, p_l[1] - st.y_m)
            if off > START_TOLERANCE_M:
                raise RequestError(f"start refused: the load is {off:.2f} m from the mission's start point "
                                   f"({st.x_m:g}, {st.y_m:g}); upload a mission that starts where it is")
            if not self.params_verified():
                raise RequestError("start refused: required autopilot parameters not verified "
                                   f"({', '.join(n for n, _, _ in self.profile.required_params)})")
            self._begin_start()
            return "start accepted"
        if cmd == "release-load":
            if self.phase != "flying":
                raise RequestError(f"release-load refused: the vehicle is {self.phase}, not flying")
            amount = args.get("amount_kg")
            if amount is None:
                raise RequestError("release-load refused: give amount_kg (the mass to drop)")
            if isinstance(amount, bool) or not isinstance(amount, (int, float)) or not (
                    math.isfinite(amount) and amount > 0):
                raise RequestError("release-load refused: amount_kg must be a positive number")
            left = self.cst.m_hat - float(amount) if self.cst is not None else math.nan
            if not left >= MIN_FLYABLE_LOAD_KG:
                raise RequestError(f"release-load refused: would leave about {left:.3f} kg (estimate), below "
                                   f"the flyable minimum {MIN_FLYABLE_LOAD_KG} kg (docs/control.md)")
            self._release(float(amount), "command")
            return "release-load accepted"
        if cmd == "abort" and self.phase == BUSY:
            return self._busy_abort()
        if cmd == "land" and self.phase == BUSY:
            if self.link.view.landed_state == M.MAV_LANDED_STATE_ON_GROUND:
                raise RequestError("land refused: the vehicle is armed on the ground; abort disarms it")
            self._busy_landing = True
            self._land("land command for the vehicle found busy")
            return "land accepted"
        if cmd == "abort":
            if self.phase not in ("starting", "flying"):
                raise RequestError(f"abort refused: the vehicle is {self.phase}")
            self._abort("abort command")
            return "abort accepted: hold, then land"
        if cmd == "land":
            if self.phase not in ("starting", "flying", "landing"):
                raise RequestError(f"land refused: the vehicle is {self.phase}")
            self._land("land command")
            return "land accepted"
        raise RequestError(f"unknown command {cmd!r}: use start, release-load, abort, land, status")

    def status_text(self) -> str:
        return (f"phase={self.phase} mission={self.mission.name if self.mission else None} "
                f"location={self.location} armed={self.link.view.armed} "
                f"mode={mode_name(self.profile, self.link.view.custom_mode)}")

    def vehicle_text(self) -> str:
        """The vehicle as its autopilot reports it: armed, mode, system status, landed state."""
        view = self.link.view
        st = M.enums["MAV_STATE"].get(view.system_status)
        ls = M.enums["MAV_LANDED_STATE"].get(view.landed_state)
        failsafe = view.system_status in (M.MAV_STATE_CRITICAL, M.MAV_STATE_EMERGENCY,
                                          M.MAV_STATE_FLIGHT_TERMINATION)
        return (f"{'armed' if view.armed else 'disarmed'}, mode {mode_name(self.profile, view.custom_mode)}, "
                f"system status {st.name.removeprefix('MAV_STATE_') if st else view.system_status}"
                f"{' (failsafe)' if failsafe else ''}, landed state "
                f"{ls.name.removeprefix('MAV_LANDED_STATE_') if ls else view.landed_state}")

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
        self.rows = []
        self.fired = [False] * len(self.mission.events)
        self.in8_since_us = None
        self.landing_cmd_sent = False
        self.abort_land_at = None
        self.status = "flying"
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
        self.abort_land_at = time.monotonic() + ABORT_HOLD_S
        self.event("phase", f"{why}: hold, then land")

    def _release(self, amount_kg: float, why: str) -> None:
        self.link.command(M.MAV_CMD_DO_GRIPPER, 1, M.GRIPPER_ACTION_RELEASE, amount_kg)
        self.event("release", f"release-load {amount_kg:.3f} kg ({why})" if amount_kg else
                   f"release-load (configured amount) ({why})")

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
            self.phase = "idle"
            self.event("phase", f"idle: the vehicle found busy is disarmed ({self.vehicle_text()})")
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
        self.link.poll(timeout)
        self._serve_requests()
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
                self.phase = "link-lost"
                self.event("error", f"autopilot heartbeat lost for {hb_age:.1f} s: not commanding")
            return
        if self._link_lost:
            self._link_lost = False
            self.event("link", f"autopilot heartbeat back: vehicle {'armed' if view.armed else 'disarmed'}, "
                               f"mode {mode_name(self.profile, view.custom_mode)}; not resuming the mission")
            if not view.armed:
                self.phase = "idle"
            elif self.landing_cmd_sent or self.abort_land_at is not None:
                self.phase = "landing"  # its own land (or hold, then land) is under way
            else:
                if self.status == "flying":
                    self.status = "link-lost"
                self._enter_busy("back after the lost link")
        if self.phase == "idle" and view.armed:
            self._enter_busy("armed while idle")
        if self.phase == BUSY:
            self._busy_tick()
        if self.phase == "idle":
            self._check_link_setup(now)
        if self.max_thrust_n is None and self.profile.thrust_param in view.params and self.setup is not None:
            self._thrust_scale()
        if self.phase != BUSY:  # never change the parameters of a vehicle in someone else's flight
            self._required_params()
        if (self.autostart and self.phase == "idle" and self.mission is not None and view.sensors_ok
                and self.max_thrust_n is not None and self.params_verified()):
            self.autostart = False
            self._begin_start()
        while not self.load_samples.empty():
            self.link.external_load(*self.load_samples.get_nowait())
        if self.phase in ("starting", "flying"):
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
        for mid in (M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
            self.link.set_interval(mid, rate)
        if self.link.load_source == "odometry":
            load_rate = self.load_rate_hz or rate
            self.link.set_interval(M.MAVLINK_MSG_ID_ODOMETRY, load_rate)
            self.link.trigger_on_position = load_rate < 0.99 * rate
        self.link.set_interval(M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, 50.0)
        self._streams_wanted = [(mid, rate) for mid in (M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
                                                        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)]
        if self.link.load_source == "odometry":
            self._streams_wanted.append((M.MAVLINK_MSG_ID_ODOMETRY, load_rate))
        self._setup_checked = time.monotonic()
        self.link.request_param(self.profile.thrust_param)
        for name, _, _ in self.profile.required_params:
            self.link.request_param(name)
        self.event("link", f"autopilot connected on {self.link.url}")
        if self.link.view.armed:
            self._enter_busy("found armed at start-up")

    def _check_link_setup(self, now: float) -> None:
        """A lossy link may lose a SET_MESSAGE_INTERVAL (an ack does not say which stream it
        answers) or a PARAM_VALUE: once a second while idle, ask again for a stream whose stamps
        step slower than asked (only seen while the vehicle's clock runs) and for a parameter not
        read yet (docs/faults.md)."""
        if now - getattr(self, "_setup_checked", now) < 1.0:
            return
        self._setup_checked = now
        for mid, rate in getattr(self, "_streams_wanted", ()):
            step = self.link.stream_step_us.get(mid)
            if step is not None and step > 1.5e6 / rate:
                self.link.set_interval(mid, rate)
        for name in (self.profile.thrust_param, *(n for n, _, _ in self.profile.required_params)):
            if name not in self.link.view.params:
                self.link.request_param(name)

    def _required_params(self) -> None:
        """Set and verify the profile's required parameter bits (ArduPilot: GUID_OPTIONS bit 3)."""
        for name, bits, mask in self.profile.required_params:
            have = self.link.view.params.get(name)
            if have is None or (int(have) & mask) == bits:
                continue
            if not getattr(self, "_param_set_sent", False):
                self._param_set_sent = True
                self.link.set_param(name, float((int(have) & ~mask) | bits))
                self.event("link", f"setting {name} to {(int(have) & ~mask) | bits} (thrust read as thrust)")

    def params_verified(self) -> bool:
        return all(name in self.link.view.params and (int(self.link.view.params[name]) & mask) == bits
                   for name, bits, mask in self.profile.required_params)

    def _thrust_scale(self) -> None:
        m = self.mission.companion.model
        try:
            self.max_thrust_n = self.profile.max_thrust_n(self.link.view.params[self.profile.thrust_param],
                                                          m.quad_mass_kg, m.gravity_m_s2)
        except ValueError as e:
            self.event("error", str(e))

    # ---------------------------------------------------------------- control
    def _measure(self) -> Measurement | None:
        """The measurement for the latest quad state. With a load source at the control rate the
        load report is as fresh as the quad's; with a low-rate one (ArduPilot's payload at 10 Hz,
        a Zenoh key, ODOMETRY asked for below the control rate) the cable is estimated between
        reports: from the last report's cable direction and rate (against the quad state of the
        same instant) the cable equation ω̇_c = q × u / (m_q l) (eq 12) is integrated forward
        with u = f R e3 from the last thrust sent and the measured attitude, and the load is put
        a cable length below the current quad (docs/companion.md)."""
        view, link = self.link.view, self.link
        if None in (view.p_l, view.p_q, view.quat):
            return None
        if not link.trigger_on_position or abs(view.pos_t_us - view.load_t_us) <= 1000:
            return self._cable(view.p_l, view.v_l, view.p_q, view.v_q, view.quat)
        if self._report_t != view.load_t_us:
            quad = link.quad_at(view.load_t_us)
            if quad is None:
                return None
            rep = self._cable(view.p_l, view.v_l, quad[0], quad[1], view.quat)
            if rep is None:
                return None
            self._report_t = view.load_t_us
            self._est = (rep.q, rep.w_c, view.load_t_us)
        q, w, t_e = self._est
        model = self.mission.companion.model
        f = self._last_sp.thrust_n if self._last_sp is not None else 0.0
        b3 = v.mat_col(v.quat_to_mat(view.quat), 2)
        k = 1.0 / (model.quad_mass_kg * model.cable_length_m)
        while t_e < view.pos_t_us:  # ≤ 1 ms Euler steps of eqs (1) and (12)
            h = min(1000, view.pos_t_us - t_e) / 1e6
            w = v.proj_perp(q, v.axpy(h * k * f, v.cross(q, b3), w))
            q = v.normalize(v.axpy(h, v.cross(w, q), q))
            t_e += int(h * 1e6)
        self._est = (q, w, t_e)
        length = model.cable_length_m
        p_l = v.axpy(-length, q, view.p_q)
        v_l = v.axpy(-length, v.cross(w, q), view.v_q)
        return Measurement(p_l, v_l, q, w, view.quat, view.p_q, view.v_q)

    @staticmethod
    def _cable(p_l, v_l, p_q, v_q, quat) -> Measurement | None:
        d = v.sub(p_q, p_l)
        n = v.norm(d)
        if n < 1e-6:
            return None
        q = v.scale(1.0 / n, d)
        qdot = v.proj_perp(q, v.scale(1.0 / n, v.sub(v_q, v_l)))
        return Measurement(p_l, v_l, q, v.cross(q, qdot), quat, p_q, v_q)

    def _commands_pending(self) -> bool:
        now = time.monotonic()
        return any(pc.result is None and now - pc.sent_wall < ACK_HOLD_S for pc in self.link.pending.values())

    def _control(self) -> None:
        link, view = self.link, self.link.view
        if not link.new_load or self._commands_pending():
            return
        t_us = view.pos_t_us if link.trigger_on_position else view.load_t_us
        su = self.setup
        period_us = su.dt_s * su.ratio * 1e6
        if self.t_ctrl_us >= 0 and t_us - self.t_ctrl_us < 0.9 * period_us:
            link.new_load = False
            return
        meas = self._measure()
        if meas is None:
            return
        link.new_load = False
        dt_c = su.dt_s * su.ratio
        if self.phase == "starting":
            self._starting_step(meas, t_us, dt_c)
            return
        dt = (t_us - self.t_ctrl_us) / 1e6 if self.cst is not None else dt_c
        if self.cst is None:
            self.t0_us = t_us
            self.cst = companion_init(meas, su.m_hat0, su.cc)
            self._open_journal()
            self.event("phase", f"flying: offboard engaged, mission clock started (vehicle t = {t_us / 1e6:.6f} s)")
        else:
            self.ctrl_periods += 1
            if dt > 1.5 * dt_c:
                self.deadline_misses += int(round(dt / dt_c)) - 1  # periods lost
        self.t_ctrl_us = t_us
        self.cst, sp, dg = companion_step(self.cst, meas, dt, su.cc)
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
        self.t_ctrl_us = t_us
        self._send(t_us, sp)
        pend = self.link.pending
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
        elif pc.result == M.MAV_RESULT_ACCEPTED:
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
        if self.phase == "flying" and (row[K.C_EP] > lim or row[K.C_PSIQ] > 0.5):
            self.status = "diverged"
            self.event("error", f"load position error {row[K.C_EP]:.2f} m / psi_q {row[K.C_PSIQ]:.2f} out of "
                                "bounds: aborting")
            self._abort("safety")

    def _send(self, t_us: int, sp: Any) -> None:
        self._last_sp = sp
        thrust01 = min(1.0, max(0.0, sp.thrust_n / self.max_thrust_n))
        self.link.send_setpoint(t_us // 1000, sp.quat_d, sp.w_qd, thrust01)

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
                    self._release(-ev.mass_change_kg, f"mission event {i}")
        loc = dg.ref.loc
        if loc != self.location:
            self.event("location", f"location {self.location} -> {loc}")
            self.location = loc
        if su.cc.ground.enabled and loc == ground_ops.OFF:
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
            self._land("max_duration_s reached")

    # ---------------------------------------------------------------- logging
    def _log_row(self, t_us: int, meas: Measurement, sp: Any, dg: Any) -> None:
        view = self.link.view
        row = [math.nan] * K.NCOL
        C = K
        row[C.C_T] = (t_us - self.t0_us) / 1e6
        row[C.C_LOC] = dg.ref.loc
        for col, x in ((C.C_PL, meas.p_l), (C.C_VL, meas.v_l), (C.C_PQ, view.p_q), (C.C_VQ, view.v_q),
                       (C.C_REF, dg.ref.p), (C.C_VREF, dg.ref.v), (C.C_AREF, dg.ref.a), (C.C_Q, meas.q),
                       (C.C_QD, dg.q_d), (C.C_ATT, meas.quat), (C.C_ATTD, sp.quat_d), (C.C_W, view.w_body),
                       (C.C_WD, sp.w_qd)):
            row[col:col + len(x)] = list(x)
        r = v.quat_to_mat(meas.quat)
        r_d = v.quat_to_mat(sp.quat_d)
        row[C.C_ER:C.C_ER + 3] = list(v.vee_skew_part(v.mat_t_mul(r_d, r)))
        dq = v.sub(meas.q, dg.q_d)
        row[C.C_PSIQ] = 0.5 * v.dot(dq, dq)
        row[C.C_PSIR] = 0.5 * v.mat_frob2(v.mat_sub(r, r_d))
        row[C.C_F] = sp.thrust_n
        row[C.C_MT] = view.load_mass_true_kg
        row[C.C_MH] = dg.m_hat
        row[C.C_TEN] = view.tension_n
        row[C.C_EP] = v.norm(v.sub(meas.p_l, dg.ref.p))
        self.rows.append(row)
        if self._journal is not None:
            self._journal.row(len(self.rows) - 1, row)

    def _complete(self) -> None:
        if self._busy_landing:  # a vehicle found busy has landed: no flight of this process to sum up
            self._busy_landing = False
            self.phase = "idle"
            self.event("phase", f"idle: the vehicle found busy has landed ({self.vehicle_text()})")
            return
        self.result = self._summary()
        self._write_outputs()
        self.phase = "done" if self.exit_when_done else "idle"
        self.event("phase", f"flight finished: {self.result.get('status') if self.result else None}")

    def _summary(self) -> dict | None:
        if not self.rows or self.mission is None:
            return None
        from longline.sim.run import SimResult, summarize

        log = np.array(self.rows, dtype=float)
        mt = log[:, K.C_MT]
        changes = [k for k in range(len(mt) - 1) if math.isfinite(mt[k]) and math.isfinite(mt[k + 1])
                   and mt[k + 1] != mt[k]]
        r = SimResult(self.mission, log, self.status if self.status != "flying" else "completed",
                      tuple(changes), time.perf_counter() - self._wall0)
        s = summarize(r)
        s["harness"] = "mavlink"
        s["deadline_misses"] = self.deadline_misses
        s["control_periods"] = self.ctrl_periods
        self._log_array = log
        self._sim_result = r
        return s

    def _finish_outputs(self) -> None:
        """On exit: the flight in progress (or the last one, if it was not written yet)."""
        if self.rows and (self.result is None or self.phase != "done" and self.phase != "idle"):
            self.result = self._summary()
            self._written = False
        if not getattr(self, "_written", False):
            self._write_outputs()

    def _open_journal(self) -> None:
        """``out_dir/log.csv`` written as the flight goes (companion/node/journal.py): a killed
        companion leaves its log up to the last flush (0.5 s)."""
        if self._journal is not None:
            self._journal.close()
            self._journal = None
        if self.out_dir is None:
            return
        from companion.node.journal import CsvJournal

        every = max(1, int(round(1.0 / (self.setup.dt_s * self.setup.ratio) / self.mission.sim.log_rate_hz)))
        self._journal = CsvJournal(self.out_dir / "log.csv", K.COLUMNS, every,
                                   on_error=lambda text: self.event("error", text))

    def _write_outputs(self) -> None:
        """``out_dir/log.csv``, ``summary.json``, ``plots.png`` of the latest flight."""
        self._written = True
        if self.out_dir is None or self.result is None:
            return
        import json

        out = self.out_dir
        out.mkdir(parents=True, exist_ok=True)
        if self._journal is not None:
            self._journal.close()
            self._journal = None
        from longline.sim.run import write_log_csv
        from longline.records.plots import figure5

        write_log_csv(self._sim_result, out / "log.csv", row_rate_hz=1.0 / (self.setup.dt_s * self.setup.ratio))
        (out / "summary.json").write_text(json.dumps(self.result, indent=2) + "\n")
        figure5([(self.mission.name, self._log_array)], out / "plots.png", title=f"{self.mission.name} (MAVLink)")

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
        c = {n: i for i, n in enumerate(K.COLUMNS)}
        for key in STATE_FIELDS:
            x = row[c[key]] if row is not None else math.nan
            state[key] = x if math.isfinite(x) else None
        self.bus.publish_state(state, t)

