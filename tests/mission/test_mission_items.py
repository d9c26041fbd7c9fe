"""MAVLink mission items -> longline route (mission/items.py, mission/route.py)."""

from __future__ import annotations

import math

import pytest

from mission import items as mi
from mission.qgc_plan import plan_route, read_plan
from mission.route import Home, Place, Release

EX = "mission/examples/"
HOME = Home(47.397742, 8.545594, 488.0)
NAN = math.nan


def local(seq, cmd, ned, p=(0, 0, 0, 0), frame=mi.FRAME_LOCAL_NED):
    return mi.local_item(seq, cmd, ned, p, frame)


def test_local_route_in_the_paper_frame():
    its = [local(0, mi.NAV_TAKEOFF, (0, 0, -2)),
           mi.do_item(1, mi.DO_CHANGE_SPEED, (1, 0.5, -1)),
           local(2, mi.NAV_WAYPOINT, (4, 3, -2), (1.5, 0, 0, NAN)),
           mi.do_item(3, mi.DO_GRIPPER, (1, 0, 0.02)),
           local(4, mi.NAV_WAYPOINT, (0, -2, 0), frame=mi.FRAME_LOCAL_OFFSET_NED),
           mi.do_item(5, mi.DO_CHANGE_SPEED, (1, -2, -1)),
           mi.do_item(6, mi.DO_WINCH, (1, mi.WINCH_DELIVER, 0, 0)),
           local(7, mi.NAV_LAND, (4, 1, 0))]
    r = mi.to_route(its)
    assert r.takeoff.altitude_m == 2.0 and r.takeoff.xy_m == (0.0, 0.0)
    a, b, land = r.legs
    assert a.target_m == (4.0, -3.0, 2.0) and a.speed_m_s == 0.5 and a.hold_s == 1.5  # NED east 3 = west -3
    assert a.actions == (Release(3, 0.02),)
    assert b.target_m == (4.0, -1.0, 2.0) and b.actions == (Place(6, None),)
    assert land.kind == "land" and land.speed_m_s is None and r.end == "land" and r.end_seq == 7
    assert r.describe()[0].startswith("#0 takeoff")


@pytest.mark.parametrize("item, code", [
    (local(0, 19, (1, 0, -1)), mi.UNSUPPORTED),  # NAV_LOITER_TIME
    (local(0, mi.NAV_WAYPOINT, (1, 0, -1), frame=mi.FRAME_GLOBAL_REL)._replace(x=95 * 10**7), mi.INVALID_PARAM5_X),
    (local(0, mi.NAV_WAYPOINT, (1, 0, -1), frame=8), mi.UNSUPPORTED_FRAME),
    (local(0, mi.NAV_WAYPOINT, (1, 0, -1), (0, 0, 5, 0)), mi.INVALID_PARAM3),
    (local(0, mi.NAV_WAYPOINT, (2e5, 0, -1)), mi.INVALID_PARAM5_X),
    (local(0, mi.NAV_WAYPOINT, (1, 0, NAN)), mi.INVALID_PARAM7),
    (mi.do_item(0, mi.DO_GRIPPER, (1, mi.GRIPPER_GRAB)), mi.INVALID_PARAM2),
    (mi.do_item(0, mi.DO_GRIPPER, (1, 0, -0.5)), mi.INVALID_PARAM3),
    (mi.do_item(0, mi.DO_CHANGE_SPEED, (2, 1.0, -1)), mi.INVALID_PARAM1),
    (mi.do_item(0, mi.DO_CHANGE_SPEED, (1, 50.0, -1)), mi.INVALID_PARAM2),
    (mi.do_item(0, mi.DO_WINCH, (1, 1, 2.0, 0)), mi.INVALID_PARAM2),
    (local(0, mi.NAV_LAND, (0, 0, 0), (0, 2, 0, 0)), mi.INVALID_PARAM2),
])
def test_refusals_name_the_item(item, code):
    r = mi.check_item(item._replace(seq=7))
    assert r is not None and r.result == code and r.seq == 7
    assert str(r).startswith("item 7:")


def test_mission_structure():
    wp = local(1, mi.NAV_WAYPOINT, (1, 0, -1))
    assert mi.check_mission([local(0, mi.NAV_TAKEOFF, (0, 0, -1)), wp]).result == mi.INVALID  # no end
    bad = [local(0, mi.NAV_TAKEOFF, (0, 0, -1)), mi.do_item(1, mi.DO_GRIPPER, (1, 0, 0)),
           local(2, mi.NAV_LAND, (0, 0, 0))]
    assert "before the first waypoint" in mi.check_mission(bad).reason
    after = [wp._replace(seq=0), local(1, mi.NAV_LAND, (0, 0, 0)), wp._replace(seq=2)]
    assert mi.check_mission(after).seq == 2
    late_takeoff = [wp._replace(seq=0), local(1, mi.NAV_TAKEOFF, (0, 0, -1)), local(2, mi.NAV_LAND, (0, 0, 0))]
    assert "first navigation" in mi.check_mission(late_takeoff).reason
    with pytest.raises(mi.ItemError, match="item 1"):
        mi.to_route([wp._replace(seq=0), local(1, 19, (0, 0, 0))])


def test_check_item_never_raises_on_junk():
    assert mi.check_item(mi.MissionItem(0, "x", None)).result != mi.ACCEPTED
    assert mi.check_item(object()).result == mi.ERROR


def test_global_route_of_the_examples():
    d = plan_route(read_plan(EX + "delivery-payload-place.plan"))
    assert d.end == "rtl" and d.takeoff.xy_m is not None and abs(d.takeoff.xy_m[0]) < 1e-6
    wp, place = d.legs
    assert abs(wp.target_m[0] - 5.0) < 0.02 and abs(wp.target_m[1]) < 1e-6 and wp.target_m[2] == 1.5
    assert place.kind == "payload_place" and place.actions == (Place(3, 1.5),) and abs(place.target_m[0] - 10) < 0.02
    assert d.rally_m and abs(d.rally_m[0][1] + 3.0) < 0.02  # 3 m east = y -3 (west positive)
    t = plan_route(read_plan(EX + "two-stop-drops.plan"))
    assert [leg.kind for leg in t.legs] == ["waypoint", "waypoint", "land"]
    assert [a.amount_kg for _, a in t.releases()] == [0.015, 0.015]  # 0.085 kg -> 0.055 kg: above the paper floor
    assert abs(t.legs[1].target_m[1] - 5.0) < 0.02 and t.legs[2].target_m[2] == 0.0
    assert all(leg.speed_m_s == 0.5 for leg in t.legs)


def test_global_frames_agree_with_local():
    from longline.base import geodetic as g

    lat, lon, _alt = g.ned_to_geodetic(g.GeoOrigin(*HOME), 7.0, -4.0, -(HOME.alt_m + 3.0) + HOME.alt_m)
    rel = mi.global_item(0, mi.NAV_WAYPOINT, lat, lon, 3.0)
    amsl = mi.global_item(0, mi.NAV_WAYPOINT, lat, lon, HOME.alt_m + 3.0, frame=mi.FRAME_GLOBAL_INT)
    for it in (rel, amsl):
        n, e, d = mi.item_ned(it, HOME, (0, 0, 0))
        assert abs(n - 7.0) < 0.01 and abs(e + 4.0) < 0.01 and abs(d + 3.0) < 1e-9
    with pytest.raises(mi.ItemError, match="home"):
        mi.item_ned(rel, None, (0, 0, 0))
