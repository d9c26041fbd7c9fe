"""MAVLink mission items <-> longline's route: which items and frames longline flies, and the
one copy of the rules that accept or refuse them.

The rules are used three times: by the plant's mission store (``sitl_plant/mission_store.py``,
which is given :func:`check_item` / :func:`check_mission` by the server that wires it, so the
store answers a refused item with the protocol's MAV_MISSION_* code), by the .plan reader and
by :func:`to_route`, which turns an accepted mission into a :class:`mission.route.Route` in the
paper's world frame (x north, y west, z up) about the home position. docs/mission-protocol.md
lists the mapping and what is refused.

Wire conventions kept here (MISSION_ITEM_INT): global frames carry ``x``/``y`` as degrees × 1e7
(int32) and ``z`` in metres (relative to home or AMSL by frame); local frames carry ``x``/``y``
as metres × 1e4 and ``z`` in metres, NED. NED → world goes through the frame module
(``longline.base.frames.world_from_ned``); geodetic → NED through the geodetic module.
This module imports neither pymavlink nor anything of the plant.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

from longline.base.frames import world_from_ned
from mission.route import Home, Leg, Place, Release, Route, Takeoff

# --- MAVLink numbers used here (common.xml) --------------------------------------------
NAV_WAYPOINT, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF = 16, 20, 21, 22
NAV_PAYLOAD_PLACE, DO_CHANGE_SPEED, DO_GRIPPER, DO_WINCH = 94, 178, 211, 42600
FENCE_RETURN_POINT, FENCE_POLY_INCL, FENCE_POLY_EXCL, FENCE_CIRCLE_INCL, FENCE_CIRCLE_EXCL = \
    5000, 5001, 5002, 5003, 5004
RALLY_POINT = 5100

FRAME_GLOBAL, FRAME_LOCAL_NED, FRAME_MISSION, FRAME_GLOBAL_REL = 0, 1, 2, 3
FRAME_GLOBAL_INT, FRAME_GLOBAL_REL_INT, FRAME_LOCAL_OFFSET_NED = 5, 6, 7
GLOBAL_AMSL = frozenset({FRAME_GLOBAL, FRAME_GLOBAL_INT})
GLOBAL_REL = frozenset({FRAME_GLOBAL_REL, FRAME_GLOBAL_REL_INT})
GLOBAL = GLOBAL_AMSL | GLOBAL_REL
LOCAL = frozenset({FRAME_LOCAL_NED, FRAME_LOCAL_OFFSET_NED})
POSITION_FRAMES = GLOBAL | LOCAL

MISSION, FENCE, RALLY = 0, 1, 2  # MAV_MISSION_TYPE

# MAV_MISSION_RESULT
ACCEPTED, ERROR, UNSUPPORTED_FRAME, UNSUPPORTED, NO_SPACE, INVALID = 0, 1, 2, 3, 4, 5
INVALID_PARAM1, INVALID_PARAM2, INVALID_PARAM3, INVALID_PARAM4 = 6, 7, 8, 9
INVALID_PARAM5_X, INVALID_PARAM6_Y, INVALID_PARAM7, INVALID_SEQUENCE, DENIED, CANCELLED = \
    10, 11, 12, 13, 14, 15

GRIPPER_RELEASE, GRIPPER_GRAB = 0, 1
WINCH_DELIVER = 4
SPEED_AIR, SPEED_GROUND = 0, 1

MAX_SPEED_M_S = 20.0  # DO_CHANGE_SPEED above this is refused
MAX_HOLD_S = 3600.0
MAX_RELEASE_KG = 100.0
MAX_LOCAL_M = 1e5  # as mission.schema.PointM
MAX_REL_ALT_M = 1e4
ALT_AMSL_RANGE_M = (-1000.0, 2e4)
DEG_E7 = 1e7
LOCAL_E4 = 1e4

NAMES = {16: "NAV_WAYPOINT", 17: "NAV_LOITER_UNLIM", 18: "NAV_LOITER_TURNS", 19: "NAV_LOITER_TIME",
         20: "NAV_RETURN_TO_LAUNCH", 21: "NAV_LAND", 22: "NAV_TAKEOFF", 31: "NAV_LOITER_TO_ALT",
         84: "NAV_VTOL_TAKEOFF", 85: "NAV_VTOL_LAND", 93: "NAV_DELAY", 94: "NAV_PAYLOAD_PLACE",
         112: "CONDITION_DELAY", 177: "DO_JUMP", 178: "DO_CHANGE_SPEED", 183: "DO_SET_SERVO",
         189: "DO_LAND_START", 201: "DO_SET_ROI", 206: "DO_SET_CAM_TRIGG_DIST", 211: "DO_GRIPPER",
         530: "SET_CAMERA_MODE", 2000: "IMAGE_START_CAPTURE", 42600: "DO_WINCH",
         5000: "NAV_FENCE_RETURN_POINT", 5001: "NAV_FENCE_POLYGON_VERTEX_INCLUSION",
         5002: "NAV_FENCE_POLYGON_VERTEX_EXCLUSION", 5003: "NAV_FENCE_CIRCLE_INCLUSION",
         5004: "NAV_FENCE_CIRCLE_EXCLUSION", 5100: "NAV_RALLY_POINT"}
RESULT_NAMES = {0: "ACCEPTED", 1: "ERROR", 2: "UNSUPPORTED_FRAME", 3: "UNSUPPORTED", 4: "NO_SPACE",
                5: "INVALID", 6: "INVALID_PARAM1", 7: "INVALID_PARAM2", 8: "INVALID_PARAM3",
                9: "INVALID_PARAM4", 10: "INVALID_PARAM5_X", 11: "INVALID_PARAM6_Y", 12: "INVALID_PARAM7",
                13: "INVALID_SEQUENCE", 14: "DENIED", 15: "OPERATION_CANCELLED"}
NAV_COMMANDS = frozenset({NAV_WAYPOINT, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF, NAV_PAYLOAD_PLACE})


def command_name(cmd: Any) -> str:
    return f"MAV_CMD_{NAMES[cmd]}" if cmd in NAMES else f"command {cmd}"


class MissionItem(NamedTuple):
    """One item as MISSION_ITEM_INT carries it (the same field names, so a store's message tuple
    or a pymavlink message converts with ``MissionItem(**fields)``)."""

    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    autocontinue: int = 1
    current: int = 0
    mission_type: int = MISSION


def as_item(obj: Any) -> MissionItem:
    """A :class:`MissionItem` from anything with MISSION_ITEM_INT's attribute names."""
    return MissionItem(*(getattr(obj, f) for f in MissionItem._fields))


