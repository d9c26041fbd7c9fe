"""QGroundControl ``.plan`` files <-> mission items (:mod:`mission.items`), fences
(:mod:`mission.geofence`) and rally points; and a longline YAML mission exported as a plan.

Format (QGroundControl's dev guide, "Plan File Format"): a JSON object with ``fileType: "Plan"``,
``version: 1``, ``groundStation``, ``mission`` (``version 2``, ``firmwareType``, ``vehicleType``,
``cruiseSpeed``, ``hoverSpeed``, ``plannedHomePosition: [lat, lon, alt AMSL]``, ``items``),
optional ``geoFence`` (``version 2``: ``polygons: [{inclusion, polygon: [[lat, lon], ...],
version}]``, ``circles: [{inclusion, circle: {center: [lat, lon], radius}, version}]``,
``breachReturn``; version 1's single ``polygon`` is read as one inclusion polygon) and
``rallyPoints`` (``points: [[lat, lon, alt], ...]``). A ``SimpleItem`` is one MISSION_ITEM:
``command``, ``frame``, ``params`` (param1-4, x/lat, y/lon, z; ``null`` is NaN),
``autoContinue``. ``ComplexItem`` (survey, corridor scan ...) is refused.

Every error is a :class:`PlanError` naming the JSON path (``mission.items[3].params[4]``).
Written files are QGroundControl's layout: keys sorted, 4-space indent, integral numbers
without a fraction, so a plan written here reads back to the same items and writes the same
bytes.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mission import items as mi
from mission.geofence import CircleZone, Fence, PolygonZone
from mission.items import MissionItem
from mission.route import Home, Route

MAX_PLAN_CHARS = 5_000_000


class PlanError(ValueError):
    """A .plan that cannot be read or written; the message names the JSON path."""


@dataclass(frozen=True, slots=True)
class Plan:
    items: tuple[MissionItem, ...]
    home: Home | None = None
    fence: Fence = field(default_factory=Fence)
    rally: tuple[tuple[float, float, float], ...] = ()  # (lat, lon, alt relative to home)
    cruise_speed_m_s: float = 15.0
    hover_speed_m_s: float = 5.0
    firmware_type: int = 12  # MAV_AUTOPILOT_PX4
    vehicle_type: int = 2  # MAV_TYPE_QUADROTOR
    ground_station: str = "longline"


# --- reading ---------------------------------------------------------------------------------
def _num(v: Any, path: str, nan_ok: bool = False) -> float:
    if v is None and nan_ok:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise PlanError(f"{path}: a finite number is expected, got {v!r}")
    return float(v)


def _int(v: Any, path: str) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v != int(v):
        raise PlanError(f"{path}: a whole number is expected, got {v!r}")
    return int(v)


def _obj(v: Any, path: str) -> dict:
    if not isinstance(v, dict):
        raise PlanError(f"{path}: a JSON object is expected, got {type(v).__name__}")
    return v


def _list(v: Any, path: str) -> list:
    if not isinstance(v, list):
        raise PlanError(f"{path}: a JSON array is expected, got {type(v).__name__}")
    return v


def _latlon(v: Any, path: str, n: int = 2) -> tuple[float, ...]:
    v = _list(v, path)
    if len(v) != n:
        raise PlanError(f"{path}: [{'latitude, longitude' + (', altitude' if n == 3 else '')}] expected, "
                        f"got {len(v)} values")
    out = tuple(_num(x, f"{path}[{i}]") for i, x in enumerate(v))
    if abs(out[0]) > 90 or abs(out[1]) > 180:
        raise PlanError(f"{path}: latitude {out[0]:g} / longitude {out[1]:g} out of range")
    return out


def _encode_xy(frame: int, v: float, path: str) -> int:
    """A .plan's float param5/6 → MISSION_ITEM_INT's int32."""
    if math.isnan(v):
        return 0
    if frame in mi.GLOBAL:
        s = v * mi.DEG_E7
    elif frame in mi.LOCAL:
        s = v * mi.LOCAL_E4
    else:
        if v != int(v):
            raise PlanError(f"{path}: {v!r} in frame {frame} is sent as an integer; give a whole number")
        s = v
    if abs(s) > 2**31 - 1:
        raise PlanError(f"{path}: {v!r} does not fit MISSION_ITEM_INT (int32)")
    return round(s)


def _item(d: Any, seq: int, path: str) -> MissionItem:
    d = _obj(d, path)
    kind = d.get("type")
    if kind == "ComplexItem":
        raise PlanError(f"{path}: ComplexItem {d.get('complexItemType')!r} is not supported (longline flies "
                        "SimpleItems: one MAVLink item each)")
    if kind != "SimpleItem":
        raise PlanError(f"{path}.type: 'SimpleItem' expected, got {kind!r}")
    for k in ("command", "frame", "params"):
        if k not in d:
            raise PlanError(f"{path}.{k}: missing")
    cmd, frame = _int(d["command"], f"{path}.command"), _int(d["frame"], f"{path}.frame")
    params = _list(d["params"], f"{path}.params")
    if len(params) != 7:
        raise PlanError(f"{path}.params: 7 values expected (param1-4, x, y, z), got {len(params)}")
    p = [_num(x, f"{path}.params[{i}]", nan_ok=True) for i, x in enumerate(params)]
    ac = d.get("autoContinue", True)
    if not isinstance(ac, bool):
        raise PlanError(f"{path}.autoContinue: true or false expected, got {ac!r}")
    x = _encode_xy(frame, p[4], f"{path}.params[4]")
    y = _encode_xy(frame, p[5], f"{path}.params[5]")
    return MissionItem(seq, frame, cmd, p[0], p[1], p[2], p[3], x, y, p[6], int(ac))


def _fence(g: Any, path: str) -> Fence:
    g = _obj(g, path)
    polys, circles = [], []
    if "polygon" in g and "polygons" not in g:  # geoFence version 1
        verts = _list(g["polygon"], f"{path}.polygon")
        if verts:
            polys.append(PolygonZone(tuple(_latlon(v, f"{path}.polygon[{i}]") for i, v in enumerate(verts)), True))
    for i, z in enumerate(_list(g.get("polygons", []), f"{path}.polygons")):
        zp = f"{path}.polygons[{i}]"
        z = _obj(z, zp)
        inc = z.get("inclusion")
        if not isinstance(inc, bool):
            raise PlanError(f"{zp}.inclusion: true or false expected, got {inc!r}")
        verts = _list(z.get("polygon"), f"{zp}.polygon")
        if len(verts) < 3:
            raise PlanError(f"{zp}.polygon: at least 3 vertices expected, got {len(verts)}")
        polys.append(PolygonZone(tuple(_latlon(v, f"{zp}.polygon[{j}]") for j, v in enumerate(verts)), inc))
    for i, z in enumerate(_list(g.get("circles", []), f"{path}.circles")):
        zp = f"{path}.circles[{i}]"
        z = _obj(z, zp)
        inc = z.get("inclusion")
        if not isinstance(inc, bool):
            raise PlanError(f"{zp}.inclusion: true or false expected, got {inc!r}")
        c = _obj(z.get("circle"), f"{zp}.circle")
        r = _num(c.get("radius"), f"{zp}.circle.radius")
        if r <= 0:
            raise PlanError(f"{zp}.circle.radius: must be > 0, got {r:g}")
        circles.append(CircleZone(_latlon(c.get("center"), f"{zp}.circle.center"), r, inc))
    br = g.get("breachReturn")
    back = _latlon(br, f"{path}.breachReturn", 3) if isinstance(br, list) and len(br) == 3 else None
    return Fence(tuple(polys), tuple(circles), back)


def parse_plan(data: Any, source: str = "plan") -> Plan:
    """A parsed .plan (the JSON value) → :class:`Plan`; :class:`PlanError` names the path."""
    try:
        d = _obj(data, "(plan)")
        if d.get("fileType") != "Plan":
            raise PlanError(f"fileType: 'Plan' expected, got {d.get('fileType')!r}")
        if d.get("version") != 1:
            raise PlanError(f"version: 1 expected, got {d.get('version')!r}")
        m = _obj(d.get("mission"), "mission")
        its = _list(m.get("items"), "mission.items")
        items = tuple(_item(x, i, f"mission.items[{i}]") for i, x in enumerate(its))
        home = None
        if m.get("plannedHomePosition") is not None:
            home = Home(*_latlon(m["plannedHomePosition"], "mission.plannedHomePosition", 3))
        fence = _fence(d["geoFence"], "geoFence") if d.get("geoFence") is not None else Fence()
        rally = ()
        if d.get("rallyPoints") is not None:
            r = _obj(d["rallyPoints"], "rallyPoints")
            rally = tuple(_latlon(p, f"rallyPoints.points[{i}]", 3)
                          for i, p in enumerate(_list(r.get("points", []), "rallyPoints.points")))
        speeds = [_num(m.get(k, dflt), f"mission.{k}") for k, dflt in (("cruiseSpeed", 15), ("hoverSpeed", 5))]
        gs = d.get("groundStation", "")
        return Plan(items, home, fence, rally, speeds[0], speeds[1],
                    _int(m.get("firmwareType", 12), "mission.firmwareType"),
                    _int(m.get("vehicleType", 2), "mission.vehicleType"), gs if isinstance(gs, str) else "")
    except PlanError as err:
        raise PlanError(f"{source}: {err}") from None


def loads(text: str, source: str = "plan") -> Plan:
    if len(text) > MAX_PLAN_CHARS:
        raise PlanError(f"{source}: {len(text)} characters; a plan has at most {MAX_PLAN_CHARS}")
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as err:
        raise PlanError(f"{source}: not valid JSON: {err}") from None
    return parse_plan(data, source)


def read_plan(path: str | Path) -> Plan:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise PlanError(f"{path}: cannot read: {err}") from None
    return loads(text, str(path))


# --- writing ---------------------------------------------------------------------------------
def _j(v: float) -> Any:
    """A number as QGroundControl writes it: NaN as null, integral values without a fraction."""
    if isinstance(v, float):
        if math.isnan(v):
            return None
        if v == int(v) and abs(v) < 1e15 and not (v == 0 and math.copysign(1.0, v) < 0):  # keep -0.0
            return int(v)
    return v


def _decode_xy(frame: int, v: int) -> Any:
    if frame in mi.GLOBAL:
        return _j(v / mi.DEG_E7)
    if frame in mi.LOCAL:
        return _j(v / mi.LOCAL_E4)
    return v


def plan_dict(plan: Plan) -> dict:
    items = [{"autoContinue": bool(it.autocontinue), "command": it.command, "doJumpId": i + 1,
              "frame": it.frame, "params": [_j(it.param1), _j(it.param2), _j(it.param3), _j(it.param4),
                                            _decode_xy(it.frame, it.x), _decode_xy(it.frame, it.y), _j(it.z)],
              "type": "SimpleItem"} for i, it in enumerate(plan.items)]
    mission: dict[str, Any] = {"cruiseSpeed": _j(plan.cruise_speed_m_s), "firmwareType": plan.firmware_type,
                               "hoverSpeed": _j(plan.hover_speed_m_s), "items": items,
                               "vehicleType": plan.vehicle_type, "version": 2}
    if plan.home is not None:
        mission["plannedHomePosition"] = [_j(float(v)) for v in plan.home]
    f = plan.fence
    fence: dict[str, Any] = {
        "circles": [{"circle": {"center": [_j(c.center[0]), _j(c.center[1])], "radius": _j(c.radius_m)},
                     "inclusion": c.inclusion, "version": 1} for c in f.circles],
        "polygons": [{"inclusion": p.inclusion, "polygon": [[_j(a), _j(b)] for a, b in p.vertices],
                      "version": 1} for p in f.polygons],
        "version": 2}
    if f.breach_return is not None:
        fence["breachReturn"] = [_j(float(v)) for v in f.breach_return]
    return {"fileType": "Plan", "geoFence": fence, "groundStation": plan.ground_station, "mission": mission,
            "rallyPoints": {"points": [[_j(float(v)) for v in p] for p in plan.rally], "version": 2},
            "version": 1}


def dumps(plan: Plan) -> str:
    return json.dumps(plan_dict(plan), indent=4, sort_keys=True, allow_nan=False, ensure_ascii=False) + "\n"


def write_plan(plan: Plan, path: str | Path) -> None:
    Path(path).write_text(dumps(plan), encoding="utf-8")


# --- fence and rally as MAVLink items (MAV_MISSION_TYPE_FENCE / _RALLY) -------------------------
def fence_items(fence: Fence) -> tuple[MissionItem, ...]:
    """The fence as NAV_FENCE_* items (polygon vertices carry the vertex count in param1,
    circles the radius; frame GLOBAL_INT), ready for an upload of mission type FENCE."""
    out: list[MissionItem] = []
    for p in fence.polygons:
        cmd = mi.FENCE_POLY_INCL if p.inclusion else mi.FENCE_POLY_EXCL
        for lat, lon in p.vertices:
            out.append(mi.global_item(len(out), cmd, lat, lon, 0.0, (float(len(p.vertices)), float(p.group), 0, 0),
                                      mi.FRAME_GLOBAL_INT)._replace(mission_type=mi.FENCE))
    for c in fence.circles:
        cmd = mi.FENCE_CIRCLE_INCL if c.inclusion else mi.FENCE_CIRCLE_EXCL
        out.append(mi.global_item(len(out), cmd, c.center[0], c.center[1], 0.0, (c.radius_m, float(c.group), 0, 0),
                                  mi.FRAME_GLOBAL_INT)._replace(mission_type=mi.FENCE))
    return tuple(out)


def fence_from_items(items) -> Fence:
    """NAV_FENCE_* items (accepted by ``check_mission(..., FENCE)``) → :class:`Fence`."""
    its = [mi.as_item(i) for i in items]
    polys, circles, i = [], [], 0
    while i < len(its):
        it = its[i]
        if it.command in (mi.FENCE_POLY_INCL, mi.FENCE_POLY_EXCL):
            n = int(it.param1) if math.isfinite(it.param1) else 0
            if n < 3 or i + n > len(its):  # unchecked items: never loop or index past the list
                raise ValueError(f"fence item {it.seq}: the polygon announces {it.param1!r} vertices "
                                 f"({len(its) - i} items left)")
            polys.append(PolygonZone(tuple((v.x / mi.DEG_E7, v.y / mi.DEG_E7) for v in its[i:i + n]),
                                     it.command == mi.FENCE_POLY_INCL,
                                     int(it.param2) if it.command == mi.FENCE_POLY_INCL else 0))
            i += n
            continue
        if it.command in (mi.FENCE_CIRCLE_INCL, mi.FENCE_CIRCLE_EXCL):
            circles.append(CircleZone((it.x / mi.DEG_E7, it.y / mi.DEG_E7), float(it.param1),
                                      it.command == mi.FENCE_CIRCLE_INCL,
                                      int(it.param2) if it.command == mi.FENCE_CIRCLE_INCL else 0))
        i += 1
    return Fence(tuple(polys), tuple(circles))


def rally_items(points) -> tuple[MissionItem, ...]:
    return tuple(mi.global_item(i, mi.RALLY_POINT, lat, lon, alt)._replace(mission_type=mi.RALLY)
                 for i, (lat, lon, alt) in enumerate(points))


# --- plan -> route, and a longline mission -> plan ----------------------------------------------
def plan_route(plan: Plan, home: Home | None = None) -> Route:
    """The route of a plan (home: the vehicle's, else the plan's planned home). Rally points
    come along in the world frame. Raises :class:`mission.items.ItemError`."""
    home = home or plan.home
    rally = ()
    if plan.rally and home is not None:
        from longline.base.frames import world_from_ned

        g = mi.geodetic()
        o = g.GeoOrigin(*home)
        rally = tuple(world_from_ned(tuple(g.geodetic_to_ned_m(o, lat, lon, home.alt_m + alt)))
                      for lat, lon, alt in plan.rally)
    return mi.to_route(plan.items, home, rally)


def export_mission(mission, home: Home) -> Plan:
    """A longline mission (``mission.schema.Mission``, one leg start → landing point) as a plan
    about ``home`` (the world origin): TAKEOFF over the start to the cruise altitude, the
    cruise speed, a WAYPOINT + DO_GRIPPER(param3 = kg) at every along-track drop, LAND at the
    landing point. Item altitudes are the vehicle's: the load's cruise height (β1 + β8²/2β9)
    plus the cable length. Raises :class:`PlanError` for what a plan cannot say."""
    from longline.base.frames import ned_from_world

    if mission.phases != "full":
        raise PlanError("phases: a transit-only mission has no landing; only full missions export")
    b = mission.betas
    g = mi.geodetic()
    origin = g.GeoOrigin(*home)
    s, land = mission.start, mission.landing
    alt = s.z_m + b.liftoff_height_m + b.climb_rate_m_s ** 2 / (2 * b.vertical_decel_m_s2) + \
        mission.vehicle.cable_length_m
    dx, dy = land.x_m - s.x_m, land.y_m - s.y_m
    d = math.hypot(dx, dy)

    def geo(x: float, y: float) -> tuple[float, float]:
        lat, lon, _ = g.ned_to_geodetic(origin, *ned_from_world((x, y, 0.0)))
        return lat, lon

    out: list[MissionItem] = [mi.global_item(0, mi.NAV_TAKEOFF, *geo(s.x_m, s.y_m), alt)]
    out.append(mi.do_item(1, mi.DO_CHANGE_SPEED, (mi.SPEED_GROUND, b.cruise_speed_m_s, -1.0)))
    drops = []
    for i, ev in enumerate(mission.events):
        if ev.at_load_along_m is None:
            raise PlanError(f"events.{i}: a time-triggered mass change has no mission item (use at_load_along_m)")
        if ev.mass_change_kg >= 0:
            raise PlanError(f"events.{i}.mass_change_kg: a mass increase has no mission item (only releases)")
        if not 0 < ev.at_load_along_m < d:
            raise PlanError(f"events.{i}.at_load_along_m: {ev.at_load_along_m:g} m is not between the start "
                            f"and the landing point ({d:.2f} m)")
        drops.append((ev.at_load_along_m, -ev.mass_change_kg))
    for along, kg in sorted(drops):
        x, y = s.x_m + along * dx / d, s.y_m + along * dy / d
        out.append(mi.global_item(len(out), mi.NAV_WAYPOINT, *geo(x, y), alt))
        out.append(mi.do_item(len(out), mi.DO_GRIPPER, (1.0, mi.GRIPPER_RELEASE, kg)))
    out.append(mi.global_item(len(out), mi.NAV_LAND, *geo(land.x_m, land.y_m), land.z_m))
    return Plan(tuple(out), home, cruise_speed_m_s=b.cruise_speed_m_s, hover_speed_m_s=b.cruise_speed_m_s)
