"""Pieces of the ``robust`` load controller (docs/robust-control.md), built on the paper's law.

Each function is pure over tuples of floats (numba-compiled by ``longline.base.jit.njit``);
``companion.controller`` composes them into one step beside the paper's. What they add to the
geometric law of eqs (17)-(35):

- ``scheduled_gains``: ``k1 = m_s ω²``, ``k2 = 2 ζ m_s ω``, ``ki = k1 / T_i`` with
  ``m_s = max(m̂, m_floor)``: the load loop's poles no longer move with the load's mass. The
  bound on ``ω`` comes from Routh-Hurwitz on the linear cable loop
  ``m s² (τ s + 1)² + k2 s + k1`` (``routh_ok``; docs/robust-control.md §2).
- ``limit_mu``: the tilt of ``μ_d`` (hence ``q_d``, eq 21) and the thrust it implies are
  limited; the integral and eq (34) do not integrate while a limit acts (anti-windup).
- ``integral_step``: a bounded integral of the load position error, added to eq (35).
- ``tension_mass_rate``: the mass from the cable tension, ``m_l a = T q`` (eq 11/18 with the
  load's acceleration), through a first-order filter, added to eq (34).
- ``vertical_body_force``: a vertical loop on the quad's mass too (off unless
  ``vertical_omega_rad_s``): eq (35)'s feedback alone is soft for a light load under a heavy quad.
- ``release_step`` / ``quad_force_ff``: detection of a full release (estimate and tension near
  zero) and a quad-only position loop that takes over without a step in the force.
- ``light_load`` / ``light_offset_step``: the light-load mode (docs §9): below ``light_mass``
  the same quad-only loop flies, with the load's weight fed forward and its horizontal error as
  a slow outer loop on the quad's reference.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from longline.base import vec as v
from longline.base.filters import Deriv3, lowpass_alpha
from longline.base.jit import njit
from longline.base.vec import Vec3


class RobustConst(NamedTuple):
    on: bool  # False: the paper's law (every field below is unused)
    omega_rad_s: float  # load-loop natural frequency ω
    zeta: float  # its damping ratio ζ
    integral_time_s: float  # T_i: ki = k1 / T_i (inf: no integral)
    m_floor_kg: float  # m_s = max(m̂, m_floor) in the schedule
    i_max_h_frac: float  # |horizontal integral| ≤ frac · m_s g
    i_max_z_n: float  # |vertical integral| ≤ this [N]
    max_tilt_rad: float  # tilt of μ_d (q_d) from the vertical
    min_lift_frac: float  # μ_d,z ≥ frac · m_s g (the cable stays taut)
    thrust_margin: float  # |μ_d| + m_q |a_ld + g e3| ≤ margin · thrust_max
    tension_tau_s: float  # time constant of the tension-based mass estimate (inf: off)
    accel_tau_s: float  # low-pass of the load acceleration used with the tension
    dob_tau_s: float  # time constant of the load disturbance observer (inf: off)
    release_mass_kg: float  # release: m̂ below this ...
    release_tension_n: float  # ... and tension below this (when measured) ...
    release_time_s: float  # ... for this long
    switch_tau_s: float  # quad-only loop: the offset at the switch decays with this
    dt_max_s: float  # integrators and filters never step further than this
    dt_gap_s: float  # a period longer than this re-primes the derivative filters
    landing_freeze_m: float  # landing: the mass estimate stops this close to the ground
    vertical_omega_rad_s: float  # whole-body vertical loop ω_z on m_q (0: off)
    quad_mass_tau_s: float  # time constant of the quad-mass estimate (inf: off, the model's m_q)
    quad_mass_range: float  # the estimate stays within m_q (1 ± this)
    quad_accel_tau_s: float  # low-pass of the quad's d(v_q)/dt in the quad-mass estimate
    cable_ff_tau_s: float  # τ of q̇_d and ω̇_cd at m̂ ≥ m_floor (§2)
    cable_ff_tau_min_s: float  # ... and the shortest the schedule gives a lighter estimate
    light_mass_kg: float  # light-load mode below this load mass (0: never)
    light_gain_1_s: float  # its outer loop: the load's horizontal error moves the quad reference
    quad_dob_tau_s: float  # time constant of the quad's disturbance observer (inf: off)
    quad_dob_max_frac: float  # |d_q| ≤ frac · m_q g


class RobustState(NamedTuple):
    i_f: Vec3  # integral force added to μ_d [N]
    d_hat: Vec3  # estimated external (drag) force on the load [N], horizontal
    acc: Deriv3  # filtered d(v_l)/dt for the tension-based estimate
    m_peak: float  # largest estimate seen in flight (a release needs one first)
    low_s: float  # time the release condition has held [s]
    released: bool  # quad-only mode
    t_rel: float  # time since the switch [s]
    off_p: Vec3  # quad-reference offset at the switch [m]
    off_v: Vec3  # its velocity [m/s]
    n_gaps: int  # control periods longer than dt_gap (late or missed ones)
    n_limited: int  # steps in which a limit of μ_d acted
    m_q_hat: float  # estimated quad mass [kg] (the model's m_q while the estimate is off)
    acc_q: Deriv3  # filtered d(v_q)/dt for it
    f_prev: float  # thrust sent at the previous step [N]
    light: bool  # light-load mode (§9): the quad flown, the load's error as a slow outer loop
    i_l: Vec3  # its horizontal offset of the quad reference [m]
    d_q: Vec3  # estimated external (drag) force on the quad [N], horizontal


ROBUST_OFF = RobustConst(False, 2.4, 1.0, math.inf, 0.02, 0.5, 1.5, 0.6, 0.3, 0.9, math.inf,
                         0.05, math.inf, 0.005, 0.03, 0.2, 1.0, 0.05, 0.05, 0.0, 0.0, math.inf, 0.0, 0.05,
                         0.1, 0.1, 0.0, 0.5, math.inf, 0.3)


@njit
def robust_init(v_l, v_q, m_hat0, m_q):
    z = (0.0, 0.0, 0.0)
    return RobustState(z, z, Deriv3(v_l, z), m_hat0, 0.0, False, 0.0, z, z, 0, 0, m_q, Deriv3(v_q, z), 0.0,
                       False, z, z)


@njit
def clamp_dt(dt, rc):
    """The step the integrators and filters take: positive, at most ``dt_max`` (a long gap is
    not integrated as one huge Euler step)."""
    if not (dt > 1e-6):  # also NaN
        return 1e-6
    return min(dt, rc.dt_max_s)


@njit
def clip_h(x, y, h_max):
    """``(x, y)`` scaled down to length ``h_max`` if longer (the horizontal bounds of §3, §9, §10)."""
    h = math.hypot(x, y)
    if h > h_max:
        return x * h_max / h, y * h_max / h
    return x, y


@njit
def scheduled_gains(m_hat, rc):
    """``(k1, k2, ki)`` scheduled on the mass estimate (docs/robust-control.md §2)."""
    m_s = max(m_hat, rc.m_floor_kg)
    k1 = m_s * rc.omega_rad_s * rc.omega_rad_s
    k2 = 2.0 * rc.zeta * m_s * rc.omega_rad_s
    ki = 0.0 if rc.integral_time_s == math.inf else k1 / rc.integral_time_s
    return k1, k2, ki


@njit
def cable_ff_tau(m_hat, m_floor, zeta, tau_max, tau_min):
    """τ of the cable feed-forward filters (q̇_d, eq 22; ω̇_cd, eq 26) scheduled on the mass
    estimate (docs/robust-control.md §2): ``tau_max`` at ``m̂ ≥ m_floor``; below, the gains are
    ``m_floor``'s, ``r = m_floor/m̂ > 1``, and ``τ = tau_max (1 + ζ²)/(1 + r ζ²)`` keeps the
    Routh condition ``ωτ (1 + r ζ²) < ζ`` as far inside as ``tau_max`` is at ``r = 1``; never
    below ``tau_min`` (``RobustConst.cable_ff_tau_s``, ``cable_ff_tau_min_s``)."""
    if m_hat >= m_floor:
        return tau_max
    if not m_hat > 0.0:  # no load seen (or NaN): the shortest
        return tau_min
    z2 = zeta * zeta
    return max(tau_max * (1.0 + z2) / (1.0 + m_floor / m_hat * z2), tau_min)


def routh_ok(m: float, tau: float, k1: float, k2: float, ki: float = 0.0) -> bool:
    """Is ``m s³ (τ s + 1)² + k2 s² + k1 s + ki`` (``ki = 0``: ``m s² (τs+1)² + k2 s + k1``)
    Hurwitz? Routh-Hurwitz conditions of docs/robust-control.md §2 (plain Python: a check)."""
    if ki == 0.0:  # quartic m τ² s⁴ + 2mτ s³ + m s² + k2 s + k1
        return k2 < 2.0 * m / tau and k1 < k2 * (2.0 * m - tau * k2) / (4.0 * m * tau) and k1 > 0
    import numpy as np

    roots = np.roots([m * tau * tau, 2.0 * m * tau, m, k2, k1, ki])
    return bool(np.all(roots.real < 0.0))


@njit
def limit_mu(mu_d, m_hat, a_g, m_q, thrust_max, g, rc):
    """Tilt and thrust limits on ``μ_d`` (eq 35); returns ``(μ_d, limited)``.

    The tilt of ``q_d = μ_d/|μ_d|`` from the vertical is kept within ``max_tilt`` and the
    vertical part above ``min_lift_frac · m_s g``; the thrust the law will ask for,
    ``≈ |μ_d| + m_q |a_ld + g e3|`` (eqs 17, 32 at q = q_d), within ``margin · thrust_max``."""
    m_s = max(m_hat, rc.m_floor_kg)
    limited = False
    x, y, z = mu_d
    z_min = rc.min_lift_frac * m_s * g
    if z < z_min:
        z = z_min
        limited = True
    h = math.hypot(x, y)
    h_max = z * math.tan(rc.max_tilt_rad)
    if h > h_max:
        x, y = x * h_max / h, y * h_max / h
        limited = True
    mu = (x, y, z)
    if thrust_max != math.inf:
        room = rc.thrust_margin * thrust_max - m_q * v.norm(a_g)
        n = v.norm(mu)
        if room > z_min and n > room:
            mu = v.scale(room / n, mu)
            limited = True
    return mu, limited


@njit
def integral_step(i_f, e_p, ki, dt, m_hat, g, rc):
    """``i_f ← i_f - ki e_p dt``, bounded: horizontally to ``i_max_h_frac · m_s g`` (a tilt of
    q_d of about that many radians), vertically to ``i_max_z_n`` (the quad's weight the model
    misses)."""
    m_s = max(m_hat, rc.m_floor_kg)
    i = v.axpy(-ki * dt, e_p, i_f)
    x, y = clip_h(i[0], i[1], rc.i_max_h_frac * m_s * g)
    return (x, y, min(rc.i_max_z_n, max(-rc.i_max_z_n, i[2])))


@njit
def vertical_body_force(e_z, e_vz, m_q, g, rc):
    """Whole-body vertical loop (docs/robust-control.md §2b): ``-m_q (ω_z² e_z + 2ζ ω_z ė_z)``,
    bounded to ``0.2 m_q g``, added to the vertical of the quad's force ``u`` (eq 32), not to
    ``μ_d`` (``q_d`` and the cable loop are untouched). Eq (35) gives the load's height error a
    stiffness ``k1 = m_s ω²`` that must move ``m_q + m_s``: a vertical mode of
    ``ω √(m_s/(m_q+m_s))``; this term adds the quad's share, ``m_q ω_z²``. 0 when off."""
    w = rc.vertical_omega_rad_s
    if w == 0.0:
        return 0.0
    f = -m_q * (w * w * e_z + 2.0 * rc.zeta * w * e_vz)
    lim = 0.2 * m_q * g
    return min(lim, max(-lim, f))


