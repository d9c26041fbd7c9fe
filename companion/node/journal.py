"""``log.csv`` written while the flight goes, so that a ``kill -9`` loses at most ``flush_s``.

The rows and their format are those of ``longline.records.logfile.write_log_csv`` (decimated to
``sim.log_rate_hz``: row ``k`` of the flight is written when ``k % every == 0``); the end of the
flight rewrites the file whole, with the same content plus the last row. Rows are collected and
handed to the OS every ``flush_s`` of wall time (the plant's tlog does the same) in one
unbuffered ``write`` of whole lines, so what a ``kill -9`` leaves ends at a row boundary. A
write error stops the journal, never the flight.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Sequence

FLUSH_S = 0.5


class CsvJournal:
    def __init__(self, path: Path, columns: Sequence[str], every: int, flush_s: float = FLUSH_S,
                 on_error: Callable[[str], None] | None = None):
        self.path = Path(path)
        self.every = max(1, int(every))
        self.flush_s = flush_s
        self.on_error = on_error or (lambda s: None)
        self.fmt = ",".join(["%.6f", "%d"] + ["%.9g"] * (len(columns) - 2)) + "\n"
        self.rows_written = 0
        self._pending: list[str] = []
        self._fh = None
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "wb", buffering=0)
            self._fh.write((",".join(columns) + "\n").encode())
        except OSError as e:
            self._fail(e)
        self._flushed = time.monotonic()

    def _fail(self, e: OSError) -> None:
        self._pending.clear()
        self.close()
        self.on_error(f"log journal {self.path}: {e}; the flight goes on, log.csv is written at the end")

    def row(self, k: int, values: Sequence[float]) -> None:
        """Row ``k`` of the flight (written if it is one of the decimated rows)."""
        if self._fh is None or k % self.every:
            return
        self._pending.append(self.fmt % tuple(values))
        self.rows_written += 1
        now = time.monotonic()
        if now - self._flushed >= self.flush_s:
            self._flushed = now
            self.flush()

    def flush(self) -> None:
        """Hand the collected rows to the OS (one write of whole lines)."""
        if self._fh is None or not self._pending:
            return
        data = "".join(self._pending).encode()
        self._pending.clear()
        try:
            while data:
                n = self._fh.write(data)
                data = data[n:]
        except OSError as e:
            self._fail(e)

    def close(self) -> None:
        if self._fh is not None:
            self.flush()
        if self._fh is not None:
            try:
                self._fh.close()
            except OSError:
                pass
            self._fh = None
