"""A flight in progress and its end: the safety envelope, mass events as payload releases,
the end rules, the flight record and the state published on Zenoh. A mixin of
``companion.node.flight.Companion``."""

from __future__ import annotations

import math
import time
from typing import Any

from companion import ground_ops
from companion.controller import Measurement
from companion.node.mavlink_link import M
from companion.node.profiles import mode_name
from companion.node.record import companion_row
from companion.node.timing import STATE_FIELDS
from companion.safety import is_within_envelope
from longline.base import vec as v
from longline.records.columns import C_EP, C_PSIQ, INDEX


class FlightEndMixin:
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
        self.apm.flight_step(self.law.leg, loc, meas.p_l)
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
                 "control_periods": self.ctrl_periods, "reason": self.reason or None,
                 "loop_priority": getattr(self, "loop_priority", None)}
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
