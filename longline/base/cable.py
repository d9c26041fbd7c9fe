"""The cable's state from the two bodies' positions and velocities, and eq (12) carried forward.

Pure and compiled (``longline.base.jit.njit``) like every core; used by the companion (its
measurement from the autopilot's and the load tracker's reports, ``companion.node.flight``) and
by the realistic plant (``sitl_plant.realistic.measurement_of``), so both read a cable the same way.

Definitions of the paper model: ``p_q = p_l + l q`` and ``q̇ = ω_c × q`` with ``ω_c ⊥ q``
(eqs 1, 5), so ``q = d / |d|`` and ``ω_c = q × ḋ / |d|`` for ``d = p_q - p_l`` — with the measured
``|d|`` in place of ``l`` (a slack or stretched real cable).
"""

from __future__ import annotations

from longline.base import vec as v
from longline.base.jit import njit

#: Below this body separation the cable direction is undefined (the bodies coincide).
CABLE_MIN_SEPARATION_M = 1e-6

_UP = (0.0, 0.0, 1.0)
_ZERO3 = (0.0, 0.0, 0.0)


@njit
def cable_state(p_l, v_l, p_q, v_q):
    """``(ok, q, w_c)`` from the load's and the quad's positions [m] and velocities [m/s] (world).

    ``q = (p_q - p_l)/|p_q - p_l|`` (unit, load → quad), ``w_c = q × (v_q - v_l)/|p_q - p_l|``
    [rad/s] (normal to q). ``ok`` is False, with ``q = e3`` and ``w_c = 0``, when the bodies are
    closer than ``CABLE_MIN_SEPARATION_M``."""
    d = v.sub(p_q, p_l)
    n = v.norm(d)
    if n < CABLE_MIN_SEPARATION_M:
        return False, _UP, _ZERO3
    q = v.scale(1.0 / n, d)
    w_c = v.scale(1.0 / n, v.cross(q, v.sub(v_q, v_l)))
    return True, q, w_c


@njit
def cable_propagate(q, w_c, b3, thrust_n, m_q_kg, l_m, h_s):
    """One explicit Euler step of length ``h_s`` [s] of eqs (1) and (12):
    ``ω̇_c = q × u / (m_q l)`` with ``u = f b3`` (``b3 = R e3``, the thrust axis, world), then
    ``q̇ = ω_c × q``; ``ω_c`` is kept normal to ``q`` and ``q`` unit. Returns ``(q, w_c)``."""
    k = 1.0 / (m_q_kg * l_m)
    w = v.proj_perp(q, v.axpy(h_s * k * thrust_n, v.cross(q, b3), w_c))
    q = v.normalize(v.axpy(h_s, v.cross(w, q), q))
    return q, w


@njit
def cable_propagate_to(q, w_c, t_us, t_end_us, b3, thrust_n, m_q_kg, l_m, max_step_us):
    """``cable_propagate`` from ``t_us`` to ``t_end_us`` (integer µs) in steps of at most
    ``max_step_us``, inputs held; returns ``(q, w_c, t_us)`` (``t_us == t_end_us`` unless it
    started later)."""
    while t_us < t_end_us:
        step_us = min(max_step_us, t_end_us - t_us)
        q, w_c = cable_propagate(q, w_c, b3, thrust_n, m_q_kg, l_m, step_us / 1e6)
        t_us += step_us
    return q, w_c, t_us
