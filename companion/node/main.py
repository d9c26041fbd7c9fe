"""``longline companion`` and ``longline fly``: the processes around ``companion.node.flight``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

from companion.node.flight import Companion, RequestError, mission_for_mavlink
from companion.node.mavlink_link import MavlinkLink
from mission.schema import Mission


def run_companion(mavlink_url: str, vehicle: str, profile: str, mission: Mission | None, autostart: bool,
                  out_dir: Path | None, exit_when_done: bool, zenoh_args: dict[str, Any] | None,
                  rate_hz: float | None = None, load_source: str = "odometry",
                  load_rate_hz: float | None = None, load_key: str | None = None,
                  signing_key: bytes | None = None, set_params: bool = False,
                  rt_priority: int = 0, cable_estimator: str = "bridge", spin_us: int = 0) -> dict | None:
    """``set_params``: the companion may set the ArduPilot parameters it needs (GUID_OPTIONS bit
    3); also ``LONGLINE_SET_PARAMS=1``. An ArduPilot refusal (GUID_OPTIONS, no payload) raises
    ``RequestError`` once the process has ended (exit 2 from the CLI). ``rt_priority`` (1-99):
    the control loop (this, the main thread) under ``SCHED_FIFO``; refused, the flight goes on
    at normal priority with a warning, and summary.json's ``loop_priority`` says which it ran
    at (``longline.base.priority``, docs/performance.md "Session 6"). ``cable_estimator``:
    between low-rate load reports, ``bridge`` (eq 12 forward) or ``ekf`` (docs/estimator.md).
    ``spin_us``: in flight, poll the link this long for the next report before sleeping
    (lockstep; ``longline.base.spin``, docs/performance.md "Spinning")."""
    from longline.base.priority import freeze_heap, realtime_this_thread, this_thread_policy

    warm_up(mission, ekf=cable_estimator == "ekf")
    freeze_heap()  # what the imports and the warm-up made, out of every later collection
    # ArduPilot's GCS failsafe counts heartbeats of MAV_GCS_SYSID (255) only (docs/ardupilot.md)
    link = MavlinkLink(mavlink_url, load_source=load_source, signing_key=signing_key,
                       source_system=255 if profile == "ardupilot" else 1)
    bus = None
    if zenoh_args is not None:
        from companion.node.bus import ZenohBus

        bus = ZenohBus(vehicle, **zenoh_args)
    comp = Companion(link, vehicle, profile, rate_hz=rate_hz, out_dir=out_dir, bus=bus,
                     exit_when_done=exit_when_done, load_rate_hz=load_rate_hz, load_key=load_key,
                     set_params=set_params, cable_estimator=cable_estimator, spin_s=spin_us / 1e6)
    if out_dir is not None:  # docs/companion.md "Flight folders"
        where = (f"the flight is written to {out_dir}" if exit_when_done else
                 f"each flight is written to a folder under {out_dir} (index {out_dir / 'flights.csv'})")
        print(f"[companion] {where}", flush=True)
    if bus is not None:
        bus.attach(comp)
    try:
        if mission is not None:
            mission_for_mavlink(mission)
            comp.requests.put(_req("mission", mission))
        comp.autostart = autostart
        why = realtime_this_thread(rt_priority)  # after the threads above: they stay SCHED_OTHER
        comp.loop_priority = this_thread_policy()
        if why is not None:
            comp.event("warning", f"--rt-priority {rt_priority}: {why}; the control loop runs at normal priority")
        result = comp.run()
        if comp.ap is not None and comp.ap.refused is not None and comp.status == "refused":
            raise RequestError(comp.ap.refused)
        return result
    finally:
        link.close()
        if link.verifier is not None:
            print(f"[companion] signing counters: {link.verifier.counters.as_dict()}", file=sys.stderr, flush=True)
        if bus is not None:
            bus.close()


def warm_up(mission: Mission | None = None, ekf: bool = False) -> None:
    """Load (or compile) the control law before connecting, so that the first control step does
    not stall the loop for seconds (which would look like a lost link). The law runs on the
    measurement of the vehicle at rest on an example mission's start (``mission.compile``): no
    plant, no simulator. With ``mission`` its own configuration is compiled too (the robust
    controller and the ground locations are other compiled paths: on ArduPilot a first-use
    compile stalled the first flying step for 2 s and the vehicle crashed). ``ekf``: the cable
    estimator's predict, update and output too (``--cable-estimator ekf``)."""
    import math

    from longline.base.cable import cable_propagate_to
    from companion.controller import companion_init, companion_step
    from companion.node.measure import PROPAGATE_STEP_US, cable_measurement
    from companion.node.record import companion_row
    from longline.base import vec as v
    from mission.compile import companion_const, start_measurement
    from mission.examples import EXAMPLES
    from mission.schema import load_mission

    m = load_mission(EXAMPLES / "paper-velocity.yaml")
    cc = companion_const(m)
    meas = start_measurement(m, cc)
    _, sp, dg = companion_step(companion_init(meas, 0.0, cc), meas, 0.004, cc)
    # the compiled helpers the flight's first measurement and log row call: compiling one on first
    # use (mat_frob2 ~0.7 s) stalled the setpoint stream right after take-off (docs/faults.md)
    companion_row(0.0, meas, sp, dg, meas.p_q, meas.v_q, meas.w_c, math.nan, math.nan)
    cable_measurement(meas.p_l, meas.v_l, meas.p_q, meas.v_q, meas.quat)
    # the estimate between low-rate load reports (companion.node.measure): eq (12) forward 2 ms
    b3 = v.mat_col(v.quat_to_mat(meas.quat), 2)
    q, w, _ = cable_propagate_to(meas.q, meas.w_c, 0, 2000, b3, sp.thrust_n, cc.load.m_q, cc.load.l,
                                 PROPAGATE_STEP_US)
    v.axpy(-cc.load.l, v.cross(w, q), meas.p_q)
    if ekf:
        from companion import cable_estimator as ce
        from companion.node.measure import EKF_PARAMS
        from companion.estimator_params import est_const

        c = est_const(EKF_PARAMS, cc.load.l, cc.load.m_q, cc.load.g, 250.0)
        inp = ce.QuadInput(meas.p_q, meas.v_q, meas.quat, sp.thrust_n, (0.0, 0.0, 0.0), 0.1)
        st = ce.est_predict(ce.est_init(c, 0.0, inp, meas.q, meas.w_c), 0.004, inp, c)
        st = ce.est_update_load_fix(st, 0.002, ce.LoadFix(meas.p_l, meas.v_l, True), c)
        ce.est_output(st, 0.004, c)
    # the flight's own call of the law (companion.node.law_box): its boxes' compiled code, loaded
    # here, not on the first flying step
    from companion.node.law_box import LawBox

    LawBox(meas, 0.0, cc).step(meas, 0.004)
    if mission is not None:
        cc = companion_const(mission)
        meas = start_measurement(mission, cc)._replace(tension_n=1.0)
        st = companion_init(meas, 0.0, cc)
        for _ in range(2):
            st, sp, dg = companion_step(st, meas, 0.02, cc)
        LawBox(meas, 0.0, cc).step(meas, 0.02)
        companion_row(0.0, meas, sp, dg, meas.p_q, meas.v_q, meas.w_c, math.nan, math.nan)
        from companion.node import ardupilot_link

        ardupilot_link.warm_up()


