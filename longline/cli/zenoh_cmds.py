"""``longline mission upload | cmd | monitor | router | zenoh-credentials``: a running companion
over Zenoh, the router and its credentials."""

from __future__ import annotations

import json
import math
from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape

from longline.base.priority import BACKGROUND_NICE
from longline.cli.common import (EXIT_BAD_INPUT, EXIT_FLIGHT_FAILED, EXIT_NO_VEHICLE, EXIT_OK,
                                 ZenohConfig, ZenohCredentials, ZenohEndpoint, _load_for_mavlink, _zenoh_args, err, out)


mission_app = typer.Typer(no_args_is_help=True, help="Missions on a running companion (over Zenoh).")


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
    mission: Annotated[Path, typer.Argument(help="mission file (.yaml, .yml, .json, or a QGroundControl .plan: "
                                                  "sent as the longline mission it converts to)")],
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


@mission_app.command("export")
def mission_export(
    mission: Annotated[Path, typer.Argument(help="longline mission file (.yaml, .yml, .json)")],
    out_file: Annotated[Path, typer.Option("--out", help="the QGroundControl .plan to write")],
    home: Annotated[str, typer.Option(help="LAT,LON,ALT_AMSL of the world origin (default: the plant's home)")]
    = "47.397742,8.545594,488",
) -> None:
    """Write a longline mission as a QGroundControl .plan (TAKEOFF, speed, a WAYPOINT +
    DO_GRIPPER per along-track drop, LAND; docs/mission-protocol.md). Exit 2 if the mission
    cannot be said in a plan (time-triggered or positive mass events, transit only)."""
    from longline.cli.common import _load
    from mission.qgc_plan import PlanError, export_mission, write_plan
    from mission.route import Home

    try:
        lat, lon, alt = (float(x) for x in home.split(","))
        if not (-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt)):
            raise ValueError
    except ValueError:
        err.print(f"[red]error:[/red] --home {escape(home)!s}: give LAT,LON,ALT (degrees, degrees, m AMSL)")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    m = _load(mission)
    try:
        write_plan(export_mission(m, Home(lat, lon, alt)), out_file)
    except PlanError as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    except OSError as e:
        err.print(f"[red]error:[/red] --out {escape(str(out_file))}: {escape(e.strerror or str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    out.print(f"wrote {escape(str(out_file))}")


class CmdName(str, Enum):
    start = "start"
    release_load = "release-load"
    abort = "abort"
    land = "land"
    status = "status"


def cmd(
    name: Annotated[CmdName, typer.Argument(help="start | release-load | abort | land | status")],
    vehicle: Annotated[str, typer.Option(help="vehicle name")] = "vehicle1",
    amount_kg: Annotated[Optional[float], typer.Option(
        help="release-load: mass to drop [kg], > 0 (checked against the mission's later drops); "
             "without it the whole load is released (gripper open: plant.model realistic with the "
             "robust controller; the companion refuses it otherwise, exit 1)")] = None,
    zenoh: ZenohEndpoint = None,
    zenoh_config: ZenohConfig = None,
    zenoh_credentials: ZenohCredentials = None,
    timeout_s: Annotated[float, typer.Option(min=0.1, max=600.0, help="wait this long for the companion")] = 10.0,
) -> None:
    """Send a command to a vehicle's companion. Exit 0 accepted, 1 refused (by the companion or the
    router's access control), 2 bad input (nothing sent), 3 no companion or no session."""
    if amount_kg is not None and name != CmdName.release_load:
        err.print("[red]error:[/red] --amount-kg is for release-load only")
        raise typer.Exit(EXIT_BAD_INPUT)
    if amount_kg is not None and not (math.isfinite(amount_kg) and amount_kg > 0.0):
        err.print(f"[red]error:[/red] --amount-kg {amount_kg:g}: give a mass > 0 kg, or no --amount-kg "
                  "for a full release (the whole load)")
        raise typer.Exit(EXIT_BAD_INPUT)
    body = {"cmd": name.value} | ({"amount_kg": amount_kg} if amount_kg is not None else {})
    # status is read-only: asked on telemetry/status, which an observer may read (docs/security.md)
    what = "telemetry/status" if name == CmdName.status else "cmd"
    _zenoh_call(vehicle, what, json.dumps(body), zenoh, zenoh_config, timeout_s, zenoh_credentials)


def monitor(
    vehicle: Annotated[str, typer.Option(help="vehicle name")] = "vehicle1",
    zenoh: ZenohEndpoint = None,
    zenoh_config: ZenohConfig = None,
    zenoh_credentials: ZenohCredentials = None,
    record: Annotated[Optional[Path], typer.Option(help="write every telemetry/state sample to this CSV")] = None,
    duration_s: Annotated[Optional[float], typer.Option(min=0.0, help="stop after this many seconds")] = None,
    timeout_s: Annotated[float, typer.Option(min=0.1, max=3600.0, help="wait this long for the companion")] = 10.0,
    web: Annotated[bool, typer.Option("--web", help="serve the live web monitor instead (docs/webmonitor.md): every vehicle on the bus, --vehicle preselected; the buttons go through the router's access control")] = False,
    port: Annotated[int, typer.Option(min=1, max=65535, help="--web: the page's TCP port")] = 8765,
    host: Annotated[str, typer.Option(help="--web: listen on this address (the page has no login of its own: keep 127.0.0.1)")] = "127.0.0.1",
    nice: Annotated[int, typer.Option(min=0, max=19, help="--web: run the monitor this much nicer than normal (0: not at all), so a companion on the same cores keeps the CPU (docs/webmonitor.md, Cost)")] = BACKGROUND_NICE,
) -> None:
    """Live dashboard of a vehicle: phase, mode, location, load and quad, mass estimate vs true,
    cable tension and angle, load error, link health, the last events (fits 80x24; Ctrl-C to
    stop). Exit 0, or 3 when no companion answers for the vehicle within --timeout-s. With
    --web: a page on http://HOST:PORT/ (3-D view, location timeline, mass, tension, link health,
    start / release / land / abort) until Ctrl-C or --duration-s."""
    import time

    if web:
        from longline.cli.web_cmds import serve

        serve(vehicle, _zenoh_args(zenoh, zenoh_config, zenoh_credentials), host, port, duration_s, nice)
        return

    from rich.console import Console
    from rich.live import Live

    from longline.tools.dashboard import Dashboard
    from longline.tools.ops import NoVehicle
    from longline.tools.ops import monitor as run_monitor

    zargs = _zenoh_args(zenoh, zenoh_config, zenoh_credentials)
    dash = Dashboard(vehicle)
    screen = Console(highlight=False)  # its own console: 80 columns when not a terminal (COLUMNS=)
    err.print(f"waiting up to {timeout_s:g} s for vehicle {escape(vehicle)} ...")
    with Live(dash.render(time.monotonic()), console=screen, refresh_per_second=4, transient=False,
              get_renderable=lambda: dash.render(time.monotonic())) as live:
        try:
            n = run_monitor(vehicle, lambda d: dash.on_state(d, time.monotonic()),
                            lambda d: dash.on_event(d, time.monotonic()), zargs["endpoint"], zargs["config_file"],
                            duration_s, record, credentials=zenoh_credentials, wait_s=timeout_s)
        except KeyboardInterrupt:
            n = -1
        except NoVehicle as e:
            live.transient = True
            live.stop()
            err.print(f"[red]error:[/red] {escape(str(e))}")
            raise typer.Exit(EXIT_NO_VEHICLE) from None
    if n >= 0:
        err.print(f"{n} state samples" + (f", recorded to {escape(str(record))}" if record else ""))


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
