"""The paper's experiments (Sec. 7) as sweeps: one mission varied over one parameter.

Each run writes ``DIR/<run>/summary.json`` and ``log.csv``; the sweep writes ``DIR/sweep.json``
(a table of the runs' figures) and ``DIR/plots.png`` (runs overlaid, like the paper's figures).
Runs execute on a local process pool, one process per core by default.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing as mp
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from longline import sim
from longline.plots import PANELS, figure5
from mission.examples import EXAMPLES
from mission.schema import Mission, load_mission



@dataclass(frozen=True)
class SweepDef:
    name: str
    mission_file: str  # in mission/examples
    parameter: str  # dotted path into the mission
    values: tuple[float, ...]
    label: Callable[[float], str]
    figure: str  # which paper figure it reproduces
    panels: tuple = PANELS


SWEEPS: dict[str, SweepDef] = {
    "paper-mass": SweepDef("paper-mass", "paper-mass.yaml", "vehicle.load_mass_kg",
                           (0.075, 0.080, 0.085, 0.090, 0.095), lambda x: f"m_l={x:.3f} kg",
                           "Figure 5"),
    "paper-velocity": SweepDef("paper-velocity", "paper-velocity.yaml", "betas.cruise_speed_m_s",
                               (0.25, 0.30, 0.35, 0.40, 0.45), lambda x: f"v={x:.2f} m/s",
                               "Figures 6-7"),
    "paper-fast": SweepDef("paper-fast", "paper-fast.yaml", "betas.cruise_speed_m_s", (3.5,),
                           lambda x: f"v={x:.1f} m/s", "Figure 8",
                           tuple(p for p in PANELS if p[1] in ("load_vx_m_s", "load_x_m",
                                                                "mass_est_kg", "location"))),
}


def with_value(m: Mission, dotted: str, value: float, name: str) -> Mission:
    """A copy of ``m`` with one parameter changed, re-validated as a whole."""
    data = m.model_dump(by_alias=False)
    node = data
    *head, last = dotted.split(".")
    for key in head:
        node = node[key]
    node[last] = value
    data["name"] = name
    data.pop("schema_", None)
    return Mission.model_validate(data)


def _run_one(m: Mission, out: Path) -> tuple[str, dict[str, Any], Any]:
    r = sim.run(m)
    summary = sim.write_outputs(r, out, plot=False)
    return m.name, summary, r.log


def missions(sd: SweepDef) -> list[Mission]:
    base = load_mission(EXAMPLES / sd.mission_file)
    return [with_value(base, sd.parameter, x, f"{sd.name}-{sd.label(x).split('=')[1].split()[0]}")
            for x in sd.values]


def run_sweep(name: str, out: Path, jobs: int | None = None, progress: bool = True) -> dict[str, Any]:
    """Run sweep ``name`` into ``out``; returns the ``sweep.json`` content."""
    sd = SWEEPS[name]
    ms = missions(sd)
    out.mkdir(parents=True, exist_ok=True)
    jobs = jobs or os.cpu_count() or 1
    t0 = time.perf_counter()
    results: dict[str, tuple[dict[str, Any], Any]] = {}
    cols = (TextColumn(f"[bold]{name}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*cols, disable=not progress, transient=False) as bar:
        task = bar.add_task(name, total=len(ms))
        if jobs == 1:
            for m in ms:
                n, s, log = _run_one(m, out / m.name)
                results[n] = (s, log)
                bar.advance(task)
        else:
            # compile (or load the compiled cache) once, on a few steps; forked workers inherit it
            sim.run(ms[0], dataclasses.replace(sim.build(ms[0]), n_max=2))
            with ProcessPoolExecutor(max_workers=min(jobs, len(ms)),
                                     mp_context=mp.get_context("fork")) as pool:
                futs = [pool.submit(_run_one, m, out / m.name) for m in ms]
                for f in as_completed(futs):
                    n, s, log = f.result()
                    results[n] = (s, log)
                    bar.advance(task)
    wall = time.perf_counter() - t0
    rows = []
    for m, x in zip(ms, sd.values):
        s = results[m.name][0]
        rows.append({"run": m.name, sd.parameter: x, **{k: s[k] for k in (
            "status", "stable", "final_location", "landing_error_m", "mass_settle_s",
            "mass_overshoot_kg", "max_load_pos_err_m", "max_psi_q", "max_psi_r",
            "peak_thrust_n", "peak_moment_n_m", "realtime_factor")}})
    table = {"schema": "longline.sweep/1", "sweep": name, "figure": sd.figure,
             "parameter": sd.parameter, "values": list(sd.values), "jobs": jobs,
             "wall_time_s": wall, "runs": rows}
    (out / "sweep.json").write_text(json.dumps(table, indent=2) + "\n")
    figure5([(sd.label(x), results[m.name][1]) for m, x in zip(ms, sd.values)], out / "plots.png",
            title=f"{name} ({sd.figure})", panels=sd.panels)
    return table
