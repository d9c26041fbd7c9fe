"""``python -m longline.tools.webmonitor``: the web monitor on its own (until ``longline monitor
--web`` takes its place). Flags as ``longline monitor``'s Zenoh flags."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

from longline.tools.webmonitor.server import NICE, run_web_monitor


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m longline.tools.webmonitor")
    ap.add_argument("--zenoh", help="router endpoint, e.g. tcp/127.0.0.1:7447 (default: peer mode)")
    ap.add_argument("--zenoh-config", type=Path)
    ap.add_argument("--zenoh-credentials", type=Path)
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=8765)
    ap.add_argument("--vehicle", action="append", help="only this vehicle (repeatable; default: all)")
    ap.add_argument("--mission", action="append", default=[], metavar="[VEHICLE=]FILE",
                    help="mission file for the planned route (repeatable)")
    ap.add_argument("--read-only", action="store_true", help="buttons disabled whatever the role")
    ap.add_argument("--nice", type=int, default=NICE, choices=range(0, 20), metavar="0-19",
                    help=f"scheduling niceness added to this process (default {NICE}; 0: none)")
    a = ap.parse_args(argv)
    missions = {}
    for spec in a.mission:
        name, _, path = spec.rpartition("=")
        missions[name or "*"] = Path(path)
    from longline.base.zenoh_config import ZenohConfigError, zenoh_config

    try:  # bad flags or credentials: exit 2 before anything listens
        zenoh_config(a.zenoh, a.zenoh_config, a.zenoh_credentials)
    except ZenohConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    run_web_monitor(a.zenoh, a.zenoh_config, a.zenoh_credentials, a.host, a.port, a.vehicle, missions,
                    a.read_only, stop, nice=a.nice)
    return 0


if __name__ == "__main__":
    sys.exit(main())
