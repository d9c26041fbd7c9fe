"""The companion's Zenoh node: telemetry out, missions and commands in (docs/zenoh.md).

Keys under ``longline/<vehicle>/``:

- ``telemetry/state`` (put, JSON ``longline.state/1``, 25 Hz of simulated/vehicle time),
- ``telemetry/event`` (put, JSON ``longline.event/1``, congestion control BLOCK: never dropped),
- ``alive`` (liveliness token while the companion runs),
- ``mission`` (queryable: the payload is a mission, JSON or YAML; reply ``longline.reply/1``),
- ``cmd`` (queryable: ``{"cmd": "start" | "release-load" | "abort" | "land" | "status",
  "amount_kg": ...}``; reply ``longline.reply/1``).
- ``telemetry/status`` (queryable, read-only: the ``status`` command's reply, for whoever may
  read the telemetry).

Zenoh runs its callbacks on its own threads: they hand each request to the control loop
(``Companion.submit``, a queue) and reply with its answer; nothing in a callback touches the
flight state. If Zenoh cannot be opened (client mode with no router) the companion flies on
and logs locally; the bus retries every 10 s, on its own thread (the control loop never waits
for Zenoh). Once open, zenoh itself reconnects to a restarted router (``CONNECT_RETRY``).

Access control (docs/security.md): with ``credentials`` the node authenticates to a router
that enforces the access rules; a query carries no authenticated identity of its sender, so the
router is the enforcement point and the node only makes sure nothing bypasses it (client mode,
no listener) and counts what reaches it (``requests_seen``, in the ``status`` reply).
"""

from __future__ import annotations

import json
import math
import queue
import threading
import time
from pathlib import Path
from typing import Any

from longline.base.priority import BACKGROUND_NICE, lower_this_thread, lower_threads
from longline.base.zenoh_config import ZenohConfigError, describe_open_failure, zenoh_config

#: niceness added to every thread of the companion but the control loop's: zenoh's runtime, its
#: callbacks and the two writer threads (docs/webmonitor.md "Cost")
TELEMETRY_NICE = BACKGROUND_NICE
SCHEMA_STATE = "longline.state/1"
SCHEMA_EVENT = "longline.event/1"
SCHEMA_REPLY = "longline.reply/1"
STATE_RATE_HZ = 25.0


def reply(ok: bool, message: str, **extra: Any) -> str:
    return json.dumps({"schema": SCHEMA_REPLY, "ok": ok, "message": message, "t_us": int(time.time() * 1e6),
                       **extra})


def _json(text: str, what: str) -> Any:
    """``json.loads`` whose only error is ``ValueError`` (it raises ``RecursionError`` for deep
    nesting: ``[[[[...`` of a few thousand brackets)."""
    try:
        return json.loads(text)
    except RecursionError:
        raise ValueError(f"{what} is not valid JSON: nested too deeply") from None
    except ValueError as e:  # JSONDecodeError; Python's limit on the digits of an integer
        raise ValueError(f"{what} is not valid JSON: {e}") from None


