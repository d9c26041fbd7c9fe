"""The web monitor in a real browser, on a real stack: a ``longline router`` with the shipped
access-control config and freshly issued credentials, a lockstep SITL plant, a companion
authenticated as the vehicle, two web monitors (``python -m longline.tools.webmonitor``), one
with the operator's credentials and one with the observer's, and headless Chromium (Debian's
``chromium`` + ``chromium-driver``) driven by selenium. No mocks.

Covered: the operator's page finds the vehicle (liveliness), learns its role (a status probe
on ``cmd`` that the router passes), starts the flight with its button, shows the load moving,
its numbers are the Zenoh telemetry's (the sample the page shows, found by its ``t_us`` among
the samples this test received itself: same location, same mass estimate), and the page
catches up with the telemetry; release-load (0.02 kg) from the page makes the mass estimate
fall; a reload of the page (browser reconnect) shows the flight again; a screenshot goes to
docs/img/web-monitor.png. The observer's page shows the same flight with every button
disabled, and a command forged into its websocket is refused by the router's access control
(the flight goes on, no landing); that monitor is ``longline monitor --web``. The operator lands
from the page.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
import uuid
from pathlib import Path

import pytest

import yaml

from longline.tools.harness import ENV as _ENV
from longline.tools.webmonitor.server import NICE
from longline.tools.harness import PY, PlantProcess, Proc, TelemetryWatcher, free_tcp_port, free_udp_port, run_longline, start_router, wait_until

ROOT = Path(__file__).resolve().parents[2]
ENV = {k: v for k, v in _ENV.items() if k != "LONGLINE_ZENOH_CREDENTIALS"}
CHROMIUM, CHROMEDRIVER = shutil.which("chromium") or "/usr/bin/chromium", shutil.which("chromedriver") or "/usr/bin/chromedriver"
SCREENSHOT = ROOT / "docs" / "img" / "web-monitor.png"

pytestmark = [
    pytest.mark.browser, pytest.mark.slow,
    pytest.mark.skipif(not (Path(CHROMIUM).exists() and Path(CHROMEDRIVER).exists()),
                       reason="needs Debian's chromium and chromium-driver (apt-get install chromium chromium-driver)"),
]


class Security:
    """The shipped router config (docker/zenoh/router.json5) with freshly issued credentials
    and a router process using it (as tests/processes/test_zenoh_acl.py sets it up)."""

    def __init__(self, d: Path):
        shutil.copy(ROOT / "docker" / "zenoh" / "router.json5", d / "router.json5")
        self.cred: dict[str, Path] = {}
        for user in ("operator", "observer", "vehicle"):
            self.cred[user] = d / f"{user}.cred"
            res = run_longline("zenoh-credentials", user, "--dictionary", str(d / "users.txt"),
                               "--out", str(self.cred[user]), env=ENV)
            assert res.returncode == 0, res.stderr
        self.endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
        self.router = start_router(d, self.endpoint, d / "router.json5", env=ENV)


class Watcher(TelemetryWatcher):
    """This test's own Zenoh subscriber (observer credentials): the telemetry as received."""

    def __init__(self, sec: Security, vehicle: str):
        import zenoh

        from longline.base.zenoh_config import zenoh_config

        self.session = zenoh.open(zenoh_config(sec.endpoint, None, sec.cred["observer"]))
        super().__init__(self.session, vehicle)

    def close(self) -> None:
        super().close()
        self.session.close()


def flight_mission(tmp: Path) -> Path:
    """paper-mass without its mass event (only the page's release changes the mass) and with a
    slower cruise (the flight outlasts the test's steps)."""
    d = yaml.safe_load((ROOT / "mission" / "examples" / "paper-mass.yaml").read_text())
    d.update(name="web-flight", events=[], betas={"beta2": 0.15})
    p = tmp / "web-flight.yaml"
    p.write_text(yaml.safe_dump(d))
    return p


class WebMonitor:
    """``python -m longline.tools.webmonitor`` (with the mission, for the planned route), or
    ``longline monitor --web`` (``cli``)."""

    def __init__(self, tmp: Path, name: str, endpoint: str, cred: Path, mission: Path, cli: bool = False):
        self.port = free_tcp_port()
        self.url = f"http://127.0.0.1:{self.port}/"
        self.log = tmp / f"webmonitor-{name}.log"
        self._fh = open(self.log, "w")
        zargs = ["--zenoh", endpoint, "--zenoh-credentials", str(cred), "--port", str(self.port)]
        argv = ([PY, "-P", "-m", "longline", "monitor", "--web", *zargs] if cli else
                [PY, "-P", "-m", "longline.tools.webmonitor", *zargs, "--mission", str(mission)])
        self.p = subprocess.Popen(argv, stdout=self._fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=ENV,
                                  cwd=ROOT)

    def text(self) -> str:
        return self.log.read_text(errors="replace")

    def stop(self) -> None:
        if self.p.poll() is None:
            self.p.terminate()
            try:
                self.p.wait(15)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(5)
        self._fh.close()


def browser():
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1400,1050"):
        opts.add_argument(a)
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)


