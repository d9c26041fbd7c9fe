"""A mission compiled into the companion's constant structs, and the planned flight.

- :func:`companion_const`: the control law's ``CompanionConst`` (trajectory, load law, ground
  operations, filters, blend, thrust limit, robust controller) — the same for the in-process
  simulator (``longline.sim.run.build``) and the MAVLink companion (``companion.node``).
- :func:`control_setup`: what a harness needs around it (initial mass estimate, the control
  period as physics steps); :func:`start_measurement`: the measurement of the vehicle at rest on
  the mission's start (the companion compiles its law on it before it connects).
- :func:`traj_const` / :func:`plan`: mission geometry → automaton constants, and the planned
  flight (the automaton run against a load that tracks its reference perfectly), used to
  validate missions before anything flies.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from companion import automaton as am
from companion import route_follow as rf
from companion.automaton import TrajConst
from companion.controller import CompanionConst, Measurement
from companion.ground_ops import GroundConst
from companion.load_control import LoadConst
from companion.params import Betas
from companion.robust_control import robust_const
from longline.base.jit import njit
from longline.base.vec import Quat, quat_normalize

if TYPE_CHECKING:
    from mission.schema import Mission


class Plan(NamedTuple):
    duration_s: float  # time until location 8 (full) or the transit end (transit-only)
    locations: tuple[int, ...]  # locations visited, in order
    min_height_m: float  # lowest reference height after lift-off
    final_along_m: float  # where the reference stops along the track


def traj_const(betas: Betas, start, landing, transit_only: bool, extended: bool = False,
               legs: np.ndarray = rf.NO_ROUTE) -> TrajConst:
    """``TrajConst`` for points with ``x_m, y_m, z_m`` (ground: ``start.z_m``); ``legs``: a
    multi-leg route's table (``Mission.route_legs``; ``t`` is then the first leg's direction and
    ``distance_m`` the route's length)."""
    dx, dy = landing.x_m - start.x_m, landing.y_m - start.y_m
    d = math.hypot(dx, dy)
    if legs.shape[0] > 0:
        dx, dy, d = legs[0, rf.L_TX], legs[0, rf.L_TY], float(legs[:, rf.L_D].sum())
        return TrajConst((start.x_m, start.y_m, start.z_m), (float(dx), float(dy), 0.0), d, transit_only,
                         *_betas(betas), extended, np.ascontiguousarray(legs, dtype=np.float64))
    return TrajConst((start.x_m, start.y_m, start.z_m), (dx / d, dy / d, 0.0), d, transit_only,
                     *_betas(betas), extended)


def _betas(b: Betas) -> tuple[float, ...]:
    return (b.liftoff_height_m, b.cruise_speed_m_s, b.descent_speed_m_s, b.touchdown_height_m,
            b.final_height_m, b.climb_rate_m_s, b.vertical_decel_m_s2, b.forward_accel_m_s2,
            b.forward_decel_m_s2)


class ControlSetup(NamedTuple):
    """The compiled law and its timing, for any harness that runs it."""

    cc: CompanionConst  # the law's constants
    m_hat0: float  # initial mass estimate [kg]
    dt_s: float  # physics period [s] (1 / sim.physics_rate_hz)
    ratio: int  # physics steps per control period

    @property
    def control_dt_s(self) -> float:
        """The control period [s] (``dt_s * ratio``)."""
        return self.dt_s * self.ratio


def companion_const(m: Mission) -> CompanionConst:
    """The compiled controller's constants for mission ``m`` (simulator and companion alike)."""
    ext = m.ground_ops
    tc = traj_const(m.betas, m.start, m.landing, m.phases == "transit", ext, m.route_legs)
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
                     g.touchdown_speed_m_s, g.touchdown_time_s, g.liftoff_confirm_s)
    blend = m.realistic if c.blend.enabled is None else c.blend.enabled
    rc = robust_const(c, m.realistic)  # issue 12: controller paper|robust
    # auto: the reference's acceleration on the realistic plant and for the robust law on any plant
    # (the measured one closes a fast loop through a delayed link: docs/robust-control.md §1)
    accel_ref = ((m.realistic or rc.on) if c.filters.accel_source == "auto"
                 else c.filters.accel_source == "reference")
    t_max = c.model.max_thrust_n
    if t_max is None:
        t_max = 4.0 * m.plant.rotors.max_thrust_per_rotor_n if m.realistic else math.inf
    return CompanionConst(tc, lc, c.filters.accel_tau_s, c.filters.cable_ff_tau_s,
                          c.filters.attitude_ff_tau_s, gc, blend, c.blend.omega_rad_s,
                          c.blend.max_jerk_m_s3, c.blend.start_speed_error_m_s, t_max, accel_ref, rc)


def control_setup(m: Mission) -> ControlSetup:
    """The law of mission ``m`` and its timing: the control period is the integer number of
    physics steps nearest to ``sim.physics_rate_hz / companion.rate_hz``."""
    rate = m.sim.physics_rate_hz
    return ControlSetup(companion_const(m), m.companion.estimator.initial_mass_kg, 1.0 / rate,
                        int(round(rate / m.companion.rate_hz)))


def start_attitude(tc: TrajConst) -> Quat:
    """The vehicle at rest on the start: level, body x along the track."""
    yaw = math.atan2(tc.t[1], tc.t[0])
    return quat_normalize((math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)))


def start_measurement(m: Mission, cc: CompanionConst) -> Measurement:
    """The measurement of the vehicle at rest on the mission's start: the load on the start
    point, the cable straight up (q = e3), the quad a cable length above (``p_q = p_l + l q``,
    eq 1), nothing moving — what the simulator's plant starts from."""
    zero = (0.0, 0.0, 0.0)
    p_l = cc.traj.start
    p_q = (p_l[0], p_l[1], p_l[2] + m.vehicle.cable_length_m)
    return Measurement(p_l, zero, (0.0, 0.0, 1.0), zero, start_attitude(cc.traj), p_q, zero)


def plan(betas: Betas, start, landing, transit_only: bool, max_s: float, dt: float = 0.01,
         extended: bool = False, legs: np.ndarray = rf.NO_ROUTE) -> Plan:
    """Run the automaton alone, feeding its own reference back as the load measurement."""
    tc = traj_const(betas, start, landing, transit_only, extended, legs)
    t, locs, n_locs, min_h, s = _run(tc, betas.transit_end_m, int(max_s / dt) + 1, dt)
    return Plan(t, tuple(int(x) for x in locs[:n_locs]), min_h, s)


@njit
def _run(tc, transit_end_m, n, dt):
    """The loop of :func:`plan`, compiled: a long mission is millions of automaton steps
    (``sim.max_duration_s`` may be 36000 s, 3.6 million steps at 10 ms), which took tens of
    seconds in the interpreter and blocked whoever validated the mission."""
    st = am.initial_state(tc)
    locs = np.zeros(256, np.int64)  # locations visited (the automaton visits at most 14)
    locs[0] = st.loc
    n_locs = 1
    t, min_h = 0.0, math.inf
    done = False
    for _ in range(n):
        st = am.step(st, dt, st.s, st.h, tc)
        t += dt
        if st.loc != locs[n_locs - 1] and n_locs < locs.shape[0]:
            locs[n_locs] = st.loc
            n_locs += 1
        if st.loc > am.LO:
            min_h = min(min_h, st.h)
        if (tc.transit_only and st.s >= transit_end_m) or st.loc == am.FA_HLZ:
            done = True
            break
    return (t if done else math.inf), locs, n_locs, min_h, st.s
