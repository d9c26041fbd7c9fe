"""The README's commands and every example mission, run headless as real subprocesses.

Exit codes (README): 0 success, 1 the flight failed, 2 bad input (nothing was flown).
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import shlex
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from longline.records.columns import COLUMNS
from longline.tools.harness import detail
from mission.examples import EXAMPLES

REPO = Path(__file__).resolve().parents[2]
LONGLINE_EXE = Path(sys.executable).with_name("longline")
LONGLINE = [sys.executable, "-m", "longline"]
ENV = dict(os.environ, MPLBACKEND="Agg")
#: every example flies in process, but the ArduPilot one: it is scaled to arducopter's own vehicle and
#: flown against it (tests/processes/test_ardupilot_sitl.py); in process it times out after its
#: hand-over to ArduPilot's LAND, which the simulator does not have (docs/ardupilot.md)
EXAMPLE_FILES = sorted(p for p in EXAMPLES.glob("*.yaml") if p.stem != "ardupilot-slung-payload")
EXAMPLE_IDS = [p.stem for p in EXAMPLE_FILES]

SUMMARY_KEYS = {"sim_time_s", "wall_time_s", "realtime_factor", "final_location",
                "landing_error_m", "mass_settle_s", "mass_overshoot_kg",
                "max_load_pos_err_m_by_location", "max_psi_q", "max_psi_r", "peak_thrust_n",
                "stable"}


def run(args: list[str], cwd: Path | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(args, capture_output=True, text=True, env=ENV, cwd=cwd, timeout=timeout)


def flat(text: str) -> str:
    """Undo rich's wrapping at the terminal width."""
    return " ".join(text.split())


def read_log(path: Path) -> tuple[list[str], list[list[float]]]:
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], [[float(x) for x in r] for r in rows[1:]]


def check_summary(s: dict, label: str) -> None:
    missing = SUMMARY_KEYS - s.keys()
    assert not missing, f"{label}: summary.json lacks {sorted(missing)}"
    assert s["sim_time_s"] > 0 and s["wall_time_s"] > 0
    assert s["realtime_factor"] == pytest.approx(s["sim_time_s"] / s["wall_time_s"])
    assert s["stable"] is True, s
    assert s["peak_thrust_n"] > 0 and math.isfinite(s["peak_thrust_n"])
    assert 0 <= s["max_psi_q"] < 0.5 and 0 <= s["max_psi_r"] <= 2.0
    by_loc = s["max_load_pos_err_m_by_location"]
    assert by_loc and all(0 <= v < 1.0 for v in by_loc.values()), by_loc
    assert str(s["final_location"]) in by_loc
    assert len(s["mass_settle_s"]) == len(s["mass_overshoot_kg"]) >= 1


# --------------------------------------------------------------------------------------------
# --help
# --------------------------------------------------------------------------------------------
HELP = {
    None: ["sim", "sweep", "bench", "validate", "params"],
    "sim": ["mission file (.yaml, .yml or .json)", "--out", "--plot"],
    "sweep": ["paper-mass", "--out", "--jobs"],
    "bench": ["--quick", "--json"],
    "validate": ["mission file to check"],
    "params": ["--json"],
    "plant": ["--mavlink", "--clock", "--config", "--load-mass-kg", "--tlog", "--duration-s", "--stats"],
    "companion": ["--mavlink", "--vehicle", "--autopilot", "--zenoh", "--zenoh-config", "--mission", "--out"],
    "fly": ["--out", "--realtime", "--port"],
    "cmd": ["--vehicle", "--amount-kg", "--zenoh"],
    "monitor": ["--vehicle", "--record", "--duration-s"],
    "mission": ["upload"],
}


@pytest.mark.parametrize("command", list(HELP), ids=[c or "longline" for c in HELP])
def test_help(command):
    proc = run(LONGLINE + ([command] if command else []) + ["--help"])
    assert proc.returncode == 0, detail(proc)
    assert "Usage" in proc.stdout
    for word in HELP[command]:
        assert word in flat(proc.stdout), f"{word!r} not in help of {command}\n{proc.stdout}"


