"""The ``realistic`` plant: a slack-able cable, ground contact, four lagged rotors, wind, drag
and a sensor model. Pure and compiled like ``sitl_plant.dynamics`` (the ``paper`` model, which
stays untouched); docs/plant-realistic.md gives every equation, rule and parameter source.

Frames as everywhere in the core: world x forward (north), y left (west), z up; body FLU with
the thrust along body z. Both bodies are integrated in world coordinates: the quad (mass m_q,
inertia J, a rigid body) and the load (a point mass m_l); the cable (length l, massless,
attached at both centres) only pulls.

One step ``real_step(s, f_cmd, tau_cmd, m_l, dt, c)``:

1. **Mixer** (``mixer``): (f, τ) → four rotor thrust commands, saturated with priority
   collective thrust > roll/pitch > yaw; **motor lag**: each rotor's thrust follows its command
   through an exact first-order discretisation ``f += (1 - e^(-dt/τ_m)) (f_cmd - f)``, held
   over the step; the rotors' (F, τ) come from the actual thrusts.
2. **Contact and cable modes**, decided at the start of the step: a body resting on the ground
   is released when, set free, it would accelerate upwards (the quad); when the tension
   computed with the load held exceeds its weight, ``T q_z > m_l g`` (the load); a taut cable
   goes slack when its tension would be negative.
3. **RK4** over the step with the modes held: gravity, thrust, rotor moments, quadratic drag
   relative to the wind, and — taut — the tension of the distance constraint
   ``T = (q·(a_q0 - a_l0) + |v_rel,⊥|²/|d|) / (w_q + w_l)`` (clipped at 0), where ``a_0`` are
   the accelerations without the cable and ``w = 1/m`` for a free body, 0 for a resting one.
4. **Events at the step end**: ground (a body below the ground is put on it, velocity zeroed:
   inelastic and sticky; the quad lands level on its skids, keeping its heading), slack → taut
   at ``|d| ≥ l`` (an impulse along the cable with restitution e that conserves linear
   momentum), the projection of a taut cable back to ``|d| = l`` and zero stretching speed
   (mass-weighted, so it conserves linear momentum and the centre of mass), then the ground
   again (the ground wins: no body is ever below it).
5. **Gusts**: three first-order Dryden (Gauss-Markov) filters on the world axes, advanced
   exactly ``g += (φ - 1) g + σ √(1-φ²) n``, ``φ = e^(-dt/τ_g)``, with the seeded ``longline.base.rng``.

Everything is a plain function over NamedTuples of floats (numba-compiled through
``longline.base.jit.njit``; the same source runs interpreted with ``NUMBA_DISABLE_JIT=1``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from longline.base import vec as v
from longline.base.jit import njit
from longline.base.rng import RngState, rng_init, rng_normal3
from longline.base.vec import Quat, Vec3
from longline.base.cable import cable_state
from sitl_plant.dynamics import quad_position, quad_velocity, tension
from sitl_plant.payload import M_MIN_KG, detached  # a load of mass 0 is detached (full release)

M_DRAG_KG = 1e-6  # below this load mass the load has no drag (it would be stiff)

# rotor layout (PX4 quad X): 1 front-right, 2 rear-left, 3 front-left, 4 rear-right;
# 1, 2 spin counter-clockwise seen from above (reaction torque -z), 3, 4 clockwise (+z)
SX = (1.0, -1.0, 1.0, -1.0)
SY = (-1.0, 1.0, 1.0, -1.0)
SPIN = (-1.0, -1.0, 1.0, 1.0)


class RealState(NamedTuple):
    """State of the realistic plant (world frame, z up, unless marked body)."""

    p_q: Vec3  # quad position [m]
    v_q: Vec3  # quad velocity [m/s]
    quat: Quat  # attitude body -> world (w, x, y, z)
    w_q: Vec3  # body rate [rad/s], body
    p_l: Vec3  # load position [m]
    v_l: Vec3  # load velocity [m/s]
    rotors: tuple  # actual thrust of rotors 1..4 [N]
    gust: Vec3  # Dryden gust velocity [m/s], world
    rng: RngState  # gust stream
    taut: float  # 1.0: the cable is taut (|d| = l, pulling)
    load_on_ground: float  # 1.0: the load rests on the ground
    quad_on_ground: float  # 1.0: the quad rests on its skids


class Kin(NamedTuple):
    """The continuous part of the state (and its time derivative)."""

    p_q: Vec3
    v_q: Vec3
    quat: Quat
    w_q: Vec3
    p_l: Vec3
    v_l: Vec3


class SensorReading(NamedTuple):
    """What the plant reports: the quad's estimator, its IMU, the load tracker, the tension."""

    p_q: Vec3
    v_q: Vec3
    quat: Quat
    w_q: Vec3  # body
    acc_b: Vec3  # specific force, body [m/s^2]
    p_l: Vec3
    v_l: Vec3
    tension_n: float


