"""``longline monitor --web``: the live web monitor (``longline.tools.webmonitor``,
docs/webmonitor.md) behind the ``monitor`` command's Zenoh flags."""

from __future__ import annotations

import signal
import threading
from typing import Optional

import typer
from rich.markup import escape

from longline.base.priority import BACKGROUND_NICE
from longline.cli.common import EXIT_BAD_INPUT, err


def serve(vehicle: str, zargs: dict, host: str, port: int, duration_s: Optional[float], nice: int = BACKGROUND_NICE) -> None:
    """Serve the page until Ctrl-C / SIGTERM (or ``duration_s``); every vehicle on the bus is in
    the picker, ``vehicle`` preselected (``?vehicle=``). A port that cannot be bound exits 2."""
    try:
        import aiohttp  # noqa: F401
    except ImportError:
        err.print("[red]error:[/red] --web needs aiohttp (pip install aiohttp)")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    from longline.tools.webmonitor import run_web_monitor

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    if duration_s is not None:
        timer = threading.Timer(duration_s, stop.set)
        timer.daemon = True
        timer.start()

    def ready(url: str) -> None:
        err.print(f"web monitor on {url}?vehicle={escape(vehicle)}  (Ctrl-C to stop)")

    try:
        run_web_monitor(zargs["endpoint"], zargs["config_file"], zargs["credentials"], host, port,
                        stop=stop, on_ready=ready, log=lambda s: err.print(escape(s)), nice=nice)
    except OSError as e:
        err.print(f"[red]error:[/red] cannot serve on {escape(host)}:{port}: {escape(str(e))}")
        raise typer.Exit(EXIT_BAD_INPUT) from None
    finally:
        stop.set()
