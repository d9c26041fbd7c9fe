"""The plant's MAVLink mission protocol with real clients over real UDP (docs/mission-protocol.md):
MAVSDK's ``mission_raw`` and pymavlink (``mavwp``'s loader, the protocol as MAVProxy speaks it)
upload a .plan-derived mission, its geofence and rally points and download them back identical
(every field, parameters compared as float32 bytes); bad items get the protocol's error and
leave the stored mission unchanged; fuzzed sequences (reordered, duplicated, missing items,
wrong and huge counts, foreign partners) never crash the plant and never leave a half-stored
mission. Each test runs its own ``longline plant`` child (realtime clock)."""

from __future__ import annotations

import asyncio
import math
import os
import random
import struct
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil, mavwp  # noqa: E402

from longline.tools.harness import PlantProcess, connect_plant  # noqa: E402
from mission import items as mi  # noqa: E402
from mission import qgc_plan as q  # noqa: E402

pytestmark = pytest.mark.slow
M = mavutil.mavlink
EX = Path(__file__).resolve().parents[2] / "mission" / "examples"
PLAN = q.read_plan(EX / "delivery-payload-place.plan")
MISSION_ITEMS = PLAN.items
FENCE_ITEMS = q.fence_items(PLAN.fence)
RALLY_ITEMS = q.rally_items(PLAN.rally)
FIELDS = ("seq", "frame", "command", "autocontinue", "param1", "param2", "param3", "param4", "x", "y", "z",
          "mission_type")


def f32(x: float) -> bytes:
    return struct.pack("<f", x)


def wire(it) -> tuple:
    """An item as MISSION_ITEM_INT carries it: floats as their float32 bytes (NaN included)."""
    return tuple(f32(getattr(it, k)) if k.startswith("param") or k == "z" else int(getattr(it, k)) for k in FIELDS)


def expected(items) -> list[tuple]:
    return [wire(it) for it in items]


# --------------------------------------------------------------------------- pymavlink side
def upload(m, items, mission_type: int = 0, timeout: float = 10.0, legacy: bool = False) -> int:
    """The upload as MAVProxy does it: COUNT, then answer every request; returns the ACK type."""
    drain(m)
    m.mav.mission_count_send(1, 1, len(items), mission_type)
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        r = m.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], blocking=True, timeout=0.5)
        if r is None or getattr(r, "mission_type", 0) != mission_type:
            continue
        if r.get_type() == "MISSION_ACK":
            return r.type
        it = items[r.seq]
        if legacy:
            scale = 1e7 if it.frame in mi.GLOBAL else 1e4 if it.frame in mi.LOCAL else 1.0
            m.mav.mission_item_send(1, 1, it.seq, it.frame, it.command, int(it.seq == 0), it.autocontinue,
                                    it.param1, it.param2, it.param3, it.param4, it.x / scale, it.y / scale, it.z,
                                    mission_type)
        else:
            m.mav.mission_item_int_send(1, 1, it.seq, it.frame, it.command, int(it.seq == 0), it.autocontinue,
                                        it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, mission_type)
    raise AssertionError("no MISSION_ACK for the upload")


def download(m, mission_type: int = 0, timeout: float = 10.0) -> list:
    """MISSION_REQUEST_LIST, request every item (re-requesting what is lost), ACK."""
    drain(m)
    m.mav.mission_request_list_send(1, 1, mission_type)
    t_end = time.monotonic() + timeout
    count = None
    got: list = []
    while time.monotonic() < t_end:
        if count is None:
            c = m.recv_match(type="MISSION_COUNT", blocking=True, timeout=0.5)
            if c is None:
                m.mav.mission_request_list_send(1, 1, mission_type)
            elif getattr(c, "mission_type", 0) == mission_type:
                count = c.count
            if count == 0:
                return []
            if count is not None:
                m.mav.mission_request_int_send(1, 1, 0, mission_type)
            continue
        it = m.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=0.5)
        if it is None or it.seq != len(got) or getattr(it, "mission_type", 0) != mission_type:
            m.mav.mission_request_int_send(1, 1, len(got), mission_type)
            continue
        got.append(it)
        if len(got) == count:
            m.mav.mission_ack_send(1, 1, M.MAV_MISSION_ACCEPTED, mission_type)
            return got
        m.mav.mission_request_int_send(1, 1, len(got), mission_type)
    raise AssertionError(f"download of type {mission_type} incomplete: {len(got)}/{count}")