ZERO3 = (0.0, 0.0, 0.0)


# --------------------------------------------------------------------------- actuators

@njit
def mixer(f_n, tau_n_m, c):
    """Rotor thrust commands for collective ``f_n`` and body moment ``tau_n_m``.

    Allocation (X frame, ``d`` = arm/√2): ``f_i = f/4 + (τx σy_i - τy σx_i)/(4d) + τz s_i/(4κ)``.
    Saturation keeps priorities: the collective ``f/4`` is clipped to the rotor limits, then the
    roll/pitch part is scaled by the largest α ∈ [0, 1] that keeps every rotor inside them, then
    the yaw part by the largest β ∈ [0, 1] on top. So thrust is kept exactly whenever it is
    feasible, the roll/pitch direction is kept, and yaw is given up first."""
    lo, hi = c.f_min, c.f_max
    col = min(hi, max(lo, 0.25 * f_n))
    rp = [0.0, 0.0, 0.0, 0.0]
    yw = [0.0, 0.0, 0.0, 0.0]
    for i in range(4):
        rp[i] = (tau_n_m[0] * SY[i] - tau_n_m[1] * SX[i]) / (4.0 * c.arm_d)
        yw[i] = tau_n_m[2] * SPIN[i] / (4.0 * c.kappa)
    alpha = 1.0
    for i in range(4):
        if rp[i] > 0.0:
            alpha = min(alpha, (hi - col) / rp[i])
        elif rp[i] < 0.0:
            alpha = min(alpha, (lo - col) / rp[i])
    alpha = max(0.0, alpha)
    beta = 1.0
    for i in range(4):
        b = col + alpha * rp[i]
        if yw[i] > 0.0:
            beta = min(beta, (hi - b) / yw[i])
        elif yw[i] < 0.0:
            beta = min(beta, (lo - b) / yw[i])
    beta = max(0.0, beta)
    out = [0.0, 0.0, 0.0, 0.0]
    for i in range(4):
        out[i] = min(hi, max(lo, col + alpha * rp[i] + beta * yw[i]))
    return (out[0], out[1], out[2], out[3])


@njit
def rotor_wrench(rotors, c):
    """Collective thrust [N] and body moment [N m] of the four rotor thrusts."""
    f = rotors[0] + rotors[1] + rotors[2] + rotors[3]
    tx = ty = tz = 0.0
    for i in range(4):
        tx += c.arm_d * SY[i] * rotors[i]
        ty -= c.arm_d * SX[i] * rotors[i]
        tz += c.kappa * SPIN[i] * rotors[i]
    return f, (tx, ty, tz)


@njit
def motor_lag(rotors, cmd, dt_s, c):
    """Exact first-order response over ``dt_s`` (63.2 % of a step after one time constant)."""
    k = 1.0 if c.motor_tau_s <= 0.0 else 1.0 - math.exp(-dt_s / c.motor_tau_s)
    return (rotors[0] + k * (cmd[0] - rotors[0]), rotors[1] + k * (cmd[1] - rotors[1]),
            rotors[2] + k * (cmd[2] - rotors[2]), rotors[3] + k * (cmd[3] - rotors[3]))


