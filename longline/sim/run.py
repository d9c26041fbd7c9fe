"""The in-process simulator harness: mission → compiled kernel → log, summary and plots.

No sockets: the plant, the autopilot's attitude loop and the companion run in one process and
one compiled loop (``longline.sim.kernel``). File output is here; the kernel does none.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from companion.automaton import LOCATION_NAMES
from companion.controller import CompanionConst
from companion.ground_ops import GroundConst
from companion.load_control import LoadConst
from mission.compile import plan, traj_const
from longline.sim import kernel as K
from longline.base.vec import quat_normalize
from mission.schema import Mission
from sitl_plant.dynamics import PlantState
from sitl_plant.params import attitude_const, plant_const, realism_const, sensor_const
from sitl_plant.realistic import real_init_landed

SETTLE_BAND = 0.02  # ±2 % of the true mass


@dataclass(frozen=True, slots=True)
class Setup:
    """Everything the kernel takes, built once from a validated mission."""

    s0: PlantState
    m_l0: float
    m_hat0: float
    pc: Any
    ac: Any
    cc: CompanionConst
    dt_s: float
    ratio: int
    n_max: int
    hold_steps: int
    transit_end_m: float
    ev_kind: np.ndarray
    ev_value: np.ndarray
    ev_delta: np.ndarray
    real: Any = None  # realistic plant: (s0, RealConst, SensorConst, sensor seed, latency steps)


@dataclass(frozen=True, slots=True)
class SimResult:
    mission: Mission
    log: np.ndarray  # one row per physics step, columns kernel.COLUMNS
    status: str
    event_steps: tuple[int, ...]  # physics step after which each mass event applied (-1: never)
    wall_time_s: float


def companion_const(m: Mission) -> CompanionConst:
    """The compiled controller's constants for mission ``m`` (also used by the companion)."""
    ext = m.ground_ops
    tc = traj_const(m.betas, m.start, m.landing, m.phases == "transit", ext)
    c = m.companion
    lc = LoadConst(c.model.quad_mass_kg, c.model.cable_length_m, c.model.gravity_m_s2,
                   c.gains.k1, c.gains.k2, c.gains.k3, c.gains.k4, c.gains.nu, c.gains.c1,
                   c.estimator.min_mass_kg, c.estimator.max_mass_kg)
    g = c.ground
    w = g.quad_pos_freq_rad_s
    gc = GroundConst(ext, g.approach_speed_m_s, g.takeup_climb_m_s, g.taut_tolerance_m, g.lift_ramp_n_s,
                     g.liftoff_detect_m, w * w, 2.0 * g.quad_pos_damping * w, g.quad_pos_ki_s3,
                     math.radians(g.max_tilt_deg),
                     g.settle_time_s, g.slack_drop_m, g.setdown_offset_m, g.move_speed_m_s,
                     g.touchdown_speed_m_s, g.touchdown_time_s)
    blend = m.realistic if c.blend.enabled is None else c.blend.enabled
    accel_ref = m.realistic if c.filters.accel_source == "auto" else c.filters.accel_source == "reference"
    t_max = c.model.max_thrust_n
    if t_max is None:
        t_max = 4.0 * m.plant.rotors.max_thrust_per_rotor_n if m.realistic else math.inf
    return CompanionConst(tc, lc, c.filters.accel_tau_s, c.filters.cable_ff_tau_s,
                          c.filters.attitude_ff_tau_s, gc, blend, c.blend.omega_rad_s,
                          c.blend.max_jerk_m_s3, t_max, accel_ref)


def build(m: Mission) -> Setup:
    cc = companion_const(m)
    tc = cc.traj
    c = m.companion
    yaw = math.atan2(tc.t[1], tc.t[0])
    quat = quat_normalize((math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)))
    zero = (0.0, 0.0, 0.0)
    s0 = PlantState(tc.start, zero, (0.0, 0.0, 1.0), zero, quat, zero)
    rate = m.sim.physics_rate_hz
    p = plan(m.betas, m.start, m.landing, m.phases == "transit", m.sim.max_duration_s,
             extended=tc.extended)
    horizon = min(m.sim.max_duration_s, 1.5 * p.duration_s + m.sim.hold_after_touchdown_s + 20.0
                  + (60.0 if tc.extended else 0.0))  # + lift-off from and landing on the ground
    kinds = [K.EV_TIME if e.at_time_s is not None else K.EV_LOAD_ALONG for e in m.events]
    values = [e.at_time_s if e.at_time_s is not None else e.at_load_along_m for e in m.events]
    real = None
    if m.realistic:
        rc = realism_const(m.plant, m.vehicle, m.start.z_m)
        sc = sensor_const(m.plant.sensors)
        s_real = real_init_landed(tc.start, m.vehicle.load_mass_kg, rc, yaw, m.plant.wind.seed)
        real = (s_real, rc, sc, m.plant.sensors.seed, int(round(m.plant.sensors.latency_s * rate)))
    return Setup(s0, m.vehicle.load_mass_kg, c.estimator.initial_mass_kg, plant_const(m.vehicle),
                 attitude_const(m.autopilot, m.vehicle), cc, 1.0 / rate,
                 int(round(rate / c.rate_hz)), int(horizon * rate) + 1,
                 int(round(m.sim.hold_after_touchdown_s * rate)), m.betas.transit_end_m,
                 np.array(kinds, dtype=np.int64), np.array(values, dtype=np.float64),
                 np.array([e.mass_change_kg for e in m.events], dtype=np.float64), real)


