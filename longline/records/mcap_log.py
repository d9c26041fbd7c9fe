"""Flight logs as MCAP files that Foxglove (3-D panel, plots, log) and the ``mcap`` tools open.

One flight = the rows of ``log.csv`` (columns ``longline.sim.kernel.COLUMNS``, passed in: this
module sits below the simulator) plus its events. Channels (docs/logs.md lists every field):

==========================  ==========================  ===========================================
topic                       schema (encoding jsonschema) what
==========================  ==========================  ===========================================
``/tf``                     ``foxglove.FrameTransform``  world -> ``quad`` (position, attitude),
                                                         world -> ``load`` (position)
``/quad/pose``              ``foxglove.PoseInFrame``     the quad's position and attitude (world)
``/load/pose``              ``foxglove.PoseInFrame``     the load's position (identity attitude)
``/scene``                  ``foxglove.SceneUpdate``     quad (cube), load (sphere), cable (line)
``/scene/plan``             ``foxglove.SceneUpdate``     planned route (line strip), landing point
                                                         (sphere); 1 Hz
``/longline/row``           ``longline.LogRow``          the whole log row, every column (CSV <->
                                                         MCAP is lossless through this channel)
``/longline/cable``         ``longline.Cable``           q, q_d, tension, angle from vertical
``/longline/setpoint``      ``longline.Setpoint``        reference p/v/a, desired attitude, rates,
                                                         thrust, moments
``/longline/mass``          ``longline.MassEstimate``    estimate, true mass, frozen flag
``/longline/location``      ``longline.Location``        automaton location number and name
``/longline/event``         ``longline.Event``           events (kind, text)
``/log``                    ``foxglove.Log``             the same events for Foxglove's Log panel
==========================  ==========================  ===========================================

Frames: the paper's world frame (x forward/north, y left/west, z up), which Foxglove takes as is
(right-handed, z up). Message times: ``log_time`` = ``t_s`` in nanoseconds. ``/longline/row``
has every row; the 3-D channels are thinned to ``POSE_RATE_HZ`` (25), the typed ``/longline/*``
ones to ``TYPED_RATE_HZ`` (50), which keeps writing a flight's file cheap (docs/logs.md,
"Cost"). NaN (unknown) is written as JSON ``null``. Metadata records: ``longline.flight`` (``meta``, strings) and
``longline.columns`` (the column order).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from companion.automaton import LOCATION_NAMES

SCHEMA_ROW = "longline.LogRow"
PLAN_PERIOD_S = 1.0
ROUTE_MAX_POINTS = 600
QUAD_SIZE_M = (0.35, 0.35, 0.08)
LOAD_DIAMETER_M = 0.12
POSE_RATE_HZ = 25.0  # /tf, /quad/pose, /load/pose, /scene (what a 3-D view needs)
TYPED_RATE_HZ = 50.0  # /longline/cable, setpoint, mass, location (plots)

_NUM = {"type": ["number", "null"]}
_TIME = {"type": "object", "title": "time", "properties": {"sec": {"type": "integer", "minimum": 0},
                                                         "nsec": {"type": "integer", "minimum": 0}}}
_VEC3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_POSE = {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}
_COLOR = {"type": "object", "properties": {k: {"type": "number", "minimum": 0, "maximum": 1} for k in "rgba"}}


def _obj(title: str, description: str, props: dict[str, Any]) -> dict[str, Any]:
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title,
            "description": description, "type": "object", "properties": props}


_ENTITY = {"type": "object", "properties": {
    "timestamp": _TIME, "frame_id": {"type": "string"}, "id": {"type": "string"},
    "lifetime": _TIME, "frame_locked": {"type": "boolean"},
    "metadata": {"type": "array", "items": {"type": "object", "properties": {
        "key": {"type": "string"}, "value": {"type": "string"}}}},
    "arrows": {"type": "array"}, "cylinders": {"type": "array"}, "triangles": {"type": "array"},
    "texts": {"type": "array"}, "models": {"type": "array"},
    "cubes": {"type": "array", "items": {"type": "object", "properties": {
        "pose": _POSE, "size": _VEC3, "color": _COLOR}}},
    "spheres": {"type": "array", "items": {"type": "object", "properties": {
        "pose": _POSE, "size": _VEC3, "color": _COLOR}}},
    "lines": {"type": "array", "items": {"type": "object", "properties": {
        "type": {"type": "integer", "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST"},
        "pose": _POSE, "thickness": {"type": "number"}, "scale_invariant": {"type": "boolean"},
        "points": {"type": "array", "items": _VEC3}, "color": _COLOR,
        "colors": {"type": "array", "items": _COLOR}, "indices": {"type": "array", "items": {"type": "integer"}}}}},
}}

#: Foxglove's well-known schemas (the fields used here, as in Foxglove's published JSON schemas)
FOXGLOVE_SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.FrameTransform": _obj("foxglove.FrameTransform", "A transform between two reference frames",
                                    {"timestamp": _TIME, "parent_frame_id": {"type": "string"},
                                     "child_frame_id": {"type": "string"}, "translation": _VEC3,
                                     "rotation": _QUAT}),
    "foxglove.PoseInFrame": _obj("foxglove.PoseInFrame", "A timestamped pose in a named frame",
                                 {"timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE}),
    "foxglove.SceneUpdate": _obj("foxglove.SceneUpdate", "An update to the entities of a 3D scene",
                                 {"deletions": {"type": "array"}, "entities": {"type": "array", "items": _ENTITY}}),
    "foxglove.Log": _obj("foxglove.Log", "A log message",
                         {"timestamp": _TIME, "level": {"type": "integer", "description":
                                                        "1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL"},
                          "message": {"type": "string"}, "name": {"type": "string"},
                          "file": {"type": "string"}, "line": {"type": "integer"}}),
}


def _num_props(names: Iterable[str], unit_doc: str = "") -> dict[str, Any]:
    return {n: dict(_NUM, description=unit_doc or n) for n in names}


def longline_schemas(columns: Sequence[str]) -> dict[str, dict[str, Any]]:
    """The project's own channel schemas; ``longline.LogRow`` has one property per column."""
    return {
        SCHEMA_ROW: _obj(SCHEMA_ROW, "One row of log.csv (columns as in docs/sim.md; units in the names; "
                                     "world frame x forward, y left, z up; null = unknown)",
                         _num_props(columns)),
        "longline.Cable": _obj("longline.Cable", "The cable: q points from the load to the quad (unit vector, "
                                                 "world), q_d its desired value; angle from the vertical",
                               {"t_s": _NUM, "q": _VEC3, "q_d": _VEC3, "tension_n": _NUM,
                                "angle_from_vertical_deg": _NUM, "psi_q": _NUM, "cable_taut": _NUM}),
        "longline.Setpoint": _obj("longline.Setpoint", "What the companion commands: reference trajectory of "
                                                       "the load, desired attitude (w, x, y, z body->world), "
                                                       "desired body rates, collective thrust, moments",
                                  {"t_s": _NUM, "ref_pos_m": _VEC3, "ref_vel_m_s": _VEC3, "ref_acc_m_s2": _VEC3,
                                   "attitude_d": _QUAT, "rate_d_rad_s": _VEC3, "thrust_n": _NUM,
                                   "moment_n_m": _VEC3}),
        "longline.MassEstimate": _obj("longline.MassEstimate", "The adaptive load-mass estimate (Sec. 6.3) and "
                                                               "the plant's true load mass (null if unknown)",
                                      {"t_s": _NUM, "mass_est_kg": _NUM, "mass_true_kg": _NUM,
                                       "mass_error_kg": _NUM, "mass_frozen": _NUM}),
        "longline.Location": _obj("longline.Location", "The hybrid automaton's location (Sec. 5; "
                                                       "names in docs/automaton.md)",
                                  {"t_s": _NUM, "location": {"type": "integer"}, "name": {"type": "string"}}),
        "longline.Event": _obj("longline.Event", "A flight event (longline.event/1 kinds: mission, phase, "
                                                 "location, release, link, error, vehicle)",
                               {"t_s": _NUM, "kind": {"type": "string"}, "text": {"type": "string"}}),
    }