def test_help_via_entry_point():
    assert LONGLINE_EXE.exists(), f"no longline entry point next to {sys.executable}"
    proc = run([str(LONGLINE_EXE), "--help"])
    assert proc.returncode == 0, detail(proc)
    assert "Usage" in proc.stdout and "sweep" in proc.stdout


# --------------------------------------------------------------------------------------------
# longline sim on every example (flown two at a time, checked one test each)
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def example_runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("sims")

    def fly(path: Path):
        out = base / path.stem
        return run(LONGLINE + ["sim", str(path), "--out", str(out)]), out

    with ThreadPoolExecutor(max_workers=2) as pool:
        return dict(zip(EXAMPLE_IDS, pool.map(fly, EXAMPLE_FILES)))


#: the delay-tolerant tuning's estimate drifts 25 % high during the paper plant's landing descent
#: (measured, docs/faults.md); every other example ends within 2 % of the true mass
FINAL_MASS_REL = {"firefighting-robust": 0.3}


@pytest.mark.parametrize("stem", EXAMPLE_IDS)
def test_sim_example(example_runs, stem, check_png):
    from mission.schema import load_mission

    proc, out = example_runs[stem]
    assert proc.returncode == 0, detail(proc)
    m = load_mission(EXAMPLES / f"{stem}.yaml")

    header, rows = read_log(out / "log.csv")
    assert header == list(COLUMNS)
    assert len(rows) > 100
    assert all(len(r) == len(COLUMNS) for r in rows)
    c = {n: i for i, n in enumerate(COLUMNS)}
    realistic = m.plant.model == "realistic"
    n_finite = len(COLUMNS) if realistic else c["rotor1_n"]  # the paper plant logs no rotors
    assert all(math.isfinite(x) for r in rows for x in r[:n_finite])
    t = [r[c["t_s"]] for r in rows]
    assert t[0] == 0.0 and all(b > a for a, b in zip(t, t[1:]))
    # rows at sim.log_rate_hz (plus the last step)
    assert t[1] - t[0] == pytest.approx(1.0 / m.sim.log_rate_hz)

    s = json.loads((out / "summary.json").read_text())
    check_summary(s, stem)
    assert s["sim_time_s"] == pytest.approx(t[-1], abs=1e-6)
    last = rows[-1]
    assert s["final_location"] == int(last[c["location"]])
    # the true mass follows the mission's events and its route's releases
    drops = [e.mass_change_kg for e in m.events] + [d for _, d in m.route_releases]
    assert rows[0][c["mass_true_kg"]] == pytest.approx(m.vehicle.load_mass_kg)
    assert last[c["mass_true_kg"]] == pytest.approx(max(0.0, m.vehicle.load_mass_kg + sum(drops)))
    assert len(s["mass_settle_s"]) == 1 + len(drops)
    assert all(x is not None and x < 10.0 for x in s["mass_settle_s"]), s["mass_settle_s"]
    assert last[c["mass_est_kg"]] == pytest.approx(last[c["mass_true_kg"]], rel=FINAL_MASS_REL.get(stem, 0.02))
    if m.phases == "full":
        assert s["final_location"] == (14 if realistic else 8)  # realistic: the quad landed, motors off
        assert s["landing_error_m"] is not None and s["landing_error_m"] < 0.05
        assert math.hypot(last[c["load_x_m"]] - m.landing.x_m,
                          last[c["load_y_m"]] - m.landing.y_m) == pytest.approx(
            s["landing_error_m"], abs=1e-6)
    else:
        assert s["landing_error_m"] is None
        assert s["final_location"] != 8
        along = math.hypot(last[c["load_x_m"]] - m.start.x_m, last[c["load_y_m"]] - m.start.y_m)
        assert m.betas.transit_end_m <= along < m.betas.transit_end_m + 0.1

    check_png(out / "plots.png")

    # stdout: the printed summary is the JSON of the same figures
    printed = json.loads(proc.stdout)
    assert printed["stable"] is True and printed["final_location"] == s["final_location"]
    assert printed["sim_time_s"] == pytest.approx(s["sim_time_s"])


