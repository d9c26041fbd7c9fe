"""``longline bench``: how fast the core runs, measured side by side in one process.

Prints µs per plant step (RK4), µs per companion step and per attitude-loop step, compiled
and interpreted (the same source with numba disabled, in a child process), the real-time
factor of the paper mission at 1 kHz physics, the wall time of the paper-mass sweep, and the
cost of MAVLink signing per frame (pack, verify, parse; docs/security.md), and the SITL stack
over MAVLink (``stack``): the lockstep real-time factor, the realtime loop's late periods and
setpoint age, at normal priority and under ``SCHED_FIFO`` (``--rt-priority``; docs/performance.md).
Figures are best-of-N to damp the noise of a shared machine; ratios are taken within one run.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from companion.controller import companion_init, companion_step
from longline.sim import run as sim
from longline.base.jit import JIT_ENABLED, njit
from longline.sim.kernel import measure
from longline.base.vec import quat_normalize, quat_to_mat
from mission.examples import EXAMPLES
from mission.schema import load_mission
from sitl_plant.attitude import attitude_control
from sitl_plant.dynamics import rk4_step


@njit
def _plant_loop(s, f, tau, m_l, dt, pc, n):
    for _ in range(n):
        s = rk4_step(s, f, tau, m_l, dt, pc)
    return s


@njit
def _companion_loop(s, pc, m_hat, cc, dt, n):
    st = companion_init(measure(s, pc), m_hat, cc)
    acc = 0.0
    for _ in range(n):
        st, sp, dg = companion_step(st, measure(s, pc), dt, cc)
        acc += sp.thrust_n
    return acc


@njit
def _attitude_loop(r, w, r_d, w_d, dw_d, ac, n):
    acc = 0.0
    for i in range(n):  # attitude and rate change every call so the compiler cannot hoist the law
        ri = quat_to_mat(quat_normalize((1.0, 1e-7 * i, 0.0, 0.0)))  # as the kernel does each step
        out = attitude_control(ri, (w[0] + 1e-9 * i, w[1], w[2]), r_d, w_d, dw_d, ac)
        acc += out.tau[0]
    return acc


def _best(fn, n: int, repeat: int) -> float:
    """Best µs per iteration over ``repeat`` timings of ``fn(n)``."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn(n)
        best = min(best, (time.perf_counter() - t0) / n * 1e6)
    return best


def micro(n: int, repeat: int = 5) -> dict[str, float]:
    """µs per step of the plant, the companion and the attitude loop in this process."""
    m = load_mission(EXAMPLES / "paper-mass.yaml")
    su = sim.build(m)
    s = su.s0
    hover = (su.m_l0 + su.pc.m_q) * su.pc.g
    zero = (0.0, 0.0, 0.0)
    r = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    for fn in (lambda k: _plant_loop(s, hover, zero, su.m_l0, su.dt_s, su.pc, k),
               lambda k: _companion_loop(s, su.pc, 0.05, su.cc, su.dt_s * su.ratio, k),
               lambda k: _attitude_loop(r, (0.1, 0.0, 0.0), r, zero, zero, su.ac, k)):
        fn(2)  # compile outside the timing
    return {
        "plant_step_us": _best(lambda k: _plant_loop(s, hover, zero, su.m_l0, su.dt_s, su.pc, k), n, repeat),
        "companion_step_us": _best(lambda k: _companion_loop(s, su.pc, 0.05, su.cc, su.dt_s * su.ratio, k), n, repeat),
        "attitude_step_us": _best(lambda k: _attitude_loop(r, (0.1, 0.0, 0.0), r, zero, zero, su.ac, k), n, repeat),
    }


