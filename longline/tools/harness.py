"""One process harness for the tools and the tests: start ``python -P -m longline ...`` children
(the plant, the companion, a router, a proxy, a Zenoh observer), collect their output in log
files, wait for them with bounded waits, stop them (SIGTERM, then SIGKILL), and find free
loopback ports.

Everything here is an adapter around ``subprocess``; nothing is flown in this process. Users:
``longline.tools.fuzz`` (a plant process per campaign), ``tests/conftest.py`` (fixtures) and the
process tests. A child gets ``MAVLINK20=1`` (pymavlink speaks MAVLink 1 without it) and
``PYTHONUNBUFFERED=1`` (its log is readable while it runs). ``-P``: the child does not put its
working directory on ``sys.path``, so it runs the installed package wherever it is started.
"""

from __future__ import annotations

import json
import os
import signal as _signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

PY = sys.executable
#: the environment of every child (the caller's, plus MAVLink 2 and unbuffered output)
ENV: dict[str, str] = dict(os.environ, MAVLINK20="1", PYTHONUNBUFFERED="1")


# --------------------------------------------------------------------------- ports and names

def free_udp_port() -> int:
    """A loopback UDP port nothing is bound to right now (the kernel's pick)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_tcp_port() -> int:
    """A loopback TCP port nothing is bound to right now (the kernel's pick)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def vehicle_name(label: str) -> str:
    """A vehicle name no other run on the machine uses (Zenoh peers discover each other)."""
    return f"t-{label.replace('[', '-').replace(']', '')}-{uuid.uuid4().hex[:8]}"


# --------------------------------------------------------------------------- commands and waits

def longline_cmd(*args: str) -> list[str]:
    """The argv of ``longline ARGS`` as a child of this interpreter."""
    return [PY, "-P", "-m", "longline", *args]


def run_longline(*args: str, timeout: float = 60.0, env: Mapping[str, str] | None = None,
                 cwd: Path | str | None = None) -> subprocess.CompletedProcess:
    """``longline ARGS`` in its own process, to the end; its output captured as text."""
    return subprocess.run(longline_cmd(*args), capture_output=True, text=True, env=dict(env or ENV), cwd=cwd,
                          timeout=timeout)


def detail(proc: subprocess.CompletedProcess) -> str:
    """Exit code and the ends of stdout and stderr of a finished child (for assertion messages)."""
    return f"exit {proc.returncode}\nstdout:\n{proc.stdout[-3000:]}\nstderr:\n{proc.stderr[-3000:]}"


def wait_until(pred: Callable[[], Any], timeout: float, what: str, diag: Callable[[], str] = lambda: "",
               period: float = 0.05) -> Any:
    """The first true value of ``pred()``, polled every ``period`` s; AssertionError naming
    ``what`` (and ``diag()``) after ``timeout`` s."""
    t_end = time.monotonic() + timeout
    while True:
        x = pred()
        if x:
            return x
        if time.monotonic() >= t_end:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}\n{diag()}")
        time.sleep(period)


def tail(path: Path, n: int = 3000) -> str:
    """The last ``n`` characters of a log file (or a note that it is missing)."""
    try:
        return Path(path).read_text(errors="replace")[-n:]
    except FileNotFoundError:
        return f"({path} missing)"


def proc_state(p: subprocess.Popen) -> str:
    """``pid``, exit code or the kernel's state of a child (R running, S sleeping, T stopped)."""
    if p.poll() is not None:
        return f"[pid {p.pid} exited {p.returncode}]"
    try:
        state = next(ln for ln in Path(f"/proc/{p.pid}/status").read_text().splitlines() if ln.startswith("State:"))
        return f"[pid {p.pid} {state.split(':', 1)[1].strip()}, wchan {Path(f'/proc/{p.pid}/wchan').read_text()}]"
    except (OSError, StopIteration):
        return f"[pid {p.pid}]"


# --------------------------------------------------------------------------- processes


def _default_sigint() -> None:
    """In a child, before exec: SIGINT back to its default disposition."""
    _signal.signal(_signal.SIGINT, _signal.SIG_DFL)


