"""The companion's flight record: its log rows, the journal, the summary and the files.

Rows are those of every harness (``longline.records.columns``, filled by
``longline.records.row.fill_row``, one per control step); ``log.csv`` is streamed while the
flight goes (``companion.node.journal``) and rewritten whole at its end with ``summary.json``
and ``plots.png`` (``longline.records.logfile``), as the simulator writes them.

Where (docs/companion.md "Flight folders"): with ``per_flight`` every flight gets its own folder
``OUT/<UTC start, YYYYMMDDTHHMMSSZ>-<mission name>/`` (never one of an earlier flight) and a row in
``OUT/flights.csv``; without it (one flight per process: ``--exit-when-done``, what ``longline
fly`` runs) ``OUT`` itself is the flight's folder, as the simulator's ``--out``.
"""

from __future__ import annotations

import csv
import math
import re
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from longline.base.priority import at_normal_priority
from longline.base import vec as v
from longline.records.columns import C_MT, COLUMNS, NCOL
from longline.records.logfile import write_files
from longline.records.row import fill_row
from longline.records.summary import FlightRecord, summarize
from mission.schema import Mission

_NAN3 = (math.nan, math.nan, math.nan)
#: the columns of ``OUT/flights.csv``, one row per flight (appended when its files are written)
INDEX_COLUMNS = ("started_utc", "mission", "status", "reason", "sim_time_s", "folder")


