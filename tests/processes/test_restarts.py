"""Restarts mid-flight, as real processes: the companion SIGKILLed and started again on the same
MAVLink link while the plant is in its failsafe; the Zenoh router killed and started again on
the same port while a lockstep flight goes on. Real UDP (MAVLink 2), real pymavlink, real Zenoh
sessions (peer mode, or clients of a ``longline router`` process), command-line clients in their
own processes, no mocks.

What is covered:

1. A companion started while the vehicle is in failsafe hold (its predecessor killed in the
   cruise, the new one started with the same ``--mission --start`` command line) finds it,
   reports it (``vehicle-busy`` event, state samples, ``cmd status``), refuses ``start``, drops
   ``--start``, sends no setpoint, no mode change, no arming, no mission, and goes idle once the
   plant's failsafe has landed and disarmed the vehicle.
2. The same, and the new companion's ``land`` lands it (MAV_CMD_NAV_LAND) long before the
   failsafe hold would have ended.
3. A vehicle armed on the ground by a ground station: the companion reports it busy, refuses
   ``land`` there and disarms it on ``abort``.
4. The Zenoh router killed (SIGKILL) and restarted on the same port in the middle of a lockstep
   flight: the flight never stalls (the plant never falls back to real time), telemetry resumes
   on a subscriber that stayed up, ``cmd status`` answers through the new router, and the mission
   completes as an undisturbed one does.

What the plant received is read back from its tlog (every frame, stamped on arrival). Numbers
(time to rediscover the vehicle, telemetry gap across the router restart) are printed
(``pytest -s``) and checked only for sanity. Every wait is bounded; every process started here
is stopped in a ``finally``; each test has its own UDP port, TCP port and vehicle name.
"""

from __future__ import annotations

import pytest

import json
import os
import subprocess
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

import yaml

from longline.tools.harness import Observer, Proc, Rig, free_tcp_port, wait_until
from longline.tools.harness import connect_plant as connect
from longline.tools.harness import run_longline as cli

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "mission" / "examples"
M = mavutil.mavlink
COMPANION_COMPID = M.MAV_COMP_ID_ONBOARD_COMPUTER


# ------------------------------------------------------------------------------ helpers

@contextmanager
def zsession(endpoint: str | None = None) -> Iterator[Any]:
    """A Zenoh session of the test process with the companion's configuration (peer mode, or a
    client of ``endpoint``)."""
    import zenoh

    from longline.base.zenoh_config import zenoh_config

    s = zenoh.open(zenoh_config(endpoint, None))
    try:
        yield s
    finally:
        s.close()


