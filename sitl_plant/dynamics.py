"""Physics of a quadrotor carrying a point-mass load on a massless, rigid (always taut) cable.

Paper frames (DESIGN.md): world NWU (x north, y west, z up), gravity ``-g e3``; the body z axis is
the thrust axis; ``q`` is the unit cable direction from the load to the quad, so
``p_q = p_l + l q``. Inputs: thrust ``f`` [N] along body z and moment ``tau`` [N m] (body).

Equations implemented (explicit form of eqs (5)-(7), (11)-(12)). Write ``a = p̈_l + g e3`` and
``u = R e3 f``. Eliminating the cable tension ``T`` from the load (``m_l a = T q``) and the quad
(``m_q (p̈_q + g e3) = u - T q``) with ``q̈ = ω̇_c × q - |ω_c|² q`` gives

- ``m_T a = (q·u + m_q l |q̇|²) q``       — eq (11) solved for p̈_l (``|q̇| = |ω_c|``),
- ``ω̇_c = (q × u) / (m_q l)``             — eq (12) with ``S(q) a = 0`` (a is parallel to q),
- ``q̇ = ω_c × q``, ``Ṙ = R S(ω_q)``       — eqs (1), (2) (R kept as a unit quaternion),
- ``J ω̇_q = τ - ω_q × J ω_q``             — eq (7), J diagonal (Table 2).

The tension is ``T = m_l q·a``. Integration is classic RK4 at a fixed step; after each step
``q`` and the attitude quaternion are renormalised and ``ω_c`` is projected onto the plane normal
to ``q`` (the constraint ``q·ω_c = 0``), so ``|q| = 1`` and ``R ∈ SO(3)`` hold to round-off.
"""

from __future__ import annotations

from typing import NamedTuple

from longline.base import vec as v
from longline.base.jit import njit
from longline.base.vec import Quat, Vec3


class PlantState(NamedTuple):
    """Continuous state of the plant; world frame z up unless marked body."""

    p_l: Vec3  # load position [m]
    v_l: Vec3  # load velocity [m/s]
    q: Vec3  # unit cable direction, load -> quad
    w_c: Vec3  # cable angular velocity [rad/s], normal to q
    quat: Quat  # attitude, body -> world, (w, x, y, z)
    w_q: Vec3  # quad angular velocity in the body frame [rad/s]


@njit
def load_accel_plus_g(s, f, m_l, c):
    """``a = p̈_l + g e3`` for thrust ``f``: the explicit eq (11)."""
    u = v.scale(f, v.mat_col(v.quat_to_mat(s.quat), 2))
    m_t = m_l + c.m_q
    return v.scale((v.dot(s.q, u) + c.m_q * c.l * v.dot(s.w_c, s.w_c)) / m_t, s.q)


@njit
def derivative(s, f, tau, m_l, c):
    """Time derivative of the plant state (eqs 1, 2, 7, 11, 12). Returns a ``PlantState``."""
    r = v.quat_to_mat(s.quat)
    u = v.scale(f, v.mat_col(r, 2))
    m_t = m_l + c.m_q
    qdot = v.cross(s.w_c, s.q)
    a = v.scale((v.dot(s.q, u) + c.m_q * c.l * v.dot(qdot, qdot)) / m_t, s.q)
    dv_l = (a[0], a[1], a[2] - c.g)
    dw_c = v.scale(1.0 / (c.m_q * c.l), v.cross(s.q, u))
    w = s.w_q
    jw = (c.jx * w[0], c.jy * w[1], c.jz * w[2])
    gyro = v.cross(w, jw)
    dw_q = ((tau[0] - gyro[0]) / c.jx, (tau[1] - gyro[1]) / c.jy, (tau[2] - gyro[2]) / c.jz)
    return PlantState(s.v_l, dv_l, qdot, dw_c, v.quat_rate(s.quat, w), dw_q)


@njit
def _q4axpy(k, a, b):
    return (k * a[0] + b[0], k * a[1] + b[1], k * a[2] + b[2], k * a[3] + b[3])


@njit
def _axpy_state(h, k, s):
    """``s + h k`` field by field."""
    return PlantState(v.axpy(h, k.p_l, s.p_l), v.axpy(h, k.v_l, s.v_l), v.axpy(h, k.q, s.q),
                      v.axpy(h, k.w_c, s.w_c), _q4axpy(h, k.quat, s.quat), v.axpy(h, k.w_q, s.w_q))


@njit
def rk4_step(s, f, tau, m_l, dt, c):
    """One RK4 step of length ``dt`` [s] with inputs held, then the manifold projections."""
    k1 = derivative(s, f, tau, m_l, c)
    k2 = derivative(_axpy_state(0.5 * dt, k1, s), f, tau, m_l, c)
    k3 = derivative(_axpy_state(0.5 * dt, k2, s), f, tau, m_l, c)
    k4 = derivative(_axpy_state(dt, k3, s), f, tau, m_l, c)
    h = dt / 6.0
    n = _axpy_state(h, k1, s)
    n = _axpy_state(2.0 * h, k2, n)
    n = _axpy_state(2.0 * h, k3, n)
    n = _axpy_state(h, k4, n)
    q = v.normalize(n.q)
    return PlantState(n.p_l, n.v_l, q, v.proj_perp(q, n.w_c), v.quat_normalize(n.quat), n.w_q)


@njit
def quad_position(s, c):
    """``p_q = p_l + l q``."""
    return v.axpy(c.l, s.q, s.p_l)


@njit
def quad_velocity(s, c):
    """``ṗ_q = ṗ_l + l q̇``."""
    return v.axpy(c.l, v.cross(s.w_c, s.q), s.v_l)


@njit
def tension(s, f, m_l, c):
    """Cable tension ``T = m_l q·a`` [N] (may be negative: this paper model's cable never goes slack)."""
    return m_l * v.dot(s.q, load_accel_plus_g(s, f, m_l, c))


def energy(s: PlantState, m_l: float, c) -> float:
    """Total mechanical energy, eqs (3)-(4) [J]."""
    vq = quad_velocity(s, c)
    w = s.w_q
    rot = 0.5 * (c.jx * w[0] ** 2 + c.jy * w[1] ** 2 + c.jz * w[2] ** 2)
    kin = 0.5 * m_l * v.dot(s.v_l, s.v_l) + 0.5 * c.m_q * v.dot(vq, vq) + rot
    pot = m_l * c.g * s.p_l[2] + c.m_q * c.g * quad_position(s, c)[2]
    return kin + pot
