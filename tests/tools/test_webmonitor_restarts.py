"""The web monitor keeps working across restarts, on real processes: a ``longline router``, a
realtime SITL plant, a companion, ``longline monitor --web`` and a websocket client that
speaks to ``/ws`` as the page does (aiohttp's client; the page itself is driven in Chromium by
tests/tools/test_webmonitor_browser.py, which also reloads it).

1. The vehicle restarts (companion and plant stopped, started again under the same name): the
   monitor sees the vehicle go and come back (liveliness), learns its role again, the samples
   of the new vehicle reach the same open websocket, a command goes through to the new
   companion, and a reconnecting client gets the history.
2. The router restarts on the same port: the monitor's session (and the companion's)
   reconnects by itself, samples flow again on the same websocket, commands go through.
"""

from __future__ import annotations

import asyncio
import json
import threading
import time
from pathlib import Path

import pytest

from longline.tools.harness import Proc, free_tcp_port, start_router, wait_until

pytest.importorskip("aiohttp")

ROOT = Path(__file__).resolve().parents[2]
MISSION = ROOT / "mission" / "examples" / "paper-mass.yaml"

pytestmark = [pytest.mark.slow, pytest.mark.soak]


class PageClient:
    """A websocket client of ``/ws`` in its own thread, as the page: it selects the vehicle,
    keeps every message, reconnects (0.5 s) when the server closes or is not there."""

    def __init__(self, url: str, vehicle: str):
        self.url, self.vehicle = url, vehicle
        self.lock = threading.Lock()
        self.msgs: list[dict] = []
        self.connects = 0
        self._stop = False
        self._ws = None
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_until_complete, args=(self._run(),), daemon=True)
        self._thread.start()

    async def _run(self) -> None:
        import aiohttp

        async with aiohttp.ClientSession() as http:
            while not self._stop:
                try:
                    async with http.ws_connect(self.url, heartbeat=10.0) as ws:
                        self._ws = ws
                        with self.lock:
                            self.connects += 1
                        await ws.send_str(json.dumps({"type": "select", "vehicle": self.vehicle}))
                        async for m in ws:
                            if m.type == aiohttp.WSMsgType.TEXT:
                                with self.lock:
                                    self.msgs.append(json.loads(m.data))
                            if self._stop:
                                break
                except (aiohttp.ClientError, OSError):
                    pass
                self._ws = None
                await asyncio.sleep(0.5)

    def states(self) -> list[dict]:
        with self.lock:
            return [s for m in self.msgs if m.get("type") in ("states", "history") for s in m.get("states", [])]

    def vehicle_info(self) -> dict | None:
        with self.lock:
            for m in reversed(self.msgs):
                if m.get("type") == "vehicles":
                    return next((v for v in m["vehicles"] if v["name"] == self.vehicle), None)
        return None

    def n_msgs(self) -> int:
        with self.lock:
            return len(self.msgs)

    def reply(self, cmd_id: int) -> dict | None:
        with self.lock:
            return next((m for m in self.msgs if m.get("type") == "reply" and m.get("id") == cmd_id), None)

    def send(self, obj: dict) -> None:
        ws = self._ws
        assert ws is not None, "not connected"
        asyncio.run_coroutine_threadsafe(ws.send_str(json.dumps(obj)), self._loop).result(10)

    def drop(self) -> None:
        """Close the connection from this side (the client reconnects)."""
        ws = self._ws
        if ws is not None:
            asyncio.run_coroutine_threadsafe(ws.close(), self._loop).result(10)

    def close(self) -> None:
        self._stop = True
        self.drop()
        self._thread.join(10)


def start_web(rig, endpoint: str) -> tuple[Proc, str]:
    port = free_tcp_port()
    web = rig.start("web", ["monitor", "--web", "--zenoh", endpoint, "--port", str(port), "--vehicle", rig.vehicle])
    wait_until(lambda: "serving http" in web.text() or not web.alive(), 120, "longline monitor --web", rig.diag)
    assert web.alive(), rig.diag()
    return web, f"http://127.0.0.1:{port}/ws"


def command_reaches_companion(page: PageClient, cmd_id: int, rig) -> dict:
    """``land`` while idle: the companion itself answers (it refuses: nothing is flying), so the
    command went through the monitor, the router and back."""
    page.send({"type": "cmd", "id": cmd_id, "vehicle": rig.vehicle, "cmd": "land"})
    rep = wait_until(lambda: page.reply(cmd_id), 30, f"the reply to command {cmd_id}", rig.diag)
    assert "no_reply" not in rep and "refused_by" not in rep, rep
    return rep


def companion_up(rig, comp: Proc) -> None:
    """The companion's Zenoh node is up (a stale compile cache on a loaded machine: minutes)."""
    wait_until(lambda: "zenoh node up" in comp.text() or not comp.alive(), 600, "the companion", rig.diag, period=0.5)
    assert comp.alive(), rig.diag()


