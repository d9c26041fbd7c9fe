"""The law's measurement from what the autopilot (and a load tracker) report.

With a load source at the control rate the load report is as fresh as the quad's: the cable
state comes from the two bodies' positions and velocities (``longline.base.cable``). With a
low-rate one (ArduPilot's payload at 10 Hz, a Zenoh key, ODOMETRY asked for below the control
rate) the cable is estimated between reports: from the last report's cable direction and rate
(against the quad state of the same instant) the cable equation ω̇_c = q × u / (m_q l) (eq 12)
is integrated forward with u = f R e3 from the last thrust sent and the measured attitude, and
the load is put a cable length below the current quad (eq 1; docs/companion.md).

With ``estimator=True`` the low-rate path is the cable-state EKF instead
(``companion.cable_estimator``, docs/estimator.md): predicted at every quad report with the
thrust form of eqs (1), (12) (the link gives no IMU), corrected by each load report at its own
stamp (latency compensated by re-propagation), slack-aware. The control-rate path (a load report
of the same instant) stays the exact geometry of the two bodies: nothing to filter there.

The plant's ``TENSION_N`` (NAMED_VALUE_FLOAT, 10 Hz) goes into ``Measurement.tension_n`` (the
robust mass estimate's tension path, docs/robust-control.md §5); NaN when none came or the
value has not changed for ``TENSION_STALE_US`` of vehicle time.
"""

from __future__ import annotations

from typing import Any

import math

from companion import cable_estimator as ce
from longline.base.cable import cable_propagate_to, cable_state
from companion.controller import Measurement
from companion.estimator_params import CableEstimatorParams, est_const
from longline.base import vec as v

#: the estimate between load reports steps eq (12) at most this long [µs]
PROPAGATE_STEP_US = 1000
#: a load report within this of the quad's state counts as of the same instant [µs]
SAME_INSTANT_US = 1000
#: a tension reading unchanged for this long [µs] of vehicle time is stale (NaN)
TENSION_STALE_US = 500_000
#: the EKF of the low-rate path: the thrust form (no IMU on the link); the load report carries
#: its own stamp (latency 0 here: the history still reaches 0.1 s back)
EKF_PARAMS = CableEstimatorParams(input_source="thrust", accel_noise_m_s2=0.05,
                                  load_fix={"velocity": True, "latency_s": 0.0})


#: between low-rate load reports: ``bridge`` — eq (12) forward from the last report (the
#: default); ``ekf`` — the cable-state EKF, every report fused at its stamp
CABLE_ESTIMATORS = ("bridge", "ekf")


def cable_measurement(p_l, v_l, p_q, v_q, quat) -> Measurement | None:
    """The measurement from the two bodies' reports; None when they coincide."""
    ok, q, w_c = cable_state(p_l, v_l, p_q, v_q)
    return Measurement(p_l, v_l, q, w_c, quat, p_q, v_q) if ok else None