# --------------------------------------------------------------------------- forces

@njit
def wind_at(s, c):
    """Air velocity [m/s] (mean wind + gust), the same at both bodies."""
    return (c.wind_x + s.gust[0], c.wind_y + s.gust[1], s.gust[2])


@njit
def drag_force(vel, wind, cda, c):
    """``-½ ρ CdA |v - w| (v - w)`` [N]."""
    vr = v.sub(vel, wind)
    return v.scale(-0.5 * c.rho * cda * v.norm(vr), vr)


@njit
def _free_accels(k, f, m_l, wind, lg, qg, c):
    """Accelerations without the cable (zero for a body resting on the ground)."""
    if qg > 0.5:
        a_q0 = ZERO3
    else:
        r = v.quat_to_mat(k.quat)
        fq = v.axpy(f, v.mat_col(r, 2), drag_force(k.v_q, wind, c.cda_q, c))
        a_q0 = v.scale(1.0 / c.m_q, fq)
        a_q0 = (a_q0[0], a_q0[1], a_q0[2] - c.g)
    if lg > 0.5:
        a_l0 = ZERO3
    else:
        m = max(m_l, M_MIN_KG)
        fl = drag_force(k.v_l, wind, c.cda_l, c) if m_l >= M_DRAG_KG else ZERO3
        a_l0 = v.scale(1.0 / m, fl)
        a_l0 = (a_l0[0], a_l0[1], a_l0[2] - c.g)
    return a_q0, a_l0


@njit
def _inv_masses(m_l, lg, qg, c):
    wq = 0.0 if qg > 0.5 else 1.0 / c.m_q
    wl = 0.0 if lg > 0.5 else 1.0 / max(m_l, M_MIN_KG)
    return wq, wl


@njit
def _tension_raw(k, a_q0, a_l0, wq, wl):
    """Tension that keeps ``|d|`` constant (``d|d|/dt² = 0``); may be negative; 0 if both rest."""
    if wq + wl <= 0.0:
        return 0.0, (0.0, 0.0, 1.0)
    d = v.sub(k.p_q, k.p_l)
    n = v.norm(d)
    q = v.scale(1.0 / n, d)
    vr = v.sub(k.v_q, k.v_l)
    vn = v.dot(q, vr)
    cent = (v.dot(vr, vr) - vn * vn) / n
    return (v.dot(q, v.sub(a_q0, a_l0)) + cent) / (wq + wl), q


@njit
def _deriv(k, f, tau, m_l, wind, taut, lg, qg, c):
    a_q0, a_l0 = _free_accels(k, f, m_l, wind, lg, qg, c)
    a_q, a_l = a_q0, a_l0
    if taut > 0.5:
        wq, wl = _inv_masses(m_l, lg, qg, c)
        t, q = _tension_raw(k, a_q0, a_l0, wq, wl)
        if t > 0.0:
            a_q = v.axpy(-wq * t, q, a_q0)
            a_l = v.axpy(wl * t, q, a_l0)
    if qg > 0.5:
        return Kin(ZERO3, ZERO3, (0.0, 0.0, 0.0, 0.0), ZERO3, k.v_l, a_l)
    w = k.w_q
    jw = (c.jx * w[0], c.jy * w[1], c.jz * w[2])
    gyro = v.cross(w, jw)
    dw = ((tau[0] - gyro[0]) / c.jx, (tau[1] - gyro[1]) / c.jy, (tau[2] - gyro[2]) / c.jz)
    return Kin(k.v_q, a_q, v.quat_rate(k.quat, w), dw, k.v_l, a_l)


@njit
def _q4axpy(h, a, b):
    return (h * a[0] + b[0], h * a[1] + b[1], h * a[2] + b[2], h * a[3] + b[3])


@njit
def _kaxpy(h, d, k):
    return Kin(v.axpy(h, d.p_q, k.p_q), v.axpy(h, d.v_q, k.v_q), _q4axpy(h, d.quat, k.quat),
               v.axpy(h, d.w_q, k.w_q), v.axpy(h, d.p_l, k.p_l), v.axpy(h, d.v_l, k.v_l))


