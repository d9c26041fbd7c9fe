"""The fuzz campaigns against real processes on loopback UDP (docs/fuzzing.md):
:func:`fuzz_plant` (a plant child process; after every chunk the probe checks that the vehicle
answers, and with ``invalid_only`` that its state is unchanged) and :func:`fuzz_companion` (a
real plant process, and a companion, link and state machine, in this process on its own loop)."""

from __future__ import annotations

import socket
import tempfile
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

from longline.tools.fuzz.framing import companion_datagram, plant_datagram
from longline.tools.fuzz.generators import M, RandomDraw
from longline.tools.fuzz.targets import PlantProbe, PlantProcess, wait_for_vehicle

@dataclass
class FuzzReport:
    target: str
    frames: int
    seed: int
    invalid_only: bool
    seconds: float = 0.0
    kinds: dict[str, int] = field(default_factory=dict)
    crashes: int = 0
    crash_details: list[str] = field(default_factory=list)
    counters: dict[str, Any] = field(default_factory=dict)
    checks: int = 0  # answered-checks made during the run
    checks_failed: int = 0
    still_answers: bool = False
    state_unchanged: bool | None = None  # invalid_only runs
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return (self.crashes == 0 and self.still_answers and self.checks_failed == 0
                and self.state_unchanged is not False)

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "ok": self.ok}


def _kind_group(k: str) -> str:
    return k.split(":")[0] + (":" + k.split(":")[1] if k.startswith(("damaged", "junk")) else "")


def fuzz_plant(frames: int, seed: int = 1, invalid_only: bool = False, chunk: int = 200,
               progress: Callable[[int], None] | None = None, workdir: Path | None = None,
               clock: str = "realtime") -> FuzzReport:
    """Send ``frames`` fuzzed datagrams to a fresh plant process and report (see module doc)."""
    rep = FuzzReport("plant", frames, seed, invalid_only)
    tmp = tempfile.TemporaryDirectory(prefix="longline-fuzz-") if workdir is None else None
    wd = Path(tmp.name) if tmp else workdir
    plant = PlantProcess(wd, clock)
    probe = PlantProbe(plant.port)
    fz = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fz.bind(("127.0.0.1", 0))
    fz.setblocking(False)
    d = RandomDraw(seed)
    try:
        if not wait_for_vehicle(probe, plant):
            rep.notes.append(f"the plant did not come up:\n{plant.log_text()[-2000:]}")
            return rep
        before = probe.snapshot() if invalid_only else None
        t0 = time.perf_counter()
        sent = 0
        while sent < frames and plant.alive():
            n = min(chunk, frames - sent)
            for _ in range(n):
                kind, b = plant_datagram(d, invalid_only)
                g = _kind_group(kind)
                rep.kinds[g] = rep.kinds.get(g, 0) + 1
                fz.sendto(b, probe.dest)
            sent += n
            _drain(fz)
            rep.checks += 1
            if not probe.barrier():
                rep.checks_failed += 1
            if progress:
                progress(n)
        rep.seconds = round(time.perf_counter() - t0, 2)
        if plant.alive():
            hb = probe.request(M.MAVLINK_MSG_ID_HEARTBEAT, lambda m: m.get_srcComponent() == 1, 10.0)
            rep.still_answers = hb is not None and probe.barrier()
        if invalid_only and rep.still_answers:
            after = probe.snapshot()
            rep.state_unchanged = after == before and probe.offboard_refused()
            if not rep.state_unchanged:
                rep.notes.append(f"state before {before}\nstate after  {after}")
    finally:
        fz.close()
        probe.close()
        alive = plant.alive()
        code = plant.stop()
        if not alive:
            rep.crashes += 1
            rep.crash_details.append(f"plant exited with {code}:\n{plant.log_text()[-3000:]}")
        errs = plant.handler_errors()
        rep.crashes += len(errs)
        rep.crash_details += errs[:20]
        st = plant.stats() or {}
        rep.counters = {k: st.get(k) for k in ("rx_frames", "rx_bad", "rx_unknown", "rx_rejected", "rx_setpoints",
                                                "tx_frames", "realtime_overruns")}
        rep.counters["final"] = st.get("final")
        if tmp:
            tmp.cleanup()
    return rep


def _drain(sock: socket.socket) -> None:
    while True:
        try:
            sock.recv(65535)
        except (BlockingIOError, InterruptedError, OSError):
            return


#: a datagram that completes (as BAD_DATA) any partial frame left in a stream parser: pymavlink's
#: UDP link parses datagrams as one byte stream, so a truncated frame swallows what comes next
FILLER = b"\0" * 300