def test_readme_setup_command(tmp_path, check_png):
    """The README's second set-up command, exactly as written, from a copy of the repo layout."""
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    block = re.search(r"## Set up and run\n.*?```bash\n(.*?)```", readme, re.S)
    assert block, "README has no 'Set up and run' bash block"
    lines = [ln.strip() for ln in block.group(1).splitlines() if ln.strip()]
    assert len(lines) == 2 and lines[0].startswith("python3 -m venv .venv && .venv/bin/python -m pip install -e")
    command = lines[1]
    assert command == ".venv/bin/longline fly mission/examples/paper-mass.yaml --out runs/paper-mass"

    shutil.copytree(EXAMPLES, tmp_path / "mission" / "examples",
                    ignore=shutil.ignore_patterns("__pycache__", "*.py"))
    argv = shlex.split(command)
    assert argv[0] == ".venv/bin/longline"  # this test's venv stands in for the clone's .venv
    assert LONGLINE_EXE.exists(), f"no longline entry point next to {sys.executable}"
    proc = run([str(LONGLINE_EXE)] + argv[1:], cwd=tmp_path)
    assert proc.returncode == 0, detail(proc)

    out = tmp_path / "runs" / "paper-mass"
    header, rows = read_log(out / "log.csv")
    assert header == list(COLUMNS) and len(rows) > 100
    s = json.loads((out / "summary.json").read_text())
    check_summary(s, "README")
    assert s["harness"] == "mavlink" and s["landing_error_m"] < 0.02
    assert (out / "plots.png").stat().st_size > 20_000 and (out / "plant.tlog").stat().st_size > 0
    assert s["final_location"] == 8 and s["landing_error_m"] < 0.05
    # the 0.02 kg drop at x = 5 m: two settling figures, true masses 0.085 then 0.065
    assert s["mass_true_kg"] == pytest.approx([0.085, 0.065])
    check_png(out / "plots.png")


# --------------------------------------------------------------------------------------------
# sweeps
# --------------------------------------------------------------------------------------------
def check_sweep(out: Path, name: str, values: list[float], transit: bool, check_png) -> dict:
    table = json.loads((out / "sweep.json").read_text())
    assert table["sweep"] == name
    assert table["parameter"] == "betas.cruise_speed_m_s"
    assert table["values"] == pytest.approx(values)
    assert len(table["runs"]) == len(values)
    assert table["wall_time_s"] > 0
    for row, v in zip(table["runs"], values):
        assert row["betas.cruise_speed_m_s"] == pytest.approx(v)
        assert row["status"] == "completed" and row["stable"] is True, row
        run_dir = out / row["run"]
        s = json.loads((run_dir / "summary.json").read_text())
        check_summary(s, row["run"])
        assert s["mission"] == row["run"]
        assert s["final_location"] == row["final_location"]
        if transit:
            assert s["final_location"] != 8 and s["landing_error_m"] is None
        flown = json.loads((run_dir / "mission.json").read_text())
        assert flown["betas"]["cruise_speed_m_s"] == pytest.approx(v)
        assert (run_dir / "log.csv").is_file()
    run_dirs = sorted(p.name for p in out.iterdir() if p.is_dir())
    assert run_dirs == sorted(r["run"] for r in table["runs"])
    check_png(out / "plots.png")
    return table


def test_sweep_paper_velocity(tmp_path, check_png):
    out = tmp_path / "sv"
    proc = run(LONGLINE + ["sweep", "paper-velocity", "--out", str(out), "--jobs", "2"])
    assert proc.returncode == 0, detail(proc)
    table = check_sweep(out, "paper-velocity", [0.25, 0.30, 0.35, 0.40, 0.45], transit=True, check_png=check_png)
    assert table["jobs"] == 2
    assert table["figure"] == "Figures 6-7"


def test_sweep_paper_fast(tmp_path, check_png):
    out = tmp_path / "sf"
    proc = run(LONGLINE + ["sweep", "paper-fast", "--out", str(out)])
    assert proc.returncode == 0, detail(proc)
    table = check_sweep(out, "paper-fast", [3.5], transit=True, check_png=check_png)
    assert table["figure"] == "Figure 8"
    # the load reached the transit end at 60 m, cruising near 3.5 m/s
    header, rows = read_log(out / table["runs"][0]["run"] / "log.csv")
    c = {n: i for i, n in enumerate(header)}
    assert rows[-1][c["load_x_m"]] >= 60.0
    assert rows[-1][c["load_vx_m_s"]] == pytest.approx(3.5, rel=0.05)


