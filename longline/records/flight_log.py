"""Any flight's log, CSV or MCAP, read the same way: for ``longline log`` (summary, conversion,
plots; docs/logs.md).

A ``log.csv`` (sim, fly, companion: columns ``longline.records.columns.COLUMNS``) is read with the
``summary.json`` and ``mission.json`` beside it when they are there (mission name, outcome,
landing point); a ``flight.mcap`` carries its own (metadata ``longline.flight``). Pure reading
and arithmetic: the files are written by ``longline.records.mcap_log`` and ``logfile``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from companion.automaton import LOCATION_NAMES
from longline.records import mcap_log as ml
from longline.records.columns import COLUMNS

MCAP_MAGIC = b"\x89MCAP0\r\n"


class LogError(ValueError):
    """The file is not a flight log this project can read (the message says why)."""


@dataclass(frozen=True)
class FlightLog:
    path: Path
    kind: str  # "csv" | "mcap"
    columns: tuple[str, ...]
    rows: np.ndarray
    events: list[dict[str, Any]]
    meta: dict[str, Any]  # mission, harness, status, landing ... (strings from an MCAP, values from JSON)
    channels: dict[str, str] = field(default_factory=dict)  # MCAP: topic -> schema
    counts: dict[str, int] = field(default_factory=dict)  # MCAP: topic -> messages

    def col(self, name: str) -> np.ndarray:
        if name not in self.columns:
            return np.full(len(self.rows), math.nan)
        return self.rows[:, self.columns.index(name)]

    def full_rows(self) -> np.ndarray:
        """The rows in the columns of ``COLUMNS`` (a column the file lacks: NaN), for the plots."""
        out = np.full((len(self.rows), len(COLUMNS)), math.nan)
        for j, c in enumerate(COLUMNS):
            if c in self.columns:
                out[:, j] = self.rows[:, self.columns.index(c)]
        return out


def _side_files(path: Path) -> dict[str, Any]:
    """What ``summary.json`` and ``mission.json`` beside a log.csv say about its flight."""
    meta: dict[str, Any] = {}
    s = path.parent / "summary.json"
    if s.is_file():
        try:
            d = json.loads(s.read_text())
        except ValueError:
            d = {}
        meta["summary"] = d
        for k in ("mission", "harness", "status"):
            if k in d:
                meta[k] = d[k]
    mj = path.parent / "mission.json"
    if mj.is_file():
        try:
            d = json.loads(mj.read_text())
            meta.setdefault("mission", d.get("name"))
            land = d.get("landing_point") or d.get("landing") or {}
            if all(k in land for k in ("x_m", "y_m", "z_m")):
                meta["landing"] = [land["x_m"], land["y_m"], land["z_m"]]
        except ValueError:
            pass
    return meta


def load(path: Path) -> FlightLog:
    """A flight log (``.mcap`` by its magic bytes, else CSV); ``LogError`` if it is neither."""
    path = Path(path)
    if not path.is_file():
        raise LogError(f"{path}: no such file")
    with open(path, "rb") as fh:
        head = fh.read(8)
    if head == MCAP_MAGIC:
        try:
            lg = ml.read_mcap(path)
        except Exception as e:  # noqa: BLE001 - the mcap library's many error types
            raise LogError(f"{path}: not a readable MCAP file: {e}") from None
        if not lg.columns:
            raise LogError(f"{path}: an MCAP file without longline's /longline/row channel")
        meta: dict[str, Any] = {}
        for k, v in lg.meta.items():
            try:
                meta[k] = json.loads(v) if k == "landing" else v
            except ValueError:
                meta[k] = v
        return FlightLog(path, "mcap", lg.columns, lg.rows, lg.events, meta, lg.channels, lg.counts)
    try:
        columns, rows = ml.read_csv(path)
    except (ValueError, StopIteration, UnicodeDecodeError) as e:
        raise LogError(f"{path}: neither MCAP nor a log.csv of numbers: {e}") from None
    if "t_s" not in columns or "location" not in columns:
        raise LogError(f"{path}: a CSV without the t_s and location columns of a flight log")
    events = sorted(ml.location_events(columns, rows) + mass_events(columns, rows), key=lambda e: e["t_s"])
    return FlightLog(path, "csv", columns, rows, events, _side_files(path))


def mass_events(columns: tuple[str, ...], rows: np.ndarray) -> list[dict[str, Any]]:
    """``release`` events where the true mass in the rows changes (a log.csv keeps no events)."""
    if "mass_true_kg" not in columns:
        return []
    t, m = rows[:, columns.index("t_s")], rows[:, columns.index("mass_true_kg")]
    return [{"t_s": float(t[k + 1]), "kind": "release", "text": f"true load mass {m[k]:.4g} -> {m[k + 1]:.4g} kg"}
            for k in range(len(m) - 1) if math.isfinite(m[k]) and math.isfinite(m[k + 1]) and m[k + 1] != m[k]]


def _fin(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def summary(lg: FlightLog) -> dict[str, Any]:
    """Mission, duration, outcome, rows, channels and their counts, events, the mass estimate."""
    t = lg.col("t_s")
    loc = lg.col("location")
    n = len(lg.rows)
    final_loc = int(loc[-1]) if n and math.isfinite(loc[-1]) else None
    m_est, m_true = lg.col("mass_est_kg"), lg.col("mass_true_kg")
    side = lg.meta.get("summary", {})
    duration = float(t[-1] - t[0]) if n else 0.0
    out: dict[str, Any] = {
        "file": str(lg.path), "format": lg.kind, "mission": lg.meta.get("mission"),
        "harness": lg.meta.get("harness"), "status": lg.meta.get("status"),
        "duration_s": round(duration, 3), "rows": n,
        "row_rate_hz": round((n - 1) / duration, 2) if n > 1 and duration > 0 else None,
        "final_location": final_loc,
        "final_location_name": LOCATION_NAMES.get(final_loc) if final_loc is not None else None,
        "locations_visited": [LOCATION_NAMES.get(int(x), str(int(x))) for i, x in enumerate(loc)
                              if math.isfinite(x) and (i == 0 or x != loc[i - 1])],
        "mass_est_kg": {"first": _fin(m_est[0]) if n else None, "last": _fin(m_est[-1]) if n else None},
        "mass_true_kg": {"first": _fin(m_true[0]) if n else None, "last": _fin(m_true[-1]) if n else None},
        "events": len(lg.events),
        "columns": len(lg.columns),
    }
    for k in ("stable", "landing_error_m", "mass_settle_s", "deadline_misses", "control_periods"):
        if k in side:
            out[k] = side[k]
    if lg.kind == "mcap":
        out["channels"] = {topic: {"schema": schema, "messages": lg.counts.get(topic, 0)}
                           for topic, schema in sorted(lg.channels.items())}
    else:
        out["channels"] = {"(csv columns)": {"schema": "log.csv", "messages": n}}
    return out


def to_csv(lg: FlightLog, out: Path) -> int:
    """The rows as a log.csv (floats written exactly); returns the number of rows."""
    if lg.kind == "mcap":
        return ml.mcap_to_csv(lg.path, out)
    import csv

    with open(out, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(lg.columns)
        for row in lg.rows:
            w.writerow([("%d" % x) if c == "location" and math.isfinite(x) else repr(float(x))
                        for c, x in zip(lg.columns, row)])
    return len(lg.rows)


def to_mcap(lg: FlightLog, out: Path) -> Path:
    """The flight as an MCAP file (``mcap_log.write_mcap``) with its events and metadata."""
    meta = {k: v for k, v in lg.meta.items() if k != "summary" and v is not None}
    return ml.write_mcap(out, lg.columns, lg.rows, lg.events, meta)


def plots(lg: FlightLog, out: Path, title: str | None = None) -> Path:
    """The Figure 5 panels of ``plots.png`` (``longline.records.plots.figure5``) from the log."""
    from longline.records.plots import figure5

    name = str(lg.meta.get("mission") or lg.path.stem)
    figure5([(name, lg.full_rows())], out, title=title or name)
    return out