@njit
def kin_of(s):
    return Kin(s.p_q, s.v_q, s.quat, s.w_q, s.p_l, s.v_l)


@njit
def level_quat(quat):
    """The level attitude with the heading of ``quat``."""
    r = v.quat_to_mat(quat)
    yaw = math.atan2(r[3], r[0])
    return (math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))


@njit
def _ground_clamp(k, lg, qg, c):
    """Put a body that is below the ground on it, at rest (inelastic, sticky); the quad level."""
    p_l, v_l, p_q, v_q, quat, w_q = k.p_l, k.v_l, k.p_q, k.v_q, k.quat, k.w_q
    if p_l[2] < c.ground_z or lg > 0.5:
        p_l = (p_l[0], p_l[1], max(p_l[2], c.ground_z)) if lg < 0.5 else p_l
        v_l = ZERO3
        lg = 1.0
    zq = c.ground_z + c.skid_h
    if p_q[2] < zq or qg > 0.5:
        p_q = (p_q[0], p_q[1], max(p_q[2], zq)) if qg < 0.5 else p_q
        v_q = ZERO3
        w_q = ZERO3
        quat = level_quat(quat)
        qg = 1.0
    return Kin(p_q, v_q, quat, w_q, p_l, v_l), lg, qg


@njit
def _cable_events(k, taut, lg, qg, m_l, dt_s, c):
    """Slack → taut impulse and the projection of a taut cable (linear momentum conserved).
    A detached load (full release, ``payload.detached``) has no cable: nothing happens."""
    if detached(m_l):
        return k, 0.0, lg, qg
    d = v.sub(k.p_q, k.p_l)
    n = v.norm(d)
    if n < c.l and taut < 0.5:
        return k, taut, lg, qg
    if n < 1e-12:
        return k, taut, lg, qg
    q = v.scale(1.0 / n, d)
    vn = v.dot(q, v.sub(k.v_q, k.v_l))  # > 0: stretching
    p_q, v_q, p_l, v_l = k.p_q, k.v_q, k.p_l, k.v_l
    wq, wl = _inv_masses(m_l, lg, qg, c)
    if taut < 0.5:
        # the jerk: the impulse pulls the load along +q and the quad along -q; a resting body is
        # held by the ground only if the impulse pushes it into the ground
        if vn > 0.0:
            if lg > 0.5 and q[2] > 0.0:
                wl = 1.0 / max(m_l, M_MIN_KG)
                lg = 0.0
            if qg > 0.5 and q[2] < 0.0:
                wq = 1.0 / c.m_q
                qg = 0.0
            if wq + wl > 0.0:
                e = c.restitution
                if e * vn < 2.0 * c.g * dt_s:  # slower bounces: resting contact, no Zeno chatter
                    e = 0.0
                pimp = (1.0 + e) * vn / (wq + wl)
                v_q = v.axpy(-wq * pimp, q, v_q)
                v_l = v.axpy(wl * pimp, q, v_l)
                taut = 1.0 if e == 0.0 else 0.0
        # approaching (vn <= 0) at |d| >= l: only the position is projected, the cable stays slack
    elif wq + wl > 0.0:
        fq, fl = wq / (wq + wl), wl / (wq + wl)
        v_q = v.axpy(-fq * vn, q, v_q)
        v_l = v.axpy(fl * vn, q, v_l)
    if wq + wl > 0.0:
        ex = n - c.l
        fq, fl = wq / (wq + wl), wl / (wq + wl)
        p_q = v.axpy(-fq * ex, q, p_q)
        p_l = v.axpy(fl * ex, q, p_l)
    return Kin(p_q, v_q, k.quat, k.w_q, p_l, v_l), taut, lg, qg