class LoadMeasurement:
    """The measurement for the latest quad state (keeps the estimate between load reports)."""

    def __init__(self, estimator: bool = False, rate_hz: float = 250.0, ground_z_m: float = -math.inf) -> None:
        # the EKF path (``longline companion --cable-estimator ekf``) is not the default: it
        # flies the low-rate scenarios (tests/processes/test_companion_lowrate.py) no better
        # than the eq-12 bridge (docs/estimator.md, "In the companion process")
        self.report_t_us = -1  # stamp of the load report the estimate started from
        self.est: tuple | None = None  # (q, w_c, t_us) of the estimate
        self.estimator = estimator
        self.rate_hz = rate_hz
        self.ground_z_m = ground_z_m  # the mission's start: a fix on it re-initialises a refusing EKF
        self.ekf: tuple | None = None  # (EstConst, EstState)
        self._ten = (math.nan, -1)  # (last tension value, vehicle stamp it changed) [N, µs]

    def tension(self, view: Any) -> float:
        """The plant's tension reading, NaN when absent or stale."""
        t_n = getattr(view, "tension_n", math.nan)
        now = max(view.pos_t_us, view.load_t_us)
        if not math.isfinite(t_n):
            return math.nan
        if t_n != self._ten[0]:
            self._ten = (t_n, now)
        return t_n if now - self._ten[1] <= TENSION_STALE_US else math.nan

    def measure(self, link: Any, model: Any, thrust_n: float, m_hat_kg: float = 0.0) -> Measurement | None:
        """``link``: the ``MavlinkLink`` (its ``view``, ``trigger_on_position``, ``quad_at``);
        ``model``: the companion's model (``quad_mass_kg``, ``cable_length_m``); ``thrust_n``:
        the last thrust sent; ``m_hat_kg``: the law's load-mass estimate (the EKF's thrust form
        needs it for the load's acceleration, eq 11). None while a report is missing."""
        view = link.view
        if None in (view.p_l, view.p_q, view.quat):
            return None
        ten = self.tension(view)
        if not link.trigger_on_position or abs(view.pos_t_us - view.load_t_us) <= SAME_INSTANT_US:
            m = cable_measurement(view.p_l, view.v_l, view.p_q, view.v_q, view.quat)
            return None if m is None else m._replace(tension_n=ten)
        if self.estimator:
            return self._ekf_measure(link, model, thrust_n, ten, m_hat_kg)
        if self.report_t_us != view.load_t_us:
            quad = link.quad_at(view.load_t_us)
            if quad is None and self.est is None:
                return None
            # (no quad state of that stamp yet: ArduPilot's payload report arrives ahead of the
            # vehicle's streams; the estimate goes on from the previous report until it comes)
            rep = cable_measurement(view.p_l, view.v_l, quad[0], quad[1], view.quat) if quad is not None else None
            if rep is None and self.est is None:
                return None
            if rep is not None:
                self.report_t_us = view.load_t_us
                self.est = (rep.q, rep.w_c, view.load_t_us)
        q, w, t_e = self.est
        b3 = v.mat_col(v.quat_to_mat(view.quat), 2)
        q, w, t_e = cable_propagate_to(q, w, t_e, view.pos_t_us, b3, thrust_n, model.quad_mass_kg,
                                       model.cable_length_m, PROPAGATE_STEP_US)
        self.est = (q, w, t_e)
        length = model.cable_length_m
        p_l = v.axpy(-length, q, view.p_q)
        v_l = v.axpy(-length, v.cross(w, q), view.v_q)
        return Measurement(p_l, v_l, q, w, view.quat, view.p_q, view.v_q, ten)

    def _ekf_measure(self, link: Any, model: Any, thrust_n: float, ten: float, m_hat_kg: float) -> Measurement | None:
        """The low-rate path through the EKF (docs/estimator.md): predict to the quad's stamp,
        fuse a new load report at its stamp, output q, ω_c, p_l, v_l."""
        view = link.view
        t_s = view.pos_t_us / 1e6
        f = thrust_n if math.isfinite(thrust_n) else model.quad_mass_kg * model.gravity_m_s2
        inp = ce.QuadInput(view.p_q, view.v_q, view.quat, f, (0.0, 0.0, 0.0), max(0.0, m_hat_kg))
        if self.ekf is None:
            quad = link.quad_at(view.load_t_us)
            if quad is None:
                return None
            ok, q0, w0 = cable_state(view.p_l, view.v_l, quad[0], quad[1])
            if not ok:
                return None
            c = est_const(EKF_PARAMS, model.cable_length_m, model.quad_mass_kg, model.gravity_m_s2, self.rate_hz,
                          self.ground_z_m)
            self.ekf = (c, ce.est_init(c, t_s, inp, q0, w0))
        c, st = self.ekf
        st = ce.est_predict(st, t_s, inp, c)
        if self.report_t_us != view.load_t_us:
            self.report_t_us = view.load_t_us
            st = ce.est_update_load_fix(st, view.load_t_us / 1e6, ce.LoadFix(view.p_l, view.v_l, True), c)
        self.ekf = (c, st)
        out = ce.est_output(st, t_s, c)
        return Measurement(out.p_l, out.v_l, out.q, out.w_c, view.quat, view.p_q, view.v_q, ten, out.a_l)
