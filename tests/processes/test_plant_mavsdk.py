"""The SITL plant as MAVSDK sees it: a PX4 vehicle that connects, reports health and home,
arms, flies offboard on attitude setpoints, lands and disarms; and its parameters.

Uses the real ``mavsdk`` 4.x (ctypes binding of MAVSDK's C++ core, asyncio API) against
``longline plant`` in a child process on loopback UDP. The plant listens (``udpin``), so
MAVSDK sends to it (``udpout``). No pytest-asyncio: each test drives its own event loop with
``asyncio.run``; every await is bounded so that a misbehaving vehicle fails the test instead
of hanging it, and the ``Mavsdk`` object (with its C++ threads) is destroyed at the end.
"""

from __future__ import annotations

import asyncio
import time
from contextlib import AsyncExitStack
from typing import Any, AsyncIterator, Awaitable, Callable, TypeVar

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError
from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync

from sitl_plant.params import PlantConfig
from longline.tools.harness import PlantProcess

T = TypeVar("T")

DEFAULTS = PlantConfig()
CABLE_M = DEFAULTS.vehicle.cable_length_m  # the quad stands this high above the load on the ground
WEIGHT_N = (DEFAULTS.vehicle.quad_mass_kg + DEFAULTS.vehicle.load_mass_kg) * DEFAULTS.vehicle.gravity_m_s2
THRUST = 0.7  # normalised: 7 N at the default 10 N full scale, against a 4.95 N weight
HEALTH_FLAGS = ("is_gyrometer_calibration_ok", "is_accelerometer_calibration_ok",
                "is_magnetometer_calibration_ok", "is_local_position_ok", "is_global_position_ok",
                "is_home_position_ok", "is_armable")


# --------------------------------------------------------------------------- helpers

async def within(aw: Awaitable[T], timeout: float, what: str) -> T:
    """``aw`` bounded by ``timeout`` seconds; a timeout fails the test naming ``what``."""
    try:
        return await asyncio.wait_for(aw, timeout)
    except asyncio.TimeoutError:
        raise AssertionError(f"{what}: no answer within {timeout:g} s") from None


async def first(subscribe: Callable[[], AsyncIterator[T]], pred: Callable[[T], bool], timeout: float,
                what: str) -> T:
    """The first update of a MAVSDK subscription for which ``pred`` holds, within ``timeout`` s.

    Subscribing afresh is fine for state topics: MAVSDK republishes them with every message
    that carries them (heartbeat, SYS_STATUS, ... at least once a second)."""
    seen: list[Any] = []

    async def scan() -> T:
        gen = subscribe()
        try:
            async for x in gen:
                seen.append(x)
                if pred(x):
                    return x
            raise AssertionError(f"{what}: subscription ended")
        finally:
            await gen.aclose()  # unsubscribes from MAVSDK

    try:
        return await asyncio.wait_for(scan(), timeout)
    except asyncio.TimeoutError:
        last = seen[-1] if seen else "nothing"
        raise AssertionError(f"{what}: not within {timeout:g} s ({len(seen)} updates, last {last})") from None


async def connect(stack: AsyncExitStack, port: int):
    """A ground-station ``Mavsdk`` connected to the plant on ``port``, and its autopilot system."""
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    stack.callback(mavsdk.destroy)  # stops MAVSDK's threads whatever happens
    await within(mavsdk.add_any_connection(f"udpout://127.0.0.1:{port}"), 5, "add_any_connection")
    system = await within(mavsdk.first_autopilot(timeout_s=15.0), 20, "first_autopilot")
    assert system is not None, "MAVSDK found no autopilot on the plant's link"
    return mavsdk, system


async def together(*aws: Awaitable[Any]) -> list[Any]:
    """Await all of ``aws`` concurrently; the first failure cancels the rest and is raised."""
    tasks = [asyncio.ensure_future(a) for a in aws]
    try:
        return list(await asyncio.gather(*tasks))
    finally:
        await cancel(*tasks)


async def cancel(*tasks: asyncio.Task) -> None:
    for t in tasks:
        t.cancel()
    await asyncio.gather(*tasks, return_exceptions=True)


def plugin(stack: AsyncExitStack, cls, system):
    """A plugin destroyed before the ``Mavsdk`` it belongs to (the stack unwinds in reverse)."""
    p = cls(system)
    stack.callback(p.destroy)
    return p