def drain(m) -> None:
    while m.recv_match(blocking=False) is not None:
        pass


def stored(m, mission_type: int = 0) -> list[tuple]:
    return [wire(it) for it in download(m, mission_type)]


@pytest.fixture
def plant(tmp_path):
    p = PlantProcess(tmp_path)
    yield p
    code = p.stop()
    errors = p.handler_errors()
    assert code == 0 and not errors, (code, errors, p.log_text()[-3000:])


def test_pymavlink_mavwp_upload_and_download_identical(plant):
    loader = mavwp.MAVWPLoader(target_system=1, target_component=1)
    for it in MISSION_ITEMS:  # the loader MAVProxy's `wp` keeps; items as MISSION_ITEM_INT
        loader.add(M.MAVLink_mission_item_int_message(1, 1, it.seq, it.frame, it.command, int(it.seq == 0),
                                                      it.autocontinue, it.param1, it.param2, it.param3,
                                                      it.param4, it.x, it.y, it.z, 0))
    m = connect_plant(plant.port, timeout=180.0)
    items = [mi.as_item(loader.wp(i)) for i in range(loader.count())]
    assert upload(m, items) == M.MAV_MISSION_ACCEPTED
    assert stored(m) == expected(MISSION_ITEMS)
    assert upload(m, FENCE_ITEMS, 1) == M.MAV_MISSION_ACCEPTED
    assert upload(m, RALLY_ITEMS, 2) == M.MAV_MISSION_ACCEPTED
    assert stored(m, 1) == expected(FENCE_ITEMS) and stored(m, 2) == expected(RALLY_ITEMS)
    assert stored(m) == expected(MISSION_ITEMS), "the fence and rally uploads left the mission alone"
    # the deprecated float MISSION_ITEM (old MAVProxy, mavwp's QGC WPL files): converted to the
    # INT encoding; degrees pass through float32, so the stored lat/lon is float32's
    assert upload(m, MISSION_ITEMS, legacy=True) == M.MAV_MISSION_ACCEPTED
    back = download(m)
    for a, b in zip(back, MISSION_ITEMS):
        scale = 1e7 if b.frame in mi.GLOBAL else 1.0
        assert a.x == round(struct.unpack("<f", f32(b.x / scale))[0] * scale) and a.command == b.command
    m.close()


def test_bad_items_get_the_protocols_error_and_leave_the_mission_unchanged(plant):
    m = connect_plant(plant.port, timeout=180.0)
    assert upload(m, MISSION_ITEMS) == M.MAV_MISSION_ACCEPTED
    before = stored(m)
    wp = MISSION_ITEMS[2]
    bad = {
        "unknown command (NAV_LOITER_UNLIM)": (wp._replace(command=17), M.MAV_MISSION_UNSUPPORTED),
        "terrain frame": (wp._replace(frame=10), M.MAV_MISSION_UNSUPPORTED_FRAME),
        "latitude 91°": (wp._replace(x=910_000_000), M.MAV_MISSION_INVALID_PARAM5_X),
        "longitude 181°": (wp._replace(y=1_810_000_000), M.MAV_MISSION_INVALID_PARAM6_Y),
        "altitude NaN": (wp._replace(z=float("nan")), M.MAV_MISSION_INVALID_PARAM7),
        "hold -1 s": (wp._replace(param1=-1.0), M.MAV_MISSION_INVALID_PARAM1),
    }
    for what, (item, code) in bad.items():
        items = list(MISSION_ITEMS)
        items[2] = item
        assert upload(m, items) == code, what
        assert stored(m) == before, f"{what}: the stored mission changed"
    no_end = list(MISSION_ITEMS[:4])  # no LAND / RTL: the whole mission is refused
    assert upload(m, no_end) == M.MAV_MISSION_INVALID
    # a seq beyond the count ends the upload with INVALID_SEQUENCE
    m.mav.mission_count_send(1, 1, 2, 0)
    assert m.recv_match(type="MISSION_REQUEST_INT", blocking=True, timeout=5).seq == 0
    it = MISSION_ITEMS[0]
    m.mav.mission_item_int_send(1, 1, 7, it.frame, it.command, 0, 1, 0, 0, 0, 0, it.x, it.y, it.z, 0)
    ack = m.recv_match(type="MISSION_ACK", blocking=True, timeout=5)
    assert ack.type == M.MAV_MISSION_INVALID_SEQUENCE
    m.mav.mission_count_send(1, 1, 65535, 0)  # more than the vehicle holds
    assert m.recv_match(type="MISSION_ACK", blocking=True, timeout=5).type == M.MAV_MISSION_NO_SPACE
    assert stored(m) == before
    m.close()


