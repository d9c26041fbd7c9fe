"""The companion's Zenoh node: telemetry out, missions and commands in (docs/zenoh.md).

Keys under ``longline/<vehicle>/``:

- ``telemetry/state`` (put, JSON ``longline.state/1``, 25 Hz of simulated/vehicle time),
- ``telemetry/event`` (put, JSON ``longline.event/1``, congestion control BLOCK: never dropped),
- ``alive`` (liveliness token while the companion runs),
- ``mission`` (queryable: the payload is a mission, JSON or YAML; reply ``longline.reply/1``),
- ``cmd`` (queryable: ``{"cmd": "start" | "release-load" | "abort" | "land" | "status",
  "amount_kg": ...}``; reply ``longline.reply/1``).

Zenoh runs its callbacks on its own threads: they hand each request to the control loop
(``Companion.submit``, a queue) and reply with its answer; nothing in a callback touches the
flight state. If Zenoh cannot be opened (client mode with no router) the companion flies on
and logs locally; the bus retries every 10 s.
"""

from __future__ import annotations

import json
import re
import threading
import time
from pathlib import Path
from typing import Any

import yaml

SCHEMA_STATE = "longline.state/1"
SCHEMA_EVENT = "longline.event/1"
SCHEMA_REPLY = "longline.reply/1"
STATE_RATE_HZ = 25.0
_ENDPOINT = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/[^\s/]+:\d{1,5}$")


class ZenohConfigError(ValueError):
    pass


def check_endpoint(endpoint: str, flag: str = "--zenoh") -> str:
    if not _ENDPOINT.match(endpoint):
        raise ZenohConfigError(f"{flag} {endpoint!r}: expected PROTOCOL/HOST:PORT, e.g. tcp/127.0.0.1:7447")
    return endpoint


def zenoh_config(endpoint: str | None, config_file: Path | None):
    """A ``zenoh.Config``: client of ``endpoint``, from ``config_file``, or peer mode."""
    import zenoh

    if config_file is not None:
        if not Path(config_file).is_file():
            raise ZenohConfigError(f"--zenoh-config {config_file}: no such file")
        try:
            return zenoh.Config.from_file(str(config_file))
        except Exception as e:  # noqa: BLE001 - zenoh raises its own error types
            raise ZenohConfigError(f"--zenoh-config {config_file}: {e}") from None
    cfg = zenoh.Config()
    if endpoint is not None:
        check_endpoint(endpoint)
        cfg.insert_json5("mode", '"client"')
        cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    else:
        cfg.insert_json5("mode", '"peer"')
    return cfg


def reply(ok: bool, message: str, **extra: Any) -> str:
    return json.dumps({"schema": SCHEMA_REPLY, "ok": ok, "message": message, "t_us": int(time.time() * 1e6),
                       **extra})


def parse_command(payload: bytes) -> tuple[str, dict[str, Any]]:
    """``{"cmd": NAME, ...}`` or a bare command name; ``ValueError`` says what is wrong."""
    text = payload.decode("utf-8", errors="strict").strip()
    if not text:
        raise ValueError("empty command")
    if text.startswith("{"):
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"command is not valid JSON: {e}") from None
        if not isinstance(data, dict) or not isinstance(data.get("cmd"), str):
            raise ValueError('command JSON needs a string field "cmd"')
        unknown = set(data) - {"cmd", "amount_kg", "schema", "t_us"}
        if unknown:
            raise ValueError(f"unknown command field(s): {', '.join(sorted(unknown))}")
        return data["cmd"], {k: v for k, v in data.items() if k == "amount_kg"}
    return text, {}


def parse_mission_payload(payload: bytes):
    from mission.schema import MissionError, parse_mission

    try:
        text = payload.decode("utf-8")
    except UnicodeDecodeError:
        raise MissionError("mission payload is not UTF-8 text") from None
    if not text.strip():
        raise MissionError("mission payload is empty")
    try:
        data = json.loads(text) if text.lstrip().startswith("{") else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as e:
        raise MissionError(f"mission payload is not valid JSON/YAML: {e}") from None
    return parse_mission(data, "mission")


