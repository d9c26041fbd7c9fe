"""The live web monitor: a process that subscribes to the Zenoh bus and serves a page
(docs/webmonitor.md).

- Zenoh side (its own thread, ``Hub``): one client/peer session (``zenoh_config``: the same
  endpoints, config files and credentials as every other client of the project) subscribed to
  ``longline/*/telemetry/state`` and ``longline/*/telemetry/event``, a liveliness subscriber
  and a periodic liveliness query on ``longline/*/alive`` (the vehicle picker), and one
  harmless probe per vehicle to learn the role: ``{"cmd": "status"}`` sent on
  ``longline/<v>/cmd``, the key the commands use. The router answers it for an operator and
  drops it at once for an observer (``ops.Denied``): the page then shows the buttons disabled.
  A session that cannot open (no router yet, refused credentials) is retried every second;
  once open, zenoh reconnects it to a restarted router by itself.
- Web side (aiohttp, the asyncio loop): ``/`` the page, ``/static/*``, ``/ws`` a websocket
  that pushes the selected vehicle's new samples at ``PUSH_HZ`` (every sample, batched), events
  at once, the vehicle list when it changes; it takes ``select`` and ``cmd`` messages. Commands
  go out as the same Zenoh ``cmd`` queries as ``longline cmd`` (``ops.query``), through the
  router's access control: nothing is filtered here, a viewer's forged command is refused by
  the router. ``/api/vehicles`` is the vehicle list as JSON.

Nothing here touches the companion except through Zenoh: the companion's loop never waits on
the monitor (its state puts are dropped under congestion, docs/zenoh.md).
"""

from __future__ import annotations

import asyncio
import collections
import json
import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from companion.automaton import LOCATION_NAMES
from longline.base.priority import BACKGROUND_NICE, lower_threads

STATIC = Path(__file__).resolve().parent / "static"
PUSH_HZ = 10.0  # the page redraws at 10 Hz (static/app.js REDRAW_MS)
HISTORY = 3000  # state samples kept per vehicle (2 min at 25 Hz), sent to a (re)connecting page
EVENTS = 300
STATE_PERIOD_US = 40_000  # the companion's 25 Hz (companion.node.bus.STATE_RATE_HZ)
QUERY_TIMEOUT_S = 10.0
COMMANDS = ("start", "release-load", "land", "abort")
#: Niceness the monitor adds to itself by default: the page is presentation, the companion's loop
#: on the same cores must win the CPU (docs/webmonitor.md, "Cost").
NICE = BACKGROUND_NICE
MIN_FLYABLE_LOAD_KG = 0.05  # what the companion keeps (companion.node.flight): "release all" drops the rest