class Refusal(NamedTuple):
    """Why an item or a mission is refused: the MAV_MISSION_RESULT and a sentence naming it."""

    seq: int
    result: int
    reason: str

    def __str__(self) -> str:
        return f"item {self.seq}: {self.reason} (MAV_MISSION_{RESULT_NAMES.get(self.result, self.result)})"


class ItemError(ValueError):
    """A mission that longline cannot fly; ``refusal`` carries the protocol's code."""

    def __init__(self, refusal: Refusal):
        super().__init__(str(refusal))
        self.refusal = refusal


# --- checks ------------------------------------------------------------------------------
def _finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _nan_or(v: Any, ok) -> bool:
    return (isinstance(v, float) and math.isnan(v)) or (_finite(v) and ok(v))


def _check_position(it: MissionItem, name: str, here_ok: bool) -> Refusal | None:
    s = it.seq
    if it.frame not in POSITION_FRAMES:
        return Refusal(s, UNSUPPORTED_FRAME, f"{name}: frame {it.frame} is not supported (use "
                       "MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, GLOBAL_INT, LOCAL_NED or LOCAL_OFFSET_NED)")
    if not _is_int(it.x) or not _is_int(it.y):
        return Refusal(s, INVALID_PARAM5_X if not _is_int(it.x) else INVALID_PARAM6_Y,
                       f"{name}: x/y must be integers on the wire (got {it.x!r}, {it.y!r})")
    if not _finite(it.z):
        return Refusal(s, INVALID_PARAM7, f"{name}: altitude/z {it.z!r} is not a finite number")
    if it.frame in GLOBAL:
        if abs(it.x) > 90 * DEG_E7:
            return Refusal(s, INVALID_PARAM5_X, f"{name}: latitude {it.x / DEG_E7:g}° outside ±90°")
        if abs(it.y) > 180 * DEG_E7:
            return Refusal(s, INVALID_PARAM6_Y, f"{name}: longitude {it.y / DEG_E7:g}° outside ±180°")
        if it.x == 0 and it.y == 0 and not here_ok:
            return Refusal(s, INVALID_PARAM5_X, f"{name}: latitude and longitude 0 is not a place to fly to")
        lo, hi = ALT_AMSL_RANGE_M if it.frame in GLOBAL_AMSL else (-MAX_REL_ALT_M, MAX_REL_ALT_M)
        if not lo <= it.z <= hi:
            return Refusal(s, INVALID_PARAM7, f"{name}: altitude {it.z:g} m outside {lo:g} … {hi:g} m")
    else:
        for v, code, axis in ((it.x, INVALID_PARAM5_X, "x"), (it.y, INVALID_PARAM6_Y, "y")):
            if abs(v) > MAX_LOCAL_M * LOCAL_E4:
                return Refusal(s, code, f"{name}: {axis} {v / LOCAL_E4:g} m outside ±{MAX_LOCAL_M:g} m")
        if abs(it.z) > MAX_REL_ALT_M:
            return Refusal(s, INVALID_PARAM7, f"{name}: z {it.z:g} m outside ±{MAX_REL_ALT_M:g} m")
    return None