def interpreted(n: int) -> dict[str, float]:
    """The same micro-benchmarks with numba disabled, in a child process."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    code = f"import json; from longline.tools.bench import micro; print(json.dumps(micro({n}, 3)))"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def mission_rtf(repeat: int = 3) -> dict[str, float]:
    m = load_mission(EXAMPLES / "paper-mass.yaml")
    su = sim.build(m)
    sim.run(m, su)  # compile
    best = None
    for _ in range(repeat):
        r = sim.run(m, su)
        if best is None or r.wall_time_s < best.wall_time_s:
            best = r
    assert best is not None
    t_sim = float(best.log[-1, 0])
    return {"mission_sim_time_s": t_sim, "mission_wall_time_s": best.wall_time_s,
            "realtime_factor": t_sim / best.wall_time_s,
            "physics_steps_per_s": len(best.log) / best.wall_time_s}


def sweep_wall(jobs: int | None = None) -> dict[str, float]:
    from longline.tools.sweep import run_sweep

    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        table = run_sweep("paper-mass", Path(d), jobs=jobs, progress=False)
        total = time.perf_counter() - t0
    return {"sweep_runs": len(table["runs"]), "sweep_jobs": table["jobs"],
            "sweep_wall_time_s": total}


def signing_costs(n: int, repeat: int = 5) -> dict[str, float]:
    """µs per SET_ATTITUDE_TARGET frame: pack unsigned / signed (pymavlink), our verification,
    and the receive path unsigned / verified-then-parsed (the plant's) / pymavlink's own check."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import common as mav

    from longline.base import signing as sg

    secret = bytes(range(32))
    msg = mav.MAVLink_set_attitude_target_message(1000, 1, 1, 0, [0.99, 0.1, 0.0, 0.0], 0.1, 0.2, 0.3, 0.5)
    plain_tx = mav.MAVLink(None, srcSystem=1, srcComponent=191)
    signed_tx = mav.MAVLink(None, srcSystem=1, srcComponent=191)
    t0 = sg.timestamp_from_unix(time.time())
    sg.pymavlink_sign_outgoing(signed_tx, secret, 2, t0)
    plain = msg.pack(plain_tx)
    frames = [msg.pack(signed_tx) for _ in range(n)]  # timestamps t0, t0 + 1, ...

    def verify(k: int) -> None:
        v = sg.Verifier(secret)
        for f in frames[:k]:
            v.check(f, t0)

    def parse_plain(k: int) -> None:
        rx = mav.MAVLink(None)
        for _ in range(k):
            rx.parse_buffer(plain)

    def parse_verified(k: int) -> None:
        v, rx = sg.Verifier(secret), mav.MAVLink(None)
        for f in frames[:k]:
            rx.parse_buffer(v.filter_datagram(f, t0))

    def parse_stock(k: int) -> None:
        rx = mav.MAVLink(None)
        rx.signing.secret_key, rx.signing.timestamp = secret, t0
        for f in frames[:k]:
            rx.parse_buffer(f)

    return {
        "signing_frame_bytes_unsigned": len(plain), "signing_frame_bytes_signed": len(frames[0]),
        "signing_pack_unsigned_us": _best(lambda k: [msg.pack(plain_tx) for _ in range(k)], n, repeat),
        "signing_pack_signed_us": _best(lambda k: [msg.pack(signed_tx) for _ in range(k)], n, repeat),
        "signing_verify_us": _best(verify, n, repeat),
        "signing_parse_unsigned_us": _best(parse_plain, n, repeat),
        "signing_verify_and_parse_us": _best(parse_verified, n, repeat),
        "signing_parse_pymavlink_check_us": _best(parse_stock, n, repeat),
    }


#: the SCHED_FIFO priority of the bench's second real-time flight (``--rt-priority``)
BENCH_RT_PRIORITY = 50


def stack(realtime: bool, mission: str = "paper-mass", rt_priority: int = 0, spin_us: int | None = None) -> dict[str, Any]:
    """One ``longline fly`` of an example mission (plant and companion as processes on loopback
    UDP): lockstep — its real-time factor (vehicle seconds per wall second over the flight) and
    the CPU seconds both processes spent per flown second; realtime — the fraction of late
    control periods and the setpoint age (the plant's wall time from sending a load state to
    receiving the setpoint that answers it), docs/performance.md. ``rt_priority``: both loops
    under ``SCHED_FIFO`` (figures named ``realtime_fifo_*``; ``*_loop_priority`` says whether it
    was granted). ``spin_us``: ``longline fly --spin-us`` (None: its default; 0 names the figures
    ``lockstep_nospin_*``, docs/performance.md "Spinning")."""
    mode = ("realtime" if realtime else "lockstep") + ("_fifo" if rt_priority else "") + ("_nospin" if spin_us == 0 else "")
    with tempfile.TemporaryDirectory() as d:
        # the CLI in a child process: the flight's own output stays out of this one's (--json)
        subprocess.run([sys.executable, "-P", "-m", "longline", "fly", str(EXAMPLES / f"{mission}.yaml"), "--out", d]
                       + (["--realtime"] if realtime else [])
                       + (["--rt-priority", str(rt_priority)] if rt_priority else [])
                       + (["--spin-us", str(spin_us)] if spin_us is not None else []), capture_output=True, text=True)
        s, ps = {}, {}
        for name, into in (("summary.json", s), ("plant-stats.json", ps)):
            try:
                into.update(json.loads((Path(d) / name).read_text()))
            except (OSError, ValueError):
                pass
    cpu = [s.get("cpu_time_s"), ps.get("cpu_flight_s")]
    flown = s.get("sim_time_s")
    res: dict[str, Any] = {
        f"{mode}_status": s.get("status"), f"{mode}_sim_time_s": flown,
        f"{mode}_realtime_factor": s.get("vehicle_clock_rate"),
        f"{mode}_late_fraction": s.get("late_fraction"),
        f"{mode}_setpoint_age_ms_p50": None if ps.get("setpoint_age_us_p50") is None else ps["setpoint_age_us_p50"] / 1e3,
        f"{mode}_setpoint_age_ms_p99": None if ps.get("setpoint_age_us_p99") is None else ps["setpoint_age_us_p99"] / 1e3,
        f"{mode}_cpu_s_per_sim_s": (sum(cpu) / flown) if None not in cpu and flown else None,
        f"{mode}_load_avg_1min": os.getloadavg()[0],
        f"{mode}_loop_priority": s.get("loop_priority"),
    }
    return res


def run(quick: bool = False) -> dict[str, Any]:
    n = 2_000 if quick else 20_000
    res: dict[str, Any] = {"jit": JIT_ENABLED, "cores": os.cpu_count()}
    res.update(micro(n))
    res.update({f"interpreted_{k}": v for k, v in interpreted(200 if quick else 1_000).items()})
    for k in ("plant_step_us", "companion_step_us", "attitude_step_us"):
        res[f"speedup_{k.removesuffix('_us')}"] = res[f"interpreted_{k}"] / res[k]
    res.update(signing_costs(n))
    res.update(mission_rtf(1 if quick else 3))
    res.update(sweep_wall())
    res.update(stack(realtime=False))
    if not quick:
        # the same flight, each process sleeping in select for the other (side by side)
        res.update(stack(realtime=False, spin_us=0))
        a, b = res.get("lockstep_realtime_factor"), res.get("lockstep_nospin_realtime_factor")
        res["lockstep_spin_speedup"] = a / b if a and b else None
        # the real-time flight at normal priority, then with both loops under SCHED_FIFO
        res.update(stack(realtime=True))
        res.update(stack(realtime=True, rt_priority=BENCH_RT_PRIORITY))
    return res
