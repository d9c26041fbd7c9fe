"""The emulated autopilot: arming, modes, offboard attitude control, failsafe, hold, land,
touchdown and payload release, around the plant physics. Pure: state in, new state out, time
injected as integer microseconds; the MAVLink server (``sitl_plant.server.plant_server``) is a thin adapter.

Modes are PX4's custom modes (``custom_mode = main << 16 | sub << 24``) so that MAVSDK and
QGroundControl read them as they read a PX4 vehicle:

==============  ============  ==========================================================
mode            custom_mode   what the plant does
==============  ============  ==========================================================
POSCTL          3 << 16       start-up mode; on the ground: idle
AUTO.LOITER     4<<16 | 3<<24 hold the quad's position (its own controller, below)
AUTO.LAND       4<<16 | 6<<24 descend at ``land_speed_m_s`` holding x, y; touchdown; disarm
OFFBOARD        6 << 16       follow SET_ATTITUDE_TARGET (the paper's eqs 30-33)
==============  ============  ==========================================================

The realistic plant (``Consts.rc`` set, docs/plant-realistic.md) has real ground contact instead
of the stand below: ``pinned`` is then "the quad rests on its skids", takeoff/touchdown are the
skids leaving/touching the ground, and AUTO.LAND's land detector is that touchdown.

Ground of the paper's plant (which has none): before the first flight the vehicle rests on a stand —
the load on the ground at ``ground_z_m``, the quad a cable length above it, everything still —
and the physics is held. It is released when the vehicle is armed in OFFBOARD with a thrust
above half its weight; from then on the paper's equations run unchanged (its load sinks below
the ground at lift-off, as in the paper). In LAND the autopilot's land detector declares
touchdown when the load reaches the ground height while descending: the vehicle is put back
on its stand at that place and disarms ``disarm_after_land_s`` later. Physical ground contact
and a slack cable are the plant-realism issue's.

HOLD and LAND fly a velocity loop on the quad's position (PI with a tilt limit and bumpless
transfer from the current thrust), the way a real autopilot that does not know about the load
would; its attitude output goes through the same attitude loop as offboard.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from longline.base import vec as v
from longline.base.filters import Deriv3, deriv3_init
from sitl_plant.attitude import attitude_control
from sitl_plant.dynamics import PlantState, quad_position, quad_velocity, rk4_step
from sitl_plant.offboard import offboard_tick
from sitl_plant.params import AttitudeConst, PlantConst, RealConst, VehicleModeParams
from sitl_plant.payload import LOAD_MASS_FLOOR_KG, apply_mass_change
from sitl_plant.realistic import RealState, real_init_landed, real_step


def custom_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


MODE_POSCTL = custom_mode(3)
MODE_HOLD = custom_mode(4, 3)
MODE_LAND = custom_mode(4, 6)
MODE_OFFBOARD = custom_mode(6)
_IDENTITY = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)  # r_d placeholder of a rate-only setpoint

MODE_NAMES = {MODE_POSCTL: "POSCTL", MODE_HOLD: "AUTO.LOITER", MODE_LAND: "AUTO.LAND",
              MODE_OFFBOARD: "OFFBOARD"}


@dataclass(frozen=True, slots=True)
class Setpoint:
    """Offboard attitude setpoint in core frames (body FLU → world z up)."""

    quat_d: tuple  # desired attitude, or None for rate-only control
    w_d: tuple  # desired body rate [rad/s] (zero where the type_mask ignores it)
    thrust_n: float
    t_us: int  # simulation time it was received


@dataclass(frozen=True, slots=True)
class Consts:
    pc: PlantConst
    ac: AttitudeConst
    mp: VehicleModeParams
    dt_us: int  # physics step
    rc: RealConst | None = None  # the realistic plant's constants; None: the paper's plant
    wind_seed: int = 1


@dataclass(frozen=True, slots=True)
class VehicleState:
    t_us: int
    plant: PlantState
    m_l: float  # true load mass [kg]
    released_kg: float
    pinned: bool  # resting on its stand, physics held
    armed: bool
    mode: int
    sp: Setpoint | None
    rate_ff: Deriv3
    hold_p: tuple  # position target of HOLD/LAND (quad, world)
    hold_yaw: float
    vel_int: tuple  # integrator of the HOLD/LAND velocity loop [m/s^2]
    failsafe: bool
    land_at_us: int  # failsafe: switch from HOLD to LAND at this time (-1: none)
    landed_at_us: int  # touchdown time (-1: airborne or never flown)
    last_thrust_n: float
    last_tau: tuple
    real: RealState | None = None  # the realistic plant (``plant`` then stays at its start value)


def rest_state(p_l: tuple, yaw: float, l: float) -> PlantState:
    zero = (0.0, 0.0, 0.0)
    quat = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    return PlantState(p_l, zero, (0.0, 0.0, 1.0), zero, quat, zero)


def initial(c: Consts, m_l: float, p_l: tuple = (0.0, 0.0, 0.0), yaw: float = 0.0) -> VehicleState:
    p_l = (p_l[0], p_l[1], c.mp.ground_z_m)
    s = rest_state(p_l, yaw, c.pc.l)
    zero = (0.0, 0.0, 0.0)
    real = None if c.rc is None else real_init_landed(p_l, m_l, c.rc, yaw, c.wind_seed)
    st = VehicleState(0, s, m_l, 0.0, True, False, MODE_POSCTL, None, deriv3_init(zero),
                      quad_position(s, c.pc), yaw, zero, False, -1, -1, 0.0, zero, real)
    return st if real is None else replace(st, hold_p=real.p_q)


def quad_pv(st: VehicleState, c: Consts) -> tuple[tuple, tuple]:
    """The quad's true position and velocity (world) on either plant."""
    if st.real is not None:
        return st.real.p_q, st.real.v_q
    return quad_position(st.plant, c.pc), quad_velocity(st.plant, c.pc)


