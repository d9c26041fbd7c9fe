"""The in-process simulator's plants as interchangeable parts of its one loop (``kernel.fly``).

A part is its constants (``PaperPlant``: the paper's rigid cable, exact sensing, ``sitl_plant.dynamics``;
``RealPlant``: slack cable, ground, rotors, wind and the sensor model with its latency,
``sitl_plant.realistic``) and the functions below, each taking the part first:

=====================================  ==========================================================
``sensors_init(plant, s, m_l)``        the part's sensor state (``aux``) at the start
``sensors_step(plant, aux, s, m_l, k,  after physics step ``k`` > 0 (the realistic part's
m_hat)``                               noise, bias and delay line of readings; ``m_hat``: the
                                       companion's load-mass estimate, for its cable EKF)
``companion_view(plant, aux, s, k)``    the companion's ``Measurement`` at step ``k``
``attitude_view(plant, aux, s)``        ``(quat, w_q)`` the autopilot's attitude loop senses
``motor_gate(plant, loc, f, tau)``      ``(f, tau)`` applied (realistic: motors cut in OFF, 14)
``log_state(plant, row, ...)``          the log row (``longline.records.row.fill_row`` + extras)
``plant_step(plant, s, f, tau, m_l, dt)`` one physics step
``end_location(plant, cc)``             the location whose hold ends a full mission
=====================================  ==========================================================

In compiled code the implementation is picked by the part's type when the loop is compiled
(a numba ``overload``): the fused loop has no branch and no call through a pointer, so one
loop flies both plants as fast as a loop written for each. Interpreted
(``NUMBA_DISABLE_JIT=1``) the same functions pick by ``isinstance``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba.extending import overload

from companion import cable_estimator as ce
from companion.cable_estimator import EstConst
from companion.controller import NO_ACCEL, Measurement
from companion.estimator_params import CableEstimatorParams, est_const
from longline.base import vec as v
from longline.base.jit import JIT_ENABLED, njit
from longline.base.rng import rng_init
from longline.records.columns import C_FRZ, C_LG, C_QG, C_ROT, C_TAUT, C_WIND
from longline.records.row import fill_row, put
from sitl_plant.dynamics import quad_position, quad_velocity, rk4_step, tension
from sitl_plant.params import PlantConst, RealConst, SensorConst
from sitl_plant.realistic import SensorReading, measurement_of, real_reading, real_step, sense, wind_at

LOC_HOLD_END, LOC_OFF = 8, 14  # automaton locations that end a mission (companion.automaton)
NREAD = 23  # floats in a packed SensorReading


class PaperPlant(NamedTuple):
    """The paper's plant (Section 2): state ``sitl_plant.dynamics.PlantState``, exact sensing."""

    pc: PlantConst


class LoadObsConst(NamedTuple):
    """Degraded load observations (``plant.sensors.load_rate_hz``; docs/sim.md): the load's noisy
    reading is sampled every ``n_fix`` physics steps, arrives ``n_fix_lat`` steps later and goes
    into the companion's cable-state EKF (``companion.cable_estimator``, IMU form) with its own
    stamp; the EKF is predicted at each control tick with the (late) quad reading and its output
    is the companion's measurement, as in the companion process (``companion.node.measure``).
    The tension is the one of the latest fix (held). ``n_fix = 0``: off (the load's state in
    every report, as before)."""

    n_fix: int
    n_fix_lat: int
    ratio: int  # physics steps per control tick
    dt_s: float
    has_vel: bool
    ec: EstConst


#: degraded load observations off (the constants of the EKF are then unused)
def load_obs_off(ratio: int = 1, dt_s: float = 1e-3) -> LoadObsConst:
    return LoadObsConst(0, 0, int(ratio), float(dt_s), True,
                        est_const(CableEstimatorParams(), 1.0, 1.0, 9.81, 250.0))


class RealPlant(NamedTuple):
    """The realistic plant: state ``sitl_plant.realistic.RealState``; the companion sees the
    noisy readings ``n_lat`` physics steps late, the attitude loop those of the instant; with
    ``lo.n_fix > 0`` the companion's load state comes from the EKF on degraded fixes."""

    rc: RealConst
    sc: SensorConst
    sensor_seed: int
    n_lat: int
    lo: LoadObsConst


def _part_function(paper_impl, real_impl, name: str):
    """``name(plant, *args)``: ``paper_impl`` for a ``PaperPlant``, ``real_impl`` for a ``RealPlant``."""
    def generic(plant, *args):
        return (real_impl if isinstance(plant, RealPlant) else paper_impl)(plant, *args)

    generic.__name__ = generic.__qualname__ = name
    if JIT_ENABLED:
        @overload(generic, jit_options={"cache": True})
        def _choose(plant, *args):
            impl = real_impl if getattr(plant, "instance_class", None) is RealPlant else paper_impl

            def run(plant, *args):
                return impl(plant, *args)
            return run
    return generic


