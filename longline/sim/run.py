"""The in-process simulator harness: mission → compiled kernel → a flight record.

No sockets: the plant, the autopilot's attitude loop and the companion run in one process and
one compiled loop (``longline.sim.kernel``). The law's constants come from ``mission.compile``,
the record's summary and files from ``longline.records`` (``summary``, ``logfile``); the kernel
does no I/O.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from companion.controller import CompanionConst
from longline.records.columns import NCOL, STATUS_NAMES
from longline.records.summary import FlightRecord
from companion.estimator_params import CableEstimatorParams, LoadFixParams, est_const
from longline.sim import kernel as K
from longline.sim.faultmodel import FaultModel, FaultSpec
from longline.sim.plants import LoadObsConst, load_obs_off
from mission.compile import control_setup, plan, start_attitude
from mission.schema import Mission
from sitl_plant.dynamics import PlantState
from sitl_plant.params import attitude_const, plant_const, realism_const, sensor_const
from sitl_plant.realistic import real_init_landed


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
    real: Any = None  # realistic plant: (s0, RealConst, SensorConst, sensor seed, latency steps,
    # LoadObsConst (degraded load observations), sp_due (the setpoint link, link_schedule))


def build(m: Mission) -> Setup:
    cs = control_setup(m)
    cc = cs.cc
    tc = cc.traj
    quat = start_attitude(tc)
    yaw = math.atan2(tc.t[1], tc.t[0])
    zero = (0.0, 0.0, 0.0)
    s0 = PlantState(tc.start, zero, (0.0, 0.0, 1.0), zero, quat, zero)
    rate = m.sim.physics_rate_hz
    p = plan(m.betas, m.start, m.landing, m.phases == "transit", m.sim.max_duration_s,
             extended=tc.extended, legs=tc.legs)
    horizon = min(m.sim.max_duration_s, 1.5 * p.duration_s + m.sim.hold_after_touchdown_s + 20.0
                  + (60.0 if tc.extended else 0.0))  # + lift-off from and landing on the ground
    kinds = [K.EV_TIME if e.at_time_s is not None else K.EV_LOAD_ALONG for e in m.events]
    values = [e.at_time_s if e.at_time_s is not None else e.at_load_along_m for e in m.events]
    deltas = [e.mass_change_kg for e in m.events]
    for leg, d in m.route_releases:  # after the mission's events: event_steps index m.events first
        kinds.append(K.EV_WAYPOINT)
        values.append(float(leg))
        deltas.append(d)
    real = None
    if m.realistic:
        rc = realism_const(m.plant, m.vehicle, m.start.z_m)
        sc = sensor_const(m.plant.sensors)
        s_real = real_init_landed(tc.start, m.vehicle.load_mass_kg, rc, yaw, m.plant.wind.seed)
        real = (s_real, rc, sc, m.plant.sensors.seed, int(round(m.plant.sensors.latency_s * rate)),
                load_obs(m, cs.ratio, cs.dt_s), link_schedule(m, cs.ratio, cs.dt_s,
                                                                       int(horizon * rate) + 1))
    return Setup(s0, m.vehicle.load_mass_kg, cs.m_hat0, plant_const(m.vehicle),
                 attitude_const(m.autopilot, m.vehicle), cc, cs.dt_s,
                 cs.ratio, int(horizon * rate) + 1,
                 int(round(m.sim.hold_after_touchdown_s * rate)), m.betas.transit_end_m,
                 np.array(kinds, dtype=np.int64), np.array(values, dtype=np.float64),
                 np.array(deltas, dtype=np.float64), real)


def load_obs(m: Mission, ratio: int, dt_s: float) -> LoadObsConst:
    """Degraded load observations of a realistic mission (``plant.sensors.load_rate_hz``): the
    fix period and age in physics steps and the companion's EKF (IMU form; its fix noise the
    sensor model's, floored) — off when ``load_rate_hz`` is None."""
    sp = m.plant.sensors
    if sp.load_rate_hz is None:
        return load_obs_off(ratio, dt_s)
    n_fix = max(1, int(round(1.0 / (sp.load_rate_hz * dt_s))))
    age = max(sp.load_latency_s - sp.latency_s, 0.0)
    p = CableEstimatorParams(input_source="imu", max_latency_s=min(0.25, age + 0.05),
                             load_fix=LoadFixParams(rate_hz=sp.load_rate_hz,
                                                    position_noise_std_m=max(sp.load_position_noise_std_m, 2e-3),
                                                    velocity=sp.load_fix_velocity,
                                                    velocity_noise_std_m_s=max(sp.load_velocity_noise_std_m_s, 5e-3),
                                                    latency_s=min(age, 0.25)))
    cm = m.companion.model
    ec = est_const(p, cm.cable_length_m, cm.quad_mass_kg, cm.gravity_m_s2, 1.0 / (ratio * dt_s), m.start.z_m)
    return LoadObsConst(n_fix, int(round(sp.load_latency_s / dt_s)), int(ratio), float(dt_s),
                        bool(sp.load_fix_velocity), ec)


def link_schedule(m: Mission, ratio: int, dt_s: float, n_max: int) -> np.ndarray:
    """The physics step at which each control tick's setpoint reaches the autopilot (-1: lost),
    drawn from ``longline.sim.faultmodel.FaultModel`` (``plant.link``); empty: a perfect link."""
    lk = m.plant.link
    if not lk.on:
        return K.NO_LINK
    fm = FaultModel(FaultSpec(latency_ms=lk.latency_ms, jitter_ms=lk.jitter_ms,
                              loss_probability=lk.loss_probability), lk.seed, "uplink")
    n = n_max // ratio + 2
    due = np.empty(n, dtype=np.int64)
    for i in range(n):
        t = i * ratio * dt_s
        fate = fm.decide(t)
        due[i] = -1 if fate.lost else int(math.ceil(fate.deliver_at_s[0] / dt_s - 1e-9))
    return due


def run(m: Mission, setup: Setup | None = None) -> FlightRecord:
    """Fly the mission to its end (or the time limit) in process."""
    su = setup or build(m)
    log = np.empty((su.n_max, NCOL))
    ev_step = np.full(len(su.ev_kind), -1, dtype=np.int64)
    t0 = time.perf_counter()
    if su.real is None:
        n, status = K.simulate(su.s0, su.m_l0, su.m_hat0, su.pc, su.ac, su.cc, su.dt_s, su.ratio,
                               su.n_max, su.hold_steps, su.transit_end_m, su.ev_kind, su.ev_value,
                               su.ev_delta, ev_step, log)
    else:
        s0, rc, sc, seed, n_lat, lo, sp_due = su.real
        n, status = K.simulate_real(s0, su.m_l0, su.m_hat0, rc, sc, seed, n_lat, su.ac, su.cc, su.dt_s,
                                    su.ratio, su.n_max, su.hold_steps, su.transit_end_m, su.ev_kind,
                                    su.ev_value, su.ev_delta, ev_step, log, lo, sp_due)
    wall = time.perf_counter() - t0
    return FlightRecord(m, log[:n], STATUS_NAMES[int(status)], tuple(int(x) for x in ev_step), wall)
