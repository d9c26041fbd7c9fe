"""The robustness grid (issue 12 item 4): both controllers, side by side on the same seeds, over
load mass × initial mass guess × cruise speed × wind with gusts × quad mass/inertia mismatch ×
setpoint-link latency × loss, on the realistic plant with sensor noise and the load observed at
10 Hz with latency through the companion's cable-state EKF (``mission/examples/robustness.yaml``).

The default grid is a seeded Latin hypercube of ``DEFAULT_POINTS`` points over the ranges (each
flown by ``paper`` and by ``robust``: 2 runs a point); ``grid="full"`` is the whole product of
the levels. A run succeeds (``success``) if it completed, stable (no abort: inside the
envelope), the load landed within ``SUCCESS_WIND_M`` of the landing point (``SUCCESS_CALM_M``
without wind), no body went below the ground and every rotor stayed within its limits.

Pure parts: :func:`points`, :func:`mission_of`, :func:`success`, :func:`verdicts`; the flying is
``longline.tools.sweep``'s (local pool or Dask, :func:`longline.tools.sweep_backends.fly_one`); the
output is ``sweep.json`` (its ``runs`` carry every dimension and ``controller``), a heat map per
controller (``heatmap-paper.png``, ``heatmap-robust.png``) and a one-line verdict per controller.
docs/robust-control.md ("Sweep"), docs/sim.md.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mission.schema import Mission, MissionError, parse_mission

CONTROLLERS = ("paper", "robust")
#: landing error bound with wind / without wind [m]
SUCCESS_WIND_M, SUCCESS_CALM_M = 0.10, 0.05
GROUND_TOLERANCE_M = 0.01
#: points of the default (Latin-hypercube) grid, and its seed
DEFAULT_POINTS, DEFAULT_SEED = 20, 12
#: gust standard deviation per m/s of mean wind
GUST_PER_WIND = 0.2
#: track of a run: accelerate, hold the cruise speed this long, decelerate [s]
CRUISE_HOLD_S = 4.0
#: how every run observes the load (issue 12: a load GPS / camera fix at 10 Hz, 1 cm, 50 ms late,
#: fed to the companion's cable-state EKF); the base mission alone keeps its precise tracker
FIELD_OBSERVATIONS = {"load_position_noise_std_m": 0.01, "load_velocity_noise_std_m_s": 0.02,
                      "load_rate_hz": 10.0, "load_latency_s": 0.05}


@dataclass(frozen=True)
class Dim:
    """One dimension of the grid: its range (sampled), its levels (the full grid)."""

    key: str
    symbol: str
    unit: str
    fmt: str
    tag: str
    lo: float
    hi: float
    levels: tuple[float, ...]
    log: bool = False  # sampled log-uniformly

    def text(self, x: float) -> str:
        return format(x, self.fmt)


DIMS: tuple[Dim, ...] = (
    Dim("load_mass_kg", "m_l", "kg", ".3f", "m", 0.02, 0.3, (0.02, 0.05, 0.1, 0.2, 0.3), log=True),
    Dim("mass_guess", "m̂0/m_l", "", ".2f", "g", 0.5, 1.5, (0.5, 1.0, 1.5)),
    Dim("cruise_speed_m_s", "v", "m/s", ".2f", "v", 0.25, 3.5, (0.25, 1.0, 2.0, 3.5)),
    Dim("wind_m_s", "wind", "m/s", ".2f", "w", 0.0, 5.0, (0.0, 2.5, 5.0)),
    Dim("mismatch", "k", "", ".3f", "k", 0.8, 1.2, (0.8, 1.0, 1.2)),
    Dim("latency_ms", "lat", "ms", ".0f", "d", 0.0, 100.0, (0.0, 50.0, 100.0)),
    Dim("loss", "loss", "", ".3f", "p", 0.0, 0.1, (0.0, 0.05, 0.1)),
)
KEYS = tuple(d.key for d in DIMS)


@dataclass(frozen=True)
class GridPoint:
    index: int
    values: dict[str, float]
    seed: int


def latin_hypercube(n: int, seed: int) -> list[dict[str, float]]:
    """``n`` points, one in each of ``n`` equal strata of every dimension (seeded)."""
    rng = np.random.default_rng(seed)
    out: list[dict[str, float]] = [{} for _ in range(n)]
    for d in DIMS:
        u = (rng.permutation(n) + rng.random(n)) / n
        for i in range(n):
            x = (math.exp(math.log(d.lo) + u[i] * (math.log(d.hi) - math.log(d.lo))) if d.log
                 else d.lo + u[i] * (d.hi - d.lo))
            out[i][d.key] = float(format(x, d.fmt))
    return out


def points(grid: str = "default", n: int | None = None, seed: int = DEFAULT_SEED) -> list[GridPoint]:
    """The grid's points: ``default`` (Latin hypercube of ``n``, default ``DEFAULT_POINTS``) or
    ``full`` (every level)."""
    n = DEFAULT_POINTS if n is None else n
    if grid == "full":
        vals = [dict(zip(KEYS, combo)) for combo in itertools.product(*(d.levels for d in DIMS))]
    elif grid == "default":
        vals = latin_hypercube(n, seed)
    else:
        raise ValueError(f"grid must be default or full, got {grid!r}")
    return [GridPoint(i, v, 1000 + i) for i, v in enumerate(vals)]


def run_name(p: GridPoint, controller: str) -> str:
    return f"robustness-{p.index:04d}-{controller}"


def track_m(v: float, accel_m_s2: float, decel_m_s2: float) -> float:
    """Along-track distance that reaches ``v``, holds it ``CRUISE_HOLD_S`` and stops."""
    return round(0.5 * v * v / accel_m_s2 + 0.5 * v * v / decel_m_s2 + CRUISE_HOLD_S * v + 4.0, 2)


def mission_of(base: Mission, p: GridPoint, controller: str) -> Mission:
    """The base mission at point ``p`` flown by ``controller`` (``MissionError`` if invalid)."""
    from longline.tools.sweep import apply_mismatch

    x = p.values
    d = base.model_dump(by_alias=False)
    d.pop("schema_", None)
    d["name"] = run_name(p, controller)
    m_l = x["load_mass_kg"]
    d["vehicle"]["load_mass_kg"] = m_l
    est = d["companion"]["estimator"]
    est["initial_mass_kg"] = min(max(x["mass_guess"] * m_l, est["min_mass_kg"]), est["max_mass_kg"])
    d["companion"]["controller"] = controller
    b = d["betas"]
    b["cruise_speed_m_s"] = x["cruise_speed_m_s"]
    length = track_m(x["cruise_speed_m_s"], b["forward_accel_m_s2"], b["forward_decel_m_s2"])
    d["landing_point"] = {"x_m": d["start"]["x_m"] + length, "y_m": d["start"]["y_m"], "z_m": d["start"]["z_m"]}
    w = d["plant"]["wind"]
    w.update(mean_speed_m_s=x["wind_m_s"], turbulence_sigma_m_s=GUST_PER_WIND * x["wind_m_s"], seed=p.seed)
    apply_mismatch(d, x["mismatch"])
    d["plant"]["link"].update(latency_ms=x["latency_ms"], jitter_ms=0.0, loss_probability=x["loss"],
                              seed=p.seed)
    d["plant"]["sensors"].update(FIELD_OBSERVATIONS, seed=p.seed)
    return parse_mission(d, d["name"])


def success(summary: dict[str, Any], m: Mission) -> bool:
    """Completed, stable, landed within 0.10 m (0.05 m without wind), nothing below the ground,
    rotors within their limits."""
    if summary.get("status") != "completed" or not summary.get("stable"):
        return False
    zb = summary.get("min_body_z_m")
    if zb is not None and zb < -GROUND_TOLERANCE_M:
        return False
    if summary.get("rotors_within_limits") is False:
        return False
    err = summary.get("landing_error_m")
    bound = SUCCESS_WIND_M if m.plant.wind.mean_speed_m_s > 0.0 else SUCCESS_CALM_M
    return err is not None and err < bound


def verdicts(rows: list[dict[str, Any]], target: float = 0.95) -> dict[str, str]:
    """One line per controller: how many of the grid's points it flew successfully."""
    out = {}
    for c in CONTROLLERS:
        rs = [r for r in rows if r["controller"] == c]
        ok = sum(1 for r in rs if r["success"])
        frac = ok / len(rs) if rs else 0.0
        fails = [r for r in rs if not r["success"]]
        why = ""
        if fails:
            worst = {}
            for r in fails:
                worst[r["status"]] = worst.get(r["status"], 0) + 1
            why = "; failures: " + ", ".join(f"{k} {n}" for k, n in sorted(worst.items()))
        out[c] = (f"{c}: {ok}/{len(rs)} points succeeded ({100 * frac:.1f} %), "
                  f"{'meets' if frac >= target else 'below'} the {100 * target:.0f} % target{why}")
    return out


