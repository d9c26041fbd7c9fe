"""The in-process simulator's fused loop: plant physics + autopilot attitude loop + companion.

One compiled function runs a whole mission; every equation it calls is the readable core
(``sitl_plant.dynamics``, ``sitl_plant.attitude``, ``companion.controller``) — nothing is
re-implemented here. Timing mirrors the SITL stack: physics and the inner attitude loop at the
physics rate, the companion at its own rate (an integer divisor), the setpoint held between
companion ticks. Time is an integer count of physics steps (``t_us = k * dt_us``).

Every physics step writes one row of ``log`` (columns in ``COLUMNS``).
"""

from __future__ import annotations

import math

import numpy as np

from companion.controller import Measurement, companion_init, companion_step
from longline.base import vec as v
from longline.base.filters import deriv3_init, deriv3_step
from longline.base.jit import njit
from longline.base.rng import rng_init
from sitl_plant.attitude import attitude_control
from sitl_plant.dynamics import quad_position, quad_velocity, rk4_step, tension
from sitl_plant.realistic import (SensorReading, measurement_of, real_reading, real_step,
                                  sense, wind_at)

COLUMNS = (
    "t_s", "location",
    "load_x_m", "load_y_m", "load_z_m", "load_vx_m_s", "load_vy_m_s", "load_vz_m_s",
    "quad_x_m", "quad_y_m", "quad_z_m", "quad_vx_m_s", "quad_vy_m_s", "quad_vz_m_s",
    "ref_x_m", "ref_y_m", "ref_z_m", "ref_vx_m_s", "ref_vy_m_s", "ref_vz_m_s",
    "ref_ax_m_s2", "ref_ay_m_s2", "ref_az_m_s2",
    "q_x", "q_y", "q_z", "qd_x", "qd_y", "qd_z",
    "att_w", "att_x", "att_y", "att_z", "attd_w", "attd_x", "attd_y", "attd_z",
    "rate_x_rad_s", "rate_y_rad_s", "rate_z_rad_s", "rated_x_rad_s", "rated_y_rad_s", "rated_z_rad_s",
    "e_r_x", "e_r_y", "e_r_z", "psi_q", "psi_r",
    "thrust_n", "tau_x_n_m", "tau_y_n_m", "tau_z_n_m",
    "mass_true_kg", "mass_est_kg", "tension_n", "load_pos_err_m",
    # realistic plant (paper model: rotors NaN, cable taut, nothing on the ground, no wind)
    "rotor1_n", "rotor2_n", "rotor3_n", "rotor4_n", "cable_taut", "load_on_ground", "quad_on_ground",
    "wind_x_m_s", "wind_y_m_s", "wind_z_m_s", "mass_frozen",
)
NCOL = len(COLUMNS)
_I = {name: i for i, name in enumerate(COLUMNS)}
C_T, C_LOC, C_PL, C_VL, C_PQ, C_VQ = _I["t_s"], _I["location"], _I["load_x_m"], _I["load_vx_m_s"], _I["quad_x_m"], _I["quad_vx_m_s"]
C_REF, C_VREF, C_AREF = _I["ref_x_m"], _I["ref_vx_m_s"], _I["ref_ax_m_s2"]
C_Q, C_QD, C_ATT, C_ATTD = _I["q_x"], _I["qd_x"], _I["att_w"], _I["attd_w"]
C_W, C_WD, C_ER, C_PSIQ, C_PSIR = _I["rate_x_rad_s"], _I["rated_x_rad_s"], _I["e_r_x"], _I["psi_q"], _I["psi_r"]
C_F, C_TAU, C_MT, C_MH, C_TEN, C_EP = _I["thrust_n"], _I["tau_x_n_m"], _I["mass_true_kg"], _I["mass_est_kg"], _I["tension_n"], _I["load_pos_err_m"]
C_ROT, C_TAUT, C_LG, C_QG, C_WIND, C_FRZ = (_I["rotor1_n"], _I["cable_taut"], _I["load_on_ground"],
                                           _I["quad_on_ground"], _I["wind_x_m_s"], _I["mass_frozen"])

# status codes returned by simulate()
COMPLETED, TIMEOUT, DIVERGED = 0, 1, 2
STATUS_NAMES = {COMPLETED: "completed", TIMEOUT: "timeout", DIVERGED: "diverged"}

# event trigger kinds
EV_TIME, EV_LOAD_ALONG = 0, 1


@njit
def _put(row, col, x):
    for i in range(len(x)):
        row[col + i] = x[i]


@njit
def measure(s, pc):
    """The in-process sensor: exact state (the paper's plant has no sensor model)."""
    return Measurement(s.p_l, s.v_l, s.q, s.w_c, s.quat, quad_position(s, pc), quad_velocity(s, pc))