BURSTS = int(os.environ.get("LONGLINE_PROTOCOL_FUZZ_BURSTS", "20"))  # 20 bursts: ~30 s; set more for a longer run


def test_fuzzed_protocol_sequences_never_crash_the_plant_or_half_store(plant):
    """Random protocol traffic from two partners; after each burst a clean download sees either
    no mission or exactly the full delivery mission — never part of one."""
    rng = random.Random(14)
    a = connect_plant(plant.port, timeout=180.0, sysid=245, compid=190)
    b = connect_plant(plant.port, timeout=180.0, sysid=246, compid=191)
    allowed = ([], expected(MISSION_ITEMS))
    n = len(MISSION_ITEMS)
    sent = 0
    for burst in range(BURSTS):
        for _ in range(rng.randint(5, 40)):
            c = rng.choice((a, a, a, b))
            op = rng.random()
            mt = rng.choice((0, 0, 0, 0, 1, 2, 7, 255))
            if op < 0.2:
                c.mav.mission_count_send(1, rng.choice((0, 1)), rng.choice((n, n, n, 0, 1, 3, n + 1, 1000, 1001, 65535)), mt)
            elif op < 0.65:
                seq = rng.choice((rng.randrange(n + 2), rng.randrange(65536)))
                it = MISSION_ITEMS[seq] if seq < n else MISSION_ITEMS[rng.randrange(n)]._replace(seq=seq)
                if rng.random() < 0.1:
                    it = it._replace(command=rng.randrange(65536), frame=rng.randrange(256))
                c.mav.mission_item_int_send(1, 1, seq, it.frame, it.command, 0, it.autocontinue, it.param1,
                                            it.param2, it.param3, it.param4, it.x, it.y, it.z, mt)
            elif op < 0.75:
                c.mav.mission_request_list_send(1, 1, mt)
            elif op < 0.85:
                c.mav.mission_request_int_send(1, 1, rng.randrange(n + 3), mt)
            elif op < 0.92:
                c.mav.mission_ack_send(1, 1, rng.randrange(16), mt)
            elif op < 0.96:
                c.mav.mission_set_current_send(1, 1, rng.randrange(n + 3))
            else:
                c.mav.mission_clear_all_send(1, 1, mt)
            sent += 1
            if rng.random() < 0.3:
                time.sleep(rng.choice((0.0, 0.01, 0.3)))  # some uploads time out, some interleave
        if burst % 5 == 4:  # now and then a proper upload, so that "full" states occur too
            time.sleep(0.5)
            drain(a)
            upload(a, MISSION_ITEMS)
        time.sleep(rng.choice((0.0, 2.0)) if burst % 8 == 0 else 0.0)
        # the check: a fresh partner; a transfer that is still running makes it wait (DENIED)
        t_end = time.monotonic() + 15
        while True:
            try:
                got = [wire(it) for it in download(b, 0, timeout=3)]
                break
            except AssertionError:
                assert time.monotonic() < t_end, "the plant never let a clean download through"
                time.sleep(2.0)  # the other partner's transfer times out
        assert got in allowed, f"burst {burst}: a half-stored mission ({len(got)} items)"
        assert plant.alive(), plant.log_text()[-3000:]
    a.close()
    b.close()
    print(f"\nfuzz: {sent} messages in {BURSTS} bursts; the plant answered every clean download with a whole mission")