TOPICS: dict[str, str] = {
    "/tf": "foxglove.FrameTransform", "/quad/pose": "foxglove.PoseInFrame", "/load/pose": "foxglove.PoseInFrame",
    "/scene": "foxglove.SceneUpdate", "/scene/plan": "foxglove.SceneUpdate", "/longline/row": SCHEMA_ROW,
    "/longline/cable": "longline.Cable", "/longline/setpoint": "longline.Setpoint",
    "/longline/mass": "longline.MassEstimate", "/longline/location": "longline.Location",
    "/longline/event": "longline.Event", "/log": "foxglove.Log",
}


@dataclass(frozen=True, slots=True)
class McapLog:
    """A flight read back: ``rows`` (n x len(columns), NaN for null), events, metadata, and the
    schema name of every channel (``{topic: schema}``), with message counts."""

    columns: tuple[str, ...]
    rows: np.ndarray
    events: list[dict[str, Any]]
    meta: dict[str, str]
    channels: dict[str, str]
    counts: dict[str, int] = field(default_factory=dict)


_INF = (math.inf, -math.inf)

try:  # orjson: ~10x faster than the standard encoder, NaN written as null
    import orjson

    def _dumps(obj: Any) -> bytes:
        return orjson.dumps(obj)

    def _dumps_row(columns: Sequence[str], vals: list[float]) -> bytes:
        return orjson.dumps(dict(zip(columns, vals)))  # NaN and inf: null

    _loads = orjson.loads
