"""Faults on the MAVLink link (docs/faults.md): the seeded fault model, the UDP proxy between real
sockets, the plant not repeating a retransmitted release, the firefighting mission flown through
the proxy with 10 % loss and 20 ms ± 10 ms on both directions, and the kill -9 campaign.

Real parts only: ``longline proxy``, ``longline plant``, ``longline companion`` and
``longline chaos kill`` run as processes on loopback UDP; the flight's figures are printed
(``pytest -s``) and only the behaviour is asserted, never a timing.
"""

from __future__ import annotations

import csv
import json
import math
import os
import socket
import subprocess
import time
from pathlib import Path

import pytest

from longline.sim.faultmodel import FaultModel, FaultSpec, FaultSpecError, load_proxy_spec
from longline.tools.harness import (PlantProcess, Proc, Rig, free_udp_port, longline_cmd, tail, vehicle_name,
                                    wait_until)
from longline.tools.harness import connect_plant as connect
from longline.tools.harness import run_longline as cli

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "mission" / "examples"

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink
REPORT: dict = {}


# ------------------------------------------------------------------------------ 1. the model

def fates(spec: FaultSpec, seed: int, n: int, period_s: float = 0.004, direction: str = "uplink"):
    m = FaultModel(spec, seed, direction)
    return [m.decide(i * period_s) for i in range(n)]


def test_fault_model_statistics_and_determinism():
    n = 20_000
    spec = FaultSpec(loss_probability=0.1, latency_ms=20.0, jitter_ms=10.0)
    a = fates(spec, 1, n)
    lost = [f.lost for f in a]
    frac = sum(lost) / n
    assert 0.093 < frac < 0.107, frac  # binomial sd 0.002 (and a seeded draw: no flakiness)
    assert a == fates(spec, 1, n), "the same seed gives the same fates"
    assert lost != [f.lost for f in fates(spec, 2, n)], "another seed, other fates"
    assert lost != [f.lost for f in fates(spec, 1, n, direction="downlink")], "each direction its own draws"
    # the loss pattern of a seed does not depend on the other parameters
    assert lost == [f.lost for f in fates(FaultSpec(loss_probability=0.1), 1, n)]
    # delays in latency ± jitter, mean near latency; fifo (the default): never out of order
    t = [i * 0.004 for i in range(n)]
    kept = [(ti, f.deliver_at_s[0]) for ti, f in zip(t, a) if not f.lost]
    delays = [d - ti for ti, d in kept]
    assert all(0.010 - 1e-12 <= d <= 0.030 + 1e-12 for d in delays)
    assert abs(sum(delays) / len(delays) - 0.020) < 0.001
    at = [d for _, d in kept]
    assert at == sorted(at), "fifo: jitter keeps the order"
    # fifo: false, netem's way: independent delays, jitter reorders
    b = [f.deliver_at_s[0] for f in fates(FaultSpec(latency_ms=20.0, jitter_ms=10.0, fifo=False), 1, n)]
    assert b != sorted(b)
    assert all(0.010 - 1e-12 <= d - ti <= 0.030 + 1e-12 for ti, d in zip(t, b))
    # explicit reordering changes the order even in fifo mode; about the asked fraction is held
    r = fates(FaultSpec(reorder_probability=0.05, reorder_window_ms=20.0), 3, n)
    at_r = [f.deliver_at_s[0] for f in r]
    assert at_r != sorted(at_r)
    assert 0.043 < sum(f.reordered for f in r) / n < 0.057
    # duplicates: about the asked fraction, never before the original
    d = fates(FaultSpec(duplicate_probability=0.05, latency_ms=5.0, jitter_ms=5.0, fifo=False), 4, n)
    dups = [f for f in d if f.duplicated]
    assert 0.043 < len(dups) / n < 0.057
    assert all(len(f.deliver_at_s) == 2 and f.deliver_at_s[1] >= f.deliver_at_s[0] for f in dups)
    # nothing at all by default
    assert all(f.deliver_at_s == (i * 0.004,) for i, f in enumerate(fates(FaultSpec(), 5, 1000)))


