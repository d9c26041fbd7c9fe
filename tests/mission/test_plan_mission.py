"""A MAVLink mission / QGroundControl plan as a longline mission (mission/plan_mission.py), the
geofence refusal at upload, and the companion's download client (companion/node/mission_download.py,
its pure part) against the plant's store (sitl_plant/mission_store.py) in process."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.node import mission_download as md
from mission import items as mi
from mission import qgc_plan as q
from mission.plan_mission import RouteError, load_plan_data, mission_data
from mission.schema import MissionError, load_mission, parse_mission
from sitl_plant import mission_store as ms

EX = Path(__file__).resolve().parents[2] / "mission" / "examples"


def test_delivery_plan_becomes_a_route_mission_with_place_fence_and_rally_landing():
    m = load_mission(EX / "delivery-payload-place.plan")  # load_mission takes .plan
    wps = m.route.waypoints
    assert [(round(w.x_m, 1), round(w.y_m, 1)) for w in wps] == [(5.0, 0.0), (10.0, 0.0)]
    assert wps[1].place and not wps[0].place and wps[1].release_kg is None  # paper plant: keeps its load
    assert wps[0].speed_m_s == 0.5 and m.route.landing_speed_m_s == 0.5
    # RTL: to the rally point (3 m east of home), the nearest one to the last waypoint
    assert (round(m.landing.x_m, 2), round(m.landing.y_m, 2)) == (0.0, -3.0)
    # cruise altitude 1.5 m = cable 0.75 m + beta1 + beta8^2 / (2 beta9)
    b = m.betas
    assert b.liftoff_height_m + b.climb_rate_m_s ** 2 / (2 * b.vertical_decel_m_s2) + 0.75 == pytest.approx(1.5)
    assert m.geofence is not None and len(m.geofence.zones) == 2


def test_realistic_base_releases_the_whole_load_at_the_place():
    base = load_mission(EX / "paper-mass-realistic.yaml")
    m = parse_mission(load_plan_data(EX / "delivery-payload-place.plan", base))
    assert m.realistic and m.route.waypoints[1].release_kg == "all"
    assert m.vehicle == base.vehicle and m.companion == base.companion


def test_a_route_across_an_exclusion_zone_is_refused_at_upload(tmp_path):
    d = json.loads((EX / "delivery-payload-place.plan").read_text())
    circle = d["geoFence"]["circles"][0]["circle"]
    circle["center"] = [47.3977869, 8.545594]  # onto the first waypoint's track
    p = tmp_path / "fenced.plan"
    p.write_text(json.dumps(d))
    with pytest.raises(MissionError, match="geofence: the route is refused: leg 1 .* crosses exclusion circle 0"):
        load_mission(p)


def test_items_a_mission_cannot_say_are_named():
    home = q.read_plan(EX / "delivery-payload-place.plan").home
    items = list(q.read_plan(EX / "delivery-payload-place.plan").items)
    items[2] = items[2]._replace(z=5.0)  # a waypoint 3.5 m above the cruise altitude
    with pytest.raises(RouteError, match="item 2: altitude 5.00 m differs"):
        mission_data(mi.to_route(items, home))
    low = [items[0]._replace(z=0.9)] + list(q.read_plan(EX / "delivery-payload-place.plan").items[1:])
    with pytest.raises(RouteError, match="item 0: altitude 0.90 m is too low"):
        mission_data(mi.to_route(low, home))


def _store():
    return ms.new_store(ms.StoreConfig(check_item=mi.check_item, check_mission=mi.check_mission))


def _to_store(name: str, f: dict, src=(1, 191)):
    return ms.incoming(name, f, *src)


def _from_store(o) -> tuple[str, dict]:
    return o.NAME, o._asdict()


def _upload(st, items, t=0):
    st, out = ms.handle(st, t, ms.MissionCount(255, 190, 1, 1, len(items), 0))
    for it in items:
        st, out = ms.handle(st, t, ms.MissionItemInt(255, 190, 1, 1, *(getattr(it, k) for k in (
            "seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3", "param4",
            "x", "y", "z")), 0))
    assert out[0].type == ms.ACCEPTED
    return st


def test_download_client_against_the_store_with_losses_and_retries():
    items = q.read_plan(EX / "delivery-payload-place.plan").items
    st = _upload(_store(), items)
    t = 0
    d, out = md.begin(t, (1, 1))
    lost = {2}  # the first request for item 2 is lost: the client asks again after its timeout
    for _ in range(100):
        replies = []
        for name, f in out:
            if name == "MISSION_REQUEST_INT" and f["seq"] in lost:
                lost.discard(f["seq"])
                continue
            st, rep = ms.handle(st, t, _to_store(name, f))
            replies += rep
        out = []
        for r in replies:
            d, o = md.on_message(d, t, *(_from_store(r)[0],), (1, 1), _from_store(r)[1])
            out += o
        if d.result is not None:
            break
        t += int(md.ITEM_TIMEOUT_S * 1e6) + 1
        d, o = md.tick(d, t)
        out += o
    assert d.result == "ok"
    assert [mi.as_item(md._item(f)) for f in d.items] == [it._replace(current=int(it.seq == 0)) for it in items]
    assert out == [("MISSION_ACK", {"target_system": 1, "target_component": 1, "type": 0, "mission_type": 0})]


def test_download_client_gives_up_after_its_retries_and_ignores_strays():
    d, out = md.begin(0, (1, 1))
    assert out[0][0] == "MISSION_REQUEST_LIST"
    d, o = md.on_message(d, 0, "MISSION_ITEM_INT", (1, 1), {"seq": 0, "mission_type": 0})
    assert o == [] and d.count is None  # an item before the count: ignored
    d, o = md.on_message(d, 0, "MISSION_COUNT", (9, 1), {"count": 3, "mission_type": 0})
    assert d.count is None, "another system's count"
    t = 0
    for _ in range(md.RETRIES + 1):
        t += int(md.ITEM_TIMEOUT_S * 1e6) + 1
        d, o = md.tick(d, t)
    assert d.result.startswith("no MISSION_COUNT") and o[0][1]["type"] == md.CANCELLED


def test_every_item_is_reached_by_some_leg():
    plan = q.read_plan(EX / "delivery-payload-place.plan")
    route = q.plan_route(plan)
    m = parse_mission(mission_data(route))
    groups = md.leg_item_seqs(route, m, len(plan.items))
    assert groups == [(2, 1), (3,), (4,)]  # seq 0 (takeoff) is reached at lift-off
    assert sorted(s for g in groups for s in g) == [1, 2, 3, 4]


# ------------------------------------------------------------------ a hostile autopilot's mission
_LAT0, _LON0 = 473977420, 85455940  # degE7 about the home below
_F = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32), st.sampled_from((0.0, 1.0, -1.0, 0.02, 0.5)))
_COMMANDS = st.one_of(st.sampled_from((mi.NAV_WAYPOINT, mi.NAV_LAND, mi.NAV_TAKEOFF, mi.NAV_RETURN_TO_LAUNCH,
                                       mi.NAV_PAYLOAD_PLACE, mi.DO_GRIPPER, mi.DO_CHANGE_SPEED, 31, 17, 183)),
                      st.integers(0, 65535))
_FRAMES = st.one_of(st.sampled_from((mi.FRAME_GLOBAL_REL_INT, mi.FRAME_GLOBAL_INT, mi.FRAME_LOCAL_NED, 2)),
                    st.integers(0, 255))
_XY = st.one_of(st.integers(-2**31, 2**31 - 1), st.integers(-2000, 2000).map(lambda d: _LAT0 + d))


@st.composite
def _items(draw, commands=_COMMANDS, n_max=8):
    n = draw(st.integers(0, n_max))
    return tuple({"seq": i, "frame": draw(_FRAMES), "command": draw(commands), "current": int(i == 0),
                  "autocontinue": draw(st.sampled_from((0, 1))), "param1": draw(_F), "param2": draw(_F),
                  "param3": draw(_F), "param4": draw(_F), "x": draw(_XY), "y": draw(_XY), "z": draw(_F),
                  "mission_type": 0} for i in range(n))


@settings(max_examples=300, deadline=None)
@given(_items(), _items(st.sampled_from((5000, 5001, 5002, 5003, 5004)), 4),
       _items(st.just(5100), 3), st.sampled_from((None, (0.0, 0.0, 0.0), (3.0, -1.0, 0.0))))
def test_whatever_an_autopilot_holds_the_companion_flies_it_or_refuses_it_by_name(mission, fence, rally, p_l):
    """Random items, fences and rally points as a download hands them over (pymavlink's field
    types, any values): the conversion gives a mission or a MissionError, never another exception
    (which the companion would report as an "internal error")."""
    got = {md.MISSION: mission, md.FENCE: fence, md.RALLY: rally}
    try:
        m, route = md.mission_from_items(got, (47.397742, 8.545594, 488.0), None, p_l)
    except MissionError as err:
        assert str(err)
        return
    assert m.route is not None and route.legs


def test_a_plain_autopilot_mission_converts():
    """The other side of the property above: TAKEOFF, a WAYPOINT 5 m north, LAND 10 m north."""
    def it(seq, cmd, dlat, z):
        return {"seq": seq, "frame": mi.FRAME_GLOBAL_REL_INT, "command": cmd, "current": int(seq == 0),
                "autocontinue": 1, "param1": 0.0, "param2": 0.0, "param3": 0.0, "param4": float("nan"),
                "x": _LAT0 + dlat, "y": _LON0, "z": z, "mission_type": 0}

    got = {md.MISSION: (it(0, mi.NAV_TAKEOFF, 0, 1.5), it(1, mi.NAV_WAYPOINT, 450, 1.5), it(2, mi.NAV_LAND, 900, 0.0)),
           md.FENCE: (), md.RALLY: ()}
    m, route = md.mission_from_items(got, (47.397742, 8.545594, 488.0), None, None)
    assert [leg.kind for leg in route.legs] == ["waypoint", "land"]
    assert abs(m.landing.x_m - 10.0) < 0.05 and abs(m.landing.y_m) < 0.01


_NAMES = st.sampled_from(("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK", "MISSION_CURRENT",
                          "HEARTBEAT"))
_VALUE = st.one_of(st.integers(-5, 70000), st.floats(allow_nan=True), st.none(), st.text(max_size=3))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(_NAMES, st.sampled_from(((1, 1), (1, 1), (9, 1))),
                          st.dictionaries(st.sampled_from(("count", "seq", "type", "mission_type", "frame", "x",
                                                           "y", "z", "command")), _VALUE, max_size=6),
                          st.integers(0, 800_000)), max_size=60))
def test_the_download_client_survives_any_message_sequence(msgs):
    """Any sequence of (partly malformed) mission messages and clock ticks: the client never
    raises, answers only with the protocol's messages, and an "ok" download holds exactly the
    announced count of items, in sequence order."""
    t = 0
    d, out = md.begin(t, (1, 1))
    for name, src, fields, dt in msgs:
        t += dt
        d, out1 = md.on_message(d, t, name, src, fields)
        d, out2 = md.tick(d, t)
        for n, f in out1 + out2:
            assert n in ("MISSION_REQUEST_LIST", "MISSION_REQUEST_INT", "MISSION_ACK") and f["target_system"] == 1
    if d.result == "ok":
        assert d.count == len(d.items) and [it["seq"] for it in d.items] == list(range(d.count))
    else:
        assert d.result is None or isinstance(d.result, str) and d.result


@pytest.mark.parametrize("count", [0.0, -2.0, 2.0, 7.0, float("nan"), float("inf")])
def test_a_fence_polygon_with_a_wrong_vertex_count_is_refused_not_looped_on(count):
    """Found by the property test above: a polygon vertex announcing 0 vertices made the fence
    converter loop forever (growing memory until the machine ran out) and a count past the end
    indexed past the list. Both the item check and the converter refuse it now."""
    v = {"seq": 0, "frame": mi.FRAME_GLOBAL_INT, "command": mi.FENCE_POLY_INCL, "current": 0, "autocontinue": 0,
         "param1": count, "param2": 0.0, "param3": 0.0, "param4": 0.0, "x": _LAT0, "y": _LON0, "z": 0.0,
         "mission_type": 1}
    items = [md._item(dict(v, seq=i)) for i in range(3)]
    with pytest.raises(ValueError, match="vertices"):
        q.fence_from_items(items)
    assert mi.check_mission(items, mi.FENCE) is not None or mi.check_item(items[0], mi.FENCE) is not None
    got = {md.MISSION: (), md.FENCE: tuple(dict(v, seq=i) for i in range(3)), md.RALLY: ()}
    with pytest.raises(MissionError):
        md.mission_from_items(got, (47.397742, 8.545594, 488.0), None, None)