@njit
def _log_common(row, t_s, dg, sp, p_l, v_l, p_q, v_q, q, quat, w_q, r, r_d, att, f, m_l, ten):
    """The columns both plant models fill the same way."""
    row[C_T] = t_s
    row[C_LOC] = dg.ref.loc
    _put(row, C_PL, p_l)
    _put(row, C_VL, v_l)
    _put(row, C_PQ, p_q)
    _put(row, C_VQ, v_q)
    _put(row, C_REF, dg.ref.p)
    _put(row, C_VREF, dg.ref.v)
    _put(row, C_AREF, dg.ref.a)
    _put(row, C_Q, q)
    _put(row, C_QD, dg.q_d)
    _put(row, C_ATT, quat)
    _put(row, C_ATTD, sp.quat_d)
    _put(row, C_W, w_q)
    _put(row, C_WD, sp.w_qd)
    _put(row, C_ER, att.e_r)
    dq = v.sub(q, dg.q_d)
    row[C_PSIQ] = 0.5 * v.dot(dq, dq)
    row[C_PSIR] = 0.5 * v.mat_frob2(v.mat_sub(r, r_d))
    row[C_F] = f
    _put(row, C_TAU, att.tau)
    row[C_MT] = m_l
    row[C_MH] = dg.m_hat
    row[C_TEN] = ten
    row[C_EP] = v.norm(v.sub(p_l, dg.ref.p))


@njit
def simulate(s0, m_l0, m_hat0, pc, ac, cc, dt_s, ratio, n_max, hold_steps, transit_end_m,
             ev_kind, ev_value, ev_delta, ev_step, log):
    """Fly one mission; returns ``(n_rows, status)``. ``ev_step`` receives each event's step."""
    s = s0
    m_l = m_l0
    dt_c = dt_s * ratio
    cst = companion_init(measure(s, pc), m_hat0, cc)
    cst, sp, dg = companion_step(cst, measure(s, pc), dt_c, cc)  # setpoint for the first period
    rate_ff = deriv3_init(sp.w_qd)
    fired = np.zeros(len(ev_kind), dtype=np.bool_)
    in8 = 0
    status = TIMEOUT
    k = 0
    while k < n_max:
        if k > 0 and k % ratio == 0:
            cst, sp, dg = companion_step(cst, measure(s, pc), dt_c, cc)
        # autopilot inner loop (eqs 30-33) at the physics rate
        r = v.quat_to_mat(s.quat)
        r_d = v.quat_to_mat(sp.quat_d)
        rate_ff = deriv3_step(rate_ff, sp.w_qd, dt_s, ac.rate_ff_tau_s)
        att = attitude_control(r, s.w_q, r_d, sp.w_qd, rate_ff.d, ac)
        f = sp.thrust_n
        # log the state at t_k with the inputs applied over [t_k, t_k+1)
        row = log[k]
        _log_common(row, k * dt_s, dg, sp, s.p_l, s.v_l, quad_position(s, pc), quad_velocity(s, pc), s.q,
                    s.quat, s.w_q, r, r_d, att, f, m_l, tension(s, f, m_l, pc))
        for i in range(4):
            row[C_ROT + i] = math.nan
        row[C_TAUT] = 1.0
        row[C_LG] = 0.0
        row[C_QG] = 0.0
        _put(row, C_WIND, (0.0, 0.0, 0.0))
        row[C_FRZ] = 1.0 if dg.frozen else 0.0
        # end of mission?
        along = v.dot(v.sub(s.p_l, cc.traj.start), cc.traj.t)
        status, in8 = _end_check(row, f, att.tau, dg.ref.loc, 8, in8, hold_steps, cc.traj.transit_only,
                                 along, transit_end_m)
        if status != TIMEOUT:
            k += 1
            break
        m_l = _fire_events(fired, ev_kind, ev_value, ev_delta, ev_step, k, k * dt_s, along, m_l)
        s = rk4_step(s, f, att.tau, m_l, dt_s, pc)
        k += 1
    return k, status


@njit
def _end_check(row, f, tau, loc, end_loc, n_end, hold_steps, transit_only, along, transit_end_m):
    """After logging a step: ``(DIVERGED | COMPLETED | TIMEOUT (= go on), steps spent in end_loc)``.

    Diverged: a non-finite error, thrust or moment. Completed: a full mission ``hold_steps``
    after reaching ``end_loc``, a transit-only one at ``transit_end_m`` along the track."""
    if not (math.isfinite(row[C_EP]) and math.isfinite(f) and math.isfinite(tau[0])
            and math.isfinite(tau[1]) and math.isfinite(tau[2])):
        return DIVERGED, n_end
    if loc == end_loc:
        n_end += 1
    if (not transit_only and n_end > hold_steps) or (transit_only and along >= transit_end_m):
        return COMPLETED, n_end
    return TIMEOUT, n_end


