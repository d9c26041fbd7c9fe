"""``longline sim | sweep | bench | validate | params``: the in-process simulator, sweeps, the
benchmark, missions and their parameters."""

from __future__ import annotations

import json
from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.table import Table

from longline.cli.common import (EXIT_BAD_INPUT, EXIT_FLIGHT_FAILED, EXIT_NOT_REACHABLE, EXIT_OK,
                                 _load,
                                 _out_dir, err, out)


def sim(mission: Annotated[Path, typer.Argument(help="mission file (.yaml, .yml or .json)")],
        out_dir: Annotated[Path, typer.Option("--out", help="directory for log.csv, summary.json, plots.png")],
        plot: Annotated[bool, typer.Option(help="draw plots.png (Figure 5 panels)")] = True) -> None:
    """Fly one mission in process (no sockets) and write its log, summary and plots."""
    from longline.records.logfile import write_outputs
    from longline.sim import run as simulator

    m = _load(mission)
    _out_dir(out_dir)
    with err.status(f"flying {escape(m.name)} ..."):
        r = simulator.run(m)
        s = write_outputs(r, out_dir, plot=plot)
    out.print_json(json.dumps({k: s[k] for k in (
        "status", "stable", "sim_time_s", "realtime_factor", "final_location", "landing_error_m",
        "mass_settle_s", "mass_overshoot_kg", "peak_thrust_n")}))
    err.print(f"wrote {escape(str(out_dir))}/log.csv, summary.json" + (", plots.png" if plot else ""))
    raise typer.Exit(EXIT_OK if s["stable"] else EXIT_FLIGHT_FAILED)




class SweepName(str, Enum):
    paper_mass = "paper-mass"
    paper_velocity = "paper-velocity"
    paper_fast = "paper-fast"
    robustness = "robustness"


def _sweep_tables(table: dict) -> list[Table]:
    """The runs (up to 30 of them), and for a grid the success per heat-map panel."""
    head = (f"{table['sweep']} — {table['figure']}  ({table['wall_time_s']:.1f} s wall, {table['jobs']} "
            f"{'Dask threads' if table['backend'] == 'dask' else 'jobs'})")
    runs, tables = table["runs"], []
    if len(runs) <= 30:
        t = Table(title=escape(head))
        for col in ("run", "status", "stable", "success", "final loc", "landing err [mm]", "settle [s]",
                    "overshoot [kg]", "peak f [N]"):
            t.add_column(escape(col))  # rich would read "[mm]" as markup and drop it
        for row in runs:
            def cell(key, fmt, scale=1.0):
                v = row[key]
                return "-" if v is None else fmt.format(v * scale)
            t.add_row(escape(row["run"]), row["status"], str(row["stable"]), str(row["success"]),
                      str(row["final_location"]), cell("landing_error_m", "{:.2f}", 1e3),
                      ", ".join("-" if x is None else f"{x:.2f}" for x in row["mass_settle_s"] or []),
                      ", ".join("-" if x is None else f"{x:.4f}" for x in row["mass_overshoot_kg"] or []),
                      cell("peak_thrust_n", "{:.2f}"))
        tables.append(t)
    sc = table["success"]
    if "by_panel" in sc:
        t = Table(title=escape(head) if len(runs) > 30 else None,
                  caption=escape(f"success: {sc['criteria']}; {sc['succeeded']}/{sc['of']} runs "
                                 f"({sc['invalid']} invalid, not flown)"))
        keys = [a["path"] for a in table["axes"][2:]]
        for col in keys + ["succeeded", "flown", "invalid"]:
            t.add_column(escape(col))
        for p in sc["by_panel"]:
            t.add_row(*[f"{p[k]:g}" for k in keys], str(p["succeeded"]), str(p["flown"]), str(p["invalid"]))
        tables.append(t)
    return tables


