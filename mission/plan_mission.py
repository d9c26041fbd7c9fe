"""A MAVLink mission (a :class:`mission.route.Route`: downloaded from an autopilot, or read
from a QGroundControl ``.plan``) as a longline :class:`mission.schema.Mission` that the
companion flies: the route's legs become the ``route:`` block (stop-and-go waypoints), its
geofence the ``geofence:`` block, the end its landing point. docs/mission-protocol.md,
"Flying a MAVLink mission".

Mapping (points are the vehicle's in the route, the load's in a mission; a hovering load hangs
straight below, so x/y carry over and the altitude sets the cruise height):

- start: the takeoff's x/y, else where the load rests (``start_xy``: the companion gives the
  load's measured position; default home);
- cruise height: the takeoff altitude (else the first leg's) − cable length = the load's
  height at the end of the paper's lift-off, β1 + β8²/2β9: β1 is set from it. Every leg must
  fly within ``ALT_TOLERANCE_M`` of that altitude (the automaton has one cruise height);
- NAV_WAYPOINT → a waypoint (its hold, its speed); DO_GRIPPER → ``release_kg`` (the whole load:
  ``all`` on the realistic plant, refused on the paper's); NAV_PAYLOAD_PLACE / DO_WINCH
  deliver → ``place: true`` (descend until the load touches down, rest, climb back), with the
  whole load released on the realistic plant (the paper's taut-cable plant keeps its load);
- NAV_LAND → the landing point (x/y 0/0: where the last waypoint is); NAV_RETURN_TO_LAUNCH →
  the landing point is the rally point nearest the last waypoint, else home;
- speeds: a leg's DO_CHANGE_SPEED, else ``cruise_speed_m_s`` if given, else β2 (a plan's
  cruiseSpeed / hoverSpeed are not taken: QGroundControl writes 15 / 5 m/s by default).
Everything else stays as in ``base`` (a mission whose vehicle, companion, plant and betas are
kept; default: every default).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from mission.route import Place, Release, Route

ALT_TOLERANCE_M = 0.25  # a leg's altitude may differ this much from the cruise altitude


class RouteError(ValueError):
    """A route that a longline mission cannot say; the message names the item."""


MissionError = RouteError  # (this module does not import mission.schema: schema imports it)


def _dump(m: Any) -> dict:
    """A base mission (``mission.schema.Mission``, or its fields as a mapping) without its
    geometry."""
    if m is None:
        return {}
    d = dict(m) if isinstance(m, dict) else m.model_dump(by_alias=True)
    for k in ("route", "geofence", "events", "landing_point"):
        d.pop(k, None)
    return d


def _defaults():
    from companion.params import Betas
    from sitl_plant.params import VehicleParams

    return Betas(), VehicleParams()


def _fence_block(fence) -> dict | None:
    """A ``mission.geofence.LocalFence`` as the mission's ``geofence:`` block."""
    if fence is None or not fence.zones:
        return None
    zones = [{"inclusion": p.inclusion, "polygon": [{"x_m": x, "y_m": y} for x, y in p.vertices_m]}
             for p in fence.polygons]
    zones += [{"inclusion": c.inclusion, "center": {"x_m": c.center_m[0], "y_m": c.center_m[1]},
               "radius_m": c.radius_m} for c in fence.circles]
    return {"zones": zones}