@njit
def tension_mass_rate(tension_n, q, a_l_g, m_hat, g, rc):
    """``(m_T - m̂)/τ_T`` with ``m_T = T q_z / (p̈_l,z + g)``: the vertical part of
    ``m_l (p̈_l + g e3) = T q + d`` (eq 11 with an external force ``d`` on the load, mostly
    horizontal drag); 0 when no tension is measured. The vertical acceleration is floored at
    0.3 g (a load in free fall says nothing)."""
    if not math.isfinite(tension_n) or rc.tension_tau_s == math.inf:
        return 0.0
    a = max(a_l_g[2], 0.3 * g)
    return (max(tension_n, 0.0) * q[2] / a - m_hat) / rc.tension_tau_s


@njit
def dob_step(d_hat, tension_n, q, a_l_g, m_hat, dt, g, rc):
    """Disturbance observer on the load (horizontal): ``d = m̂ (p̈_l + g e3) - T q`` low-passed
    with ``dob_tau``, bounded by ``i_max_h_frac · m_s g``; unchanged when no tension is measured."""
    if not math.isfinite(tension_n) or rc.dob_tau_s == math.inf:
        return d_hat
    raw = v.sub(v.scale(m_hat, a_l_g), v.scale(max(tension_n, 0.0), q))
    al = lowpass_alpha(dt, rc.dob_tau_s)
    x, y = clip_h(d_hat[0] + al * (raw[0] - d_hat[0]), d_hat[1] + al * (raw[1] - d_hat[1]),
                  rc.i_max_h_frac * max(m_hat, rc.m_floor_kg) * g)
    return (x, y, 0.0)