def sweep(name: Annotated[SweepName, typer.Argument(help="paper-mass, paper-velocity, paper-fast (the paper's experiments) or robustness (the grid)")],
          out_dir: Annotated[Path, typer.Option("--out", help="directory for the runs, sweep.json, plots.png / heatmap.png")],
          jobs: Annotated[Optional[int], typer.Option(min=1, help="local worker processes (default: all cores)")] = None,
          dask: Annotated[Optional[str], typer.Option("--dask", help="run on the Dask cluster whose scheduler is at this address (tcp://HOST:PORT)")] = None,
          dask_timeout_s: Annotated[float, typer.Option(min=0.1, max=600.0, help="--dask: give up if the scheduler does not answer within this time")] = 10.0,
          mission: Annotated[Optional[Path], typer.Option(help="base mission file instead of the sweep's example")] = None,
          grid: Annotated[Optional[str], typer.Option(help="robustness: default (a seeded Latin hypercube, minutes) or full (every level)")] = None) -> None:
    """Run a sweep: one mission flown over a grid of parameter values, on a local process pool or
    a Dask cluster. Exit 0 ok, 1 a run failed (or, for the paper's sweeps, was not stable),
    2 bad input, 3 the Dask scheduler is not reachable."""
    from longline.tools.sweep import SWEEPS
    from longline.tools.sweep_backends import SchedulerUnreachable, SweepError
    from longline.tools.sweeps import run_sweep

    if jobs is not None and dask is not None:
        err.print("[red]error:[/red] give --jobs (local pool) or --dask (cluster), not both")
        raise typer.Exit(EXIT_BAD_INPUT)
    try:
        table = run_sweep(name.value, _out_dir(out_dir), jobs=jobs, dask=dask, dask_timeout_s=dask_timeout_s,
                          mission=mission, grid=grid)
    except SweepError as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    except SchedulerUnreachable as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_NOT_REACHABLE) from None
    for t in _sweep_tables(table):
        out.print(t)
    for line in table.get("verdict", {}).values():
        out.print(escape(line))
    sd = SWEEPS[name.value]
    err.print(f"wrote {escape(str(out_dir))}/sweep.json, {'heatmap' if sd.plot == 'heatmap' else 'plots'}.png "
              "and one folder per flown run")
    for e in table["errors"]:
        err.print(f"[red]error:[/red] run {escape(e['run'])} failed: {escape(str(e['error']))}")
    failed = table["errors"] or (sd.expect_all_stable and not all(r["stable"] for r in table["runs"]))
    raise typer.Exit(EXIT_FLIGHT_FAILED if failed else EXIT_OK)


def bench(quick: Annotated[bool, typer.Option(help="fewer iterations (a smoke run)")] = False,
          as_json: Annotated[bool, typer.Option("--json", help="print JSON instead of a table")] = False) -> None:
    """Measure µs per plant / controller step, the real-time factor and the sweep wall time."""
    from longline.tools.bench import run

    with err.status("benchmarking ..."):
        res = run(quick)
    if as_json:
        out.print_json(json.dumps(res))
        return
    t = Table(title="longline bench")
    t.add_column("figure")
    t.add_column("value", justify="right")
    for k, v in res.items():
        t.add_row(k, f"{v:.4g}" if isinstance(v, float) else str(v))
    out.print(t)