def _check_mission_item(it: MissionItem) -> Refusal | None:
    s, c, name = it.seq, it.command, command_name(it.command)
    p1, p2, p3 = it.param1, it.param2, it.param3
    if c in (NAV_TAKEOFF, NAV_LAND):
        r = _check_position(it, name, here_ok=True)
        if r:
            return r
        if c == NAV_LAND and not _nan_or(p2, lambda v: v == 0):
            return Refusal(s, INVALID_PARAM2, f"{name}: precision landing (param2 = {p2!r}) is not supported")
        return None
    if c == NAV_WAYPOINT:
        if not _nan_or(p1, lambda v: 0 <= v <= MAX_HOLD_S):
            return Refusal(s, INVALID_PARAM1, f"{name}: hold time {p1!r} s outside 0 … {MAX_HOLD_S:g} s")
        if not _nan_or(p2, lambda v: 0 <= v <= 1000):
            return Refusal(s, INVALID_PARAM2, f"{name}: acceptance radius {p2!r} m outside 0 … 1000 m")
        if not _nan_or(p3, lambda v: v == 0):
            return Refusal(s, INVALID_PARAM3, f"{name}: pass-by/orbit radius {p3!r} is not supported "
                           "(the load needs straight legs; corners are the automaton's)")
        return _check_position(it, name, here_ok=False)
    if c == NAV_PAYLOAD_PLACE:
        if not _nan_or(p1, lambda v: 0 <= v <= 1000):
            return Refusal(s, INVALID_PARAM1, f"{name}: maximum descent {p1!r} m outside 0 … 1000 m")
        return _check_position(it, name, here_ok=False)
    if c == NAV_RETURN_TO_LAUNCH:
        return None
    if c in (DO_CHANGE_SPEED, DO_GRIPPER, DO_WINCH):
        if it.frame not in POSITION_FRAMES | {FRAME_MISSION}:
            return Refusal(s, UNSUPPORTED_FRAME, f"{name}: frame {it.frame} is not supported")
        if c == DO_CHANGE_SPEED:
            if p1 not in (SPEED_AIR, SPEED_GROUND):
                return Refusal(s, INVALID_PARAM1, f"{name}: speed type {p1!r} is not supported "
                               "(0 airspeed or 1 ground speed: the horizontal speed of the legs)")
            if not (_finite(p2) and (p2 in (-1.0, -2.0) or 0 < p2 <= MAX_SPEED_M_S)):
                return Refusal(s, INVALID_PARAM2, f"{name}: speed {p2!r} m/s: give 0 < v ≤ {MAX_SPEED_M_S:g}, "
                               "-1 (no change) or -2 (default)")
            return None
        if c == DO_GRIPPER:
            if p2 != GRIPPER_RELEASE:
                return Refusal(s, INVALID_PARAM2, f"{name}: action {p2!r}: only release (0) is supported in a mission")
            if not _nan_or(p3, lambda v: 0 <= v <= MAX_RELEASE_KG):
                return Refusal(s, INVALID_PARAM3, f"{name}: released mass {p3!r} kg outside 0 … "
                               f"{MAX_RELEASE_KG:g} kg (longline's param3; 0 or NaN: the whole load)")
            return None
        if p2 != WINCH_DELIVER:
            return Refusal(s, INVALID_PARAM2, f"{name}: action {p2!r}: the cable has a fixed length; only "
                           "WINCH_DELIVER (4) maps (a payload place at the current waypoint)")
        return None
    return Refusal(s, UNSUPPORTED, f"{name} is not supported in a longline mission")