def mission_data(route: Route, base: Any = None, name: str = "mavlink-mission",
                 start_xy: tuple[float, float] | None = None, cruise_speed_m_s: float | None = None,
                 fence: Any = None) -> dict:
    """The mission's fields (a mapping ``parse_mission`` validates); ``MissionError`` names the
    item that cannot be said in a longline mission."""
    d = _dump(base)
    d["name"] = name
    d["phases"] = "full"
    d.pop("landing_point", None)
    b = dict(d.get("betas", {}))
    defaults, vdef = _defaults()
    realistic = (d.get("plant", {}) or {}).get("model", "paper") == "realistic"
    cable = (d.get("vehicle", {}) or {}).get("cable_length_m", vdef.cable_length_m)
    if not route.legs:
        raise MissionError(f"item {route.end_seq}: the mission has no waypoint to fly to")
    # start
    if route.takeoff is not None and route.takeoff.xy_m is not None:
        sx, sy = route.takeoff.xy_m
    else:
        sx, sy = start_xy if start_xy is not None else (0.0, 0.0)
    gz = float((d.get("start", {}) or {}).get("z_m", 0.0))
    d["start"] = {"x_m": float(sx), "y_m": float(sy), "z_m": gz}
    # cruise height -> beta1
    alt = route.takeoff.altitude_m if route.takeoff is not None else next(
        (lg.target_m[2] for lg in route.legs if lg.kind != "land" and lg.target_m is not None), None)
    if alt is None:
        raise MissionError("the mission gives no cruise altitude (a takeoff or a waypoint)")
    b8 = b.get("climb_rate_m_s", defaults.climb_rate_m_s)
    b9 = b.get("vertical_decel_m_s2", defaults.vertical_decel_m_s2)
    beta1 = alt - gz - cable - b8 ** 2 / (2.0 * b9)
    b6 = b.get("touchdown_height_m", defaults.touchdown_height_m)
    seq0 = route.takeoff.seq if route.takeoff is not None else route.legs[0].seq
    if not beta1 > b6:
        raise MissionError(f"item {seq0}: altitude {alt:.2f} m is too low for the load: it must exceed the cable "
                           f"length {cable:g} m + the lift-off overshoot {b8 ** 2 / (2 * b9):.2f} m + "
                           f"the touchdown height {b6:g} m")
    b["liftoff_height_m"] = round(beta1, 6)
    if cruise_speed_m_s is not None and math.isfinite(cruise_speed_m_s) and 0 < cruise_speed_m_s <= 20:
        b["cruise_speed_m_s"] = float(cruise_speed_m_s)
    d["betas"] = b
    # legs
    wps: list[dict] = []
    land_xy = None
    land_speed = None
    for lg in route.legs:
        if lg.target_m is not None and lg.kind != "land" and abs(lg.target_m[2] - alt) > ALT_TOLERANCE_M:
            raise MissionError(f"item {lg.seq}: altitude {lg.target_m[2]:.2f} m differs from the cruise altitude "
                               f"{alt:.2f} m (the load flies one cruise height; ±{ALT_TOLERANCE_M:g} m)")
        if lg.kind == "land":
            land_xy = None if lg.target_m is None else (lg.target_m[0], lg.target_m[1])
            land_speed = lg.speed_m_s
            if lg.target_m is not None and abs(lg.target_m[2] - gz) > ALT_TOLERANCE_M:
                raise MissionError(f"item {lg.seq}: a landing at {lg.target_m[2]:.2f} m; the ground is at {gz:g} m")
            continue
        w: dict[str, Any] = {"x_m": lg.target_m[0], "y_m": lg.target_m[1], "hold_s": lg.hold_s}
        if lg.speed_m_s is not None:
            w["speed_m_s"] = lg.speed_m_s
        kg = 0.0
        whole = False
        for a in lg.actions:
            if isinstance(a, Place):
                w["place"] = True
                whole = whole or realistic
            elif isinstance(a, Release):
                if a.amount_kg is None:
                    if not realistic:
                        raise MissionError(f"item {a.seq}: a whole-load release needs plant.model: realistic "
                                           "(the paper's taut-cable plant needs a load); give param3 = kg")
                    whole = True
                else:
                    kg += a.amount_kg
        if whole:
            w["release_kg"] = "all"
        elif kg > 0:
            w["release_kg"] = round(kg, 9)
        wps.append(w)
    if route.end == "rtl":
        last = (wps[-1]["x_m"], wps[-1]["y_m"]) if wps else (sx, sy)
        spots = [(p[0], p[1]) for p in route.rally_m] or [(0.0, 0.0)]
        land_xy = min(spots, key=lambda p: math.hypot(p[0] - last[0], p[1] - last[1]))
        land_speed = route.legs[-1].speed_m_s
    if land_xy is None:  # NAV_LAND "here": at the last waypoint
        if not wps:
            raise MissionError(f"item {route.end_seq}: a landing where the vehicle is, with no waypoint before it")
        w = wps.pop()
        if w.get("release_kg") is not None or w.get("place") or w.get("hold_s"):
            raise MissionError(f"item {route.end_seq}: a landing 'here' after a waypoint with a hold or a release: "
                               "give the landing point its position")
        land_xy, land_speed = (w["x_m"], w["y_m"]), w.get("speed_m_s", land_speed)
    d["landing_point"] = {"x_m": float(land_xy[0]), "y_m": float(land_xy[1]), "z_m": gz}
    if wps:
        d["route"] = {"waypoints": wps}
        if land_speed is not None:
            d["route"]["landing_speed_m_s"] = land_speed
    elif land_speed is not None:
        b["cruise_speed_m_s"] = land_speed
    fb = _fence_block(fence)
    if fb is not None:
        d["geofence"] = fb
    return d


def load_plan_data(path: str | Path, base: Any = None) -> dict:
    """A QGroundControl ``.plan`` as a longline mission's fields (its geofence and rally points
    too; ``mission.schema.load_mission`` validates them); :class:`RouteError` names the problem
    (the plan's JSON path, or the item)."""
    from mission import qgc_plan as q
    from mission.geofence import to_local
    from mission.items import ItemError

    path = Path(path)
    try:
        plan = q.read_plan(path)
        route = q.plan_route(plan)
    except (q.PlanError, ItemError) as err:
        raise RouteError(f"{path}: {err}") from None
    fence = to_local(plan.fence, plan.home) if plan.home is not None and (plan.fence.polygons or
                                                                         plan.fence.circles) else None
    # the plan's cruiseSpeed/hoverSpeed are QGroundControl's defaults for items without a speed
    # (15 / 5 m/s unless set): not taken; a leg flies its DO_CHANGE_SPEED, else beta2
    try:
        return mission_data(route, base, path.stem, None, None, fence)
    except RouteError as err:
        raise RouteError(f"{path}: {err}") from None
