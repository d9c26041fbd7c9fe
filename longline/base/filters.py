"""Filtered finite differences: how the core obtains the time derivatives the paper assumes.

The controller needs derivatives of signals it computes itself (q̇_d for eq 22, ω̇_cd for eq 26,
Ṙ_d for eq 29, ω̇_qd for eq 33) and the measured load acceleration ``a`` (eqs 17, 26). None has
a closed form that avoids differentiating measured data (q̈_d would need the load's jerk), so
each is a backward finite difference passed through a first-order low-pass filter:

    d_k = d_{k-1} + α ((x_k - x_{k-1}) / dt - d_{k-1}),   α = 1 - exp(-dt / τ)

i.e. the "dirty derivative" s / (τ s + 1) discretised so that a ramp's slope is reproduced
exactly in steady state. ``τ = 0`` gives the raw finite difference. For rotations the finite
difference is taken on the group: ω = log(R_{k-1}ᵀ R_k) / dt, which is ``S⁻¹(R_dᵀ Ṙ_d)`` of eq (29).
States are immutable tuples; each step returns the new state.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from longline.base import vec as v
from longline.base.jit import njit
from longline.base.vec import Quat, Vec3


class Deriv3(NamedTuple):
    """State of a filtered derivative of a 3-vector."""

    x_prev: Vec3
    d: Vec3


class RotRate(NamedTuple):
    """State of a filtered body-rate estimate of a rotation given as a quaternion."""

    quat_prev: Quat
    w: Vec3


@njit
def lowpass_alpha(dt, tau):
    """Blend factor of the exact discretisation of a first-order low-pass."""
    if tau <= 0.0:
        return 1.0
    return 1.0 - math.exp(-dt / tau)


@njit
def deriv3_init(x):
    return Deriv3(x, (0.0, 0.0, 0.0))


@njit
def deriv3_step(st, x, dt, tau):
    """New state after sample ``x`` taken ``dt`` seconds after the previous one; ``st.d`` is ẋ."""
    raw = v.scale(1.0 / dt, v.sub(x, st.x_prev))
    d = v.axpy(lowpass_alpha(dt, tau), v.sub(raw, st.d), st.d)
    return Deriv3(x, d)


@njit
def quat_log_rate(q0, q1, dt):
    """Body angular velocity that carries ``q0`` to ``q1`` in ``dt``: log(R0ᵀ R1)/dt."""
    c = (q0[0], -q0[1], -q0[2], -q0[3])
    d = v.quat_mul(c, q1)
    if d[0] < 0.0:
        d = (-d[0], -d[1], -d[2], -d[3])
    s = math.sqrt(d[1] * d[1] + d[2] * d[2] + d[3] * d[3])
    if s < 1e-12:
        k = 2.0 / dt
    else:
        k = 2.0 * math.atan2(s, d[0]) / (s * dt)
    return (k * d[1], k * d[2], k * d[3])


@njit
def rotrate_init(quat):
    return RotRate(quat, (0.0, 0.0, 0.0))


@njit
def rotrate_step(st, quat, dt, tau):
    """New state after the rotation sample ``quat``; ``st.w`` is ``S⁻¹(Rᵀ Ṙ)`` (body frame)."""
    raw = quat_log_rate(st.quat_prev, quat, dt)
    w = v.axpy(lowpass_alpha(dt, tau), v.sub(raw, st.w), st.w)
    return RotRate(quat, w)