def flight_folder_name(started_unix_s: float, mission_name: str) -> str:
    """``YYYYMMDDTHHMMSSZ-<name>``: the flight's UTC start and its mission's name (characters
    other than letters, digits, ``.``, ``_``, ``-`` become ``_``)."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(started_unix_s))
    slug = re.sub(r"[^A-Za-z0-9._-]+", "_", mission_name).strip("._") or "mission"
    return f"{stamp}-{slug[:64]}"


def match_releases(mt: np.ndarray, fired_rows: list[int]) -> list[int]:
    """The row after which each release (commanded at ``fired_rows``, in order; -1: never) shows
    in the true mass ``mt`` the plant reports: the first change at or after its row not taken by
    an earlier release. Without a true mass (a real autopilot: NaN) the commanded row itself."""
    changes = [k for k in range(len(mt) - 1) if math.isfinite(mt[k]) and math.isfinite(mt[k + 1])
               and mt[k + 1] != mt[k]]
    known = bool(np.any(np.isfinite(mt)))
    taken: set[int] = set()
    out = []
    for row in fired_rows:
        if row < 0:
            out.append(-1)
            continue
        if not known:
            out.append(row)
            continue
        k = next((k for k in changes if k >= row and k not in taken), -1)
        if k >= 0:
            taken.add(k)
        out.append(k)
    return out


def companion_row(t_s: float, meas: Any, sp: Any, dg: Any, p_q: tuple, v_q: tuple, w_q: tuple,
                  m_true_kg: float, tension_n: float) -> list[float]:
    """One log row of a control step: the measurement ``meas`` the law used, its setpoint ``sp``
    and diagnostics ``dg``, the quad's reported position, velocity and body rates, the true
    mass and tension when the autopilot reports them (the SITL plant does; else NaN). What a
    companion cannot know (moments, the realistic plant's extras) is NaN; the attitude error
    is eq (30)'s e_R = ½ (R_dᵀR - RᵀR_d)^∨ of the reported attitude."""
    row = np.full(NCOL, math.nan)
    r = v.quat_to_mat(meas.quat)
    r_d = v.quat_to_mat(sp.quat_d)
    e_r = v.vee_skew_part(v.mat_t_mul(r_d, r))
    fill_row(row, t_s, dg, sp, meas.p_l, meas.v_l, p_q, v_q, meas.q, meas.quat, w_q, r, r_d, e_r, _NAN3,
             sp.thrust_n, m_true_kg, tension_n)
    return row.tolist()


class FlightRecorder:
    """Rows of the flight in progress (``rows``) and, once it ended, its summary (``result``)."""

    def __init__(self, out_dir: Path | None, on_error: Callable[[str], None], per_flight: bool = False):
        self.out_root = out_dir
        self.per_flight = per_flight and out_dir is not None
        self.out_dir = out_dir if not self.per_flight else None  # the folder of the flight in progress
        self.on_error = on_error
        self.started_unix_s = math.nan
        self._event_rows: list[int] = []  # row at which each mission event fired (-1: not yet)
        self._command_rows: list[int] = []  # rows at which release-load commands were sent
        self.rows: list[list[float]] = []
        self.result: dict | None = None  # summary.json of the latest flight
        self.written = False  # the latest flight's files are written (or there is nothing to write)
        self._journal = None  # companion.node.journal.CsvJournal of the flight in progress
        self._mission: Mission | None = None
        self._control_dt_s = math.nan
        self._record: FlightRecord | None = None

    def clear(self, mission: Mission | None = None, started_unix_s: float | None = None) -> None:
        """A flight is starting (at ``started_unix_s``, wall clock): no rows yet; with
        ``per_flight`` its folder is chosen now (created with its first row)."""
        self.rows = []
        self.result = None
        self.written = False
        self._record = None
        self.started_unix_s = time.time() if started_unix_s is None else started_unix_s
        self._event_rows = [-1] * (len(mission.events) if mission is not None else 0)
        self._command_rows = []
        if self.per_flight and mission is not None:
            name = flight_folder_name(self.started_unix_s, mission.name)
            folder, n = self.out_root / name, 1
            while folder.exists():  # never an earlier flight's folder
                n += 1
                folder = self.out_root / f"{name}-{n}"
            self.out_dir = folder

    def mark_release(self, event: int | None) -> None:
        """A release was sent now: mission event ``event`` (its index), or a command (None)."""
        row = len(self.rows) - 1
        if event is None:
            self._command_rows.append(row)
        elif 0 <= event < len(self._event_rows):
            self._event_rows[event] = row

    def open(self, mission: Mission, control_dt_s: float) -> None:
        """The flight's t = 0: its rows come every ``control_dt_s``; ``out_dir/log.csv`` is written
        as the flight goes (a killed companion leaves its log up to the last flush, 0.5 s)."""
        self.close_journal()
        self._mission = mission
        self._control_dt_s = control_dt_s
        if self.out_dir is None:
            return
        from companion.node.journal import CsvJournal

        every = max(1, int(round(1.0 / control_dt_s / mission.sim.log_rate_hz)))
        self._journal = CsvJournal(self.out_dir / "log.csv", COLUMNS, every, on_error=self.on_error)

    def add(self, row: list[float]) -> None:
        self.rows.append(row)
        if self._journal is not None:
            self._journal.row(len(self.rows) - 1, row)

    def close_journal(self) -> None:
        if self._journal is not None:
            self._journal.close()
            self._journal = None

    def summary(self, status: str, wall_time_s: float, extra: dict[str, Any]) -> dict | None:
        """The flight's ``summary.json`` (``longline.records.summary.summarize`` plus ``extra``);
        None before any row. The mass changes are found in the true mass the plant reports."""
        if not self.rows or self._mission is None:
            return None
        log = np.array(self.rows, dtype=float)
        steps = match_releases(log[:, C_MT], self._event_rows + self._command_rows)
        self._record = FlightRecord(self._mission, log, status, tuple(steps), wall_time_s)
        s = summarize(self._record)
        s.update(extra)
        return s

    def finish(self, status: str, wall_time_s: float, extra: dict[str, Any]) -> dict | None:
        """The flight ended: sum it up and write its files."""
        self.result = self.summary(status, wall_time_s, extra)
        self.write()
        return self.result

    def close(self, in_flight: bool, status: str, wall_time_s: float, extra: dict[str, Any]) -> None:
        """On exit: the flight in progress (``in_flight``), or the last one if it was not written."""
        if self.rows and (self.result is None or in_flight):
            self.result = self.summary(status, wall_time_s, extra)
            self.written = False
        if not self.written:
            self.write()

    def write(self) -> None:
        """``out_dir/log.csv``, ``summary.json``, ``plots.png`` of the latest flight (and its row
        in ``flights.csv`` with ``per_flight``)."""
        self.written = True
        if self.out_dir is None or self.result is None:
            return
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.close_journal()
        with at_normal_priority():  # ~1 s of plotting: not at the loop's real-time priority
            write_files(self._record, self.out_dir, self.result, row_rate_hz=1.0 / self._control_dt_s,
                        mission_json=False, plot_title=f"{self._mission.name} (MAVLink)")
        if self.per_flight:
            self._index_row()

    def _index_row(self) -> None:
        """Append the flight to ``OUT/flights.csv`` (header first if the file is new)."""
        path = self.out_root / "flights.csv"
        r = self.result
        row = {"started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(self.started_unix_s)),
               "mission": r.get("mission"), "status": r.get("status"), "reason": r.get("reason") or "",
               "sim_time_s": r.get("sim_time_s"), "folder": self.out_dir.name}
        try:
            new = not path.exists() or path.stat().st_size == 0
            with open(path, "a", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=INDEX_COLUMNS)
                if new:
                    w.writeheader()
                w.writerow(row)
        except OSError as e:
            self.on_error(f"cannot append to {path}: {e}")