class Proc:
    """A child process with its output (stdout and stderr) in a log file."""

    def __init__(self, name: str, args: Sequence[str], log: Path, stdin: bool = False,
                 env: Mapping[str, str] | None = None, cwd: Path | str | None = None):
        self.name, self.log = name, Path(log)
        self._fh = open(self.log, "w")
        self.spawned_wall = time.time()
        self.spawned = time.monotonic()
        # SIGINT at its default in the child (a Ctrl-C stops it): a harness started in the
        # background of a non-interactive shell inherits SIGINT ignored, and a child Python then
        # never raises KeyboardInterrupt, so the tests that stop a process with SIGINT would hang
        self.p = subprocess.Popen(list(args), stdout=self._fh, stderr=subprocess.STDOUT, env=dict(env or ENV),
                                  cwd=cwd, stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
                                  preexec_fn=_default_sigint)

    @classmethod
    def longline(cls, name: str, args: Sequence[str], log: Path, **kw: Any) -> "Proc":
        """``longline ARGS`` as a child."""
        return cls(name, longline_cmd(*args), log, **kw)

    @property
    def proc(self) -> subprocess.Popen:
        return self.p

    def text(self) -> str:
        try:
            return self.log.read_text(errors="replace")
        except OSError:
            return ""

    def alive(self) -> bool:
        return self.p.poll() is None

    def signal(self, sig: int) -> None:
        if self.alive():
            self.p.send_signal(sig)

    def kill9(self, timeout: float = 10.0) -> None:
        """SIGKILL, and reap it."""
        if self.alive():
            self.p.send_signal(_signal.SIGKILL)
        self.p.wait(timeout)

    def wait(self, timeout: float) -> int:
        return self.p.wait(timeout)

    def stop(self, timeout: float = 10.0, sig: int = _signal.SIGTERM) -> int | None:
        """Close its stdin, send ``sig``, wait ``timeout`` s, then SIGKILL; its exit code."""
        if self.p.stdin is not None and not self.p.stdin.closed:
            try:
                self.p.stdin.close()
            except OSError:
                pass
        if self.alive():
            self.p.send_signal(sig)
            try:
                self.p.wait(timeout)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(5)
        if not self._fh.closed:
            self._fh.close()
        return self.p.returncode


#: a plant on a port of the kernel's pick is started this often at most (a fresh port each time)
PLANT_PORT_TRIES = 3
#: how long a starting plant may take to bind and serve (a cold compile cache: a minute or more) [s]
PLANT_START_S = 180.0


class PlantProcess(Proc):
    """``longline plant`` on a free (or given) loopback UDP port, with ``--stats`` (and a
    ``--tlog``): ``stats()`` reads its JSON counters once it has stopped."""

    def __init__(self, workdir: Path, clock: str = "realtime", extra: Sequence[str] = (), port: int | None = None,
                 tlog: bool = True, env: Mapping[str, str] | None = None):
        for _ in range(PLANT_PORT_TRIES):
            self._spawn(Path(workdir), clock, extra, port or free_udp_port(), tlog, env)
            if port is not None or not self._lost_its_port():
                return
        # the last try stands: its log says why it exited

    def _spawn(self, workdir: Path, clock: str, extra: Sequence[str], port: int, tlog: bool,
               env: Mapping[str, str] | None) -> None:
        self.port = port
        self.url = f"udpin://127.0.0.1:{port}"
        self.tlog = workdir / f"plant-{port}.tlog" if tlog else None
        self.stats_path = workdir / f"plant-{port}.json"
        args = ["plant", "--mavlink", self.url, "--clock", clock, *(["--tlog", str(self.tlog)] if tlog else []),
                "--stats", str(self.stats_path), *(extra or ())]
        super().__init__("plant", longline_cmd(*args), workdir / f"plant-{port}.log", env=env)

    def _lost_its_port(self) -> bool:
        """Whether it exited because another process bound its port between the kernel's pick and
        the plant's bind (every client's ``udpout`` takes an ephemeral port too). Waits until it
        serves or exits, at most ``PLANT_START_S``."""
        t_end = time.monotonic() + PLANT_START_S
        while self.alive() and "[plant] serving" not in self.text() and time.monotonic() < t_end:
            time.sleep(0.05)
        if self.alive() or "Address already in use" not in self.text():
            return False
        self.stop()
        return True

    @property
    def stderr_path(self) -> Path:
        return self.log

    @property
    def log_path(self) -> Path:
        return self.log

    def stop(self, sig: int = _signal.SIGTERM, timeout: float = 10.0) -> int | None:  # type: ignore[override]
        return super().stop(timeout, sig)

    def stats(self) -> dict:
        """Its ``--stats`` JSON (raises if it was not written)."""
        return json.loads(self.stats_path.read_text())

    def stats_or_none(self) -> dict | None:
        try:
            return self.stats()
        except (OSError, ValueError):
            return None

    def log_text(self) -> str:
        return self.text()

    def handler_errors(self) -> list[str]:
        """Exceptions the plant's catch-all turned into ``rx_bad`` (each one is a bug)."""
        return [ln for ln in self.log_text().splitlines() if "error handling" in ln or "Traceback" in ln]