def test_fault_spec_refuses_bad_values_naming_the_field(tmp_path):
    for kw, words in (({"loss_probability": 1.5}, ["loss_probability", "less than or equal to 1"]),
                      ({"jitter_ms": 30.0, "latency_ms": 20.0}, ["jitter_ms 30 exceeds latency_ms 20"]),
                      ({"latency_ms": -1.0}, ["latency_ms", "greater than or equal to 0"]),
                      ({"loss_probability": float("nan")}, ["loss_probability"])):
        with pytest.raises(FaultSpecError) as e:
            load_proxy_spec(None, 1, **kw)
        for w in words:
            assert w in str(e.value), (kw, str(e.value))
    bad = tmp_path / "faults.yaml"
    bad.write_text("seed: 1\nuplink: {loss_probability: 0.1, colour: red}\n")
    with pytest.raises(FaultSpecError, match="uplink.colour"):
        load_proxy_spec(bad)
    good = tmp_path / "ok.yaml"
    good.write_text("seed: 4\nuplink: {loss_probability: 0.2}\ndownlink: {latency_ms: 5, jitter_ms: 1}\n")
    s = load_proxy_spec(good, latency_ms=7.0)
    assert s.seed == 4 and s.uplink.loss_probability == 0.2 and s.uplink.latency_ms == 7.0
    assert s.downlink.loss_probability == 0.0 and s.downlink.latency_ms == 7.0 and s.downlink.jitter_ms == 1.0


# ------------------------------------------------------------------------------ 2. the proxy on UDP

class ProxyProcess(Proc):
    """``longline proxy`` to a vehicle's port, once it says it is ready; ``stop()`` its counters."""

    def __init__(self, tmp: Path, vehicle_port: int, *args: str):
        self.port = free_udp_port()
        self.stats_path = tmp / f"proxy-{self.port}.json"
        super().__init__("proxy", longline_cmd("proxy", "--listen", f"udpin://127.0.0.1:{self.port}", "--to",
                                               f"udpout://127.0.0.1:{vehicle_port}", "--stats", str(self.stats_path),
                                               *args), tmp / f"proxy-{self.port}.log")
        wait_until(lambda: "proxy ready" in self.text() or not self.alive(), 60, "the proxy", lambda: tail(self.log))
        assert self.alive(), tail(self.log)

    def stop(self) -> dict:  # type: ignore[override]
        super().stop(20)
        assert self.p.returncode == 0, tail(self.log)
        return json.loads(self.stats_path.read_text())


def _udp(port: int = 0) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
    s.bind(("127.0.0.1", port))
    s.settimeout(0.5)
    return s


def _drain(s: socket.socket, first_s: float = 10.0, quiet_s: float = 0.5) -> list[tuple[bytes, tuple]]:
    """Everything that arrives until ``quiet_s`` without a datagram."""
    out = []
    s.settimeout(first_s)
    while True:
        try:
            out.append(s.recvfrom(65535))
        except socket.timeout:
            return out
        s.settimeout(quiet_s)


def _paced(i: int, pace_s: float) -> None:
    # a few hundred microseconds between datagrams, so that no socket buffer overflows on a busy
    # machine (the counts must be the proxy's, not the kernel's)
    if pace_s:
        time.sleep(pace_s)


def exchange(tmp: Path, n: int, *args: str, pace_s: float = 0.0005) -> dict:
    """``n`` numbered datagrams client -> proxy -> vehicle, each answered vehicle -> proxy -> client."""
    vehicle = _udp()
    client = _udp()
    px = ProxyProcess(tmp, vehicle.getsockname()[1], *args)
    try:
        for i in range(n):
            client.sendto(b"up:%d" % i, ("127.0.0.1", px.port))
            _paced(i, pace_s)
        got = _drain(vehicle)
        for i, (data, addr) in enumerate(got):
            vehicle.sendto(b"down:" + data[3:], addr)  # answer where the proxy sent it from
            _paced(i, pace_s)
        back = _drain(client)
    finally:
        stats = px.stop()
        vehicle.close()
        client.close()
    up = [int(d[3:]) for d, _ in got]
    down = [int(d[5:]) for d, _ in back]
    return {"up": up, "down": down, "stats": stats, "up_from": {a for _, a in got}}