except ImportError:  # pragma: no cover - the standard library (the values are already None for NaN)
    def _dumps(obj: Any) -> bytes:
        return json.dumps(obj, separators=(",", ":")).encode()

    def _dumps_row(columns: Sequence[str], vals: list[float]) -> bytes:
        return _dumps(dict(zip(columns, [None if x != x or x in _INF else x for x in vals])))

    _loads = json.loads


def _stamp(t_s: float) -> dict[str, int]:
    ns = max(0, int(round(t_s * 1e9)))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _v3(r: dict, a: str, b: str, c: str) -> dict[str, float]:
    return {"x": r.get(a) or 0.0, "y": r.get(b) or 0.0, "z": r.get(c) or 0.0}


def _quat(r: dict, w: str, x: str, y: str, z: str) -> dict[str, float]:
    q = [r.get(w), r.get(x), r.get(y), r.get(z)]
    if any(c is None for c in q) or sum(c * c for c in q) < 1e-12:
        q = [1.0, 0.0, 0.0, 0.0]
    return {"x": q[1], "y": q[2], "z": q[3], "w": q[0]}


_IDENT = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
_LEVEL = {"error": 4, "link": 3, "vehicle": 3}


def _entity(t_s: float, eid: str, **prims: Any) -> dict[str, Any]:
    return {"timestamp": _stamp(t_s), "frame_id": "world", "id": eid, "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": False, "metadata": [], **{k: [] for k in ("arrows", "cubes", "spheres", "cylinders",
                                                                        "lines", "triangles", "texts", "models")},
            **prims}


def _color(r: float, g: float, b: float, a: float = 1.0) -> dict[str, float]:
    return {"r": r, "g": g, "b": b, "a": a}


def _pose_messages(r: dict, ts: float) -> list[tuple[str, dict]]:
    """The 3-D channels of one row (``/tf``, ``/quad/pose``, ``/load/pose``, ``/scene``)."""
    stamp = _stamp(ts)
    quad_p, load_p = _v3(r, "quad_x_m", "quad_y_m", "quad_z_m"), _v3(r, "load_x_m", "load_y_m", "load_z_m")
    att = _quat(r, "att_w", "att_x", "att_y", "att_z")
    scene = {"deletions": [], "entities": [
        _entity(ts, "quad", cubes=[{"pose": {"position": quad_p, "orientation": att},
                                    "size": dict(zip("xyz", QUAD_SIZE_M)), "color": _color(0.2, 0.4, 0.9)}]),
        _entity(ts, "load", spheres=[{"pose": {"position": load_p, "orientation": _IDENT},
                                      "size": dict(zip("xyz", (LOAD_DIAMETER_M,) * 3)),
                                      "color": _color(0.9, 0.5, 0.1)}]),
        _entity(ts, "cable", lines=[{"type": 0, "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                                                         "orientation": _IDENT},
                                     "thickness": 0.01, "scale_invariant": False, "points": [quad_p, load_p],
                                     "color": _color(0.1, 0.1, 0.1), "colors": [], "indices": []}]),
    ]}
    return [
        ("/tf", {"timestamp": stamp, "parent_frame_id": "world", "child_frame_id": "quad",
                 "translation": quad_p, "rotation": att}),
        ("/tf", {"timestamp": stamp, "parent_frame_id": "world", "child_frame_id": "load",
                 "translation": load_p, "rotation": _IDENT}),
        ("/quad/pose", {"timestamp": stamp, "frame_id": "world", "pose": {"position": quad_p, "orientation": att}}),
        ("/load/pose", {"timestamp": stamp, "frame_id": "world", "pose": {"position": load_p, "orientation": _IDENT}}),
        ("/scene", scene),
    ]


