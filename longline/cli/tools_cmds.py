"""``longline ping | proxy | chaos | keygen | fuzz``: health check, fault proxy, fault campaigns,
signing keys and the fuzzer."""

from __future__ import annotations

import json
import math
import sys
import time
from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.table import Table

from longline.cli.common import (EXIT_BAD_INPUT, EXIT_FLIGHT_FAILED, EXIT_OK,
                                 SigningKeyFile, _load_for_mavlink, _out_dir, _signing_key, err, out)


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
