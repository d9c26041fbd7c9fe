"""The ``longline`` command line.

Exit codes: 0 success; 1 the command ran but the flight failed (diverged, timed out or not
stable); 2 bad input (mission file, flag): nothing was flown.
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
    from companion.flight import RequestError, mission_for_mavlink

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


@app.command()
def sim(mission: Annotated[Path, typer.Argument(help="mission file (.yaml, .yml or .json)")],
        out_dir: Annotated[Path, typer.Option("--out", help="directory for log.csv, summary.json, plots.png")],
        plot: Annotated[bool, typer.Option(help="draw plots.png (Figure 5 panels)")] = True) -> None:
    """Fly one mission in process (no sockets) and write its log, summary and plots."""
    from longline import sim as simulator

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


class SweepName(str, Enum):
    paper_mass = "paper-mass"
    paper_velocity = "paper-velocity"
    paper_fast = "paper-fast"


@app.command()
def sweep(name: Annotated[SweepName, typer.Argument(help="which of the paper's experiments")],
          out_dir: Annotated[Path, typer.Option("--out", help="directory for the runs, sweep.json, plots.png")],
          jobs: Annotated[Optional[int], typer.Option(min=1, help="worker processes (default: all cores)")] = None) -> None:
    """Run one of the paper's experiments (Sec. 7): a mission swept over one parameter."""
    from longline.sweep import run_sweep

    table = run_sweep(name.value, _out_dir(out_dir), jobs=jobs)
    t = Table(title=f"{name.value} — {table['figure']}  ({table['wall_time_s']:.1f} s wall, {table['jobs']} jobs)")
    for col in ("run", "status", "stable", "final loc", "landing err [mm]", "settle [s]", "overshoot [%]", "peak f [N]"):
        t.add_column(col)
    for row in table["runs"]:
        masses = row["mass_overshoot_kg"]
        t.add_row(escape(row["run"]), row["status"], str(row["stable"]), str(row["final_location"]),
                  "-" if row["landing_error_m"] is None else f"{row['landing_error_m'] * 1e3:.2f}",
                  ", ".join("-" if x is None else f"{x:.2f}" for x in row["mass_settle_s"]),
                  ", ".join("-" if x is None else f"{x:.4f}" for x in masses),
                  f"{row['peak_thrust_n']:.2f}")
    t.columns[6].header = "overshoot [kg]"
    out.print(t)
    err.print(f"wrote {escape(str(out_dir))}/sweep.json, plots.png and one folder per run")
    raise typer.Exit(EXIT_OK if all(r["stable"] for r in table["runs"]) else EXIT_FLIGHT_FAILED)


@app.command()
def bench(quick: Annotated[bool, typer.Option(help="fewer iterations (a smoke run)")] = False,
          as_json: Annotated[bool, typer.Option("--json", help="print JSON instead of a table")] = False) -> None:
    """Measure µs per plant / controller step, the real-time factor and the sweep wall time."""
    from longline.bench import run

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
    from companion.plan import plan

    m = _load(mission)
    p = plan(m.betas, m.start, m.landing, m.phases == "transit", m.sim.max_duration_s)
    out.print(f"{escape(str(mission))}: ok — {escape(m.name)}, {m.phases}, {m.distance_m:.2f} m, planned "
              f"{p.duration_s:.1f} s through " + " → ".join(f"{k} {LOCATION_NAMES[k]}" for k in p.locations))


@app.command()
def params(as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False) -> None:
    """List every mission parameter with its default, unit and allowed range."""
    from longline.params import describe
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
) -> None:
    """Run the SITL plant: a MAVLink 2 vehicle (PX4-like) flying the paper's physics."""
    from sitl_plant.config import load_plant_config
    from sitl_plant.server import Clock, PlantServer, UrlError

    try:
        cfg = load_plant_config(config, load_mass_kg)
        clk = Clock.parse(clock)
        if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
            raise ValueError(f"--duration-s {duration_s}: must be a positive number")
        server = PlantServer(cfg, mavlink, clk, tlog=tlog, duration_s=duration_s, stats_path=stats)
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


