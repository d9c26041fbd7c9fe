"""The mission file: schema (pydantic), validation and loading (YAML or JSON).

A mission says where the load starts and lands, how the automaton flies (the betas of
Table 4), which mass changes happen in flight, and — for the in-process simulator — the true
vehicle, the autopilot and the companion's parameters. Units are in the field names; every
field has a default where the paper gives one. ``longline params`` lists them all.

Loading is all-or-nothing: a file that is not valid YAML/JSON, has an unknown or mistyped
field, a NaN, a negative mass, or a landing point the automaton cannot reach raises
:class:`MissionError` whose message names each offending field.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import Field, ValidationError, model_validator

from companion.params import Betas, CompanionParams
from longline.base.params import Params, param
from sitl_plant.params import AutopilotParams, RealismParams, VehicleParams

SCHEMA = "longline.mission/1"


class MissionError(ValueError):
    """A mission file that cannot be flown; the message names the problem and the field."""


class PointM(Params):
    """A point in the world frame (NWU: x north, y west, z up) [m]."""

    x_m: float = param(0.0, "m", ge=-1e5, le=1e5)
    y_m: float = param(0.0, "m", ge=-1e5, le=1e5)
    z_m: float = param(0.0, "m", ge=-1e5, le=1e5)


class MassEvent(Params):
    """A change of the true load mass in flight; exactly one trigger."""

    at_time_s: float | None = param(None, "s", ge=0.0, doc="trigger: simulation time")
    at_load_along_m: float | None = param(None, "m", doc="trigger: load's along-track position "
                                                          "(the paper: x = 5 m)")
    mass_change_kg: float = param(..., "kg", ge=-100.0, le=100.0,  # required: no silent 0.02 kg (issue 16)
                                  doc="added to the true load mass (negative: a drop); required")

    @model_validator(mode="after")
    def _one_trigger(self) -> "MassEvent":
        if (self.at_time_s is None) == (self.at_load_along_m is None):
            raise ValueError("give exactly one of at_time_s or at_load_along_m")
        return self


# --- multi-leg route (issue 14 item 3; docs/automaton.md, "Multi-leg routes") ---------------
class WaypointSpec(Params):
    """An intermediate waypoint of a multi-leg route: where the load stops (stop-and-go) at its
    cruise height, horizontal position in the world frame (NWU) [m]."""

    x_m: float = param(0.0, "m", ge=-1e5, le=1e5)
    y_m: float = param(0.0, "m", ge=-1e5, le=1e5)
    speed_m_s: float | None = param(None, "m/s", gt=0.0, le=20.0,
                                    doc="cruise speed of the leg to this waypoint (None: betas.cruise_speed_m_s)")
    hold_s: float = param(0.0, "s", ge=0.0, le=3600.0, doc="hover at the waypoint, then release / place")
    release_kg: float | Literal["all"] | None = param(
        None, "kg", doc="load released after the hold: kg, or all (the whole load; realistic plant); None: none")
    place: bool = param(False, "-", doc="payload place: after the hold descend until the load touches "
                                        "down, rest, release, climb back (the paper's LO)")
    place_rest_s: float = param(1.0, "s", ge=0.0, le=600.0, doc="time the placed load rests before "
                                                                 "the release and the climb")
    settle_s: float = param(3.0, "s", ge=0.0, le=600.0, doc="hover after a release (not a place) "
                                                             "before the next leg: the mass estimate converges")

    @model_validator(mode="after")
    def _release(self) -> "WaypointSpec":
        r = self.release_kg
        if r is not None and r != "all" and not (0.0 < r <= 100.0):
            raise ValueError("release_kg: a mass in (0, 100] kg, all, or null")
        return self


class RouteSpec(Params):
    """A multi-leg route: ``start → waypoints… → landing_point``, every leg flown stop-and-go."""

    waypoints: list[WaypointSpec] = Field(min_length=1, max_length=100, description="intermediate "
                                          "waypoints in flight order", json_schema_extra={"unit": "-"})
    landing_speed_m_s: float | None = param(None, "m/s", gt=0.0, le=20.0,
                                            doc="cruise speed of the last leg (None: betas.cruise_speed_m_s)")


def _route_check(m: "Mission") -> None:
    """The route's own rules (called by ``Mission._feasible``): a full mission, legs ≥ 0.05 m,
    a whole-load release only on the realistic plant and only at the last release."""
    rt = m.route
    if rt is None:
        return
    if m.phases != "full":
        raise ValueError("route: a multi-leg route needs phases: full")
    try:
        m.route_legs  # noqa: B018 - builds the table (leg lengths, speeds)
    except ValueError as err:
        raise ValueError(f"route.waypoints: {err} (the last leg ends at landing_point)") from None
    for i, w in enumerate(rt.waypoints):
        if w.release_kg == "all" and full_release_refusal(m) is not None:
            raise ValueError(f"route.waypoints.{i}.release_kg: all (a whole-load release): "
                             f"{full_release_refusal(m)}")
        if w.release_kg == "all" and any(v.release_kg is not None for v in rt.waypoints[i + 1:]):
            raise ValueError(f"route.waypoints.{i}.release_kg: nothing is left to release after all")


EV_WAYPOINT_KIND = 2  # longline.sim.kernel.EV_WAYPOINT: fires when the automaton's leg > value - 1
# --- end of the multi-leg route block ---------------------------------------------------------


# --- geofence (issue 14 item 5; docs/mission-protocol.md, "Geofence in flight") ---------------
class XYM(Params):
    """A horizontal point in the world frame (NWU) [m]."""

    x_m: float = param(0.0, "m", ge=-1e5, le=1e5)
    y_m: float = param(0.0, "m", ge=-1e5, le=1e5)


class FenceZoneSpec(Params):
    """One fence zone in the world frame: a polygon (``polygon``, ≥ 3 vertices) or a circle
    (``center`` and ``radius_m``)."""

    inclusion: bool = param(True, "-", doc="True: the load must stay inside; False: it must stay out")
    polygon: list[XYM] | None = param(None, "m", doc="vertices in order (not closed)")
    center: XYM | None = param(None, "m", doc="circle centre")
    radius_m: float | None = param(None, "m", gt=0.0, le=1e6, doc="circle radius")

    @model_validator(mode="after")
    def _shape(self) -> "FenceZoneSpec":
        if (self.polygon is None) == (self.center is None) or (self.center is None) != (self.radius_m is None):
            raise ValueError("give either polygon (≥ 3 vertices) or center and radius_m")
        if self.polygon is not None and len(self.polygon) < 3:
            raise ValueError("polygon: at least 3 vertices")
        return self


class GeofenceSpec(Params):
    """The mission's geofence (a QGroundControl plan's ``geoFence``, in the world frame): the
    route (start → waypoints → landing point) must stay inside every inclusion zone and clear
    of every exclusion zone by ``margin_m`` (checked on upload and start); in flight the
    companion aborts (hold, then land) when the load leaves the inclusion fence."""

    zones: list[FenceZoneSpec] = Field(min_length=1, max_length=1000, description="fence zones",
                                       json_schema_extra={"unit": "-"})
    margin_m: float = param(0.0, "m", ge=0.0, le=1e3, doc="clearance the planned route must keep")

    def local(self):
        """As ``mission.geofence.LocalFence`` (one inclusion group)."""
        from mission.geofence import LocalCircle, LocalFence, LocalPolygon

        polys = tuple(LocalPolygon(tuple((v.x_m, v.y_m) for v in z.polygon), z.inclusion)
                      for z in self.zones if z.polygon is not None)
        circles = tuple(LocalCircle((z.center.x_m, z.center.y_m), z.radius_m, z.inclusion)
                        for z in self.zones if z.center is not None)
        return LocalFence(polys, circles)


def _fence_check(m: "Mission") -> None:
    if m.geofence is None:
        return
    from mission.geofence import check_path

    s, lp = m.start, m.landing
    pts = [(s.x_m, s.y_m)] + [(w.x_m, w.y_m) for w in (m.route.waypoints if m.route else [])] + [(lp.x_m, lp.y_m)]
    why = check_path(m.geofence.local(), pts, m.geofence.margin_m)
    if why is not None:
        raise ValueError(f"geofence: the route is refused: {why}")
# --- end of the geofence block ----------------------------------------------------------------


# --- the flyable-mass rule (issues 12 item 3, 16 items 1-2): ONE rule for validate, sim, fly and
# the companion's release-load check. A load mass left by drops must be above the controller's
# floor, or exactly 0 (a full release: realistic plant, robust controller). docs/robust-control.md
FULL_RELEASE_KG = 1e-9  # a remaining load at or below this is a full release (the plant: 0 kg)
FLOOR_MARGIN = 1.1  # the floor is the linear (Routh) bound + 10 %: the nonlinear loop needs it


def controller_of(m: "Mission") -> str:
    """The controller flown: ``companion.controller``, None: robust on the realistic plant."""
    return m.companion.controller or ("robust" if m.realistic else "paper")


def min_flyable_mass(m: "Mission") -> tuple[float, str]:
    """``(floor_kg, why)``: the lightest load the mission's controller keeps stable.

    paper: its fixed gains lose the cable loop below the Routh bound ``m > k2 τ / 2`` of
    ``m s² (τ s + 1)² + k2 s + k1`` (0.045 kg with Table 3's k2 = 0.9, τ = 0.1 s; the law diverges
    at 0.046 kg in ``longline sim``), +10 %. robust: gains scheduled on ``max(m̂, m_floor)``; a
    true mass ``m`` below ``m_floor`` is stable while the loop with ``m_floor``'s gains and the
    feed-forward filter the schedule gives an estimate of ``m`` (``robust_control.cable_ff_tau``)
    is Hurwitz (bisection of ``robust_control.routh_ok``, integral included), +10 %."""
    c = m.companion
    if controller_of(m) == "paper":
        tau = c.filters.cable_ff_tau_s
        k2 = c.gains.k2
        b = k2 * tau / 2.0
        return FLOOR_MARGIN * b, (f"the paper controller's stable region (Routh bound m > k2 tau/2 = "
                                  f"{k2:g} x {tau:g} s / 2 = {b:.4g} kg, +10 %)")
    from companion.robust_control import cable_ff_tau, robust_const, routh_ok, scheduled_gains

    rc = robust_const(c, m.realistic)
    ms = rc.m_floor_kg
    k1, k2, ki = scheduled_gains(ms, rc)  # the gains held at the floor
    lo, hi = 1e-6, ms  # routh_ok(ms) holds (check_robust); bisect the lightest stable mass
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        # the estimate at the truth: the feed-forward filter is the schedule's for that mass
        tau = cable_ff_tau(mid, ms, rc.zeta, rc.cable_ff_tau_s, rc.cable_ff_tau_min_s)
        lo, hi = (lo, mid) if routh_ok(mid, tau, k1, k2, ki) else (mid, hi)
    return FLOOR_MARGIN * hi, (f"the robust controller's gain schedule (gains held at mass_floor_kg "
                               f"{ms:g} kg; Routh-Hurwitz stable down to {hi:.4g} kg, +10 %)")


def full_release_refusal(m: "Mission") -> str | None:
    """Why a full release (the whole load dropped) cannot be flown, or None when it can."""
    if not m.realistic:
        return ("a full release needs plant.model: realistic (the load falls and the quad flies on "
                "alone); the paper's taut-cable plant cannot drop its whole load")
    if controller_of(m) != "robust":
        return ("a full release needs companion.controller: robust (it detects the release and flies "
                "the quad alone); the paper controller has no quad-only mode")
    return None


def check_left_mass(m: "Mission", left_kg: float, what: str) -> None:
    """The rule itself: ValueError naming ``what`` when ``left_kg`` cannot be flown."""
    if left_kg < -FULL_RELEASE_KG:
        raise ValueError(f"{what}: the drops can leave a load mass of {left_kg:.4g} kg: more than the "
                         f"load ({m.vehicle.load_mass_kg:g} kg) is released")
    if left_kg <= FULL_RELEASE_KG:
        why = full_release_refusal(m)
        if why is not None:
            raise ValueError(f"{what}: the drops release the whole load (0 kg left); {why}")
        return
    floor, why = min_flyable_mass(m)
    if left_kg < floor:
        raise ValueError(f"{what}: the drops can leave a load mass of {left_kg:.4g} kg, below the "
                         f"flyable minimum {floor:.4g} kg of {why}; plant.model {m.plant.model}, "
                         f"controller {controller_of(m)}")


def check_drops(m: "Mission", changes: list[tuple[str, float]], start_kg: float) -> None:
    """``changes`` (name, kg; -inf: the whole load) applied from ``start_kg`` in the worst order
    (every drop before any addition, drops in their own order, so the drop named is the one that
    leaves too little): each mass they can leave passes ``check_left_mass``; nothing follows a
    full release."""
    left = start_kg
    order = sorted(changes, key=lambda e: e[1] > 0.0)
    for i, (name, d) in enumerate(order):
        left = 0.0 if d == -math.inf else left + d
        if left <= FULL_RELEASE_KG and i + 1 < len(order):
            check_left_mass(m, left, name)
            raise ValueError(f"{name}: the whole load is released here; {order[i + 1][0]} comes after "
                             "it (nothing is left to change)")
        check_left_mass(m, left, name)
# --- end of the flyable-mass rule -------------------------------------------------------------


class SimParams(Params):
    """Settings of the in-process simulator."""

    physics_rate_hz: float = param(1000.0, "Hz", ge=100.0, le=20000.0, doc="fixed RK4 step rate")
    max_duration_s: float = param(300.0, "s", gt=0.0, le=36000.0, doc="hard stop of a run")
    hold_after_touchdown_s: float = param(10.0, "s", ge=0.0, le=3600.0,
                                          doc="time flown in location 8 before a full mission ends")
    log_rate_hz: float = param(100.0, "Hz", gt=0.0, le=20000.0, doc="rows per second in log.csv")
    stable_max_load_err_m: float = param(1.0, "m", gt=0.0, le=1e3,
                                         doc="a run whose load position error exceeds this is not stable")


class Mission(Params):
    """A mission: geometry, automaton parameters, mass events and simulation settings."""

    schema_: Literal["longline.mission/1"] = Field(SCHEMA, alias="schema", description="schema version",
                                                   json_schema_extra={"unit": "-"})
    name: str = param("mission", "-", doc="label used in plots and summaries")
    phases: Literal["full", "transit"] = param(
        "full", "-", doc="full: lift-off, transit, landing; transit: the first two phases only")
    start: PointM = PointM()
    landing_point: PointM | None = param(None, "m", doc="default: start + beta5 along x")
    betas: Betas = Betas()
    events: list[MassEvent] = param([], "-", doc="true load-mass changes in flight")
    vehicle: VehicleParams = VehicleParams()
    autopilot: AutopilotParams = AutopilotParams()
    companion: CompanionParams = CompanionParams()
    plant: RealismParams = RealismParams()
    sim: SimParams = SimParams()
    route: RouteSpec | None = param(None, "-", doc="multi-leg route (start → waypoints → landing_point); "
                                                    "None: the paper's one straight leg")
    geofence: GeofenceSpec | None = param(None, "-", doc="fence zones the route and the load must respect")
    placement: Literal["relative", "absolute"] = param(
        "relative", "-", doc="relative: a companion flies the mission from where the load rests (translated "
        "there when it rests over 0.5 m from start); absolute: only from start (so is a mission with a "
        "geofence); docs/companion.md")

    @property
    def landing(self) -> PointM:
        if self.landing_point is not None:
            return self.landing_point
        s = self.start
        return PointM(x_m=s.x_m + self.betas.landing_distance_m, y_m=s.y_m, z_m=s.z_m)

    @property
    def realistic(self) -> bool:
        """Does the mission fly the ``realistic`` plant (slack cable, ground, rotors, wind ...)?"""
        return self.plant.model == "realistic"

    @property
    def ground_ops(self) -> bool:
        """Locations 9-14 and the extended automaton (``companion.ground.enabled``; None: on
        exactly for the realistic plant)."""
        on = self.companion.ground.enabled
        return self.realistic if on is None else on

    @property
    def route_legs(self):
        """The automaton's leg table (``companion.route_follow``; no rows without a route)."""
        from companion import route_follow as rf

        if self.route is None:
            return rf.NO_ROUTE
        b, wps, lp = self.betas, self.route.waypoints, self.landing
        pts = [(w.x_m, w.y_m) for w in wps] + [(lp.x_m, lp.y_m)]
        sp = [b.cruise_speed_m_s if w.speed_m_s is None else w.speed_m_s for w in wps]
        sp.append(b.cruise_speed_m_s if self.route.landing_speed_m_s is None else self.route.landing_speed_m_s)
        rest = [w.place_rest_s if w.place else (w.settle_s if w.release_kg is not None else 0.0) for w in wps]
        return rf.leg_table((self.start.x_m, self.start.y_m), pts, sp, [w.hold_s for w in wps] + [0.0],
                            [w.place for w in wps] + [False], rest + [0.0],
                            [w.release_kg is not None for w in wps] + [False])

    @property
    def route_releases(self) -> list[tuple[int, float]]:
        """``(leg index after the waypoint, mass change [kg])`` of each route release, in flight
        order: it fires when the automaton starts that leg (the hold is over: on entering
        19 WR; after a place, the rest is over: on entering 1 LO). A whole-load release is ``-inf`` (the true mass stops at 0)."""
        if self.route is None:
            return []
        return [(i + 1, -math.inf if w.release_kg == "all" else -float(w.release_kg))
                for i, w in enumerate(self.route.waypoints) if w.release_kg is not None]

    @property
    def distance_m(self) -> float:
        """Horizontal start → landing point distance; with a route, the route's length."""
        a, b = self.start, self.landing
        if self.route is not None:
            pts = [(a.x_m, a.y_m)] + [(w.x_m, w.y_m) for w in self.route.waypoints] + [(b.x_m, b.y_m)]
            return sum(math.hypot(q[0] - p[0], q[1] - p[1]) for p, q in zip(pts[:-1], pts[1:]))
        return math.hypot(b.x_m - a.x_m, b.y_m - a.y_m)

    @model_validator(mode="after")
    def _feasible(self) -> "Mission":
        if self.landing_point is not None and self.landing_point.z_m != self.start.z_m:
            raise ValueError("landing_point.z_m: the landing point must be on the ground, at the "
                             f"start's height {self.start.z_m} m")
        if self.distance_m < 0.05:
            raise ValueError("landing_point: must be at least 0.05 m from the start (horizontally)")
        # events fire in the order of their triggers, not of the list: check the worst order
        # (every drop before any addition)
        changes = [(f"events.{i}.mass_change_kg", ev.mass_change_kg) for i, ev in enumerate(self.events)]
        changes += [(f"route.waypoints.{k - 1}.release_kg", d) for k, d in self.route_releases]
        _route_check(self)
        _fence_check(self)
        check_drops(self, changes, self.vehicle.load_mass_kg)  # the flyable-mass rule (one place)
        ratio = self.sim.physics_rate_hz / self.companion.rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError("companion.rate_hz: must divide sim.physics_rate_hz "
                             f"({self.sim.physics_rate_hz:g} Hz) into a whole number of steps")
        if self.phases == "transit" and self.betas.transit_end_m > self.distance_m:
            raise ValueError(f"betas.transit_end_m: {self.betas.transit_end_m:g} m is beyond the landing "
                             f"point ({self.distance_m:.2f} m along the track)")
        from mission.compile import plan  # local: the plan needs the compiled automaton

        ext = self.ground_ops
        if ext and self.companion.ground.setdown_offset_m >= self.vehicle.cable_length_m:
            raise ValueError("companion.ground.setdown_offset_m: must be below the cable length "
                             f"({self.vehicle.cable_length_m:g} m), or the quad drags the load when it lands")
        if self.realistic:
            from sitl_plant.params import realism_const

            try:
                realism_const(self.plant, self.vehicle, self.start.z_m)
            except ValueError as err:
                raise ValueError(f"plant.{str(err).removeprefix('realism.')}") from None
        p = plan(self.betas, self.start, self.landing, self.phases == "transit",
                 self.sim.max_duration_s, extended=ext, legs=self.route_legs)
        if not self.phases == "transit":
            if p.min_height_m < self.betas.final_height_m - 1e-9:
                raise ValueError(
                    f"betas.cruise_speed_m_s: landing point unreachable — at {self.betas.cruise_speed_m_s} m/s "
                    f"the automaton's descent reaches the ground ({p.min_height_m:.2f} m) before the "
                    "forward deceleration ends (paper automaton; fly phases: transit)")
        if p.duration_s + self.sim.hold_after_touchdown_s > self.sim.max_duration_s:
            what = "betas.transit_end_m" if self.phases == "transit" else "landing_point"
            took = ("does not get there" if math.isinf(p.duration_s)
                    else f"takes {p.duration_s:.1f} s (+ {self.sim.hold_after_touchdown_s:g} s hold)")
            raise ValueError(f"{what}: unreachable within sim.max_duration_s "
                             f"({self.sim.max_duration_s:g} s): the planned flight {took}")
        return self


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2 floats (``1e-4`` is a number) and no duplicate keys."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+][0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def _mapping(loader: _Loader, node: yaml.MappingNode, deep: bool = False) -> dict:
    keys = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:  # a sequence or mapping as a key (``? [1, 2]``)
            raise yaml.constructor.ConstructorError(None, None, f"a {type(key).__name__} cannot be a key",
                                                    key_node.start_mark) from None
        if key in keys:
            raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}",
                                                    key_node.start_mark)
        keys.add(key)
    return loader.construct_mapping(node, deep=deep)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping)


