"""The README's live recipe ("Fly the live stack in three terminals"), run from README.md itself
(issue 16, item 9): the commands are read from the section's three ``bash`` blocks, in order,
and run as real processes.

Terminals 1 and 2 (router, plant, companion, monitor) run in the background for the whole
flight; terminal 3's commands (upload, start, release, land, status) must each exit 0. A
comment line of terminal 3 (``# once terminal 1 shows "..."``, ``# once the monitor shows
location N ...`` / ``phase P``, ``# a few seconds later``) is the wait a person would do; the test
waits for the same thing (the companion's log, a Zenoh observer's samples). Substituted so
that the test cannot meet other runs on the machine: the ports 14540 and 7447 by free ones,
``vehicle1`` by a name of this test, ``longline`` by this interpreter's ``python -P -m
longline``; the working directory is a temporary one with ``mission`` linked to the clone's.
At the end the monitor is stopped with Ctrl-C (SIGINT): it must exit 0 with its recording,
and the flight's ``summary.json`` must say what happened (landed early on command).
"""

from __future__ import annotations

import csv
import json
import re
import shlex
import signal
import time
from pathlib import Path

import pytest

from longline.tools.harness import (Observer, Proc, free_tcp_port, free_udp_port, longline_cmd, tail,
                                    vehicle_name, wait_until)

ROOT = Path(__file__).resolve().parents[2]
SECTION = "## Fly the live stack in three terminals"

pytestmark = pytest.mark.slow  # flies processes


def readme_blocks(section: str) -> list[list[str]]:
    """The lines of each ```bash block of ``section`` in README.md (up to the next ``## ``)."""
    text = (ROOT / "README.md").read_text()
    assert section in text, f"README.md has no section {section!r}"
    body = text.split(section, 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```bash\n(.*?)```", body, flags=re.S)
    return [[ln.strip() for ln in b.splitlines() if ln.strip()] for b in blocks]


def test_readme_names_the_ports_and_the_vehicle():
    blocks = readme_blocks(SECTION)
    assert len(blocks) == 3, blocks
    flat = "\n".join(sum(blocks, []))
    for word in ("router", "plant", "companion", "monitor", "mission upload", "cmd start", "cmd release-load",
                 "cmd land", "14540", "7447", "vehicle1"):
        assert word in flat, word


def test_readme_live_recipe(tmp_path):
    blocks = readme_blocks(SECTION)
    udp, tcp, vehicle = free_udp_port(), free_tcp_port(), vehicle_name("readme")
    (tmp_path / "mission").symlink_to(ROOT / "mission")

    def argv(line: str) -> list[str]:
        line = line.replace("14540", str(udp)).replace("7447", str(tcp)).replace("vehicle1", vehicle)
        words = shlex.split(line.rstrip("&").strip())
        assert words[0] == "longline", line
        return longline_cmd(*words[1:])

    procs: list[Proc] = []
    obs: Observer | None = None
    log: list[str] = []
    try:
        for term, block in enumerate(blocks[:2], 1):
            for line in block:
                if line.startswith("#"):
                    continue
                name = shlex.split(line)[1]
                p = Proc(name, argv(line), tmp_path / f"{name}.log", cwd=tmp_path)
                procs.append(p)
                log.append(f"terminal {term}: started {line}")
                if name == "router":
                    wait_until(lambda: "zenoh router listening" in p.text() or not p.alive(), 120, "the router",
                               p.text)
        by_name = {p.name: p for p in procs}
        comp = by_name["companion"]

        def diag() -> str:
            return "\n".join(log) + "\n" + "\n".join(f"--- {p.name}:\n{tail(p.log)}" for p in procs)

        obs = Observer(vehicle, tmp_path, f"tcp/127.0.0.1:{tcp}", duration_s=1800)
        obs.wait_ready(900)

        def last(key: str):
            s = obs.last_state()
            return None if s is None else s.get(key)

        for line in blocks[2]:
            if line.startswith("#"):
                m_text, m_loc, m_phase = (re.search(r'shows "([^"]+)"', line), re.search(r"location (\d+)", line),
                                          re.search(r"phase (\w[\w-]*)", line))
                if m_text:
                    wait_until(lambda: m_text.group(1) in comp.text(), 900, m_text.group(1), diag, period=0.5)
                elif m_loc:
                    wait_until(lambda: last("location") == int(m_loc.group(1)), 900, line, diag, period=0.1)
                elif m_phase:
                    wait_until(lambda: last("phase") == m_phase.group(1), 900, line, diag, period=0.2)
                elif "seconds later" in line:
                    time.sleep(3.0)
                log.append(f"terminal 3: waited: {line}")
                continue
            p = Proc("cmd", argv(line), tmp_path / "cmd.log", cwd=tmp_path)
            rc = p.wait(900)
            log.append(f"terminal 3: {line} -> exit {rc}: {p.text().strip()[-300:]}")
            assert rc == 0, f"{line}: exit {rc}\n{p.text()}\n{diag()}"
        print("\n" + "\n".join(log))

        mon = by_name["monitor"]
        mon.signal(signal.SIGINT)
        assert mon.wait(60) == 0, tail(mon.log)
        record = next(a for a in re.findall(r"--record (\S+)", " ".join(blocks[1])))
        with open(tmp_path / record, newline="") as fh:
            rows = list(csv.DictReader(fh))
        phases = {r["phase"] for r in rows}
        assert {"flying", "landing"} <= phases, phases
        summaries = sorted((tmp_path / "runs" / "live").rglob("summary.json"))
        assert summaries, diag()
        s = json.loads(summaries[-1].read_text())
        print(f"summary: status {s['status']}, final location {s.get('final_location')}, mass events "
              f"{s.get('mass_event_times_s')}, monitor rows {len(rows)}")
        assert s["status"] == "landed-early", s
    finally:
        if obs is not None:
            obs.stop()
        for p in reversed(procs):
            p.stop()