def test_proxy_between_real_sockets_counts_and_repeats_its_seed(tmp_path):
    n = 1000
    a = exchange(tmp_path, n, "--loss", "0.1", "--duplicate", "0.02", "--seed", "7")
    up, st = a["up"], a["stats"]
    assert len(a["up_from"]) == 1, "the vehicle sees one peer per client"
    lost_up = set(range(n)) - set(up)
    dup_up = len(up) - len(set(up))
    assert st["uplink"]["received"] == n
    assert st["uplink"]["lost"] == len(lost_up) and st["uplink"]["duplicated"] == dup_up
    assert st["uplink"]["sent"] == len(up) == n - len(lost_up) + dup_up
    assert 0.07 < len(lost_up) / n < 0.13 and dup_up > 0
    assert st["downlink"]["received"] == len(up) and st["downlink"]["sent"] == len(a["down"])
    assert st["downlink"]["lost"] == len(up) + st["downlink"]["duplicated"] - len(a["down"])
    assert st["uplink"]["overtaken"] == 0 and up == sorted(up), "no reordering asked, none done"
    # the same seed: the same datagrams lost and duplicated, in both directions
    b = exchange(tmp_path, n, "--loss", "0.1", "--duplicate", "0.02", "--seed", "7")
    assert b["up"] == up and b["down"] == a["down"]  # (other seeds, other fates: the model's test)
    REPORT["proxy_udp"] = {"sent": n, "lost_up": len(lost_up), "duplicated_up": dup_up,
                           "lost_down": st["downlink"]["lost"]}
    print(f"\nproxy, {n} datagrams, seed 7: {REPORT['proxy_udp']}")


def test_proxy_reorders_when_asked(tmp_path):
    n = 400
    a = exchange(tmp_path, n, "--reorder", "0.1", "--reorder-window-ms", "30", "--seed", "3", pace_s=0.001)
    up = a["up"]
    assert sorted(up) == list(range(n)), "nothing lost"
    assert up != sorted(up), "the order changed"
    assert a["stats"]["uplink"]["reordered"] > 0 and a["stats"]["uplink"]["overtaken"] > 0


def test_proxy_command_line_refuses_bad_input(tmp_path):
    res = cli("proxy", "--help")
    assert res.returncode == 0 and "--loss" in res.stdout and "--jitter-ms" in res.stdout
    for args, words in ((["--loss", "1.5"], ["loss_probability"]),
                        (["--latency-ms", "5", "--jitter-ms", "6"], ["jitter_ms 6 exceeds latency_ms 5"]),
                        (["--to", "tcp://127.0.0.1:1"], ["--to"])):
        res = cli("proxy", *args, timeout=60)
        assert res.returncode == 2, (args, res)
        for w in words:
            assert w in res.stderr, (args, res.stderr)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        res = cli("proxy", "--listen", f"udpin://127.0.0.1:{busy.getsockname()[1]}", timeout=60)
        assert res.returncode == 2 and "in use" in res.stderr, res
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    res = cli("chaos", "kill", "--mission", str(bad), "--out", str(tmp_path / "c"))
    assert res.returncode == 2 and not (tmp_path / "c").exists()


# ------------------------------------------------------------------------------ 3. retransmitted release

def _command(c, cmd: int, confirmation: int, *params: float) -> int:
    p = list(params) + [0.0] * (7 - len(params))
    c.mav.command_long_send(1, 1, cmd, confirmation, *p)
    ack = c.recv_match(type="COMMAND_ACK", blocking=True, timeout=10)
    assert ack is not None and ack.command == cmd
    return ack.result


def _load_kg(c) -> float:
    t_end = time.monotonic() + 10
    while time.monotonic() < t_end:
        m = c.recv_match(type="NAMED_VALUE_FLOAT", blocking=True, timeout=1)
        if m is not None and m.name.rstrip("\x00") == "LOAD_KG":
            return float(m.value)
    raise AssertionError("no LOAD_KG")