def run(m: Mission, setup: Setup | None = None) -> SimResult:
    """Fly the mission to its end (or the time limit) in process."""
    su = setup or build(m)
    log = np.empty((su.n_max, K.NCOL))
    ev_step = np.full(len(su.ev_kind), -1, dtype=np.int64)
    t0 = time.perf_counter()
    if su.real is None:
        n, status = K.simulate(su.s0, su.m_l0, su.m_hat0, su.pc, su.ac, su.cc, su.dt_s, su.ratio,
                               su.n_max, su.hold_steps, su.transit_end_m, su.ev_kind, su.ev_value,
                               su.ev_delta, ev_step, log)
    else:
        s0, rc, sc, seed, n_lat = su.real
        n, status = K.simulate_real(s0, su.m_l0, su.m_hat0, rc, sc, seed, n_lat, su.ac, su.cc, su.dt_s,
                                    su.ratio, su.n_max, su.hold_steps, su.transit_end_m, su.ev_kind,
                                    su.ev_value, su.ev_delta, ev_step, log)
    wall = time.perf_counter() - t0
    return SimResult(m, log[:n], K.STATUS_NAMES[int(status)], tuple(int(x) for x in ev_step), wall)


def _settling(t: np.ndarray, m_hat: np.ndarray, m_true: np.ndarray, i0: int, i1: int):
    """Seconds from row i0 until m̂ first enters ±2 % of the true mass, and the overshoot after."""
    band = SETTLE_BAND * m_true[i0:i1]
    inside = np.nonzero(np.abs(m_hat[i0:i1] - m_true[i0:i1]) <= band)[0]
    if len(inside) == 0:
        return None, None
    j = i0 + int(inside[0])
    over = float(max(0.0, np.max(m_hat[j:i1] - m_true[j:i1])))
    return float(t[j] - t[i0]), over


def summarize(r: SimResult) -> dict[str, Any]:
    """The figures of ``summary.json`` (docs/sim.md defines each)."""
    m, L = r.mission, r.log
    c = {n: i for i, n in enumerate(K.COLUMNS)}
    t = L[:, c["t_s"]]
    loc = L[:, c["location"]].astype(int)
    sim_time = float(t[-1]) if len(t) else 0.0
    # mass events: the start and each mass change that happened
    starts = [0] + sorted(k + 1 for k in r.event_steps if 0 <= k + 1 < len(t))
    bounds = starts[1:] + [len(t)]
    settle, over = [], []
    for i0, i1 in zip(starts, bounds):
        s, o = _settling(t, L[:, c["mass_est_kg"]], L[:, c["mass_true_kg"]], i0, i1)
        settle.append(None if s is None else round(s, 6))
        over.append(None if o is None else round(o, 9))
    e_p = L[:, c["load_pos_err_m"]]
    by_loc = {str(k): float(np.max(e_p[loc == k])) for k in sorted(set(loc.tolist()))}
    landing_error = None
    if m.phases == "full" and len(t):
        lp = m.landing
        landing_error = float(math.hypot(L[-1, c["load_x_m"]] - lp.x_m, L[-1, c["load_y_m"]] - lp.y_m))
    # columns a companion flying a real autopilot cannot know (moments, tension, true mass) may be
    # NaN; everything else must be finite
    unknowable = {c["tau_x_n_m"], c["tau_y_n_m"], c["tau_z_n_m"], c["tension_n"], c["mass_true_kg"],
                  c["e_r_x"], c["e_r_y"], c["e_r_z"]} | {c[n] for n in K.COLUMNS[K.C_ROT:]}  # + plant extras
    known = [i for i in range(L.shape[1]) if i not in unknowable]
    finite = bool(np.all(np.isfinite(L[:, known])))
    max_err = float(np.max(e_p)) if len(t) else math.inf
    max_psi_q = float(np.max(L[:, c["psi_q"]]))
    stable = (r.status == "completed" and finite and max_err < m.sim.stable_max_load_err_m
              and max_psi_q < 0.5)
    tau = L[:, c["tau_x_n_m"]:c["tau_z_n_m"] + 1]
    visits = [int(loc[0])] + [int(b) for a, b in zip(loc[:-1], loc[1:]) if a != b] if len(t) else []
    return {
        "schema": "longline.summary/1",
        "mission": m.name,
        "status": r.status,
        "stable": stable,
        "sim_time_s": sim_time,
        "wall_time_s": r.wall_time_s,
        "realtime_factor": sim_time / r.wall_time_s if r.wall_time_s > 0 else None,
        "physics_rate_hz": m.sim.physics_rate_hz,
        "companion_rate_hz": m.companion.rate_hz,
        "final_location": int(loc[-1]) if len(t) else None,
        "final_location_name": LOCATION_NAMES.get(int(loc[-1])) if len(t) else None,
        "locations_visited": visits,
        "landing_error_m": landing_error,
        "mass_event_times_s": [round(float(t[i]), 6) for i in starts],
        "mass_true_kg": [float(L[i, c["mass_true_kg"]]) for i in starts],
        "mass_settle_s": settle,
        "mass_overshoot_kg": over,
        "mass_final_estimate_kg": float(L[-1, c["mass_est_kg"]]),
        "max_load_pos_err_m": max_err,
        "max_load_pos_err_m_by_location": by_loc,
        "max_psi_q": max_psi_q,
        "max_psi_r": float(np.max(L[:, c["psi_r"]])),
        "peak_thrust_n": float(np.max(np.abs(L[:, c["thrust_n"]]))),
        "peak_moment_n_m": float(np.nanmax(np.abs(tau))) if np.any(np.isfinite(tau)) else None,
        "min_load_z_m": float(np.min(L[:, c["load_z_m"]])),
        **_realistic_figures(r, L, c, loc),
    }