def ask(z: Any, rig: Rig, payload: str, what: str = "cmd", timeout: float = 30.0) -> dict:
    """The companion's ``longline.reply/1`` to ``payload`` on ``longline/<vehicle>/<what>``
    (queried again until a companion answers)."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        for r in z.get(f"longline/{rig.vehicle}/{what}", payload=payload, timeout=5.0):
            if r.ok is not None:
                rep = json.loads(r.ok.payload.to_string())
                assert rep["schema"] == "longline.reply/1", rep
                return rep
        time.sleep(0.2)
    raise AssertionError(f"no companion answered on {what} within {timeout:g} s\n{rig.diag()}")


def status(z: Any, rig: Rig) -> str:
    rep = ask(z, rig, '{"cmd": "status"}')
    assert rep["ok"], rep
    return rep["message"]


def tlog_frames(tlog: Path, since_wall: float, compid: int = COMPANION_COMPID) -> list[Any]:
    """The frames the plant received from component ``compid`` of system 1 after ``since_wall``
    (its tlog stamps each frame with the wall time it arrived)."""
    log = mavutil.mavlink_connection(str(tlog))
    out = []
    while True:
        m = log.recv_match(blocking=False)
        if m is None:
            return out
        if m.get_type() == "BAD_DATA" or m._timestamp < since_wall:
            continue
        if m.get_srcSystem() == 1 and m.get_srcComponent() == compid:
            out.append(m)


def commands(frames: list[Any]) -> list[int]:
    return [f.command for f in frames if f.get_type() in ("COMMAND_LONG", "COMMAND_INT")]


def in_order(text: str, marks: list[str]) -> bool:
    pos = [text.find(x) for x in marks]
    return all(p >= 0 for p in pos) and pos == sorted(pos)


def fly_then_kill(rig: Rig, mission: Path, obs: Observer, at: str) -> tuple[Proc, int]:
    """A companion flies ``mission`` (``--start``) until its log shows ``at``; SIGKILL; returns
    the dead companion and where the plant log stood at the kill."""
    first = rig.start_companion("--mission", str(mission), "--start", name="companion-1")
    obs.wait_ready()
    wait_until(lambda: at in first.text(), 180, f"the first companion to reach {at!r}", rig.diag)
    assert "failsafe" not in rig.plant_log()
    n = len(rig.plant_log())
    first.kill9()
    return first, n


# ------------------------------------------------------------------------------ 1. failsafe, hands off

def test_companion_restarted_in_failsafe_reports_refuses_start_and_leaves_the_landing_to_the_plant(rig):
    mission = EXAMPLES / "paper-mass.yaml"
    # a failsafe hold longer than the plant's 2 s default, so that the new companion (its start-up
    # takes seconds on a loaded machine) finds the vehicle still in the air
    plant = rig.start_plant(mission, modes={"failsafe_hold_s": 8.0})
    obs = rig.start_observer()
    _, n_kill = fly_then_kill(rig, mission, obs, "location 2 -> 4")
    # what a supervisor restarting the service would do: the same command line
    second = rig.start_companion("--mission", str(mission), "--start", name="companion-2")
    busy = wait_until(lambda: obs.event("vehicle-busy (found armed at start-up)"), 120,
                      "the new companion to report the vehicle", rig.diag, period=0.1)
    t_found = busy["rx"] - second.spawned
    text = busy["text"]
    assert busy["phase"] == "vehicle-busy" and "armed" in text and "--start dropped" in text, text
    assert "not resuming or sending any mission" in text and "not taking control" in text, text
    wait_until(lambda: "failsafe: offboard lost" in rig.plant_log()[n_kill:], 30, "the failsafe", rig.diag)
    in_hold = "failsafe: landing" not in rig.plant_log()[n_kill:]
    with zsession() as z:
        st = status(z, rig)
        assert "phase=vehicle-busy" in st and "mission=paper-mass" in st and "armed=True" in st, st
        assert any(f"mode={m}" in st for m in ("AUTO.LOITER", "AUTO.LAND")), st
        # start refused, from the command line (exit 1) and over Zenoh, with the reason
        res = cli("cmd", "start", "--vehicle", rig.vehicle)
        assert res.returncode == 1, res
        assert "start refused: the vehicle is already armed" in res.stderr, res.stderr
        rep = ask(z, rig, '{"cmd": "start"}')
        assert not rep["ok"] and "did not start" in rep["message"] and "land it" in rep["message"], rep
        rep = ask(z, rig, '{"cmd": "release-load", "amount_kg": 0.01}')
        assert not rep["ok"] and "release-load refused" in rep["message"], rep
        # a mission may be prepared meanwhile: kept, not flown
        other = json.dumps(yaml.safe_load((EXAMPLES / "paper-velocity.yaml").read_text()))
        rep = ask(z, rig, other, what="mission")
        assert rep["ok"] and "kept: start is refused" in rep["message"], rep
        assert "phase=vehicle-busy" in status(z, rig)

        # the plant's failsafe lands the vehicle; the companion reports it and goes idle
        wait_until(lambda: "disarmed after landing" in rig.plant_log()[n_kill:], 60, "the failsafe landing",
                   rig.diag, period=0.1)
        wait_until(lambda: obs.event("idle: the vehicle found busy is disarmed"), 30,
                   "the companion to go idle", rig.diag, period=0.1)
        st = status(z, rig)
        assert st.startswith("phase=idle mission=paper-velocity") and "armed=False" in st, st
    after = rig.plant_log()[n_kill:]
    assert in_order(after, ["failsafe: offboard lost", "failsafe: landing", "touchdown",
                            "disarmed after landing"]), after
    reported = [t for t in obs.texts() if t.startswith("vehicle-busy: the vehicle is")]
    assert any("mode AUTO.LAND" in t for t in reported), obs.texts()
    busy_states = [x for x in obs.states if x["phase"] == "vehicle-busy"]
    assert busy_states and all(x["armed"] for x in busy_states), obs.states[-3:]
    assert {x["mode"] for x in busy_states} <= {"OFFBOARD", "AUTO.LOITER", "AUTO.LAND"}, busy_states[-1]
    assert second.alive(), rig.diag()

    second.stop()
    rig.plant.stop()
    frames = tlog_frames(plant.tlog, second.spawned_wall)
    kinds = {f.get_type() for f in frames}
    assert frames and kinds <= {"HEARTBEAT", "COMMAND_LONG", "PARAM_REQUEST_READ"}, kinds
    assert set(commands(frames)) == {M.MAV_CMD_SET_MESSAGE_INTERVAL}, commands(frames)
    final = plant.stats()["final"]
    assert final["armed"] is False and final["pinned"] is True and final["mode"] == "AUTO.LAND", final
    assert final["load_mass_kg"] > 0.06, "the load stays attached"
    t_link = frames[[f.get_type() for f in frames].index("COMMAND_LONG")]._timestamp - frames[0]._timestamp
    print(f"\nrestart in failsafe {'hold' if in_hold else 'landing'}: vehicle-busy on Zenoh {t_found:.2f} s after "
          f"the new companion was spawned; MAVLink: first frame {frames[0]._timestamp - second.spawned_wall:.2f} s "
          f"after the spawn, vehicle found {t_link * 1000:.1f} ms later; frames sent: "
          f"{sorted(kinds)}; commands: {sorted(set(commands(frames)))}")


# ------------------------------------------------------------------------------ 2. failsafe, land

def test_companion_restarted_in_failsafe_lands_the_vehicle_on_command(rig):
    mission = EXAMPLES / "paper-mass.yaml"
    hold_s = 60.0  # the failsafe would land only a minute later: the landing seen here is the companion's
    plant = rig.start_plant(mission, modes={"failsafe_hold_s": hold_s})
    obs = rig.start_observer()
    _, n_kill = fly_then_kill(rig, mission, obs, "location 2 -> 4")
    second = rig.start_companion(name="companion-2")
    wait_until(lambda: obs.event("vehicle-busy (found armed at start-up)"), 120,
               "the new companion to report the vehicle", rig.diag, period=0.1)
    wait_until(lambda: any("mode AUTO.LOITER" in t and "(failsafe)" in t for t in obs.texts()), 30,
               "the companion to report the failsafe hold", rig.diag, period=0.1)
    with zsession() as z:
        rep = ask(z, rig, '{"cmd": "land"}')
        assert rep["ok"] and rep["message"] == "land accepted", rep
        t_land = time.monotonic()
        wait_until(lambda: "disarmed after landing" in rig.plant_log()[n_kill:], 60, "the commanded landing",
                   rig.diag, period=0.1)
        wall = time.monotonic() - t_land
        wait_until(lambda: obs.event("idle: the vehicle found busy has landed"), 30, "the companion to go idle",
                   rig.diag, period=0.1)
        assert "phase=idle" in status(z, rig)
    after = rig.plant_log()[n_kill:]
    assert in_order(after, ["failsafe: offboard lost", "landing", "touchdown", "disarmed after landing"]), after
    assert "failsafe: landing" not in after, "the land command, not the failsafe, landed it"
    assert in_order("\n".join(obs.texts()), ["vehicle-busy (found armed at start-up)",
                                             "landing (land command for the vehicle found busy)",
                                             "landed and disarmed", "idle: the vehicle found busy has landed"])
    second.stop()
    rig.plant.stop()
    frames = tlog_frames(plant.tlog, second.spawned_wall)
    assert not [f for f in frames if f.get_type() == "SET_ATTITUDE_TARGET"], "no setpoint"
    cmds = commands(frames)
    assert set(cmds) == {M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_NAV_LAND}, cmds
    final = plant.stats()["final"]
    assert final["armed"] is False and final["pinned"] is True and final["load_mass_kg"] > 0.06, final
    print(f"\nrestart in failsafe hold + land: disarmed {wall:.1f} s wall after the land command "
          f"(failsafe hold {hold_s:g} s not reached)")


# ------------------------------------------------------------------------------ 3. armed on the ground

def test_vehicle_armed_on_the_ground_by_someone_else_is_busy_and_abort_disarms_it(rig):
    plant = rig.start_plant(EXAMPLES / "paper-mass.yaml", modes={})
    gcs = connect(plant.port)
    try:
        gcs.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        wait_until(lambda: "] armed" in rig.plant_log(), 30, "the ground station to arm the vehicle", rig.diag)
        obs = rig.start_observer()
        rig.start_companion()
        obs.wait_ready()
        busy = wait_until(lambda: obs.event("vehicle-busy (found armed at start-up)"), 120,
                          "the companion to report the vehicle", rig.diag, period=0.1)
        assert "armed" in busy["text"], busy["text"]
        # the landed state comes with EXTENDED_SYS_STATE, maybe just after the first heartbeat
        wait_until(lambda: any("landed state ON_GROUND" in t for t in obs.texts()), 30,
                   "the companion to report the vehicle on the ground", rig.diag, period=0.1)
        with zsession() as z:
            rep = ask(z, rig, '{"cmd": "land"}')
            assert not rep["ok"] and "land refused: the vehicle is armed on the ground" in rep["message"], rep
            rep = ask(z, rig, '{"cmd": "abort"}')
            assert rep["ok"] and "disarming" in rep["message"], rep
            wait_until(lambda: obs.event("idle: the vehicle found busy is disarmed"), 30, "the disarm", rig.diag,
                       period=0.1)
            assert "] disarmed" in rig.plant_log()
            assert "phase=idle" in status(z, rig)
    finally:
        gcs.close()


# ------------------------------------------------------------------------------ 4. router restart

def test_zenoh_router_restart_mid_flight(rig, tmp_path):
    # paper-velocity with a 30 m transit (8.7 m): at ~10x lockstep the 8.7 m flight ended ~2.7 s
    # of wall time after 4 -> 5, once before the second router was up and reconnected (CI, session 8)
    mission = tmp_path / "paper-velocity-long.yaml"
    mission.write_text((EXAMPLES / "paper-velocity.yaml").read_text()
                       .replace("landing_point: {x_m: 10.0,", "landing_point: {x_m: 31.0,")
                       .replace("transit_end_m: 8.7", "transit_end_m: 30.0"))
    assert "transit_end_m: 30.0" in mission.read_text() and "x_m: 31.0" in mission.read_text()
    out = tmp_path / "out"
    zport = free_tcp_port()
    ep = f"tcp/127.0.0.1:{zport}"

    def start_router(name: str) -> Proc:
        r = rig.start(name, ["router", "--listen", ep])
        wait_until(lambda: "listening" in r.text() or not r.alive(), 60, f"{name} to listen", rig.diag)
        assert r.alive(), rig.diag()
        return r

    router = start_router("router-1")
    plant = rig.start_plant(mission, modes={})
    obs = rig.start_observer(ep)
    comp = rig.start_companion("--zenoh", ep, "--mission", str(mission), "--start",
                               "--exit-when-done", "--out", str(out))
    obs.wait_ready()
    wait_until(lambda: "location 2 -> 4" in comp.text(), 180, "the flight to get going", rig.diag)
    n_plant = len(rig.plant_log())
    router.kill9()
    t_kill = time.monotonic()
    # the flight goes on without the router (the companion's own log shows it) ...
    wait_until(lambda: "location 4 -> 5" in comp.text(), 60, "the cruise, router down", rig.diag)
    assert comp.alive()
    time.sleep(1.0)  # down for a while longer
    router2 = start_router("router-2")
    t_up = router2.spawned  # clients reconnect once it listens, before it says so
    # ... telemetry resumes on the subscriber that stayed up, the queryables answer again
    wait_until(lambda: (obs.poll(), any(x["rx"] > t_up for x in obs.states))[1], 30,
               "telemetry through the new router", rig.diag, period=0.1)
    res = cli("cmd", "status", "--vehicle", rig.vehicle, "--zenoh", ep)
    assert res.returncode == 0 and "phase=" in res.stdout, res
    in_flight = "phase=flying" in res.stdout
    # meanwhile, the same mission undisturbed, in process
    from longline.records.summary import summarize
    from longline.sim import run as sim
    from mission.schema import load_mission

    ref = summarize(sim.run(load_mission(mission)))
    try:
        rc = comp.p.wait(150)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"the flight did not end within 150 s\n{rig.diag()}") from None
    obs.poll()
    assert router2.alive()
    s = json.loads((out / "summary.json").read_text())
    # the flight is the one the simulator flies (as `longline fly` is: test_companion_sitl.py)
    assert rc == (0 if s["stable"] else 1) and s["status"] == "completed", (rc, s, rig.diag())
    assert s["locations_visited"] == ref["locations_visited"] == [1, 2, 4, 5], s["locations_visited"]
    assert s["stable"] == ref["stable"], (s, ref)
    assert abs(s["max_load_pos_err_m"] - ref["max_load_pos_err_m"]) < 0.01, (s, ref)
    assert len(s["mass_settle_s"]) == len(ref["mass_settle_s"]) == 2
    for a, b in zip(s["mass_settle_s"], ref["mass_settle_s"]):
        assert a is not None and b is not None and abs(a - b) <= 0.2, (s["mass_settle_s"], ref["mass_settle_s"])
    # the control loop never stalled while the router was away or back (0.5 s without a setpoint
    # would have put the lockstep plant on the wall clock)
    assert "lockstep: client silent" not in rig.plant_log()[n_plant:], rig.plant_log()
    rig.plant.stop()
    assert plant.stats()["lockstep_stale"] == 0
    # the telemetry gap: the last sample that arrived before the kill, the first after it
    st = obs.states
    k = max(i for i, x in enumerate(st) if x["rx"] < t_kill)
    assert k + 1 < len(st) and st[k + 1]["rx"] > t_up, "nothing arrived while the router was down"
    gap_wall = st[k + 1]["rx"] - st[k]["rx"]
    gap_us = st[k + 1]["t_us"] - st[k]["t_us"]
    steps = {b["t_us"] - a["t_us"] for a, b in zip(st[k + 1:], st[k + 2:]) if a["phase"] == b["phase"] == "flying"}
    assert steps <= {40000}, sorted(steps)  # 25 Hz of vehicle time again, nothing lost after the reconnect
    phases = {x["phase"] for x in st[k + 1:]}
    assert "landing" in phases, phases
    print(f"\nrouter restart: telemetry gap {gap_wall:.2f} s wall / {gap_us / 1e6:.2f} s vehicle time "
          f"(router down {t_up - t_kill:.2f} s; first sample {st[k + 1]['rx'] - t_up:.2f} s after the new router "
          f"was spawned); cmd status {'in flight' if in_flight else 'while landing'}; flight {s['status']}, "
          f"max load error {s['max_load_pos_err_m']:.4f} m (simulator {ref['max_load_pos_err_m']:.4f} m), mass settle "
          f"{s['mass_settle_s']} (simulator {ref['mass_settle_s']}), deadline misses {s['deadline_misses']} of "
          f"{s['control_periods']} periods")



pytestmark = pytest.mark.slow  # flies processes (tests/conftest.py: the quick subset is -m "not slow")
