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
from longline import vec as v
from longline.filters import deriv3_init, deriv3_step
from longline.jit import njit
from sitl_plant.attitude import attitude_control
from sitl_plant.dynamics import quad_position, quad_velocity, rk4_step, tension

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
)
NCOL = len(COLUMNS)
_I = {name: i for i, name in enumerate(COLUMNS)}
C_T, C_LOC, C_PL, C_VL, C_PQ, C_VQ = _I["t_s"], _I["location"], _I["load_x_m"], _I["load_vx_m_s"], _I["quad_x_m"], _I["quad_vx_m_s"]
C_REF, C_VREF, C_AREF = _I["ref_x_m"], _I["ref_vx_m_s"], _I["ref_ax_m_s2"]
C_Q, C_QD, C_ATT, C_ATTD = _I["q_x"], _I["qd_x"], _I["att_w"], _I["attd_w"]
C_W, C_WD, C_ER, C_PSIQ, C_PSIR = _I["rate_x_rad_s"], _I["rated_x_rad_s"], _I["e_r_x"], _I["psi_q"], _I["psi_r"]
C_F, C_TAU, C_MT, C_MH, C_TEN, C_EP = _I["thrust_n"], _I["tau_x_n_m"], _I["mass_true_kg"], _I["mass_est_kg"], _I["tension_n"], _I["load_pos_err_m"]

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
def measure(s):
    """The in-process sensor: exact state (the paper's plant has no sensor model)."""
    return Measurement(s.p_l, s.v_l, s.q, s.w_c, s.quat)


@njit
def simulate(s0, m_l0, m_hat0, pc, ac, cc, dt_s, ratio, n_max, hold_steps, transit_end_m,
             ev_kind, ev_value, ev_delta, ev_step, log):
    """Fly one mission; returns ``(n_rows, status)``. ``ev_step`` receives each event's step."""
    s = s0
    m_l = m_l0
    dt_c = dt_s * ratio
    cst = companion_init(measure(s), m_hat0, cc)
    cst, sp, dg = companion_step(cst, measure(s), dt_c, cc)  # setpoint for the first period
    rate_ff = deriv3_init(sp.w_qd)
    n_ev = len(ev_kind)
    fired = np.zeros(n_ev, dtype=np.bool_)
    in8 = 0
    status = TIMEOUT
    k = 0
    while k < n_max:
        if k > 0 and k % ratio == 0:
            cst, sp, dg = companion_step(cst, measure(s), dt_c, cc)
        # autopilot inner loop (eqs 30-33) at the physics rate
        r = v.quat_to_mat(s.quat)
        r_d = v.quat_to_mat(sp.quat_d)
        rate_ff = deriv3_step(rate_ff, sp.w_qd, dt_s, ac.rate_ff_tau_s)
        att = attitude_control(r, s.w_q, r_d, sp.w_qd, rate_ff.d, ac)
        f = sp.thrust_n
        # log the state at t_k with the inputs applied over [t_k, t_k+1)
        row = log[k]
        row[C_T] = k * dt_s
        row[C_LOC] = dg.ref.loc
        _put(row, C_PL, s.p_l)
        _put(row, C_VL, s.v_l)
        _put(row, C_PQ, quad_position(s, pc))
        _put(row, C_VQ, quad_velocity(s, pc))
        _put(row, C_REF, dg.ref.p)
        _put(row, C_VREF, dg.ref.v)
        _put(row, C_AREF, dg.ref.a)
        _put(row, C_Q, s.q)
        _put(row, C_QD, dg.q_d)
        _put(row, C_ATT, s.quat)
        _put(row, C_ATTD, sp.quat_d)
        _put(row, C_W, s.w_q)
        _put(row, C_WD, sp.w_qd)
        _put(row, C_ER, att.e_r)
        dq = v.sub(s.q, dg.q_d)
        row[C_PSIQ] = 0.5 * v.dot(dq, dq)
        row[C_PSIR] = 0.5 * v.mat_frob2(v.mat_sub(r, r_d))
        row[C_F] = f
        _put(row, C_TAU, att.tau)
        row[C_MT] = m_l
        row[C_MH] = dg.m_hat
        row[C_TEN] = tension(s, f, m_l, pc)
        row[C_EP] = v.norm(v.sub(s.p_l, dg.ref.p))
        # end of mission?
        along = v.dot(v.sub(s.p_l, cc.traj.start), cc.traj.t)
        if not (math.isfinite(row[C_EP]) and math.isfinite(f) and math.isfinite(att.tau[0])
                and math.isfinite(att.tau[1]) and math.isfinite(att.tau[2])):
            status = DIVERGED
            k += 1
            break
        if dg.ref.loc == 8:
            in8 += 1
        if (not cc.traj.transit_only and in8 > hold_steps) or (
                cc.traj.transit_only and along >= transit_end_m):
            status = COMPLETED
            k += 1
            break
        # mass-change events (a bucket that dumps water, a parcel that is released)
        for e in range(n_ev):
            if not fired[e]:
                x = k * dt_s if ev_kind[e] == EV_TIME else along
                if x >= ev_value[e]:
                    fired[e] = True
                    ev_step[e] = k
                    m_l = max(m_l + ev_delta[e], 1e-9)
        s = rk4_step(s, f, att.tau, m_l, dt_s, pc)
        k += 1
    return k, status