def test_a_retransmitted_release_is_acknowledged_not_repeated(tmp_path):
    """The companion resends a command whose ack was lost (confirmation 1, 2, ...). A release is not
    idempotent: the plant must not drop the load twice for one command."""
    p = PlantProcess(tmp_path, "realtime", ["--load-mass-kg", "0.1"])
    try:
        c = connect(p.port)
        rel = M.MAV_CMD_DO_GRIPPER
        assert _load_kg(c) == pytest.approx(0.1, abs=1e-6)
        assert _command(c, rel, 0, 1, M.GRIPPER_ACTION_RELEASE, 0.02) == M.MAV_RESULT_ACCEPTED
        time.sleep(0.3)
        assert _load_kg(c) == pytest.approx(0.08, abs=1e-6)
        for conf in (1, 2):  # its ack "was lost": the same command again
            assert _command(c, rel, conf, 1, M.GRIPPER_ACTION_RELEASE, 0.02) == M.MAV_RESULT_ACCEPTED
        time.sleep(0.3)
        assert _load_kg(c) == pytest.approx(0.08, abs=1e-6), "not released again"
        assert _command(c, rel, 0, 1, M.GRIPPER_ACTION_RELEASE, 0.02) == M.MAV_RESULT_ACCEPTED  # a new one
        time.sleep(0.3)
        assert _load_kg(c) == pytest.approx(0.06, abs=1e-6)
        c.close()
    finally:
        p.stop()
    st = p.stats()
    assert st["final"]["released_kg"] == pytest.approx(0.04, abs=1e-6)
    assert sum("released" in e for e in st["events"]) == 2
    assert "retransmission acknowledged, not repeated" in p.log_text()


# ------------------------------------------------------------------------------ 4. the lossy flight

@pytest.mark.parametrize("stem", ["firefighting", "firefighting-robust", "firefighting+controller-robust"])
def test_firefighting_through_10pc_loss_and_20ms_jitter_ends_landed_with_its_load(request, tmp_path, stem):
    """The issue's figure: 10 % loss and 20 ms ± 10 ms on both directions, real time (docs/faults.md
    says why not lockstep). Asserted: the flight ends by itself, landed and disarmed, with the load
    attached and released at most once; log and summary written. With the paper's tuning this
    delay is beyond what the law tolerates and the companion's safety rule aborts it after
    take-off; the delay-tolerant tuning (firefighting-robust.yaml) must complete it, and so must
    the ``robust`` controller with its defaults (``firefighting+controller-robust``: the same file
    with ``companion.controller: robust``, issue 12). Printed: the outcome, landing error, mass
    settling, proxy counters."""
    if stem != "firefighting+controller-robust":
        mission = EXAMPLES / f"{stem}.yaml"
    else:
        mission = tmp_path / "firefighting-controller-robust.yaml"
        mission.write_text((EXAMPLES / "firefighting.yaml").read_text().replace("name: firefighting\n",
                                                                                 "name: firefighting-controller-robust\n")
                           + "companion:\n  controller: robust\n")
    rig = Rig(tmp_path, vehicle_name(request.node.name))
    out = tmp_path / "out"
    px = None
    try:
        plant = rig.start_plant(mission, clock="realtime")
        px = ProxyProcess(tmp_path, rig.port, "--loss", "0.1", "--latency-ms", "20", "--jitter-ms", "10",
                          "--seed", "1")
        comp = rig.start_proc("companion", ["companion", "--mavlink", f"udpout://127.0.0.1:{px.port}",
                                            "--vehicle", rig.vehicle, "--no-zenoh", "--mission", str(mission),
                                            "--start", "--exit-when-done", "--out", str(out)])
        try:
            rc = comp.wait(300)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"the flight did not end within 300 s\n{rig.diag()}") from None
        wait_until(lambda: "disarmed after landing" in rig.plant_log(), 60, "the plant's disarm", rig.diag)
        pst = px.stop()
        px = None
        plant.stop()
        st = plant.stats()
    finally:
        if px is not None:
            px.stop()
        rig.close()
    s = json.loads((out / "summary.json").read_text())
    fig = {"status": s["status"], "reason": s.get("reason"), "stable": s["stable"], "sim_time_s": s["sim_time_s"],
           "landing_error_m": s["landing_error_m"], "mass_settle_s": s["mass_settle_s"],
           "max_load_pos_err_m": s["max_load_pos_err_m"], "control_periods": s["control_periods"],
           "deadline_misses": s["deadline_misses"], "plant_final": st["final"],
           "realtime_overruns": st["realtime_overruns"], "load_average": os.getloadavg(),
           **{f"proxy_{d}": {k: pst[d][k] for k in ("received", "lost", "sent", "loss_fraction", "delay_ms_p50",
                                                     "delay_ms_p99")} for d in ("uplink", "downlink")}}
    REPORT[f"lossy_flight_{stem}"] = fig
    print(f"\n{stem}, 10 % loss + 20 ms ± 10 ms both ways:", json.dumps(fig))
    assert rc in (0, 1), rig.diag()
    assert s["status"] in (("completed",) if stem != "firefighting" else ("completed", "diverged")), \
        (s["status"], s.get("reason"), tail(comp.log, 4000))
    assert st["final"]["armed"] is False and st["final"]["pinned"] is True, st["final"]
    assert st["final"]["released_kg"] in (0.0, pytest.approx(0.04, abs=1e-6)), "released at most once"
    assert st["final"]["load_mass_kg"] == pytest.approx(0.095 - st["final"]["released_kg"], abs=1e-6)
    assert sum("released" in e for e in st["events"]) <= 1
    for d in ("uplink", "downlink"):
        assert pst[d]["received"] > 500 and 0.07 < pst[d]["loss_fraction"] < 0.13, pst[d]
    with open(out / "log.csv") as fh:
        rows = list(csv.reader(fh))
    assert len(rows) > 10 and all(len(r) == len(rows[0]) for r in rows)
    assert float(rows[-1][0]) == pytest.approx(s["sim_time_s"], abs=1e-6)


