"""Geometric load controller, eqs (17)-(26), and the adaptive mass estimate, eqs (34)-(35).

Conventions: world z up, ``q`` unit from load to quad, ``a = p̈_l + g e3`` the *measured* load
acceleration plus gravity (a filtered derivative of the measured load velocity, see
``longline.base.filters``), ``e_p = p_l - p_ld``, ``e_v = ṗ_l - ṗ_ld``.

Two corrections to the equations as printed (derivation in docs/control.md):

- eq (17): for q pointing from the load to the quad the centripetal term enters with a minus
  sign, ``u∥ = μ - m_q l |ω_c|² q + m_q q qᵀ a``; with the printed plus sign eq (18) does not
  follow from eq (11);
- eq (29) must read ``ω_qd = S⁻¹(R_dᵀ Ṙ_d)`` (``R_d Ṙ_d`` is not skew-symmetric); see
  ``companion.setpoint``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from longline.base import vec as v
from longline.base.jit import njit
from longline.base.vec import Vec3


class LoadConst(NamedTuple):
    """Model (Table 2 as the controller believes it) and gains (Table 3)."""

    m_q: float
    l: float
    g: float
    k1: float
    k2: float
    k3: float
    k4: float
    nu: float
    c1: float
    m_min: float
    m_max: float


@njit
def with_quad_mass(c, m_q):
    """``c`` with the quad mass ``m_q`` [kg] (the robust law's estimate of it)."""
    return LoadConst(m_q, c.l, c.g, c.k1, c.k2, c.k3, c.k4, c.nu, c.c1, c.m_min, c.m_max)


class ForceOutput(NamedTuple):
    u: Vec3  # total control force u = u∥ + u⊥ [N]
    u_par: Vec3  # eq (17)
    u_perp: Vec3  # eq (26)
    e_q: Vec3  # eq (23)
    e_wc: Vec3  # eq (24)


@njit
def desired_mu(e_p, e_v, a_ld, m_hat, c):
    """``μ_d = -k1 e_p - k2 e_v + m̂_l (p̈_ld + g e3)``, eq (35) (eq (19) with m̂_l)."""
    ag = (a_ld[0], a_ld[1], a_ld[2] + c.g)
    return v.add(v.add(v.scale(-c.k1, e_p), v.scale(-c.k2, e_v)), v.scale(m_hat, ag))


@njit
def desired_cable(mu_d, q):
    """``q_d = μ_d / |μ_d|``, eq (21). If ``μ_d`` vanishes, ``q_d`` is undefined: keep ``q``."""
    n = v.norm(mu_d)
    if n < 1e-12:
        return q
    return v.scale(1.0 / n, mu_d)


@njit
def control_force(q, w_c, a, mu_d, q_d, w_cd, dw_cd, c):
    """Control force ``u`` of eqs (17), (20), (23), (24), (26).

    ``w_cd = q_d × q̇_d`` (eq 22) and its derivative ``dw_cd`` are given by the caller.
    """
    mu = v.proj_par(q, mu_d)  # eq (20)
    qdot = v.cross(w_c, q)  # eq (1)
    # eq (17), centripetal sign corrected (module docstring)
    u_par = v.add(v.axpy(-c.m_q * c.l * v.dot(w_c, w_c), q, mu), v.scale(c.m_q, v.proj_par(q, a)))
    e_q = v.cross(q_d, q)  # eq (23)
    e_wc = v.sub(w_c, v.proj_perp(q, w_cd))  # eq (24): ω_c + S(q)² ω_cd, S(q)² = qqᵀ - I
    inner = v.add(v.add(v.scale(c.k3, e_q), v.scale(c.k4, e_wc)),
                  v.axpy(v.dot(q, w_cd), qdot, v.scale(-1.0, v.proj_perp(q, dw_cd))))
    # eq (26): m_q l S(q)(...) - m_q S(q)² a, with -S(q)² a = (I - qqᵀ) a
    u_perp = v.add(v.scale(c.m_q * c.l, v.cross(q, inner)), v.scale(c.m_q, v.proj_perp(q, a)))
    return ForceOutput(v.add(u_par, u_perp), u_par, u_perp, e_q, e_wc)


@njit
def mass_rate(a_ld, e_p, e_v, c):
    """``dm̂_l/dt = -ν (p̈_ld + g e3)·(ė_p + c1 e_p)``, eq (34)."""
    ag = (a_ld[0], a_ld[1], a_ld[2] + c.g)
    return -c.nu * v.dot(ag, v.axpy(c.c1, e_p, e_v))


@njit
def mass_update(m_hat, rate, dt, c):
    """One explicit-Euler step of eq (34) with projection onto ``[m_min, m_max]``.

    The projection stops the integration at a bound while the rate points outwards, so the
    estimate can neither become negative nor run away, and it leaves a bound as soon as the
    rate turns inwards (no wind-up). A non-finite rate is not applied.
    """
    if not math.isfinite(rate):
        return m_hat
    m = m_hat + rate * dt
    if m < c.m_min:
        return c.m_min
    if m > c.m_max:
        return c.m_max
    return m