# --------------------------------------------------------------------------------------------
# params, validate
# --------------------------------------------------------------------------------------------
def test_params_json():
    proc = run(LONGLINE + ["params", "--json"])
    assert proc.returncode == 0, detail(proc)
    rows = json.loads(proc.stdout)
    assert isinstance(rows, list) and len(rows) > 30
    for r in rows:
        assert {"name", "default", "unit", "min", "max"} <= r.keys(), r
    names = [r["name"] for r in rows]
    assert len(names) == len(set(names))
    by = {r["name"]: r for r in rows}
    expect = {
        "vehicle.load_mass_kg": (0.085, "kg", 0.0, 100.0),
        "vehicle.quad_mass_kg": (0.42, "kg", 0.0, 100.0),
        "vehicle.cable_length_m": (0.75, "m", 0.0, 50.0),
        "betas.cruise_speed_m_s": (0.35, "m/s", 0.0, 20.0),
        "betas.landing_distance_m": (10.0, "m", 0.0, 1e4),
        "companion.rate_hz": (250.0, "Hz", 10.0, 2000.0),
        "companion.gains.k1": (0.5, "N/m", 0.0, 1e3),
        "companion.estimator.initial_mass_kg": (0.0, "kg", 0.0, 100.0),
        "autopilot.k5": (1e-4, None, 0.0, 1.0),
        "autopilot.epsilon": (1e-2, "-", 0.0, 1.0),
        "sim.physics_rate_hz": (1000.0, "Hz", 100.0, 20000.0),
    }
    for name, (default, unit, lo, hi) in expect.items():
        r = by[name]
        assert r["default"] == pytest.approx(default), r
        if unit is not None:
            assert r["unit"] == unit, r
        assert (r["min"], r["max"]) == (pytest.approx(lo), pytest.approx(hi)), r
    # every numeric default lies inside its declared range
    for r in rows:
        d = r["default"]
        if isinstance(d, (int, float)) and not isinstance(d, bool):
            if r["min"] is not None:
                assert d >= r["min"], r
            if r["max"] is not None:
                assert d <= r["max"], r


def test_params_table():
    # wide terminal: rich truncates cells to fit 80 columns when not on a terminal
    proc = subprocess.run(LONGLINE + ["params"], capture_output=True, text=True,
                          env=dict(ENV, COLUMNS="300"), timeout=300)
    assert proc.returncode == 0, detail(proc)
    for name in ("vehicle.load_mass_kg", "betas.cruise_speed_m_s", "companion.gains.k1",
                 "companion.estimator.max_mass_kg", "sim.max_duration_s", "autopilot.k6"):
        assert name in proc.stdout, name
    assert "mission parameters" in proc.stdout


@pytest.mark.parametrize("stem", EXAMPLE_IDS)
def test_validate_example(stem):
    from mission.schema import load_mission

    path = EXAMPLES / f"{stem}.yaml"
    m = load_mission(path)
    proc = run(LONGLINE + ["validate", str(path)])
    assert proc.returncode == 0, detail(proc)
    text = flat(proc.stdout)
    assert f"{path}: ok" in text, text
    assert m.name in text and m.phases in text
    assert f"{m.distance_m:.2f} m" in text
    planned = re.search(r"planned ([0-9.]+) s", text)
    assert planned and 0 < float(planned.group(1)) < m.sim.max_duration_s, text
    assert text.count("→") >= 2
    assert ("8 FA-HLZ" in text) == (m.phases == "full"), text
    assert proc.stderr.strip() == ""


def test_validate_relative_path(tmp_path):
    shutil.copy(EXAMPLES / "paper-mass.yaml", tmp_path / "paper-mass.yaml")
    proc = run(LONGLINE + ["validate", "paper-mass.yaml"], cwd=tmp_path)
    assert proc.returncode == 0, detail(proc)
    assert "paper-mass.yaml: ok" in flat(proc.stdout)


