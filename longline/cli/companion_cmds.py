"""``longline companion | fly``: the companion process, and a flight of plant + companion."""

from __future__ import annotations

import json
import time
from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape

from longline.base.spin import LOCKSTEP_SPIN_US, MAX_SPIN_US
from longline.cli.common import (EXIT_BAD_INPUT, EXIT_FLIGHT_FAILED, EXIT_OK, RtPriority,
                                 PinCpu, SigningKeyFile, SpinUs, _pin_cpu, ZenohConfig, ZenohCredentials, ZenohEndpoint, _load,
                                 _load_for_mavlink, _out_dir, _signing_key, _zenoh_args, err, out)


class Autopilot(str, Enum):
    longline = "longline"
    px4 = "px4"
    ardupilot = "ardupilot"


class CableEstimator(str, Enum):
    bridge = "bridge"
    ekf = "ekf"


class LoadSource(str, Enum):
    odometry = "odometry"
    payload = "payload"
    zenoh = "zenoh"


def companion(
    mavlink: Annotated[str, typer.Option("--mavlink", help="autopilot link: udpin://, udpout://, tcpout://HOST:PORT, tcp:HOST:PORT, udp://:PORT or serial:///dev/X:BAUD")] = "udpout://127.0.0.1:14540",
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
    set_params: Annotated[bool, typer.Option("--set-params", help="ardupilot: set the parameters the companion needs (GUID_OPTIONS bit 3, thrust as thrust) instead of refusing to fly without them (docs/ardupilot.md)")] = False,
    rt_priority: RtPriority = 0,
    cable_estimator: Annotated[CableEstimator, typer.Option(help="between low-rate load reports: bridge — eq (12) forward from the last report; ekf — the cable-state EKF, each report fused at its stamp (docs/estimator.md)")] = CableEstimator.bridge,
    spin_us: SpinUs = 0,
    cpu: PinCpu = None,
) -> None:
    """Run the companion: fly missions against a MAVLink autopilot; Zenoh for telemetry and commands."""
    _pin_cpu(cpu)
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
                               load_key=load_key, signing_key=key.secret if key is not None else None,
                               set_params=set_params, rt_priority=rt_priority,
                               cable_estimator=cable_estimator.value, spin_us=spin_us)
    except RequestError as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    if result is not None:
        out.print_json(json.dumps({k: result.get(k) for k in ("status", "stable", "final_location", "landing_error_m", "mass_settle_s")}))
        raise typer.Exit(EXIT_OK if result.get("stable") else EXIT_FLIGHT_FAILED)


def fly(
    mission: Annotated[Path, typer.Argument(help="mission file")],
    out_dir: Annotated[Path, typer.Option("--out", help="directory for the logs, tlog, summary.json, plots.png")],
    realtime: Annotated[bool, typer.Option("--realtime", help="real time instead of lockstep")] = False,
    port: Annotated[int, typer.Option(min=0, max=65535, help="loopback UDP port of the MAVLink link (0: a free one)")] = 0,
    vehicle: Annotated[Optional[str], typer.Option(help="vehicle name on Zenoh (default: fly-PORT)")] = None,
    signing_key_file: SigningKeyFile = None,
    rt_priority: RtPriority = 0,
    spin_us: Annotated[Optional[int], typer.Option(
        "--spin-us", min=0, max=MAX_SPIN_US, help="lockstep: both processes poll for each other's datagrams this "
        f"long before sleeping, each on a CPU of its own where there are two (µs; default {LOCKSTEP_SPIN_US} in lockstep, 0 with --rt-priority: a real-time loop "
        "that spins keeps the cores from every other thread; 0: off; real time: 0 only). "
        "docs/performance.md \"Spinning\"")] = None,
) -> None:
    """Fly a mission end to end: the plant and the companion as separate processes (MAVLink on
    loopback, Zenoh in peer mode), lockstep by default. With a signing key both sign and verify
    (the key reaches them through the environment, never their command line)."""
    from companion.node.main import fly as do_fly

    if realtime and spin_us:
        err.print(f"[red]error:[/red] --spin-us {spin_us}: only in lockstep (in real time a report is due every period)")
        raise typer.Exit(EXIT_BAD_INPUT)
    if spin_us is None:
        spin_us = 0 if realtime or rt_priority else LOCKSTEP_SPIN_US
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
    s = do_fly(mission, m, out_dir, realtime, port, vehicle or f"fly-{port}", signing_key_file=signing_key_file,
              rt_priority=rt_priority, spin_us=spin_us)
    if s is None:
        err.print("[red]error:[/red] the flight produced no summary (see plant.log)")
        raise typer.Exit(EXIT_FLIGHT_FAILED)
    err.print(f"flew {escape(m.name)} in {time.perf_counter() - t0:.1f} s wall; wrote {escape(str(out_dir))}/")
    raise typer.Exit(EXIT_OK if s.get("stable") else EXIT_FLIGHT_FAILED)