# --------------------------------------------------------------------------- the paper's plant

@njit
def measure(s, pc):
    """The in-process sensor: exact state (the paper's plant has no sensor model)."""
    return Measurement(s.p_l, s.v_l, s.q, s.w_c, s.quat, quad_position(s, pc), quad_velocity(s, pc),
                       math.nan, NO_ACCEL)  # no tension sensor on the paper plant


@njit
def _paper_sensors_init(plant, s, m_l):
    return 0


@njit
def _paper_sensors_step(plant, aux, s, m_l, k, m_hat):
    return aux


@njit
def _paper_companion_view(plant, aux, s, k):
    return measure(s, plant.pc)


@njit
def _paper_attitude_view(plant, aux, s):
    return s.quat, s.w_q


@njit
def _paper_motor_gate(plant, loc, f, tau):
    return f, tau


@njit
def _paper_log_state(plant, row, t_s, dg, sp, aux, s, r_d, e_r, f, tau, m_l):
    pc = plant.pc
    fill_row(row, t_s, dg, sp, s.p_l, s.v_l, quad_position(s, pc), quad_velocity(s, pc), s.q, s.quat, s.w_q,
             v.quat_to_mat(s.quat), r_d, e_r, tau, f, m_l, tension(s, f, m_l, pc))
    for i in range(4):
        row[C_ROT + i] = math.nan
    row[C_TAUT] = 1.0
    row[C_LG] = 0.0
    row[C_QG] = 0.0
    put(row, C_WIND, (0.0, 0.0, 0.0))
    row[C_FRZ] = 1.0 if dg.frozen else 0.0


@njit
def _paper_step(plant, s, f, tau, m_l, dt_s):
    return rk4_step(s, f, tau, m_l, dt_s, plant.pc)


@njit
def _paper_end_location(plant, cc):
    return LOC_HOLD_END


# --------------------------------------------------------------------------- the realistic plant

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
    return Measurement(p_l, v_l, q, w_c, quat, rd.p_q, rd.v_q, rd.tension_n, NO_ACCEL)


@njit
def _late_reading(plant, delay, k):
    n_lat = plant.n_lat
    return _unpack(delay, (k - n_lat) % (n_lat + 1)) if k >= n_lat else _unpack(delay, 0)


@njit
def _fix_slots(lo):
    return lo.n_fix_lat // max(lo.n_fix, 1) + 2


