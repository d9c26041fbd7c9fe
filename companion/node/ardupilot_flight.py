"""The ``ardupilot`` profile's part of a flight: the hooks ``companion.node.flight`` calls.

One :class:`ArduPilotFlight` per companion flying an ArduPilot vehicle (docs/ardupilot.md):

- **connected**: the streams (ALL + EXTRA3, so that TERRAIN_REQUEST comes and is answered) and
  the parameters of ``ardupilot_link.READ_PARAMS``;
- **idle**: progress lines of what it waits for (EKF absolute position, origin, HOME, the
  payload, ...), the refusals (GUID_OPTIONS bit 3 unset and not allowed to set it; no payload),
  GUID_OPTIONS set only when allowed (``--set-params`` / ``LONGLINE_SET_PARAMS=1``);
- **starting**: GUIDED_NOGPS before arming (ArduPilot arms in the mode it flies);
- **calibrating** (between the offboard switch and the mission's t = 0): the 1 m hover of the
  quad alone, its load on the ground, that gives the thrust scale;
- **flying**: the cable tension from the quad's dynamics into the measurement (the mass
  estimate's input), a release by PARAM_SET SIM_SLUP_WEIGHT (the SITL payload's own means; a
  real vehicle uses MAV_CMD_DO_GRIPPER), the hand-over to ArduPilot's LAND at location 13 (the
  quad ~0.3 m over the ground, 1.2 m behind the payload it set down: LAND lands it there and
  disarms), the true mass for the log from SIM_SLUP_WEIGHT (the dataflash SLUP force equals it).
"""

from __future__ import annotations

import math
import os
import time
from typing import Any

from companion.ardupilot import guid_options_problem, guid_options_with_thrust
from companion.node import ardupilot_link as al
from companion.node.mavlink_link import M
from longline.base import vec as v

GUIDED_NOGPS = 20


def may_set_params_from_env() -> bool:
    return os.environ.get("LONGLINE_SET_PARAMS", "").strip().lower() in ("1", "true", "yes")