def _realistic_figures(r: SimResult, L: np.ndarray, c: dict, loc: np.ndarray) -> dict[str, Any]:
    """Figures of the realistic plant: bodies vs the ground, rotors vs their limits, the mass
    estimate in cruise (location 5, from 3 s after each mass change). ``{}`` for the paper plant."""
    m = r.mission
    if not m.realistic or not len(L):
        return {}
    ground = m.start.z_m
    rot = L[:, c["rotor1_n"]:c["rotor4_n"] + 1]
    f_max, f_min = m.plant.rotors.max_thrust_per_rotor_n, m.plant.rotors.min_thrust_per_rotor_n
    t = L[:, c["t_s"]]
    changes = [t[k + 1] for k in r.event_steps if 0 <= k + 1 < len(t)]
    cruise = loc == 5
    for tc in changes:
        cruise &= ~((t >= tc) & (t < tc + 3.0))
    m_true, m_hat = L[:, c["mass_true_kg"]], L[:, c["mass_est_kg"]]
    err = np.abs(m_hat[cruise] - m_true[cruise]) / m_true[cruise] if cruise.any() else np.array([])
    quad_low = L[:, c["quad_z_m"]] - m.plant.ground.skid_height_m
    return {
        "plant_model": "realistic",
        "min_body_z_m": float(min(np.min(L[:, c["load_z_m"]]), np.min(quad_low)) - ground),
        "max_rotor_thrust_n": float(np.max(rot)),
        "min_rotor_thrust_n": float(np.min(rot)),
        "rotor_limits_n": [f_min, f_max],
        "rotors_within_limits": bool(np.all(rot <= f_max + 1e-9) and np.all(rot >= f_min - 1e-9)),
        "rotor_saturated_fraction": float(np.mean(np.any(rot >= f_max - 1e-6, axis=1))),
        "max_tension_n": float(np.max(L[:, c["tension_n"]])),
        "min_tension_n": float(np.min(L[:, c["tension_n"]])),
        "mass_cruise_max_error_pct": float(100.0 * np.max(err)) if len(err) else None,
        "mass_cruise_mean_error_pct": float(100.0 * np.mean(err)) if len(err) else None,
        "quad_landed_disarmed": bool(loc[-1] == 14),
    }


def write_log_csv(r: SimResult, path: Path, row_rate_hz: float | None = None) -> None:
    """Write the log decimated to ``sim.log_rate_hz`` (always keeping the last row); the log's
    rows come at ``row_rate_hz`` (default: the physics rate)."""
    rate = row_rate_hz or r.mission.sim.physics_rate_hz
    every = max(1, int(round(rate / r.mission.sim.log_rate_hz)))
    idx = np.arange(0, len(r.log), every)
    if len(r.log) and idx[-1] != len(r.log) - 1:
        idx = np.append(idx, len(r.log) - 1)
    fmt = ["%.6f", "%d"] + ["%.9g"] * (K.NCOL - 2)
    np.savetxt(path, r.log[idx], delimiter=",", header=",".join(K.COLUMNS), comments="", fmt=fmt)


def write_outputs(r: SimResult, out: Path, plot: bool = True) -> dict[str, Any]:
    """``out/log.csv``, ``out/summary.json`` and ``out/plots.png``; returns the summary."""
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(r)
    write_log_csv(r, out / "log.csv")
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "mission.json").write_text(r.mission.model_dump_json(indent=2, by_alias=True) + "\n")
    if plot:
        from longline.records.plots import figure5

        figure5([(r.mission.name, r.log)], out / "plots.png", title=r.mission.name)
    return summary