def _zenoh_args(endpoint: Optional[str], config: Optional[Path]) -> dict:
    if endpoint and config:
        err.print("[red]error:[/red] give --zenoh or --zenoh-config, not both")
        raise typer.Exit(EXIT_BAD_INPUT)
    from companion.bus import ZenohConfigError, zenoh_config

    try:
        zenoh_config(endpoint, config)  # validate now: a bad flag must not start anything
    except ZenohConfigError as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    return {"endpoint": endpoint, "config_file": config}


@app.command()
def companion(
    mavlink: Annotated[str, typer.Option("--mavlink", help="autopilot link: udpin://, udpout://, tcpout://HOST:PORT or serial:///dev/X:BAUD")] = "udpout://127.0.0.1:14540",
    vehicle: Annotated[str, typer.Option(help="vehicle name: Zenoh keys live under longline/<vehicle>/")] = "vehicle1",
    autopilot: Annotated[Autopilot, typer.Option(help="autopilot profile")] = Autopilot.longline,
    zenoh: ZenohEndpoint = None,
    zenoh_config: ZenohConfig = None,
    no_zenoh: Annotated[bool, typer.Option("--no-zenoh", help="run without the Zenoh node")] = False,
    mission: Annotated[Optional[Path], typer.Option(help="load this mission at start (else upload one over Zenoh)")] = None,
    start: Annotated[bool, typer.Option("--start", help="start the mission as soon as the autopilot is ready")] = False,
    exit_when_done: Annotated[bool, typer.Option("--exit-when-done", help="exit after the flight has landed")] = False,
    out_dir: Annotated[Optional[Path], typer.Option("--out", help="write log.csv, summary.json, plots.png here")] = None,
    rate_hz: Annotated[Optional[float], typer.Option(min=10.0, max=2000.0, help="control rate (default: the mission's, 250 Hz)")] = None,
    load_source: Annotated[LoadSource, typer.Option(help="odometry: the plant's load tracker; payload: ArduPilot's slung payload (sysid 2); zenoh: JSON longline.load/1 samples on --load-key")] = LoadSource.odometry,
    load_rate_hz: Annotated[Optional[float], typer.Option(min=1.0, max=2000.0, help="odometry: ask for the load at this rate (below the control rate the load is estimated between reports)")] = None,
    load_key: Annotated[Optional[str], typer.Option(help="zenoh load source key (default longline/<vehicle>/load)")] = None,
) -> None:
    """Run the companion: fly missions against a MAVLink autopilot; Zenoh for telemetry and commands."""
    from companion.flight import RequestError
    from companion.main import run_companion
    from companion.mavlink_link import LinkUrlError, pymavlink_device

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
    m = _load(mission) if mission is not None else None
    if out_dir is not None:
        _out_dir(out_dir)
    zargs = None if no_zenoh else _zenoh_args(zenoh, zenoh_config)
    try:
        result = run_companion(mavlink, vehicle, autopilot.value, m, start, out_dir, exit_when_done, zargs,
                               rate_hz=rate_hz, load_source=load_source.value, load_rate_hz=load_rate_hz,
                               load_key=load_key)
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
) -> None:
    """Fly a mission end to end: the plant and the companion as separate processes (MAVLink on
    loopback, Zenoh in peer mode), lockstep by default."""
    from companion.main import fly as do_fly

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
    s = do_fly(mission, m, out_dir, realtime, port, vehicle or f"fly-{port}")
    if s is None:
        err.print("[red]error:[/red] the flight produced no summary (see plant.log)")
        raise typer.Exit(EXIT_FLIGHT_FAILED)
    err.print(f"flew {escape(m.name)} in {time.perf_counter() - t0:.1f} s wall; wrote {escape(str(out_dir))}/")
    raise typer.Exit(EXIT_OK if s.get("stable") else EXIT_FLIGHT_FAILED)


EXIT_NO_VEHICLE = 3
mission_app = typer.Typer(no_args_is_help=True, help="Missions on a running companion (over Zenoh).")
app.add_typer(mission_app, name="mission")