def flowing(page: PageClient, since: int, n: int = 10):
    """``n`` samples with ``t_us`` came in after the first ``since`` ones."""
    return lambda: len([s for s in page.states()[since:] if isinstance(s.get("t_us"), int)]) >= n


def test_web_monitor_survives_a_vehicle_restart(rig, router_process):
    router = router_process()
    ep = router.endpoint
    rig.start_plant(MISSION, clock="realtime")
    comp = rig.start_companion("--zenoh", ep, name="companion-1")
    web, url = start_web(rig, ep)
    companion_up(rig, comp)
    page = PageClient(url, rig.vehicle)
    try:
        wait_until(flowing(page, 0, 25), 180, "samples of the first vehicle on the websocket", rig.diag, period=0.2)
        wait_until(lambda: (v := page.vehicle_info()) is not None and v["alive"] and v["role"] == "operator", 60,
                   "the vehicle alive, role operator", lambda: json.dumps(page.vehicle_info()) + rig.diag(), period=0.2)
        first = command_reaches_companion(page, 1, rig)

        # ---- the vehicle goes away (companion and plant stopped)
        rig.procs[0].stop()
        rig.plant.stop()
        wait_until(lambda: (v := page.vehicle_info()) is not None and not v["alive"], 60, "the vehicle gone",
                   lambda: json.dumps(page.vehicle_info()) + rig.diag(), period=0.2)
        mark = len(page.states())
        t_last = max(s["t_us"] for s in page.states() if isinstance(s.get("t_us"), int))

        # ---- and comes back under the same name: same websocket, new samples, role asked again
        rig.start_plant(MISSION, clock="realtime")
        companion_up(rig, rig.start_companion("--zenoh", ep, name="companion-2"))
        wait_until(flowing(page, mark, 25), 180, "samples of the restarted vehicle on the same websocket", rig.diag,
                   period=0.2)
        wait_until(lambda: (v := page.vehicle_info()) is not None and v["alive"] and v["role"] == "operator", 60,
                   "the restarted vehicle alive, role operator", lambda: json.dumps(page.vehicle_info()), period=0.2)
        new = [s for s in page.states()[mark:] if isinstance(s.get("t_us"), int)]
        assert min(s["t_us"] for s in new) < t_last, "a new vehicle: its clock started again"
        links = [m["link"] for m in page.msgs if m.get("type") == "states" and m.get("link")]
        assert links[-1]["restarts"] >= 1, links[-1]
        second = command_reaches_companion(page, 2, rig)
        assert page.connects == 1, "one websocket all along"

        # ---- the browser reconnects: the history of both vehicles' samples comes at once
        page.drop()
        wait_until(lambda: page.connects == 2, 30, "the client to reconnect")
        hist = wait_until(lambda: next((m for m in reversed(page.msgs) if m.get("type") == "history"
                                        and m.get("states")), None) if page.connects == 2 else None, 30, "the history")
        assert len(hist["states"]) >= 50, len(hist["states"])
        print(f"\nvehicle restart: {len(page.states())} samples; replies {first['message']!r} / {second['message']!r}")
    finally:
        page.close()


def test_web_monitor_survives_a_router_restart(rig, tmp_path):
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    router = start_router(tmp_path, ep, name="router-1")
    routers = [router]
    try:
        rig.start_plant(MISSION, clock="realtime")
        comp = rig.start_companion("--zenoh", ep)
        web, url = start_web(rig, ep)
        companion_up(rig, comp)
        page = PageClient(url, rig.vehicle)
        try:
            wait_until(flowing(page, 0, 25), 180, "samples on the websocket", rig.diag, period=0.2)
            command_reaches_companion(page, 1, rig)

            # ---- the router goes down and comes back on the same port
            router.kill9()
            t_down = time.monotonic()
            time.sleep(2.0)
            mark = len(page.states())
            router = start_router(tmp_path, ep, name="router-2")
            routers.append(router)
            wait_until(flowing(page, mark, 25), 120, "samples again after the router restart", lambda: rig.diag()
                       + "\n--- router-2:\n" + router.text()[-2000:], period=0.2)
            gap_s = time.monotonic() - t_down
            rep = wait_until(lambda: _try_command(page, rig), 60, "a command through the new router", rig.diag,
                             period=1.0)
            assert page.connects == 1, "the websocket stayed open across the router restart"
            assert web.alive(), rig.diag()
            print(f"\nrouter restart: samples again {gap_s:.1f} s after the kill; reply {rep['message']!r}")
        finally:
            page.close()
    finally:
        for r in reversed(routers):
            r.stop()


_ids = iter(range(100, 10_000))


def _try_command(page: PageClient, rig) -> dict | None:
    """One ``land`` through the monitor: the reply if the companion answered, else None."""
    i = next(_ids)
    page.send({"type": "cmd", "id": i, "vehicle": rig.vehicle, "cmd": "land"})
    rep = wait_until(lambda: page.reply(i), 30, f"the reply to command {i}")
    if "refused_by" in rep or "no_reply" in rep:
        return None
    return rep
