"""Does the web monitor slow the companion? ``python -m longline.tools.webmonitor.bench``

Flies the same real-time flight (plant ``--clock realtime``, companion ``--exit-when-done``,
both clients of a ``longline router``) once per watcher, ``--runs`` rounds alternating: without
a web monitor (``none``), with the web monitor alone (``monitor``: a subscriber, no page), and
with a web monitor process plus a headless Chromium page on it (``page``: Debian's chromium
and chromium-driver, selenium). Monitor and browser run at ``--nice``, or the browser under
``SCHED_IDLE`` with ``--browser-idle`` (in the field the browser runs on the ground station,
not on the companion's cores; here it shares them). Prints the companion's own counters from its
``summary.json``: ``deadline_misses`` of ``control_periods``. A number to compare side by
side on one machine, never asserted (docs/webmonitor.md, "Cost").
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
from pathlib import Path

from longline.base.priority import BACKGROUND_NICE
from longline.tools.harness import PlantProcess, Proc, free_tcp_port, start_router, wait_until

ROOT = Path(__file__).resolve().parents[3]


def browser_binary(work: Path, nice: int, idle: bool = False) -> str:
    """Debian's chromium, started by a wrapper script ``nice``-r when ``nice`` > 0, or under
    ``SCHED_IDLE`` (``chrt --idle 0``: a core only when nothing else wants it) with ``idle``
    (chromedriver launches whatever ``binary_location`` names; the renderers inherit it)."""
    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    if not nice and not idle:
        return chromium
    wrapper = work / "chromium-low"
    prefix = "chrt --idle 0" if idle else f"nice -n {int(nice)}"
    wrapper.write_text(f'#!/bin/sh\nexec {prefix} {chromium} "$@"\n')
    wrapper.chmod(0o755)
    return str(wrapper)


def tree_cpu_s(roots: list[int]) -> float:
    """CPU time [s] (user + system) used so far by these processes and all their descendants
    alive now (``/proc``; chromium's renderers are children of chromedriver)."""
    tick = os.sysconf("SC_CLK_TCK")
    stats: dict[int, tuple[int, float]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                f = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            stats[int(d.name)] = (int(f[1]), (int(f[11]) + int(f[12])) / tick)
    keep, grew = set(roots) & set(stats), True
    while grew:
        new = {pid for pid, (ppid, _) in stats.items() if ppid in keep and pid not in keep}
        keep |= new
        grew = bool(new)
    return sum(stats[pid][1] for pid in keep)


#: what runs beside the flight: nothing, the web monitor alone (a Zenoh subscriber of the state
#: that serves no page), the monitor with a headless Chromium page on it
WATCHERS = ("none", "monitor", "page")


def fly(work: Path, mission: Path, watcher: str, tag: str, nice: int = BACKGROUND_NICE,
        browser_idle: bool = False, rt_priority: int = 0) -> dict:
    from companion.node.main import plant_config_for
    from mission.schema import load_mission

    work.mkdir(parents=True, exist_ok=True)
    router = start_router(work, name=f"router-{tag}")
    ep = router.endpoint  # type: ignore[attr-defined]
    cfg = work / "plant.json"
    cfg.write_text(json.dumps(plant_config_for(load_mission(mission))))
    rt = ["--rt-priority", str(rt_priority)] if rt_priority else []
    plant = PlantProcess(work, "realtime", ["--config", str(cfg), *rt])
    procs: list[Proc] = []
    driver = None
    try:
        if watcher != "none":
            port = free_tcp_port()
            web = Proc.longline("webmonitor", ["monitor", "--web", "--zenoh", ep, "--port", str(port),
                                               "--vehicle", f"bench-{tag}", "--nice", str(nice)], work / "web.log")
            procs.append(web)
            wait_until(lambda: "serving http" in web.text(), 60, "the web monitor", web.text)
        if watcher == "page":
            from selenium import webdriver
            from selenium.webdriver.chrome.service import Service

            opts = webdriver.ChromeOptions()
            opts.binary_location = browser_binary(work, nice, browser_idle)
            for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"):
                opts.add_argument(a)
            driver = webdriver.Chrome(service=Service(shutil.which("chromedriver") or "/usr/bin/chromedriver"),
                                      options=opts)
            driver.get(f"http://127.0.0.1:{port}/")
        out = work / "out"
        comp = Proc.longline("companion", ["companion", "--mavlink", f"udpout://127.0.0.1:{plant.port}",
                                           "--vehicle", f"bench-{tag}", "--zenoh", ep, "--mission", str(mission),
                                           "--start", "--exit-when-done", "--out", str(out), *rt], work / "companion.log")
        procs.append(comp)
        load0 = os.getloadavg()[0]
        watch_pids = [p.p.pid for p in procs if p is not comp] + ([driver.service.process.pid] if driver else [])
        cpu0 = tree_cpu_s(watch_pids)
        comp.wait(400)
        watcher_cpu_s = tree_cpu_s(watch_pids) - cpu0
        s = json.loads((out / "summary.json").read_text())
        samples = driver.execute_script("return window.longline.samples.length") if driver else None
        return {"watcher": watcher, "nice": nice if watcher != "none" else None,
                "browser": ("idle" if browser_idle else f"nice {nice}") if watcher == "page" else None, "deadline_misses": s["deadline_misses"], "control_periods": s["control_periods"],
                "miss_pct": round(100.0 * s["deadline_misses"] / max(1, s["control_periods"]), 3),
                "status": s["status"], "loop_priority": s.get("loop_priority"), "page_samples": samples, "companion_cpu_s": s.get("cpu_time_s"),
                "watcher_cpu_s": round(watcher_cpu_s, 2) if watch_pids else None, "flight_s": s.get("sim_time_s"),
                "load_avg_1min": [round(load0, 2), round(os.getloadavg()[0], 2)]}
    finally:
        if driver is not None:
            driver.quit()
        for p in reversed(procs):
            p.stop()
        plant.stop()
        router.stop()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m longline.tools.webmonitor.bench")
    ap.add_argument("--mission", type=Path, default=ROOT / "mission" / "examples" / "paper-velocity.yaml")
    ap.add_argument("--runs", type=int, default=1, help="rounds of flights (one per watcher each round)")
    ap.add_argument("--watchers", default="none,page",
                    help=f"comma-separated, flown in this order each round: {', '.join(WATCHERS)} (default none,page)")
    ap.add_argument("--workdir", type=Path, help="keep the processes' logs here (default: a temporary folder)")
    ap.add_argument("--nice", type=int, default=BACKGROUND_NICE, choices=range(0, 20), metavar="0-19",
                    help="niceness of the web monitor and of the browser (default 10, the monitor's own; "
                         "0: both at the companion's priority)")
    ap.add_argument("--browser-idle", action="store_true",
                    help="run the browser under SCHED_IDLE (chrt --idle 0) instead of at --nice")
    ap.add_argument("--rt-priority", type=int, default=0, choices=range(0, 100), metavar="0-99",
                    help="plant and companion loops under SCHED_FIFO at this priority (0: off, the default)")
    a = ap.parse_args(argv)
    watchers = [w.strip() for w in a.watchers.split(",") if w.strip()]
    bad = [w for w in watchers if w not in WATCHERS]
    if bad or not watchers:
        ap.error(f"--watchers: {', '.join(bad) or 'none given'}: choose from {', '.join(WATCHERS)}")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        d = a.workdir or tmp
        for i in range(a.runs):
            for w in watchers:
                r = fly(Path(d) / f"{i}-{w}", a.mission, w, f"{i}{w}", a.nice, a.browser_idle, a.rt_priority)
                print(json.dumps(r), flush=True)
                rows.append(r)
    for w in watchers:
        sel = [r for r in rows if r["watcher"] == w]
        print(f"{w}: {sum(r['deadline_misses'] for r in sel)} misses of {sum(r['control_periods'] for r in sel)} "
              f"control periods; per flight {[r['deadline_misses'] for r in sel]}; load average (1 min) at "
              f"start/end {[r['load_avg_1min'] for r in sel]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
