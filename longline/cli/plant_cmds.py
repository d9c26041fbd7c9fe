"""``longline plant``: the SITL plant process."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape

from longline.cli.common import (EXIT_BAD_INPUT, PinCpu, RtPriority, SigningKeyFile, SpinUs, _pin_cpu,
                                 _signing_key, err)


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
    rt_priority: RtPriority = 0,
    spin_us: SpinUs = 0,
    cpu: PinCpu = None,
) -> None:
    """Run the SITL plant: a MAVLink 2 vehicle (PX4-like) flying the paper's physics (or the realistic model)."""
    _pin_cpu(cpu)
    from sitl_plant.server.config import load_plant_config
    from sitl_plant.server.plant_server import Clock, PlantServer, UrlError

    key = _signing_key(signing_key_file)
    try:
        cfg = load_plant_config(config, load_mass_kg, model)
        clk = Clock.parse(clock)
        if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
            raise ValueError(f"--duration-s {duration_s}: must be a positive number")
        server = PlantServer(cfg, mavlink, clk, tlog=tlog, duration_s=duration_s, stats_path=stats,
                             signing_key=key.secret if key is not None else None, spin_us=spin_us)
    except (ValueError, UrlError, OSError) as e:
        err.print(f"[red]error:[/red] {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    from longline.base.priority import freeze_heap, realtime_this_thread

    freeze_heap()  # the model, its tables and numba out of every later collection

    why = realtime_this_thread(rt_priority)  # the physics loop: a stand-in for the autopilot's own board
    if why is not None:
        err.print(f"[yellow]warning:[/yellow] --rt-priority {rt_priority}: {escape(why)}; the plant runs at normal priority")
    server.run()
