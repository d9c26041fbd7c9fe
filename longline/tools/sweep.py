"""Sweeps: one base mission flown over a grid of parameter values.

A sweep is a base mission and one or more *axes*; each axis is a list of values and the way a
value is applied to the mission (a dotted path such as ``vehicle.load_mass_kg``, or
``mismatch``, which scales the true quadrotor mass and inertia while the controllers' models
stay nominal). The runs are the grid's points (every combination). The paper's experiments
(Sec. 7) are one-axis sweeps; ``robustness`` is a four-axis grid.

Each flown run writes ``DIR/<run>/summary.json``, ``log.csv`` and ``mission.json``; the sweep
writes ``DIR/sweep.json`` (a table of the runs' figures) and a plot: ``DIR/plots.png`` (runs
overlaid, like the paper's figures) for one-axis sweeps, ``DIR/heatmap.png`` (landing error and
success over the grid) for grids. A point whose mission does not validate (say a cruise speed
the automaton cannot land from) is a row with status ``invalid`` and the error, and is not
flown.

Runs execute on a local process pool (one process per core by default) or on a Dask
``distributed`` cluster (``dask=ADDRESS``). Either way each run is flown by :func:`fly_one`,
which returns its files' bytes, and this process writes them: the two backends write the same
files with the same contents (bar the wall-time figures).

Structure: :func:`plan` (pure: the grid, the missions, the validation), :func:`success` and
:func:`success_table` (pure), :func:`execute_local` / :func:`execute_dask` (the backends, in
``longline.tools.sweep_backends``), :func:`run_sweep` (the whole thing, with the file output).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from longline.records.plots import PANELS, figure5, heatmap
from longline.tools.sweep_backends import (DASK_TIMEOUT_S, RunOutput, SweepError, check_address, connect,
                                           execute_dask, execute_local)
from mission.examples import EXAMPLES
from mission.schema import Mission, MissionError, load_mission, parse_mission

#: axis path of the model-mismatch factor (see :func:`apply_mismatch`)
MISMATCH = "mismatch"
#: a run succeeds only if its landing error is below this [m]
SUCCESS_LANDING_ERROR_M = 0.05
#: ... and no body went further than this below the ground (``min_body_z_m``, when reported) [m]
GROUND_TOLERANCE_M = 0.01

#: the summary figures copied into each row of ``sweep.json``
ROW_KEYS = ("status", "stable", "final_location", "landing_error_m", "mass_settle_s",
            "mass_overshoot_kg", "max_load_pos_err_m", "max_psi_q", "max_psi_r",
            "peak_thrust_n", "peak_moment_n_m", "realtime_factor")


# --------------------------------------------------------------------------------------------
# definitions (data)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Axis:
    """One dimension of a sweep: where a value goes in the mission, and the values."""

    path: str  # dotted path into the mission, or MISMATCH
    values: tuple[float, ...]
    symbol: str  # in plot labels: "m_l" → "m_l=0.075 kg"
    unit: str
    fmt: str  # format of a value in labels and run names
    tag: str = ""  # in grid run names: "m" → "m0.075"

    def text(self, v: float) -> str:
        return format(v, self.fmt)

    def label(self, v: float) -> str:
        return f"{self.symbol}={self.text(v)} {self.unit}".rstrip()

    def apply(self, data: dict[str, Any], v: float) -> None:
        """Write value ``v`` into ``data`` (a mission's ``model_dump``)."""
        if self.path == MISMATCH:
            apply_mismatch(data, v)
            return
        node, last = _parent(data, self.path)
        node[last] = float(v)


@dataclass(frozen=True)
class SweepDef:
    name: str
    mission_file: str  # in mission/examples, or an absolute path
    axes: tuple[Axis, ...]
    figure: str  # which paper figure it reproduces (or what it shows)
    plot: str = "overlay"  # "overlay": plots.png of every run; "heatmap": heatmap.png of the grid
    panels: tuple = PANELS
    expect_all_stable: bool = True  # the command fails unless every run is stable

    # the one-axis view the paper sweeps had (kept for their callers and their sweep.json)
    @property
    def parameter(self) -> str:
        return self.axes[0].path

    @property
    def values(self) -> tuple[float, ...]:
        return self.axes[0].values

    def label(self, v: float) -> str:
        return self.axes[0].label(v)


def _paper(name: str, file: str, path: str, values, symbol, unit, fmt, figure, panels=PANELS):
    return SweepDef(name, file, (Axis(path, tuple(values), symbol, unit, fmt),), figure, "overlay",
                    panels)


#: the robustness grid's heat-map axes (its full definition, both controllers, the initial mass
#: guess, gusts, link latency and loss: ``longline.tools.robustness``, which flies it)
ROBUSTNESS_AXES: tuple[Axis, ...] = (
    Axis("vehicle.load_mass_kg", (0.02, 0.05, 0.1, 0.2, 0.3), "m_l", "kg", ".2f", "m"),
    Axis("betas.cruise_speed_m_s", (0.25, 1.0, 2.0, 3.5), "v", "m/s", ".2f", "v"),
    Axis("plant.wind.mean_speed_m_s", (0.0, 2.5, 5.0), "wind", "m/s", ".1f", "w"),
    Axis(MISMATCH, (0.8, 1.0, 1.2), "mismatch", "", ".1f", "k"),
)

SWEEPS: dict[str, SweepDef] = {
    "paper-mass": _paper("paper-mass", "paper-mass.yaml", "vehicle.load_mass_kg",
                         (0.075, 0.080, 0.085, 0.090, 0.095), "m_l", "kg", ".3f", "Figure 5"),
    "paper-velocity": _paper("paper-velocity", "paper-velocity.yaml", "betas.cruise_speed_m_s",
                             (0.25, 0.30, 0.35, 0.40, 0.45), "v", "m/s", ".2f", "Figures 6-7"),
    "paper-fast": _paper("paper-fast", "paper-fast.yaml", "betas.cruise_speed_m_s", (3.5,), "v",
                         "m/s", ".1f", "Figure 8",
                         tuple(p for p in PANELS if p[1] in ("load_vx_m_s", "load_x_m",
                                                              "mass_est_kg", "location"))),
    "robustness": SweepDef("robustness", "robustness.yaml", ROBUSTNESS_AXES,
                           "paper vs robust over mass × mass guess × speed × wind+gusts × mismatch × "
                           "link latency × loss (longline.tools.robustness)",
                           "heatmap", expect_all_stable=False),
}


# --------------------------------------------------------------------------------------------
# applying values (pure, on a mission's model_dump)
# --------------------------------------------------------------------------------------------
def _parent(data: dict[str, Any], dotted: str) -> tuple[dict[str, Any], str]:
    """The mapping holding the last key of ``dotted``, and that key; ``KeyError`` naming the
    first part of the path that is not a field."""
    *head, last = dotted.split(".")
    node = data
    for i, key in enumerate(head):
        nxt = node.get(key) if isinstance(node, dict) else None
        if not isinstance(nxt, dict):
            raise KeyError(".".join(head[:i + 1]))
        node = nxt
    if last not in node:
        raise KeyError(dotted)
    return node, last


def apply_mismatch(data: dict[str, Any], factor: float) -> None:
    """Scale the TRUE quadrotor mass and inertia by ``factor``; what the controllers believe
    stays nominal: the companion's ``companion.model.quad_mass_kg`` is left alone and, where the
    autopilot has its own inertia model (``autopilot.model_inertia_*_kg_m2``) unset, it is set
    to the nominal (unscaled) inertia."""
    v = data["vehicle"]
    ap = data.get("autopilot") or {}
    for ax in "xyz":
        key = f"model_inertia_{ax}_kg_m2"
        if key in ap and ap[key] is None:
            ap[key] = v[f"inertia_{ax}_kg_m2"]
    v["quad_mass_kg"] = v["quad_mass_kg"] * factor
    for ax in "xyz":
        v[f"inertia_{ax}_kg_m2"] = v[f"inertia_{ax}_kg_m2"] * factor


def with_value(m: Mission, dotted: str, value: float, name: str) -> Mission:
    """A copy of ``m`` with one parameter changed, re-validated as a whole (``MissionError``)."""
    return with_values(m, ((Axis(dotted, (value,), "", "", "g"), value),), name)


def with_values(m: Mission, settings: Iterable[tuple[Axis, float]], name: str) -> Mission:
    data = m.model_dump(by_alias=False)
    for axis, v in settings:
        axis.apply(data, v)
    data["name"] = name
    data.pop("schema_", None)
    return parse_mission(data, name)


# --------------------------------------------------------------------------------------------
# the plan: grid points, their missions, validation (pure)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Point:
    name: str
    values: tuple[float, ...]  # one per axis
    mission: Mission | None  # None: invalid
    error: str | None = None


def run_name(sd: SweepDef, values: tuple[float, ...]) -> str:
    if len(sd.axes) == 1:
        return f"{sd.name}-{sd.axes[0].text(values[0])}"
    return f"{sd.name}-" + "_".join(f"{a.tag}{a.text(v)}" for a, v in zip(sd.axes, values))


def check_def(sd: SweepDef, base: Mission) -> None:
    """``SweepError`` if the definition cannot be applied to ``base``."""
    if not sd.axes:
        raise SweepError(f"sweep {sd.name}: no axes")
    if sd.plot == "heatmap" and not 2 <= len(sd.axes) <= 4:
        raise SweepError(f"sweep {sd.name}: a heat map needs 2 to 4 axes, got {len(sd.axes)}")
    if sd.plot not in ("overlay", "heatmap"):
        raise SweepError(f"sweep {sd.name}: plot must be overlay or heatmap, got {sd.plot!r}")
    data = base.model_dump(by_alias=False)
    paths = [a.path for a in sd.axes]
    if len(set(paths)) != len(paths):
        raise SweepError(f"sweep {sd.name}: an axis appears twice ({', '.join(paths)})")
    for a in sd.axes:
        if not a.values:
            raise SweepError(f"sweep {sd.name}: axis {a.path} has no values")
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in a.values):
            raise SweepError(f"sweep {sd.name}: axis {a.path}: values must be finite numbers")
        if len({a.text(v) for v in a.values}) != len(a.values):
            raise SweepError(f"sweep {sd.name}: axis {a.path}: values repeat (or look alike "
                             f"at format {a.fmt!r})")
        if a.path == MISMATCH:
            if not all(v > 0 for v in a.values):
                raise SweepError(f"sweep {sd.name}: mismatch factors must be positive")
            continue
        try:
            _parent(data, a.path)
        except KeyError as e:
            raise SweepError(f"sweep {sd.name}: axis {a.path}: the base mission "
                             f"{sd.mission_file} has no field {e.args[0]}") from None


