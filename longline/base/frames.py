"""The one module that converts between the core's frames and the MAVLink wire's.

Core (the paper's): world NWU — x north (forward), y west (left), z up; body x forward, y left,
z along the thrust (FLU body). Wire (MAVLink): world NED, body FRD. With ``D = diag(1, -1, -1)``
(a rotation by π about x, so ``D = Dᵀ = D⁻¹``)::

    p_ned = D p,   v_ned = D v,   R_ned_frd = D R D,   ω_frd = D ω

In quaternions ``(w, x, y, z)`` the conjugation by that half-turn about x is
``(w, x, y, z) -> (w, x, -y, -z)``. Every map here is its own inverse. Geodetic positions use a
local flat-earth (equirectangular) approximation about a configured origin, adequate for the
few-kilometre fields of a SITL flight.
"""

from __future__ import annotations

import math

from longline.base.vec import Quat, Vec3

def ned_from_world(v: Vec3) -> Vec3:
    """Position, velocity or acceleration: core world (z up) → NED. Its own inverse."""
    return (v[0], -v[1], -v[2])


world_from_ned = ned_from_world


def frd_from_flu(w: Vec3) -> Vec3:
    """Body vector (angular velocity, moment): FLU → FRD. Its own inverse."""
    return (w[0], -w[1], -w[2])


flu_from_frd = frd_from_flu


def quat_ned_frd_from_world_flu(q: Quat) -> Quat:
    """Attitude quaternion body → world: core (FLU → z-up world) → wire (FRD → NED)."""
    return (q[0], q[1], -q[2], -q[3])


quat_world_flu_from_ned_frd = quat_ned_frd_from_world_flu


def euler_from_quat(q: Quat) -> tuple[float, float, float]:
    """Roll, pitch, yaw [rad] (Z-Y-X, aerospace) of a body → NED quaternion ``(w, x, y, z)``."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def quat_from_euler(roll: float, pitch: float, yaw: float) -> Quat:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