# --------------------------------------------------------------------------- MAVSDK side
def test_mavsdk_mission_raw_upload_download_identical_and_refusals(plant):
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync, MissionRawError

    def mavsdk_items(items, mtype=0):
        return [MissionItem(it.seq, it.frame, it.command, int(it.seq == 0 and mtype == 0), it.autocontinue,
                            it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, mtype) for it in items]

    async def body():
        mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        raw = None
        try:
            await asyncio.wait_for(mavsdk.add_any_connection(f"udpout://127.0.0.1:{plant.port}"), 5)
            system = await asyncio.wait_for(mavsdk.first_autopilot(timeout_s=15.0), 20)
            assert system is not None
            raw = MissionRawAsync(system)
            await asyncio.wait_for(raw.upload_mission(mavsdk_items(MISSION_ITEMS)), 20)
            await asyncio.wait_for(raw.upload_geofence(mavsdk_items(FENCE_ITEMS, 1)), 20)
            await asyncio.wait_for(raw.upload_rally_points(mavsdk_items(RALLY_ITEMS, 2)), 20)
            back = await asyncio.wait_for(raw.download_mission(), 20)
            fence = await asyncio.wait_for(raw.download_geofence(), 20)
            rally = await asyncio.wait_for(raw.download_rallypoints(), 20)
            assert [wire(x) for x in back] == expected(MISSION_ITEMS)
            assert [x.current for x in back] == [1] + [0] * (len(back) - 1)
            assert [wire(x) for x in fence] == expected(FENCE_ITEMS)
            assert [wire(x) for x in rally] == expected(RALLY_ITEMS)
            # MAVSDK's own QGroundControl import of the same file gives the same items
            imp = await asyncio.wait_for(raw.import_qgroundcontrol_mission(str(EX / "delivery-payload-place.plan")), 10)
            assert [wire(x)[1:3] + wire(x)[8:11] for x in imp.mission_items] == \
                [w[1:3] + w[8:11] for w in expected(MISSION_ITEMS)]
            # a refused item: MAVSDK reports the protocol's error; the stored mission is unchanged
            bad = mavsdk_items(MISSION_ITEMS)
            bad[2].command = 17  # NAV_LOITER_UNLIM
            with pytest.raises(MissionRawError) as e:
                await asyncio.wait_for(raw.upload_mission(bad), 20)
            assert "UNSUPPORTED" in str(e.value).upper(), str(e.value)
            again = await asyncio.wait_for(raw.download_mission(), 20)
            assert [wire(x) for x in again] == expected(MISSION_ITEMS)
        finally:
            if raw is not None:
                raw.destroy()
            mavsdk.destroy()

    asyncio.run(asyncio.wait_for(body(), 120))


