"""Benchmark: the load's swing in cruise, the companion vs ArduPilot's own GUIDED position mode.

    python -m longline.tools.ardupilot_bench --out DIR [--speedup 4] [--skip-companion]

Two flights on arducopter SITL with its slung payload (0.5 kg on 2 m), the same route as
``mission/examples/ardupilot-slung-payload.yaml`` (10 m north at 1 m/s, load at the mission's
cruise height):

1. **ArduPilot alone** (the anchor: its autopilot does not know about the load): GUIDED (4),
   take-off to the quad height the companion's cruise implies, wait until the payload hangs
   still, then a SET_POSITION_TARGET_LOCAL_NED stream (position + velocity at 50 Hz) along the
   automaton's own along-track profile (accelerate at β10, cruise at β2, stop), then LAND.
2. **The companion**: ``longline companion --autopilot ardupilot ... --out DIR/companion``.

Swing: the cable angle from the vertical from the payload's GLOBAL_POSITION_INT and the quad's
LOCAL_POSITION_NED of the same stamp (``companion.node.ardupilot_link.swing_stats``) over the
constant-speed stretch; written to ``DIR/bench.json`` and printed side by side. Not a test:
numbers, no assertions.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from companion.node import ardupilot_link as al
from companion.node.mavlink_link import M, MavlinkLink
from longline.base import frames
from longline.tools.ardupilot_sitl import ArduCopterSitl
from mission.schema import load_mission

MISSION = Path(__file__).resolve().parents[2] / "mission" / "examples" / "ardupilot-slung-payload.yaml"


def _profile(t: float, d: float, v_c: float, a_acc: float, a_dec: float) -> tuple[float, float, str]:
    """Along-track (s, ds, stage) at time t: accelerate, cruise, decelerate to stop at d."""
    t1 = v_c / a_acc
    s1 = 0.5 * a_acc * t1 * t1
    s_dec = v_c * v_c / (2 * a_dec)
    t2 = t1 + max(0.0, d - s1 - s_dec) / v_c
    t3 = t2 + v_c / a_dec
    if t < t1:
        return 0.5 * a_acc * t * t, a_acc * t, "accel"
    if t < t2:
        return s1 + v_c * (t - t1), v_c, "cruise"
    if t < t3:
        tau = t - t2
        return s1 + v_c * (t2 - t1) + v_c * tau - 0.5 * a_dec * tau * tau, v_c - a_dec * tau, "decel"
    return d, 0.0, "stop"


def fly_guided(out: Path, speedup: float) -> dict:
    m = load_mission(MISSION)
    b = m.betas
    l_m = m.companion.model.cable_length_m
    h_load = b.liftoff_height_m + b.climb_rate_m_s ** 2 / (2 * b.vertical_decel_m_s2)
    h_quad = h_load + l_m
    sitl = ArduCopterSitl(out / "ap", speedup=speedup).start()
    res: dict = {"quad_height_m": h_quad, "load_height_m": h_load}
    try:
        link = MavlinkLink("tcp:127.0.0.1:5760", load_source="payload", source_system=255)
        link.heartbeat()
        al.request_streams(link, 50.0)
        for name in al.READ_PARAMS:
            link.request_param(name)
        rd = al.Readiness()
        last_hb = 0.0

        def pump(dt: float = 0.02) -> None:
            nonlocal last_hb
            link.poll(dt)
            if time.monotonic() - last_hb > 1.0:
                link.heartbeat()
                last_hb = time.monotonic()

        end = time.monotonic() + 120
        while rd.missing(link) and time.monotonic() < end:
            pump()
        if rd.missing(link):
            raise RuntimeError("arducopter never became ready: " + "; ".join(rd.missing(link)))
        view = link.view
        for cmd, args in ((M.MAV_CMD_DO_SET_MODE, (1, 4)), (M.MAV_CMD_COMPONENT_ARM_DISARM, (1,))):
            pc = link.command(cmd, *args)
            t_end = time.monotonic() + 10
            while pc.result is None and time.monotonic() < t_end:
                pump()
        link.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, h_quad)
        res["armed_at_vehicle_s"] = view.pos_t_us / 1e6
        # wait for the take-off and a still payload
        t_cmd = view.pos_t_us
        while view.pos_t_us - t_cmd < 25e6:
            pump()
        p0 = view.p_q
        start_us = view.pos_t_us
        loads: list = []  # (t_us, p_l, stage) of each payload report
        quads: list = []  # (t_us, p_q) of each quad report
        last_load = last_pos = -1
        while True:
            pump(0.01)
            t = (view.pos_t_us - start_us) / 1e6
            s, ds, stage = _profile(t, m.distance_m, b.cruise_speed_m_s, b.forward_accel_m_s2, b.forward_decel_m_s2)
            p_ned = frames.ned_from_world((p0[0] + s, p0[1], p0[2]))
            v_ned = (ds, 0.0, 0.0)
            link.conn.mav.set_position_target_local_ned_send(
                int(view.pos_t_us / 1000) % 2**32, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111000000,
                p_ned[0], p_ned[1], p_ned[2], v_ned[0], v_ned[1], v_ned[2], 0, 0, 0, 0, 0)
            if view.load_t_us != last_load and view.p_l is not None:
                last_load = view.load_t_us
                loads.append((view.load_t_us, view.p_l, stage))
            if view.pos_t_us != last_pos and view.p_q is not None:
                last_pos = view.pos_t_us
                quads.append((view.pos_t_us, view.p_q))
            if stage == "stop" and t > 0:
                break
        t_stop = view.pos_t_us
        while view.pos_t_us - t_stop < 5e6:
            pump()
        link.command(M.MAV_CMD_DO_SET_MODE, 1, 9)
        t_end = time.monotonic() + 60
        while view.armed and time.monotonic() < t_end:
            pump()
        samples = []
        for t_l, p_l, stage in loads:  # the quad at each cruise report's stamp, interpolated
            if stage != "cruise":
                continue
            for (ta, pa), (tb, pb) in zip(quads, quads[1:]):
                if ta <= t_l <= tb and tb > ta:
                    w = (t_l - ta) / (tb - ta)
                    p_q = tuple(a + w * (b_ - a) for a, b_ in zip(pa, pb))
                    a_deg, c_deg = al.cable_angles_deg(p_l, p_q, (1.0, 0.0, 0.0))
                    samples.append((t_l / 1e6, a_deg, c_deg))
                    break
        res["swing_cruise"] = al.swing_stats(samples)
        res["cruise_samples"] = len(samples)
        res["end_quad_world_m"] = view.p_q
        res["disarmed"] = not view.armed
        link.close()
    finally:
        sitl.stop()
    return res


def fly_companion(out: Path, speedup: float) -> dict:
    sitl = ArduCopterSitl(out / "ap-companion", speedup=speedup).start()
    try:
        cmd = [sys.executable, "-P", "-m", "longline", "companion", "--autopilot", "ardupilot", "--mavlink",
               "tcp:127.0.0.1:5760", "--load-source", "payload", "--mission", str(MISSION), "--start",
               "--exit-when-done", "--out", str(out / "companion"), "--no-zenoh"]
        with open(out / "companion.log", "w") as f:
            subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, timeout=600, check=False, env=dict(os.environ, MAVLINK20="1"))
    finally:
        sitl.stop()
    p = out / "companion" / "summary.json"
    s = json.loads(p.read_text()) if p.exists() else {}
    return {"status": s.get("status"), "swing_cruise": s.get("ardupilot", {}).get("swing_cruise")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--speedup", type=float, default=4.0)
    ap.add_argument("--skip-companion", action="store_true")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    res = {"speedup": a.speedup, "guided": fly_guided(a.out, a.speedup)}
    if not a.skip_companion:
        res["companion"] = fly_companion(a.out, a.speedup)
    (a.out / "bench.json").write_text(json.dumps(res, indent=1, default=str))
    print(f"{'':28s}{'along amp [deg]':>16s}{'cross amp [deg]':>16s}{'max angle [deg]':>16s}")
    for k in ("guided", "companion"):
        sw = (res.get(k) or {}).get("swing_cruise")
        if sw:
            print(f"{k:28s}{sw['along_amplitude_deg']:16.2f}{sw['cross_amplitude_deg']:16.2f}{sw['max_angle_deg']:16.2f}")
        elif k in res:
            print(f"{k:28s}  (no cruise samples)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


