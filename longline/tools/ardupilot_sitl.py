"""Start and stop ArduCopter SITL (``../shared/autopilots/ardupilot``) for tests, benchmarks, compose.

``ArduCopterSitl(workdir, speedup, params={...})`` copies ``copter.parm`` and
``slung-payload.parm`` into an empty working directory, writes the extra parameters as a third
defaults file, and starts ``arducopter --model + -I0 -w --defaults ...`` in its own session
(SERIAL0 ``tcp:5760`` waits for the first client: the vehicle's clock starts when the companion
connects). ``stop()`` ends that process group by its own id. See docs/ardupilot.md.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
#: where the binary lives: $LONGLINE_ARDUPILOT_DIR, else ../shared/autopilots/ardupilot beside the repo
AP_DIR = Path(os.environ.get("LONGLINE_ARDUPILOT_DIR", REPO.parent / "shared" / "autopilots" / "ardupilot"))
HOME = "-35.363261,149.165230,584,353"
PORT = 5760  # SERIAL0 with -I0 (the SITL payload needs -I0: it connects to the fixed 5763)
#: the failsafe parameters docs/ardupilot.md recommends for a companion that flies the vehicle
RECOMMENDED_FAILSAFE = {"FS_GCS_ENABLE": 5, "GUID_TIMEOUT": 1}


def binary(ap_dir: Path = AP_DIR) -> Path | None:
    b = Path(ap_dir) / "arducopter"
    return b if b.is_file() and os.access(b, os.X_OK) else None


class ArduCopterSitl:
    def __init__(self, workdir: Path, speedup: float = 4.0, params: dict[str, float] | None = None,
                 ap_dir: Path = AP_DIR, payload: bool = True):
        self.workdir = Path(workdir)
        self.speedup = speedup
        self.params = dict(params or {})
        self.ap_dir = Path(ap_dir)
        self.payload = payload
        self.proc: subprocess.Popen | None = None
        self.log_path = self.workdir / "arducopter.log"

    def start(self) -> ArduCopterSitl:
        b = binary(self.ap_dir)
        if b is None:
            raise FileNotFoundError(f"no arducopter binary in {self.ap_dir}")
        if _port_busy(PORT):
            raise RuntimeError(f"tcp port {PORT} is in use: another SITL is running (-I0 is needed for the payload)")
        self.workdir.mkdir(parents=True, exist_ok=True)
        defaults = ["copter.parm"]
        shutil.copy(self.ap_dir / "copter.parm", self.workdir)
        if self.payload:
            shutil.copy(self.ap_dir / "slung-payload.parm", self.workdir)
            defaults.append("slung-payload.parm")
        if self.params:
            (self.workdir / "extra.parm").write_text("".join(f"{k} {v:g}\n" for k, v in self.params.items()))
            defaults.append("extra.parm")
        cmd = [str(b), "--model", "+", "--speedup", f"{self.speedup:g}", "-I0", "-w",
               "--defaults", ",".join(defaults), "--home", HOME]
        self._log = open(self.log_path, "w")  # noqa: SIM115 - closed by stop()
        self.proc = subprocess.Popen(cmd, cwd=self.workdir, stdout=self._log,
                                     stderr=subprocess.STDOUT, start_new_session=True)
        deadline = time.monotonic() + 15.0
        while not _port_busy(PORT):
            if self.proc.poll() is not None:
                raise RuntimeError(f"arducopter exited with {self.proc.returncode}: {self.log_path.read_text()[-2000:]}")
            if time.monotonic() > deadline:
                raise RuntimeError("arducopter did not open tcp 5760 within 15 s")
            time.sleep(0.05)
        return self

    def stop(self) -> None:
        p = self.proc
        if p is None:
            return
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(5)
        self.proc = None
        self._log.close()

    def dataflash(self) -> Path | None:
        logs = sorted((self.workdir / "logs").glob("*.BIN"))
        return logs[-1] if logs else None

    def __enter__(self) -> ArduCopterSitl:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def _port_busy(port: int) -> bool:
    """Something listens on 127.0.0.1:port (checked without connecting: a connect would start
    the SITL's clock and take its one waiting client slot)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return True
        return False


def slup_forces(bin_path: Path) -> list[tuple[float, int, float, float]]:
    """Dataflash ``SLUP`` rows ``(t_s, landed, tension_ratio, force_down_on_vehicle_n)``."""
    from pymavlink import DFReader

    f = DFReader.DFReader_binary(str(bin_path))
    out = []
    while True:
        m = f.recv_match(type=["SLUP"])
        if m is None:
            return out
        out.append((m.TimeUS / 1e6, int(m.Land), float(m.Tens), float(m.VFD)))


__all__ = ["AP_DIR", "HOME", "PORT", "RECOMMENDED_FAILSAFE", "ArduCopterSitl", "binary", "slup_forces"]
