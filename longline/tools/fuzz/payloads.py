"""Mission documents and Zenoh payloads for the fuzz (docs/fuzzing.md): junk values of any
JSON shape, missions near a valid one, ``cmd`` and load payloads. Pure."""

from __future__ import annotations

import json
from typing import Any

from longline.tools.fuzz.generators import INF, NAN, Draw

# ---- mission documents and Zenoh payloads

def junk_value(d: Draw, depth: int = 0) -> Any:
    """A JSON/YAML-representable value of any shape: numbers at the edges, strings, lists, maps."""
    kind = d.pick(("float", "int", "bool", "none", "str", "list", "dict") if depth < 3 else
                  ("float", "int", "bool", "none", "str"))
    if kind == "float":
        return d.f64()
    if kind == "int":
        return d.pick((0, 1, -1, 2**31, 2**63, -(2**64), 10**30, d.integer(-10**6, 10**6)))
    if kind == "bool":
        return d.chance(0.5)
    if kind == "none":
        return None
    if kind == "str":
        return d.blob(20).decode("utf-8", errors="replace")
    if kind == "list":
        return [junk_value(d, depth + 1) for _ in range(d.integer(0, 4))]
    return {d.blob(8).decode("utf-8", errors="replace"): junk_value(d, depth + 1) for _ in range(d.integer(0, 4))}


def mission_variant(d: Draw, base: dict) -> dict:
    """A mission near ``base`` (a valid mission as a mapping): a few of its leaves replaced by
    edge values or junk, sometimes a key dropped, added or renamed."""
    def paths(x: Any, pre: tuple = ()) -> list[tuple]:
        if isinstance(x, dict):
            out = [pre] if pre else []
            for k, v in x.items():
                out += paths(v, pre + (k,))
            return out
        if isinstance(x, list):
            return [pre] + [p for i, v in enumerate(x) for p in paths(v, pre + (i,))]
        return [pre]

    doc = json.loads(json.dumps(base))  # a deep copy
    for _ in range(d.integer(1, 5)):
        ps = paths(doc)
        if not ps:
            break
        path = d.pick(ps)
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        key = path[-1]
        old = parent[key]
        what = d.pick(("edge", "edge", "junk", "drop", "add"))
        if what == "edge" and isinstance(old, (int, float)) and not isinstance(old, bool):
            parent[key] = d.pick((0.0, -0.0, -1.0, 1e-300, 1e300, NAN, INF, -INF, -old, old * 1e6, old / 1e6,
                                  old + 1e-9, 36000.0, 1e5, -1e5, 2**63, d.f64()))
        elif what == "drop" and isinstance(parent, dict):
            del parent[key]
        elif what == "add" and isinstance(parent, dict):
            parent[d.pick((str(key) + "_x", "colour", "schema", "events", "beta12"))] = junk_value(d)
        else:
            parent[key] = junk_value(d)
    return doc


def command_payload(d: Draw) -> bytes:
    """A payload for the ``cmd`` queryable: the commands, their argument, and junk."""
    kind = d.pick(("json", "json", "bare", "junk", "bytes", "deep"))
    if kind == "json":
        doc: dict[str, Any] = {"cmd": d.pick(("start", "status", "abort", "land", "release-load", "jump"))
                               if d.chance(0.8) else junk_value(d)}
        if d.chance(0.5):
            doc["amount_kg"] = d.pick((0.01, 0.02, -0.01, 0.0, NAN, INF, "0.01", True, None, 10**400, 1e30))
        if d.chance(0.2):
            doc[d.pick(("schema", "t_us", "speed", "cmd"))] = junk_value(d)
        return json.dumps(doc).encode()
    if kind == "bare":
        return d.pick((b"start", b"status", b" land ", b"abort", b"release-load", b"jump", b"\x00"))
    if kind == "junk":
        return json.dumps(junk_value(d)).encode()
    if kind == "deep":
        n = d.integer(100, 5000)
        return (b'{"cmd": ' if d.chance(0.5) else b"") + d.pick((b"[", b'{"a":')) * n
    return d.blob(200)


def load_payload(d: Draw) -> bytes:
    """A payload for the Zenoh load key (``longline.load/1``) and junk."""
    def num() -> Any:
        return d.pick((0.0, 1.5, -2.0, NAN, INF, True, "1", None, 10**400, 1e308)) if d.chance(0.3) else d.f64()
    kind = d.pick(("doc", "doc", "doc", "junk", "bytes", "deep"))
    if kind == "doc":
        doc = {"t_us": d.pick((0, 1_000_000, -1, 2**64, 1.5e7, NAN, "12", True, None)) if d.chance(0.6) else num(),
               "p_ned_m": [num() for _ in range(d.pick((3, 3, 3, 2, 4)))],
               "v_ned_m_s": [num() for _ in range(d.pick((3, 3, 3, 0)))]}
        for k in list(doc):
            if d.chance(0.1):
                del doc[k]
        if d.chance(0.1):
            doc["schema"] = "longline.load/1"
        return json.dumps(doc).encode()
    if kind == "junk":
        return json.dumps(junk_value(d)).encode()
    if kind == "deep":
        return b'{"t_us": 1, "p_ned_m": ' + b"[" * d.integer(100, 5000)
    return d.blob(200)