def heatmaps(rows: list[dict[str, Any]], out: Path) -> list[Path]:
    """Per controller: success fraction binned over load mass × cruise speed and wind × link
    latency (each cell: succeeded / flown)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pairs = (("load_mass_kg", "cruise_speed_m_s"), ("wind_m_s", "latency_ms"))
    dims = {d.key: d for d in DIMS}
    paths = []
    for c in CONTROLLERS:
        rs = [r for r in rows if r["controller"] == c and r["status"] != "invalid"]
        fig, axs = plt.subplots(1, 2, figsize=(10, 4.2))
        for ax, (kx, ky) in zip(axs, pairs):
            dx, dy = dims[kx], dims[ky]
            ex = (np.geomspace(dx.lo, dx.hi, 5) if dx.log else np.linspace(dx.lo, dx.hi, 5))
            ey = np.linspace(dy.lo, dy.hi, 5)
            ok = np.zeros((4, 4))
            n = np.zeros((4, 4))
            for r in rs:
                i = min(max(int(np.searchsorted(ex, r[kx], side="right")) - 1, 0), 3)
                j = min(max(int(np.searchsorted(ey, r[ky], side="right")) - 1, 0), 3)
                n[j, i] += 1
                ok[j, i] += 1 if r["success"] else 0
            frac = np.where(n > 0, ok / np.maximum(n, 1), np.nan)
            im = ax.imshow(frac, origin="lower", vmin=0, vmax=1, cmap="RdYlGn", aspect="auto",
                           extent=(0, 4, 0, 4))
            for j in range(4):
                for i in range(4):
                    if n[j, i]:
                        ax.text(i + 0.5, j + 0.5, f"{int(ok[j, i])}/{int(n[j, i])}", ha="center", va="center")
            ax.set_xticks(range(5), [f"{x:.3g}" for x in ex])
            ax.set_yticks(range(5), [f"{y:.3g}" for y in ey])
            ax.set_xlabel(f"{dx.symbol} [{dx.unit}]" if dx.unit else dx.symbol)
            ax.set_ylabel(f"{dy.symbol} [{dy.unit}]" if dy.unit else dy.symbol)
        fig.colorbar(im, ax=axs, label="success fraction")
        ok_all = sum(1 for r in rs if r["success"])
        fig.suptitle(f"robustness: {c} ({ok_all}/{len(rs)} succeeded)")
        p = out / f"heatmap-{c}.png"
        fig.savefig(p, dpi=90)
        plt.close(fig)
        paths.append(p)
    return paths


def plan_runs(base: Mission, grid: str = "default") -> list[tuple[GridPoint, str, Mission | None, str | None]]:
    """Every (point, controller) with its mission or the reason it is invalid."""
    runs = []
    for p in points(grid):
        for c in CONTROLLERS:
            try:
                runs.append((p, c, mission_of(base, p, c), None))
            except MissionError as e:
                lines = [ln.removeprefix("(mission): ") for ln in str(e).splitlines()[1:]]
                runs.append((p, c, None, "; ".join(lines) or str(e)))
    return runs


def run(out: Path, jobs: int | None = None, progress: bool = True, dask: str | None = None,
        dask_timeout_s: float = 10.0, mission: Path | None = None, grid: str = "default") -> dict[str, Any]:
    """Fly the grid into ``out`` (``longline.tools.sweeps.run_sweep`` calls this for ``robustness``);
    returns the ``sweep.json`` content."""
    import dataclasses
    import json
    import os
    import time

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from longline.tools import sweep as S
    from longline.tools import sweep_backends as B

    sd = S.SWEEPS["robustness"]
    if grid not in ("default", "full"):
        raise S.SweepError(f"--grid must be default or full, got {grid!r}")
    base = S.base_mission(sd, mission)
    runs = plan_runs(base, grid)
    flown = [m for _, _, m, _ in runs if m is not None]
    client = B.connect(dask, dask_timeout_s) if dask is not None else None
    results: dict[str, Any] = {}
    try:
        jobs = sum(client.nthreads().values()) if client is not None else (jobs or os.cpu_count() or 1)
        out.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        cols = (TextColumn("[bold]robustness"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
        with Progress(*cols, disable=not progress) as bar:
            task = bar.add_task("robustness", total=len(flown))

            def on_done(name: str, res: Any) -> None:
                if isinstance(res, B.RunOutput):
                    d = out / name
                    d.mkdir(parents=True, exist_ok=True)
                    for fname, data in res.files.items():
                        (d / fname).write_bytes(data)
                    res = dataclasses.replace(res, files={})
                results[name] = res
                bar.advance(task)

            if flown:
                if client is not None:
                    B.execute_dask(client, flown, False, on_done)
                else:
                    B.execute_local(flown, False, jobs, on_done)
        wall = time.perf_counter() - t0
    finally:
        if client is not None:
            client.close()
    rows = []
    for p, c, m, error in runs:
        name = run_name(p, c)
        row: dict[str, Any] = {"run": name, "point": p.index, "seed": p.seed, "controller": c, **p.values}
        res = results.get(name)
        if isinstance(res, B.RunOutput):
            s = res.summary
            row.update({k: S._finite(s.get(k)) for k in S.ROW_KEYS})
            for k in ("min_body_z_m", "rotors_within_limits", "mass_final_estimate_kg", "max_rotor_thrust_n"):
                row[k] = S._finite(s.get(k))
            row.update(success=success(s, m), error=None)
        else:
            row.update({k: None for k in S.ROW_KEYS})
            if m is None:
                row.update(status="invalid", stable=False, success=False, error=error)
            else:
                row.update(status="error", stable=False, success=False,
                           error=f"{type(res).__name__}: {res}" if res is not None else "not run")
        rows.append(row)
    ver = verdicts(rows)
    n_ok = sum(1 for r in rows if r["success"])
    table: dict[str, Any] = {
        "schema": "longline.tools.sweep/1", "sweep": "robustness", "figure": sd.figure,
        "mission_file": str(mission or sd.mission_file), "grid": grid,
        "dimensions": [{"key": d.key, "symbol": d.symbol, "unit": d.unit, "range": [d.lo, d.hi],
                        "levels": list(d.levels)} for d in DIMS],
        "controllers": list(CONTROLLERS), "points": len(runs) // len(CONTROLLERS),
        "backend": "dask" if client is not None else "local", "scheduler": dask, "jobs": jobs,
        "wall_time_s": wall,
        "success": {"criteria": (f"completed, stable, landing error < {SUCCESS_WIND_M} m "
                                 f"(< {SUCCESS_CALM_M} m without wind), no body more than "
                                 f"{GROUND_TOLERANCE_M} m below the ground, rotors within limits"),
                    "succeeded": n_ok, "flown": sum(1 for r in rows if r["status"] not in ("invalid", "error")),
                    "invalid": sum(1 for r in rows if r["status"] == "invalid"), "of": len(rows),
                    "by_controller": {c: sum(1 for r in rows if r["controller"] == c and r["success"])
                                      for c in CONTROLLERS}},
        "verdict": ver,
        "errors": [{"run": r["run"], "error": r["error"]} for r in rows if r["status"] == "error"],
        "runs": rows,
    }
    (out / "sweep.json").write_text(json.dumps(table, indent=2) + "\n")
    heatmaps(rows, out)
    return table