@njit
def real_step(s, f_cmd_n, tau_cmd_n_m, m_l, dt_s, c):
    """Advance the realistic plant by ``dt_s`` with the commands held (see the module doc)."""
    rotors = motor_lag(s.rotors, mixer(f_cmd_n, tau_cmd_n_m, c), dt_s, c)
    f, tau = rotor_wrench(rotors, c)
    wind = wind_at(s, c)
    k = kin_of(s)
    taut, lg, qg = s.taut, s.load_on_ground, s.quad_on_ground
    if detached(m_l):  # full release: the load falls on its own and rests where it lands
        taut = 0.0
    # contact and cable modes for this step
    if qg > 0.5:
        a_q0, a_l0 = _free_accels(k, f, m_l, wind, lg, 0.0, c)
        a_q = a_q0
        if taut > 0.5:
            wq, wl = _inv_masses(m_l, lg, 0.0, c)
            t, q = _tension_raw(k, a_q0, a_l0, wq, wl)
            if t > 0.0:
                a_q = v.axpy(-wq * t, q, a_q0)
        if a_q[2] > 0.0:
            qg = 0.0
    if lg > 0.5 and taut > 0.5:
        a_q0, a_l0 = _free_accels(k, f, m_l, wind, 1.0, qg, c)
        wq, wl = _inv_masses(m_l, 1.0, qg, c)
        t, q = _tension_raw(k, a_q0, a_l0, wq, wl)
        if t * q[2] > max(m_l, 0.0) * c.g:
            lg = 0.0
    if taut > 0.5:
        a_q0, a_l0 = _free_accels(k, f, m_l, wind, lg, qg, c)
        wq, wl = _inv_masses(m_l, lg, qg, c)
        t, q = _tension_raw(k, a_q0, a_l0, wq, wl)
        if t < 0.0:
            taut = 0.0
    # RK4 with the modes held
    k1 = _deriv(k, f, tau, m_l, wind, taut, lg, qg, c)
    k2 = _deriv(_kaxpy(0.5 * dt_s, k1, k), f, tau, m_l, wind, taut, lg, qg, c)
    k3 = _deriv(_kaxpy(0.5 * dt_s, k2, k), f, tau, m_l, wind, taut, lg, qg, c)
    k4 = _deriv(_kaxpy(dt_s, k3, k), f, tau, m_l, wind, taut, lg, qg, c)
    h = dt_s / 6.0
    n = _kaxpy(h, k1, k)
    n = _kaxpy(2.0 * h, k2, n)
    n = _kaxpy(2.0 * h, k3, n)
    n = _kaxpy(h, k4, n)
    n = Kin(n.p_q, n.v_q, v.quat_normalize(n.quat), n.w_q, n.p_l, n.v_l)
    # events at the step end
    n, lg, qg = _ground_clamp(n, lg, qg, c)
    n, taut, lg, qg = _cable_events(n, taut, lg, qg, m_l, dt_s, c)
    n, lg, qg = _ground_clamp(n, lg, qg, c)
    # gusts
    gust, rng = s.gust, s.rng
    if c.gust_sigma > 0.0:
        phi = math.exp(-dt_s / c.gust_tau_s)
        rng, z = rng_normal3(rng, c.gust_sigma * math.sqrt(1.0 - phi * phi))
        gust = (phi * gust[0] + z[0], phi * gust[1] + z[1], phi * gust[2] + z[2])
    return RealState(n.p_q, n.v_q, n.quat, n.w_q, n.p_l, n.v_l, rotors, gust, rng, taut, lg, qg)


# --------------------------------------------------------------------------- reports

@njit
def real_tension(s, m_l, c):
    """Cable tension [N] at the state (the rotors' actual thrust): 0 when slack, never negative."""
    if s.taut < 0.5:
        return 0.0
    f, _tau = rotor_wrench(s.rotors, c)
    k = kin_of(s)
    wind = wind_at(s, c)
    a_q0, a_l0 = _free_accels(k, f, m_l, wind, s.load_on_ground, s.quad_on_ground, c)
    wq, wl = _inv_masses(m_l, s.load_on_ground, s.quad_on_ground, c)
    t, _q = _tension_raw(k, a_q0, a_l0, wq, wl)
    return max(0.0, t)


