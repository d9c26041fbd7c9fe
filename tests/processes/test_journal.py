"""``companion/node/journal.py``: the log.csv journal written during a flight (decimation, the
header, whole rows at every flush, a write error that stops the journal and not the flight)."""

from __future__ import annotations

import csv
from pathlib import Path

from companion.node.journal import CsvJournal

COLS = ("t_s", "location", "x", "y")


def rows(path: Path) -> list[list[str]]:
    with path.open(newline="") as f:
        return list(csv.reader(f))


def test_header_at_once_decimated_rows_in_the_log_format(tmp_path):
    path = tmp_path / "sub" / "log.csv"
    j = CsvJournal(path, COLS, every=3, flush_s=1e9)
    assert rows(path) == [list(COLS)]  # the header is on disk before any row
    for k in range(10):
        j.row(k, (k * 0.004, 2, k / 3.0, -1e-12))
    assert rows(path) == [list(COLS)] and j.rows_written == 4  # collected, not yet flushed
    j.close()
    got = rows(path)
    assert got[0] == list(COLS) and len(got) == 5
    assert [r[0] for r in got[1:]] == ["0.000000", "0.012000", "0.024000", "0.036000"]  # k = 0, 3, 6, 9
    assert all(r[1] == "2" for r in got[1:]) and got[2][2] == "1" and got[2][3] == "-1e-12"
    j.row(12, (1.0, 1, 0.0, 0.0))  # after close: nothing
    assert len(rows(path)) == 5


def test_every_row_flushed_with_a_zero_interval_and_every_clamped_to_one(tmp_path):
    path = tmp_path / "log.csv"
    j = CsvJournal(path, COLS, every=0, flush_s=0.0)
    for k in range(5):
        j.row(k, (k * 0.1, 1, 0.0, 0.0))
        assert len(rows(path)) == k + 2  # on disk after each row: what a kill -9 would leave
    assert path.read_bytes().endswith(b"\n")
    j.close()


def test_an_unwritable_path_reports_once_and_never_raises(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    errors: list[str] = []
    j = CsvJournal(blocker / "log.csv", COLS, every=1, on_error=errors.append)
    j.row(0, (0.0, 1, 0.0, 0.0))
    j.flush()
    j.close()
    assert len(errors) == 1 and "the flight goes on" in errors[0] and str(blocker / "log.csv") in errors[0]
    assert j.rows_written == 0
