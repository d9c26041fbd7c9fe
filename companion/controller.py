"""One step of the companion's control law: automaton → load control → mass estimate →
attitude/thrust setpoint. Pure: state in, new state and setpoint out; time step injected.

The setpoint is what goes on the wire to an autopilot (SET_ATTITUDE_TARGET): desired attitude
quaternion (body → world, paper frames here; ``longline.frames`` converts at the wire), the
desired body rate of eq (29) and the thrust in newtons (normalised at the wire).
"""

from __future__ import annotations

from typing import NamedTuple

from companion import automaton as am
from companion.automaton import AutomatonState, Reference, TrajConst
from companion.load_control import LoadConst, control_force, desired_cable, desired_mu, mass_rate, mass_update
from companion.setpoint import desired_rotation, thrust
from longline import vec as v
from longline.filters import Deriv3, RotRate, deriv3_init, deriv3_step, rotrate_init, rotrate_step
from longline.jit import njit
from longline.vec import Quat, Vec3


class CompanionConst(NamedTuple):
    traj: TrajConst
    load: LoadConst
    accel_tau_s: float
    cable_ff_tau_s: float
    attitude_ff_tau_s: float


class Measurement(NamedTuple):
    """What the companion knows of the vehicle and the load (world z up, SI)."""

    p_l: Vec3
    v_l: Vec3
    q: Vec3  # unit cable direction load -> quad
    w_c: Vec3  # cable angular velocity, normal to q
    quat: Quat  # vehicle attitude body -> world


class CompanionState(NamedTuple):
    auto: AutomatonState
    m_hat: float  # load-mass estimate [kg]
    accel: Deriv3  # filtered d(v_l)/dt
    qd: Deriv3  # filtered dq_d/dt
    wcd: Deriv3  # filtered d(omega_cd)/dt
    rd: RotRate  # filtered omega_qd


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


@njit
def _along_track(p, tc):
    d = v.sub(p, tc.start)
    return v.dot(d, tc.t), d[2]


@njit
def _law(meas, auto, m_hat, cc):
    """Reference, errors, eq (35) and eq (21) for the automaton state ``auto``."""
    ref = am.reference(auto, cc.traj)
    e_p = v.sub(meas.p_l, ref.p)
    e_v = v.sub(meas.v_l, ref.v)
    mu_d = desired_mu(e_p, e_v, ref.a, m_hat, cc.load)
    q_d = desired_cable(mu_d, meas.q)
    return ref, e_p, e_v, mu_d, q_d


@njit
def companion_init(meas, m_hat0, cc):
    """State at t = 0: automaton in location 1, filters primed with the current values."""
    auto = am.initial_state(cc.traj)
    ref, e_p, e_v, mu_d, q_d = _law(meas, auto, m_hat0, cc)
    g = (0.0, 0.0, cc.load.g)
    zero = (0.0, 0.0, 0.0)
    force = control_force(meas.q, meas.w_c, g, mu_d, q_d, zero, zero, cc.load)
    quat_d = v.mat_to_quat(desired_rotation(force.u, cc.traj.t))
    return CompanionState(auto, m_hat0, deriv3_init(meas.v_l), deriv3_init(q_d), deriv3_init(zero),
                          rotrate_init(quat_d))


@njit
def companion_step(st, meas, dt, cc):
    """Advance the companion by ``dt`` [s] with a new measurement.

    Returns ``(new_state, setpoint, diagnostics)``.
    """
    s_m, h_m = _along_track(meas.p_l, cc.traj)
    auto = am.step(st.auto, dt, s_m, h_m, cc.traj)
    accel = deriv3_step(st.accel, meas.v_l, dt, cc.accel_tau_s)
    a = (accel.d[0], accel.d[1], accel.d[2] + cc.load.g)  # measured p̈_l + g e3
    ref, e_p, e_v, mu_d, q_d = _law(meas, auto, st.m_hat, cc)
    qd = deriv3_step(st.qd, q_d, dt, cc.cable_ff_tau_s)
    w_cd = v.cross(q_d, qd.d)  # eq (22)
    wcd = deriv3_step(st.wcd, w_cd, dt, cc.cable_ff_tau_s)
    force = control_force(meas.q, meas.w_c, a, mu_d, q_d, w_cd, wcd.d, cc.load)
    r_d = desired_rotation(force.u, cc.traj.t)
    quat_d = v.mat_to_quat(r_d)
    rd = rotrate_step(st.rd, quat_d, dt, cc.attitude_ff_tau_s)  # eq (29)
    f = thrust(force.u, v.quat_to_mat(meas.quat))
    m_new = mass_update(st.m_hat, mass_rate(ref.a, e_p, e_v, cc.load), dt, cc.load)
    new = CompanionState(auto, m_new, accel, qd, wcd, rd)
    return new, Setpoint(quat_d, rd.w, f), Diagnostics(ref, q_d, force.u, e_p, e_v, st.m_hat)