def test_validate_mission_name_with_brackets(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text('schema: longline.mission/1\nname: "[/x]"\n')
    proc = run(LONGLINE + ["validate", str(path)])
    assert proc.returncode == 0, detail(proc)
    assert "[/x]" in proc.stdout


# --------------------------------------------------------------------------------------------
# bad flags: exit 2, nothing created
# --------------------------------------------------------------------------------------------
BAD_FLAGS = {
    "jobs-0": (["sweep", "paper-mass", "--jobs", "0"], "--jobs"),
    "jobs-0-with-out": (["sweep", "paper-mass", "--jobs", "0", "--out", "{out}"], "--jobs"),
    "jobs-negative": (["sweep", "paper-velocity", "--jobs", "-1", "--out", "{out}"], "--jobs"),
    "no-such-sweep": (["sweep", "no-such-sweep", "--out", "{out}"], "no-such-sweep"),
    "sweep-without-out": (["sweep", "paper-fast"], "--out"),
    "sim-without-out": (["sim", str(EXAMPLES / "paper-mass.yaml")], "--out"),
    "sim-without-mission": (["sim", "--out", "{out}"], "Missing argument"),
    "unknown-command": (["fly", str(EXAMPLES / "paper-mass.yaml")], "fly"),
    "unknown-option": (["validate", "--strict", str(EXAMPLES / "paper-mass.yaml")], "--strict"),
    # spinning (docs/performance.md "Spinning") is for lockstep only, and bounded
    "fly-realtime-spin": (["fly", str(EXAMPLES / "paper-mass.yaml"), "--out", "{out}", "--realtime", "--spin-us", "500"],
                          "--spin-us 500: only in lockstep"),
    "plant-realtime-spin": (["plant", "--clock", "realtime", "--spin-us", "500"], "--spin-us 500: only with --clock lockstep"),
    "companion-spin-negative": (["companion", "--spin-us", "-5"], "--spin-us"),
    "plant-cpu-not-allowed": (["plant", "--cpu", "4096"], "--cpu 4096: this process may run on CPU"),
}


@pytest.fixture(scope="module")
def bad_flag_runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("flags")

    def go(item):
        key, (args, _) = item
        out = base / key / "d"
        (base / key).mkdir()
        argv = [a.replace("{out}", str(out)) for a in args]
        return key, (run(LONGLINE + argv, cwd=base / key), out)

    with ThreadPoolExecutor(max_workers=3) as pool:
        return dict(pool.map(go, BAD_FLAGS.items()))


@pytest.mark.parametrize("key", list(BAD_FLAGS))
def test_bad_flag_exits_2(bad_flag_runs, key):
    proc, out = bad_flag_runs[key]
    assert proc.returncode == 2, detail(proc)
    assert BAD_FLAGS[key][1] in flat(proc.stderr), detail(proc)
    assert "Traceback" not in proc.stderr
    assert not out.exists()
    assert list(out.parent.iterdir()) == []  # nothing written in the working directory either


def test_sim_out_is_a_file_exits_2(tmp_path):
    out = tmp_path / "afile"
    out.write_text("")
    proc = run(LONGLINE + ["sim", str(EXAMPLES / "paper-velocity.yaml"), "--out", str(out)])
    assert proc.returncode == 2, detail(proc)
    assert "Traceback" not in proc.stderr


# --------------------------------------------------------------------------------------------
# bench --quick
# --------------------------------------------------------------------------------------------
def test_bench_quick_json():
    proc = run(LONGLINE + ["bench", "--quick", "--json"])
    assert proc.returncode == 0, detail(proc)
    res = json.loads(proc.stdout)
    for key in ("plant_step_us", "companion_step_us", "realtime_factor", "sweep_wall_time_s"):
        assert key in res, f"{key} missing from {sorted(res)}"
        assert isinstance(res[key], float) and math.isfinite(res[key]) and res[key] > 0, (key, res[key])
    # a compiled step is far below a millisecond; the paper mission runs faster than real time
    assert res["plant_step_us"] < 1000 and res["companion_step_us"] < 1000
    assert res["realtime_factor"] > 1.0
    assert res["sweep_runs"] == 5