def run(coro_fn: Callable[[PlantProcess], Awaitable[None]], tmp_path) -> dict:
    """Run ``coro_fn(plant)`` against a fresh plant process (its log is printed on failure);
    returns the plant's own counters, written when it stops."""
    plant = PlantProcess(tmp_path)
    try:
        asyncio.run(asyncio.wait_for(coro_fn(plant), 60))
    except BaseException:
        plant.stop()
        print(plant.log_text()[-4000:])
        raise
    assert plant.stop() == 0, plant.log_text()[-4000:]
    stats = plant.stats()
    # nothing MAVSDK sent made the plant's handlers fail (an exception there drops the frame
    # unanswered) or was refused
    assert stats["rx_bad"] == 0 and stats["rx_rejected"] == 0, (stats, plant.log_text()[-4000:])
    return stats


# --------------------------------------------------------------------------- tests

def test_mavsdk_connects_arms_flies_offboard_lands_and_disarms(tmp_path):
    """The whole life of a flight through MAVSDK's telemetry, action and offboard plugins."""
    timeline: dict[str, float] = {}
    t0 = time.monotonic()

    def mark(what: str) -> None:
        timeline[what] = round(time.monotonic() - t0, 2)

    assert THRUST * DEFAULTS.modes.max_thrust_n > 1.3 * WEIGHT_N  # enough to climb briskly

    async def flight(plant: PlantProcess) -> None:
        async with AsyncExitStack() as stack:
            _, system = await connect(stack, plant.port)
            mark("connected")
            assert await system.get_system_id() == 1
            tel = plugin(stack, TelemetryAsync, system)
            action = plugin(stack, ActionAsync, system)
            offboard = plugin(stack, OffboardAsync, system)

            # --- on the ground: health, home, position, attitude, state. Watched together: most
            # of these topics come at 1 Hz (HEARTBEAT, SYS_STATUS, EXTENDED_SYS_STATE as MAVSDK
            # sets it), and the first health update MAVSDK publishes precedes any SYS_STATUS.
            ok = lambda h: all(getattr(h, f) for f in HEALTH_FLAGS)  # noqa: E731
            health, all_ok, home, pos, att, landed, in_air, armed, mode = await together(
                first(tel.subscribe_health, ok, 10, "health all OK and armable"),
                first(tel.subscribe_health_all_ok, bool, 10, "health_all_ok"),
                first(tel.subscribe_home, lambda h: h.latitude_deg != 0.0, 10, "home position"),
                first(tel.subscribe_position, lambda p: p.latitude_deg != 0.0, 10, "position"),
                first(tel.subscribe_attitude_euler, lambda a: True, 10, "attitude_euler"),
                first(tel.subscribe_landed_state, lambda s: s != LandedState.UNKNOWN, 10, "landed state"),
                first(tel.subscribe_in_air, lambda x: True, 10, "in_air"),
                first(tel.subscribe_armed, lambda x: True, 10, "armed"),
                first(tel.subscribe_flight_mode, lambda m: m != FlightMode.UNKNOWN, 10, "flight mode"))
            mark("on the ground")
            assert ok(health) and all_ok, health
            assert abs(home.latitude_deg - DEFAULTS.origin_lat_deg) < 1e-6, home
            assert abs(home.longitude_deg - DEFAULTS.origin_lon_deg) < 1e-6, home
            assert abs(home.absolute_altitude_m - DEFAULTS.origin_alt_m) < 0.01, home
            assert abs(pos.latitude_deg - DEFAULTS.origin_lat_deg) < 1e-6, pos
            assert abs(pos.longitude_deg - DEFAULTS.origin_lon_deg) < 1e-6, pos
            assert abs(pos.relative_altitude_m - CABLE_M) < 0.01, pos  # a cable length above the load
            assert abs(pos.absolute_altitude_m - (DEFAULTS.origin_alt_m + CABLE_M)) < 0.01, pos
            assert max(abs(att.roll_deg), abs(att.pitch_deg), abs(att.yaw_deg)) < 0.1, att
            assert landed == LandedState.ON_GROUND and in_air is False, (landed, in_air)
            assert armed is False
            assert mode == FlightMode.POSCTL, mode  # the plant's start-up mode

            # --- arm, offboard on a level attitude with 7 N of thrust: it lifts off and climbs
            try:
                await within(action.arm(), 5, "action.arm")
            except ActionError as e:  # TIMEOUT: no COMMAND_ACK (MAVSDK sends unused params as NaN)
                raise AssertionError(f"MAVSDK could not arm the plant: {e}") from None
            await first(tel.subscribe_armed, bool, 5, "armed")
            mark("armed")
            level = Attitude(roll_deg=0.0, pitch_deg=0.0, yaw_deg=0.0, thrust_value=THRUST)
            await within(offboard.set_attitude(level), 5, "offboard.set_attitude")  # before start (PX4 rule)
            await within(offboard.start(), 5, "offboard.start")
            await first(tel.subscribe_flight_mode, lambda m: m == FlightMode.OFFBOARD, 5, "flight mode OFFBOARD")
            assert await within(offboard.is_active(), 5, "offboard.is_active")
            mark("offboard")
            # the in-air state comes with EXTENDED_SYS_STATE, which MAVSDK asks for at 1 Hz: watch
            # it while climbing, so that full thrust lasts no longer than the 1 m climb
            in_air_state = asyncio.create_task(first(
                tel.subscribe_landed_state, lambda s: s == LandedState.IN_AIR, 5, "landed state IN_AIR"))
            in_air = asyncio.create_task(first(tel.subscribe_in_air, bool, 5, "in_air"))
            stack.push_async_callback(cancel, in_air_state, in_air)
            climbed = await first(tel.subscribe_position, lambda p: p.relative_altitude_m >= CABLE_M + 1.0,
                                  5, "climb of 1 m")
            mark("climbed 1 m")
            att = await first(tel.subscribe_attitude_euler, lambda a: True, 3, "attitude_euler in flight")
            assert max(abs(att.roll_deg), abs(att.pitch_deg)) < 2.0, att  # the level setpoint is held

            # --- leave offboard (MAVSDK stops its 20 Hz setpoints, PX4 goes to Hold), then land
            await within(offboard.stop(), 5, "offboard.stop")
            await first(tel.subscribe_flight_mode, lambda m: m == FlightMode.HOLD, 5, "flight mode HOLD")
            await within(in_air_state, 5, "landed state IN_AIR")
            assert await within(in_air, 5, "in_air")
            mark("hold")
            await within(action.land(), 5, "action.land")
            await first(tel.subscribe_flight_mode, lambda m: m == FlightMode.LAND, 5, "flight mode LAND")
            mark("land")
            top = await first(tel.subscribe_position, lambda p: True, 3, "position at land")
            await first(tel.subscribe_landed_state, lambda s: s == LandedState.LANDING, 3, "landed state LANDING")
            assert top.relative_altitude_m > climbed.relative_altitude_m - 0.5, (top, climbed)
            await first(tel.subscribe_position, lambda p: p.relative_altitude_m < top.relative_altitude_m - 0.3,
                        5, "descent")
            await first(tel.subscribe_landed_state, lambda s: s == LandedState.ON_GROUND, 30, "touchdown")
            mark("touchdown")
            assert await first(tel.subscribe_in_air, lambda x: True, 3, "in_air after touchdown") is False
            pos = await first(tel.subscribe_position, lambda p: True, 3, "position after touchdown")
            assert abs(pos.relative_altitude_m - CABLE_M) < 0.01, pos  # back on its stand
            assert abs(pos.latitude_deg - DEFAULTS.origin_lat_deg) < 1e-5, pos  # ~1 m: landed where it rose
            assert abs(pos.longitude_deg - DEFAULTS.origin_lon_deg) < 1e-5, pos
            await first(tel.subscribe_armed, lambda a: not a, 6, "auto-disarm after touchdown")
            mark("disarmed")

    stats = run(flight, tmp_path)
    print("timeline [s]:", timeline)
    events = [e.split(" ", 1)[1] for e in stats["events"]]
    assert events == ["armed", "mode OFFBOARD", "takeoff", "mode AUTO.LOITER", "landing", "touchdown",
                      "disarmed after landing"], events
    assert stats["final"] == {**stats["final"], "armed": False, "mode": "AUTO.LAND", "pinned": True}
    assert stats["rx_setpoints"] > 0


def test_mavsdk_param_plugin_reads_and_sets_plant_parameters(tmp_path):
    async def params(plant: PlantProcess) -> None:
        async with AsyncExitStack() as stack:
            _, system = await connect(stack, plant.port)
            param = plugin(stack, ParamAsync, system)
            assert await within(param.get_param_float("COM_OF_LOSS_T"), 10, "get COM_OF_LOSS_T") == 1.0
            assert await within(param.get_param_float("MPC_LAND_SPEED"), 10, "get MPC_LAND_SPEED") == \
                pytest.approx(DEFAULTS.modes.land_speed_m_s)
            await within(param.set_param_float("MPC_LAND_SPEED", 0.5), 10, "set MPC_LAND_SPEED")
            assert await within(param.get_param_float("MPC_LAND_SPEED"), 10, "get MPC_LAND_SPEED") == 0.5

    run(params, tmp_path)


pytestmark = pytest.mark.slow  # flies processes (tests/conftest.py: the quick subset is -m "not slow")