# ------------------------------------------------------------------------------ 5. kill -9

def _tlog_check(path: Path) -> tuple[int, int, int | None]:
    """(messages, bad frames, the companion's last setpoint stamp [ms]) parsing the tlog to its end."""
    mlog = mavutil.mavlink_connection(str(path))  # no dialect=: it would switch the process-wide one
    n = bad = 0
    last_sp = None
    while True:
        m = mlog.recv_match(blocking=False)
        if m is None:
            break
        if m.get_type() == "BAD_DATA":
            bad += 1
            continue
        n += 1
        if m.get_type() == "SET_ATTITUDE_TARGET" and m.get_srcComponent() == M.MAV_COMP_ID_ONBOARD_COMPUTER:
            last_sp = m.time_boot_ms
    mlog.close()
    return n, bad, last_sp


def test_kill_9_campaign_plant_lands_with_the_load_and_logs_are_intact(tmp_path):
    """Two seeded runs of ``longline chaos kill`` (seed 2: kills at 9.0 s and 4.6 s of the flight);
    the note's ten runs are ``--runs 10 --seed 1``. The campaign's own checks must pass, and the
    leftovers are checked again here from the files."""
    from longline.records.columns import COLUMNS

    out = tmp_path / "chaos"
    res = cli("chaos", "kill", "--runs", "2", "--seed", "2", "--jobs", "2", "--out", str(out), timeout=900)
    rep = json.loads((out / "chaos.json").read_text())
    assert res.returncode == 0, (res.stdout[-3000:], res.stderr[-3000:], [r["failures"] for r in rep["results"]])
    assert rep["passed"] == 2
    rows = []
    for r in rep["results"]:
        run = Path(r["run_dir"])
        st = json.loads((run / "plant-stats.json").read_text())
        assert st["final"]["armed"] is False and st["final"]["pinned"] is True
        assert st["final"]["load_mass_kg"] > 0.0 and st["final"]["load_mass_kg"] == pytest.approx(
            r["load_kg_before_kill"], abs=1e-6), "the load stays attached"
        n, bad, last_sp = _tlog_check(run / "plant.tlog")
        assert n > 1000 and bad == 0 and last_sp is not None
        t0 = r["t0_vehicle_s"]
        kill_flight_s = last_sp / 1e3 - t0
        with open(run / "companion" / "log.csv", newline="") as fh:
            data = fh.read()
        assert data.endswith("\n")
        lines = data.splitlines()
        assert lines[0] == ",".join(COLUMNS)
        vals = [[float(x) for x in ln.split(",")] for ln in lines[1:]]
        assert vals and all(len(v) == len(COLUMNS) for v in vals)
        t = [v[0] for v in vals]
        assert t == sorted(t) and kill_flight_s - t[-1] <= 1.0, (kill_flight_s, t[-1])
        after = [e for e in st["events"] if float(e.split()[0]) >= last_sp / 1e3]
        assert any("failsafe: offboard lost" in e for e in after) or r["kill_flight_t_s"] > 25.0, after
        assert any("disarmed after landing" in e for e in after)
        rows.append({"kill_flight_t_s": round(kill_flight_s, 3), "kill_to_disarm_s": r["kill_to_disarm_s"],
                     "csv_lag_s": round(kill_flight_s - t[-1], 3), "tlog_messages": n})
    REPORT["kill"] = rows
    print(f"\nkill -9, seed 2: {rows}")
    assert all(math.isfinite(x["kill_to_disarm_s"]) for x in rows)
