"""What the companion does with a request (``companion.node.request`` validates it): mission
upload, start, land, abort, release-load, status. A mixin of
``companion.node.flight.Companion``; runs on the control loop."""

from __future__ import annotations

import time

from companion.node import request as rq
from companion.node.mavlink_link import M
from companion.node.request import (
    BUSY,
    Request,
    RequestError,
)
from companion.node.timing import ABORT_HOLD_S
from mission.compile import control_setup


class CommandsMixin:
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
            amount = rq.check_release(self.phase, args, self.law.m_hat if self.law is not None else None,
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

    # ---------------------------------------------------------------- phases
    def _begin_start(self) -> None:
        self.link.pending.clear()  # acknowledgements of an earlier flight say nothing about this one
        self.phase = "starting"
        self._offboard_ack = False
        self.law = None
        self.t0_us = None
        # nothing of an earlier flight (or of an earlier boot of the autopilot) is carried over
        self.t_ctrl_us = -1
        self._meas = self._new_measurement()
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
