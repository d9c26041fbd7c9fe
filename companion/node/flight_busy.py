"""The companion while the vehicle is busy: armed in a flight this process is not flying (found
so at start-up, armed while idle, back from link-lost). Report it, command nothing, refuse
start; land and abort still work (docs/companion.md "Restart mid-flight"). A mixin of
``companion.node.flight.Companion``."""

from __future__ import annotations

from companion.node.mavlink_link import M
from companion.node.profiles import land_custom_mode
from companion.node.request import (
    BUSY,
)


class BusyMixin:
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