def fuzz_companion(frames: int, seed: int = 1, chunk: int = 100, progress: Callable[[int], None] | None = None,
                   workdir: Path | None = None, mission_path: Path | None = None) -> FuzzReport:
    """Fuzz a companion (its MAVLink link and state machine, in this process, on its own loop)
    while it is connected to a real plant process; then check it still follows the plant."""
    from companion.node.flight import Companion, Request
    from companion.node.main import warm_up
    from companion.node.mavlink_link import MavlinkLink
    from longline.base import frames as fr
    from mission.examples import EXAMPLES
    from mission.schema import load_mission

    rep = FuzzReport("companion", frames, seed, False)
    tmp = tempfile.TemporaryDirectory(prefix="longline-fuzz-") if workdir is None else None
    wd = Path(tmp.name) if tmp else workdir
    warm_up()
    mission = load_mission(mission_path or EXAMPLES / "paper-mass.yaml")
    plant = PlantProcess(wd, "realtime")
    probe = PlantProbe(plant.port)
    logs: list[str] = []
    link = MavlinkLink(f"udpout://127.0.0.1:{plant.port}")
    comp = Companion(link, "fuzz", log=logs.append)
    comp.requests.put(Request("mission", mission))
    barrier = {"n": 0, "seen": 0}

    def hook(_conn: Any, m: Any) -> None:
        if m.get_type() == "NAMED_VALUE_FLOAT" and m.get_srcSystem() == 77 and m.name == "FZBARRIER":
            barrier["seen"] = max(barrier["seen"], int(m.value))

    link.conn.message_hooks.append(hook)
    fz = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fz.bind(("127.0.0.1", 0))
    enc = M.MAVLink(None, srcSystem=77, srcComponent=77)
    d = RandomDraw(seed)

    def step(timeout: float = 0.005) -> None:
        try:
            comp.step(timeout)
        except Exception:  # noqa: BLE001 - what the fuzz is looking for; counted, the loop goes on
            rep.crashes += 1
            if len(rep.crash_details) < 20:
                rep.crash_details.append(traceback.format_exc())

    def run_until(pred: Callable[[], bool], timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            step()
            if pred():
                return True
        return pred()

    def status() -> str | None:
        r = Request("cmd", ("status", {}))
        comp.requests.put(r)
        if not run_until(lambda: not r.done.empty(), 5.0):
            return None
        ok, msg = r.done.get()
        return msg if ok else None

    try:
        if not wait_for_vehicle(probe, plant):
            rep.notes.append(f"the plant did not come up:\n{plant.log_text()[-2000:]}")
            return rep
        ready = run_until(lambda: comp.phase == "idle" and comp.max_thrust_n is not None and comp.mission is not None
                          and link.view.sensors_ok and link.view.p_l is not None, 60.0)
        if not ready:
            rep.notes.append(f"the companion did not get ready: phase {comp.phase}; log {logs[-10:]}")
            return rep
        local = link.conn.port.getsockname()
        t0 = time.perf_counter()
        sent = 0
        while sent < frames:
            n = min(chunk, frames - sent)
            batch = [companion_datagram(d) for _ in range(n)]  # made first: then sent back to back
            for kind, b in batch:
                g = _kind_group(kind) if not kind.startswith("frame") else "frame"
                rep.kinds[g] = rep.kinds.get(g, 0) + 1
                fz.sendto(b, local)
            sent += n
            barrier["n"] += 1
            fz.sendto(FILLER, local)  # completes a partial frame the fuzz left in pymavlink's stream parser
            fz.sendto(enc.named_value_float_encode(0, b"FZBARRIER", float(barrier["n"])).pack(enc), local)
            rep.checks += 1
            if not run_until(lambda: barrier["seen"] >= barrier["n"], 10.0):
                rep.checks_failed += 1
            if progress:
                progress(n)
        rep.seconds = round(time.perf_counter() - t0, 2)
        # the plant's telemetry puts the view back: disarmed, POSCTL, on the stand
        truth = probe.request(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
        p_truth = None if truth is None else fr.world_from_ned((truth.x, truth.y, truth.z))
        view = link.view
        back = run_until(lambda: view.custom_mode == 3 << 16 and not view.armed and view.p_q == p_truth
                         and time.monotonic() - view.heartbeat_wall < 1.5, 10.0)
        st = status()
        rep.still_answers = bool(back and st is not None and st.startswith("phase=idle") and plant.alive()
                                 and probe.barrier())
        if not rep.still_answers:
            rep.notes.append(f"after the fuzz: back={back} status={st!r} phase={comp.phase} plant alive "
                             f"{plant.alive()}")
        rep.notes.append(f"status after the fuzz: {st}")
    finally:
        rep.counters = {"rx_bad": link.rx_bad, "rx_unknown": getattr(link, "rx_unknown", None),
                        "rx_rejected": getattr(link, "rx_rejected", None),
                        "rx_messages": getattr(link.conn, "mav_count", None), "phase": comp.phase}
        fz.close()
        link.close()
        probe.close()
        alive = plant.alive()
        code = plant.stop()
        if not alive:
            rep.notes.append(f"plant exited with {code}")
        if tmp:
            tmp.cleanup()
    return rep