def _check_fence_item(it: MissionItem) -> Refusal | None:
    s, c, name = it.seq, it.command, command_name(it.command)
    if c not in (FENCE_RETURN_POINT, FENCE_POLY_INCL, FENCE_POLY_EXCL, FENCE_CIRCLE_INCL, FENCE_CIRCLE_EXCL):
        return Refusal(s, UNSUPPORTED, f"{name} is not a geofence item")
    if it.frame not in GLOBAL:
        return Refusal(s, UNSUPPORTED_FRAME, f"{name}: frame {it.frame}: geofence items need a global frame")
    if c in (FENCE_POLY_INCL, FENCE_POLY_EXCL) and not (_finite(it.param1) and it.param1 >= 3
                                                       and it.param1 == int(it.param1)):
        return Refusal(s, INVALID_PARAM1, f"{name}: vertex count {it.param1!r} must be a whole number ≥ 3")
    if c in (FENCE_CIRCLE_INCL, FENCE_CIRCLE_EXCL) and not (_finite(it.param1) and 0 < it.param1 <= 1e6):
        return Refusal(s, INVALID_PARAM1, f"{name}: radius {it.param1!r} m must be > 0")
    # vertices and circles carry no altitude (param7 reserved): only the return point's counts
    return _check_position(it if c == FENCE_RETURN_POINT else it._replace(z=0.0), name, here_ok=False)


def check_item(item: Any, mission_type: int = MISSION) -> Refusal | None:
    """None if longline accepts this one item, else why not (MAV_MISSION_* code and sentence).
    Never raises, whatever the fields hold."""
    try:
        it = as_item(item)
        if not _is_int(it.command) or not _is_int(it.frame):
            return Refusal(it.seq, UNSUPPORTED, f"command/frame must be integers (got {it.command!r}, {it.frame!r})")
        if mission_type == MISSION:
            return _check_mission_item(it)
        if mission_type == FENCE:
            return _check_fence_item(it)
        if mission_type == RALLY:
            if it.command != RALLY_POINT:
                return Refusal(it.seq, UNSUPPORTED, f"{command_name(it.command)} is not a rally point")
            return _check_position(it, command_name(it.command), here_ok=False) if it.frame in GLOBAL else \
                Refusal(it.seq, UNSUPPORTED_FRAME, f"rally point: frame {it.frame}: a global frame is needed")
        return Refusal(it.seq, UNSUPPORTED, f"mission type {mission_type!r} is not supported")
    except Exception as err:  # noqa: BLE001 - a malformed tuple is a refusal, not a crash
        return Refusal(getattr(item, "seq", -1) if isinstance(getattr(item, "seq", -1), int) else -1,
                       ERROR, f"malformed item: {type(err).__name__}: {err}")