@njit
def _fire_events(fired, ev_kind, ev_value, ev_delta, ev_step, k, t_s, along, m_l):
    """Mass-change events (a bucket that dumps water, a parcel that is released): new m_l."""
    for e in range(len(ev_kind)):
        if not fired[e]:
            x = t_s if ev_kind[e] == EV_TIME else along
            if x >= ev_value[e]:
                fired[e] = True
                ev_step[e] = k
                m_l = max(m_l + ev_delta[e], 1e-9)
    return m_l


NREAD = 23  # floats in a packed SensorReading


@njit
def _pack(buf, i, r):
    j = 0
    for x in (r.p_q, r.v_q, r.w_q, r.acc_b, r.p_l, r.v_l):
        for y in x:
            buf[i, j] = y
            j += 1
    for y in r.quat:
        buf[i, j] = y
        j += 1
    buf[i, j] = r.tension_n


@njit
def _unpack(buf, i):
    b = buf[i]
    return SensorReading((b[0], b[1], b[2]), (b[3], b[4], b[5]), (b[18], b[19], b[20], b[21]),
                         (b[6], b[7], b[8]), (b[9], b[10], b[11]), (b[12], b[13], b[14]),
                         (b[15], b[16], b[17]), b[22])


@njit
def _companion_view(rd):
    p_l, v_l, q, w_c, quat = measurement_of(rd)
    return Measurement(p_l, v_l, q, w_c, quat, rd.p_q, rd.v_q)


@njit
def simulate_real(s0, m_l0, m_hat0, rc, sc, sensor_seed, n_lat, ac, cc, dt_s, ratio, n_max, hold_steps,
                  transit_end_m, ev_kind, ev_value, ev_delta, ev_step, log):
    """Fly one mission on the ``realistic`` plant (``sitl_plant.realistic``); returns ``(n, status)``.

    The autopilot's attitude loop reads the noisy attitude and gyro of this instant; the companion
    sees the noisy readings ``n_lat`` physics steps late (the sensor latency). Motors are cut in
    location 14 (OFF). A mission with ground operations ends after ``hold_steps`` in 14, one
    without after ``hold_steps`` in 8, as for the paper plant.
    """
    s = s0
    m_l = m_l0
    dt_c = dt_s * ratio
    rng = rng_init(sensor_seed)
    delay = np.empty((n_lat + 1, NREAD))
    exact = real_reading(s, m_l, rc)
    rng, rd = sense(rng, exact, sc)
    for i in range(n_lat + 1):
        _pack(delay, i, rd)
    meas = _companion_view(rd)
    cst = companion_init(meas, m_hat0, cc)
    cst, sp, dg = companion_step(cst, meas, dt_c, cc)
    rate_ff = deriv3_init(sp.w_qd)
    fired = np.zeros(len(ev_kind), dtype=np.bool_)
    in_end = 0
    end_loc = 14 if cc.ground.enabled else 8
    status = TIMEOUT
    k = 0
    while k < n_max:
        if k > 0:
            exact = real_reading(s, m_l, rc)
            rng, rd = sense(rng, exact, sc)
            _pack(delay, k % (n_lat + 1), rd)
        if k > 0 and k % ratio == 0:
            old = _unpack(delay, (k - n_lat) % (n_lat + 1)) if k >= n_lat else _unpack(delay, 0)
            cst, sp, dg = companion_step(cst, _companion_view(old), dt_c, cc)
        r_true = v.quat_to_mat(s.quat)
        r = v.quat_to_mat(rd.quat)
        r_d = v.quat_to_mat(sp.quat_d)
        rate_ff = deriv3_step(rate_ff, sp.w_qd, dt_s, ac.rate_ff_tau_s)
        att = attitude_control(r, rd.w_q, r_d, sp.w_qd, rate_ff.d, ac)
        f = sp.thrust_n
        tau = att.tau
        if dg.ref.loc == 14:
            f = 0.0
            tau = (0.0, 0.0, 0.0)
        row = log[k]
        _log_common(row, k * dt_s, dg, sp, s.p_l, s.v_l, s.p_q, s.v_q, measurement_of(exact)[2], s.quat,
                    s.w_q, r_true, r_d, att, f, m_l, exact.tension_n)
        _put(row, C_TAU, tau)
        _put(row, C_ROT, s.rotors)
        row[C_TAUT] = s.taut
        row[C_LG] = s.load_on_ground
        row[C_QG] = s.quad_on_ground
        _put(row, C_WIND, wind_at(s, rc))
        row[C_FRZ] = 1.0 if dg.frozen else 0.0
        along = v.dot(v.sub(s.p_l, cc.traj.start), cc.traj.t)
        status, in_end = _end_check(row, f, tau, dg.ref.loc, end_loc, in_end, hold_steps,
                                    cc.traj.transit_only, along, transit_end_m)
        if status != TIMEOUT:
            k += 1
            break
        m_l = _fire_events(fired, ev_kind, ev_value, ev_delta, ev_step, k, k * dt_s, along, m_l)
        s = real_step(s, f, tau, m_l, dt_s, rc)
        k += 1
    return k, status
