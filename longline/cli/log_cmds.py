"""``longline log FILE``: a flight's log (CSV or MCAP) summed up, converted, plotted
(``longline.records.flight_log``; docs/logs.md)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.table import Table

from longline.cli.common import EXIT_BAD_INPUT, EXIT_OK, err, out


def _table(s: dict) -> Table:
    t = Table(title=f"{escape(s['file'])} ({s['format']})", min_width=60, show_header=False)
    t.add_column("")
    t.add_column("", overflow="fold")
    mass = lambda d: "–" if d["first"] is None else f"{d['first']:.4g} → {d['last']:.4g}"  # noqa: E731
    for k, val in (("mission", s["mission"]), ("harness", s["harness"]), ("status", s["status"]),
                   ("duration", f"{s['duration_s']:.2f} s ({s['rows']} rows"
                                + (f", {s['row_rate_hz']:g} Hz)" if s["row_rate_hz"] else ")")),
                   ("final location", f"{s['final_location']} {s['final_location_name'] or ''}"),
                   ("locations", " → ".join(s["locations_visited"])),
                   ("mass estimate [kg]", mass(s["mass_est_kg"])), ("true mass [kg]", mass(s["mass_true_kg"])),
                   ("events", s["events"])):
        t.add_row(escape(k), escape(str(val if val is not None else "–")))
    for k in ("stable", "landing_error_m", "mass_settle_s", "deadline_misses", "control_periods"):
        if k in s:
            t.add_row(escape(k), escape(str(s[k])))
    for topic, c in s["channels"].items():
        t.add_row(escape(topic), f"{c['messages']} × {escape(c['schema'])}")
    return t


def log(
    file: Annotated[Path, typer.Argument(help="a flight's log.csv or flight.mcap (sim, fly, companion)")],
    to_csv: Annotated[Optional[Path], typer.Option("--to-csv", help="write the rows as CSV (MCAP -> CSV is lossless)")] = None,
    to_mcap: Annotated[Optional[Path], typer.Option("--to-mcap", help="write the flight as MCAP (Foxglove, the mcap tools)")] = None,
    plots: Annotated[Optional[Path], typer.Option("--plots", help="re-draw plots.png (the Figure 5 panels) to this PNG")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the summary as JSON")] = False,
) -> None:
    """Sum up a flight's log (mission, duration, outcome, channels and counts), convert it between
    CSV and MCAP, re-draw its plots. Exit 0 done, 2 not a flight log (or an output that cannot
    be written)."""
    from longline.records import flight_log as fl

    try:
        lg = fl.load(file)
    except fl.LogError as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    s = fl.summary(lg)
    if as_json:
        out.print_json(json.dumps(s))
    else:
        out.print(_table(s))
    try:
        if to_csv is not None:
            n = fl.to_csv(lg, to_csv)
            err.print(f"wrote {escape(str(to_csv))} ({n} rows)")
        if to_mcap is not None:
            fl.to_mcap(lg, to_mcap)
            err.print(f"wrote {escape(str(to_mcap))}")
        if plots is not None:
            fl.plots(lg, plots)
            err.print(f"wrote {escape(str(plots))}")
    except OSError as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    raise typer.Exit(EXIT_OK)
