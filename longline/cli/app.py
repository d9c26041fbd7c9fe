"""The ``longline`` command line.

Exit codes: 0 success; 1 the command ran but the flight failed (diverged, timed out or not
stable); 2 bad input (mission file, flag): nothing was flown; 3 a server (a vehicle, a Dask
scheduler) did not answer.
"""

from __future__ import annotations

import json
import math
import sys
import time
from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="longline: a quadrotor carrying a cable-suspended load of unknown mass.")
err = Console(stderr=True, highlight=False)
out = Console(highlight=False, width=None if sys.stdout.isatty() else 160)

EXIT_OK, EXIT_FLIGHT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def _load(path: Path):
    from mission.schema import MissionError, load_mission

    try:
        return load_mission(path)
    except MissionError as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None


def _load_for_mavlink(path: Path):
    """A mission that can also be flown over MAVLink (only releases as mass events)."""
    from companion.node.flight import RequestError, mission_for_mavlink

    m = _load(path)
    try:
        mission_for_mavlink(m)
    except RequestError as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    return m


def _out_dir(path: Path) -> Path:
    """Refuse an ``--out`` that exists and is not a directory, before anything is flown."""
    if path.exists() and not path.is_dir():
        err.print(f"[red]error:[/red] --out: {escape(str(path))} exists and is not a directory")
        raise typer.Exit(EXIT_BAD_INPUT)
    return path


SigningKeyFile = Annotated[Optional[Path], typer.Option(
    "--signing-key-file", help="MAVLink 2 signing: a file of 64 hex characters, mode 600 (`longline keygen`); "
    "default: env LONGLINE_MAVLINK_KEY_FILE or LONGLINE_MAVLINK_KEY. Never a key on the command line. docs/security.md")]


def _signing_key(path: Optional[Path]):
    """The MAVLink signing key (or None: signing off); a bad one exits 2 before anything starts."""
    import os

    from longline.base.signing import SigningKeyError, resolve_key

    try:
        key = resolve_key(path, os.environ)
    except SigningKeyError as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    if key is not None:
        err.print(f"MAVLink signing on: key id {key.key_id} ({escape(key.origin)})")
    return key


@app.command()
def sim(mission: Annotated[Path, typer.Argument(help="mission file (.yaml, .yml or .json)")],
        out_dir: Annotated[Path, typer.Option("--out", help="directory for log.csv, summary.json, plots.png")],
        plot: Annotated[bool, typer.Option(help="draw plots.png (Figure 5 panels)")] = True) -> None:
    """Fly one mission in process (no sockets) and write its log, summary and plots."""
    from longline.sim import run as simulator

    m = _load(mission)
    _out_dir(out_dir)
    with err.status(f"flying {escape(m.name)} ..."):
        r = simulator.run(m)
        s = simulator.write_outputs(r, out_dir, plot=plot)
    out.print_json(json.dumps({k: s[k] for k in (
        "status", "stable", "sim_time_s", "realtime_factor", "final_location", "landing_error_m",
        "mass_settle_s", "mass_overshoot_kg", "peak_thrust_n")}))
    err.print(f"wrote {escape(str(out_dir))}/log.csv, summary.json" + (", plots.png" if plot else ""))
    raise typer.Exit(EXIT_OK if s["stable"] else EXIT_FLIGHT_FAILED)


EXIT_NOT_REACHABLE = 3  # a server (the Dask scheduler) did not answer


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
        t = Table(title=head)
        for col in ("run", "status", "stable", "success", "final loc", "landing err [mm]", "settle [s]",
                    "overshoot [kg]", "peak f [N]"):
            t.add_column(col)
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
        t = Table(title=head if len(runs) > 30 else None,
                  caption=f"success: {sc['criteria']}; {sc['succeeded']}/{sc['of']} runs "
                          f"({sc['invalid']} invalid, not flown)")
        keys = [a["path"] for a in table["axes"][2:]]
        for col in keys + ["succeeded", "flown", "invalid"]:
            t.add_column(col)
        for p in sc["by_panel"]:
            t.add_row(*[f"{p[k]:g}" for k in keys], str(p["succeeded"]), str(p["flown"]), str(p["invalid"]))
        tables.append(t)
    return tables