def yaw_of(s: PlantState) -> float:
    r = v.quat_to_mat(s.quat)
    return math.atan2(r[3], r[0])


def weight_n(st: VehicleState, c: Consts) -> float:
    return (st.m_l + c.pc.m_q) * c.pc.g


# ---------------------------------------------------------------- commands (return st, ok, why)

def arm(st: VehicleState, on: bool, force: bool = False) -> tuple[VehicleState, bool, str]:
    if on:
        if st.armed:
            return st, True, "already armed"
        if not st.pinned and not force:
            return st, False, "arming denied: not on the ground"
        # a new flight: the last touchdown no longer counts for the auto-disarm
        return replace(st, armed=True, landed_at_us=-1), True, "armed"
    if not st.armed:
        return st, True, "already disarmed"
    if not st.pinned and not force:
        return st, False, "disarming denied: in the air (use force)"
    return replace(st, armed=False), True, "disarmed"


def set_mode(st: VehicleState, mode: int, c: Consts) -> tuple[VehicleState, bool, str]:
    if mode not in MODE_NAMES:
        return st, False, f"mode {mode:#x} not supported"
    if mode == st.mode:
        return st, True, MODE_NAMES[mode]
    if mode == MODE_OFFBOARD and (st.sp is None or st.t_us - st.sp.t_us > c.mp.offboard_loss_timeout_s * 1e6):
        return st, False, "offboard denied: no setpoint stream"
    return enter(st, mode, c), True, MODE_NAMES[mode]


def enter(st: VehicleState, mode: int, c: Consts, failsafe: bool = False) -> VehicleState:
    """Switch mode; HOLD/LAND start from the current position, heading and thrust (bumpless)."""
    s = st.plant if st.real is None else st.real
    f = st.last_thrust_n if st.armed and not st.pinned else c.pc.m_q * c.pc.g
    vel_int = (0.0, 0.0, f / c.pc.m_q - c.pc.g)
    land_at = st.t_us + int(c.mp.failsafe_hold_s * 1e6) if failsafe and mode == MODE_HOLD else -1
    return replace(st, mode=mode, hold_p=quad_pv(st, c)[0], hold_yaw=yaw_of(s),
                   vel_int=vel_int, failsafe=failsafe, land_at_us=land_at)


