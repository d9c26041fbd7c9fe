"""``longline monitor``: the dashboard in an 80x24 terminal during a real flight, and the exit
code when no companion answers (issue 16, item 6).

The stack is real: the plant and the companion as processes (lockstep, loopback UDP), the
mission uploaded and started by ``longline`` client processes over Zenoh (peer mode). The
dashboard (``longline.tools.dashboard``) is fed by ``longline.tools.ops.monitor`` (a real Zenoh
session in this process) and rendered to an 80x24 rich console at every sample; a
``longline monitor`` process runs beside it (80 columns, as a terminal of that size) and must
end 0 with the dashboard as its last frame.
"""

from __future__ import annotations

import io
import re
import subprocess
import threading
import time
from pathlib import Path

import pytest
from rich.console import Console

from longline.tools.dashboard import Dashboard
from longline.tools.harness import ENV, Proc, detail, run_longline, vehicle_name, wait_until

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "mission" / "examples"

pytestmark = pytest.mark.slow  # flies processes


def render(dash: Dashboard, now: float) -> str:
    c = Console(width=80, height=24, record=True, file=io.StringIO(), force_terminal=True, color_system="truecolor")
    c.print(dash.render(now))
    return c.export_text()


def check_frame(text: str, vehicle: str) -> list[str]:
    lines = text.rstrip("\n").split("\n")
    assert len(lines) <= 24, f"{len(lines)} lines:\n{text}"
    assert all(len(ln) <= 80 for ln in lines), "\n".join(ln for ln in lines if len(ln) > 80)
    assert lines[0].startswith("╭─ longline monitor · ") and vehicle[:40] in lines[0], lines[0]
    assert lines[-1].startswith("╰") and lines[-1].endswith("╯"), lines[-1]
    assert "None" not in text and "nan" not in text, text
    return lines


def test_dashboard_fits_80x24_through_a_flight(rig):
    mission = EXAMPLES / "paper-velocity.yaml"  # lift-off, transit with a drop at x = 5 m, landing
    rig.start_plant(mission)
    rig.start_companion()
    from longline.tools.ops import monitor

    dash = Dashboard(rig.vehicle)
    frames: list[tuple[str, str]] = []  # (phase, text)
    lock = threading.Lock()
    done = threading.Event()
    finished = threading.Event()

    def on_state(d: dict) -> None:
        with lock:
            dash.on_state(d, time.monotonic())
            frames.append((str(d.get("phase")), render(dash, time.monotonic())))

    def on_event(d: dict) -> None:
        with lock:
            dash.on_event(d, time.monotonic())
        if "flight finished" in str(d.get("text")):
            finished.set()

    result: dict = {}

    def watch() -> None:
        try:
            result["n"] = monitor(rig.vehicle, on_state, on_event, duration_s=None, stop=done.is_set, wait_s=900.0)
        except Exception as e:  # noqa: BLE001 - reported below
            result["error"] = e

    th = threading.Thread(target=watch, daemon=True)
    th.start()
    env = dict(ENV, COLUMNS="80", LINES="24")  # the size of the terminal it draws for
    cli = Proc.longline("monitor-cli", ["monitor", "--vehicle", rig.vehicle, "--timeout-s", "900",
                                        "--duration-s", "1800"], rig.tmp / "monitor-cli.log", env=env)
    rig.procs.append(cli)
    try:
        def call(*args: str) -> subprocess.CompletedProcess | None:
            try:
                return run_longline(*args, "--vehicle", rig.vehicle, "--timeout-s", "60", timeout=600)
            except subprocess.TimeoutExpired:  # a machine under heavy load: ask again
                return None

        def idle() -> bool:  # the companion has its autopilot (a start before that is refused)
            r = call("cmd", "status")
            return r is not None and r.returncode == 0 and "phase=idle" in r.stdout

        wait_until(idle, 900, "the companion to connect to the plant", rig.diag, period=1.0)
        for args in (("mission", "upload", str(mission)), ("cmd", "start")):
            r = call(*args)
            assert r is not None and r.returncode == 0, (args, r and detail(r), rig.diag())
        wait_until(finished.is_set, 900, "the flight to finish", rig.diag, period=0.2)
        time.sleep(0.5)
    finally:
        done.set()
        th.join(20)
    assert "error" not in result, result.get("error")
    cli.signal(2)  # SIGINT: the dashboard's last frame stays on the screen
    rc = cli.wait(30)
    log = cli.text()
    assert rc == 0, log[-3000:]

    with lock:
        texts = list(frames)
    phases = {p for p, _ in texts}
    assert {"flying", "landing"} <= phases, phases
    for _, t in texts:
        check_frame(t, rig.vehicle)
    fly = [t for p, t in texts if p == "flying"]
    land = [t for p, t in texts if p == "landing"]
    late = fly[-1]
    print("\n--- a frame while flying (80x24):\n" + late + "\n--- a frame while landing:\n" + land[-1])
    modes = {m for _, t in texts for m in re.findall(r"mode (\S+)", t)}
    assert "OFFBOARD" in modes and not any(m.isdigit() or m.startswith("0x") for m in modes), modes
    assert "mode OFFBOARD" in late, late
    assert "M0V-MCF" in " ".join(fly), "transit location by name"
    assert "est 0.0" in late and "true 0.0650" in late, "mass estimate vs true (after the drop)"
    assert "tension 0." in late and "angle " in late and "deg" in late, late
    assert "load 0." in late, "load error"
    assert "rx " in late and "lost " in late and "age " in late, "link health"
    assert any("release" in t for t in fly), "the events shown include the drop"
    # landing: positions held, marked stale, never None
    assert any("stale" in t for t in land), land[-1]
    assert re.search(r"│ load\s+x\s+-?\d+\.\d+\s+y\s+-?\d+\.\d+\s+z\s+-?\d+\.\d+ m", land[-1]), land[-1]
    assert "Ctrl-C to stop" in log and "longline monitor · " in log, log[-3000:]
    last = log[log.rindex("╭─ longline monitor"):]
    check_frame(last[:last.index("╯") + 1], rig.vehicle)


def test_monitor_for_nobody_exits_3_with_a_message():
    r = run_longline("monitor", "--vehicle", vehicle_name("nobody"), "--timeout-s", "2", timeout=120,
                     env=dict(ENV, COLUMNS="80"))
    assert r.returncode == 3, detail(r)
    assert "no companion for vehicle" in r.stderr and "answered within 2 s" in r.stderr, detail(r)
    assert "╭─ longline monitor" not in r.stdout, "no empty dashboard left behind"