@app.command()
def sweep(name: Annotated[SweepName, typer.Argument(help="paper-mass, paper-velocity, paper-fast (the paper's experiments) or robustness (the grid)")],
          out_dir: Annotated[Path, typer.Option("--out", help="directory for the runs, sweep.json, plots.png / heatmap.png")],
          jobs: Annotated[Optional[int], typer.Option(min=1, help="local worker processes (default: all cores)")] = None,
          dask: Annotated[Optional[str], typer.Option("--dask", help="run on the Dask cluster whose scheduler is at this address (tcp://HOST:PORT)")] = None,
          dask_timeout_s: Annotated[float, typer.Option(min=0.1, max=600.0, help="--dask: give up if the scheduler does not answer within this time")] = 10.0,
          mission: Annotated[Optional[Path], typer.Option(help="base mission file instead of the sweep's example")] = None) -> None:
    """Run a sweep: one mission flown over a grid of parameter values, on a local process pool or
    a Dask cluster. Exit 0 ok, 1 a run failed (or, for the paper's sweeps, was not stable),
    2 bad input, 3 the Dask scheduler is not reachable."""
    from longline.tools.sweep import SWEEPS, SchedulerUnreachable, SweepError, run_sweep

    if jobs is not None and dask is not None:
        err.print("[red]error:[/red] give --jobs (local pool) or --dask (cluster), not both")
        raise typer.Exit(EXIT_BAD_INPUT)
    try:
        table = run_sweep(name.value, _out_dir(out_dir), jobs=jobs, dask=dask, dask_timeout_s=dask_timeout_s,
                          mission=mission)
    except SweepError as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    except SchedulerUnreachable as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_NOT_REACHABLE) from None
    for t in _sweep_tables(table):
        out.print(t)
    sd = SWEEPS[name.value]
    err.print(f"wrote {escape(str(out_dir))}/sweep.json, {'heatmap' if sd.plot == 'heatmap' else 'plots'}.png "
              "and one folder per flown run")
    for e in table["errors"]:
        err.print(f"[red]error:[/red] run {escape(e['run'])} failed: {escape(str(e['error']))}")
    failed = table["errors"] or (sd.expect_all_stable and not all(r["stable"] for r in table["runs"]))
    raise typer.Exit(EXIT_FLIGHT_FAILED if failed else EXIT_OK)


@app.command()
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


@app.command()
def validate(mission: Annotated[Path, typer.Argument(help="mission file to check")]) -> None:
    """Check a mission file; print the planned flight. Exit 2 if it cannot be flown."""
    from companion.automaton import LOCATION_NAMES
    from mission.compile import plan

    m = _load(mission)
    p = plan(m.betas, m.start, m.landing, m.phases == "transit", m.sim.max_duration_s)
    out.print(f"{escape(str(mission))}: ok — {escape(m.name)}, {m.phases}, {m.distance_m:.2f} m, planned "
              f"{p.duration_s:.1f} s through " + " → ".join(f"{k} {LOCATION_NAMES[k]}" for k in p.locations))


@app.command()
def params(as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False) -> None:
    """List every mission parameter with its default, unit and allowed range."""
    from longline.base.params import describe
    from mission.schema import Mission

    rows = describe(Mission)
    if as_json:
        out.print_json(json.dumps(rows, default=str))
        return
    t = Table(title="mission parameters")
    for col in ("name", "default", "unit", "min", "max", "meaning"):
        t.add_column(col)
    for r in rows:
        t.add_row(r["name"], escape(str(r["default"])), r["unit"], "" if r["min"] is None else f"{r['min']:g}",
                  "" if r["max"] is None else f"{r['max']:g}", escape(r["doc"]))
    out.print(t)


@app.command()
def plant(
    mavlink: Annotated[list[str], typer.Option(
        "--mavlink", help="link: udpin://HOST:PORT (listen) or udpout://HOST:PORT (send to); repeat for several")] = ["udpin://127.0.0.1:14540"],  # noqa: B006
    clock: Annotated[str, typer.Option(help="realtime | speedup=N | lockstep")] = "realtime",
    config: Annotated[Optional[Path], typer.Option(help="plant config YAML/JSON (vehicle, autopilot, modes, rates, origin)")] = None,
    load_mass_kg: Annotated[Optional[float], typer.Option(help="true load mass (overrides the config)")] = None,
    tlog: Annotated[Optional[Path], typer.Option(help="MAVLink tlog of everything sent and received")] = None,
    duration_s: Annotated[Optional[float], typer.Option(help="stop after this much simulated time")] = None,
    stats: Annotated[Optional[Path], typer.Option(help="write counters and events as JSON on exit")] = None,
    signing_key_file: SigningKeyFile = None,
    model: Annotated[Optional[str], typer.Option(help="plant model: paper | realistic (overrides the config's realism.model; docs/plant-realistic.md)")] = None,
) -> None:
    """Run the SITL plant: a MAVLink 2 vehicle (PX4-like) flying the paper's physics (or the realistic model)."""
    from sitl_plant.server.config import load_plant_config
    from sitl_plant.server.plant_server import Clock, PlantServer, UrlError

    key = _signing_key(signing_key_file)
    try:
        cfg = load_plant_config(config, load_mass_kg, model)
        clk = Clock.parse(clock)
        if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
            raise ValueError(f"--duration-s {duration_s}: must be a positive number")
        server = PlantServer(cfg, mavlink, clk, tlog=tlog, duration_s=duration_s, stats_path=stats,
                             signing_key=key.secret if key is not None else None)
    except (ValueError, UrlError, OSError) as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    server.run()