class ZenohBus:
    def __init__(self, vehicle: str, endpoint: str | None = None, config_file: Path | None = None,
                 log=None):
        self.vehicle = vehicle
        self.prefix = f"longline/{vehicle}"
        self.endpoint, self.config_file = endpoint, config_file
        self.log = log or (lambda s: print(s, flush=True))
        self.state_period_us = int(1e6 / STATE_RATE_HZ)
        self.session = None
        self.companion = None
        self._entities: list[Any] = []
        self._lock = threading.Lock()
        self._next_try = 0.0
        self.dropped = 0

    def attach(self, companion: Any) -> None:
        self.companion = companion
        self._open()

    def _open(self) -> None:
        import zenoh

        self._next_try = time.monotonic() + 10.0
        try:
            self.session = zenoh.open(zenoh_config(self.endpoint, self.config_file))
        except Exception as e:  # noqa: BLE001
            self.session = None
            self.log(f"[companion] zenoh unavailable ({e}); flying on, logging locally")
            return
        s = self.session
        self.pub_state = s.declare_publisher(f"{self.prefix}/telemetry/state")
        self.pub_event = s.declare_publisher(f"{self.prefix}/telemetry/event",
                                             congestion_control=zenoh.CongestionControl.BLOCK)
        comp = self.companion
        if comp is not None and comp.link.load_source == "zenoh":
            self._entities.append(s.declare_subscriber(comp.load_key, self._on_load))
            self.log(f"[companion] load source: zenoh key {comp.load_key}")
        self._entities += [self.pub_state, self.pub_event,
                          s.liveliness().declare_token(f"{self.prefix}/alive"),
                          s.declare_queryable(f"{self.prefix}/mission", self._on_mission),
                          s.declare_queryable(f"{self.prefix}/cmd", self._on_cmd)]
        self.log(f"[companion] zenoh node up: {self.prefix}/...")

    # callbacks on Zenoh's threads ------------------------------------------------
    def _on_load(self, sample: Any) -> None:
        """``longline.load/1``: ``{"t_us": int, "p_ned_m": [n, e, d], "v_ned_m_s": [...]}``."""
        from longline import frames

        try:
            d = json.loads(sample.payload.to_string())
            p, vel, t_us = d["p_ned_m"], d["v_ned_m_s"], int(d["t_us"])
            if len(p) != 3 or len(vel) != 3 or not all(isinstance(x, (int, float)) and x == x for x in (*p, *vel)):
                raise ValueError("p_ned_m and v_ned_m_s need 3 finite numbers")
        except (ValueError, KeyError, TypeError) as e:
            self.dropped += 1
            if self.dropped in (1, 10, 100, 1000):
                self.log(f"[companion] bad load sample dropped ({self.dropped}): {e}")
            return
        self.companion.load_samples.put((t_us, frames.world_from_ned(tuple(map(float, p))),
                                         frames.world_from_ned(tuple(map(float, vel)))))

    def _on_mission(self, query: Any) -> None:
        from mission.schema import MissionError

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
        try:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            cmd, args = parse_command(payload)
            ok, msg = self.companion.submit("cmd", (cmd, args))
        except (ValueError, UnicodeDecodeError) as e:
            ok, msg = False, f"bad command: {e}"
        except Exception as e:  # noqa: BLE001
            ok, msg = False, f"command refused: {type(e).__name__}: {e}"
        query.reply(query.key_expr, reply(ok, msg))

    # publishing from the control loop ------------------------------------------
    def _ready(self) -> bool:
        if self.session is None and time.monotonic() >= self._next_try:
            self._open()
        return self.session is not None

    def publish_state(self, state: dict, t_us: int) -> None:
        if self._ready():
            self.pub_state.put(json.dumps({"schema": SCHEMA_STATE, "vehicle": self.vehicle, "t_us": t_us, **state}))

    def publish_event(self, event: dict) -> None:
        if self._ready():
            self.pub_event.put(json.dumps({"schema": SCHEMA_EVENT, "vehicle": self.vehicle, **event}))

    def close(self) -> None:
        if self.session is not None:
            for e in self._entities:
                try:
                    e.undeclare()
                except Exception:  # noqa: BLE001
                    pass
            self.session.close()
            self.session = None
