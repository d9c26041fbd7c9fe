"""Geofences: the zones of a plan (QGroundControl ``geoFence``, MAVLink fence items) and pure
checks on them, horizontal only (fences here have no altitude band).

Zones are stored geodetically (:class:`Fence`) and checked in the world frame's horizontal
plane (x north, y west, metres about home: :class:`LocalFence`, from :func:`to_local`).

Semantics (MAVLink's NAV_FENCE_* items, param2 "inclusion group"): the vehicle must be inside
every inclusion zone of at least one group; a plan read from QGroundControl has one group (0),
so inside *all* its inclusion zones. It must be outside every exclusion zone. A point on a
boundary counts as inside (conservative for exclusions). ``margin_m`` grows exclusion zones and
shrinks inclusion zones by that distance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

XY = tuple[float, float]


class PolygonZone(NamedTuple):
    vertices: tuple[XY, ...]  # (lat_deg, lon_deg), ≥ 3, not closed (first != last)
    inclusion: bool
    group: int = 0


class CircleZone(NamedTuple):
    center: XY  # (lat_deg, lon_deg)
    radius_m: float
    inclusion: bool
    group: int = 0


class Fence(NamedTuple):
    polygons: tuple[PolygonZone, ...] = ()
    circles: tuple[CircleZone, ...] = ()
    breach_return: tuple[float, float, float] | None = None  # (lat, lon, alt) QGC's breachReturn


class LocalPolygon(NamedTuple):
    vertices_m: tuple[XY, ...]  # world frame (x north, y west) [m]
    inclusion: bool
    group: int = 0


class LocalCircle(NamedTuple):
    center_m: XY
    radius_m: float
    inclusion: bool
    group: int = 0


class LocalFence(NamedTuple):
    polygons: tuple[LocalPolygon, ...] = ()
    circles: tuple[LocalCircle, ...] = ()

    @property
    def zones(self) -> tuple[LocalPolygon | LocalCircle, ...]:
        return self.polygons + self.circles


def to_local(fence: Fence, home) -> LocalFence:
    """The fence in the world frame about ``home`` (a :class:`mission.route.Home`)."""
    from longline.base.frames import world_from_ned
    from mission.items import geodetic

    g = geodetic()
    origin = g.GeoOrigin(*home)

    def xy(lat: float, lon: float) -> XY:
        w = world_from_ned(tuple(g.geodetic_to_ned_m(origin, lat, lon, home[2])))
        return (w[0], w[1])

    return LocalFence(tuple(LocalPolygon(tuple(xy(*v) for v in p.vertices), p.inclusion, p.group)
                            for p in fence.polygons),
                      tuple(LocalCircle(xy(*c.center), c.radius_m, c.inclusion, c.group) for c in fence.circles))


# --- plane geometry -------------------------------------------------------------------------
def _cross(o: XY, a: XY, b: XY) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def point_segment_distance(p: XY, a: XY, b: XY) -> float:
    dx, dy = b[0] - a[0], b[1] - a[1]
    n = dx * dx + dy * dy
    t = 0.0 if n == 0.0 else max(0.0, min(1.0, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / n))
    return math.hypot(p[0] - a[0] - t * dx, p[1] - a[1] - t * dy)


#: closer than this is touching [m] (1 nm, far below any position's resolution): an exact zero
#: fails on rounding where a path runs through a vertex (a diagonal through a box's corners)
TOUCH_M = 1e-9


def segments_intersect(a: XY, b: XY, c: XY, d: XY) -> bool:
    """Closed segments ab and cd share a point (touching counts, within ``TOUCH_M``)."""
    d1, d2, d3, d4 = _cross(c, d, a), _cross(c, d, b), _cross(a, b, c), _cross(a, b, d)
    if ((d1 > 0 > d2) or (d1 < 0 < d2)) and ((d3 > 0 > d4) or (d3 < 0 < d4)):
        return True
    return (point_segment_distance(a, c, d) <= TOUCH_M or point_segment_distance(b, c, d) <= TOUCH_M
            or point_segment_distance(c, a, b) <= TOUCH_M or point_segment_distance(d, a, b) <= TOUCH_M)


def segment_segment_distance(a: XY, b: XY, c: XY, d: XY) -> float:
    if segments_intersect(a, b, c, d):
        return 0.0
    return min(point_segment_distance(a, c, d), point_segment_distance(b, c, d),
               point_segment_distance(c, a, b), point_segment_distance(d, a, b))


def _edges(v: Sequence[XY]):
    return ((v[i], v[(i + 1) % len(v)]) for i in range(len(v)))


def point_in_polygon(p: XY, vertices: Sequence[XY]) -> bool:
    """Even-odd rule; a point on an edge (within ``TOUCH_M``) is inside."""
    if any(point_segment_distance(p, a, b) <= TOUCH_M for a, b in _edges(vertices)):
        return True
    inside = False
    for a, b in _edges(vertices):
        if (a[1] > p[1]) != (b[1] > p[1]):
            x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
            if p[0] < x:
                inside = not inside
    return inside


def _dist_to_boundary(p: XY, z: LocalPolygon | LocalCircle) -> float:
    if isinstance(z, LocalCircle):
        return abs(math.hypot(p[0] - z.center_m[0], p[1] - z.center_m[1]) - z.radius_m)
    return min(point_segment_distance(p, a, b) for a, b in _edges(z.vertices_m))


def in_zone(p: XY, z: LocalPolygon | LocalCircle, margin_m: float = 0.0) -> bool:
    """Inside the zone grown by ``margin_m`` (shrunk when negative)."""
    if isinstance(z, LocalCircle):
        return math.hypot(p[0] - z.center_m[0], p[1] - z.center_m[1]) <= z.radius_m + margin_m
    inside = point_in_polygon(p, z.vertices_m)
    if margin_m == 0.0:
        return inside
    d = _dist_to_boundary(p, z)
    return (inside or d <= margin_m) if margin_m > 0 else (inside and d >= -margin_m)


# --- checks ----------------------------------------------------------------------------------
def inside_inclusion(fence: LocalFence, p: XY, margin_m: float = 0.0) -> bool:
    """Is ``p`` inside the inclusion fence (True when the fence has no inclusion zone)?"""
    groups: dict[int, list] = {}
    for z in fence.zones:
        if z.inclusion:
            groups.setdefault(z.group, []).append(z)
    if not groups:
        return True
    return any(all(in_zone(p, z, -margin_m) for z in zs) for zs in groups.values())


def outside_exclusions(fence: LocalFence, p: XY, margin_m: float = 0.0) -> bool:
    return not any(in_zone(p, z, margin_m) for z in fence.zones if not z.inclusion)


def segment_crosses_zone(z: LocalPolygon | LocalCircle, a: XY, b: XY, margin_m: float = 0.0) -> bool:
    """Does segment ab touch the zone grown by ``margin_m`` (≥ 0)?"""
    if isinstance(z, LocalCircle):
        return point_segment_distance(z.center_m, a, b) <= z.radius_m + margin_m
    if point_in_polygon(a, z.vertices_m) or point_in_polygon(b, z.vertices_m):
        return True
    return any(segment_segment_distance(a, b, c, d) <= margin_m for c, d in _edges(z.vertices_m))


def segment_crosses_exclusion(fence: LocalFence, a: XY, b: XY,
                              margin_m: float = 0.0) -> LocalPolygon | LocalCircle | None:
    """The first exclusion zone that segment ab crosses or touches (None: clear)."""
    return next((z for z in fence.zones if not z.inclusion and segment_crosses_zone(z, a, b, margin_m)), None)


def _segment_in_zone(z: LocalPolygon | LocalCircle, a: XY, b: XY, margin_m: float) -> bool:
    if not (in_zone(a, z, -margin_m) and in_zone(b, z, -margin_m)):
        return False
    if isinstance(z, LocalCircle):  # convex: the endpoints decide
        return True
    # a non-convex polygon: the segment must not cross an edge, nor come closer than the margin
    for c, d in _edges(z.vertices_m):
        dist = segment_segment_distance(a, b, c, d)
        if dist < margin_m or (dist <= TOUCH_M and not _touches_only(a, b, c, d, z)):
            return False
    return True


def _touches_only(a: XY, b: XY, c: XY, d: XY, z: LocalPolygon) -> bool:
    """Segment ab meets edge cd but stays inside: its midpoint pieces are inside the polygon."""
    for t in (0.25, 0.5, 0.75):
        m = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
        if not point_in_polygon(m, z.vertices_m):
            return False
    return True


def segment_leaves_inclusion(fence: LocalFence, a: XY, b: XY, margin_m: float = 0.0,
                             step_m: float = 0.05) -> bool:
    """Does any point of segment ab lie outside the inclusion fence? Exact when one group holds
    the whole segment; otherwise (a path through several groups' union) sampled every ``step_m``."""
    groups: dict[int, list] = {}
    for z in fence.zones:
        if z.inclusion:
            groups.setdefault(z.group, []).append(z)
    if not groups:
        return False
    if any(all(_segment_in_zone(z, a, b, margin_m) for z in zs) for zs in groups.values()):
        return False
    n = max(1, math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / step_m))
    return not all(inside_inclusion(fence, (a[0] + i / n * (b[0] - a[0]), a[1] + i / n * (b[1] - a[1])),
                                    margin_m) for i in range(n + 1))


def check_path(fence: LocalFence, points: Sequence[XY], margin_m: float = 0.0) -> str | None:
    """None if the polyline through ``points`` stays inside the inclusion fence and clear of
    every exclusion zone; else a sentence naming the leg and the zone."""
    for i in range(len(points) - 1):
        a, b = points[i], points[i + 1]
        z = segment_crosses_exclusion(fence, a, b, margin_m)
        if z is not None:
            kind = "circle" if isinstance(z, LocalCircle) else "polygon"
            idx = (fence.circles if kind == "circle" else fence.polygons).index(z)
            return f"leg {i + 1} ({a[0]:.1f}, {a[1]:.1f}) → ({b[0]:.1f}, {b[1]:.1f}) m crosses exclusion {kind} {idx}"
        if segment_leaves_inclusion(fence, a, b, margin_m):
            return f"leg {i + 1} ({a[0]:.1f}, {a[1]:.1f}) → ({b[0]:.1f}, {b[1]:.1f}) m leaves the inclusion fence"
    if len(points) == 1 and not (inside_inclusion(fence, points[0], margin_m)
                                 and outside_exclusions(fence, points[0], margin_m)):
        return f"point ({points[0][0]:.1f}, {points[0][1]:.1f}) m is outside the fence"
    return None
