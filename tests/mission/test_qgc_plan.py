"""QGroundControl .plan files (mission/qgc_plan.py)."""

from __future__ import annotations

import glob
import json
import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission import items as mi
from mission import qgc_plan as q
from mission.route import Home

PLANS = sorted(glob.glob("mission/examples/*.plan"))
HOME = Home(47.397742, 8.545594, 488.0)


@pytest.mark.parametrize("path", PLANS)
def test_plan_round_trip_is_byte_identical(path):
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    plan = q.loads(text, path)
    assert q.dumps(plan) == text
    again = q.loads(q.dumps(plan))
    assert again.items == plan.items or all(repr(a) == repr(b) for a, b in zip(again.items, plan.items))
    assert again.fence == plan.fence and again.rally == plan.rally and again.home == plan.home
    for it in plan.items:  # every example survives MAVLink's float32 params unchanged
        for v in (it.param1, it.param2, it.param3, it.param4, it.z):
            if not math.isnan(v):
                assert struct.unpack("<f", struct.pack("<f", v))[0] == v or it.command == mi.DO_GRIPPER


@pytest.mark.parametrize("path", PLANS)
def test_examples_are_accepted_and_fence_clear(path):
    from mission.geofence import check_path, to_local

    plan = q.read_plan(path)
    assert all(mi.check_item(i) is None for i in plan.items) and mi.check_mission(plan.items) is None
    route = q.plan_route(plan)
    pts = [(0.0, 0.0)] + [leg.target_m[:2] for leg in route.legs if leg.target_m]
    assert check_path(to_local(plan.fence, plan.home), pts) is None
    fi = q.fence_items(plan.fence)
    assert all(mi.check_item(i, mi.FENCE) is None for i in fi) and mi.check_mission(fi, mi.FENCE) is None
    assert q.fence_from_items(fi) == plan.fence._replace(breach_return=None)


@pytest.mark.parametrize("path", PLANS)
def test_examples_validate_as_shipped(path):
    """``longline validate FILE.plan``'s mission: a shipped plan is flyable as it stands (the
    two-stop plan's drops once left 0.035 kg, under the paper controller's floor)."""
    from mission.plan_mission import load_plan_data
    from mission.schema import parse_mission

    m = parse_mission(load_plan_data(path), path)
    assert m.route is not None and m.route.waypoints


def _base():
    return json.loads(open(PLANS[0], encoding="utf-8").read())


@pytest.mark.parametrize("edit, where", [
    (lambda d: d.update(fileType="Mission"), "fileType"),
    (lambda d: d["mission"]["items"][2]["params"].pop(), "mission.items[2].params"),
    (lambda d: d["mission"]["items"][1].update(type="ComplexItem", complexItemType="survey"), "mission.items[1]"),
    (lambda d: d["mission"]["items"][0]["params"].__setitem__(4, "north"), "mission.items[0].params[4]"),
    (lambda d: d["mission"]["items"][0].update(command=22.5), "mission.items[0].command"),
    (lambda d: d["mission"].update(plannedHomePosition=[95, 0, 0]), "mission.plannedHomePosition"),
    (lambda d: d["geoFence"]["polygons"][0]["polygon"].__delitem__(slice(0, 2)), "geoFence.polygons[0].polygon"),
    (lambda d: d["geoFence"]["circles"][0]["circle"].update(radius=-1), "geoFence.circles[0].circle.radius"),
    (lambda d: d["geoFence"]["circles"][0].pop("inclusion"), "geoFence.circles[0].inclusion"),
    (lambda d: d["rallyPoints"]["points"].append([1, 2]), "rallyPoints.points[1]"),
    (lambda d: d["mission"].pop("items"), "mission.items"),
])
def test_malformed_plans_name_the_path(edit, where):
    d = _base()
    edit(d)
    with pytest.raises(q.PlanError, match=r"^plan: " + where.replace("[", r"\[").replace("]", r"\]")):
        q.parse_plan(d)


def test_not_json():
    with pytest.raises(q.PlanError, match="not valid JSON"):
        q.loads("{", "x.plan")


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.sampled_from([16, 22, 21, 178, 211, 94, 20]), st.sampled_from([2, 3, 6, 1, 7]),
                          st.lists(st.one_of(st.floats(-1e3, 1e3), st.just(float("nan"))), min_size=4, max_size=4),
                          st.integers(-900_000_000, 900_000_000), st.integers(-1_800_000_000, 1_800_000_000),
                          st.floats(-1e3, 1e3)), max_size=20))
def test_items_plan_items_identical(raw):
    its = tuple(mi.MissionItem(i, f, c, *p, x, y, z) for i, (c, f, p, x, y, z) in enumerate(raw))
    its = tuple(it._replace(x=0, y=0) if it.frame == 2 else it for it in its)
    plan = q.Plan(its, HOME)
    back = q.loads(q.dumps(plan)).items
    assert [repr(b) for b in back] == [repr(a) for a in its]


def test_export_of_the_paper_mass_mission():
    from mission.schema import load_mission

    m = load_mission("mission/examples/paper-mass.yaml")
    plan = q.export_mission(m, HOME)
    cmds = [i.command for i in plan.items]
    assert cmds[0] == mi.NAV_TAKEOFF and cmds[-1] == mi.NAV_LAND and mi.DO_GRIPPER in cmds
    route = q.plan_route(q.loads(q.dumps(plan)))
    land = route.legs[-1].target_m
    assert abs(land[0] - m.landing.x_m) < 0.02 and abs(land[1] - m.landing.y_m) < 0.02
    (i, rel), = route.releases()
    assert abs(rel.amount_kg + m.events[0].mass_change_kg) < 1e-12
    assert abs(route.legs[i].target_m[0] - m.start.x_m - m.events[0].at_load_along_m) < 0.02