def planned_route(mission_path: Path, max_points: int = 400) -> dict[str, Any]:
    """The reference trajectory of the load that the automaton will fly for a mission (world
    frame), run here on its own like ``mission.compile.plan``, and the landing point."""
    from companion import automaton as am
    from mission.compile import traj_const
    from mission.schema import load_mission

    m = load_mission(Path(mission_path))
    tc = traj_const(m.betas, m.start, m.landing, m.phases == "transit", m.ground_ops)
    st, dt, pts = am.initial_state(tc), 0.05, []
    for _ in range(int(min(m.sim.max_duration_s, 3600.0) / dt)):
        pts.append(tuple(float(x) for x in am.reference(st, tc).p))
        st = am.step(st, dt, st.s, st.h, tc)
        if (tc.transit_only and st.s >= m.betas.transit_end_m) or st.loc == am.FA_HLZ:
            pts.append(tuple(float(x) for x in am.reference(st, tc).p))
            break
    step = max(1, len(pts) // max_points)
    route = pts[::step] + ([pts[-1]] if pts and (len(pts) - 1) % step else [])
    return {"mission": m.name, "route": route, "start": [m.start.x_m, m.start.y_m, m.start.z_m],
            "landing": [m.landing.x_m, m.landing.y_m, m.landing.z_m]}


@dataclass
class Vehicle:
    name: str
    alive: bool = False
    role: str = "unknown"  # operator | viewer | unknown (the probe's answer)
    role_why: str = ""
    seq: int = 0  # samples received (the page's cursor)
    states: collections.deque = field(default_factory=lambda: collections.deque(maxlen=HISTORY))
    events: collections.deque = field(default_factory=lambda: collections.deque(maxlen=EVENTS))
    ev_seq: int = 0
    last_rx: float = 0.0  # monotonic
    last_t_us: int | None = None
    lost: int = 0  # samples missing in the t_us sequence (25 Hz of vehicle time)
    restarts: int = 0  # vehicle time went backwards (a new plant/companion)
    mission: str | None = None
    route: dict | None = None
    probe_at: float = 0.0

    def link(self, now: float) -> dict[str, Any]:
        rx = self.seq
        last = self.states[-1] if self.states else {}
        return {"rx": rx, "lost": self.lost, "loss_pct": 100.0 * self.lost / max(1, rx + self.lost),
                "age_ms": None if not self.last_rx else round(1000.0 * (now - self.last_rx), 1),
                "setpoint_age_ms": last.get("setpoint_age_ms"), "restarts": self.restarts}

    def summary(self) -> dict[str, Any]:
        return {"name": self.name, "alive": self.alive, "role": self.role, "role_why": self.role_why,
                "mission": self.mission}


class Hub:
    """The Zenoh session and what it received; callbacks run on zenoh's threads, the web side
    reads under the same lock."""

    def __init__(self, endpoint: str | None, config_file: Path | None, credentials: Path | None,
                 vehicles: Sequence[str] | None = None, missions: dict[str, Path] | None = None,
                 log: Callable[[str], None] = print):
        self.endpoint, self.config_file, self.credentials = endpoint, config_file, credentials
        self.only = set(vehicles) if vehicles else None
        self.missions = dict(missions or {})
        self.log = log
        self.lock = threading.Lock()
        self.vehicles: dict[str, Vehicle] = {}
        self.version = 0  # bumped when the vehicle list or a role changes
        self.zenoh_status = "connecting"
        self.session: Any = None
        self._entities: list[Any] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="webmonitor-zenoh", daemon=True)

    # -- zenoh thread ------------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        s, self.session = self.session, None
        if s is not None:
            for e in self._entities:
                try:
                    e.undeclare()
                except Exception:  # noqa: BLE001 - closing anyway
                    pass
            s.close()

    def _vehicle(self, name: str) -> Vehicle | None:
        if self.only is not None and name not in self.only:
            return None
        v = self.vehicles.get(name)
        if v is None:
            v = self.vehicles[name] = Vehicle(name)
            self.version += 1
        return v

    @staticmethod
    def _name(key: str) -> str:
        parts = str(key).split("/")
        return parts[1] if len(parts) > 2 else ""

    def _on_state(self, sample: Any) -> None:
        try:
            d = json.loads(sample.payload.to_string())
        except ValueError:
            return
        if not isinstance(d, dict):
            return
        now = time.monotonic()
        with self.lock:
            v = self._vehicle(self._name(sample.key_expr))
            if v is None:
                return
            t_us = d.get("t_us")
            if isinstance(t_us, int):
                if v.last_t_us is not None:
                    if t_us < v.last_t_us:
                        v.restarts += 1
                    else:
                        gap = round((t_us - v.last_t_us) / STATE_PERIOD_US) - 1
                        v.lost += max(0, min(gap, 1000))
                v.last_t_us = t_us
            d["rx_ms"] = round(time.time() * 1000.0, 1)
            v.seq += 1
            d["seq"] = v.seq
            v.states.append(d)
            v.last_rx = now
            if not v.alive:
                v.alive, self.version = True, self.version + 1
            if d.get("mission") != v.mission:
                v.mission = d.get("mission")
                v.route = None
                self.version += 1

    def _on_event(self, sample: Any) -> None:
        try:
            d = json.loads(sample.payload.to_string())
        except ValueError:
            return
        with self.lock:
            v = self._vehicle(self._name(sample.key_expr))
            if v is None or not isinstance(d, dict):
                return
            v.ev_seq += 1
            d["seq"] = v.ev_seq
            v.events.append(d)

    def _on_alive(self, sample: Any) -> None:
        import zenoh

        alive = sample.kind == zenoh.SampleKind.PUT
        with self.lock:
            v = self._vehicle(self._name(sample.key_expr))
            if v is not None and v.alive != alive:
                v.alive = alive
                if alive:
                    v.role, v.probe_at = "unknown", 0.0  # a restarted vehicle: ask again
                self.version += 1

    def _open(self) -> bool:
        import zenoh

        from longline.base.zenoh_config import describe_open_failure, zenoh_config

        try:
            s = zenoh.open(zenoh_config(self.endpoint, self.config_file, self.credentials))
        except Exception as e:  # noqa: BLE001 - zenoh's own error type
            why = describe_open_failure(self.endpoint, self.credentials is not None, e)
            if self.zenoh_status != why:
                self.log(f"[webmonitor] zenoh: {why}; retrying every second")
                with self.lock:
                    self.zenoh_status, self.version = why, self.version + 1
            return False
        self._entities = [
            s.declare_subscriber("longline/*/telemetry/state", self._on_state),
            s.declare_subscriber("longline/*/telemetry/event", self._on_event),
            s.liveliness().declare_subscriber("longline/*/alive", self._on_alive, history=True)]
        self.session = s
        with self.lock:
            self.zenoh_status, self.version = "connected", self.version + 1
        self.log("[webmonitor] zenoh session open")
        return True

    def _run(self) -> None:
        while not self._stop.is_set():
            if self.session is None and not self._open():
                self._stop.wait(1.0)
                continue
            self._discover()
            self._probe_roles()
            self._load_routes()
            self._stop.wait(1.0)

    def _discover(self) -> None:
        try:
            names = {self._name(r.ok.key_expr) for r in self.session.liveliness().get("longline/*/alive", timeout=1.0)
                     if r.ok is not None}
        except Exception:  # noqa: BLE001 - the session is closing
            return
        with self.lock:
            for n in names:
                v = self._vehicle(n)
                if v is not None and not v.alive:
                    v.alive, self.version = True, self.version + 1
            for v in self.vehicles.values():
                if v.alive and v.name not in names and time.monotonic() - v.last_rx > 3.0:
                    v.alive, self.version = False, self.version + 1

    def _probe_roles(self) -> None:
        from longline.tools.ops import Denied, NoVehicle, query

        with self.lock:
            todo = [v for v in self.vehicles.values() if v.alive and v.role == "unknown"
                    and time.monotonic() >= v.probe_at]
        for v in todo:
            v.probe_at = time.monotonic() + 5.0
            try:
                query(self.session, f"longline/{v.name}/cmd", '{"cmd": "status"}', 5.0)
                role, why = "operator", "the router passed a status query on cmd"
            except Denied:
                role, why = "viewer", "the router's access control dropped a status query on cmd"
            except NoVehicle:
                continue
            except Exception:  # noqa: BLE001 - the session is closing
                continue
            with self.lock:
                v.role, v.role_why, self.version = role, why, self.version + 1
            self.log(f"[webmonitor] {v.name}: role {role} ({why})")

    def _load_routes(self) -> None:
        with self.lock:
            todo = [v for v in self.vehicles.values() if v.route is None and (v.mission or v.name in self.missions)]
        for v in todo:
            path = self.missions.get(v.name) or self.missions.get("*")
            if path is None and v.mission:
                cand = Path(__file__).resolve().parents[3] / "mission" / "examples" / f"{v.mission}.yaml"
                path = cand if cand.is_file() else None
            route: dict = {"mission": v.mission, "route": [], "landing": None}
            if path is not None:
                try:
                    route = planned_route(path)
                except Exception as e:  # noqa: BLE001 - a bad mission file: no route drawn
                    self.log(f"[webmonitor] {v.name}: no planned route from {path}: {e}")
            with self.lock:
                v.route, self.version = route, self.version + 1

    # -- web side ----------------------------------------------------------------------
    def snapshot(self) -> dict[str, Any]:
        with self.lock:
            return {"type": "vehicles", "zenoh": self.zenoh_status, "version": self.version,
                    "location_names": LOCATION_NAMES, "min_flyable_load_kg": MIN_FLYABLE_LOAD_KG,
                    "vehicles": [v.summary() for v in sorted(self.vehicles.values(), key=lambda v: v.name)]}

    def command(self, vehicle: str, body: dict[str, Any]) -> dict[str, Any]:
        """One ``cmd`` query (blocking: run it off the event loop)."""
        from longline.tools.ops import Denied, NoVehicle, query

        s = self.session
        if s is None:
            return {"ok": False, "no_reply": True, "message": f"no Zenoh session ({self.zenoh_status})"}
        try:
            return query(s, f"longline/{vehicle}/cmd", json.dumps(body), QUERY_TIMEOUT_S)
        except Denied as e:
            return {"ok": False, "refused_by": "router", "message": f"refused by the router's access control: {e}"}
        except NoVehicle as e:
            return {"ok": False, "no_reply": True, "message": str(e)}