def start_router(workdir: Path, endpoint: str | None = None, config: Path | None = None, name: str = "router",
                 timeout: float = 60.0, env: Mapping[str, str] | None = None) -> Proc:
    """``longline router`` listening on ``endpoint`` (default a free loopback TCP port), once it
    says it listens; AssertionError if it exits or stays silent for ``timeout`` s."""
    endpoint = endpoint or f"tcp/127.0.0.1:{free_tcp_port()}"
    args = ["router", *(["--zenoh-config", str(config)] if config is not None else []), "--listen", endpoint]
    r = Proc.longline(name, args, Path(workdir) / f"{name}-{endpoint.rsplit(':', 1)[-1]}.log", env=env)
    r.endpoint = endpoint  # type: ignore[attr-defined]
    wait_until(lambda: "zenoh router listening" in r.text() or not r.alive(), timeout, "the router", r.text)
    if not r.alive():
        raise AssertionError(f"the router exited {r.p.returncode}:\n{r.text()}")
    return r


def connect_plant(port: int, timeout: float = 60.0, sysid: int = 255, compid: int = 190):
    """A pymavlink client (MAVLink 2) that has seen the plant's autopilot heartbeat."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=compid)
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if hb is not None and hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1:
            m.target_system, m.target_component = 1, 1
            return m
    m.close()
    raise TimeoutError(f"no heartbeat from the plant on port {port}")


# --------------------------------------------------------------------------- a Zenoh observer

#: A Zenoh subscriber in its own process, with the companion's own Zenoh configuration
#: (``longline.base.zenoh_config.zenoh_config``: peer mode, or a client of ENDPOINT): records
#: every telemetry/state and telemetry/event sample of one vehicle as a JSON line with its arrival
#: time (CLOCK_MONOTONIC, comparable across processes), writes PATH.ready once the vehicle's
#: liveliness token has answered (so its subscriptions are known to the companion), and exits when
#: its stdin is closed or after DURATION_S.
OBSERVER = r"""
import json, sys, threading, time
import zenoh
from longline.base.zenoh_config import zenoh_config
vehicle, path, duration, endpoint = sys.argv[1], sys.argv[2], float(sys.argv[3]), sys.argv[4]
lock = threading.Lock()
fh = open(path, "w", buffering=1)
def recorder(kind):
    def cb(sample):
        line = json.dumps({"kind": kind, "rx": time.monotonic(), "data": json.loads(sample.payload.to_string())})
        with lock:
            fh.write(line + "\n")
    return cb
stop = threading.Event()
def wait_stdin():
    sys.stdin.read()
    stop.set()
threading.Thread(target=wait_stdin, daemon=True).start()
with zenoh.open(zenoh_config(None if endpoint == "peer" else endpoint, None)) as s:
    subs = [s.declare_subscriber(f"longline/{vehicle}/telemetry/state", recorder("state")),
            s.declare_subscriber(f"longline/{vehicle}/telemetry/event", recorder("event"))]
    t_end = time.monotonic() + duration
    found = False
    while not found and not stop.is_set() and time.monotonic() < t_end:
        found = any(r.ok is not None for r in s.liveliness().get(f"longline/{vehicle}/alive", timeout=0.5))
        if not found:
            time.sleep(0.1)
    if found:
        open(path + ".ready", "w").close()
        stop.wait(max(0.0, t_end - time.monotonic()))
    for sub in subs:
        sub.undeclare()
with lock:
    fh.close()
