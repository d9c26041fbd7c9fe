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
    """A point in the world frame (x forward, y left, z up) [m]."""

    x_m: float = param(0.0, "m", ge=-1e5, le=1e5)
    y_m: float = param(0.0, "m", ge=-1e5, le=1e5)
    z_m: float = param(0.0, "m", ge=-1e5, le=1e5)


class MassEvent(Params):
    """A change of the true load mass in flight; exactly one trigger."""

    at_time_s: float | None = param(None, "s", ge=0.0, doc="trigger: simulation time")
    at_load_along_m: float | None = param(None, "m", doc="trigger: load's along-track position "
                                                          "(the paper: x = 5 m)")
    mass_change_kg: float = param(-0.02, "kg", ge=-100.0, le=100.0,
                                  doc="added to the true load mass (negative: a drop)")

    @model_validator(mode="after")
    def _one_trigger(self) -> "MassEvent":
        if (self.at_time_s is None) == (self.at_load_along_m is None):
            raise ValueError("give exactly one of at_time_s or at_load_along_m")
        return self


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
    def distance_m(self) -> float:
        a, b = self.start, self.landing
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
        m = self.vehicle.load_mass_kg
        for i, ev in sorted(enumerate(self.events), key=lambda e: e[1].mass_change_kg):
            m += ev.mass_change_kg
            if m <= 0.0:
                raise ValueError(f"events.{i}.mass_change_kg: the drops can leave a load mass of "
                                 f"{m:.4g} kg; the paper's taut-cable plant needs a load (> 0)")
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
                 self.sim.max_duration_s, extended=ext)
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


def _format(err: ValidationError) -> str:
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
        raise MissionError(f"{source}: invalid mission\n{_format(err)}") from None


MAX_TEXT_CHARS = 1_000_000  # a mission is a few kB
MAX_NESTING = 64  # brackets/braces: the schema nests 4 deep
_BRACKET = re.compile(r"[\[\]{}]")


def parse_text(text: str, source: str, fmt: Literal["json", "yaml"], what: str | None = None) -> dict:
    """Parse mission text (JSON, or YAML with the loader above) that must hold a mapping;
    ``MissionError`` names the problem (``what``: the format's name in it) and nothing else
    escapes (tests/test_fuzz.py)."""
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
    """Read and validate a mission file (``.yaml``, ``.yml`` or ``.json``)."""
    path = Path(path)
    return parse_mission(read_mapping(path), str(path))