def _typed_messages(r: dict, ts: float) -> list[tuple[str, dict]]:
    """The project's typed channels of one row (cable, setpoint, mass, location)."""
    qz = r.get("q_z")
    angle = None if qz is None else math.degrees(math.acos(max(-1.0, min(1.0, qz))))
    m_est, m_true = r.get("mass_est_kg"), r.get("mass_true_kg")
    loc = int(r.get("location") or 0)
    return [
        ("/longline/cable", {"t_s": ts, "q": _v3(r, "q_x", "q_y", "q_z"), "q_d": _v3(r, "qd_x", "qd_y", "qd_z"),
                             "tension_n": r.get("tension_n"), "angle_from_vertical_deg": angle,
                             "psi_q": r.get("psi_q"), "cable_taut": r.get("cable_taut")}),
        ("/longline/setpoint", {"t_s": ts, "ref_pos_m": _v3(r, "ref_x_m", "ref_y_m", "ref_z_m"),
                                "ref_vel_m_s": _v3(r, "ref_vx_m_s", "ref_vy_m_s", "ref_vz_m_s"),
                                "ref_acc_m_s2": _v3(r, "ref_ax_m_s2", "ref_ay_m_s2", "ref_az_m_s2"),
                                "attitude_d": _quat(r, "attd_w", "attd_x", "attd_y", "attd_z"),
                                "rate_d_rad_s": _v3(r, "rated_x_rad_s", "rated_y_rad_s", "rated_z_rad_s"),
                                "thrust_n": r.get("thrust_n"),
                                "moment_n_m": _v3(r, "tau_x_n_m", "tau_y_n_m", "tau_z_n_m")}),
        ("/longline/mass", {"t_s": ts, "mass_est_kg": m_est, "mass_true_kg": m_true,
                            "mass_error_kg": None if m_est is None or m_true is None else m_est - m_true,
                            "mass_frozen": r.get("mass_frozen")}),
        ("/longline/location", {"t_s": ts, "location": loc, "name": LOCATION_NAMES.get(loc, str(loc))}),
    ]


def _plan(t_s: float, route: list[dict], landing: dict | None) -> dict:
    ents = [_entity(t_s, "route", lines=[{"type": 0, "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                                                              "orientation": _IDENT},
                                          "thickness": 0.02, "scale_invariant": False, "points": route,
                                          "color": _color(0.2, 0.7, 0.2, 0.8), "colors": [], "indices": []}])]
    if landing is not None:
        ents.append(_entity(t_s, "landing", spheres=[{"pose": {"position": landing, "orientation": _IDENT},
                                                      "size": {"x": 0.3, "y": 0.3, "z": 0.02},
                                                      "color": _color(0.9, 0.1, 0.1, 0.7)}]))
    return {"deletions": [], "entities": ents}


def _keep(t_s: np.ndarray, rate_hz: float | None) -> np.ndarray:
    """Which rows a channel thinned to ``rate_hz`` keeps: the first row of every 1/rate_hz
    period of ``t_s``, and the last row (None or inf: every row)."""
    keep = np.ones(len(t_s), dtype=bool)
    if rate_hz is None or not math.isfinite(rate_hz) or len(t_s) < 2:
        return keep
    slot = np.floor(np.nan_to_num(t_s, nan=0.0) * rate_hz + 1e-6)
    keep[1:] = slot[1:] != slot[:-1]
    keep[-1] = True
    return keep


