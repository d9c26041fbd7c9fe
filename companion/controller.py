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
from companion.load_control import LoadConst, control_force, desired_cable, desired_mu, mass_rate, mass_update
from companion.setpoint import desired_rotation, thrust
from longline.base import vec as v
from longline.base.filters import Deriv3, RotRate, deriv3_init, deriv3_step, rotrate_init, rotrate_step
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
    thrust_max_n: float  # inf: unlimited
    accel_from_reference: bool  # a of eqs (17), (26) from the reference instead of measured


class Measurement(NamedTuple):
    """What the companion knows of the vehicle and the load (world z up, SI)."""

    p_l: Vec3
    v_l: Vec3
    q: Vec3  # unit cable direction load -> quad
    w_c: Vec3  # cable angular velocity, normal to q
    quat: Quat  # vehicle attitude body -> world
    p_q: Vec3  # quad position (taut cable: p_l + l q)
    v_q: Vec3  # quad velocity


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
        auto = AutomatonState(go.TU, 0.0, 0.0, 0.0, 0.0, 0.0)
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
                          blend_init(ref.p, ref.v, ref.a), 0.0)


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
def _ground_step(st, meas, dt, cc):
    """Locations 9, 10, 12, 13, 14: the quad position loop of ``companion.ground_ops``."""
    lc = cc.load
    zero = (0.0, 0.0, 0.0)
    gnd, loc, f_vec = go.ground_step(st.gnd, st.auto.loc, meas.p_l, meas.p_q, meas.v_q,
                                     cc.traj.start[2], cc.traj.t, lc.m_q, lc.l, lc.g,
                                     dt, cc.ground)
    m_hat = st.m_hat
    auto = AutomatonState(loc, st.auto.s, st.auto.ds, st.auto.dds, st.auto.h, st.auto.dh)
    blend = st.blend
    if loc == am.LO:  # lift-off: the paper's LO from the load's measured state, m̂ from the lifting force
        s_m, h_m = _along_track(meas.p_l, cc.traj)
        auto = AutomatonState(am.LO, s_m, 0.0, 0.0, h_m, cc.traj.climb_rate_m_s)
        m_hat = min(max((f_vec[2] - lc.m_q * lc.g) / lc.g, lc.m_min), lc.m_max)
        r0 = am.reference(auto, cc.traj)
        blend = blend_init(r0.p, meas.v_l, zero)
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
    new = CompanionState(auto, m_hat, accel, qd, wcd, rd, gnd, blend, t_loc)
    ref = Reference(meas.p_l, zero, zero, loc)
    return new, Setpoint(quat_d, rd.w, f), Diagnostics(ref, meas.q, f_vec, zero, zero, st.m_hat, True)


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
    if cc.ground.enabled and _ground_loc(st.auto.loc):
        return _ground_step(st, meas, dt, cc)
    s_m, h_m = _along_track(meas.p_l, cc.traj)
    auto = am.step(st.auto, dt, s_m, h_m, cc.traj)
    t_loc = st.t_loc + dt if auto.loc == st.auto.loc else 0.0
    gnd = st.gnd
    if (cc.ground.enabled and auto.loc == am.FA_HLZ and t_loc >= cc.ground.settle_time_s
            and h_m <= cc.traj.touchdown_height_m):
        auto = AutomatonState(go.SL, auto.s, 0.0, 0.0, auto.h, 0.0)
        gnd = go.enter_setdown(st.gnd, meas.p_q, cc.ground)
        t_loc = 0.0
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
    new = CompanionState(auto, m_new, accel, qd, wcd, rd, gnd, blend, t_loc)
    return new, Setpoint(quat_d, rd.w, f), Diagnostics(ref, q_d, force.u, e_p, e_v, st.m_hat, frozen)
