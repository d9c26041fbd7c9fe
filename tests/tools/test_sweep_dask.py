"""Sweeps on a real Dask cluster (``distributed.LocalCluster``: scheduler and two worker
processes on loopback) against the local process pool, grid sweeps and the heat map.

The same sweep on both backends must write the same files with the same contents (bar the
wall-time figures); a grid writes one row per combination (invalid points included) and
``heatmap.png``; an unreachable scheduler exits 3 and writes nothing.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed")

from typer.testing import CliRunner  # noqa: E402

from longline.tools import sweep as S  # noqa: E402
from longline.tools import sweep_backends as B  # noqa: E402
from longline.cli.app import app  # noqa: E402
from mission.examples import EXAMPLES  # noqa: E402
from mission.schema import load_mission  # noqa: E402
from sitl_plant.params import AutopilotParams  # noqa: E402
from longline.tools.harness import detail, free_tcp_port  # noqa: E402

LONGLINE = [sys.executable, "-m", "longline"]
ENV = dict(os.environ, MPLBACKEND="Agg")
WALL_KEYS = {"wall_time_s", "realtime_factor"}  # the only figures allowed to differ


def files_of(d: Path) -> dict[str, Path]:
    return {p.relative_to(d).as_posix(): p for p in sorted(d.rglob("*")) if p.is_file()}


def without(d: dict, keys) -> dict:
    return {k: v for k, v in d.items() if k not in keys}


@pytest.fixture(scope="module")
def local_paper_mass(tmp_path_factory):
    """paper-mass on the local pool, before any cluster exists (the pool forks this process)."""
    out = tmp_path_factory.mktemp("local") / "paper-mass"
    t0 = time.perf_counter()
    table = S.run_sweep("paper-mass", out, jobs=2, progress=False)
    return out, table, time.perf_counter() - t0


@pytest.fixture(scope="module")
def cluster(local_paper_mass):
    with distributed.LocalCluster(processes=True, n_workers=2, threads_per_worker=1, host="127.0.0.1",
                                  dashboard_address=None, protocol="tcp") as c:
        yield c


def test_paper_mass_dask_equals_local_pool(local_paper_mass, cluster, tmp_path, check_png):
    local_out, local, local_wall = local_paper_mass
    out = tmp_path / "paper-mass"
    t0 = time.perf_counter()
    table = S.run_sweep("paper-mass", out, dask=cluster.scheduler_address, progress=False)
    dask_wall = time.perf_counter() - t0
    print(f"\npaper-mass, 5 runs: local pool (2 processes) {local_wall:.2f} s "
          f"(sweep {local['wall_time_s']:.2f} s), Dask LocalCluster (2 workers) {dask_wall:.2f} s "
          f"(sweep {table['wall_time_s']:.2f} s)")

    assert table["errors"] == [] and local["errors"] == [], (local["errors"], table["errors"])
    assert (local["backend"], table["backend"]) == ("local", "dask")
    assert table["scheduler"] == cluster.scheduler_address and table["jobs"] == 2
    # the same files ...
    a, b = files_of(local_out), files_of(out)
    assert sorted(a) == sorted(b)
    assert {"sweep.json", "plots.png"} <= set(b)
    runs = [r["run"] for r in local["runs"]]
    assert len(runs) == 5 and all(f"{r}/{f}" in b for r in runs for f in ("summary.json", "log.csv", "mission.json"))
    # ... with the same contents: logs, missions and the plot byte for byte, the summaries and
    # the table but for the wall-time figures
    for rel in a:
        if rel.endswith("summary.json"):
            sa, sb = json.loads(a[rel].read_text()), json.loads(b[rel].read_text())
            assert without(sa, WALL_KEYS) == without(sb, WALL_KEYS), rel
            assert sa["status"] == "completed"
        elif rel != "sweep.json":
            assert a[rel].read_bytes() == b[rel].read_bytes(), rel
    assert [without(r, WALL_KEYS) for r in local["runs"]] == [without(r, WALL_KEYS) for r in table["runs"]]
    assert json.loads((out / "sweep.json").read_text())["runs"] == table["runs"]
    skip = WALL_KEYS | {"backend", "scheduler", "jobs", "runs"}
    assert without(local, skip) == without(table, skip)
    assert table["parameter"] == "vehicle.load_mass_kg"
    assert table["values"] == [0.075, 0.080, 0.085, 0.090, 0.095]
    assert table["success"]["flown"] == 5 and table["errors"] == []
    check_png(out / "plots.png")


def test_grid_on_dask_rows_for_every_combination_and_heatmap(cluster, tmp_path, check_png):
    base = load_mission(EXAMPLES / "paper-mass.yaml")
    mass = S.Axis("vehicle.load_mass_kg", (0.0, 0.1), "m_l", "kg", ".2f", "m")  # 0 kg: invalid
    axes = (mass, S.Axis(S.MISMATCH, (0.8, 1.2), "mismatch", "", ".1f", "k"))
    base_file = tmp_path / "base.yaml"
    base_file.write_text("schema: longline.mission/1\nname: grid-base\nphases: full\n"
                         "landing_point: {x_m: 10.0, y_m: 0.0, z_m: 0.0}\nvehicle: {load_mass_kg: 0.085}\n")
    sd = S.SweepDef("grid", str(base_file), axes, "a 2 × 2 test grid", "heatmap", expect_all_stable=False)
    out = tmp_path / "grid"
    table = S.run_sweep(sd, out, dask=cluster.scheduler_address, progress=False)

    rows = table["runs"]
    combos = [(r["vehicle.load_mass_kg"], r["mismatch"]) for r in rows]
    assert combos == [(0.0, 0.8), (0.0, 1.2), (0.1, 0.8), (0.1, 1.2)]
    assert json.loads((out / "sweep.json").read_text()) == table
    assert [a["path"] for a in table["axes"]] == ["vehicle.load_mass_kg", "mismatch"]
    for r in rows[:2]:  # not flown: a row with the error naming the field
        assert r["status"] == "invalid" and r["success"] is False
        assert "vehicle.load_mass_kg" in r["error"] and "greater than 0" in r["error"]
        assert not (out / r["run"]).exists()
    for r, k in zip(rows[2:], (0.8, 1.2)):
        assert r["status"] in ("completed", "timeout", "diverged"), r
        assert r["error"] is None and isinstance(r["success"], bool)
        err = r["landing_error_m"] if r["landing_error_m"] is not None else float("inf")
        assert r["success"] == (r["status"] == "completed" and err < S.SUCCESS_LANDING_ERROR_M)
        flown = json.loads((out / r["run"] / "mission.json").read_text())
        v = flown["vehicle"]
        assert v["load_mass_kg"] == 0.1
        # the TRUE quadrotor is heavier / lighter; the companion's model stays nominal
        assert v["quad_mass_kg"] == pytest.approx(base.vehicle.quad_mass_kg * k)
        for ax in "xyz":
            nominal = getattr(base.vehicle, f"inertia_{ax}_kg_m2")
            assert v[f"inertia_{ax}_kg_m2"] == pytest.approx(nominal * k)
            if f"model_inertia_{ax}_kg_m2" in AutopilotParams.model_fields:
                assert flown["autopilot"][f"model_inertia_{ax}_kg_m2"] == pytest.approx(nominal)
        assert flown["companion"]["model"]["quad_mass_kg"] == base.companion.model.quad_mass_kg
        assert (out / r["run"] / "log.csv").stat().st_size > 0
    sc = table["success"]
    assert (sc["of"], sc["invalid"], sc["flown"]) == (4, 2, 2)
    assert sc["succeeded"] == sum(r["success"] for r in rows)
    assert [p["of"] for p in sc["by_panel"]] == [4]
    check_png(out / "heatmap.png", min_bytes=10_000)
    assert not (out / "plots.png").exists()


def test_worker_exception_is_reported_with_the_run_name(cluster):
    m = load_mission(EXAMPLES / "paper-fast.yaml")
    # a mission that passed validation but breaks on the worker (model_copy does not validate)
    bad = m.model_copy(update={"name": "broken-run", "sim": m.sim.model_copy(update={"physics_rate_hz": 0.0})})
    got: dict = {}
    with distributed.Client(cluster.scheduler_address, set_as_default=False) as client:
        B.execute_dask(client, [bad], False, got.__setitem__)
    assert list(got) == ["broken-run"]
    assert isinstance(got["broken-run"], ZeroDivisionError)
    row = S._row(S.SWEEPS["paper-fast"], S.Point("broken-run", (3.5,), bad), got["broken-run"])
    assert row["status"] == "error" and row["run"] == "broken-run" and "ZeroDivisionError" in row["error"]


def test_cli_sweep_on_dask(cluster, tmp_path, check_png):
    out = tmp_path / "fast"
    proc = subprocess.run(LONGLINE + ["sweep", "paper-fast", "--out", str(out), "--dask", cluster.scheduler_address],
                          capture_output=True, text=True, env=ENV, timeout=600)
    table = json.loads((out / "sweep.json").read_text())
    # a paper sweep exits 0 when every run is stable, else 1
    assert proc.returncode == (0 if all(r["stable"] for r in table["runs"]) else 1), detail(proc)
    assert table["errors"] == [], table["errors"]
    assert table["backend"] == "dask" and table["jobs"] == 2, (table["backend"], table["jobs"])
    assert [r["run"] for r in table["runs"]] == ["paper-fast-3.5"]
    assert (out / "paper-fast-3.5" / "summary.json").is_file()
    check_png(out / "plots.png")


BAD = {
    "unreachable": (["--dask", "tcp://127.0.0.1:{port}", "--dask-timeout-s", "2"], 3, "not reachable"),
    "bad-scheme": (["--dask", "foo://127.0.0.1:8786"], 2, "not a scheduler address"),
    "no-port": (["--dask", "tcp://127.0.0.1"], 2, "not a scheduler address"),
    "jobs-and-dask": (["--jobs", "2", "--dask", "tcp://127.0.0.1:{port}"], 2, "not both"),
    "timeout-0": (["--dask", "tcp://127.0.0.1:{port}", "--dask-timeout-s", "0"], 2, "--dask-timeout-s"),
    "no-base-mission": (["--mission", "{tmp}/nope.yaml"], 2, "does not exist"),
}


@pytest.mark.parametrize("key", list(BAD))
def test_cli_bad_dask_flags(key, tmp_path):
    args, code, text = BAD[key]
    port = free_tcp_port()  # nothing listens there
    out = tmp_path / "out"
    argv = [a.format(port=port, tmp=tmp_path) for a in args]
    res = CliRunner().invoke(app, ["sweep", "paper-mass", "--out", str(out), *argv])
    assert res.exit_code == code, (res.exit_code, res.output, res.exception)
    assert text in " ".join(res.stderr.split()), res.stderr
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception  # no crash
    assert not out.exists()


def test_robustness_definition():
    # issue 12: the grid grew (both controllers, mass guess, gusts, link latency and loss), and is
    # flown by longline.tools.robustness (tests/tools/test_robustness_sweep.py); the heat-map axes remain
    axes = {a.path: a.values for a in S.SWEEPS["robustness"].axes}
    assert axes["vehicle.load_mass_kg"] == (0.02, 0.05, 0.1, 0.2, 0.3)
    assert axes["betas.cruise_speed_m_s"] == (0.25, 1.0, 2.0, 3.5)
    assert len([p for p in axes if "wind" in p]) == 1 and (0.0, 2.5, 5.0) in axes.values()
    assert axes[S.MISMATCH] == (0.8, 1.0, 1.2)
    from longline.tools import robustness as R

    full = R.points("full")
    assert len(full) == 5 * 3 * 4 * 3 * 3 * 3 * 3 and len({p.index for p in full}) == len(full)
    base = S.base_mission(S.SWEEPS["robustness"])
    for p in (full[0], full[-1]):
        for c in R.CONTROLLERS:
            assert R.mission_of(base, p, c).companion.controller == c


@pytest.mark.filterwarnings("ignore:Port .* is already in use")
def test_cli_scheduler_without_workers_exits_3(tmp_path):
    out = tmp_path / "out"
    with distributed.LocalCluster(n_workers=0, processes=False, host="127.0.0.1", protocol="tcp",
                                  dashboard_address=None) as c:
        res = CliRunner().invoke(app, ["sweep", "paper-fast", "--out", str(out), "--dask", c.scheduler_address,
                                       "--dask-timeout-s", "2"])
    assert res.exit_code == 3, (res.output, res.exception)
    assert "has no workers" in " ".join(res.stderr.split()), res.stderr
    assert not out.exists()


def test_bad_definitions_are_refused_before_anything_runs(tmp_path):
    base = load_mission(EXAMPLES / "paper-mass.yaml")
    mass = S.Axis("vehicle.load_mass_kg", (0.1, 0.2), "m_l", "kg", ".2f", "m")
    for axes, text in [
        ((mass, S.Axis("vehicle.no_such_field_m", (1.0,), "x", "m", ".1f", "x")), "no field vehicle.no_such_field_m"),
        ((mass, S.Axis("vehicle.load_mass_kg", (0.3,), "m", "kg", ".1f", "n")), "appears twice"),
        ((S.Axis("vehicle.load_mass_kg", (0.101, 0.102), "m", "kg", ".2f", "m"),), "look alike"),
        ((mass, S.Axis(S.MISMATCH, (0.0, 1.0), "k", "", ".1f", "k")), "positive"),
    ]:
        sd = S.SweepDef("bad", str(EXAMPLES / "paper-mass.yaml"), axes, "-", "heatmap" if len(axes) > 1 else "overlay")
        with pytest.raises(S.SweepError, match=text):
            S.plan(sd, base)
        with pytest.raises(S.SweepError, match=text):
            S.run_sweep(sd, tmp_path / "out", progress=False)
        assert not (tmp_path / "out").exists()


def test_success_criteria():
    full = load_mission(EXAMPLES / "paper-mass.yaml")
    transit = load_mission(EXAMPLES / "paper-fast.yaml")
    ok = {"status": "completed", "stable": True, "landing_error_m": 0.01}
    assert S.success(ok, full)
    assert not S.success({**ok, "landing_error_m": 0.06}, full)
    assert not S.success({**ok, "status": "timeout"}, full)
    assert S.success({**ok, "min_body_z_m": None}, full)  # not reported: passes
    assert S.success({**ok, "min_body_z_m": -0.005}, full)  # within the ground tolerance
    assert not S.success({**ok, "min_body_z_m": -0.05}, full)  # a body went into the ground
    assert S.success({**ok, "landing_error_m": None}, transit)
    assert not S.success({**ok, "landing_error_m": None, "stable": False}, transit)