class Autopilot(str, Enum):
    longline = "longline"
    px4 = "px4"
    ardupilot = "ardupilot"


class LoadSource(str, Enum):
    odometry = "odometry"
    payload = "payload"
    zenoh = "zenoh"


ZenohEndpoint = Annotated[Optional[str], typer.Option("--zenoh", help="connect as a client to the Zenoh router at ENDPOINT (e.g. tcp/127.0.0.1:7447)")]
ZenohConfig = Annotated[Optional[Path], typer.Option("--zenoh-config", help="a full Zenoh config file (JSON5)")]
ZenohCredentials = Annotated[Optional[Path], typer.Option(
    "--zenoh-credentials", envvar="LONGLINE_ZENOH_CREDENTIALS", show_envvar=True,
    help="authenticate to the Zenoh router: a file of one USER:PASSWORD line, mode 600 (`longline "
    "zenoh-credentials`); needs --zenoh or --zenoh-config. Never a password on the command line. docs/security.md")]


def _zenoh_args(endpoint: Optional[str], config: Optional[Path], credentials: Optional[Path] = None) -> dict:
    if endpoint and config:
        err.print("[red]error:[/red] give --zenoh or --zenoh-config, not both")
        raise typer.Exit(EXIT_BAD_INPUT)
    from longline.base.zenoh_config import ZenohConfigError, zenoh_config

    try:
        zenoh_config(endpoint, config, credentials)  # validate now: a bad flag must not start anything
    except ZenohConfigError as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    return {"endpoint": endpoint, "config_file": config, "credentials": credentials}


@app.command()
def companion(
    mavlink: Annotated[str, typer.Option("--mavlink", help="autopilot link: udpin://, udpout://, tcpout://HOST:PORT or serial:///dev/X:BAUD")] = "udpout://127.0.0.1:14540",
    vehicle: Annotated[str, typer.Option(help="vehicle name: Zenoh keys live under longline/<vehicle>/")] = "vehicle1",
    autopilot: Annotated[Autopilot, typer.Option(help="autopilot profile")] = Autopilot.longline,
    zenoh: ZenohEndpoint = None,
    zenoh_config: ZenohConfig = None,
    zenoh_credentials: ZenohCredentials = None,
    no_zenoh: Annotated[bool, typer.Option("--no-zenoh", help="run without the Zenoh node")] = False,
    mission: Annotated[Optional[Path], typer.Option(help="load this mission at start (else upload one over Zenoh)")] = None,
    start: Annotated[bool, typer.Option("--start", help="start the mission as soon as the autopilot is ready")] = False,
    exit_when_done: Annotated[bool, typer.Option("--exit-when-done", help="exit after the flight has landed")] = False,
    out_dir: Annotated[Optional[Path], typer.Option("--out", help="write log.csv, summary.json, plots.png here")] = None,
    rate_hz: Annotated[Optional[float], typer.Option(min=10.0, max=2000.0, help="control rate (default: the mission's, 250 Hz)")] = None,
    load_source: Annotated[LoadSource, typer.Option(help="odometry: the plant's load tracker; payload: ArduPilot's slung payload (sysid 2); zenoh: JSON longline.load/1 samples on --load-key")] = LoadSource.odometry,
    load_rate_hz: Annotated[Optional[float], typer.Option(min=1.0, max=2000.0, help="odometry: ask for the load at this rate (below the control rate the load is estimated between reports)")] = None,
    load_key: Annotated[Optional[str], typer.Option(help="zenoh load source key (default longline/<vehicle>/load)")] = None,
    signing_key_file: SigningKeyFile = None,
) -> None:
    """Run the companion: fly missions against a MAVLink autopilot; Zenoh for telemetry and commands."""
    from companion.node.flight import RequestError
    from companion.node.main import run_companion
    from companion.node.mavlink_link import LinkUrlError, pymavlink_device

    try:
        pymavlink_device(mavlink)
    except LinkUrlError as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    if start and mission is None:
        err.print("[red]error:[/red] --start needs --mission")
        raise typer.Exit(EXIT_BAD_INPUT)
    if load_source == LoadSource.zenoh and no_zenoh:
        err.print("[red]error:[/red] --load-source zenoh needs the Zenoh node (drop --no-zenoh)")
        raise typer.Exit(EXIT_BAD_INPUT)
    key = _signing_key(signing_key_file)
    m = _load(mission) if mission is not None else None
    if out_dir is not None:
        _out_dir(out_dir)
    zargs = None if no_zenoh else _zenoh_args(zenoh, zenoh_config, zenoh_credentials)
    try:
        result = run_companion(mavlink, vehicle, autopilot.value, m, start, out_dir, exit_when_done, zargs,
                               rate_hz=rate_hz, load_source=load_source.value, load_rate_hz=load_rate_hz,
                               load_key=load_key, signing_key=key.secret if key is not None else None)
    except RequestError as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    if result is not None:
        out.print_json(json.dumps({k: result.get(k) for k in ("status", "stable", "final_location", "landing_error_m", "mass_settle_s")}))
        raise typer.Exit(EXIT_OK if result.get("stable") else EXIT_FLIGHT_FAILED)