def plan(sd: SweepDef, base: Mission) -> list[Point]:
    """Every point of the grid (first axis slowest) with its validated mission or its error."""
    check_def(sd, base)
    points = []
    for values in itertools.product(*(a.values for a in sd.axes)):
        name = run_name(sd, values)
        try:
            m = with_values(base, zip(sd.axes, values), name)
            points.append(Point(name, tuple(values), m))
        except MissionError as e:
            # the first line repeats the run's name; the rest names each field
            lines = [ln.removeprefix("(mission): ") for ln in str(e).splitlines()[1:]]
            msg = "; ".join(lines) or str(e)
            points.append(Point(name, tuple(values), None, msg))
    return points


def base_mission(sd: SweepDef, path: Path | None = None) -> Mission:
    p = path or (Path(sd.mission_file) if os.path.isabs(sd.mission_file) else EXAMPLES / sd.mission_file)
    if not p.exists():
        raise SweepError(f"sweep {sd.name}: base mission {p} does not exist")
    try:
        return load_mission(p)
    except MissionError as e:
        raise SweepError(f"sweep {sd.name}: base mission: {e}") from None


# --------------------------------------------------------------------------------------------
# success (pure)
# --------------------------------------------------------------------------------------------
def success(summary: dict[str, Any], m: Mission) -> bool:
    """A full mission succeeds if it completed, landed within ``SUCCESS_LANDING_ERROR_M`` and
    no body went below the ground (``min_body_z_m``; a summary without it passes that test);
    a transit-only mission if it completed, stable, and nothing went below the ground."""
    if summary.get("status") != "completed":
        return False
    zb = summary.get("min_body_z_m")
    if zb is not None and zb < m.start.z_m - GROUND_TOLERANCE_M:
        return False
    if m.phases == "transit":
        return bool(summary.get("stable"))
    err = summary.get("landing_error_m")
    return err is not None and err < SUCCESS_LANDING_ERROR_M


