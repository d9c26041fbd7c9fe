"""Zenoh clients for people: upload a mission, send a command, watch the telemetry.

Used by ``longline mission upload``, ``longline cmd`` and ``longline monitor``. Each opens
its own Zenoh session (peer mode unless ``--zenoh`` / ``--zenoh-config`` say otherwise;
``--zenoh-credentials`` to authenticate to a router with access control, docs/security.md),
waits for the vehicle's liveliness token, and closes the session on exit.
"""

from __future__ import annotations

import csv
import json
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator

from longline.base.zenoh_config import zenoh_config


class NoVehicle(RuntimeError):
    """No companion answered for that vehicle."""


class NotConnected(NoVehicle):
    """No Zenoh session: no router answers, or it refused the credentials."""


class Denied(RuntimeError):
    """The vehicle is alive but the query ended at once unanswered: the router's access control
    refused it (these credentials lack the role), or nothing serves that key."""


@contextmanager
def session(endpoint: str | None, config_file: Path | None, credentials: Path | None = None) -> Iterator[Any]:
    import zenoh

    from longline.base.zenoh_config import describe_open_failure

    cfg = zenoh_config(endpoint, config_file, credentials)
    try:
        s = zenoh.open(cfg)
    except Exception as e:  # noqa: BLE001 - zenoh's own error type
        raise NotConnected(describe_open_failure(endpoint, credentials is not None, e)) from None
    try:
        yield s
    finally:
        s.close()


def wait_for_vehicle(s: Any, vehicle: str, timeout_s: float) -> None:
    key = f"longline/{vehicle}/alive"
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        for r in s.liveliness().get(key, timeout=0.5):
            if r.ok is not None:
                return
        time.sleep(0.1)
    raise NoVehicle(f"no companion for vehicle {vehicle!r} answered within {timeout_s:g} s "
                    f"(liveliness token {key})")


def query(s: Any, key: str, payload: str, timeout_s: float) -> dict:
    t0 = time.monotonic()
    for r in s.get(key, payload=payload, timeout=timeout_s):
        if r.ok is not None:
            return json.loads(r.ok.payload.to_string())
        return {"ok": False, "message": f"error reply: {r.err.payload.to_string()}"}
    if time.monotonic() - t0 < 0.5 * timeout_s:
        # zenoh ends a query unanswered before its timeout only when no queryable may receive it:
        # the router dropped it (access control) or none is declared
        raise Denied(f"{key}: the vehicle is alive but the query was dropped unanswered: the router's "
                     "access control refuses it for these credentials (an operator's are needed), or "
                     "nothing serves that key")
    raise NoVehicle(f"no reply on {key} within {timeout_s:g} s")


def request(vehicle: str, what: str, payload: str, endpoint: str | None = None,
            config_file: Path | None = None, timeout_s: float = 10.0, credentials: Path | None = None) -> dict:
    """Send ``payload`` to ``longline/<vehicle>/<what>`` and return the decoded reply."""
    with session(endpoint, config_file, credentials) as s:
        wait_for_vehicle(s, vehicle, timeout_s)
        return query(s, f"longline/{vehicle}/{what}", payload, timeout_s)


def monitor(vehicle: str, on_state: Callable[[dict], None], on_event: Callable[[dict], None],
            endpoint: str | None = None, config_file: Path | None = None,
            duration_s: float | None = None, record: Path | None = None,
            stop: Callable[[], bool] = lambda: False, credentials: Path | None = None,
            wait_s: float | None = 10.0) -> int:
    """Subscribe to the vehicle's telemetry until ``duration_s`` or ``stop()``; returns the
    number of state samples. ``record`` writes them as CSV (one column per field). With
    ``wait_s`` the vehicle's liveliness token must answer within that time (else
    :class:`NoVehicle`, as for ``request``); ``duration_s`` counts from then."""
    n = 0
    writer = None
    fh = None
    with session(endpoint, config_file, credentials) as s:
        # channel subscribers, polled here: no Python callback runs on Zenoh's threads, so Ctrl-C's
        # undeclare cannot wait on a callback that waits for this thread (the monitor hung on
        # SIGINT now and then in CI with callback subscribers)
        subs = [s.declare_subscriber(f"longline/{vehicle}/telemetry/state"),
                s.declare_subscriber(f"longline/{vehicle}/telemetry/event")]
        kinds = ("state", "event")
        if wait_s is not None:
            try:
                wait_for_vehicle(s, vehicle, wait_s)
            except NoVehicle:
                for sub in subs:
                    sub.undeclare()
                raise
        t_end = None if duration_s is None else time.monotonic() + duration_s
        try:
            while not stop() and (t_end is None or time.monotonic() < t_end):
                got = [(k, sub.try_recv()) for k, sub in zip(kinds, subs)]
                got = [(k, smp) for k, smp in got if smp is not None]
                if not got:
                    time.sleep(0.01)
                    continue
                for kind, smp in got:
                    try:
                        data = json.loads(smp.payload.to_string())
                    except (json.JSONDecodeError, UnicodeDecodeError):
                        continue
                    if kind == "event":
                        on_event(data)
                        continue
                    n += 1
                    on_state(data)
                    if record is not None:
                        if writer is None:
                            Path(record).parent.mkdir(parents=True, exist_ok=True)
                            fh = open(record, "w", newline="")
                            writer = csv.DictWriter(fh, fieldnames=list(data), extrasaction="ignore")
                            writer.writeheader()
                        writer.writerow(data)
        finally:
            for sub in subs:
                sub.undeclare()
            if fh is not None:
                fh.close()
    return n