@app.command()
def fly(
    mission: Annotated[Path, typer.Argument(help="mission file")],
    out_dir: Annotated[Path, typer.Option("--out", help="directory for the logs, tlog, summary.json, plots.png")],
    realtime: Annotated[bool, typer.Option("--realtime", help="real time instead of lockstep")] = False,
    port: Annotated[int, typer.Option(min=0, max=65535, help="loopback UDP port of the MAVLink link (0: a free one)")] = 0,
    vehicle: Annotated[Optional[str], typer.Option(help="vehicle name on Zenoh (default: fly-PORT)")] = None,
    signing_key_file: SigningKeyFile = None,
) -> None:
    """Fly a mission end to end: the plant and the companion as separate processes (MAVLink on
    loopback, Zenoh in peer mode), lockstep by default. With a signing key both sign and verify
    (the key reaches them through the environment, never their command line)."""
    from companion.node.main import fly as do_fly

    _signing_key(signing_key_file)  # a bad key exits 2 here, before anything starts
    m = _load_for_mavlink(mission)
    _out_dir(out_dir)
    if port == 0:
        import socket

        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sk:
            sk.bind(("127.0.0.1", 0))
            port = sk.getsockname()[1]
    elif port < 1024:
        err.print("[red]error:[/red] --port: use 0 or 1024..65535")
        raise typer.Exit(EXIT_BAD_INPUT)
    t0 = time.perf_counter()
    s = do_fly(mission, m, out_dir, realtime, port, vehicle or f"fly-{port}", signing_key_file=signing_key_file)
    if s is None:
        err.print("[red]error:[/red] the flight produced no summary (see plant.log)")
        raise typer.Exit(EXIT_FLIGHT_FAILED)
    err.print(f"flew {escape(m.name)} in {time.perf_counter() - t0:.1f} s wall; wrote {escape(str(out_dir))}/")
    raise typer.Exit(EXIT_OK if s.get("stable") else EXIT_FLIGHT_FAILED)


EXIT_NO_VEHICLE = 3
mission_app = typer.Typer(no_args_is_help=True, help="Missions on a running companion (over Zenoh).")
app.add_typer(mission_app, name="mission")


def _zenoh_call(vehicle: str, what: str, payload: str, zenoh: Optional[str], zenoh_config: Optional[Path],
                timeout_s: float, credentials: Optional[Path] = None) -> None:
    from longline.tools.ops import Denied, NoVehicle, request

    zargs = _zenoh_args(zenoh, zenoh_config, credentials)
    try:
        rep = request(vehicle, what, payload, zargs["endpoint"], zargs["config_file"], timeout_s, credentials)
    except Denied as e:
        err.print(f"refused: {escape(str(e))}")
        raise typer.Exit(EXIT_FLIGHT_FAILED) from None
    except NoVehicle as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_NO_VEHICLE) from None
    ok = bool(rep.get("ok"))
    (out if ok else err).print(("ok: " if ok else "refused: ") + escape(str(rep.get("message"))))
    raise typer.Exit(EXIT_OK if ok else EXIT_FLIGHT_FAILED)


@mission_app.command("upload")
def mission_upload(
    mission: Annotated[Path, typer.Argument(help="mission file (.yaml, .yml, .json)")],
    vehicle: Annotated[str, typer.Option(help="vehicle name")] = "vehicle1",
    zenoh: ZenohEndpoint = None,
    zenoh_config: ZenohConfig = None,
    zenoh_credentials: ZenohCredentials = None,
    timeout_s: Annotated[float, typer.Option(min=0.1, max=600.0, help="wait this long for the companion")] = 10.0,
) -> None:
    """Upload a mission to a vehicle's companion. Exit 0 accepted, 1 refused (by the companion or
    the router's access control), 2 bad file, 3 no companion or no session."""
    m = _load_for_mavlink(mission)
    _zenoh_call(vehicle, "mission", m.model_dump_json(by_alias=True), zenoh, zenoh_config, timeout_s,
                zenoh_credentials)