def _cmd_body(msg: dict[str, Any]) -> dict[str, Any] | str:
    """The ``cmd`` payload of a page's command message, or why it is not one."""
    cmd = msg.get("cmd")
    if cmd not in COMMANDS:
        return f"unknown command {cmd!r}: use {', '.join(COMMANDS)}"
    body: dict[str, Any] = {"cmd": cmd}
    if cmd == "release-load":
        a = msg.get("amount_kg")
        if isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a) or a <= 0:
            return "release-load needs a positive amount_kg"
        body["amount_kg"] = float(a)
    return body


def make_app(hub: Hub, read_only: bool = False):
    from aiohttp import WSMsgType, web

    async def index(_req):
        return web.FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})

    async def api_vehicles(_req):
        return web.json_response(hub.snapshot() | {"read_only": read_only})

    async def ws_handler(req):
        ws = web.WebSocketResponse(heartbeat=10.0)
        await ws.prepare(req)
        sel: dict[str, Any] = {"vehicle": None, "seq": 0, "ev": 0, "version": -1}

        async def send(obj: dict) -> None:
            await ws.send_str(json.dumps(obj, allow_nan=False, default=str))

        def history(name: str) -> dict[str, Any]:
            with hub.lock:
                v = hub.vehicles.get(name)
                if v is None:
                    return {"type": "history", "vehicle": name, "states": [], "events": [], "route": None}
                sel.update(seq=v.seq, ev=v.ev_seq)
                return {"type": "history", "vehicle": name, "states": list(v.states), "events": list(v.events),
                        "route": v.route, "link": v.link(time.monotonic())}

        async def pusher() -> None:
            period = 1.0 / PUSH_HZ
            while not ws.closed:
                snap = None
                with hub.lock:
                    if hub.version != sel["version"]:
                        sel["version"] = hub.version
                        snap = True
                if snap:
                    await send(hub.snapshot() | {"read_only": read_only})
                    with hub.lock:
                        v = hub.vehicles.get(sel["vehicle"] or "")
                        route = v.route if v else None
                    await send({"type": "route", "vehicle": sel["vehicle"], "route": route})
                name = sel["vehicle"]
                out = None
                with hub.lock:
                    v = hub.vehicles.get(name or "")
                    if v is not None:
                        new = [s for s in list(v.states)[-(v.seq - sel["seq"]):]] if v.seq > sel["seq"] else []
                        evs = [e for e in v.events if e["seq"] > sel["ev"]]
                        sel.update(seq=v.seq, ev=v.ev_seq)
                        out = {"type": "states", "vehicle": name, "states": new[-HISTORY:], "events": evs,
                               "link": v.link(time.monotonic())}
                if out is not None:
                    await send(out)
                await asyncio.sleep(period)

        task = asyncio.get_running_loop().create_task(pusher())
        try:
            async for m in ws:
                if m.type != WSMsgType.TEXT:
                    continue
                try:
                    msg = json.loads(m.data)
                except ValueError:
                    continue
                if not isinstance(msg, dict):
                    continue
                if msg.get("type") == "select" and isinstance(msg.get("vehicle"), str):
                    sel["vehicle"] = msg["vehicle"]
                    await send(history(msg["vehicle"]))
                elif msg.get("type") == "cmd":
                    body = _cmd_body(msg)
                    vehicle = msg.get("vehicle") if isinstance(msg.get("vehicle"), str) else sel["vehicle"]
                    if isinstance(body, str) or not vehicle:
                        rep = {"ok": False, "message": body if isinstance(body, str) else "no vehicle selected"}
                    else:
                        rep = await asyncio.get_running_loop().run_in_executor(None, hub.command, vehicle, body)
                    await send({"type": "reply", "id": msg.get("id"), "vehicle": vehicle, "cmd": msg.get("cmd"), **rep})
        finally:
            task.cancel()
        return ws

    app = web.Application()
    app.router.add_get("/", index)
    app.router.add_get("/api/vehicles", api_vehicles)
    app.router.add_get("/ws", ws_handler)
    app.router.add_static("/static/", STATIC)
    return app