def _zenoh_call(vehicle: str, what: str, payload: str, zenoh: Optional[str], zenoh_config: Optional[Path],
                timeout_s: float) -> None:
    from longline.ops import NoVehicle, request

    zargs = _zenoh_args(zenoh, zenoh_config)
    try:
        rep = request(vehicle, what, payload, zargs["endpoint"], zargs["config_file"], timeout_s)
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
    timeout_s: Annotated[float, typer.Option(min=0.1, max=600.0, help="wait this long for the companion")] = 10.0,
) -> None:
    """Upload a mission to a vehicle's companion. Exit 0 accepted, 1 refused, 2 bad file, 3 no companion."""
    m = _load_for_mavlink(mission)
    _zenoh_call(vehicle, "mission", m.model_dump_json(by_alias=True), zenoh, zenoh_config, timeout_s)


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
    timeout_s: Annotated[float, typer.Option(min=0.1, max=600.0, help="wait this long for the companion")] = 10.0,
) -> None:
    """Send a command to a vehicle's companion. Exit 0 accepted, 1 refused, 3 no companion."""
    if amount_kg is not None and name != CmdName.release_load:
        err.print("[red]error:[/red] --amount-kg is for release-load only")
        raise typer.Exit(EXIT_BAD_INPUT)
    body = {"cmd": name.value} | ({"amount_kg": amount_kg} if amount_kg is not None else {})
    _zenoh_call(vehicle, "cmd", json.dumps(body), zenoh, zenoh_config, timeout_s)


@app.command()
def monitor(
    vehicle: Annotated[str, typer.Option(help="vehicle name")] = "vehicle1",
    zenoh: ZenohEndpoint = None,
    zenoh_config: ZenohConfig = None,
    record: Annotated[Optional[Path], typer.Option(help="write every telemetry/state sample to this CSV")] = None,
    duration_s: Annotated[Optional[float], typer.Option(min=0.0, help="stop after this many seconds")] = None,
) -> None:
    """Live view of a vehicle's telemetry and events (Ctrl-C to stop)."""
    from rich.live import Live

    from longline.ops import monitor as run_monitor

    zargs = _zenoh_args(zenoh, zenoh_config)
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
            n = run_monitor(vehicle, on_state, on_event, zargs["endpoint"], zargs["config_file"], duration_s, record)
        except KeyboardInterrupt:
            n = -1
    if n >= 0:
        err.print(f"{n} state samples" + (f", recorded to {escape(str(record))}" if record else ""))


@app.command()
def router(
    listen: Annotated[list[str], typer.Option("--listen", help="endpoint to listen on (repeatable)")] = ["tcp/0.0.0.0:7447"],  # noqa: B006
) -> None:
    """A Zenoh router (a Python session in router mode) for when zenohd is not at hand."""
    import signal
    import threading

    import zenoh

    from companion.bus import ZenohConfigError, check_endpoint

    try:
        for ep in listen:
            check_endpoint(ep, "--listen")
    except ZenohConfigError as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"router"')
    cfg.insert_json5("listen/endpoints", json.dumps(listen))
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        session = zenoh.open(cfg)
    except Exception as e:  # noqa: BLE001 - zenoh's own error types
        err.print(f"[red]error:[/red] cannot start the router: {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    err.print(f"zenoh router listening on {', '.join(listen)}")
    try:
        stop.wait()
    finally:
        session.close()


@app.command()
def ping(
    mavlink: Annotated[str, typer.Option("--mavlink", help="where the autopilot is (udpout://HOST:PORT ...)")] = "udpout://127.0.0.1:14540",
    timeout_s: Annotated[float, typer.Option(min=0.1, max=600.0, help="give up after this long")] = 5.0,
) -> None:
    """Wait for an autopilot heartbeat (a health check). Exit 0 seen, 1 not seen, 2 bad URL."""
    from companion.mavlink_link import LinkUrlError, MavlinkLink

    try:
        link = MavlinkLink(mavlink)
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


def main() -> None:
    app()


if __name__ == "__main__":
    sys.exit(main())