def write_mcap(path: Path, columns: Sequence[str], rows: Any, events: Iterable[dict] = (),
               meta: dict[str, Any] | None = None, *, pose_rate_hz: float | None = POSE_RATE_HZ,
               typed_rate_hz: float | None = TYPED_RATE_HZ) -> Path:
    """Write one flight to ``path`` (MCAP, zstd chunks). ``rows``: sequence of rows of
    ``columns`` (e.g. the rows of log.csv; must contain at least ``t_s`` and ``location``);
    ``events``: dicts with ``t_s`` (or ``t_us``), ``kind``, ``text``; ``meta``: strings stored as
    the ``longline.flight`` metadata record (non-strings are JSON-encoded); a ``landing`` entry
    ``[x, y, z]`` (world, m) draws the landing point. ``/longline/row`` has every row; the 3-D
    channels are thinned to ``pose_rate_hz``, the typed ones to ``typed_rate_hz`` (None: every
    row)."""
    from mcap.writer import Writer

    columns = tuple(columns)
    arr = np.asarray(rows, dtype=float).reshape(-1, len(columns))
    meta = dict(meta or {})
    schemas = FOXGLOVE_SCHEMAS | longline_schemas(columns)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ci = {c: i for i, c in enumerate(columns)}
    # the planned route: the reference trajectory of the load (decimated)
    route: list[dict] = []
    if arr.size and "ref_x_m" in ci:
        step = max(1, len(arr) // ROUTE_MAX_POINTS)
        for row in arr[::step]:
            p = [row[ci[k]] for k in ("ref_x_m", "ref_y_m", "ref_z_m")]
            if all(math.isfinite(x) for x in p):
                route.append(dict(zip("xyz", (float(x) for x in p))))
    landing = meta.get("landing")
    landing_p = dict(zip("xyz", (float(x) for x in landing))) if landing is not None else None
    evs = sorted(({"t_s": float(e["t_s"]) if "t_s" in e else float(e.get("t_us", 0)) / 1e6,
                   "kind": str(e.get("kind", "")), "text": str(e.get("text", ""))} for e in events),
                 key=lambda e: e["t_s"])
    t_col = arr[:, ci["t_s"]] if arr.size else np.zeros(0)
    keep_pose, keep_typed = _keep(t_col, pose_rate_hz), _keep(t_col, typed_rate_hz)
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="longline")
        sid = {name: w.register_schema(name, "jsonschema", json.dumps(s).encode()) for name, s in schemas.items()}
        ch = {topic: w.register_channel(topic, "json", sid[name]) for topic, name in TOPICS.items()}
        w.add_metadata("longline.columns", {"columns": ",".join(columns)})
        w.add_metadata("longline.flight", {k: v if isinstance(v, str) else json.dumps(v) for k, v in meta.items()})
        add = w.add_message

        def put(topic: str, t_s: float, msg: dict) -> None:
            ns = max(0, int(round(t_s * 1e9)))
            add(ch[topic], log_time=ns, publish_time=ns, data=_dumps(msg))

        row_ch = ch["/longline/row"]
        ei = 0
        next_plan = -math.inf
        for k, vals in enumerate(arr.tolist()):
            ts = vals[ci["t_s"]]
            ts = ts if math.isfinite(ts) else 0.0
            while ei < len(evs) and evs[ei]["t_s"] <= ts:
                _put_event(put, evs[ei])
                ei += 1
            if ts >= next_plan:
                put("/scene/plan", ts, _plan(ts, route, landing_p))
                next_plan = ts + PLAN_PERIOD_S
            ns = max(0, int(round(ts * 1e9)))
            add(row_ch, log_time=ns, publish_time=ns, data=_dumps_row(columns, vals))
            if not (keep_pose[k] or keep_typed[k]):
                continue
            r = dict(zip(columns, [None if x != x or x in _INF else x for x in vals]))
            if keep_pose[k]:
                for topic, msg in _pose_messages(r, ts):
                    put(topic, ts, msg)
            if keep_typed[k]:
                for topic, msg in _typed_messages(r, ts):
                    put(topic, ts, msg)
        for e in evs[ei:]:
            _put_event(put, e)
        w.finish()
    return path


def _put_event(put, e: dict) -> None:
    put("/longline/event", e["t_s"], e)
    put("/log", e["t_s"], {"timestamp": _stamp(e["t_s"]), "level": _LEVEL.get(e["kind"], 2),
                           "message": e["text"], "name": e["kind"], "file": "", "line": 0})