@njit
def quad_dob_step(d_q, f_n, quat, tension_n, q, acc_q, m_q, dt, g, rc):
    """Disturbance observer on the quad (horizontal, docs/robust-control.md §10): eq (6)'s quad
    with an external force, ``m_q (a_q + g e3) = f R e3 - T q + d_q``, gives
    ``d_q = m_q a_q - (f R e3 - T q)`` (horizontal part), low-passed with ``quad_dob_tau`` and
    bounded by ``quad_dob_max_frac · m_q g``. ``f``: the thrust sent at the previous step; ``R``:
    the measured attitude; ``a_q``: the derivative of the measured ``v_q`` through the low-pass
    ``quad_accel_tau``. The applied force is not put through that low-pass: the difference then
    carries ``≈ -quad_accel_tau · d/dt (f R e3)`` too, a lead on the quad's force once subtracted
    from ``u`` (matching the filters measured worse: docs §10). Unchanged when no tension is
    measured or the observer is off."""
    if rc.quad_dob_tau_s == math.inf or not math.isfinite(tension_n):
        return d_q
    r = v.quat_to_mat(quat)
    t = max(tension_n, 0.0)
    rx = m_q * acc_q[0] - f_n * r[2] + t * q[0]  # r[2], r[5]: (R e3)_x, (R e3)_y
    ry = m_q * acc_q[1] - f_n * r[5] + t * q[1]
    if not (math.isfinite(rx) and math.isfinite(ry)):
        return d_q
    al = lowpass_alpha(dt, rc.quad_dob_tau_s)
    x, y = clip_h(d_q[0] + al * (rx - d_q[0]), d_q[1] + al * (ry - d_q[1]), rc.quad_dob_max_frac * m_q * g)
    return (x, y, 0.0)