# --------------------------------------------------------------------------- the flight
def mavsdk_upload_all(port: int) -> None:
    """The plan's mission, fence and rally points, uploaded by MAVSDK's mission_raw."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync

    def conv(items, mtype):
        return [MissionItem(it.seq, it.frame, it.command, int(it.seq == 0 and mtype == 0), it.autocontinue,
                            it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, mtype) for it in items]

    async def body():
        mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        raw = None
        try:
            await asyncio.wait_for(mavsdk.add_any_connection(f"udpout://127.0.0.1:{port}"), 5)
            system = await asyncio.wait_for(mavsdk.first_autopilot(timeout_s=30.0), 40)
            raw = MissionRawAsync(system)
            await asyncio.wait_for(raw.upload_mission(conv(MISSION_ITEMS, 0)), 20)
            await asyncio.wait_for(raw.upload_geofence(conv(FENCE_ITEMS, 1)), 20)
            await asyncio.wait_for(raw.upload_rally_points(conv(RALLY_ITEMS, 2)), 20)
            assert [wire(x) for x in await asyncio.wait_for(raw.download_mission(), 20)] == expected(MISSION_ITEMS)
        finally:
            if raw is not None:
                raw.destroy()
            mavsdk.destroy()

    asyncio.run(asyncio.wait_for(body(), 120))


def pymavlink_upload_all(port: int) -> None:
    m = connect_plant(port, timeout=180.0, sysid=254, compid=190)
    try:
        for items, mt in ((MISSION_ITEMS, 0), (FENCE_ITEMS, 1), (RALLY_ITEMS, 2)):
            assert upload(m, items, mt) == M.MAV_MISSION_ACCEPTED
        assert stored(m) == expected(MISSION_ITEMS)
    finally:
        m.close()


@pytest.mark.parametrize("client", [
    "mavsdk", "pymavlink"])
def test_delivery_plan_on_the_autopilot_is_downloaded_and_flown(rig, client):
    """The delivery plan goes to the plant (MAVLink); ``start`` on Zenoh with no longline mission:
    the companion downloads it, flies waypoint → payload place → return to the rally point, and
    reports every item reached. The load rests at the PAYLOAD_PLACE point within 0.1 m; the
    vehicle lands at the last item's place (RTL: the rally point)."""
    from longline.tools.harness import run_longline as cli
    from longline.tools.harness import wait_until

    plan_path = EX / "delivery-payload-place.plan"
    rig.start_plant(plan_path)  # the plant's truth: the defaults a plan leaves (lockstep clock)
    (mavsdk_upload_all if client == "mavsdk" else pymavlink_upload_all)(rig.port)
    rig.start_companion()
    obs = rig.start_observer()
    obs.wait_ready()

    def connected() -> bool:
        res = cli("cmd", "status", "--vehicle", rig.vehicle)
        return res.returncode == 0 and "phase=idle" in res.stdout

    wait_until(connected, 90, "the companion to connect", rig.diag, period=0.2)
    res = cli("cmd", "start", "--vehicle", rig.vehicle)
    assert res.returncode == 0 and "the autopilot's mission (5 items)" in res.stdout, (res.stdout, res.stderr,
                                                                                       rig.diag())
    wait_until(lambda: obs.has_event("flight finished"), 400, "the flight to finish", rig.diag, period=0.5)
    texts = obs.event_texts()
    assert any("flight finished: completed" in t for t in texts), texts
    reached = [e["seq"] for e in obs.events if e.get("kind") == "mission_item_reached"]
    assert sorted(reached) == [0, 1, 2, 3, 4], reached
    route = q.plan_route(PLAN)
    place = route.legs[1].target_m
    rally = route.rally_m[0]
    resting = [s for s in obs.states if s.get("location") == 18 and s.get("load_x_m") is not None]
    assert resting, "no sample while the load rested at the payload place (location 18)"
    err_place = max(math.hypot(s["load_x_m"] - place[0], s["load_y_m"] - place[1]) for s in resting)
    low = min(s["load_z_m"] for s in resting)
    fl = [s for s in obs.states if s.get("phase") == "flying" and s.get("quad_x_m") is not None]
    end = fl[-1]
    err_land = math.hypot(end["quad_x_m"] - rally[0], end["quad_y_m"] - rally[1])
    err_load = max(s["load_pos_err_m"] for s in fl)
    print(f"\n{client}: load at the payload place within {err_place:.3f} m (lowest {low:.3f} m), "
          f"quad lands {err_land:.3f} m from the rally point, max load error {err_load:.3f} m")
    assert err_place <= 0.1, err_place
    assert low <= 0.05, "the load touched down at the place"
    assert err_land <= 0.2, err_land