def read_mcap(path: Path) -> McapLog:
    """Read a flight written by ``write_mcap``: rows from ``/longline/row`` in the stored column
    order, events from ``/longline/event``, metadata, each channel's schema name."""
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        rd = make_reader(fh)
        summary = rd.get_summary()
        meta: dict[str, str] = {}
        columns: tuple[str, ...] = ()
        for md in rd.iter_metadata():
            if md.name == "longline.columns":
                columns = tuple(md.metadata["columns"].split(","))
            elif md.name == "longline.flight":
                meta = dict(md.metadata)
        channels = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        counts = {summary.channels[cid].topic: n for cid, n in summary.statistics.channel_message_counts.items()}
        rows: list[list[float]] = []
        events: list[dict[str, Any]] = []
        for _schema, channel, message in rd.iter_messages(topics=["/longline/row", "/longline/event"],
                                                         log_time_order=False):  # written in time order
            d = _loads(message.data)
            if channel.topic == "/longline/event":
                events.append(d)
                continue
            if not columns:
                columns = tuple(d)
            rows.append([math.nan if d.get(c) is None else float(d[c]) for c in columns])
    arr = np.array(rows, dtype=float).reshape(-1, len(columns))
    return McapLog(columns, arr, events, meta, channels, counts)


def read_csv(path: Path) -> tuple[tuple[str, ...], np.ndarray]:
    """A log.csv: its header and its rows (``nan`` for empty or NaN cells)."""
    with open(path, newline="") as fh:
        rd = csv.reader(fh)
        header = tuple(next(rd))
        try:  # numpy's C parser (every cell a number or nan)
            arr = np.loadtxt(fh, delimiter=",", dtype=float, ndmin=2)
            if arr.size == 0 or arr.shape[1] == len(header):
                return header, arr.reshape(-1, len(header))
        except ValueError:
            pass
        fh.seek(0)
        rd = csv.reader(fh)
        next(rd)
        rows = [[float(x) if x.strip() else math.nan for x in row] for row in rd if row]
    return header, np.array(rows, dtype=float).reshape(-1, len(header))


def mcap_to_csv(mcap_path: Path, csv_path: Path) -> int:
    """The ``/longline/row`` channel as CSV (the columns of log.csv, floats written exactly);
    returns the number of rows."""
    log = read_mcap(mcap_path)
    with open(csv_path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(log.columns)
        for row in log.rows:
            w.writerow([("%d" % x) if c == "location" and math.isfinite(x) else repr(float(x))
                        for c, x in zip(log.columns, row)])
    return len(log.rows)


def csv_to_mcap(csv_path: Path, mcap_path: Path, events: Iterable[dict] = (),
                meta: dict[str, Any] | None = None, add_location_events: bool = False) -> Path:
    """A log.csv (any flight's: sim, fly, companion) as an MCAP file (``write_mcap``);
    ``add_location_events``: add the location changes found in the rows to ``events``."""
    columns, rows = read_csv(csv_path)
    events = list(events)
    if add_location_events:
        events += location_events(columns, rows)
    return write_mcap(mcap_path, columns, rows, events, meta)


def location_events(columns: Sequence[str], rows: Any) -> list[dict[str, Any]]:
    """``location`` events (``"location A -> B (NAME)"``) from the rows' location column, for a
    flight whose own events were not kept (the in-process simulator)."""
    arr = np.asarray(rows, dtype=float).reshape(-1, len(columns))
    it, il = list(columns).index("t_s"), list(columns).index("location")
    out = []
    for a, b in zip(arr[:-1], arr[1:]):
        if int(a[il]) != int(b[il]):
            out.append({"t_s": float(b[it]), "kind": "location",
                        "text": f"location {int(a[il])} -> {int(b[il])} ({LOCATION_NAMES.get(int(b[il]), '?')})"})
    return out


def _main(argv: list[str] | None = None) -> int:
    """``python -m longline.records.mcap_log LOG.csv OUT.mcap`` with ``{"events": [...], "meta":
    {...}, "location_events": bool}`` on stdin: ``csv_to_mcap`` in a process of its own (the
    flight writers run it beside the plots, ``longline.records.logfile.write_flight_mcap``)."""
    import sys

    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m longline.records.mcap_log LOG.csv OUT.mcap  (JSON on stdin)", file=sys.stderr)
        return 2
    spec = json.loads(sys.stdin.read() or "{}")
    csv_to_mcap(Path(args[0]), Path(args[1]), spec.get("events", ()), spec.get("meta"),
                add_location_events=bool(spec.get("location_events")))
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