@njit
def real_specific_force(s, m_l, c):
    """What the quad's accelerometer measures, ``R^T (a_q + g e3)``, body frame [m/s^2]."""
    r = v.quat_to_mat(s.quat)
    if s.quad_on_ground > 0.5:
        return v.mat_t_vec(r, (0.0, 0.0, c.g))
    f, _tau = rotor_wrench(s.rotors, c)
    force = v.axpy(f, v.mat_col(r, 2), drag_force(s.v_q, wind_at(s, c), c.cda_q, c))
    t = real_tension(s, m_l, c)
    if t > 0.0:
        d = v.sub(s.p_q, s.p_l)
        force = v.axpy(-t / v.norm(d), d, force)
    return v.mat_t_vec(r, v.scale(1.0 / c.m_q, force))


@njit
def paper_reading(s, f, m_l, c):
    """The exact ``SensorReading`` of the paper plant's state ``s`` under thrust ``f`` [N]: the
    specific force on the quad ``(u - T q) / m_q`` in the body frame, the tension of eq (11)."""
    r = v.quat_to_mat(s.quat)
    t_n = tension(s, f, m_l, c)
    force = v.sub(v.scale(f, v.mat_col(r, 2)), v.scale(t_n, s.q))
    acc_b = v.scale(1.0 / c.m_q, v.mat_t_vec(r, force))
    return SensorReading(quad_position(s, c), quad_velocity(s, c), s.quat, s.w_q, acc_b, s.p_l, s.v_l, t_n)


@njit
def real_reading(s, m_l, c):
    """The exact ``SensorReading`` of the state."""
    return SensorReading(s.p_q, s.v_q, s.quat, s.w_q, real_specific_force(s, m_l, c), s.p_l, s.v_l,
                         real_tension(s, m_l, c))


@njit
def measurement_of(r):
    """``(p_l, v_l, q, w_c, quat)`` as the companion uses them, from (possibly noisy) readings:
    ``q = (p_q - p_l)/|p_q - p_l|``, ``w_c = q × (v_q - v_l)/|p_q - p_l|`` — the paper model's
    definitions (``p_q = p_l + l q``, ``q̇ = ω_c × q``, ``ω_c ⊥ q``) with |d| in place of l: the one
    cable-state rule of the companion too (``longline.base.cable``)."""
    _ok, q, w_c = cable_state(r.p_l, r.v_l, r.p_q, r.v_q)  # q = e3, w_c = 0 if the bodies coincide
    return r.p_l, r.v_l, q, w_c, r.quat


@njit
def real_measurement(s, c):
    """Exact ``(p_l, v_l, q, w_c, quat)`` of the state (see ``measurement_of``)."""
    return measurement_of(SensorReading(s.p_q, s.v_q, s.quat, s.w_q, ZERO3, s.p_l, s.v_l, 0.0))


@njit
def _noisy3(rng, x, bias, std):
    y = v.add(x, bias)
    if std > 0.0:
        rng, z = rng_normal3(rng, std)
        y = v.add(y, z)
    return rng, y


@njit
def sense(rng, r, sc):
    """Readings with bias and white noise (``sc``: ``SensorConst``); returns ``(rng, noisy)``.

    Positions, velocities (world), body rate and specific force (body) get ``bias + N(0, σ²)``
    per axis; the attitude is rotated by the small body rotation ``bias + N(0, σ²)``; a zero σ
    draws nothing. Latency is not here: the harness keeps a delay line of readings (see
    docs/plant-realistic.md)."""
    rng, p_q = _noisy3(rng, r.p_q, sc.pos_bias, sc.pos_std)
    rng, v_q = _noisy3(rng, r.v_q, sc.vel_bias, sc.vel_std)
    rng, dth = _noisy3(rng, ZERO3, sc.att_bias, sc.att_std)
    quat = r.quat
    if dth[0] != 0.0 or dth[1] != 0.0 or dth[2] != 0.0:
        quat = v.quat_normalize(v.quat_mul(quat, (1.0, 0.5 * dth[0], 0.5 * dth[1], 0.5 * dth[2])))
    rng, w_q = _noisy3(rng, r.w_q, sc.gyro_bias, sc.gyro_std)
    rng, acc = _noisy3(rng, r.acc_b, sc.acc_bias, sc.acc_std)
    rng, p_l = _noisy3(rng, r.p_l, sc.lpos_bias, sc.lpos_std)
    rng, v_l = _noisy3(rng, r.v_l, sc.lvel_bias, sc.lvel_std)
    t = r.tension_n
    if sc.ten_std > 0.0:
        rng, z = rng_normal3(rng, sc.ten_std)
        t = t + z[0]
    return rng, SensorReading(p_q, v_q, quat, w_q, acc, p_l, v_l, t)


