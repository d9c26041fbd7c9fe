"""What the ``ardupilot`` profile adds around the generic link (docs/ardupilot.md, docs/companion.md).

Thin adapter pieces over ``MavlinkLink`` (I/O) and small pure parts (the hover calibration,
the cable tension from the quad's dynamics), measured against the arducopter SITL:

* :func:`request_streams` — REQUEST_DATA_STREAM ALL + EXTRA3 (EXTRA3 carries TERRAIN_REQUEST:
  without it the SITL slung payload never falls) and SET_MESSAGE_INTERVAL for what the companion
  reads; the TERRAIN_REQUEST answers are in ``MavlinkLink`` (flat terrain at the EKF origin).
* :class:`Readiness` — what the companion waits for before arming (EKF absolute position, the EKF
  origin, HOME, LOCAL_POSITION_NED, the payload's reports, the parameters) and a progress line
  naming what is still missing (never silent: the EKF needs ~42 s of vehicle time);
  :func:`refusal` — GUID_OPTIONS bit 3 unset (unless the companion may set it) or no payload:
  the clear "refusing to fly" text.
* :class:`HoverCalibration` — before the mission the companion lifts the quad alone (the load
  still rests on the ground: 1 m height, the cable is 2 m) and holds it; the mean thrust value of
  the still hover gives ``T_max = m_q g / hover`` (``companion.ardupilot``). MOT_THST_HOVER reads
  0.39, the measured hover is 0.369: a model from the parameter alone is 5.6 % off, and the mass
  estimate with it ~0.2 kg.
* :class:`QuadTension` — the cable tension from the quad's own dynamics,
  ``T q = f R e3 - m_q (p̈_q + g e3)`` (eq 17 read backwards: the force the cable puts on the
  quad), ``f`` the thrust sent, ``p̈_q`` the filtered derivative of LOCAL_POSITION_NED's
  velocity; the robust controller's tension-based mass estimate takes it (it sees the release
  step within a fraction of a second).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from companion.ardupilot import (
    G_M_S2,
    ThrustModel,
    guid_options_problem,
    thrust_model_from_hover_sample,
    thrust_model_from_params,
)
from companion.node.mavlink_link import M
from companion.setpoint import desired_rotation
from longline.base import vec as v

#: parameters read from ArduPilot at connection (the companion logs them in its summary)
READ_PARAMS = ("MOT_THST_HOVER", "MOT_THST_EXPO", "GUID_OPTIONS", "GUID_TIMEOUT", "ANGLE_MAX",
               "SIM_SLUP_ENABLE", "SIM_SLUP_WEIGHT", "SIM_SLUP_LINELEN", "TERRAIN_ENABLE",
               "FS_GCS_ENABLE", "MAV_GCS_SYSID", "FS_EKF_ACTION", "FS_THR_ENABLE")
#: EKF_STATUS_REPORT flags the companion waits for (and CONST_POS_MODE clear)
EKF_READY = (M.EKF_ATTITUDE | M.EKF_VELOCITY_HORIZ | M.EKF_POS_HORIZ_ABS | M.EKF_POS_VERT_ABS)
#: vehicle seconds the payload may stay silent after the EKF is ready before the companion refuses
PAYLOAD_WAIT_S = 5.0


def request_streams(link: Any, rate_hz: float) -> None:
    """Ask ArduPilot for everything the companion reads (idempotent: asked again on a lossy link)."""
    for stream in (M.MAV_DATA_STREAM_ALL, M.MAV_DATA_STREAM_EXTRA3):
        link.conn.mav.request_data_stream_send(link.target_system, M.MAV_COMP_ID_AUTOPILOT1, stream, 4, 1)
    for name, hz in (("ATTITUDE_QUATERNION", rate_hz), ("LOCAL_POSITION_NED", rate_hz),
                     ("GLOBAL_POSITION_INT", 10.0), ("EKF_STATUS_REPORT", 2.0), ("SYS_STATUS", 2.0),
                     ("HOME_POSITION", 1.0), ("GPS_GLOBAL_ORIGIN", 1.0), ("EXTENDED_SYS_STATE", 2.0)):
        link.set_interval(getattr(M, "MAVLINK_MSG_ID_" + name), hz)


@dataclass
class Readiness:
    """What the companion still waits for before it may arm an ArduPilot vehicle."""

    need_payload: bool = True
    last_text: str = ""
    last_report_wall: float = -1e9
    t_ekf_ready_us: int | None = None
    marks: dict[str, float] = field(default_factory=dict)  # what became ready, at vehicle time [s]

    def missing(self, link: Any) -> list[str]:
        view, ap = link.view, link.ap
        out = []
        f = ap.ekf_flags
        if f is None:
            out.append("EKF_STATUS_REPORT")
        elif (f & EKF_READY) != EKF_READY or f & M.EKF_CONST_POS_MODE:
            out.append(f"EKF absolute position (flags {f:#x}; ArduPilot needs ~42 s after boot)")
        if ap.ekf_origin is None:
            out.append("EKF origin (GPS_GLOBAL_ORIGIN)")
        if view.origin is None:
            out.append("HOME_POSITION")
        if view.p_q is None:
            out.append("LOCAL_POSITION_NED")
        if not view.sensors_ok:
            out.append("pre-arm checks (SYS_STATUS)")
        if self.need_payload and view.p_l is None:
            out.append("the slung payload's GLOBAL_POSITION_INT (sysid 2, comp 35)")
        missing_params = [n for n in ("MOT_THST_HOVER", "GUID_OPTIONS") if n not in view.params]
        if missing_params:
            out.append("parameters " + ", ".join(missing_params))
        t_s = max(view.pos_t_us, view.att_t_us, 0) / 1e6
        for what in ("EKF", "HOME", "LOCAL", "pre-arm", "payload"):
            if what not in self.marks and not any(what in m for m in out):
                self.marks[what] = t_s
        if "EKF" in self.marks and self.t_ekf_ready_us is None:
            self.t_ekf_ready_us = max(view.pos_t_us, view.att_t_us, 0)
        return out

    def progress(self, link: Any, now_wall: float, every_s: float = 5.0) -> str | None:
        """A line saying what is awaited: when it changes, else every ``every_s`` s (wall)."""
        miss = self.missing(link)
        text = "waiting for " + "; ".join(miss) if miss else "ready"
        if text != self.last_text or (miss and now_wall - self.last_report_wall >= every_s):
            self.last_text, self.last_report_wall = text, now_wall
            t_s = max(link.view.pos_t_us, link.view.att_t_us, 0) / 1e6
            return f"{text} (vehicle t = {t_s:.1f} s)"
        return None


def refusal(link: Any, readiness: Readiness, may_set_params: bool) -> str | None:
    """The reason the companion refuses to fly this vehicle, or None."""
    view = link.view
    g = view.params.get("GUID_OPTIONS")
    problem = guid_options_problem(g) if g is not None else None  # not read yet: still waiting
    if problem is not None and not may_set_params:
        return problem + " (or run the companion with --set-params / LONGLINE_SET_PARAMS=1)"
    if readiness.need_payload and view.p_l is None and readiness.t_ekf_ready_us is not None:
        waited = (max(view.pos_t_us, view.att_t_us, 0) - readiness.t_ekf_ready_us) / 1e6
        if waited > PAYLOAD_WAIT_S:
            slup = view.params.get("SIM_SLUP_ENABLE")
            why = (f"SIM_SLUP_ENABLE = {slup:g}" if slup is not None else
                   "SIM_SLUP_ENABLE not found (no SITL payload model)")
            return (f"no slung payload: no GLOBAL_POSITION_INT from sysid {link.payload[0]} comp "
                    f"{link.payload[1]} {waited:.0f} s after the EKF was ready ({why}); --load-source payload "
                    "needs the payload's reports — refusing to fly")
    return None


def initial_thrust_model(params: dict[str, float], quad_mass_kg: float) -> ThrustModel:
    """Before the calibration: ``T_max`` from MOT_THST_HOVER (the quad alone) and the mission's
    quad mass (ArduPilot has no mass parameter)."""
    return thrust_model_from_params(params["MOT_THST_HOVER"], quad_mass_kg,
                                    mot_thst_expo=params.get("MOT_THST_EXPO", 0.65))


# ------------------------------------------------------------------ hover calibration (pure)
class HoverCalibration:
    """Lift the quad alone to ``height_m`` over where it stands, hold, average the thrust value.

    ``step(t_us, p_q, v_q, b3)`` returns ``(quat_d, thrust01)``; ``done`` and ``model`` once the
    hold has ``samples_s`` of still hover (|v_z| < 0.1 m/s). PD + integral position loop
    (``ω`` 2 rad/s, ζ 1, integral 1 /s³), tilt limited to 20°; the yaw follows ``heading``."""

    def __init__(self, p0: tuple, model0: ThrustModel, quad_mass_kg: float, heading: tuple,
                 height_m: float = 1.0, climb_m_s: float = 0.5, settle_s: float = 2.0,
                 samples_s: float = 3.0, g: float = G_M_S2):
        self.p0, self.model0, self.m, self.heading, self.g = p0, model0, quad_mass_kg, heading, g
        self.height, self.climb, self.settle, self.samples_s = height_m, climb_m_s, settle_s, samples_s
        self.t0_us: int | None = None
        self.t_prev_us: int | None = None
        self.i_z = 0.0
        self.sum = 0.0
        self.n = 0
        self.t_sampled = 0.0
        self.last01 = model0.normalized(quad_mass_kg * g)
        self.model: ThrustModel | None = None
        self.hover01: float | None = None

    @property
    def done(self) -> bool:
        return self.model is not None

    def step(self, t_us: int, p_q: tuple, v_q: tuple, b3: tuple) -> tuple[tuple, float]:
        if self.t0_us is None:
            self.t0_us = self.t_prev_us = t_us
        dt = min(max((t_us - self.t_prev_us) / 1e6, 0.0), 0.1)
        self.t_prev_us = t_us
        t = (t_us - self.t0_us) / 1e6
        t_climb = self.height / self.climb
        z_r = self.p0[2] + min(self.height, self.climb * t)
        vz_r = self.climb if t < t_climb else 0.0
        w, ki = 2.0, 1.0
        e = (p_q[0] - self.p0[0], p_q[1] - self.p0[1], p_q[2] - z_r)
        ev = (v_q[0], v_q[1], v_q[2] - vz_r)
        self.i_z = max(-3.0, min(3.0, self.i_z + ki * e[2] * dt))
        a = [-w * w * e[0] - 2 * w * ev[0], -w * w * e[1] - 2 * w * ev[1],
             -w * w * e[2] - 2 * w * ev[2] - self.i_z + self.g]
        lim = math.tan(math.radians(20.0)) * a[2]
        h = math.hypot(a[0], a[1])
        if h > lim > 0:
            a[0], a[1] = a[0] * lim / h, a[1] * lim / h
        u = (self.m * a[0], self.m * a[1], self.m * a[2])
        quat_d = v.mat_to_quat(desired_rotation(u, self.heading))
        thrust_n = max(0.0, v.dot(u, b3))
        thr01 = self.model0.normalized_clamped(thrust_n, 0.05, 0.9)
        if t > t_climb + self.settle and abs(v_q[2]) < 0.1 and self.model is None:
            # the value sent one period ago is the one the vehicle flew during this period
            self.sum += self.last01 * dt
            self.t_sampled += dt
            if self.t_sampled >= self.samples_s:
                self.hover01 = self.sum / self.t_sampled
                self.model = thrust_model_from_hover_sample(self.hover01, self.m, self.g)
        self.last01 = thr01
        return quat_d, thr01


# ------------------------------------------------------------------ tension from the quad (pure)
class QuadTension:
    """``T = q · (f b3 - m_q (p̈_q + g e3))`` with ``p̈_q`` a first-order filtered derivative of
    the quad's velocity (time constant ``tau_s``); NaN until primed."""

    def __init__(self, quad_mass_kg: float, g: float = G_M_S2, tau_s: float = 0.06):
        self.m, self.g, self.tau = quad_mass_kg, g, tau_s
        self.t_us: int | None = None
        self.v_prev: tuple | None = None
        self.acc = (0.0, 0.0, 0.0)
        self.f_prev = math.nan  # thrust sent before this state (the one it answers)

    def update(self, t_us: int, v_q: tuple, b3: tuple, q: tuple, thrust_n: float) -> float:
        f = self.f_prev
        self.f_prev = thrust_n
        if self.t_us is None or t_us <= self.t_us:
            if self.t_us is None:
                self.t_us, self.v_prev = t_us, v_q
            return math.nan
        dt = (t_us - self.t_us) / 1e6
        raw = tuple((a - b) / dt for a, b in zip(v_q, self.v_prev))
        al = 1.0 - math.exp(-dt / self.tau) if self.tau > 0 else 1.0
        self.acc = tuple(a + al * (r - a) for a, r in zip(self.acc, raw))
        self.t_us, self.v_prev = t_us, v_q
        if not math.isfinite(f):
            return math.nan
        fq = (f * b3[0] - self.m * self.acc[0], f * b3[1] - self.m * self.acc[1],
              f * b3[2] - self.m * (self.acc[2] + self.g))
        return max(0.0, v.dot(fq, q))