@njit
def _record_fix(fixes, k, n_fix, rd):
    """Step ``k``'s load fix into its ring slot: ``[k, p_l (3), v_l (3)]`` (the tension is not a
    fix's: the companion reads it with the quad's state)."""
    b = fixes[(k // n_fix) % fixes.shape[0]]
    b[0] = k
    b[1], b[2], b[3] = rd.p_l
    b[4], b[5], b[6] = rd.v_l


@njit
def _obs_step(plant, est, fixes, last_fix, rd, delay, k, m_hat):
    """Degraded load observations at step ``k``: record a fix (every ``n_fix`` steps, the
    reading of now), and at a control tick predict the EKF to the late quad reading's stamp, fuse
    the fixes that have arrived (each at its own stamp) and return the companion's measurement."""
    lo = plant.lo
    nb = fixes.shape[0]
    if k % lo.n_fix == 0:
        _record_fix(fixes, k, lo.n_fix, rd)
    old = _late_reading(plant, delay, k)
    t_q = max(k - plant.n_lat, 0) * lo.dt_s
    # m_hat: the companion's load-mass estimate (the EKF's drag acceleration, docs/estimator.md)
    est = ce.est_predict(est, t_q, ce.QuadInput(old.p_q, old.v_q, old.quat, 0.0, old.acc_b, m_hat), lo.ec)
    newest = last_fix
    for i in range(nb):  # the arrived fixes not yet fused, oldest first (at most a few)
        j = -1
        for r in range(nb):
            kk = int(fixes[r, 0])
            if kk > newest and kk + lo.n_fix_lat <= k and (j < 0 or kk < int(fixes[j, 0])):
                j = r
        if j < 0:
            break
        b = fixes[j]
        newest = int(b[0])
        est = ce.est_update_load_fix(est, newest * lo.dt_s, ce.LoadFix((b[1], b[2], b[3]), (b[4], b[5], b[6]),
                                                                       lo.has_vel), lo.ec)
    out = ce.est_output(est, t_q, lo.ec)
    # the tension is the hook's load cell, read with the quad's state (its rate and latency), not
    # with the fixes: a fix's tension is 50-150 ms old beside the filter's acceleration of now
    meas = Measurement(out.p_l, out.v_l, out.q, out.w_c, old.quat, old.p_q, old.v_q, old.tension_n, out.a_l)
    return est, newest, meas


@njit
def _real_sensors_init(plant, s, m_l):
    """``(rng, delay line, reading of now, exact reading of now, EKF state, fix buffer, last fix
    fused, companion measurement)``; the line starts full of the first reading."""
    rng = rng_init(plant.sensor_seed)
    delay = np.empty((plant.n_lat + 1, NREAD))
    exact = real_reading(s, m_l, plant.rc)
    rng, rd = sense(rng, exact, plant.sc)
    for i in range(plant.n_lat + 1):
        _pack(delay, i, rd)
    lo = plant.lo
    meas = _companion_view(rd)
    fixes = np.full((_fix_slots(lo), 7), -1.0)
    fixes[:, 0] = -(10**9)
    est = ce.est_init(lo.ec, 0.0, ce.QuadInput(rd.p_q, rd.v_q, rd.quat, 0.0, rd.acc_b, math.nan), meas.q, meas.w_c)
    last_fix = -1
    if lo.n_fix > 0:
        # the first fix: at once (the start's geometry, the cable slack on the ground)
        _record_fix(fixes, 0, lo.n_fix, rd)
        est = ce.est_update_load_fix(est, 0.0, ce.LoadFix(rd.p_l, rd.v_l, lo.has_vel), lo.ec)
        last_fix = 0
        out = ce.est_output(est, 0.0, lo.ec)
        meas = Measurement(out.p_l, out.v_l, out.q, out.w_c, rd.quat, rd.p_q, rd.v_q, rd.tension_n, out.a_l)
    return rng, delay, rd, exact, est, fixes, last_fix, meas


@njit
def _real_sensors_step(plant, aux, s, m_l, k, m_hat):
    rng, delay, _rd, _exact, est, fixes, last_fix, meas = aux
    exact = real_reading(s, m_l, plant.rc)
    rng, rd = sense(rng, exact, plant.sc)
    _pack(delay, k % (plant.n_lat + 1), rd)
    if plant.lo.n_fix > 0 and (k % plant.lo.n_fix == 0 or k % plant.lo.ratio == 0):
        if k % plant.lo.ratio == 0:
            est, last_fix, meas = _obs_step(plant, est, fixes, last_fix, rd, delay, k, m_hat)
        else:  # only record the fix
            _record_fix(fixes, k, plant.lo.n_fix, rd)
    return rng, delay, rd, exact, est, fixes, last_fix, meas


@njit
def _real_companion_view(plant, aux, s, k):
    if plant.lo.n_fix > 0:
        return aux[7]
    return _companion_view(_late_reading(plant, aux[1], k))


@njit
def _real_attitude_view(plant, aux, s):
    rd = aux[2]
    return rd.quat, rd.w_q


@njit
def _real_motor_gate(plant, loc, f, tau):
    if loc == LOC_OFF:
        return 0.0, (0.0, 0.0, 0.0)
    return f, tau


@njit
def _real_log_state(plant, row, t_s, dg, sp, aux, s, r_d, e_r, f, tau, m_l):
    exact = aux[3]
    fill_row(row, t_s, dg, sp, s.p_l, s.v_l, s.p_q, s.v_q, measurement_of(exact)[2], s.quat, s.w_q,
             v.quat_to_mat(s.quat), r_d, e_r, tau, f, m_l, exact.tension_n)
    put(row, C_ROT, s.rotors)
    row[C_TAUT] = s.taut
    row[C_LG] = s.load_on_ground
    row[C_QG] = s.quad_on_ground
    put(row, C_WIND, wind_at(s, plant.rc))
    row[C_FRZ] = 1.0 if dg.frozen else 0.0


@njit
def _real_step(plant, s, f, tau, m_l, dt_s):
    return real_step(s, f, tau, m_l, dt_s, plant.rc)


@njit
def _real_end_location(plant, cc):
    """A mission with ground operations ends disarmed on the ground (OFF), one without in 8."""
    return LOC_OFF if cc.ground.enabled else LOC_HOLD_END


sensors_init = _part_function(_paper_sensors_init, _real_sensors_init, "sensors_init")
sensors_step = _part_function(_paper_sensors_step, _real_sensors_step, "sensors_step")
companion_view = _part_function(_paper_companion_view, _real_companion_view, "companion_view")
attitude_view = _part_function(_paper_attitude_view, _real_attitude_view, "attitude_view")
motor_gate = _part_function(_paper_motor_gate, _real_motor_gate, "motor_gate")
log_state = _part_function(_paper_log_state, _real_log_state, "log_state")
plant_step = _part_function(_paper_step, _real_step, "plant_step")
end_location = _part_function(_paper_end_location, _real_end_location, "end_location")

Plant = Any  # PaperPlant | RealPlant