def _req(kind: str, payload: Any):
    from companion.node.flight import Request

    return Request(kind, payload)


def plant_config_for(m: Mission) -> dict:
    """The plant's config for a mission flown by ``longline fly`` (its truth sections)."""
    return {"vehicle": m.vehicle.model_dump(), "autopilot": m.autopilot.model_dump(),
            "realism": m.plant.model_dump(), "physics_rate_hz": m.sim.physics_rate_hz,
            "lockstep_period_ms": int(round(1000.0 / m.companion.rate_hz))}


def fly(mission_path: Path, m: Mission, out: Path, realtime: bool, port: int, vehicle: str,
        signing_key_file: Path | None = None, rt_priority: int = 0, spin_us: int = 0) -> dict | None:
    """Plant and companion as separate processes on loopback; returns the companion's summary.

    The children run with ``python -P`` so that a ``mission/`` folder in the working directory
    (e.g. a copy of the examples) cannot shadow the installed ``mission`` package. A signing
    key reaches them through the environment, never their command line: ``signing_key_file``
    as ``LONGLINE_MAVLINK_KEY_FILE``, else whatever key variable this process has.
    ``rt_priority``: both loops under ``SCHED_FIFO`` (``--rt-priority``). ``spin_us``: both poll
    for each other's datagrams that long before sleeping (lockstep only, ``--spin-us``), each on a
    CPU of its own (``--cpu``) where this process may use two."""
    from longline.base.signing import ENV_KEY, ENV_KEY_FILE

    out.mkdir(parents=True, exist_ok=True)
    (out / "plant-config.json").write_text(json.dumps(plant_config_for(m), indent=2) + "\n")
    env = dict(os.environ, MAVLINK20="1")
    if signing_key_file is not None:
        env.pop(ENV_KEY, None)
        env[ENV_KEY_FILE] = str(Path(signing_key_file).resolve())
    clock = "realtime" if realtime else "lockstep"
    both = (["--rt-priority", str(rt_priority)] if rt_priority else []) + (["--spin-us", str(spin_us)] if spin_us else [])
    # spinning: the two processes each on a core of its own, where there are two (docs/performance.md)
    from longline.base.priority import allowed_cpus

    cpus = allowed_cpus()
    pin = (["--cpu", str(cpus[0])], ["--cpu", str(cpus[1])]) if spin_us and len(cpus) >= 2 else ([], [])
    plant = subprocess.Popen([sys.executable, "-P", "-m", "longline", "plant", "--mavlink", f"udpin://127.0.0.1:{port}",
                              "--clock", clock, "--config", str(out / "plant-config.json"),
                              "--tlog", str(out / "plant.tlog"), "--stats", str(out / "plant-stats.json"), *both, *pin[0]],
                             env=env, stdout=open(out / "plant.log", "w"), stderr=subprocess.STDOUT)
    try:
        comp = subprocess.run([sys.executable, "-P", "-m", "longline", "companion", "--mavlink",
                               f"udpout://127.0.0.1:{port}", "--vehicle", vehicle, "--autopilot", "longline",
                               "--mission", str(mission_path), "--start", "--exit-when-done", "--out", str(out), *both,
                               *pin[1]],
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
