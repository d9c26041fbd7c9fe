"""A flight's files: ``log.csv``, ``summary.json``, ``mission.json``, ``flight.mcap``, ``plots.png``.

One writer for both harnesses: the in-process simulator (``longline sim``) and the MAVLink
companion (``companion.node.record``, which also streams ``log.csv`` as it flies:
``companion.node.journal``, same rows and format).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from longline.records.columns import COLUMNS, CSV_FORMATS, INDEX
from longline.records.summary import FlightRecord, summarize


def write_log_csv(r: FlightRecord, path: Path, row_rate_hz: float | None = None) -> None:
    """Write the log decimated to ``sim.log_rate_hz`` (always keeping the last row); the log's
    rows come at ``row_rate_hz`` (default: the physics rate)."""
    rate = row_rate_hz or r.mission.sim.physics_rate_hz
    every = max(1, int(round(rate / r.mission.sim.log_rate_hz)))
    idx = np.arange(0, len(r.log), every)
    if len(r.log) and idx[-1] != len(r.log) - 1:
        idx = np.append(idx, len(r.log) - 1)
    np.savetxt(path, r.log[idx], delimiter=",", header=",".join(COLUMNS), comments="", fmt=list(CSV_FORMATS))


def write_files(r: FlightRecord, out: Path, summary: dict[str, Any], *, row_rate_hz: float | None = None,
                mission_json: bool = True, plot: bool = True, plot_title: str | None = None,
                mcap: bool = True, events: list[dict[str, Any]] | None = None) -> None:
    """``out/log.csv``, ``out/summary.json`` (``summary``), ``out/mission.json`` (if
    ``mission_json``), ``out/flight.mcap`` (if ``mcap``: ``write_flight_mcap``) and
    ``out/plots.png`` (if ``plot``; titled ``plot_title``, default the mission's name)."""
    out.mkdir(parents=True, exist_ok=True)
    write_log_csv(r, out / "log.csv", row_rate_hz=row_rate_hz)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if mission_json:
        (out / "mission.json").write_text(r.mission.model_dump_json(indent=2, by_alias=True) + "\n")
    # the MCAP in a child process while the plots are drawn (both take seconds: the two overlap)
    mcap_done = write_flight_mcap(r, out, summary, events, background=plot) if mcap else None
    if plot:
        from longline.records.plots import figure5

        try:
            figure5([(r.mission.name, r.log)], out / "plots.png", title=plot_title or r.mission.name,
                status=summary.get("status"))
        finally:
            if callable(mcap_done):
                mcap_done()


def _flight_mcap_inputs(r: FlightRecord, out: Path, summary: dict[str, Any],
                        events: list[dict[str, Any]] | None) -> tuple[list[dict[str, Any]], dict[str, Any], bool]:
    """The events and metadata of the flight's MCAP, and whether the location changes are to be
    found in the rows (no events given)."""
    locations = events is None
    if events is None:
        events = []
        t = r.log[:, INDEX["t_s"]]
        for i, k in enumerate(r.event_steps):
            if 0 <= k < len(t) - 1:
                events.append({"t_s": float(t[k + 1]), "kind": "release", "text": f"mass event {i} applied"})
    m = r.mission
    meta = {"mission": m.name, "harness": str(summary.get("harness", "sim")), "status": str(r.status),
            "landing": [m.landing.x_m, m.landing.y_m, m.landing.z_m]}
    return events, meta, locations


def write_flight_mcap(r: FlightRecord, out: Path, summary: dict[str, Any],
                      events: list[dict[str, Any]] | None = None, background: bool = False):
    """``out/flight.mcap`` (``longline.records.mcap_log``, docs/logs.md) beside ``out/log.csv``:
    the rows of log.csv as written (read back, so both files hold the same numbers), ``events``
    (default: the location changes found in the rows and the mass events), and the mission,
    harness, status and landing point as metadata. ``background``: written by a child process
    (``python -m longline.records.mcap_log``) while the caller goes on (draws the plots);
    returns a ``wait()`` to call before the files are done. Else written here; returns the path."""
    from longline.records import mcap_log as ml

    events, meta, locations = _flight_mcap_inputs(r, out, summary, events)
    if not background:
        return ml.csv_to_mcap(out / "log.csv", out / "flight.mcap", events, meta, add_location_events=locations)
    import subprocess
    import sys

    child = subprocess.Popen([sys.executable, "-P", "-m", "longline.records.mcap_log", str(out / "log.csv"),
                              str(out / "flight.mcap")], stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE)
    child.stdin.write(json.dumps({"events": events, "meta": meta, "location_events": locations}).encode())
    child.stdin.close()

    def wait() -> Path:
        err = child.stderr.read().decode(errors="replace")
        if child.wait() != 0:
            raise RuntimeError(f"writing {out / 'flight.mcap'} failed: {err.strip()[-2000:]}")
        return out / "flight.mcap"

    return wait


def write_outputs(r: FlightRecord, out: Path, plot: bool = True, mcap: bool = True) -> dict[str, Any]:
    """The simulator's outputs: ``out/log.csv``, ``out/summary.json``, ``out/mission.json``,
    ``out/flight.mcap`` and ``out/plots.png``; returns the summary."""
    summary = summarize(r)
    write_files(r, out, summary, plot=plot, mcap=mcap)
    return summary
