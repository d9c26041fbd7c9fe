"""What every command group of the ``longline`` command line shares: the consoles, the exit
codes, loading a mission, the ``--out`` check, the signing key and the Zenoh flags.

Exit codes of every command: 0 success; 1 the command ran but the flight failed (diverged, timed out or not
stable); 2 bad input (mission file, flag): nothing was flown; 3 a server (a vehicle, a Dask
scheduler) did not answer.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.markup import escape

from longline.base.spin import MAX_SPIN_US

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


SpinUs = Annotated[int, typer.Option(
    "--spin-us", min=0, max=MAX_SPIN_US, help="lockstep: wait for the peer's next datagram by polling the socket this "
    "long before sleeping (µs; 0: off). Saves a wake-up per control period when the peer answers within it, "
    "and holds a core while it waits. docs/performance.md \"Spinning\"")]
PinCpu = Annotated[Optional[int], typer.Option(
    "--cpu", min=0, help="run this process on CPU N only (in lockstep with --spin-us, the plant and the companion "
    "each on a core of its own: longline fly does it). docs/performance.md \"Spinning\"")]


def _pin_cpu(cpu: Optional[int]) -> None:
    """``--cpu``: first thing, before any thread starts (a thread inherits the mask); bad: exit 2."""
    if cpu is None:
        return
    from longline.base.priority import pin_this_process

    try:
        pin_this_process(cpu)
    except ValueError as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None


RtPriority = Annotated[int, typer.Option(
    "--rt-priority", min=0, max=99, help="run the control loop under SCHED_FIFO at this priority (1-99; 0: off), "
    "as autopilots run theirs: nothing else on the cores can delay it. Needs root or CAP_SYS_NICE; refused, "
    "it warns and runs at normal priority. docs/performance.md \"Real-time priority\"")]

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


EXIT_NOT_REACHABLE = 3  # a server (the Dask scheduler) did not answer
EXIT_NO_VEHICLE = 3  # no companion answered, or no Zenoh session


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


def version_text() -> str:
    """``longline 0.1.0 (Python 3.11.2, numba 0.60.0)``: the installed distribution's version."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    try:
        v = version("longline")
    except PackageNotFoundError:  # run from a source tree that is not installed
        from longline import __version__ as v
    try:
        nb = f", numba {version('numba')}"
    except PackageNotFoundError:
        nb = ""
    return f"longline {v} (Python {platform.python_version()}{nb})"


def _version_flag(value: bool) -> None:
    if value:
        out.print(escape(version_text()))
        raise typer.Exit(EXIT_OK)


VersionFlag = Annotated[bool, typer.Option("--version", callback=_version_flag, is_eager=True,
                                           help="print longline's version and exit")]
