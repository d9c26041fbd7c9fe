"""The autopilot's inner attitude loop: geometric tracking on SO(3), eqs (30), (31), (33).

Runs inside the plant's autopilot emulation at the physics rate. Its setpoint is what a
companion sends over MAVLink (SET_ATTITUDE_TARGET): the desired attitude R_d (a quaternion),
the desired body rate ω_qd (eq 29, computed by the companion) and the thrust. The angular
acceleration feed-forward ω̇_qd of eq (33) is not on the wire: the autopilot obtains it by a
filtered finite difference of the received ω_qd (``longline.base.filters``, time constant
``AutopilotParams.rate_ff_tau_s``).
"""

from __future__ import annotations

from typing import NamedTuple

from longline.base import vec as v
from longline.base.jit import njit
from longline.base.vec import Vec3


class AttitudeOutput(NamedTuple):
    tau: Vec3  # moment [N m], body
    e_r: Vec3  # eq (30)
    e_w: Vec3  # eq (31) [rad/s]


@njit
def attitude_control(r, w_q, r_d, w_qd, dw_qd, c):
    """Moment of eq (33) for attitude ``r`` (matrix), body rate ``w_q`` and setpoint.

    ``τ = -k_R e_R - k_w e_ω + ω × Jω - J(S(ω) Rᵀ R_d ω_d - Rᵀ R_d ω̇_d)`` with
    ``k_R = k5/ε²``, ``k_w = k6/ε`` (``c`` is an ``AttitudeConst``).
    """
    rtrd = v.mat_t_mul(r, r_d)  # Rᵀ R_d
    e_r = v.vee_skew_part(v.mat_t_mul(r_d, r))  # S⁻¹(½(R_dᵀR - RᵀR_d)): eq (30)
    w_d_body = v.mat_vec(rtrd, w_qd)  # Rᵀ R_d ω_d
    e_w = v.sub(w_q, w_d_body)  # eq (31)
    jw = (c.jx * w_q[0], c.jy * w_q[1], c.jz * w_q[2])
    ff = v.sub(v.cross(w_q, w_d_body), v.mat_vec(rtrd, dw_qd))
    jff = (c.jx * ff[0], c.jy * ff[1], c.jz * ff[2])
    tau = v.sub(v.add(v.add(v.scale(-c.k_r, e_r), v.scale(-c.k_w, e_w)), v.cross(w_q, jw)), jff)
    return AttitudeOutput(tau, e_r, e_w)


@njit
def rate_control(w_q, w_d, dw_d, c):
    """Body-rate loop for rate-only setpoints (SET_ATTITUDE_TARGET ignoring the attitude):
    eq (33) without the attitude term, ``τ = -k_w (ω - ω_d) + ω × Jω + J ω̇_d``."""
    jw = (c.jx * w_q[0], c.jy * w_q[1], c.jz * w_q[2])
    jdw = (c.jx * dw_d[0], c.jy * dw_d[1], c.jz * dw_d[2])
    return v.add(v.add(v.scale(-c.k_w, v.sub(w_q, w_d)), v.cross(w_q, jw)), jdw)
