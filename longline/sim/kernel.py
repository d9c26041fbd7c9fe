"""The in-process simulator's one fused loop: plant + autopilot offboard tick + companion.

``fly`` runs a whole mission in one compiled function, in the style of RotorPy's ``simulate()``:
the plant is an interchangeable part (``longline.sim.plants``: ``PaperPlant`` — the paper's
model — or ``RealPlant`` — the realistic one with its sensor model), the autopilot's inner
loop is ``sitl_plant.offboard.offboard_tick``, the companion ``companion.controller``, mass events
``sitl_plant.payload.apply_mass_change``; nothing is re-implemented here. The loop ends by named
checks and returns an exit status: ``DIVERGED`` (a non-finite error, thrust or moment),
``COMPLETED`` (a full mission ``hold_steps`` after reaching the part's end location, a
transit-only one ``transit_end_m`` along the track) or ``TIMEOUT`` (``n_max`` steps flown).

Timing mirrors the SITL stack: physics and the inner attitude loop at the physics rate, the
companion at its own rate (an integer divisor), the setpoint held between companion ticks. Time
is an integer count of physics steps (``t_us = k * dt_us``). Every physics step writes one row of
``log`` (columns ``longline.records.columns.COLUMNS``, written by the part's ``log_state``) with
the state at ``t_k`` and the inputs applied over ``[t_k, t_k+1)``.
"""

from __future__ import annotations

import math

import numpy as np

from companion.controller import Setpoint, companion_init, companion_step
from longline.base import vec as v
from longline.base.filters import deriv3_init
from longline.base.jit import njit
# the log's columns and the end codes (re-exported as kernel.C_* etc. for older callers; new code
# imports longline.records.columns)
from longline.records.columns import (C_AREF, C_ATT, C_ATTD, C_EP, C_ER, C_F, C_FRZ, C_LG, C_LOC,  # noqa: F401
                                      C_MH, C_MT, C_PL, C_PQ, C_PSIQ, C_PSIR, C_Q, C_QD, C_QG, C_REF,
                                      C_ROT, C_T, C_TAU, C_TAUT, C_TEN, C_VL, C_VQ, C_VREF, C_W, C_WD,
                                      C_WIND, COLUMNS, COMPLETED, DIVERGED, NCOL, STATUS_NAMES, TIMEOUT)
from longline.sim.plants import (NREAD, PaperPlant, RealPlant, attitude_view, companion_view,  # noqa: F401
                                 end_location, load_obs_off, log_state, measure, motor_gate, plant_step,
                                 sensors_init, sensors_step)
from sitl_plant.offboard import offboard_tick
from sitl_plant.payload import apply_mass_change

# event trigger kinds (EV_WAYPOINT: a route's release, value = the leg the automaton starts after
# the waypoint's hold; mission.schema.Mission.route_releases)
EV_TIME, EV_LOAD_ALONG, EV_WAYPOINT = 0, 1, 2

RUNNING = -1  # no end check fired: fly on
NO_LINK = np.empty(0, dtype=np.int64)  # sp_due of a perfect setpoint link


@njit
def fly(plant, s0, m_l0, m_hat0, ac, cc, dt_s, ratio, n_max, hold_steps, transit_end_m,
        ev_kind, ev_value, ev_delta, ev_step, log, sp_due):
    """Fly one mission on ``plant`` from state ``s0``; returns ``(n_rows, status)``.

    ``m_l0``: true load mass, ``m_hat0``: the companion's initial estimate; ``ac``, ``cc``: the
    autopilot's and the companion's constants; ``ratio``: physics steps per companion step;
    ``ev_*``: mass events (``ev_step`` receives the step after which each applied);
    ``sp_due``: the setpoint link (``plant.link``, drawn from ``longline.sim.faultmodel``): the
    physics step at which the setpoint of control tick ``i`` reaches the autopilot, -1 if lost;
    empty: every setpoint at once (the autopilot holds the newest delivered one)."""
    s = s0
    m_l = m_l0
    dt_c = dt_s * ratio
    aux = sensors_init(plant, s, m_l)
    meas = companion_view(plant, aux, s, 0)
    cst = companion_init(meas, m_hat0, cc)
    cst, sp, dg = companion_step(cst, meas, dt_c, cc)  # setpoint for the first period
    rate_ff = deriv3_init(sp.w_qd)
    link = len(sp_due) > 0
    sent = np.empty((len(sp_due) if link else 1, 8))  # setpoints sent, per control tick
    _store_sp(sent, 0, sp)
    n_sent, n_dlv = 1, 0  # ticks sent, ticks delivered (or lost)
    ap = sp  # the setpoint the autopilot holds
    fired = np.zeros(len(ev_kind), dtype=np.bool_)
    end_loc = end_location(plant, cc)
    n_end = 0
    status = TIMEOUT
    k = 0
    while k < n_max:
        if k > 0:
            aux = sensors_step(plant, aux, s, m_l, k, cst.m_hat)
        if k > 0 and k % ratio == 0:
            cst, sp, dg = companion_step(cst, companion_view(plant, aux, s, k), dt_c, cc)
            if link and n_sent < len(sp_due):
                _store_sp(sent, n_sent, sp)
                n_sent += 1
        if link:  # the newest setpoint delivered by now (lost ones skipped)
            while n_dlv < n_sent and sp_due[n_dlv] <= k:
                if sp_due[n_dlv] >= 0:
                    ap = _load_sp(sent, n_dlv)
                n_dlv += 1
        else:
            ap = sp
        # the autopilot's offboard tick (eqs 30-33) at the physics rate, on the held setpoint
        quat, w_q = attitude_view(plant, aux, s)
        r_d = v.quat_to_mat(ap.quat_d)
        rate_ff, att, f = offboard_tick(rate_ff, v.quat_to_mat(quat), w_q, r_d, ap.w_qd, ap.thrust_n, dt_s, ac)
        f, tau = motor_gate(plant, dg.ref.loc, f, att.tau)
        row = log[k]
        log_state(plant, row, k * dt_s, dg, ap, aux, s, r_d, att.e_r, f, tau, m_l)
        along = v.dot(v.sub(s.p_l, cc.traj.start), cc.traj.t)
        if dg.ref.loc == end_loc:
            n_end += 1
        status = _end_status(row, f, tau, n_end, hold_steps, cc.traj.transit_only, along, transit_end_m)
        if status != RUNNING:
            k += 1
            break
        m_l = _fire_events(fired, ev_kind, ev_value, ev_delta, ev_step, k, k * dt_s, along, cst.auto.leg, m_l)
        s = plant_step(plant, s, f, tau, m_l, dt_s)
        k += 1
    if status == RUNNING:
        status = TIMEOUT
    return k, status


