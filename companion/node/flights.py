"""The companion's life over many flights (docs/companion.md "Many flights per stack"): a mission
placed where the load rests, overrun warnings, and a vehicle that rebooted. A mixin of
``companion.node.flight.Companion`` (it works on the companion's own state); the rules are
``companion.node.lifecycle``'s."""

from __future__ import annotations

import math
import sys
from typing import Any

from companion.node.lifecycle import PlacementError, place_mission
from companion.node.request import RequestError
from longline.base import vec as v
from mission.compile import control_setup

#: a vehicle resting more than this off the mission's track direction keeps its heading in flight
HEADING_HOLD_ABOVE_RAD = math.pi / 2


class ManyFlights:
    heading_offset_rad: float = 0.0  # the vehicle's heading at the start - the track's (0: none)
    _reports_rx: int = 0  # trigger reports (the control loop's state reports) since the last step
    def _place_for_start(self) -> None:
        """``start``: the uploaded mission placed where the load rests (``lifecycle.place_mission``:
        translated when it rests over 0.5 m from the start, unless the mission is absolute)."""
        p_l = self.link.view.p_l
        if self.uploaded is None or p_l is None or self.phase != "idle":
            return  # check_start says why not
        try:
            m, off = place_mission(self.uploaded, p_l)
        except PlacementError as e:
            raise RequestError(str(e)) from None
        if m is not self.mission:
            self.mission, self.setup = m, control_setup(m)
        if off is not None:
            lp = m.landing
            self.event("mission", f"mission {m.name!r} placed where the load rests: translated by "
                                  f"({off[0]:.2f}, {off[1]:.2f}) m, start ({m.start.x_m:.2f}, {m.start.y_m:.2f}), "
                                  f"landing point ({lp.x_m:.2f}, {lp.y_m:.2f})")

    def _warn_overrun(self, text: str) -> None:
        """Live: a Zenoh event of kind ``overrun`` and a line on stderr (rate-limited by the monitor)."""
        print(f"[companion] WARNING {text}", file=sys.stderr, flush=True)
        self.event("overrun", text)

    def _boot_check(self) -> str | None:
        view = self.link.view
        # the autopilot's own streams (a load tracker on Zenoh has a clock of its own)
        for name, t_us in (("attitude", view.att_t_us), ("position", view.pos_t_us)):
            why = self._boot.seen(name, t_us)
            if why is not None:
                return why
        return None

    def _vehicle_rebooted(self, why: str) -> None:
        """The autopilot's clock went back (a restarted plant, a rebooted autopilot): a new vehicle.
        A flight in progress ends (``link-lost``, its record written); nothing of the old boot
        is kept (stamps, streams asked for, parameters, the thrust scale, pending commands); the
        companion connects again as at start-up: idle (or vehicle-busy if it is armed)."""
        in_flight = self.phase in ("starting", "flying", "landing") and not self._busy_landing
        self.event("vehicle", f"the autopilot rebooted: {why}; connecting to it as a new vehicle")
        if in_flight:
            if self.status in ("flying", "landed-early", "aborted", "completed", "timeout"):
                self.status = "link-lost"
            self.reason = f"the autopilot rebooted in flight ({why})"
            self._complete()
        view, link = self.link.view, self.link
        view.att_t_us = view.pos_t_us = view.load_t_us = -1
        view.p_l = view.v_l = view.p_q = view.v_q = view.quat = None
        view.params.clear()
        link.pending.clear()
        link.quad_history.clear()
        link.new_load = False
        self.link_setup.param_set_sent = False
        self.max_thrust_n = None
        self.t_ctrl_us = -1
        self._meas = self._new_measurement()
        self._last_sp = None
        self.landing_cmd_sent = False
        self.abort_land_at = None
        self._landing_since_us = None
        self._busy_landing = False
        self._boot.clear()
        if self.phase != "done":
            self.phase = "connecting"

    def _choose_heading(self) -> None:
        """At the start: the law asks for the heading of the track (``desired_rotation(u,
        traj.t)``, eqs 27-28). A vehicle resting more than 90° off it (a return flight from the
        landing point: 180°) keeps its own heading instead: at 180° the attitude error of eq
        (30), ½(R_dᵀR − RᵀR_d)^∨, vanishes and the tilt errors change sign — the vehicle lifted
        its load turning about an unstable equilibrium and diverged 0.7 s in. The desired
        attitude is turned about its own thrust axis (b3, hence the force on the load, is the
        law's), the desired body rates with it."""
        self.heading_offset_rad = 0.0
        q = self.link.view.quat
        if q is None or self.setup is None:
            return
        r = v.quat_to_mat(q)
        yaw = math.atan2(r[3], r[0])
        t = self.setup.cc.traj.t
        track = math.atan2(t[1], t[0])
        d = (yaw - track + math.pi) % (2 * math.pi) - math.pi
        if abs(d) > HEADING_HOLD_ABOVE_RAD:
            self.heading_offset_rad = d
            self.event("mission", f"heading: the vehicle rests facing {math.degrees(yaw):.0f} deg, the track points "
                                  f"{math.degrees(track):.0f} deg; it keeps its heading (the track "
                                  f"{abs(math.degrees(d)):.0f} deg off its nose)")

    def _headed(self, sp: Any) -> Any:
        """The setpoint turned by ``heading_offset_rad`` about the desired thrust axis:
        R_d' = R_d R_z(δ), ω_d' = R_z(δ)ᵀ ω_d (eq 29's rate in the turned frame); thrust unchanged."""
        d = self.heading_offset_rad
        if d == 0.0:
            return sp
        c, s = math.cos(d), math.sin(d)
        w = sp.w_qd
        return sp._replace(quat_d=v.quat_mul(sp.quat_d, (math.cos(d / 2), 0.0, 0.0, math.sin(d / 2))),
                           w_qd=(c * w[0] + s * w[1], -s * w[0] + c * w[1], w[2]))

    def _count_reports(self, msgs: list) -> None:
        """Count the reports that trigger a control step (ODOMETRY, or LOCAL_POSITION_NED for a
        low-rate load source) among the frames one poll received: several between two steps
        mean the loop fell behind (``lifecycle.OverrunMonitor``)."""
        trigger = "LOCAL_POSITION_NED" if self.link.trigger_on_position else "ODOMETRY"
        self._reports_rx += sum(1 for m in msgs if m.get_type() == trigger)
