"""Does the web monitor slow the companion? ``python -m longline.tools.webmonitor.bench``

Flies the same real-time flight (plant ``--clock realtime``, companion ``--exit-when-done``,
both clients of a ``longline router``) twice, or ``--runs`` times alternately: without a web
monitor, and with a web monitor process plus a headless Chromium page on it (Debian's
chromium and chromium-driver, selenium), both at ``--nice`` (in the field the browser runs on
the ground station, not on the companion's cores; here it shares them), and prints the companion's own counters from its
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

from longline.tools.harness import PlantProcess, Proc, free_tcp_port, start_router, wait_until

ROOT = Path(__file__).resolve().parents[3]


def browser_binary(work: Path, nice: int) -> str:
    """Debian's chromium, started ``nice``-r by a wrapper script when ``nice`` > 0 (chromedriver
    launches whatever ``binary_location`` names, and the renderers inherit the niceness)."""
    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    if not nice:
        return chromium
    wrapper = work / "chromium-nice"
    wrapper.write_text(f'#!/bin/sh\nexec nice -n {int(nice)} {chromium} "$@"\n')
    wrapper.chmod(0o755)
    return str(wrapper)


def fly(work: Path, mission: Path, with_page: bool, tag: str, nice: int = 10) -> dict:
    from companion.node.main import plant_config_for
    from mission.schema import load_mission

    work.mkdir(parents=True, exist_ok=True)
    router = start_router(work, name=f"router-{tag}")
    ep = router.endpoint  # type: ignore[attr-defined]
    cfg = work / "plant.json"
    cfg.write_text(json.dumps(plant_config_for(load_mission(mission))))
    plant = PlantProcess(work, "realtime", ["--config", str(cfg)])
    procs: list[Proc] = []
    driver = None
    try:
        if with_page:
            port = free_tcp_port()
            web = Proc.longline("webmonitor", ["monitor", "--web", "--zenoh", ep, "--port", str(port),
                                               "--vehicle", f"bench-{tag}", "--nice", str(nice)], work / "web.log")
            procs.append(web)
            wait_until(lambda: "serving http" in web.text(), 60, "the web monitor", web.text)
            from selenium import webdriver
            from selenium.webdriver.chrome.service import Service

            opts = webdriver.ChromeOptions()
            opts.binary_location = browser_binary(work, nice)
            for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"):
                opts.add_argument(a)
            driver = webdriver.Chrome(service=Service(shutil.which("chromedriver") or "/usr/bin/chromedriver"),
                                      options=opts)
            driver.get(f"http://127.0.0.1:{port}/")
        out = work / "out"
        comp = Proc.longline("companion", ["companion", "--mavlink", f"udpout://127.0.0.1:{plant.port}",
                                           "--vehicle", f"bench-{tag}", "--zenoh", ep, "--mission", str(mission),
                                           "--start", "--exit-when-done", "--out", str(out)], work / "companion.log")
        procs.append(comp)
        load0 = os.getloadavg()[0]
        comp.wait(400)
        s = json.loads((out / "summary.json").read_text())
        samples = driver.execute_script("return window.longline.samples.length") if driver else None
        return {"with_page": with_page, "nice": nice if with_page else None, "deadline_misses": s["deadline_misses"], "control_periods": s["control_periods"],
                "miss_pct": round(100.0 * s["deadline_misses"] / max(1, s["control_periods"]), 3),
                "status": s["status"], "page_samples": samples,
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
    ap.add_argument("--runs", type=int, default=1, help="pairs of flights (without, with the page)")
    ap.add_argument("--workdir", type=Path, help="keep the processes' logs here (default: a temporary folder)")
    ap.add_argument("--nice", type=int, default=10, choices=range(0, 20), metavar="0-19",
                    help="niceness of the web monitor and of the browser (default 10, the monitor's own; "
                         "0: both at the companion's priority)")
    a = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        d = a.workdir or tmp
        for i in range(a.runs):
            for with_page in (False, True):
                r = fly(Path(d) / f"{i}-{int(with_page)}", a.mission, with_page, f"{i}{int(with_page)}", a.nice)
                print(json.dumps(r), flush=True)
                rows.append(r)
    for with_page in (False, True):
        sel = [r for r in rows if r["with_page"] == with_page]
        print(f"{'with' if with_page else 'without'} the page: {sum(r['deadline_misses'] for r in sel)} misses of "
              f"{sum(r['control_periods'] for r in sel)} control periods; per flight "
              f"{[r['deadline_misses'] for r in sel]}; load average (1 min) at start/end "
              f"{[r['load_avg_1min'] for r in sel]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