def land(st: VehicleState, c: Consts) -> tuple[VehicleState, bool, str]:
    if not st.armed:
        return st, False, "land denied: disarmed"
    return (st if st.mode == MODE_LAND else enter(st, MODE_LAND, c)), True, "landing"


def release(st: VehicleState, c: Consts, amount_kg: float | None = None) -> tuple[VehicleState, bool, str]:
    """DO_GRIPPER release: the true load mass drops by ``amount_kg`` (default: the configured
    ``gripper_release_kg``; 0 means the whole load)."""
    if st.m_l <= LOAD_MASS_FLOOR_KG:
        return st, False, "release denied: no load left"
    amount = c.mp.gripper_release_kg if amount_kg is None or amount_kg <= 0.0 else amount_kg
    if amount <= 0.0 or amount >= st.m_l:
        amount = st.m_l
    return (replace(st, m_l=apply_mass_change(st.m_l, -amount), released_kg=st.released_kg + amount), True,
            f"released {amount:.3f} kg")


def set_setpoint(st: VehicleState, sp: Setpoint) -> VehicleState:
    return replace(st, sp=sp)


# ---------------------------------------------------------------- the HOLD/LAND controller

def _hold_land_control(st: VehicleState, c: Consts, dt: float):
    """Velocity PI loop on the quad (does not know the load) → thrust and moment."""
    s, mp, pc = (st.plant if st.real is None else st.real), c.mp, c.pc
    p, vq = quad_pv(st, c)
    kp = mp.hold_pos_gain
    if st.mode == MODE_LAND:
        v_d = (kp * (st.hold_p[0] - p[0]), kp * (st.hold_p[1] - p[1]), -mp.land_speed_m_s)
    else:
        v_d = v.scale(kp, v.sub(st.hold_p, p))
    v_d = tuple(max(-1.0, min(1.0, x)) for x in v_d)
    e = v.sub(v_d, vq)
    lim = 2.0 * pc.g
    vel_int = tuple(max(-lim, min(lim, x)) for x in v.axpy(mp.hold_int_gain * dt, e, st.vel_int))
    a_cmd = v.axpy(mp.hold_vel_gain, e, vel_int)
    fz = max(0.1 * pc.g, a_cmd[2] + pc.g)
    fh = math.hypot(a_cmd[0], a_cmd[1])
    fh_max = fz * math.tan(math.radians(mp.max_tilt_deg))
    k = 1.0 if fh <= fh_max else fh_max / fh
    force = v.scale(pc.m_q, (k * a_cmd[0], k * a_cmd[1], fz))
    b3 = v.normalize(force)
    r_d = v.rotation_from_z_heading(b3, (math.cos(st.hold_yaw), math.sin(st.hold_yaw), 0.0))
    r = v.quat_to_mat(s.quat)
    f = max(0.0, min(mp.max_thrust_n, v.dot(force, v.mat_col(r, 2))))
    zero = (0.0, 0.0, 0.0)
    tau = attitude_control(r, s.w_q, r_d, zero, zero, c.ac).tau
    return f, tau, vel_int


# ---------------------------------------------------------------- one physics step