@njit
def quad_mass_step(m_q_hat, f_n, quat, tension_n, q, acc_q, dt, m_q_model, g, rc):
    """The quad's mass from its vertical force balance (docs/robust-control.md §5b):
    ``m_q (a_q,z + g) = f (R e3)_z - T q_z`` (eq 6's quad, drag neglected vertically) gives
    ``m_meas = (f (R e3)_z - T q_z) / (a_q,z + g)``, through a first-order filter ``τ_q`` and
    bounded to ``m_q,model (1 ± range)``. ``f``: the thrust sent at the previous step; ``a_q``:
    the filtered derivative of the measured ``v_q``. Unchanged without a tension or while the
    quad falls or is thrown up (``a_q,z + g`` outside ``[0.5 g, 1.5 g]``)."""
    if rc.quad_mass_tau_s == math.inf or not math.isfinite(tension_n):
        return m_q_hat
    den = acc_q[2] + g
    if not (0.5 * g < den < 1.5 * g):
        return m_q_hat
    r = v.quat_to_mat(quat)
    m_meas = (f_n * r[8] - max(tension_n, 0.0) * q[2]) / den  # r[8]: (R e3)_z
    if not math.isfinite(m_meas):
        return m_q_hat
    m = m_q_hat + (1.0 - math.exp(-dt / rc.quad_mass_tau_s)) * (m_meas - m_q_hat)
    return min(max(m, m_q_model * (1.0 - rc.quad_mass_range)), m_q_model * (1.0 + rc.quad_mass_range))