def page_sample(d) -> dict:
    """What the page shows now: the shown sample's vehicle time, location, mass estimate."""
    return d.execute_script("""
        const g = (id) => document.getElementById(id);
        return {t_us: g('v-t').dataset.tUs, location: g('v-location').dataset.location,
                mass_est: g('v-mass-est').dataset.value, mass_true: g('v-mass-true').dataset.value,
                phase: g('v-phase').textContent, location_text: g('v-location').textContent,
                role: g('role').dataset.role, n: window.longline.samples.length,
                buttons: [...document.querySelectorAll('button.cmd')].map(b => [b.dataset.cmd, b.disabled]),
                reply: g('reply').textContent, reply_id: g('reply').dataset.id, reply_ok: g('reply').dataset.ok};""")


def thread_niceness(pid: int) -> list[int]:
    """The niceness of every thread of a process (field 19 of /proc/PID/task/TID/stat)."""
    out = []
    for st in Path(f"/proc/{pid}/task").glob("*/stat"):
        fields = st.read_text().rsplit(")", 1)[1].split()
        out.append(int(fields[16]))
    return out


def num(x) -> float | None:
    return None if x in (None, "") else float(x)


def test_web_monitor_in_chromium_operator_and_viewer(tmp_path):
    pytest.importorskip("aiohttp")
    from selenium.webdriver.common.by import By

    from companion.node.main import plant_config_for
    from mission.schema import load_mission

    sec = Security(tmp_path)
    vehicle = f"web-{uuid.uuid4().hex[:8]}"
    mission = flight_mission(tmp_path)
    cfg = tmp_path / "plant-config.json"
    cfg.write_text(json.dumps(plant_config_for(load_mission(mission))))
    udp = free_udp_port()
    plant = PlantProcess(tmp_path, "lockstep", ["--config", str(cfg)], port=udp)
    comp = Proc.longline("companion", ["companion", "--mavlink", f"udpout://127.0.0.1:{udp}", "--vehicle", vehicle,
                 "--zenoh", sec.endpoint, "--zenoh-credentials", str(sec.cred["vehicle"])], tmp_path / "companion.log", env=ENV)
    op_web = WebMonitor(tmp_path, "operator", sec.endpoint, sec.cred["operator"], mission)
    view_web = WebMonitor(tmp_path, "observer", sec.endpoint, sec.cred["observer"], mission, cli=True)
    drivers, watcher = [], None

    def diag() -> str:
        return (f"--- companion:\n{comp.text()[-2500:]}\n--- plant:\n{plant.log_text()[-1500:]}\n--- web (operator):\n"
                f"{op_web.text()[-1500:]}\n--- web (observer):\n{view_web.text()[-1500:]}\n--- router:\n{sec.router.text()[-800:]}")

    try:
        watcher = Watcher(sec, vehicle)
        wait_until(lambda: "zenoh node up" in comp.text() or comp.p.poll() is not None, 180, "the companion", diag)
        res = run_longline("mission", "upload", str(mission), "--vehicle", vehicle, "--zenoh", sec.endpoint,
                           "--zenoh-credentials", str(sec.cred["operator"]), "--timeout-s", "60", env=ENV)
        assert res.returncode == 0, (res.stdout, res.stderr, diag())
        wait_until(lambda: (s := watcher.last()) is not None and s.get("phase") == "idle", 180,
                   "the companion to connect to the plant", diag, period=0.2)
        wait_until(lambda: "serving http" in op_web.text() and "serving http" in view_web.text(), 60, "the web monitors", diag)
        # both monitors (module and CLI) run nicer than the companion, every thread of them
        # (zenoh's runtime threads included: Linux niceness is per thread, docs/webmonitor.md)
        base = os.getpriority(os.PRIO_PROCESS, comp.p.pid)
        for w in (op_web, view_web):
            nices = thread_niceness(w.p.pid)
            assert len(nices) > 2 and set(nices) == {base + NICE}, (nices, base)

        # ---- the operator's page: the vehicle, its role, the start button
        d = browser()
        drivers.append(d)
        d.get(op_web.url)
        wait_until(lambda: page_sample(d)["role"] == "operator", 60, "the operator's page to learn its role",
                   lambda: json.dumps(page_sample(d)) + diag(), period=0.2)
        ps = page_sample(d)
        assert d.find_element(By.ID, "vehicle").get_attribute("value") == vehicle, ps
        assert all(not disabled for _, disabled in ps["buttons"]), ps
        d.find_element(By.ID, "b-start").click()
        wait_until(lambda: page_sample(d)["reply_ok"] == "true", 30, "start accepted", lambda: json.dumps(page_sample(d)) + diag())
        assert "start: ok" in page_sample(d)["reply"]

        # ---- the load moves, and the page shows it
        wait_until(lambda: (s := watcher.last()) is not None and s.get("phase") == "flying"
                   and (s.get("load_x_m") or 0) > 0.5, 180, "the load to move forward", diag, period=0.2)
        wait_until(lambda: page_sample(d)["phase"] == "flying" and (num(page_sample(d)["location"]) or 0) >= 4, 60,
                   "the page to show the flight", lambda: json.dumps(page_sample(d)) + diag(), period=0.2)

        # ---- the page's numbers are the telemetry's (matched by t_us), and it keeps up with it
        def check_page_matches_telemetry() -> dict:
            target = watcher.last()["t_us"]
            wait_until(lambda: int(page_sample(d)["t_us"] or 0) >= target, 30, "the page to catch up with the telemetry",
                       lambda: json.dumps(page_sample(d)), period=0.05)
            p = page_sample(d)
            mine = {s["t_us"]: s for s in watcher.states}
            s = mine.get(int(p["t_us"]))
            assert s is not None, ("the page shows a sample this test did not receive", p)
            assert int(p["location"]) == s["location"], (p, s)
            assert float(p["mass_est"]) == pytest.approx(s["mass_est_kg"], rel=1e-12), (p, s)
            assert p["location_text"].split()[1] in ("R0V-RCF", "M0V-RCF", "R0V-MCF", "M0V-MCF", "L-R0F", "L-HLZ",
                                                     "FA-HLZ", "TU", "LT", "M0V-R0F", "SL", "QL", "OFF", "LO"), p
            return p

        for _ in range(3):
            check_page_matches_telemetry()
            time.sleep(0.3)
        # the estimate settles on the true mass before the release
        wait_until(lambda: abs((watcher.last().get("mass_est_kg") or 0) - 0.085) < 0.004 and watcher.last()["location"] == 5,
                   240, "the mass estimate to settle in the cruise", diag, period=0.2)
        before = check_page_matches_telemetry()

        # ---- release-load 0.02 kg from the page: the mass estimate falls
        amount = d.find_element(By.ID, "amount")
        amount.clear()
        amount.send_keys("0.02")
        d.find_element(By.ID, "b-release").click()
        wait_until(lambda: "release-load: ok" in page_sample(d)["reply"], 30, "release accepted",
                   lambda: json.dumps(page_sample(d)) + diag())
        wait_until(lambda: (num(page_sample(d)["mass_est"]) or 1) < 0.075, 120, "the page's mass estimate to fall",
                   lambda: json.dumps(page_sample(d)) + diag(), period=0.2)
        after = check_page_matches_telemetry()
        assert float(after["mass_true"]) == pytest.approx(0.065) and float(before["mass_true"]) == pytest.approx(0.085)
        wait_until(lambda: abs(num(page_sample(d)["mass_est"]) - 0.065) < 0.004, 120, "the estimate to settle on 0.065 kg",
                   lambda: json.dumps(page_sample(d)), period=0.2)

        # ---- the browser reconnects (reload): the flight is there again, with its history
        d.refresh()
        wait_until(lambda: page_sample(d)["role"] == "operator" and page_sample(d)["n"] > 100, 60,
                   "the reloaded page", lambda: json.dumps(page_sample(d)), period=0.2)
        check_page_matches_telemetry()
        time.sleep(1.0)  # a second of drawing for the screenshot
        SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
        d.save_screenshot(str(SCREENSHOT))
        assert SCREENSHOT.stat().st_size > 10_000

        # ---- the viewer's page: same flight, buttons disabled, a forged command refused
        dv = browser()
        drivers.append(dv)
        dv.get(view_web.url)
        wait_until(lambda: page_sample(dv)["role"] == "viewer" and page_sample(dv)["n"] > 10, 60,
                   "the viewer's page", lambda: json.dumps(page_sample(dv)) + diag(), period=0.2)
        pv = page_sample(dv)
        assert pv["phase"] == "flying" and all(disabled for _, disabled in pv["buttons"]), pv
        dv.save_screenshot(str(tmp_path / "viewer.png"))
        dv.execute_script("window.longline.ws.send(JSON.stringify({type: 'cmd', id: 999, vehicle: arguments[0], cmd: 'land'}))",
                          vehicle)
        wait_until(lambda: page_sample(dv)["reply_id"] == "999", 30, "the reply to the forged command",
                   lambda: json.dumps(page_sample(dv)))
        pv = page_sample(dv)
        assert pv["reply_ok"] == "false" and "access control" in pv["reply"], pv
        time.sleep(1.0)
        assert watcher.last()["phase"] == "flying", "the forged land changed nothing"
        assert not any("land command" in t for t in watcher.texts()), watcher.texts()

        # ---- the operator lands from the page
        d.find_element(By.ID, "b-land").click()
        wait_until(lambda: watcher.last()["phase"] == "landing", 60, "the landing", diag, period=0.2)
        assert sum("land command" in t for t in watcher.texts()) == 1, watcher.texts()
        print(f"\nweb monitor: operator page samples {page_sample(d)['n']}, test received {len(watcher.states)}; "
              f"screenshot {SCREENSHOT} ({SCREENSHOT.stat().st_size} bytes)")
    finally:
        for drv in drivers:
            drv.quit()
        if watcher is not None:
            watcher.close()
        op_web.stop()
        view_web.stop()
        comp.stop(30)
        plant.stop()
        sec.router.stop()