sys.exit(0 if found else 3)
"""


class Observer(Proc):
    """The Zenoh subscriber process (``OBSERVER``); ``poll()`` reads what it recorded so far.
    Each state and event carries ``rx``, its arrival time (monotonic)."""

    def __init__(self, vehicle: str, workdir: Path, endpoint: str | None = None, duration_s: float = 240.0):
        self.path = Path(workdir) / f"observer-{vehicle}.jsonl"
        super().__init__("observer", [PY, "-P", "-c", OBSERVER, vehicle, str(self.path), str(duration_s),
                                      endpoint or "peer"], Path(workdir) / f"observer-{vehicle}.log", stdin=True)
        self.states: list[dict] = []
        self.events: list[dict] = []
        self._off = 0
        self._partial = b""

    def wait_ready(self, timeout: float = 180.0) -> None:  # a stale compile cache: a minute or more
        ready = Path(str(self.path) + ".ready")
        wait_until(lambda: ready.exists() or not self.alive(), timeout, "the observer to find the companion",
                   lambda: tail(self.log))
        assert ready.exists(), f"observer gave up:\n{tail(self.log)}"

    def poll(self) -> None:
        try:
            with open(self.path, "rb") as fh:
                fh.seek(self._off)
                data = fh.read()
        except FileNotFoundError:
            return
        self._off += len(data)
        lines = (self._partial + data).split(b"\n")
        self._partial = lines.pop()
        for ln in lines:
            if ln.strip():
                rec = json.loads(ln)
                d = dict(rec["data"], rx=rec["rx"])
                (self.states if rec["kind"] == "state" else self.events).append(d)

    def texts(self) -> list[str]:
        self.poll()
        return [str(e.get("text")) for e in self.events]

    event_texts = texts

    def has_event(self, text: str) -> bool:
        return any(text in t for t in self.texts())

    def event(self, text: str) -> dict | None:
        """The first event whose text contains ``text``."""
        self.poll()
        return next((e for e in self.events if text in str(e.get("text"))), None)

    def last_state(self) -> dict | None:
        self.poll()
        return self.states[-1] if self.states else None


# --------------------------------------------------------------------------- one flight's processes

class Rig:
    """The processes of one flight (a plant on its own port, companions, observers, clients);
    ``close()`` stops every one of them, newest first, the plant last."""

    def __init__(self, workdir: Path, vehicle: str):
        self.tmp, self.vehicle = Path(workdir), vehicle
        self.port = free_udp_port()
        self.plant: PlantProcess | None = None
        self.procs: list[Proc] = []

    def start_plant(self, mission: Path, clock: str = "lockstep", load_mass_kg: float | None = None,
                    modes: Mapping[str, float] | None = None) -> PlantProcess:
        """The plant configured as ``longline fly`` configures it for ``mission``; ``modes``
        replaces its autopilot's mode parameters (e.g. ``failsafe_hold_s``)."""
        from companion.node.main import plant_config_for
        from mission.schema import load_mission

        data = plant_config_for(load_mission(mission))
        if load_mass_kg is not None:
            data["vehicle"]["load_mass_kg"] = load_mass_kg
        if modes is not None:
            data["modes"] = dict(modes)
        cfg = self.tmp / f"plant-config-{self.port}.json"
        cfg.write_text(json.dumps(data))
        self.plant = PlantProcess(self.tmp, clock, ["--config", str(cfg)])
        self.port = self.plant.port  # a fresh one if the first was taken before the plant bound it
        return self.plant

    def start(self, name: str, longline_args: Sequence[str]) -> Proc:
        """``longline ARGS`` as a child named ``name`` (its log ``NAME-VEHICLE.log``)."""
        p = Proc.longline(name, longline_args, self.tmp / f"{name}-{self.vehicle}.log")
        self.procs.append(p)
        return p

    start_proc = start

    def start_companion(self, *extra: str, name: str = "companion") -> Proc:
        """``longline companion`` on the plant's link as this rig's vehicle."""
        return self.start(name, ["companion", "--mavlink", f"udpout://127.0.0.1:{self.port}",
                                 "--vehicle", self.vehicle, *extra])

    def start_observer(self, endpoint: str | None = None) -> Observer:
        o = Observer(self.vehicle, self.tmp, endpoint)
        self.procs.append(o)
        return o

    def diag(self) -> str:
        parts = [f"--- {p.name} {proc_state(p.p)} ({p.log.name}):\n{tail(p.log)}" for p in self.procs]
        if self.plant is not None:
            parts.append(f"--- plant {proc_state(self.plant.p)}:\n{tail(self.plant.log)}")
        return "\n".join(parts)

    def plant_log(self) -> str:
        return self.plant.log_text() if self.plant is not None else ""

    def close(self) -> None:
        for p in reversed(self.procs):
            p.stop()
        if self.plant is not None:
            self.plant.stop()


class TelemetryWatcher:
    """Telemetry of one vehicle as a Zenoh session receives it: ``telemetry/state`` samples and
    ``telemetry/event`` events (docs/zenoh.md), kept in order; the session stays the caller's."""

    def __init__(self, session: Any, vehicle: str):
        self.states: list[dict] = []
        self.events: list[dict] = []
        self._lock = threading.Lock()

        def rec(into: list):
            def cb(sample):
                d = json.loads(sample.payload.to_string())
                with self._lock:
                    into.append(d)
            return cb

        self.subs = [session.declare_subscriber(f"longline/{vehicle}/telemetry/state", rec(self.states)),
                     session.declare_subscriber(f"longline/{vehicle}/telemetry/event", rec(self.events))]

    def last(self) -> dict | None:
        with self._lock:
            return self.states[-1] if self.states else None

    def texts(self) -> list[str]:
        with self._lock:
            return [str(e.get("text")) for e in self.events]

    def close(self) -> None:
        for s in self.subs:
            s.undeclare()