# --------------------------------------------------------------------------- initial states

def real_init_landed(p_load_m: Vec3, m_l: float, c, yaw_rad: float = 0.0, seed: int = 1) -> RealState:
    """Landed start: the load on the ground at ``p_load_m``'s x, y; the quad level on its skids
    at the configured offset (``start_dx``, ``start_dy``) from it; cable slack; rotors stopped."""
    del m_l  # the start does not depend on the load's mass (kept for the API's symmetry)
    p_l = (float(p_load_m[0]), float(p_load_m[1]), c.ground_z)
    p_q = (p_l[0] + c.start_dx, p_l[1] + c.start_dy, c.ground_z + c.skid_h)
    quat = (math.cos(0.5 * yaw_rad), 0.0, 0.0, math.sin(0.5 * yaw_rad))
    return RealState(p_q, ZERO3, quat, ZERO3, p_l, ZERO3, (0.0, 0.0, 0.0, 0.0), ZERO3, rng_init(seed),
                     0.0, 1.0, 1.0)


def real_from_paper(ps, c, f_n: float = 0.0, seed: int = 1) -> RealState:
    """The realistic state equal to a paper ``PlantState`` (taut cable, airborne, every rotor at
    ``f_n / 4``)."""
    p_q = v.axpy(c.l, ps.q, ps.p_l)
    v_q = v.axpy(c.l, v.cross(ps.w_c, ps.q), ps.v_l)
    r = 0.25 * f_n
    return RealState(p_q, v_q, ps.quat, ps.w_q, ps.p_l, ps.v_l, (r, r, r, r), ZERO3, rng_init(seed),
                     1.0, 0.0, 0.0)


# --------------------------------------------------------------------------- test helpers

def real_momentum(s: RealState, m_l: float, c) -> Vec3:
    """Total linear momentum ``m_q v_q + m_l v_l`` [kg m/s]."""
    return v.axpy(m_l, s.v_l, v.scale(c.m_q, s.v_q))


def real_energy(s: RealState, m_l: float, c) -> float:
    """Total mechanical energy (kinetic, rotational, potential above z = 0) [J]."""
    w = s.w_q
    rot = 0.5 * (c.jx * w[0] ** 2 + c.jy * w[1] ** 2 + c.jz * w[2] ** 2)
    kin = 0.5 * c.m_q * v.dot(s.v_q, s.v_q) + 0.5 * m_l * v.dot(s.v_l, s.v_l)
    return kin + rot + c.g * (c.m_q * s.p_q[2] + m_l * s.p_l[2])


def real_external_force(s: RealState, m_l: float, c) -> Vec3:
    """Sum of the external forces (thrust, gravity, drag; not the ground) on quad + load [N]."""
    f, _tau = rotor_wrench(s.rotors, c)
    r = v.quat_to_mat(s.quat)
    wind = wind_at(s, c)
    tot = v.axpy(f, v.mat_col(r, 2), drag_force(s.v_q, wind, c.cda_q, c))
    tot = v.add(tot, drag_force(s.v_l, wind, c.cda_l, c))
    return (tot[0], tot[1], tot[2] - (c.m_q + m_l) * c.g)