def check_mission(items: Sequence[Any], mission_type: int = MISSION) -> Refusal | None:
    """The whole-mission rules (each item already passed :func:`check_item`); None: accepted."""
    try:
        its = [as_item(i) for i in items]
        for i, it in enumerate(its):
            if it.seq != i:
                return Refusal(it.seq, INVALID_SEQUENCE, f"item at position {i} carries seq {it.seq}")
        if not its:
            return None
        if mission_type == FENCE:
            return _check_fence_structure(its)
        if mission_type != MISSION:
            return None
        end = None
        legs = 0
        for it in its:
            name = command_name(it.command)
            if end is not None:
                return Refusal(it.seq, INVALID, f"{name} after the mission's end (item {end})")
            if it.command == NAV_TAKEOFF and (legs or it.seq != _first_nav(its)):
                return Refusal(it.seq, INVALID, f"{name}: a takeoff must be the first navigation item")
            if it.command in (NAV_WAYPOINT, NAV_PAYLOAD_PLACE):
                legs += 1
            if it.command in (DO_GRIPPER, DO_WINCH) and not legs:
                return Refusal(it.seq, INVALID, f"{name} before the first waypoint: a release needs a place")
            if it.command in (NAV_LAND, NAV_RETURN_TO_LAUNCH):
                end = it.seq
        if end is None:
            return Refusal(its[-1].seq, INVALID, "the mission must end with MAV_CMD_NAV_LAND or "
                           "MAV_CMD_NAV_RETURN_TO_LAUNCH (a slung load cannot hover forever)")
        return None
    except Exception as err:  # noqa: BLE001
        return Refusal(-1, ERROR, f"malformed mission: {type(err).__name__}: {err}")


def _first_nav(its: list[MissionItem]) -> int:
    return next((it.seq for it in its if it.command in NAV_COMMANDS), -1)


def _check_fence_structure(its: list[MissionItem]) -> Refusal | None:
    i = 0
    while i < len(its):
        it = its[i]
        if it.command in (FENCE_POLY_INCL, FENCE_POLY_EXCL):
            n = int(it.param1) if _finite(it.param1) else 0
            group = its[i:i + n]
            if n < 3 or len(group) < n or any(g.command != it.command or g.param1 != it.param1 for g in group):
                return Refusal(it.seq, INVALID, f"{command_name(it.command)}: the polygon announces {n} "
                               "vertices; the items that follow do not all belong to it")
            i += n
        else:
            i += 1
    return None


# --- items -> route ----------------------------------------------------------------------
def geodetic():
    """The geodetic module (``GeoOrigin``, ``geodetic_to_ned_m``, ``ned_to_geodetic``)."""
    for name in ("longline.base.geodetic", "longline.geodetic"):
        try:
            return importlib.import_module(name)
        except ModuleNotFoundError:
            continue
    raise ModuleNotFoundError("longline's geodetic module (longline/base/geodetic.py) is not installed")


def item_ned(it: MissionItem, home: Home | None, prev_ned: tuple[float, float, float]) -> tuple[float, float, float]:
    """The item's position in NED metres about home (``prev_ned``: the previous point, for
    LOCAL_OFFSET_NED)."""
    if it.frame in LOCAL:
        d = (it.x / LOCAL_E4, it.y / LOCAL_E4, float(it.z))
        if it.frame == FRAME_LOCAL_OFFSET_NED:
            return (prev_ned[0] + d[0], prev_ned[1] + d[1], prev_ned[2] + d[2])
        return d
    if home is None:
        raise ItemError(Refusal(it.seq, INVALID, f"{command_name(it.command)}: a global frame needs the "
                                "home position (plannedHomePosition or the vehicle's home)"))
    g = geodetic()
    alt = float(it.z) if it.frame in GLOBAL_AMSL else home.alt_m + float(it.z)
    return tuple(g.geodetic_to_ned_m(g.GeoOrigin(*home), it.x / DEG_E7, it.y / DEG_E7, alt))


@dataclass
class _LegDraft:
    seq: int
    kind: str
    target_m: tuple | None
    speed: float | None
    hold_s: float
    radius: float | None
    actions: list