def format_errors(err: ValidationError) -> str:
    """A pydantic ``ValidationError`` as lines ``field.path: message (got value)`` (also used for
    the plant's config and the fault proxy's spec)."""
    lines = []
    for e in err.errors():
        loc = ".".join(str(x) for x in e["loc"]) or "(mission)"
        msg = e["msg"].removeprefix("Value error, ")
        got = e.get("input")
        tail = f" (got {got!r})" if not isinstance(got, dict | list | tuple) and e["type"] != "value_error" else ""
        lines.append(f"{loc}: {msg}{tail}")
    return "\n".join(lines)


def parse_mission(data: Any, source: str = "mission") -> Mission:
    """Validate already-parsed mission data (a dict)."""
    if not isinstance(data, dict):
        raise MissionError(f"{source}: a mission is a mapping of fields, got {type(data).__name__}")
    try:
        return Mission.model_validate(data)
    except ValidationError as err:
        raise MissionError(f"{source}: invalid mission\n{format_errors(err)}") from None


MAX_TEXT_CHARS = 1_000_000  # a mission is a few kB
MAX_NESTING = 64  # brackets/braces: the schema nests 4 deep
_BRACKET = re.compile(r"[\[\]{}]")


def parse_text(text: str, source: str, fmt: Literal["json", "yaml"], what: str | None = None) -> dict:
    """Parse mission text (JSON, or YAML with the loader above) that must hold a mapping;
    ``MissionError`` names the problem (``what``: the format's name in it) and nothing else
    escapes (tests/tools/test_fuzz.py)."""
    what = what or ("JSON" if fmt == "json" else "YAML")
    if not text.strip():
        raise MissionError(f"{source}: empty (a mission is a mapping of fields)")
    if len(text) > MAX_TEXT_CHARS:
        raise MissionError(f"{source}: {len(text)} characters; a mission has at most {MAX_TEXT_CHARS}")
    depth = deepest = 0
    for m in _BRACKET.finditer(text):  # PyYAML spends seconds on a few thousand '[' before it fails
        depth += 1 if m.group() in "[{" else -1
        deepest = max(deepest, depth)
    if deepest > MAX_NESTING:
        raise MissionError(f"{source}: not valid {what}: nested too deeply ({deepest} > {MAX_NESTING} brackets)")
    try:
        data = json.loads(text) if fmt == "json" else yaml.load(text, Loader=_Loader)  # noqa: S506
    except (yaml.YAMLError, json.JSONDecodeError) as err:
        raise MissionError(f"{source}: not valid {what}: {err}") from None
    except RecursionError:
        raise MissionError(f"{source}: not valid {what}: nested too deeply") from None
    except Exception as err:  # noqa: BLE001 - Python's limit on integer digits, and whatever
        # PyYAML's constructors raise on a bad tagged scalar (ValueError for ``!!int 0x``,
        # TypeError for ``!!map [1]``, AttributeError for an empty ``!!timestamp``): not valid
        raise MissionError(f"{source}: not valid {what}: {type(err).__name__}: {err}") from None
    if not isinstance(data, dict):
        raise MissionError(f"{source}: a mapping of fields is expected, got {type(data).__name__}")
    return data


def read_mapping(path: Path) -> dict:
    """Parse a YAML or JSON file that must hold a mapping; ``MissionError`` names the problem."""
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise MissionError(f"{path}: not UTF-8 text (byte {err.object[err.start]:#04x} at offset {err.start})") \
            from None
    except OSError as err:
        raise MissionError(f"{path}: cannot read: {err.strerror or err}") from None
    if not text.strip():
        raise MissionError(f"{path}: empty file (a mission is a mapping of fields)")
    return parse_text(text, str(path), "json" if path.suffix == ".json" else "yaml")


def load_mission(path: str | Path) -> Mission:
    """Read and validate a mission file (``.yaml``, ``.yml`` or ``.json``; a QGroundControl
    ``.plan`` through ``mission.plan_mission``, with every default for what a plan cannot say)."""
    path = Path(path)
    if path.suffix == ".plan":
        from mission.plan_mission import RouteError, load_plan_data

        try:
            return parse_mission(load_plan_data(path), str(path))
        except RouteError as err:
            raise MissionError(str(err)) from None
    return parse_mission(read_mapping(path), str(path))
