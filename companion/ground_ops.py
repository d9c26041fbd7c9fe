"""Lift-off from and landing on real ground: the quad-referenced locations 9, 10, 12, 13, 14.

The paper's automaton starts with the load hanging on a taut cable at the ground (its plant has
no ground: the load sinks 0.2 m at lift-off) and ends with the load held at height β7. On real
ground the vehicle starts landed beside its load with the cable slack, and must end landed with
the motors off. While the cable is slack, or the load rests on the ground, the load law has
nothing to act on (eqs 11-12 assume a taut cable and a free load), so these locations fly the
*quad* with a position loop instead:

======  =====  ==============================================================================
 loc    name   activity / guard out
======  =====  ==============================================================================
 9      TU     take up the slack: the quad reference moves over the load (at ``approach``
               speed) and climbs at ``takeup_climb``; → 10 when the cable is taut
               (``|p_q - p_l| ≥ l - taut_tolerance``)
 10     LT     lift: the reference holds the quad at ``l`` above the resting load and a thrust
               ramp (``lift_ramp`` N/s) is added; → 1 LO when the load's height has exceeded
               ``liftoff_detect`` for ``liftoff_confirm`` s (one noisy slow fix is not a
               lift). The vertical force beyond the model quad's weight at that moment carries
               the load: m̂ starts from ``(F_z - m_q g) / g`` (projected on the
               estimator's bounds) and the paper's LO takes over from the load's measured state
 12     SL     set down (entered from 8 after the load rested ``settle_time``): the quad drops
               ``slack_drop`` straight down (the cable goes slack), then flies a straight line
               to ``setdown_offset`` behind the load and 0.1 m below the ground; the distance to
               the load stays below ``l`` on that path (both ends are closer than ``l``)
 13     QL     quad landing: entered when the quad is within 0.3 m of the ground; → 14 when
               its vertical speed stayed below ``touchdown_speed`` for ``touchdown_time``
 14     OFF    motors off (the harness disarms)
======  =====  ==============================================================================

Quad position loop: ``F = m_q (p̈_r + g e3 - ω² e - 2ζω ė - k_i ∫e) + f_ff e3`` with
``e = p_q - p_r`` (the integral, bounded to 3 m/s², learns the weight the model's m_q misses;
it is held in 10 and while the load law flies),
the tilt of ``F`` limited to ``max_tilt``, where ``f_ff`` is the lift ramp in 10 and 0
elsewhere (in 12 the load rests on the ground: carrying ``m̂ g`` would keep pulling it). The attitude setpoint follows from ``F`` with eqs (27),
(28), (32), exactly as for the load law.

The mass estimate is frozen in all of these locations (the rule is in ``companion.controller``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from longline.base import vec as v
from longline.base.jit import njit
from longline.base.vec import Vec3

TU, LT, SL, QL, OFF = 9, 10, 12, 13, 14


class GroundConst(NamedTuple):
    enabled: bool
    approach_speed_m_s: float
    takeup_climb_m_s: float
    taut_tol_m: float
    lift_ramp_n_s: float
    liftoff_detect_m: float
    kp: float  # ω² [1/s²]
    kd: float  # 2ζω [1/s]
    ki: float  # integral gain [1/s³]
    max_tilt_rad: float
    settle_time_s: float
    slack_drop_m: float
    setdown_offset_m: float
    move_speed_m_s: float
    touchdown_speed_m_s: float
    touchdown_time_s: float
    liftoff_confirm_s: float  # 10: the lift must hold this long [s]


class GroundState(NamedTuple):
    p_ref: Vec3  # quad position reference [m]
    v_ref: Vec3  # its velocity [m/s]
    goal: Vec3  # 9, 10: where the load rests; 12, 13: the point the straight line ends at
    leg: int  # 12: 0 dropping, 1 on the line
    f_ramp: float  # 10: thrust added by the ramp [N]
    calm_s: float  # 10: time the load has been above liftoff_detect; 13: the touchdown condition [s]
    i_acc: Vec3  # integral term of the quad loop [m/s²] (held in 10 and while the load law flies)


@njit
def ground_init(p_q, p_l):
    """Landed start: the quad reference at the quad, ``goal`` where the load rests (the load
    does not move in 9 and 10, so one report fixes it: a noisy report per step would make the
    quad's reference chatter)."""
    z = (0.0, 0.0, 0.0)
    return GroundState(p_q, z, p_l, 0, 0.0, 0.0, z)


@njit
def _approach(x, target, speed, dt):
    """Move scalar ``x`` towards ``target`` at ``speed``; returns (x, ẋ)."""
    d = target - x
    step = speed * dt
    if abs(d) <= step:
        return target, 0.0
    return (x + step, speed) if d > 0.0 else (x - step, -speed)


@njit
def _line(p, goal, speed, dt):
    """Move ``p`` along the straight line to ``goal`` at ``speed``; returns (p, v, arrived)."""
    d = v.sub(goal, p)
    n = v.norm(d)
    if n <= speed * dt:
        return goal, (0.0, 0.0, 0.0), True
    u = v.scale(1.0 / n, d)
    return v.axpy(speed * dt, u, p), v.scale(speed, u), False


I_ACC_MAX = 3.0  # [m/s²] bound of the integral term (anti-windup)


@njit
def _integrate(i_acc, e, dt, gc):
    i = v.axpy(-gc.ki * dt, e, i_acc)
    return (min(I_ACC_MAX, max(-I_ACC_MAX, i[0])), min(I_ACC_MAX, max(-I_ACC_MAX, i[1])),
            min(I_ACC_MAX, max(-I_ACC_MAX, i[2])))


@njit
def quad_force(p_q, v_q, p_ref, v_ref, f_ff, i_acc, m_q, g, gc):
    """Force the quad position loop asks for (module docstring), tilt limited."""
    e = v.sub(p_q, p_ref)
    ev = v.sub(v_q, v_ref)
    acc = v.add(v.add(v.scale(-gc.kp, e), v.scale(-gc.kd, ev)), i_acc)
    f = v.add(v.scale(m_q, acc), (0.0, 0.0, m_q * g + f_ff))
    fz = max(f[2], 0.05 * m_q * g)
    h = math.hypot(f[0], f[1])
    h_max = fz * math.tan(gc.max_tilt_rad)
    if h > h_max:
        k = h_max / h
        return (f[0] * k, f[1] * k, fz)
    return (f[0], f[1], fz)


@njit
def taut(p_l, p_q, l, gc):
    return v.norm(v.sub(p_q, p_l)) >= l - gc.taut_tol_m


@njit
def ground_step(st, loc, p_l, p_q, v_q, ground_z, heading, m_q, l, g, dt, gc):
    """Advance location ``loc`` (9, 10, 12, 13 or 14) by ``dt``.

    Returns ``(new_state, new_loc, force)``; ``new_loc == 1`` means lift-off (the caller starts
    the paper's LO), and ``force`` is the quad loop's force for this step.
    """
    p_ref, v_ref, goal, leg, f_ramp, calm = st.p_ref, st.v_ref, st.goal, st.leg, st.f_ramp, st.calm_s
    i_acc = st.i_acc
    if loc != LT and loc != OFF:  # the ramp lifts the load in 10: the integral is held there
        i_acc = _integrate(i_acc, v.sub(p_q, st.p_ref), dt, gc)
    f_ff = 0.0
    new = loc
    if loc == TU:
        x, vx = _approach(p_ref[0], goal[0], gc.approach_speed_m_s, dt)
        y, vy = _approach(p_ref[1], goal[1], gc.approach_speed_m_s, dt)
        z, vz = _approach(p_ref[2], goal[2] + l + gc.taut_tol_m, gc.takeup_climb_m_s, dt)
        p_ref, v_ref = (x, y, z), (vx, vy, vz)
        if taut(p_l, p_q, l, gc):
            new = LT
            f_ramp = 0.0
            calm = 0.0
            v_ref = (0.0, 0.0, 0.0)
    elif loc == LT:
        p_ref = (goal[0], goal[1], goal[2] + l)
        v_ref = (0.0, 0.0, 0.0)
        f_ramp = st.f_ramp + gc.lift_ramp_n_s * dt
        f_ff = f_ramp
        if p_l[2] - goal[2] >= gc.liftoff_detect_m:
            calm = calm + dt
            if calm >= gc.liftoff_confirm_s:
                new = 1
        else:
            calm = 0.0
    elif loc == SL:  # the load rests on the ground: no feed-forward of its weight (it would
        # hold the cable taut with the quad pulling on a resting load)
        p_ref, v_ref, done = _line(p_ref, goal, gc.move_speed_m_s, dt)
        if leg == 0 and done:  # dropped: now the line to behind the load
            leg = 1
            goal = (p_l[0] - gc.setdown_offset_m * heading[0], p_l[1] - gc.setdown_offset_m * heading[1],
                    ground_z - 0.1)
        if leg == 1 and p_q[2] - ground_z <= 0.3:
            new = QL
            calm = 0.0
    elif loc == QL:
        p_ref, v_ref, done = _line(p_ref, goal, gc.move_speed_m_s, dt)
        calm = calm + dt if abs(v_q[2]) < gc.touchdown_speed_m_s else 0.0
        if calm >= gc.touchdown_time_s:
            new = OFF
    f = quad_force(p_q, v_q, p_ref, v_ref, f_ff, i_acc, m_q, g, gc)
    if new == OFF or loc == OFF:
        f = (0.0, 0.0, 0.0)
    return GroundState(p_ref, v_ref, goal, leg, f_ramp, calm, i_acc), new, f


@njit
def enter_setdown(st, p_q, gc):
    """State on entering 12 SL from 8: drop straight down first; the integral term learnt in 9
    (the quad's weight the model does not know) is kept."""
    goal = (p_q[0], p_q[1], p_q[2] - gc.slack_drop_m)
    return GroundState(p_q, (0.0, 0.0, 0.0), goal, 0, 0.0, 0.0, st.i_acc)