class CmdName(str, Enum):
    start = "start"
    release_load = "release-load"
    abort = "abort"
    land = "land"
    status = "status"


@app.command()
def cmd(
    name: Annotated[CmdName, typer.Argument(help="start | release-load | abort | land | status")],
    vehicle: Annotated[str, typer.Option(help="vehicle name")] = "vehicle1",
    amount_kg: Annotated[Optional[float], typer.Option(min=0.0, help="release-load: mass to drop (default: the plant's configured amount)")] = None,
    zenoh: ZenohEndpoint = None,
    zenoh_config: ZenohConfig = None,
    zenoh_credentials: ZenohCredentials = None,
    timeout_s: Annotated[float, typer.Option(min=0.1, max=600.0, help="wait this long for the companion")] = 10.0,
) -> None:
    """Send a command to a vehicle's companion. Exit 0 accepted, 1 refused (by the companion or the
    router's access control), 3 no companion or no session."""
    if amount_kg is not None and name != CmdName.release_load:
        err.print("[red]error:[/red] --amount-kg is for release-load only")
        raise typer.Exit(EXIT_BAD_INPUT)
    body = {"cmd": name.value} | ({"amount_kg": amount_kg} if amount_kg is not None else {})
    # status is read-only: asked on telemetry/status, which an observer may read (docs/security.md)
    what = "telemetry/status" if name == CmdName.status else "cmd"
    _zenoh_call(vehicle, what, json.dumps(body), zenoh, zenoh_config, timeout_s, zenoh_credentials)


@app.command()
def monitor(
    vehicle: Annotated[str, typer.Option(help="vehicle name")] = "vehicle1",
    zenoh: ZenohEndpoint = None,
    zenoh_config: ZenohConfig = None,
    zenoh_credentials: ZenohCredentials = None,
    record: Annotated[Optional[Path], typer.Option(help="write every telemetry/state sample to this CSV")] = None,
    duration_s: Annotated[Optional[float], typer.Option(min=0.0, help="stop after this many seconds")] = None,
) -> None:
    """Live view of a vehicle's telemetry and events (Ctrl-C to stop)."""
    from rich.live import Live

    from longline.tools.ops import NoVehicle
    from longline.tools.ops import monitor as run_monitor

    zargs = _zenoh_args(zenoh, zenoh_config, zenoh_credentials)
    latest: dict = {}
    events: list[str] = []

    def view() -> Table:
        t = Table(title=f"longline/{vehicle}  ({len(events)} events)", min_width=60)
        t.add_column("field")
        t.add_column("value", justify="right")
        for k, val in latest.items():
            if k in ("schema", "vehicle"):
                continue
            t.add_row(k, f"{val:.4g}" if isinstance(val, float) else escape(str(val)))
        for e in events[-5:]:
            t.add_row("event", escape(e))
        return t

    with Live(view(), console=out, refresh_per_second=4, transient=False) as live:
        def on_state(d: dict) -> None:
            latest.clear()
            latest.update(d)
            live.update(view())

        def on_event(d: dict) -> None:
            events.append(str(d.get("text")))
            live.update(view())

        try:
            n = run_monitor(vehicle, on_state, on_event, zargs["endpoint"], zargs["config_file"], duration_s, record,
                            credentials=zenoh_credentials)
        except KeyboardInterrupt:
            n = -1
        except NoVehicle as e:
            err.print(f"[red]error:[/red] {escape(str(e))}")
            raise typer.Exit(EXIT_NO_VEHICLE) from None
    if n >= 0:
        err.print(f"{n} state samples" + (f", recorded to {escape(str(record))}" if record else ""))