def success_table(axes: tuple[Axis, ...], rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts of successful runs: overall, per value of each axis, and per point of the last
    two axes (the heat map's panels) with the successful points of the first two."""
    def count(rs):
        return {"succeeded": sum(1 for r in rs if r["success"]),
                "flown": sum(1 for r in rs if r["status"] not in ("invalid", "error")),
                "invalid": sum(1 for r in rs if r["status"] == "invalid"), "of": len(rs)}

    by_axis = {a.path: [{"value": v, **count([r for r in rows if r[a.path] == v])} for v in a.values]
               for a in axes}
    out: dict[str, Any] = {"criteria": f"completed, landing error < {SUCCESS_LANDING_ERROR_M} m "
                                       f"(full missions; transit: stable), no body more than "
                                       f"{GROUND_TOLERANCE_M} m below the ground",
                           **count(rows), "by_axis": by_axis}
    if len(axes) >= 2:
        x, y, rest = axes[0], axes[1], axes[2:]
        panels = []
        for pv in itertools.product(*(a.values for a in rest)):
            rs = [r for r in rows if all(r[a.path] == v for a, v in zip(rest, pv))]
            panels.append({**{a.path: v for a, v in zip(rest, pv)}, **count(rs),
                           "succeeded_points": [[r[x.path], r[y.path]] for r in rs if r["success"]]})
        out["by_panel"] = panels
    return out


# --------------------------------------------------------------------------------------------
# the sweep
# --------------------------------------------------------------------------------------------
def _finite(v: Any) -> Any:
    """``None`` for a non-finite float (so that sweep.json stays strict JSON)."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, list):
        return [_finite(x) for x in v]
    return v


def _row(sd: SweepDef, p: Point, res: RunOutput | BaseException | None) -> dict[str, Any]:
    row: dict[str, Any] = {"run": p.name, **{a.path: v for a, v in zip(sd.axes, p.values)}}
    if isinstance(res, RunOutput):
        assert p.mission is not None
        s = res.summary
        row.update({k: _finite(s.get(k)) for k in ROW_KEYS})
        row["success"] = success(s, p.mission)
        if "min_body_z_m" in s:
            row["min_body_z_m"] = s["min_body_z_m"]
        row["error"] = None
        return row
    row.update({k: None for k in ROW_KEYS})
    if p.mission is None:
        row.update(status="invalid", stable=False, success=False, error=p.error)
    else:
        row.update(status="error", stable=False, success=False,
                   error=f"{type(res).__name__}: {res}" if res is not None else "not run")
    return row


def resolve(name: str | SweepDef) -> SweepDef:
    if isinstance(name, SweepDef):
        return name
    if name not in SWEEPS:
        raise SweepError(f"no sweep {name!r} (known: {', '.join(SWEEPS)})")
    return SWEEPS[name]


def run_sweep(name: str | SweepDef, out: Path, jobs: int | None = None, progress: bool = True,
              dask: str | None = None, dask_timeout_s: float = DASK_TIMEOUT_S,
              mission: Path | None = None, grid: str | None = None) -> dict[str, Any]:
    """Run sweep ``name`` (or a :class:`SweepDef`) into ``out``; returns the ``sweep.json``
    content. ``dask``: a scheduler address, else a local pool of ``jobs`` processes.
    ``mission``: another base mission file. Raises ``SweepError`` (bad definition / input) or
    ``SchedulerUnreachable`` before anything is written."""
    sd = resolve(name)
    if jobs is not None and jobs < 1:
        raise SweepError(f"jobs must be at least 1, got {jobs}")
    if not (math.isfinite(dask_timeout_s) and dask_timeout_s > 0):
        raise SweepError(f"dask timeout must be a positive number of seconds, got {dask_timeout_s}")
    if dask is not None:
        dask = check_address(dask)
    if sd.name == "robustness" and sd is SWEEPS["robustness"]:
        raise SweepError("the robustness sweep flies both controllers: longline.tools.sweeps.run_sweep")
    if grid is not None:
        raise SweepError(f"--grid: only the robustness sweep has a grid choice, not {sd.name}")
    points = plan(sd, base_mission(sd, mission))
    flown = [p for p in points if p.mission is not None]
    keep_log = sd.plot == "overlay"
    client = connect(dask, dask_timeout_s) if dask is not None else None
    try:
        if client is not None:
            jobs = sum(client.nthreads().values())
            backend = "dask"
        else:
            jobs = jobs or os.cpu_count() or 1
            backend = "local"
        out.mkdir(parents=True, exist_ok=True)
        results: dict[str, RunOutput | BaseException] = {}
        t0 = time.perf_counter()
        cols = (TextColumn(f"[bold]{sd.name}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
        with Progress(*cols, disable=not progress, transient=False) as bar:
            task = bar.add_task(sd.name, total=len(flown))

            def on_done(run: str, res: RunOutput | BaseException) -> None:
                if isinstance(res, RunOutput):
                    d = out / run
                    d.mkdir(parents=True, exist_ok=True)
                    for fname, data in res.files.items():
                        (d / fname).write_bytes(data)
                    res = dataclasses.replace(res, files={})  # written: keep only what the table needs
                results[run] = res
                bar.advance(task)

            if flown:
                ms = [p.mission for p in flown]
                if client is not None:
                    execute_dask(client, ms, keep_log, on_done)
                else:
                    execute_local(ms, keep_log, jobs, on_done)
        wall = time.perf_counter() - t0
    finally:
        if client is not None:
            client.close()
    rows = [_row(sd, p, results.get(p.name)) for p in points]
    table: dict[str, Any] = {
        "schema": "longline.tools.sweep/1", "sweep": sd.name, "figure": sd.figure,
        "mission_file": str(mission or sd.mission_file),
        "axes": [{"path": a.path, "symbol": a.symbol, "unit": a.unit, "values": list(a.values)}
                 for a in sd.axes]}
    if len(sd.axes) == 1:
        table.update(parameter=sd.parameter, values=list(sd.values))
    table.update({"backend": backend, "scheduler": dask if client is not None else None, "jobs": jobs,
                  "wall_time_s": wall, "success": success_table(sd.axes, rows),
                  "errors": [{"run": r["run"], "error": r["error"]} for r in rows if r["status"] == "error"],
                  "runs": rows})
    (out / "sweep.json").write_text(json.dumps(table, indent=2) + "\n")
    ok = [(p, results[p.name]) for p in flown if isinstance(results.get(p.name), RunOutput)]
    if sd.plot == "overlay" and ok:
        figure5([(sd.label(p.values[0]), r.log) for p, r in ok], out / "plots.png",
                title=f"{sd.name} ({sd.figure})", panels=sd.panels)
    elif sd.plot == "heatmap":
        heatmap(sd.axes, rows, out / "heatmap.png", title=f"{sd.name}: {sd.figure}",
                threshold_m=SUCCESS_LANDING_ERROR_M)
    return table
