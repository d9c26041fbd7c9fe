"""``longline companion`` and ``longline fly``: the processes around ``companion.flight``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

from companion.flight import Companion, RequestError, mission_for_mavlink
from companion.mavlink_link import MavlinkLink
from mission.schema import Mission


def run_companion(mavlink_url: str, vehicle: str, profile: str, mission: Mission | None, autostart: bool,
                  out_dir: Path | None, exit_when_done: bool, zenoh_args: dict[str, Any] | None,
                  rate_hz: float | None = None, load_source: str = "odometry",
                  load_rate_hz: float | None = None, load_key: str | None = None) -> dict | None:
    warm_up()
    link = MavlinkLink(mavlink_url, load_source=load_source)
    bus = None
    if zenoh_args is not None:
        from companion.bus import ZenohBus

        bus = ZenohBus(vehicle, **zenoh_args)
    comp = Companion(link, vehicle, profile, rate_hz=rate_hz, out_dir=out_dir, bus=bus,
                     exit_when_done=exit_when_done, load_rate_hz=load_rate_hz, load_key=load_key)
    if bus is not None:
        bus.attach(comp)
    try:
        if mission is not None:
            mission_for_mavlink(mission)
            comp.requests.put(_req("mission", mission))
        comp.autostart = autostart
        return comp.run()
    finally:
        link.close()
        if bus is not None:
            bus.close()


def warm_up() -> None:
    """Load (or compile) the control law before connecting, so that the first control step does
    not stall the loop for seconds (which would look like a lost link)."""
    from longline.sim import build
    from mission.examples import EXAMPLES
    from mission.schema import load_mission

    from companion.controller import Measurement, companion_init, companion_step

    su = build(load_mission(EXAMPLES / "paper-velocity.yaml"))
    s = su.s0
    meas = Measurement(s.p_l, s.v_l, s.q, s.w_c, s.quat)
    companion_step(companion_init(meas, 0.0, su.cc), meas, 0.004, su.cc)


def _req(kind: str, payload: Any):
    from companion.flight import Request

    return Request(kind, payload)


def plant_config_for(m: Mission) -> dict:
    """The plant's config for a mission flown by ``longline fly`` (its truth sections)."""
    return {"vehicle": m.vehicle.model_dump(), "autopilot": m.autopilot.model_dump(),
            "physics_rate_hz": m.sim.physics_rate_hz,
            "lockstep_period_ms": int(round(1000.0 / m.companion.rate_hz))}


def fly(mission_path: Path, m: Mission, out: Path, realtime: bool, port: int, vehicle: str) -> dict | None:
    """Plant and companion as separate processes on loopback; returns the companion's summary.

    The children run with ``python -P`` so that a ``mission/`` folder in the working directory
    (e.g. a copy of the examples) cannot shadow the installed ``mission`` package."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "plant-config.json").write_text(json.dumps(plant_config_for(m), indent=2) + "\n")
    env = dict(os.environ, MAVLINK20="1")
    clock = "realtime" if realtime else "lockstep"
    plant = subprocess.Popen([sys.executable, "-P", "-m", "longline", "plant", "--mavlink", f"udpin://127.0.0.1:{port}",
                              "--clock", clock, "--config", str(out / "plant-config.json"),
                              "--tlog", str(out / "plant.tlog"), "--stats", str(out / "plant-stats.json")],
                             env=env, stdout=open(out / "plant.log", "w"), stderr=subprocess.STDOUT)
    try:
        comp = subprocess.run([sys.executable, "-P", "-m", "longline", "companion", "--mavlink",
                               f"udpout://127.0.0.1:{port}", "--vehicle", vehicle, "--autopilot", "longline",
                               "--mission", str(mission_path), "--start", "--exit-when-done", "--out", str(out)],
                              env=env)
        if comp.returncode not in (0, 1):
            raise RuntimeError(f"companion exited with {comp.returncode}")
    finally:
        plant.terminate()
        try:
            plant.wait(10)
        except subprocess.TimeoutExpired:
            plant.kill()
    p = out / "summary.json"
    return json.loads(p.read_text()) if p.exists() else None


__all__ = ["run_companion", "fly", "RequestError"]