@app.command()
def router(
    listen: Annotated[Optional[list[str]], typer.Option("--listen", help="endpoint to listen on (repeatable; default: the config's, else tcp/0.0.0.0:7447)")] = None,
    zenoh_config: Annotated[Optional[Path], typer.Option("--zenoh-config", help="the router's Zenoh config (JSON5): authentication and access control, e.g. docker/zenoh/router.json5 (docs/security.md)")] = None,
) -> None:
    """A Zenoh router (a Python session in router mode) for when zenohd is not at hand; with
    --zenoh-config docker/zenoh/router.json5 it authenticates every session and enforces the
    access rules (operator / observer / vehicle)."""
    import signal
    import threading

    import zenoh

    from longline.base.zenoh_config import ZenohConfigError
    from longline.tools.router import router_setup

    try:
        setup = router_setup(zenoh_config, listen)
    except ZenohConfigError as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    for w in setup.warnings:
        err.print(f"[yellow]warning:[/yellow] {escape(w)}")
    cfg, listen = setup.config, setup.listen
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        session = zenoh.open(cfg)
    except Exception as e:  # noqa: BLE001 - zenoh's own error types
        err.print(f"[red]error:[/red] cannot start the router: {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    err.print(f"zenoh router listening on {', '.join(listen)}; {escape(setup.describe())}")
    try:
        stop.wait()
    finally:
        session.close()


@app.command("zenoh-credentials")
def zenoh_credentials_cmd(
    user: Annotated[str, typer.Argument(help="user name (A-Z a-z 0-9 _ . @ -); its role comes from the router config's subjects")],
    dictionary: Annotated[Path, typer.Option(help="the router's USER:PASSWORD dictionary (created if absent)")],
    out_file: Annotated[Path, typer.Option("--out", help="the user's credentials file, for --zenoh-credentials")],
    replace: Annotated[bool, typer.Option("--replace", help="issue a new password for a user already in the dictionary")] = False,
    router_config: Annotated[Optional[Path], typer.Option(help="report the user's role from this router config (JSON5)")] = None,
) -> None:
    """Issue Zenoh credentials: a random password for USER, added to the router's dictionary and
    written to the user's credentials file (both mode 600; the password is never printed)."""
    from longline.base.zenoh_config import CredentialsError, issue_credentials
    from longline.tools.router import acl_roles

    roles = None
    if router_config is not None:
        import zenoh

        try:
            acl = json.loads(zenoh.Config.from_file(str(router_config)).get_json("access_control") or "null")
        except Exception as e:  # noqa: BLE001 - zenoh's own error types
            err.print(f"[red]error:[/red] --router-config {escape(str(router_config))}: {escape(str(e))}")
            raise typer.Exit(EXIT_BAD_INPUT) from None
        roles = [k for k, names in acl_roles(acl).items() if user in names or not names]
    try:
        issue_credentials(dictionary, user, out_file, replace)
    except (CredentialsError, OSError) as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    out.print(f"{escape(user)}: added to {escape(str(dictionary))}; credentials in {escape(str(out_file))} "
              "(mode 600). The router reads the dictionary at start: restart it.")
    if roles is not None:
        out.print(f"role in {escape(str(router_config))}: " + (", ".join(roles) if roles else
                  "none — list the user under a subject's usernames, or all of its messages are denied"))


@app.command()
def ping(
    mavlink: Annotated[str, typer.Option("--mavlink", help="where the autopilot is (udpout://HOST:PORT ...)")] = "udpout://127.0.0.1:14540",
    timeout_s: Annotated[float, typer.Option(min=0.1, max=600.0, help="give up after this long")] = 5.0,
    signing_key_file: SigningKeyFile = None,
) -> None:
    """Wait for an autopilot heartbeat (a health check). Exit 0 seen, 1 not seen, 2 bad URL or key."""
    from companion.node.mavlink_link import LinkUrlError, MavlinkLink

    key = _signing_key(signing_key_file)
    try:
        link = MavlinkLink(mavlink, signing_key=key.secret if key is not None else None)
    except (LinkUrlError, OSError) as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    t_end = time.monotonic() + timeout_s
    try:
        while time.monotonic() < t_end:
            link.heartbeat()
            link.poll(0.2)
            if link.view.heartbeat_wall > 0:
                out.print(f"heartbeat: armed={link.view.armed} custom_mode={link.view.custom_mode:#x}")
                raise typer.Exit(EXIT_OK)
    finally:
        link.close()
    err.print(f"no heartbeat within {timeout_s:g} s on {escape(mavlink)}")
    raise typer.Exit(EXIT_FLIGHT_FAILED)


@app.command()
def proxy(
    listen: Annotated[str, typer.Option("--listen", help="where clients (the companion) send: udpin://HOST:PORT")] = "udpin://127.0.0.1:14541",
    to: Annotated[str, typer.Option("--to", help="the vehicle (the plant's udpin): udpout://HOST:PORT")] = "udpout://127.0.0.1:14540",
    config: Annotated[Optional[Path], typer.Option(help="YAML/JSON of longline.tools.faultproxy.ProxySpec (seed, uplink, downlink)")] = None,
    seed: Annotated[Optional[int], typer.Option(help="seed of the random draws (overrides the config)")] = None,
    loss: Annotated[Optional[float], typer.Option(help="loss probability 0..1, both directions")] = None,
    duplicate: Annotated[Optional[float], typer.Option(help="duplication probability 0..1, both directions")] = None,
    reorder: Annotated[Optional[float], typer.Option(help="reorder probability 0..1, both directions")] = None,
    reorder_window_ms: Annotated[Optional[float], typer.Option(help="a reordered datagram is held a further 0..window ms")] = None,
    latency_ms: Annotated[Optional[float], typer.Option(help="mean one-way delay in ms, both directions")] = None,
    jitter_ms: Annotated[Optional[float], typer.Option(help="delay uniform in latency ± jitter, in ms (at most the latency)")] = None,
    fifo: Annotated[Optional[bool], typer.Option("--fifo/--no-fifo", help="smooth jitter, order kept (default) / each delay drawn on its own, jitter reorders")] = None,
    duration_s: Annotated[Optional[float], typer.Option(help="stop after this many seconds (wall)")] = None,
    stats: Annotated[Optional[Path], typer.Option(help="write the counters as JSON here on exit")] = None,
) -> None:
    """MAVLink fault-injection proxy (seeded): loss, duplication, reordering, latency, jitter.
    Counters per direction are printed as JSON on exit (SIGINT/SIGTERM). docs/faults.md."""
    from longline.sim.faultmodel import FaultSpecError, load_proxy_spec
    from longline.tools.faultproxy import FaultProxy, ProxyUrlError

    try:
        spec = load_proxy_spec(config, seed, loss_probability=loss, duplicate_probability=duplicate,
                               reorder_probability=reorder, reorder_window_ms=reorder_window_ms,
                               latency_ms=latency_ms, jitter_ms=jitter_ms, fifo=fifo)
        if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
            raise FaultSpecError(f"--duration-s {duration_s}: must be a positive number")
        px = FaultProxy(listen, to, spec, log=lambda t: err.print(escape(t)))
    except (FaultSpecError, ProxyUrlError, OSError) as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    import signal

    old = {sg: signal.signal(sg, px.stop) for sg in (signal.SIGINT, signal.SIGTERM)}
    err.print(f"proxy ready: {escape(listen)} -> {escape(to)}, seed {spec.seed}")
    try:
        rep = px.run(duration_s)
    finally:
        for sg, h in old.items():
            signal.signal(sg, h)
    if stats is not None:
        stats.write_text(json.dumps(rep, indent=2) + "\n")
    out.print_json(json.dumps(rep))


chaos_app = typer.Typer(no_args_is_help=True, help="Fault campaigns against plant + companion processes.")
app.add_typer(chaos_app, name="chaos")


class ChaosClock(str, Enum):
    lockstep = "lockstep"
    realtime = "realtime"


@chaos_app.command("kill")
def chaos_kill(
    out_dir: Annotated[Path, typer.Option("--out", help="directory for chaos.json and one folder per run")],
    runs: Annotated[int, typer.Option(min=1, max=1000, help="number of runs")] = 10,
    seed: Annotated[int, typer.Option(min=0, help="seed of the kill instants")] = 1,
    mission: Annotated[Optional[Path], typer.Option(help="mission file (default: the firefighting example)")] = None,
    clock: Annotated[ChaosClock, typer.Option(help="the plant's clock")] = ChaosClock.lockstep,
    jobs: Annotated[int, typer.Option(min=1, max=16, help="runs at a time (each its own plant, companion and port)")] = 1,
) -> None:
    """SIGKILL the companion at seeded random instants of a flight; check the plant lands with the
    load and every log is intact. Exit 0 all runs passed, 1 a run failed, 2 bad input."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from longline.tools.chaos import kill_campaign
    from mission.examples import EXAMPLES

    path = mission or EXAMPLES / "firefighting.yaml"
    _load_for_mavlink(path)
    _out_dir(out_dir)
    with Progress(TextColumn("kill -9"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TextColumn("{task.description}"), console=err) as bar:
        task = bar.add_task("", total=runs)

        def step(i: int, r: dict) -> None:
            bar.update(task, advance=1, description=f"run {i}: {'ok' if r['ok'] else 'FAILED'}")

        rep = kill_campaign(path, runs, seed, out_dir, clock.value, progress=step,
                            log=lambda t: bar.console.print(escape(t)), jobs=jobs)
    t = Table(title=f"kill -9 campaign — {escape(rep['mission'])}, seed {seed}: {rep['passed']}/{runs} passed "
                    f"({rep['wall_time_s']:.0f} s wall)")
    for col in ("run", "kill at [s]", "path", "kill→touchdown [s]", "kill→disarm [s]", "load [kg]",
                "tlog msgs", "csv rows", "csv lag [s]", "ok"):
        t.add_column(col)
    for r in rep["results"]:
        fin = r.get("plant_final") or {}
        t.add_row(str(r["run"]), str(r.get("kill_flight_t_s")), "failsafe" if r.get("failsafe") else "landing",
                  str(r.get("kill_to_touchdown_s")), str(r.get("kill_to_disarm_s")), str(fin.get("load_mass_kg")),
                  str((r.get("tlog") or {}).get("messages")), str((r.get("csv") or {}).get("rows")),
                  str(r.get("csv_lag_s")), "yes" if r["ok"] else escape("; ".join(r["failures"])))
    out.print(t)
    err.print(f"wrote {escape(str(out_dir))}/chaos.json")
    raise typer.Exit(EXIT_OK if rep["passed"] == runs else EXIT_FLIGHT_FAILED)


@app.command()
def keygen(
    path: Annotated[Path, typer.Argument(help="key file to create (mode 600); an existing file is never overwritten")],
    passphrase_stdin: Annotated[bool, typer.Option(
        "--passphrase-stdin", help="derive the key from a passphrase read from stdin (SHA-256 of it, as MAVProxy's "
        "`signing setup` and QGroundControl do) instead of drawing a random one")] = False,
) -> None:
    """Create a MAVLink 2 signing key file: 64 hex characters, mode 600. Prints the key's id,
    never the key. Exit 0 written, 2 refused (file exists, empty passphrase, cannot write)."""
    import getpass
    import os
    import secrets

    from longline.base.signing import KEY_LEN, SigningKey, SigningKeyError, key_file_text, key_from_passphrase

    try:
        if passphrase_stdin:
            text = getpass.getpass("passphrase: ") if sys.stdin.isatty() else sys.stdin.readline()
            secret = key_from_passphrase(text.rstrip("\r\n"))
        else:
            secret = secrets.token_bytes(KEY_LEN)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except SigningKeyError as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    except FileExistsError:
        err.print(f"[red]error:[/red] {escape(str(path))} exists: not overwritten")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    except OSError as e:
        err.print(f"[red]error:[/red] cannot create {escape(str(path))}: {escape(e.strerror or str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    with os.fdopen(fd, "w") as fh:
        fh.write(key_file_text(secret))
    err.print(f"wrote {escape(str(path))}: signing key id {SigningKey(secret, 'keygen').key_id}")


class FuzzTarget(str, Enum):
    plant = "plant"
    companion = "companion"


@app.command()
def fuzz(
    target: Annotated[FuzzTarget, typer.Option(help="plant: a plant process; companion: a companion (link and state machine, in this process) connected to a plant process")] = FuzzTarget.plant,
    frames: Annotated[int, typer.Option(min=1, max=10_000_000, help="fuzzed datagrams to send")] = 100_000,
    seed: Annotated[int, typer.Option(min=0, help="seed of the generator: a run is reproducible")] = 1,
    invalid_only: Annotated[bool, typer.Option("--invalid-only", help="plant only: send only what it must refuse or ignore, then check its state is unchanged")] = False,
    report: Annotated[Optional[Path], typer.Option("--json", help="also write the report to this file")] = None,
) -> None:
    """Fuzz the MAVLink input of a plant or a companion (docs/fuzzing.md). Exit 0: no crash and it
    still answers (and, with --invalid-only, its state is unchanged); 1 otherwise; 2 bad flags."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from longline.tools import fuzz as fz

    if invalid_only and target != FuzzTarget.plant:
        err.print("[red]error:[/red] --invalid-only is for --target plant")
        raise typer.Exit(EXIT_BAD_INPUT)
    if report is not None and report.is_dir():
        err.print(f"[red]error:[/red] --json: {escape(str(report))} is a directory")
        raise typer.Exit(EXIT_BAD_INPUT)
    cols = (TextColumn(f"fuzzing the {target.value}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn())
    with Progress(*cols, console=err, transient=True) as bar:
        task = bar.add_task("fuzz", total=frames)

        def advance(n: int) -> None:
            bar.advance(task, n)

        if target == FuzzTarget.plant:
            rep = fz.fuzz_plant(frames, seed, invalid_only, progress=advance)
        else:
            rep = fz.fuzz_companion(frames, seed, progress=advance)
    data = rep.to_dict()
    text = json.dumps(data, indent=2)
    if report is not None:
        report.write_text(text + "\n")
    out.print_json(json.dumps({k: v for k, v in data.items() if k not in ("crash_details", "notes")}))
    for line in rep.crash_details[:5] + rep.notes:
        err.print(escape(line))
    err.print(f"{rep.frames} datagrams in {rep.seconds:g} s: {rep.crashes} crashes, "
              f"{rep.checks - rep.checks_failed}/{rep.checks} checks answered, still answers: {rep.still_answers}")
    raise typer.Exit(EXIT_OK if rep.ok else EXIT_FLIGHT_FAILED)


def main() -> None:
    app()


if __name__ == "__main__":
    sys.exit(main())