def to_route(items: Iterable[Any], home: Home | None = None, rally_m: tuple = ()) -> Route:
    """The route of an accepted mission; :class:`ItemError` (naming the item) otherwise."""
    its = [as_item(i) for i in items]
    for it in its:
        r = check_item(it)
        if r:
            raise ItemError(r)
    r = check_mission(its)
    if r:
        raise ItemError(r)
    if not its:
        raise ItemError(Refusal(0, INVALID, "the mission is empty"))
    prev = (0.0, 0.0, 0.0)
    speed: float | None = None
    takeoff = None
    legs: list[_LegDraft] = []
    end, end_seq = "land", its[-1].seq
    for it in its:
        c = it.command
        here = it.frame in GLOBAL and it.x == 0 and it.y == 0
        if c == NAV_TAKEOFF:
            ned = item_ned(it, home, prev) if not here else item_ned(
                it._replace(frame=FRAME_LOCAL_NED, x=0, y=0, z=_rel_down(it, home)), home, prev)
            w = world_from_ned(ned)
            if w[2] <= 0.0:
                raise ItemError(Refusal(it.seq, INVALID_PARAM7, f"{command_name(c)}: altitude {w[2]:.2f} m "
                                        "is not above home"))
            takeoff = Takeoff(it.seq, None if here else (w[0], w[1]), w[2])
            prev = ned
        elif c in (NAV_WAYPOINT, NAV_PAYLOAD_PLACE):
            ned = item_ned(it, home, prev)
            hold = 0.0 if c == NAV_PAYLOAD_PLACE or math.isnan(it.param1) else float(it.param1)
            radius = None if c == NAV_PAYLOAD_PLACE or math.isnan(it.param2) or it.param2 == 0 else float(it.param2)
            acts = [] if c == NAV_WAYPOINT else [Place(it.seq, None if math.isnan(it.param1) or it.param1 == 0
                                                       else float(it.param1))]
            legs.append(_LegDraft(it.seq, "waypoint" if c == NAV_WAYPOINT else "payload_place",
                                  world_from_ned(ned), speed, hold, radius, acts))
            prev = ned
        elif c == NAV_LAND:
            if here:
                target = None
            else:
                ned = item_ned(it, home, prev)
                target = world_from_ned(ned)
            legs.append(_LegDraft(it.seq, "land", target, speed, 0.0, None, []))
        elif c == NAV_RETURN_TO_LAUNCH:
            end = "rtl"
            end_seq = it.seq
        elif c == DO_CHANGE_SPEED:
            speed = speed if it.param2 == -1.0 else None if it.param2 == -2.0 else float(it.param2)
        elif c == DO_GRIPPER:
            amt = None if math.isnan(it.param3) or it.param3 == 0 else float(it.param3)
            legs[-1].actions.append(Release(it.seq, amt))
        elif c == DO_WINCH:
            legs[-1].actions.append(Place(it.seq, None))
    if end == "land":
        end_seq = legs[-1].seq
    frozen = tuple(Leg(d.seq, d.kind, d.target_m, d.speed, d.hold_s, d.radius, tuple(d.actions)) for d in legs)
    return Route(takeoff, frozen, end, end_seq, home, tuple(rally_m))


def _rel_down(it: MissionItem, home: Home | None) -> float:
    """NED down of a takeoff "here" (lat/lon 0): its altitude above home, negated."""
    if it.frame in GLOBAL_AMSL:
        if home is None:
            raise ItemError(Refusal(it.seq, INVALID, "NAV_TAKEOFF: an AMSL altitude needs the home position"))
        return -(float(it.z) - home.alt_m)
    return -float(it.z)


# --- construction helpers (for the .plan writer and tests) -----------------------------------
def global_item(seq: int, command: int, lat_deg: float, lon_deg: float, alt_rel_m: float,
                params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
                frame: int = FRAME_GLOBAL_REL_INT) -> MissionItem:
    """An item at a geodetic point, altitude relative to home (default frame 6)."""
    return MissionItem(seq, frame, command, *map(float, params), round(lat_deg * DEG_E7),
                       round(lon_deg * DEG_E7), float(alt_rel_m))


def local_item(seq: int, command: int, ned_m: tuple[float, float, float],
               params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
               frame: int = FRAME_LOCAL_NED) -> MissionItem:
    """An item at a local NED point [m] (x, y encoded × 1e4)."""
    return MissionItem(seq, frame, command, *map(float, params), round(ned_m[0] * LOCAL_E4),
                       round(ned_m[1] * LOCAL_E4), float(ned_m[2]))


def do_item(seq: int, command: int, params: tuple[float, ...]) -> MissionItem:
    """A DO item (frame MAV_FRAME_MISSION), params 1-4."""
    p = tuple(map(float, params)) + (0.0,) * (4 - len(params))
    return MissionItem(seq, FRAME_MISSION, command, *p[:4], 0, 0, 0.0)