class ArduPilotFlight:
    def __init__(self, comp: Any, may_set_params: bool = False):
        self.comp = comp
        self.link = comp.link
        self.may_set_params = may_set_params or may_set_params_from_env()
        self.readiness = al.Readiness(need_payload=self.link.load_source == "payload")
        self.refused: str | None = None
        self.calib: al.HoverCalibration | None = None
        self.tension: al.QuadTension | None = None
        self.guid_set_sent = False
        self.t_armed_s: float | None = None
        self.t_ready_s: float | None = None
        self.rate_hz = 50.0
        self.info: dict[str, Any] = {}
        self.locations: list[int] = []
        self.swing: list[tuple[float, float, float, int]] = []  # (t_s, along, cross, location)
        self._swing_t_us = -1

    # ---------------------------------------------------------------- connection / idle
    def connected(self, rate_hz: float) -> None:
        self.rate_hz = rate_hz
        al.request_streams(self.link, rate_hz)
        for name in al.READ_PARAMS:
            self.link.request_param(name)
        self._last_ask = time.monotonic()

    def idle_tick(self, now: float) -> None:
        """Progress, refusals, and asking again for what a lossy link lost."""
        view = self.link.view
        if now - getattr(self, "_last_ask", 0.0) > 3.0:
            self._last_ask = now
            for name in al.READ_PARAMS:
                if name not in view.params:
                    self.link.request_param(name)
            if self.readiness.missing(self.link):
                al.request_streams(self.link, self.rate_hz)
        g = view.params.get("GUID_OPTIONS")
        if (g is not None and self.may_set_params and not self.guid_set_sent
                and guid_options_problem(g) is not None):
            self.guid_set_sent = True
            new = guid_options_with_thrust(g)
            self.link.set_param("GUID_OPTIONS", new)
            self.comp.event("link", f"setting GUID_OPTIONS {int(g)} -> {new} (thrust read as thrust; --set-params)")
        line = self.readiness.progress(self.link, now)
        if line is not None:
            self.comp.event("wait", line)
        if self.refused is None:
            why = al.refusal(self.link, self.readiness, self.may_set_params)
            if why is not None:
                self.refused = why
                self.comp.event("error", why)

    def ready(self) -> bool:
        ok = self.refused is None and not self.readiness.missing(self.link)
        if ok and self.t_ready_s is None:
            self.t_ready_s = self._t_s()
        return ok

    def check_start(self) -> None:
        """``start`` on an ArduPilot vehicle: refused (``RequestError``) while refused or not ready."""
        from companion.node.request import RequestError

        if self.refused is not None:
            raise RequestError(f"start refused: {self.refused}")
        miss = self.readiness.missing(self.link)
        if miss:
            raise RequestError("start refused: waiting for " + "; ".join(miss))

    def params_ok(self) -> bool:
        return guid_options_problem(self.link.view.params.get("GUID_OPTIONS")) is None

    def _t_s(self) -> float:
        view = self.link.view
        return max(view.pos_t_us, view.att_t_us, 0) / 1e6

    # ---------------------------------------------------------------- starting
    def before_arming(self) -> bool:
        """True when the vehicle is in GUIDED_NOGPS (else the mode command is sent)."""
        view = self.link.view
        if view.custom_mode == GUIDED_NOGPS:
            return True
        pc = self.link.pending.get(M.MAV_CMD_DO_SET_MODE)
        if pc is None or pc.result not in (None, M.MAV_RESULT_ACCEPTED) or (
                pc.result == M.MAV_RESULT_ACCEPTED and time.monotonic() - pc.sent_wall > 1.5):
            self.link.command(M.MAV_CMD_DO_SET_MODE, 1, GUIDED_NOGPS, 0)
        return False

    def start_calibration(self, model: Any) -> None:
        view = self.link.view
        self.t_armed_s = self._t_s()
        m = self.comp.mission.companion.model
        self.calib = al.HoverCalibration(view.p_q, al.initial_thrust_model(view.params, m.quad_mass_kg),
                                         m.quad_mass_kg, self.comp.setup.cc.traj.t, g=m.gravity_m_s2)
        self.comp.event("phase", f"calibrating: armed at vehicle t = {self.t_armed_s:.1f} s; hover of the quad "
                                 f"alone at 1 m (load on the ground), T_max from MOT_THST_HOVER "
                                 f"{view.params['MOT_THST_HOVER']:.3f}: {self.calib.model0.max_thrust_n:.1f} N")

    def calibration_step(self) -> tuple | None:
        """``(t_us, quat_d, thrust01)`` to send, or None when there is no new state."""
        link, view = self.link, self.link.view
        if not link.new_load or view.p_q is None or view.quat is None:
            return None
        link.new_load = False
        b3 = v.mat_col(v.quat_to_mat(view.quat), 2)
        quat_d, thr = self.calib.step(view.pos_t_us, view.p_q, view.v_q, b3)
        return view.pos_t_us, quat_d, thr

    def calibrated(self) -> float | None:
        """T_max [N] once the hover is measured (reported once)."""
        c = self.calib
        if c is None or not c.done:
            return None
        if "hover01" not in self.info:
            self.info.update(hover01=c.hover01, max_thrust_n=c.model.max_thrust_n,
                             max_thrust_param_n=c.model0.max_thrust_n,
                             param_error_pct=100.0 * (c.model0.max_thrust_n / c.model.max_thrust_n - 1.0))
            self.comp.event("calibration", f"hover {c.hover01:.4f} of the quad alone: T_max = "
                                           f"{c.model.max_thrust_n:.2f} N (MOT_THST_HOVER gave "
                                           f"{c.model0.max_thrust_n:.2f} N, {self.info['param_error_pct']:+.1f} %)")
            self.tension = al.QuadTension(self.comp.mission.companion.model.quad_mass_kg,
                                          self.comp.mission.companion.model.gravity_m_s2)
        return c.model.max_thrust_n

    # ---------------------------------------------------------------- flying
    def on_location(self, loc: int) -> None:
        if not self.locations or self.locations[-1] != loc:
            self.locations.append(loc)

    def measurement(self, meas: Any, thrust_n: float) -> Any:
        """The measurement with the cable tension from the quad's dynamics (and, per payload
        report, a swing sample: the reported payload against the quad of the same stamp)."""
        view = self.link.view
        if view.p_l is not None and view.load_t_us != self._swing_t_us:
            quad = self.link.quad_at(view.load_t_us)
            if quad is not None:
                self._swing_t_us = view.load_t_us
                a, c = al.cable_angles_deg(view.p_l, quad[0], self.comp.setup.cc.traj.t)
                self.swing.append((view.load_t_us / 1e6, a, c, self.comp.location))
        if self.tension is None or meas is None:
            return meas
        meas = self._slack_or_resting(meas)
        b3 = v.mat_col(v.quat_to_mat(view.quat), 2)
        t = self.tension.update(view.pos_t_us, view.v_q, b3, meas.q, thrust_n)
        return meas._replace(tension_n=t)

    def _slack_or_resting(self, meas: Any) -> Any:
        """The estimate between reports assumes a taut cable (``measure``: the load a cable
        length below the quad). While the latest payload report shows it slack (closer than
        ``l - 0.1`` m to the quad state of its stamp: the SITL line carries no tension there)
        or resting on the ground, the report itself is the truth: the load law's 9, 10 and the
        lift-off guard (10 -> 1) must see the load on the ground, not a load hanging below."""
        view = self.link.view
        m = self.comp.mission
        l_m = m.companion.model.cable_length_m
        quad = self.link.quad_at(view.load_t_us)
        p_q_then = quad[0] if quad is not None else view.p_q
        dist = v.norm(v.sub(p_q_then, view.p_l))
        resting = view.p_l[2] <= m.start.z_m + 0.02 and abs(view.v_l[2]) < 0.05
        if dist >= l_m - 0.1 and not resting:
            return meas
        d = v.sub(view.p_q, view.p_l)
        n = v.norm(d)
        q = v.scale(1.0 / n, d) if n > 1e-6 else (0.0, 0.0, 1.0)
        return meas._replace(p_l=tuple(float(x) for x in view.p_l), v_l=tuple(float(x) for x in view.v_l),
                             q=q, w_c=(0.0, 0.0, 0.0))

    def true_mass_kg(self) -> float:
        return self.link.view.params.get("SIM_SLUP_WEIGHT", math.nan)

    def release(self, amount_kg: float) -> bool:
        """The SITL payload: SIM_SLUP_WEIGHT lowered by ``amount_kg`` (False: not a SITL payload)."""
        w = self.link.view.params.get("SIM_SLUP_WEIGHT")
        if w is None or self.link.view.params.get("SIM_SLUP_ENABLE", 0.0) < 0.5:
            return False
        new = max(0.001, w - amount_kg)  # never 0: the model divides by it
        self.link.set_param("SIM_SLUP_WEIGHT", new)
        self.info.setdefault("releases", []).append({"t_s": self._t_s(), "from_kg": w, "to_kg": new})
        return True

    def _flight_stats(self) -> dict[str, Any]:
        """Landing errors (ArduPilot's own payload report), mass estimates, cruise swing."""
        from longline.records.columns import C_LOC, C_MH, C_T

        out: dict[str, Any] = {}
        view, m = self.link.view, self.comp.mission
        if view.p_l is not None and m is not None:
            lp = m.landing
            out["final_payload_world_m"] = view.p_l
            out["final_payload_error_m"] = math.hypot(view.p_l[0] - lp.x_m, view.p_l[1] - lp.y_m)
        if view.p_l is not None and view.p_q is not None:
            out["final_quad_world_m"] = view.p_q
            out["final_quad_from_payload_m"] = math.hypot(view.p_q[0] - view.p_l[0], view.p_q[1] - view.p_l[1])
        texts = [t for _, t in view.statustexts]
        out["payload_landed_text"] = next((t for t in reversed(texts) if "SlungPayload: landed" in t), None)
        rows = self.comp.rows
        rel = self.info.get("releases")
        if rows and self.comp.t0_us is not None:
            t_rel = (rel[0]["t_s"] - self.comp.t0_us / 1e6) if rel else math.inf
            cruise = [r[C_MH] for r in rows if r[C_LOC] in (3, 5) and t_rel - 3.0 <= r[C_T] < t_rel]
            if not cruise:  # no release: the whole cruise
                cruise = [r[C_MH] for r in rows if r[C_LOC] in (3, 5)]
            out["mass_cruise_kg"] = sum(cruise) / len(cruise) if cruise else None
            if rel:
                new_kg = rel[0]["to_kg"]
                after = [(r[C_T] - t_rel, r[C_MH]) for r in rows if r[C_T] >= t_rel]
                # the estimate ripples with the cable's swing (±6 % at 0.5 kg, the 2.8 s pendulum):
                # "by 2 s" is the mean over the second second after the release
                w = [m_ for t, m_ in after if 1.0 <= t < 2.0]
                out["mass_after_release_2s_kg"] = sum(w) / len(w) if w else None
                w = [m_ for t, m_ in after if 2.0 <= t < 5.0]
                out["mass_after_release_kg"] = sum(w) / len(w) if w else None
                out["mass_settle_5pct_s"] = _settle_time(after, new_kg, 0.05, 1.0, 6.0)
                out["release_at_flight_s"] = t_rel
        cruise_sw = [(t, a, c) for t, a, c, loc in self.swing if loc == 5]
        out["swing_cruise"] = al.swing_stats(cruise_sw)
        out["locations"] = list(self.locations)
        return out

    def summary_extra(self) -> dict[str, Any]:
        ap, view = self.link.ap, self.link.view
        lead = ap.payload_lead_us
        out = dict(self.info)
        out.update(self._flight_stats())
        out.update(armed_at_vehicle_s=self.t_armed_s, ready_at_vehicle_s=self.t_ready_s,
                   ready_marks_vehicle_s=dict(self.readiness.marks), terrain_requests=ap.terrain_requests,
                   terrain_replies=ap.terrain_replies, payload_reports=ap.payload_reports,
                   payload_lead_ms_mean=(sum(lead) / len(lead) / 1000.0) if lead else None,
                   params={k: view.params.get(k) for k in al.READ_PARAMS},
                   statustexts=[t for _, t in list(view.statustexts)][-60:])
        return {"ardupilot": out}


def _settle_time(samples: list[tuple[float, float]], target: float, tol: float, window_s: float,
                 horizon_s: float) -> float | None:
    """First time after which the ``window_s`` running mean of ``(t, x)`` stays within
    ``tol · target`` of ``target`` up to ``horizon_s`` (None: never)."""
    s = [(t, x) for t, x in samples if t <= horizon_s]
    means = []
    for i, (t, _) in enumerate(s):
        w = [x for tt, x in s[: i + 1] if tt > t - window_s]
        means.append((t, sum(w) / len(w)))
    settle = None
    for t, mean in means:
        if abs(mean - target) <= tol * target:
            settle = t if settle is None else settle
        else:
            settle = None
    return settle