def run_web_monitor(endpoint: str | None = None, config_file: Path | None = None, credentials: Path | None = None,
                    host: str = "127.0.0.1", port: int = 8765, vehicles: Sequence[str] | None = None,
                    missions: dict[str, Path] | None = None, read_only: bool = False,
                    stop: threading.Event | None = None, on_ready: Callable[[str], None] | None = None,
                    log: Callable[[str], None] = lambda s: print(s, flush=True), nice: int = NICE) -> None:
    """Serve the web monitor on ``http://host:port/`` until ``stop`` is set (or Ctrl-C/SIGTERM in
    the caller). ``endpoint``/``config_file``/``credentials``: the Zenoh session, as for
    ``longline monitor``; ``vehicles``: only these (default: every vehicle alive on the bus);
    ``missions``: ``{vehicle or "*": mission file}`` for the planned route (else a mission of
    mission/examples with the reported name); ``read_only``: buttons disabled whatever the role.
    ``on_ready(url)`` is called once the server listens. ``nice``: added to the niceness of
    every thread of the process (``longline.base.priority``)."""
    from aiohttp import web

    lower_threads(nice)  # every thread; those started later inherit the main thread's
    hub = Hub(endpoint, config_file, credentials, vehicles, missions, log)
    stop = stop or threading.Event()

    async def main() -> None:
        runner = web.AppRunner(make_app(hub, read_only), access_log=None)
        await runner.setup()
        site = web.TCPSite(runner, host, port)
        await site.start()
        url = f"http://{host}:{port}/"
        log(f"[webmonitor] serving {url}")
        if on_ready is not None:
            on_ready(url)
        try:
            while not stop.is_set():
                await asyncio.sleep(0.2)
        finally:
            await runner.cleanup()

    hub.start()
    try:
        asyncio.run(main())
    finally:
        hub.close()
