"""One step of the companion's control law: automaton → load control → mass estimate →
attitude/thrust setpoint. Pure: state in, new state and setpoint out; time step injected.

The setpoint is what goes on the wire to an autopilot (SET_ATTITUDE_TARGET): desired attitude
quaternion (body → world, paper frames here; ``longline.base.frames`` converts at the wire), the
desired body rate of eq (29) and the thrust in newtons (normalised at the wire).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from companion import automaton as am
from companion import ground_ops as go
from companion.automaton import AutomatonState, Reference, TrajConst
from companion.blend import BlendState, blend_init, blend_step
from companion.ground_ops import GroundConst, GroundState
from companion.load_control import (LoadConst, control_force, desired_cable, desired_mu, mass_rate, mass_update,
                                    with_quad_mass)
from companion.robust_control import (RobustConst, RobustState, cable_ff_tau, clamp_dt, dob_step, integral_step,
                                      light_load, light_offset_step, limit_mu, quad_force_ff, quad_mass_step,
                                      quad_dob_step, release_step, robust_init, scheduled_gains, tension_mass_rate,
                                      vertical_body_force)
from companion.setpoint import desired_rotation, thrust
from longline.base import vec as v
from longline.base.filters import (Deriv3, RotRate, deriv3_init, deriv3_step, lowpass_alpha, rotrate_init,
                                   rotrate_step)
from longline.base.jit import njit
from longline.base.vec import Quat, Vec3


class CompanionConst(NamedTuple):
    traj: TrajConst
    load: LoadConst
    accel_tau_s: float
    cable_ff_tau_s: float
    attitude_ff_tau_s: float
    ground: GroundConst  # locations 9-14 (ground.enabled; traj.extended has the same value)
    blend_on: bool
    blend_omega_rad_s: float
    blend_max_jerk_m_s3: float
    blend_start_speed_error_m_s: float  # the lift-off's blend starts at the load's velocity within this of the reference's
    thrust_max_n: float  # inf: unlimited
    accel_from_reference: bool  # a of eqs (17), (26) from the reference instead of measured
    robust: RobustConst  # robust.on: the `robust` controller (docs/robust-control.md), else the paper's


#: ``Measurement.a_l`` of a direct load measurement: no model acceleration, the law differentiates v_l
NO_ACCEL: Vec3 = (math.nan, math.nan, math.nan)


class Measurement(NamedTuple):
    """What the companion knows of the vehicle and the load (world z up, SI)."""

    p_l: Vec3
    v_l: Vec3
    q: Vec3  # unit cable direction load -> quad
    w_c: Vec3  # cable angular velocity, normal to q
    quat: Quat  # vehicle attitude body -> world
    p_q: Vec3  # quad position (taut cable: p_l + l q)
    v_q: Vec3  # quad velocity
    tension_n: float = math.nan  # measured cable tension [N]; NaN: not measured (the default
    # is for Python callers only: numba-compiled code must give every field)
    a_l: Vec3 = (math.nan, math.nan, math.nan)  # load acceleration from a state estimator's model
    # (eq 11, ``companion.cable_estimator``); NaN: measured directly, the law differentiates v_l


class CompanionState(NamedTuple):
    auto: AutomatonState
    m_hat: float  # load-mass estimate [kg]
    accel: Deriv3  # filtered d(v_l)/dt
    qd: Deriv3  # filtered dq_d/dt
    wcd: Deriv3  # filtered d(omega_cd)/dt
    rd: RotRate  # filtered omega_qd
    gnd: GroundState  # quad-referenced locations 9-14
    blend: BlendState  # blended load reference
    t_loc: float  # time in the current location [s]
    rb: RobustState  # the robust controller's state (unused by the paper's law)


class Setpoint(NamedTuple):
    quat_d: Quat  # desired attitude, body -> world
    w_qd: Vec3  # desired body rate [rad/s], eq (29)
    thrust_n: float  # eq (32)


class Diagnostics(NamedTuple):
    ref: Reference
    q_d: Vec3
    u: Vec3
    e_p: Vec3
    e_v: Vec3
    m_hat: float  # estimate used in this step
    frozen: bool  # the mass estimate did not integrate in this step (rule: companion_step)


@njit
def _along_track(p, tc):
    d = v.sub(p, tc.start)
    return v.dot(d, tc.t), d[2]


@njit
def _law(meas, ref, m_hat, cc):
    """Errors, eq (35) and eq (21) for the load reference ``ref``."""
    e_p = v.sub(meas.p_l, ref.p)
    e_v = v.sub(meas.v_l, ref.v)
    mu_d = desired_mu(e_p, e_v, ref.a, m_hat, cc.load)
    q_d = desired_cable(mu_d, meas.q)
    return e_p, e_v, mu_d, q_d


@njit
def _ground_loc(loc):
    return loc == go.TU or loc == go.LT or loc == go.SL or loc == go.QL or loc == go.OFF


@njit
def companion_init(meas, m_hat0, cc):
    """State at t = 0: automaton in location 1 (9 with ground operations), filters primed."""
    zero = (0.0, 0.0, 0.0)
    if cc.ground.enabled:
        auto = AutomatonState(go.TU, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0.0)
        ref = Reference(meas.p_l, zero, zero, go.TU)
        q_d = meas.q
        quat_d = v.mat_to_quat(desired_rotation((0.0, 0.0, 1.0), cc.traj.t))
    else:
        auto = am.initial_state(cc.traj)
        ref = am.reference(auto, cc.traj)
        e_p, e_v, mu_d, q_d = _law(meas, ref, m_hat0, cc)
        g = (0.0, 0.0, cc.load.g)
        force = control_force(meas.q, meas.w_c, g, mu_d, q_d, zero, zero, cc.load)
        quat_d = v.mat_to_quat(desired_rotation(force.u, cc.traj.t))
    return CompanionState(auto, m_hat0, deriv3_init(meas.v_l), deriv3_init(q_d), deriv3_init(zero),
                          rotrate_init(quat_d), go.ground_init(meas.p_q, meas.p_l),
                          blend_init(ref.p, ref.v, ref.a), 0.0, robust_init(meas.v_l, meas.v_q, m_hat0, cc.load.m_q))


@njit
def _clip_thrust(f, cc):
    """Thrust clipped to ``[0, thrust_max]`` when a limit is set; -1/0/1: clipped low/not/high.

    Without a limit (the paper) the thrust passes unchanged, negative values included."""
    if cc.thrust_max_n == math.inf:
        return f, 0
    if f > cc.thrust_max_n:
        return cc.thrust_max_n, 1
    if f < 0.0:
        return 0.0, -1
    return f, 0


@njit
def _ground_step(st, meas, dt, cc, m_q):
    """Locations 9, 10, 12, 13, 14: the quad position loop of ``companion.ground_ops``; ``m_q``: the
    quad mass the lift-off takes out of the lifting force (the model's, or robust §5b's estimate)."""
    lc = cc.load
    zero = (0.0, 0.0, 0.0)
    gnd, loc, f_vec = go.ground_step(st.gnd, st.auto.loc, meas.p_l, meas.p_q, meas.v_q,
                                     cc.traj.start[2], cc.traj.t, lc.m_q, lc.l, lc.g,
                                     dt, cc.ground)
    m_hat = st.m_hat
    auto = AutomatonState(loc, st.auto.s, st.auto.ds, st.auto.dds, st.auto.h, st.auto.dh, st.auto.leg,
                          st.auto.t_w)
    blend = st.blend
    if loc == am.LO:  # lift-off: the paper's LO from the load's measured state, m̂ from the lifting force
        s_m, h_m = _along_track(meas.p_l, cc.traj)
        auto = AutomatonState(am.LO, s_m, 0.0, 0.0, h_m, cc.traj.climb_rate_m_s, st.auto.leg, 0.0)
        m_hat = min(max((f_vec[2] - m_q * lc.g) / lc.g, lc.m_min), lc.m_max)  # the rest is the load's
        r0 = am.reference(auto, cc.traj)
        # an estimator's velocity at the lift-off is not trusted further
        dv = v.clip_norm(v.sub(meas.v_l, r0.v), cc.blend_start_speed_error_m_s)
        blend = blend_init(r0.p, v.add(r0.v, dv), zero)
    if v.norm(f_vec) > 0.0:
        r_d = desired_rotation(f_vec, cc.traj.t)
    else:
        r_d = v.quat_to_mat(st.rd.quat_prev)
    quat_d = v.mat_to_quat(r_d)
    rd = rotrate_step(st.rd, quat_d, dt, cc.attitude_ff_tau_s)
    f, _ = _clip_thrust(thrust(f_vec, v.quat_to_mat(meas.quat)), cc)
    t_loc = st.t_loc + dt if loc == st.auto.loc else 0.0
    accel = deriv3_step(st.accel, meas.v_l, dt, cc.accel_tau_s)
    qd = deriv3_step(st.qd, meas.q, dt, cc.cable_ff_tau_s)
    wcd = deriv3_step(st.wcd, zero, dt, cc.cable_ff_tau_s)
    new = CompanionState(auto, m_hat, accel, qd, wcd, rd, gnd, blend, t_loc, st.rb)
    ref = Reference(meas.p_l, zero, zero, loc)
    return new, Setpoint(quat_d, rd.w, f), Diagnostics(ref, meas.q, f_vec, zero, zero, st.m_hat, True)


@njit
def _advance(st, meas, dt_auto, dt, s_m, h_m, cc):
    """The automaton advanced by ``dt_auto`` (the mission clock) at the measured path
    coordinates, the time in its location (``dt``), and the jump from 8 FA-HLZ to 12 SL (set-down)
    once the load has rested there ``settle_time_s``: ``(auto, t_loc, gnd)``. Both laws use it."""
    auto = am.step(st.auto, dt_auto, s_m, h_m, cc.traj)
    t_loc = st.t_loc + dt if auto.loc == st.auto.loc else 0.0
    gnd = st.gnd
    if (cc.ground.enabled and auto.loc == am.FA_HLZ and t_loc >= cc.ground.settle_time_s
            and h_m <= cc.traj.touchdown_height_m):
        auto = AutomatonState(go.SL, auto.s, 0.0, 0.0, auto.h, 0.0, auto.leg, 0.0)
        gnd = go.enter_setdown(st.gnd, meas.p_q, cc.ground)
        t_loc = 0.0
    return auto, t_loc, gnd


@njit
def companion_step(st, meas, dt, cc):
    """Advance the companion by ``dt`` [s] with a new measurement.

    Returns ``(new_state, setpoint, diagnostics)``.

    Mass-estimate rule (docs/control.md): eq (34) integrates only while the load law flies a
    free load on a taut cable. With ground operations on it is frozen in 9-14, while the load
    is within ``liftoff_detect`` of the ground and while the cable is slack. With a thrust limit
    it is also frozen when the thrust sent was clipped and eq (34) would push the estimate
    further into the saturation (conditional integration: anti-windup). The paper's
    configuration (no ground operations, no limit) integrates always, as the paper does.
    """
    if cc.robust.on:
        return robust_step(st, meas, dt, cc)
    if cc.ground.enabled and _ground_loc(st.auto.loc):
        return _ground_step(st, meas, dt, cc, cc.load.m_q)
    s_m, h_m = _along_track(meas.p_l, cc.traj)
    auto, t_loc, gnd = _advance(st, meas, dt, dt, s_m, h_m, cc)
    accel = deriv3_step(st.accel, meas.v_l, dt, cc.accel_tau_s)
    a = (accel.d[0], accel.d[1], accel.d[2] + cc.load.g)  # measured p̈_l + g e3
    blend = st.blend
    if cc.blend_on:  # the jerk from the errors at the step's start (both at t_k), held to t_k+1
        prev = am.reference(st.auto, cc.traj)
        blend = blend_step(st.blend, prev.p, prev.v, prev.a, dt, cc.blend_omega_rad_s, cc.blend_max_jerk_m_s3)
        ref = Reference(blend.p, blend.v, blend.a, auto.loc)
    else:
        ref = am.reference(auto, cc.traj)
    e_p, e_v, mu_d, q_d = _law(meas, ref, st.m_hat, cc)
    if cc.accel_from_reference:  # p̈_ld + g e3 in place of the measured acceleration
        a = (ref.a[0], ref.a[1], ref.a[2] + cc.load.g)
    qd = deriv3_step(st.qd, q_d, dt, cc.cable_ff_tau_s)
    w_cd = v.cross(q_d, qd.d)  # eq (22)
    wcd = deriv3_step(st.wcd, w_cd, dt, cc.cable_ff_tau_s)
    force = control_force(meas.q, meas.w_c, a, mu_d, q_d, w_cd, wcd.d, cc.load)
    r_d = desired_rotation(force.u, cc.traj.t)
    quat_d = v.mat_to_quat(r_d)
    rd = rotrate_step(st.rd, quat_d, dt, cc.attitude_ff_tau_s)  # eq (29)
    f, sat = _clip_thrust(thrust(force.u, v.quat_to_mat(meas.quat)), cc)
    rate = mass_rate(ref.a, e_p, e_v, cc.load)
    frozen = False
    if cc.ground.enabled:
        if (h_m <= cc.ground.liftoff_detect_m or not go.taut(meas.p_l, meas.p_q, cc.load.l, cc.ground)
                or _ground_loc(auto.loc)):
            frozen = True
    if (sat > 0 and rate > 0.0) or (sat < 0 and rate < 0.0):
        frozen = True
    m_new = st.m_hat if frozen else mass_update(st.m_hat, rate, dt, cc.load)
    new = CompanionState(auto, m_new, accel, qd, wcd, rd, gnd, blend, t_loc, st.rb)
    return new, Setpoint(quat_d, rd.w, f), Diagnostics(ref, q_d, force.u, e_p, e_v, st.m_hat, frozen)


# --------------------------------------------------------------------------------------------
# the `robust` controller (docs/robust-control.md): the paper's law + schedule, integral,
# limits, tension-based mass estimate, gap tolerance, full-release switch to a quad-only loop
# --------------------------------------------------------------------------------------------
@njit
def _virtual_load(meas, l):
    """After a full release the laws see a virtual load hanging ``l`` straight below the quad."""
    return Measurement((meas.p_q[0], meas.p_q[1], meas.p_q[2] - l), meas.v_q, (0.0, 0.0, 1.0),
                       (0.0, 0.0, 0.0), meas.quat, meas.p_q, meas.v_q, 0.0, NO_ACCEL)


@njit
def _quad_loop_start(meas, ref, gnd, i_acc, l):
    """The switch to the quad-only loop (a full release, docs §7; the light-load mode, §9): the
    quad's reference starts where the quad is, through offsets from the load reference + ``l`` e3
    that decay with ``switch_tau`` (no force step); the loop's integral starts at ``i_acc``.
    Returns ``(off_p, off_v, gnd)``."""
    off_p = v.sub(meas.p_q, (ref.p[0], ref.p[1], ref.p[2] + l))
    off_v = v.sub(meas.v_q, ref.v)
    return off_p, off_v, go.GroundState(gnd.p_ref, gnd.v_ref, gnd.goal, gnd.leg, gnd.f_ramp, gnd.calm_s, i_acc)


@njit
def _with_rb(st, rb):
    return CompanionState(st.auto, st.m_hat, st.accel, st.qd, st.wcd, st.rd, st.gnd, st.blend,
                          st.t_loc, rb)


@njit
def robust_step(st, meas, dt_in, cc):
    """``companion_step`` of the ``robust`` controller (same inputs, same outputs).

    ``dt_in`` is the real elapsed time since the previous step: the automaton advances by it
    (the mission clock is real time); integrators and filters step at most ``dt_max``; a period
    longer than ``dt_gap`` re-primes the derivative filters (no spike from a stale difference)
    and is counted in ``rb.n_gaps``. After a full release (docs §7), and in the light-load mode
    (§9), a quad-only position loop flies instead of the load law; both start through
    ``_quad_loop_start``.
    """
    rc, lc = cc.robust, cc.load
    rb = st.rb
    dt = clamp_dt(dt_in, rc)
    gap = dt_in > rc.dt_gap_s
    n_gaps = rb.n_gaps + (1 if gap else 0)
    if rb.released:
        meas = _virtual_load(meas, lc.l)
    acc_q = deriv3_step(rb.acc_q if not gap else deriv3_init(meas.v_q), meas.v_q, dt, rc.quad_accel_tau_s)
    if cc.ground.enabled and _ground_loc(st.auto.loc):
        if rb.released:  # set-down with no load: the quad lands where it is (straight down), not
            # ``setdown_offset`` behind a virtual load (ground_ops' goal is behind p_l)
            off = cc.ground.setdown_offset_m
            h = cc.traj.t
            meas = Measurement((meas.p_q[0] + off * h[0], meas.p_q[1] + off * h[1], meas.p_l[2]), meas.v_l,
                               meas.q, meas.w_c, meas.quat, meas.p_q, meas.v_q, meas.tension_n, meas.a_l)
        m_q_hat, d_q = rb.m_q_hat, rb.d_q
        if st.auto.loc == go.LT:  # hovering over the load on a taut cable: the quad's weight is seen
            m_q_hat = quad_mass_step(m_q_hat, rb.f_prev, meas.quat, meas.tension_n, meas.q, acc_q.d, dt,
                                     lc.m_q, lc.g, rc)
            if not gap:
                d_q = quad_dob_step(d_q, rb.f_prev, meas.quat, meas.tension_n, meas.q, acc_q.d, m_q_hat, dt,
                                    lc.g, rc)
        new, sp, dg = _ground_step(st, meas, dt, cc, m_q_hat)
        rb2 = RobustState(rb.i_f, rb.d_hat, deriv3_init(meas.v_l), rb.m_peak, 0.0, rb.released, rb.t_rel + dt,
                          rb.off_p, rb.off_v, n_gaps, rb.n_limited, m_q_hat, acc_q, sp.thrust_n, rb.light, rb.i_l,
                          d_q)
        return _with_rb(new, rb2), sp, dg
    m_q_hat = quad_mass_step(rb.m_q_hat, rb.f_prev, meas.quat, meas.tension_n, meas.q, acc_q.d, dt, lc.m_q,
                             lc.g, rc)
    d_q = rb.d_q
    if not gap:  # the quad's drag (§10)
        d_q = quad_dob_step(d_q, rb.f_prev, meas.quat, meas.tension_n, meas.q, acc_q.d, m_q_hat, dt, lc.g, rc)
    lq = with_quad_mass(lc, m_q_hat)  # the law's m_q (eqs 17, 26, 32): the estimate (§5b)
    s_m, h_m = _along_track(meas.p_l, cc.traj)
    dt_auto = min(dt_in, 1.0) if dt_in > 1e-6 else 1e-6  # the mission clock (NaN: a tick)
    auto, t_loc, gnd = _advance(st, meas, dt_auto, dt, s_m, h_m, cc)
    acc_f = rb.acc if not gap else deriv3_init(meas.v_l)
    if math.isfinite(meas.a_l[0]):  # an estimator's model acceleration: its v_l jumps at each fix,
        # a difference of it would feed the tension mass and the DOB spikes (docs/estimator.md)
        acc_f = Deriv3(meas.v_l, v.axpy(lowpass_alpha(dt, rc.accel_tau_s), v.sub(meas.a_l, acc_f.d), acc_f.d))
    else:
        acc_f = deriv3_step(acc_f, meas.v_l, dt, rc.accel_tau_s)
    a_l_g = (acc_f.d[0], acc_f.d[1], acc_f.d[2] + lc.g)
    accel = deriv3_step(st.accel if not gap else deriv3_init(meas.v_l), meas.v_l, dt, cc.accel_tau_s)
    a = (accel.d[0], accel.d[1], accel.d[2] + lc.g)
    blend = st.blend
    if cc.blend_on:
        prev = am.reference(st.auto, cc.traj)
        blend = blend_step(st.blend, prev.p, prev.v, prev.a, dt, cc.blend_omega_rad_s, cc.blend_max_jerk_m_s3)
        ref = Reference(blend.p, blend.v, blend.a, auto.loc)
    else:
        ref = am.reference(auto, cc.traj)
    a_g = (ref.a[0], ref.a[1], ref.a[2] + lc.g)
    # eq (35) with scheduled gains and the integral, then the limits (docs §2-§4)
    e_p = v.sub(meas.p_l, ref.p)
    e_v = v.sub(meas.v_l, ref.v)
    k1, k2, ki = scheduled_gains(st.m_hat, rc)
    mu_d = v.add(v.add(v.scale(-k1, e_p), v.scale(-k2, e_v)), v.axpy(st.m_hat, a_g, v.sub(rb.i_f, rb.d_hat)))
    mu_d, limited = limit_mu(mu_d, st.m_hat, a_g, m_q_hat, cc.thrust_max_n, lc.g, rc)
    q_d = desired_cable(mu_d, meas.q)  # eq (21)
    if cc.accel_from_reference:
        a = a_g
    tau_ff = cable_ff_tau(st.m_hat, rc.m_floor_kg, rc.zeta, rc.cable_ff_tau_s, rc.cable_ff_tau_min_s)  # §2
    qd0 = st.qd if not gap else deriv3_init(q_d)
    qd = deriv3_step(qd0, q_d, dt, tau_ff)
    w_cd = v.cross(q_d, qd.d)  # eq (22)
    wcd = deriv3_step(st.wcd if not gap else deriv3_init(w_cd), w_cd, dt, tau_ff)
    released, t_rel, off_p, off_v = rb.released, rb.t_rel, rb.off_p, rb.off_v
    light, i_l = rb.light, rb.i_l
    near_ground = auto.loc >= am.L_R0F and h_m <= rc.landing_freeze_m  # landing: the load at the ground
    if (not released and not light and auto.loc <= am.FA_HLZ
            and light_load(st.m_hat, meas.tension_n, meas.q, auto.loc == am.LO, lc.g, rc)):
        light = True  # the light-load mode (docs §9)
        t_rel = 0.0
        off_p, off_v, gnd = _quad_loop_start(meas, ref, gnd, v.scale(1.0 / m_q_hat, rb.i_f), lc.l)
        i_l = (0.0, 0.0, 0.0)
    if released or light:  # quad-only loop towards the (virtual) load's reference + l e3 (docs §6, §9)
        t_rel = t_rel + dt
        decay = math.exp(-t_rel / rc.switch_tau_s)
        if light:  # the load's horizontal error moves the quad's reference: a slow outer loop
            i_l = light_offset_step(i_l, e_p, dt, lc.l, rc)
        p_r = v.add(v.add((ref.p[0], ref.p[1], ref.p[2] + lc.l), v.scale(decay, off_p)), i_l)
        v_r = v.add(ref.v, v.scale(decay, v.axpy(-1.0 / rc.switch_tau_s, off_p, off_v)))
        i_acc = go._integrate(gnd.i_acc, v.sub(meas.p_q, p_r), dt, cc.ground)
        gnd = go.GroundState(gnd.p_ref, gnd.v_ref, gnd.goal, gnd.leg, gnd.f_ramp, gnd.calm_s, i_acc)
        u = quad_force_ff(meas.p_q, meas.v_q, p_r, v_r, ref.a, i_acc, m_q_hat, lc.g, cc.ground.kp,
                          cc.ground.kd, cc.ground.max_tilt_rad)
        if light:  # the load's weight (and vertical inertia) fed forward: the cable carries it
            u = (u[0], u[1], u[2] + st.m_hat * a_g[2])
        q_d = (0.0, 0.0, 1.0)
    else:
        u = control_force(meas.q, meas.w_c, a, mu_d, q_d, w_cd, wcd.d, lq).u
        if not near_ground:  # not on a load touching down (its height error would pull the cable)
            u = (u[0], u[1], u[2] + vertical_body_force(e_p[2], e_v[2], m_q_hat, lc.g, rc))
    u = (u[0] - d_q[0], u[1] - d_q[1], u[2])  # the quad's own drag cancelled (§10)
    r_d = desired_rotation(u, cc.traj.t)
    quat_d = v.mat_to_quat(r_d)
    rd = rotrate_step(st.rd, quat_d, dt, cc.attitude_ff_tau_s)  # eq (29)
    f, sat = _clip_thrust(thrust(u, v.quat_to_mat(meas.quat)), cc)
    # mass estimate: eq (34) + the tension term, conditional integration (anti-windup)
    rate = mass_rate(ref.a, e_p, e_v, lc)
    pending = math.isfinite(meas.tension_n) and meas.tension_n < rc.release_tension_n
    if not released:
        rate += tension_mass_rate(meas.tension_n, meas.q, a_l_g, st.m_hat, lc.g, rc)
    frozen = released
    d_hat = rb.d_hat
    airborne = True
    if cc.ground.enabled:
        airborne = h_m > cc.ground.liftoff_detect_m
        if not airborne or not go.taut(meas.p_l, meas.p_q, lc.l, cc.ground) or _ground_loc(auto.loc):
            frozen = True
    touching = near_ground and auto.loc <= am.FA_HLZ
    if touching:
        frozen = True  # touching down: the cable unloads, the estimate says nothing (docs §5)
    if (sat > 0 and rate > 0.0) or (sat < 0 and rate < 0.0):
        frozen = True
    m_new = st.m_hat if frozen else mass_update(st.m_hat, rate, dt, lc)
    if not (frozen or released or pending):
        d_hat = dob_step(d_hat, meas.tension_n, meas.q, a_l_g, st.m_hat, dt, lc.g, rc)
    i_f = rb.i_f
    if not (frozen or limited or sat != 0 or released or pending or light):
        i_f = integral_step(i_f, e_p, ki, dt, st.m_hat, lc.g, rc)
    m_peak = max(rb.m_peak, m_new) if airborne else rb.m_peak
    low_s = rb.low_s
    if not released:
        tmp = RobustState(i_f, d_hat, acc_f, m_peak, low_s, False, 0.0, off_p, off_v, n_gaps, 0, m_q_hat, acc_q, f,
                          light, i_l, d_q)
        # not in lift-off (a slow source's tension is still the ground's) nor touching down
        flying = airborne and not _ground_loc(auto.loc) and auto.loc != am.LO and not touching
        low_s, now = release_step(tmp, m_new, meas.tension_n, flying, dt, rc)
        if now:
            released = True
            t_rel = 0.0
            # (in the light-load mode the quad loop already runs: its integral is kept)
            off_p, off_v, gnd = _quad_loop_start(meas, ref, gnd, gnd.i_acc if light else v.scale(1.0 / m_q_hat, i_f),
                                                 lc.l)
            light = False
            i_l = (0.0, 0.0, 0.0)
            m_new = 0.0
            d_hat = (0.0, 0.0, 0.0)
    rb2 = RobustState(i_f, d_hat, acc_f, m_peak, low_s, released, t_rel, off_p, off_v, n_gaps,
                      rb.n_limited + (1 if limited else 0), m_q_hat, acc_q, f, light, i_l, d_q)
    new = CompanionState(auto, m_new, accel, qd, wcd, rd, gnd, blend, t_loc, rb2)
    return new, Setpoint(quat_d, rd.w, f), Diagnostics(ref, q_d, u, e_p, e_v, st.m_hat, frozen)