__all__ = [
    "EKF_READY",
    "READ_PARAMS",
    "HoverCalibration",
    "QuadTension",
    "Readiness",
    "initial_thrust_model",
    "refusal",
    "request_streams",
]


# ------------------------------------------------------------------ swing (pure)
def cable_angles_deg(p_l: tuple, p_q: tuple, along: tuple) -> tuple[float, float]:
    """``(along-track, cross-track)`` angle of the cable from the vertical [deg] (load -> quad,
    positive when the load trails behind / lies to the right of the track); ``along`` is the
    track's unit direction (world frame)."""
    d = v.sub(p_q, p_l)
    cross = (-along[1], along[0], 0.0)  # left of the track
    return (math.degrees(math.atan2(v.dot(d, along), d[2])), math.degrees(math.atan2(v.dot(d, cross), d[2])))


def swing_stats(samples: list[tuple[float, float, float]], skip_s: float = 2.0) -> dict[str, float] | None:
    """Swing of ``(t_s, along_deg, cross_deg)`` samples of one steady stretch (cruise): after
    ``skip_s``, half the peak-to-peak of each angle (the swing amplitude), its mean (the steady
    trail angle) and the largest |angle| from the vertical. None with fewer than 5 samples."""
    if not samples:
        return None
    t0 = samples[0][0]
    s = [x for x in samples if x[0] - t0 >= skip_s]
    if len(s) < 5:
        return None
    al = [x[1] for x in s]
    cr = [x[2] for x in s]
    return {"n": len(s), "duration_s": s[-1][0] - s[0][0],
            "along_amplitude_deg": (max(al) - min(al)) / 2, "along_mean_deg": sum(al) / len(al),
            "cross_amplitude_deg": (max(cr) - min(cr)) / 2,
            "max_angle_deg": max(math.hypot(a, c) for a, c in zip(al, cr))}


def warm_up() -> None:
    """Compile the vector helpers these pieces call from Python (numba compiles each on first
    use: seconds on a loaded machine, in the middle of a calibration or the first flying step)."""
    from companion.ardupilot import ThrustModel

    cal = HoverCalibration((0.0, 0.0, 0.0), ThrustModel(80.0), 3.0, (1.0, 0.0, 0.0))
    cal.step(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    cal.step(20000, (0.0, 0.0, 0.01), (0.0, 0.0, 0.1), (0.0, 0.0, 1.0))
    qt = QuadTension(3.0)
    for t in (0, 20000, 40000):
        qt.update(t, (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, 1.0), 30.0)
    cable_angles_deg((0.0, 0.0, 0.0), (0.1, 0.0, 2.0), (1.0, 0.0, 0.0))
    d = v.sub((0.0, 0.0, 2.0), (0.0, 0.0, 0.0))
    v.scale(1.0 / v.norm(d), d)