def _finite(x: Any) -> float | None:
    """``x`` as a finite float if it is a JSON number (not a bool), else None."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    try:
        f = float(x)
    except OverflowError:  # an integer beyond the float range
        return None
    return f if math.isfinite(f) else None


def parse_command(payload: bytes) -> tuple[str, dict[str, Any]]:
    """``{"cmd": NAME, ...}`` or a bare command name; ``ValueError`` says what is wrong."""
    text = payload.decode("utf-8", errors="strict").strip()
    if not text:
        raise ValueError("empty command")
    if text.startswith("{"):
        data = _json(text, "command")
        if not isinstance(data, dict) or not isinstance(data.get("cmd"), str):
            raise ValueError('command JSON needs a string field "cmd"')
        unknown = set(data) - {"cmd", "amount_kg", "schema", "t_us"}
        if unknown:
            raise ValueError(f"unknown command field(s): {', '.join(sorted(unknown))}")
        return data["cmd"], {k: v for k, v in data.items() if k == "amount_kg"}
    return text, {}


def parse_mission_payload(payload: bytes):
    from mission.schema import MissionError, parse_mission, parse_text

    try:
        text = payload.decode("utf-8")
    except UnicodeDecodeError:
        raise MissionError("mission payload is not UTF-8 text") from None
    if not text.strip():
        raise MissionError("mission payload is empty")
    # the loader of mission files (YAML 1.2 floats, no duplicate keys; only MissionError escapes)
    data = parse_text(text, "mission payload", "json" if text.lstrip().startswith("{") else "yaml", "JSON/YAML")
    return parse_mission(data, "mission")


def parse_load_sample(payload: bytes) -> tuple[int, tuple[float, float, float], tuple[float, float, float]]:
    """``longline.load/1``, ``{"t_us": T, "p_ned_m": [n, e, d], "v_ned_m_s": [vn, ve, vd]}`` →
    ``(t_us, p_ned_m, v_ned_m_s)``; ``ValueError`` says what is wrong."""
    d = _json(payload.decode("utf-8"), "load sample")
    if not isinstance(d, dict):
        raise ValueError("load sample must be a JSON object")
    missing = [k for k in ("t_us", "p_ned_m", "v_ned_m_s") if k not in d]
    if missing:
        raise ValueError(f"load sample needs {', '.join(missing)}")
    t_us = _finite(d["t_us"])
    if t_us is None or t_us < 0:
        raise ValueError("t_us must be a non-negative number of microseconds")
    vecs = []
    for key in ("p_ned_m", "v_ned_m_s"):
        x = d[key]
        vec = tuple(_finite(c) for c in x) if isinstance(x, list) else ()
        if len(vec) != 3 or None in vec:
            raise ValueError(f"{key} needs 3 finite numbers")
        vecs.append(vec)
    return int(t_us), vecs[0], vecs[1]


class ZenohBus:
    def __init__(self, vehicle: str, endpoint: str | None = None, config_file: Path | None = None,
                 log=None, credentials: Path | None = None):
        self.vehicle = vehicle
        self.prefix = f"longline/{vehicle}"
        self.endpoint, self.config_file = endpoint, config_file
        self.credentials = credentials
        #: requests that reached the queryables (reported by ``cmd status``): what the router's
        #: access control refused never arrives here
        self.requests_seen = {"mission": 0, "cmd": 0, "status": 0}
        self.log = log or (lambda s: print(s, flush=True))
        self.state_period_us = int(1e6 / STATE_RATE_HZ)
        self.session = None
        self.companion = None
        self._entities: list[Any] = []
        self._lock = threading.Lock()
        self._next_try = 0.0
        self._opening = False  # a retry of the open runs on its own thread
        self._closed = False
        self.dropped = 0
        # events go out on a writer thread: a put with congestion control BLOCK waits while the
        # link's queue is full (a hung router: up to 5 s, then zenoh closes the link)
        self._events: queue.Queue = queue.Queue(maxsize=10000)
        self._event_writer: threading.Thread | None = None
        self.events_dropped = 0
        self._states: queue.Queue = queue.Queue(maxsize=64)  # (state, t_us) for the state writer thread
        self._state_writer: threading.Thread | None = None
        self.states_dropped = 0

    def attach(self, companion: Any) -> None:
        self.companion = companion
        self._open()

    def _open(self) -> None:
        import zenoh

        self._next_try = time.monotonic() + 10.0
        try:
            s = zenoh.open(zenoh_config(self.endpoint, self.config_file, self.credentials))
        except Exception as e:  # noqa: BLE001
            why = str(e) if isinstance(e, ZenohConfigError) else describe_open_failure(
                self.endpoint, self.credentials is not None, e)
            self.log(f"[companion] zenoh unavailable ({why}); flying on, logging locally")
            return
        self.pub_state = s.declare_publisher(f"{self.prefix}/telemetry/state")
        self.pub_event = s.declare_publisher(f"{self.prefix}/telemetry/event",
                                             congestion_control=zenoh.CongestionControl.BLOCK)
        comp = self.companion
        if comp is not None and comp.link.load_source == "zenoh":
            self._entities.append(s.declare_subscriber(comp.load_key, self._on_load))
            self.log(f"[companion] load source: zenoh key {comp.load_key}")
        # the queryables before the liveliness token: a client that sees the vehicle alive finds
        # them declared (ops.query takes a query that ends at once unanswered for a refusal)
        self._entities += [self.pub_state, self.pub_event,
                          s.declare_queryable(f"{self.prefix}/mission", self._on_mission),
                          s.declare_queryable(f"{self.prefix}/cmd", self._on_cmd),
                          s.declare_queryable(f"{self.prefix}/telemetry/status", self._on_status),
                          s.liveliness().declare_token(f"{self.prefix}/alive")]
        with self._lock:  # the session is published last: a publisher exists once it is set
            if self._closed:
                s.close()
                return
            self.session = s
        # zenoh's runtime threads (and its callbacks) after the control loop (the main thread)
        lower_threads(TELEMETRY_NICE, keep={threading.main_thread().native_id})
        self.log(f"[companion] zenoh node up: {self.prefix}/...")

    # callbacks on Zenoh's threads ------------------------------------------------
    def _on_load(self, sample: Any) -> None:
        """``longline.load/1``: ``{"t_us": int, "p_ned_m": [n, e, d], "v_ned_m_s": [...]}``."""
        from longline.base import frames

        try:
            t_us, p, vel = parse_load_sample(sample.payload.to_bytes())
        except ValueError as e:
            self.dropped += 1
            if self.dropped in (1, 10, 100, 1000):
                self.log(f"[companion] bad load sample dropped ({self.dropped}): {e}")
            return
        self.companion.load_samples.put((t_us, frames.world_from_ned(p), frames.world_from_ned(vel)))

    def _on_mission(self, query: Any) -> None:
        from mission.schema import MissionError

        self.requests_seen["mission"] += 1
        try:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            m = parse_mission_payload(payload)
            ok, msg = self.companion.submit("mission", m)
        except MissionError as e:
            ok, msg = False, str(e)
        except Exception as e:  # noqa: BLE001
            ok, msg = False, f"mission refused: {type(e).__name__}: {e}"
        query.reply(query.key_expr, reply(ok, msg))

    def _on_cmd(self, query: Any) -> None:
        self.requests_seen["cmd"] += 1
        extra: dict[str, Any] = {}
        try:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            cmd, args = parse_command(payload)
            ok, msg = self.companion.submit("cmd", (cmd, args))
            if cmd == "status":
                extra["zenoh_requests"] = dict(self.requests_seen)
        except (ValueError, UnicodeDecodeError) as e:
            ok, msg = False, f"bad command: {e}"
        except Exception as e:  # noqa: BLE001
            ok, msg = False, f"command refused: {type(e).__name__}: {e}"
        query.reply(query.key_expr, reply(ok, msg, **extra))

    def _on_status(self, query: Any) -> None:
        """``telemetry/status``: the ``status`` command's answer, read-only (the payload is
        ignored), under ``telemetry/`` so that whoever may read the telemetry may ask it."""
        self.requests_seen["status"] += 1
        try:
            ok, msg = self.companion.submit("cmd", ("status", {}))
        except Exception as e:  # noqa: BLE001
            ok, msg = False, f"status failed: {type(e).__name__}: {e}"
        query.reply(query.key_expr, reply(ok, msg, zenoh_requests=dict(self.requests_seen)))

    # publishing from the control loop ------------------------------------------
    def _ready(self) -> bool:
        """Never blocks the control loop: a retry of the open (a TCP connect to an unreachable
        router can take seconds) runs on its own thread."""
        if self.session is None and not self._opening and time.monotonic() >= self._next_try:
            self._opening = True
            self._next_try = time.monotonic() + 10.0
            threading.Thread(target=self._retry_open, name="zenoh-open", daemon=True).start()
        return self.session is not None

    def _retry_open(self) -> None:
        try:
            self._open()
        finally:
            self._opening = False

    def publish_state(self, state: dict, t_us: int) -> None:
        """Hand ``state`` to the state writer thread: the JSON and the put happen there, never on
        the control loop (docs/performance.md); a full queue drops the sample (counted)."""
        if not self._ready():
            return
        if self._state_writer is None:
            self._state_writer = threading.Thread(target=self._write_states, name="zenoh-state", daemon=True)
            self._state_writer.start()
        try:
            self._states.put_nowait((state, t_us))
        except queue.Full:
            self.states_dropped += 1

    def _write_states(self) -> None:
        lower_this_thread(TELEMETRY_NICE)
        while (item := self._states.get()) is not None:
            state, t_us = item
            try:
                self.pub_state.put(json.dumps({"schema": SCHEMA_STATE, "vehicle": self.vehicle, "t_us": t_us, **state}))
            except Exception:  # noqa: BLE001 - the session is closing
                return

    def publish_event(self, event: dict) -> None:
        if not self._ready():
            return
        if self._event_writer is None:
            self._event_writer = threading.Thread(target=self._write_events, name="zenoh-events", daemon=True)
            self._event_writer.start()
        try:
            self._events.put_nowait(json.dumps({"schema": SCHEMA_EVENT, "vehicle": self.vehicle, **event}))
        except queue.Full:
            self.events_dropped += 1

    def _write_events(self) -> None:
        lower_this_thread(TELEMETRY_NICE)
        while (text := self._events.get()) is not None:
            try:
                self.pub_event.put(text)
            except Exception:  # noqa: BLE001 - the session is closing
                return

    def close(self) -> None:
        with self._lock:
            self._closed = True
        if self._event_writer is not None:  # what is queued goes out first (bounded wait)
            try:
                self._events.put(None, timeout=1.0)
            except queue.Full:
                pass
            self._event_writer.join(2.0)
        if self._state_writer is not None:
            try:
                self._states.put(None, timeout=1.0)
            except queue.Full:
                pass
            self._state_writer.join(2.0)
        if self.session is not None:
            for e in self._entities:
                try:
                    e.undeclare()
                except Exception:  # noqa: BLE001
                    pass
            self.session.close()
            self.session = None