@njit
def release_step(st, m_hat, tension_n, airborne, dt, rc):
    """Full-release detector: ``(low_s, released_now)``. The condition (after the estimate has
    once been above three times ``release_mass``) is ``T < release_tension`` when a tension is
    measured, else ``m̂ < release_mass``; it must hold for ``release_time``."""
    if math.isfinite(tension_n):  # the tension says it directly
        cond = airborne and tension_n < rc.release_tension_n and st.m_peak >= 3.0 * rc.release_mass_kg
    else:
        cond = airborne and m_hat < rc.release_mass_kg and st.m_peak >= 3.0 * rc.release_mass_kg
    low = st.low_s + dt if cond else 0.0
    return low, low >= rc.release_time_s


@njit
def quad_force_ff(p_q, v_q, p_ref, v_ref, a_ref, i_acc, m_q, g, kp, kd, max_tilt):
    """Quad-only position loop after a release: ``F = m_q (a_r + g e3 - kp e - kd ė + i)``
    (the loop of ``companion.ground_ops`` with the reference's acceleration fed forward),
    tilt limited."""
    e = v.sub(p_q, p_ref)
    ev = v.sub(v_q, v_ref)
    acc = v.add(v.add(v.scale(-kp, e), v.scale(-kd, ev)), v.add(i_acc, a_ref))
    f = v.add(v.scale(m_q, acc), (0.0, 0.0, m_q * g))
    fz = max(f[2], 0.05 * m_q * g)
    h = math.hypot(f[0], f[1])
    h_max = fz * math.tan(max_tilt)
    if h > h_max:
        return (f[0] * h_max / h, f[1] * h_max / h, fz)
    return (f[0], f[1], fz)


@njit
def light_load(m_hat, tension_n, q, lifting, g, rc):
    """Whether the light-load mode starts (docs §9): the load's mass is below ``light_mass``.

    The mass is m̂; in LO (``lifting``), where m̂ is still the first guess from the lifting force
    (it was at 0-40 % of the truth on a third of the grid's lift-offs), the larger of m̂ and the
    measured ``T q_z / g`` when a tension is measured (T/W was 0.97-1.05 at a lift-off)."""
    if rc.light_mass_kg <= 0.0:
        return False
    m = m_hat
    if lifting and math.isfinite(tension_n):
        m = max(m, tension_n * max(q[2], 0.0) / g)
    return m < rc.light_mass_kg


@njit
def light_offset_step(i_l, e_p, dt, l, rc):
    """The light-load mode's outer loop (docs §9): ``i̇_l = -k_l e_p,xy`` moves the quad's
    reference against the load's horizontal error (the load hangs downwind by the lean its drag
    gives the cable; this puts it back on its reference), bounded to the cable length ``l``."""
    k = rc.light_gain_1_s
    x, y = clip_h(i_l[0] - k * e_p[0] * dt, i_l[1] - k * e_p[1] * dt, l)
    return (x, y, 0.0)


def robust_const(c, realistic: bool) -> RobustConst:
    """The compiled constants from ``CompanionParams`` ``c``; ``controller: None`` means robust
    exactly for the realistic plant. Raises ValueError (Routh bound) for an unstable tuning."""
    from companion.params import check_robust

    choice = c.controller or ("robust" if realistic else "paper")
    if choice == "paper":
        return ROBUST_OFF
    check_robust(c)
    r = c.robust
    inf = math.inf
    return RobustConst(True, r.omega_rad_s, r.damping,
                       inf if r.integral_time_s is None else r.integral_time_s, r.mass_floor_kg,
                       r.integral_max_tilt, r.integral_max_z_n, math.radians(r.max_tilt_deg),
                       r.min_lift_frac, r.thrust_margin,
                       inf if r.tension_tau_s is None else r.tension_tau_s, r.accel_tau_s,
                       inf if r.dob_tau_s is None else r.dob_tau_s,
                       r.release_mass_kg, r.release_tension_n, r.release_time_s, r.switch_tau_s,
                       r.dt_max_s, r.dt_gap_s, r.landing_freeze_m,
                       0.0 if r.vertical_omega_rad_s is None else r.vertical_omega_rad_s,
                       inf if r.quad_mass_tau_s is None else r.quad_mass_tau_s, r.quad_mass_range,
                       r.quad_accel_tau_s, r.cable_ff_tau_s, min(c.filters.cable_ff_tau_s, r.cable_ff_tau_s),
                       0.0 if r.light_mass_kg is None else r.light_mass_kg, r.light_gain_1_s,
                       inf if r.quad_dob_tau_s is None else r.quad_dob_tau_s, r.quad_dob_max_frac)
