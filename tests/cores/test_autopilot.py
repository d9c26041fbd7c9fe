"""The emulated autopilot (``sitl_plant/autopilot.py``) as pure state transitions: arming, modes,
offboard, the offboard-loss failsafe (hold, then land), landing, touchdown, auto-disarm and
payload release. No sockets, no processes: state in, new state out, time in integer µs."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from sitl_plant import autopilot as ap
from sitl_plant.params import AutopilotParams, VehicleModeParams, VehicleParams, attitude_const, plant_const

LEVEL = (1.0, 0.0, 0.0, 0.0)
ZERO = (0.0, 0.0, 0.0)
DT_US = 1000


def consts(**modes) -> ap.Consts:
    vp = VehicleParams()
    return ap.Consts(plant_const(vp), attitude_const(AutopilotParams(), vp), VehicleModeParams(**modes), DT_US)


def hover_n(st: ap.VehicleState, c: ap.Consts) -> float:
    return ap.weight_n(st, c)


def feed(st: ap.VehicleState, thrust_n: float) -> ap.VehicleState:
    return ap.set_setpoint(st, ap.Setpoint(LEVEL, ZERO, thrust_n, st.t_us))


def run(st: ap.VehicleState, c: ap.Consts, n: int, thrust_n: float | None = None) -> tuple[ap.VehicleState, list[str]]:
    """``n`` steps; with ``thrust_n`` a fresh level setpoint before each one (an offboard stream)."""
    events: list[str] = []
    for _ in range(n):
        if thrust_n is not None:
            st = feed(st, thrust_n)
        st, ev = ap.step(st, c)
        events += ev
    return st, events


def airborne(c: ap.Consts, climb_steps: int = 500) -> ap.VehicleState:
    """Armed in OFFBOARD and off the stand, climbing gently."""
    st = ap.initial(c, 0.085)
    st, ok, _ = ap.arm(st, True)
    assert ok
    st = feed(st, 1.1 * hover_n(st, c))
    st, ok, why = ap.set_mode(st, ap.MODE_OFFBOARD, c)
    assert ok, why
    st, ev = run(st, c, climb_steps, 1.1 * hover_n(st, c))
    assert "takeoff" in ev and not st.pinned
    return st


# ------------------------------------------------------------------------------ start-up and arming

def test_initial_state_rests_on_the_stand_disarmed_in_posctl():
    c = consts()
    st = ap.initial(c, 0.085, (1.0, 2.0, 5.0), yaw=0.3)
    assert st.t_us == 0 and st.pinned and not st.armed and st.mode == ap.MODE_POSCTL
    assert st.plant.p_l == (1.0, 2.0, c.mp.ground_z_m)  # the load on the ground, whatever z was given
    assert st.sp is None and st.landed_at_us == -1 and not st.failsafe
    assert ap.yaw_of(st.plant) == pytest.approx(0.3)
    p_q, v_q = ap.quad_pv(st, c)
    assert p_q[2] == pytest.approx(c.mp.ground_z_m + c.pc.l) and v_q == pytest.approx(ZERO)


def test_the_physics_is_held_on_the_stand_until_armed_offboard_thrust_lifts():
    c = consts()
    st0 = ap.initial(c, 0.085)
    st, ev = run(st0, c, 200)
    assert ev == [] and st.plant == st0.plant and st.t_us == 200 * DT_US
    st, _, _ = ap.arm(st, True)
    st = feed(st, 0.4 * hover_n(st, c))
    st, ok, _ = ap.set_mode(st, ap.MODE_OFFBOARD, c)
    assert ok
    st, ev = run(st, c, 100, 0.4 * hover_n(st, c))  # below half the weight: stays on the stand
    assert "takeoff" not in ev and st.pinned and st.plant == st0.plant
    st, ev = run(st, c, 1, 0.6 * hover_n(st, c))
    assert ev == ["takeoff"] and not st.pinned


def test_arming_and_disarming_rules():
    c = consts()
    st = ap.initial(c, 0.085)
    same, ok, why = ap.arm(st, False)
    assert ok and same is st and why == "already disarmed"
    st, ok, why = ap.arm(st, True)
    assert ok and st.armed and why == "armed"
    again, ok, why = ap.arm(st, True)
    assert ok and again is st and why == "already armed"
    st, ok, _ = ap.arm(st, False)
    assert ok and not st.armed
    flying = airborne(c)
    denied, ok, why = ap.arm(flying, False)
    assert not ok and denied is flying and "in the air" in why
    forced, ok, _ = ap.arm(flying, False, force=True)
    assert ok and not forced.armed
    up = replace(ap.initial(c, 0.085), pinned=False)
    denied, ok, why = ap.arm(up, True)
    assert not ok and not denied.armed and "not on the ground" in why


def test_arming_clears_the_last_touchdown():
    c = consts()
    st = replace(ap.initial(c, 0.085), landed_at_us=12345)
    st, ok, _ = ap.arm(st, True)
    assert ok and st.landed_at_us == -1


# ------------------------------------------------------------------------------ modes

def test_modes_known_unknown_and_offboard_needs_a_fresh_setpoint():
    c = consts()
    st = ap.initial(c, 0.085)
    same, ok, why = ap.set_mode(st, ap.custom_mode(2), c)
    assert not ok and same is st and "not supported" in why
    same, ok, why = ap.set_mode(st, ap.MODE_POSCTL, c)
    assert ok and same is st and why == "POSCTL"
    denied, ok, why = ap.set_mode(st, ap.MODE_OFFBOARD, c)
    assert not ok and denied.mode == ap.MODE_POSCTL and "no setpoint" in why
    st = feed(st, 1.0)
    st, _ = run(st, c, int(c.mp.offboard_loss_timeout_s * 1e6 / DT_US) + 1)  # the setpoint goes stale
    denied, ok, _ = ap.set_mode(st, ap.MODE_OFFBOARD, c)
    assert not ok
    st = feed(st, 1.0)
    st, ok, why = ap.set_mode(st, ap.MODE_OFFBOARD, c)
    assert ok and st.mode == ap.MODE_OFFBOARD and why == "OFFBOARD"
    st, ok, _ = ap.set_mode(st, ap.MODE_HOLD, c)
    assert ok and st.mode == ap.MODE_HOLD and not st.failsafe and st.land_at_us == -1


def test_custom_modes_are_px4s():
    assert ap.MODE_POSCTL == 3 << 16 and ap.MODE_OFFBOARD == 6 << 16
    assert ap.MODE_HOLD == 4 << 16 | 3 << 24 and ap.MODE_LAND == 4 << 16 | 6 << 24
    assert set(ap.MODE_NAMES) == {ap.MODE_POSCTL, ap.MODE_HOLD, ap.MODE_LAND, ap.MODE_OFFBOARD}


def test_hold_starts_from_where_the_quad_is():
    c = consts()
    st = airborne(c)
    held = ap.enter(st, ap.MODE_HOLD, c)
    assert held.hold_p == pytest.approx(ap.quad_pv(st, c)[0])
    assert held.hold_yaw == pytest.approx(ap.yaw_of(st.plant))
    # bumpless: the integrator starts at the acceleration the current thrust gives
    assert held.vel_int[2] == pytest.approx(st.last_thrust_n / c.pc.m_q - c.pc.g)


# ------------------------------------------------------------------------------ failsafe, land, disarm

def test_offboard_loss_failsafe_holds_then_lands_touches_down_and_disarms():
    c = consts(offboard_loss_timeout_s=0.2, failsafe_hold_s=0.5, disarm_after_land_s=0.3)
    st = airborne(c)
    t_last_sp = st.sp.t_us
    st, ev = run(st, c, int(0.2e6 / DT_US) + 2)  # no more setpoints
    assert any(e.startswith("failsafe: offboard lost") for e in ev), ev
    assert st.mode == ap.MODE_HOLD and st.failsafe and st.armed
    assert st.land_at_us == pytest.approx(t_last_sp + 0.2e6 + 0.5e6, abs=3 * DT_US)
    st, ev = run(st, c, int(0.5e6 / DT_US) + 2)
    assert "failsafe: landing" in ev and st.mode == ap.MODE_LAND
    ev_all: list[str] = []
    for _ in range(200_000):
        st, ev = ap.step(st, c)
        ev_all += ev
        if not st.armed:
            break
    assert ev_all.count("touchdown") == 1 and ev_all[-1] == "disarmed after landing", ev_all
    assert st.pinned and not st.armed and st.landed_at_us > 0
    assert st.t_us - st.landed_at_us == pytest.approx(0.3e6, abs=DT_US)
    assert st.plant.p_l[2] == c.mp.ground_z_m  # back on its stand, the load on the ground


def test_land_is_denied_disarmed_and_idempotent_when_landing():
    c = consts()
    st = ap.initial(c, 0.085)
    same, ok, why = ap.land(st, c)
    assert not ok and same is st and "disarmed" in why
    st = airborne(c)
    landing, ok, _ = ap.land(st, c)
    assert ok and landing.mode == ap.MODE_LAND and not landing.failsafe
    again, ok, _ = ap.land(landing, c)
    assert ok and again is landing


def test_land_descends_at_the_land_speed():
    c = consts(land_speed_m_s=0.3)
    st = airborne(c, climb_steps=3000)  # climbing at ~3 m/s: LAND first stops the climb
    st, _, _ = ap.land(st, c)
    st, ev = run(st, c, 8000)  # the PI velocity loop settles (it overshoots to ~0.4 m/s first)
    z0 = ap.quad_pv(st, c)[0][2]
    st, ev2 = run(st, c, 1000)
    assert "touchdown" not in ev + ev2 and st.mode == ap.MODE_LAND
    assert z0 - ap.quad_pv(st, c)[0][2] == pytest.approx(0.3, rel=0.1)  # metres in 1 s


# ------------------------------------------------------------------------------ payload release

def test_release_of_a_part_then_the_rest_then_nothing_left():
    c = consts(gripper_release_kg=0.03)
    st = ap.initial(c, 0.085)
    st, ok, why = ap.release(st, c)
    assert ok and st.m_l == pytest.approx(0.055) and st.released_kg == pytest.approx(0.03) and "0.030" in why
    st, ok, _ = ap.release(st, c, 0.01)
    assert ok and st.m_l == pytest.approx(0.045) and st.released_kg == pytest.approx(0.04)
    st, ok, _ = ap.release(st, c, 1.0)  # more than is left: all of it
    assert ok and st.released_kg == pytest.approx(0.085) and st.m_l < 1e-6
    same, ok, why = ap.release(st, c)
    assert not ok and same is st and "no load" in why


def test_release_default_zero_drops_the_whole_load():
    c = consts(gripper_release_kg=0.0)
    st, ok, _ = ap.release(ap.initial(c, 0.085), c)
    assert ok and st.released_kg == pytest.approx(0.085) and st.m_l < 1e-6


def test_weight_follows_the_true_load_mass():
    c = consts()
    st = ap.initial(c, 0.085)
    assert ap.weight_n(st, c) == pytest.approx((0.085 + c.pc.m_q) * c.pc.g)
    st, _, _ = ap.release(st, c, 0.05)
    assert ap.weight_n(st, c) == pytest.approx((0.035 + c.pc.m_q) * c.pc.g)


# ------------------------------------------------------------------------------ offboard tracking

def test_offboard_tracks_the_attitude_setpoint():
    c = consts()
    st = airborne(c)
    tilt = 0.1  # rad about body x
    q_d = (math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0)
    for _ in range(1500):
        st = ap.set_setpoint(st, ap.Setpoint(q_d, ZERO, hover_n(st, c), st.t_us))
        st, _ = ap.step(st, c)
    q = st.plant.quat
    dot = abs(sum(a * b for a, b in zip(q, q_d)))
    assert 2 * math.acos(min(1.0, dot)) < 0.02, q
    assert st.last_thrust_n == pytest.approx(hover_n(st, c))