@njit
def _store_sp(buf, i, sp):
    b = buf[i]
    b[0], b[1], b[2], b[3] = sp.quat_d
    b[4], b[5], b[6] = sp.w_qd
    b[7] = sp.thrust_n


@njit
def _load_sp(buf, i):
    b = buf[i]
    return Setpoint((b[0], b[1], b[2], b[3]), (b[4], b[5], b[6]), b[7])


# --------------------------------------------------------------------------- named end checks

@njit
def diverged(row, f, tau):
    """A non-finite load position error, thrust or moment."""
    return not (math.isfinite(row[C_EP]) and math.isfinite(f) and math.isfinite(tau[0])
                and math.isfinite(tau[1]) and math.isfinite(tau[2]))


@njit
def completed(n_end, hold_steps, transit_only, along_m, transit_end_m):
    """A full mission ``hold_steps`` after reaching its end location; a transit-only one at
    ``transit_end_m`` along the track."""
    if transit_only:
        return along_m >= transit_end_m
    return n_end > hold_steps


@njit
def _end_status(row, f, tau, n_end, hold_steps, transit_only, along_m, transit_end_m):
    """The exit status after logging a step: ``DIVERGED``, ``COMPLETED`` or ``RUNNING``."""
    if diverged(row, f, tau):
        return DIVERGED
    if completed(n_end, hold_steps, transit_only, along_m, transit_end_m):
        return COMPLETED
    return RUNNING


@njit
def _fire_events(fired, ev_kind, ev_value, ev_delta, ev_step, k, t_s, along, leg, m_l):
    """Mass-change events (a bucket that dumps water, a parcel that is released): new m_l."""
    for e in range(len(ev_kind)):
        if not fired[e]:
            x = t_s if ev_kind[e] == EV_TIME else (along if ev_kind[e] == EV_LOAD_ALONG else float(leg))
            if x >= ev_value[e]:
                fired[e] = True
                ev_step[e] = k
                m_l = apply_mass_change(m_l, ev_delta[e])
    return m_l


# --------------------------------------------------------------------------- the old entry points

def simulate(s0, m_l0, m_hat0, pc, ac, cc, dt_s, ratio, n_max, hold_steps, transit_end_m,
             ev_kind, ev_value, ev_delta, ev_step, log):
    """``fly`` on the paper's plant (``pc``: ``PlantConst``); returns ``(n_rows, status)``."""
    return fly(PaperPlant(pc), s0, m_l0, m_hat0, ac, cc, dt_s, ratio, n_max, hold_steps, transit_end_m,
               ev_kind, ev_value, ev_delta, ev_step, log, NO_LINK)


def simulate_real(s0, m_l0, m_hat0, rc, sc, sensor_seed, n_lat, ac, cc, dt_s, ratio, n_max, hold_steps,
                  transit_end_m, ev_kind, ev_value, ev_delta, ev_step, log, lo=None, sp_due=None):
    """``fly`` on the realistic plant (``sitl_plant.realistic``): the autopilot's attitude loop reads
    the noisy attitude and gyro of this instant, the companion the noisy readings ``n_lat``
    physics steps late; motors are cut in location 14 (OFF); a mission with ground operations
    ends after ``hold_steps`` in 14, one without after ``hold_steps`` in 8. ``lo``: degraded
    load observations (``plants.LoadObsConst``; None: off); ``sp_due``: the setpoint link (see
    ``fly``; None: none)."""
    lo = load_obs_off(ratio, dt_s) if lo is None else lo
    due = NO_LINK if sp_due is None else sp_due
    return fly(RealPlant(rc, sc, int(sensor_seed), int(n_lat), lo), s0, m_l0, m_hat0, ac, cc, dt_s, ratio, n_max,
               hold_steps, transit_end_m, ev_kind, ev_value, ev_delta, ev_step, log, due)