def validate(mission: Annotated[Path, typer.Argument(help="mission file to check")]) -> None:
    """Check a mission file; print the planned flight. Exit 2 if it cannot be flown."""
    from companion.automaton import LOCATION_NAMES
    from mission.compile import plan

    m = _load(mission)
    p = plan(m.betas, m.start, m.landing, m.phases == "transit", m.sim.max_duration_s,
             extended=m.ground_ops, legs=m.route_legs)
    if mission.suffix == ".plan":  # the plan's items as longline flies them (mission.plan_mission)
        from mission.qgc_plan import plan_route, read_plan

        for line in plan_route(read_plan(mission)).describe():
            out.print(escape(line))
        for i, w in enumerate(m.route.waypoints if m.route else []):
            out.print(escape(f"waypoint {i}: load to ({w.x_m:.2f}, {w.y_m:.2f}) m"
                             + (f", speed {w.speed_m_s:g} m/s" if w.speed_m_s else "")
                             + (f", hold {w.hold_s:g} s" if w.hold_s else "") + (", place" if w.place else "")
                             + (f", release {w.release_kg}" + (" kg" if w.release_kg != "all" else "")
                                if w.release_kg is not None else "")))
        lp = m.landing
        out.print(escape(f"landing: load at ({lp.x_m:.2f}, {lp.y_m:.2f}) m; cruise height β1 "
                         f"{m.betas.liftoff_height_m:.3f} m" + (f"; geofence {len(m.geofence.zones)} zones, route clear"
                                                                if m.geofence else "")))
    out.print(f"{escape(str(mission))}: ok — {escape(m.name)}, {m.phases}, {m.distance_m:.2f} m, planned "
              f"{p.duration_s:.1f} s through " + " → ".join(f"{k} {LOCATION_NAMES.get(k, k)}" for k in p.locations))
    st = m.start  # issue 16 item 3: where a companion flies it from (docs/companion.md "Many flights per stack")
    absolute = m.placement == "absolute" or m.geofence is not None
    out.print(escape(f"placement: {'absolute' if absolute else 'relative'} — " + (
        f"a companion flies it only with the load within 0.5 m of start ({st.x_m:g}, {st.y_m:g})"
        + (" (it has a geofence)" if m.geofence is not None and m.placement != "absolute" else "") if absolute else
        f"a companion flies it from where the load rests (translated there when that is over 0.5 m from "
        f"start ({st.x_m:g}, {st.y_m:g}))")))


def _nested_model(ann):
    """``(Model, "[]")`` for ``list[Model]``, ``(Model, "")`` for ``Model | None``, else None."""
    import typing

    from pydantic import BaseModel

    def model(x):
        return x if isinstance(x, type) and issubclass(x, BaseModel) else None

    origin, args = typing.get_origin(ann), typing.get_args(ann)
    if origin is list and args and model(args[0]):
        return args[0], "[]"
    if args and origin is not list:
        ms = [a for a in args if model(a)]
        if len(ms) == 1 and all(a is type(None) or a is ms[0] for a in args):
            return ms[0], ""
    return None


def _param_rows(model, prefix: str = "") -> list[dict]:
    """``describe(model)``, and after a field that holds models (``events``: a list of mass
    events; ``landing_point``: a point or null) the fields of those models, as ``events[].FIELD``."""
    from longline.base.params import describe

    rows: list[dict] = []
    fields = {prefix + (f.alias or n): f for n, f in model.model_fields.items()}
    from pydantic_core import PydanticUndefined

    for r in describe(model, prefix):
        if r["default"] is PydanticUndefined:
            r = dict(r, default="(required)")
        rows.append(r)
        f = fields.get(r["name"])
        nested = _nested_model(f.annotation) if f is not None else None
        if nested is not None:
            rows += _param_rows(nested[0], f"{r['name']}{nested[1]}.")
    return rows


def params(as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False) -> None:
    """List every mission parameter with its default, unit and allowed range; a list's items
    (``events[].mass_change_kg``) and optional blocks too."""
    from mission.schema import Mission

    rows = _param_rows(Mission)
    if as_json:
        out.print_json(json.dumps(rows, default=str))
        return
    t = Table(title="mission parameters")
    for col in ("name", "default", "unit", "min", "max", "meaning"):
        t.add_column(col)
    for r in rows:
        t.add_row(escape(r["name"]), escape(str(r["default"])), escape(r["unit"]), "" if r["min"] is None else f"{r['min']:g}",
                  "" if r["max"] is None else f"{r['max']:g}", escape(r["doc"]))
    out.print(t)
