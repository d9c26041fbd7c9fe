"""A mission flown in process through the fault model of ``longline.tools.faultproxy`` (analysis tool).

The same plant, autopilot loop and compiled companion law as ``longline sim``, but every state
report (the companion's measurement, one per control period) and every setpoint goes through a
:class:`longline.tools.faultproxy.FaultModel` in vehicle time: lost, delayed, duplicated, reordered.
The companion steps on the newest report delivered in each physics step (as the MAVLink
companion does: it drains its socket and answers the freshest state) with the dt between the
stamps of the reports it used; the plant applies each setpoint when it is delivered and holds
it until the next. Nothing depends on the machine's load, so the delay a law tolerates can be
measured exactly (docs/faults.md); the real processes through ``longline proxy`` are the test.

    python -m longline.sim.faultsim MISSION --loss 0.1 --latency-ms 20 --jitter-ms 10 [--seed 1]

Pure Python around the compiled steps: about real time.
"""

from __future__ import annotations

import argparse
import heapq
import json
import math
import sys
from pathlib import Path
from typing import Any

from longline.sim.faultmodel import FaultModel, FaultSpecError, ProxySpec, load_proxy_spec


def fly(mission_path: Path, spec: ProxySpec, max_time_s: float | None = None, events: bool = True) -> dict[str, Any]:
    """Fly ``mission_path`` through ``spec``; the outcome and its figures (``events=False``: without
    the mission's mass events)."""
    from companion.controller import companion_init, companion_step
    from companion.safety import is_within_envelope
    from longline.sim import kernel as K
    from longline.base import vec as v
    from longline.base.filters import deriv3_init
    from longline.sim.run import build
    from mission.schema import load_mission
    from sitl_plant.dynamics import rk4_step
    from sitl_plant.offboard import offboard_tick
    from sitl_plant.payload import apply_mass_change

    m = load_mission(mission_path)
    su = build(m)
    if su.real is not None:
        raise ValueError("faultsim flies the paper plant only (plant.model: paper)")
    down = FaultModel(spec.downlink, spec.seed, "downlink")
    up = FaultModel(spec.uplink, spec.seed, "uplink")
    s, m_l, pc, ac, cc, dt, ratio = su.s0, su.m_l0, su.pc, su.ac, su.cc, su.dt_s, su.ratio
    dt_c = dt * ratio
    reports: list = []  # (deliver_s, seq, k of the state, measurement)
    setpoints: list = []  # (deliver_s, seq, setpoint)
    cst = companion_init(K.measure(s, pc), su.m_hat0, cc)
    cst, sp, dg = companion_step(cst, K.measure(s, pc), dt_c, cc)
    applied = sp
    rate_ff = deriv3_init(sp.w_qd)
    k_ctrl, seq, n_ctrl, in8 = 0, 0, 0, 0
    max_err = max_psi = 0.0
    fired = [not events] * len(m.events)
    hold_steps = int(round(m.sim.hold_after_touchdown_s / dt))
    n_max = int((max_time_s or m.sim.max_duration_s) / dt)
    status, t = "timeout", 0.0
    for k in range(n_max):
        t = k * dt
        if k > 0 and k % ratio == 0:
            for at in down.decide(t).deliver_at_s:
                seq += 1
                heapq.heappush(reports, (at, seq, k, K.measure(s, pc)))
        due = []
        while reports and reports[0][0] <= t + 1e-12:
            due.append(heapq.heappop(reports))
        newest = max(due, key=lambda x: x[2]) if due else None
        if newest is not None and newest[2] > k_ctrl:
            _, _, k_m, meas = newest
            cst, sp, dg = companion_step(cst, meas, (k_m - k_ctrl) * dt if k_ctrl else dt_c, cc)
            k_ctrl = k_m
            n_ctrl += 1
            for at in up.decide(t).deliver_at_s:
                seq += 1
                heapq.heappush(setpoints, (at, seq, sp))
            dq = v.sub(meas.q, dg.q_d)
            max_psi = max(max_psi, 0.5 * v.dot(dq, dq))
            max_err = max(max_err, v.norm(v.sub(meas.p_l, dg.ref.p)))
            if dg.ref.loc == 8:
                in8 += ratio
        while setpoints and setpoints[0][0] <= t + 1e-12:
            applied = heapq.heappop(setpoints)[2]
        along = v.dot(v.sub(s.p_l, cc.traj.start), cc.traj.t)
        for i, ev in enumerate(m.events):
            x = t if ev.at_time_s is not None else along
            if not fired[i] and x >= (ev.at_time_s if ev.at_time_s is not None else ev.at_load_along_m):
                fired[i] = True
                m_l = apply_mass_change(m_l, ev.mass_change_kg)
        rate_ff, att, f = offboard_tick(rate_ff, v.quat_to_mat(s.quat), s.w_q, v.quat_to_mat(applied.quat_d),
                                        applied.w_qd, applied.thrust_n, dt, ac)
        s = rk4_step(s, f, att.tau, m_l, dt, pc)
        if not is_within_envelope(max_psi, max_err, m.sim.stable_max_load_err_m) or not math.isfinite(s.p_l[2]):
            status = "diverged"
            break
        if m.phases == "full" and in8 > hold_steps:
            status = "completed"
            break
        if m.phases == "transit" and along >= m.betas.transit_end_m:
            status = "completed"
            break
    landing = (math.hypot(s.p_l[0] - m.landing.x_m, s.p_l[1] - m.landing.y_m)
               if status == "completed" and m.phases == "full" else None)
    return {"mission": m.name, "events": events, "status": status, "sim_time_s": round(t, 3), "control_steps": n_ctrl,
            "control_periods": int(t / dt_c), "max_load_pos_err_m": round(max_err, 4), "max_psi_q": round(max_psi, 4),
            "landing_error_m": landing, "spec": spec.model_dump()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m longline.sim.faultsim", description=__doc__.split("\n\n")[0])
    ap.add_argument("mission", type=Path, help="mission file (paper plant)")
    ap.add_argument("--config", type=Path, help="YAML/JSON of longline.tools.faultproxy.ProxySpec")
    ap.add_argument("--seed", type=int)
    for name, key in (("loss", "loss_probability"), ("duplicate", "duplicate_probability"),
                      ("reorder", "reorder_probability"), ("reorder-window-ms", "reorder_window_ms"),
                      ("latency-ms", "latency_ms"), ("jitter-ms", "jitter_ms")):
        ap.add_argument(f"--{name}", type=float, dest=key, help=f"{key}, both directions")
    ap.add_argument("--no-fifo", dest="fifo", action="store_const", const=False, help="independent delays")
    ap.add_argument("--no-events", action="store_true", help="fly without the mission's mass events")
    a = ap.parse_args(argv)
    try:
        spec = load_proxy_spec(a.config, a.seed, **{k: getattr(a, k) for k in (
            "loss_probability", "duplicate_probability", "reorder_probability", "reorder_window_ms",
            "latency_ms", "jitter_ms", "fifo")})
        res = fly(a.mission, spec, events=not a.no_events)
    except (FaultSpecError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(res))
    return 0 if res["status"] == "completed" else 1


if __name__ == "__main__":
    sys.exit(main())