def step(st: VehicleState, c: Consts) -> tuple[VehicleState, list[str]]:
    """Advance one physics step; returns the new state and the events it produced."""
    events: list[str] = []
    dt = c.dt_us * 1e-6
    mp = c.mp
    # failsafe: offboard setpoints lost
    if st.armed and st.mode == MODE_OFFBOARD and not st.pinned and (
            st.sp is None or st.t_us - st.sp.t_us > mp.offboard_loss_timeout_s * 1e6):
        st = enter(st, MODE_HOLD, c, failsafe=True)
        events.append(f"failsafe: offboard lost, hold {mp.failsafe_hold_s:g} s then land")
    if st.failsafe and st.mode == MODE_HOLD and 0 <= st.land_at_us <= st.t_us:
        st = enter(st, MODE_LAND, c, failsafe=True)
        events.append("failsafe: landing")
    s = st.plant if st.real is None else st.real
    rate_ff = st.rate_ff
    vel_int = st.vel_int
    zero = (0.0, 0.0, 0.0)
    f, tau = 0.0, zero
    if st.armed and st.mode == MODE_OFFBOARD and st.sp is not None:
        sp = st.sp
        tracking = sp.quat_d is not None
        r_d = v.quat_to_mat(sp.quat_d) if tracking else _IDENTITY
        rate_ff, att, f = offboard_tick(rate_ff, v.quat_to_mat(s.quat), s.w_q, r_d, sp.w_d, sp.thrust_n,
                                        dt, c.ac, tracking)
        tau = att.tau
    elif st.armed and not st.pinned and st.mode in (MODE_HOLD, MODE_LAND, MODE_POSCTL):
        f, tau, vel_int = _hold_land_control(st, c, dt)
    if c.rc is not None:
        return _step_real(st, c, f, tau, rate_ff, vel_int, events)
    pinned = st.pinned
    landed_at = st.landed_at_us
    if pinned and st.armed and st.mode == MODE_OFFBOARD and f > 0.5 * weight_n(st, c):
        pinned = False
        landed_at = -1
        events.append("takeoff")
    if not pinned:
        s = rk4_step(s, f, tau, st.m_l, dt, c.pc)
        if st.mode == MODE_LAND and s.p_l[2] <= mp.ground_z_m + 0.01 and s.v_l[2] <= 0.0:
            pinned = True
            landed_at = st.t_us + c.dt_us
            s = rest_state((s.p_l[0], s.p_l[1], mp.ground_z_m), yaw_of(s), c.pc.l)
            events.append("touchdown")
    armed = st.armed
    if (pinned and armed and landed_at >= 0 and st.mode == MODE_LAND
            and st.t_us + c.dt_us - landed_at >= mp.disarm_after_land_s * 1e6):
        armed = False
        events.append("disarmed after landing")
    return replace(st, t_us=st.t_us + c.dt_us, plant=s, pinned=pinned, armed=armed,
                   rate_ff=rate_ff, vel_int=vel_int, landed_at_us=landed_at,
                   last_thrust_n=f, last_tau=tau), events


def _step_real(st: VehicleState, c: Consts, f: float, tau: tuple, rate_ff, vel_int,
               events: list[str]) -> tuple[VehicleState, list[str]]:
    """The realistic plant's physics step: real ground contact instead of the stand. ``pinned``
    means "the quad rests on its skids" (the land detector); disarmed, the rotors get no command."""
    if not st.armed:
        f, tau = 0.0, (0.0, 0.0, 0.0)
    real = real_step(st.real, f, tau, st.m_l, c.dt_us * 1e-6, c.rc)
    pinned = real.quad_on_ground > 0.5
    landed_at = st.landed_at_us
    if st.pinned and not pinned:
        landed_at = -1
        events.append("takeoff")
    elif pinned and not st.pinned:
        landed_at = st.t_us + c.dt_us
        events.append("touchdown")
    armed = st.armed
    if (pinned and armed and landed_at >= 0 and st.mode == MODE_LAND
            and st.t_us + c.dt_us - landed_at >= c.mp.disarm_after_land_s * 1e6):
        armed = False
        events.append("disarmed after landing")
    return replace(st, t_us=st.t_us + c.dt_us, real=real, pinned=pinned, armed=armed, rate_ff=rate_ff,
                   vel_int=vel_int, landed_at_us=landed_at, last_thrust_n=f, last_tau=tau), events


def warm_up(c: Consts) -> None:
    """Run every control path once on a scratch vehicle so that the compiled core is loaded
    (or compiled) before a server starts its clock."""
    st = initial(c, 0.05)
    st, _, _ = arm(st, True)
    for quat in ((1.0, 0.0, 0.0, 0.0), None):
        st = set_setpoint(st, Setpoint(quat, (0.0, 0.0, 0.0), 2.0 * weight_n(st, c), st.t_us))
        st, _, _ = set_mode(st, MODE_OFFBOARD, c)
        for _ in range(3):
            st, _ = step(st, c)
    for mode in (MODE_HOLD, MODE_LAND):
        st = enter(st, mode, c)
        st, _ = step(st, c)
