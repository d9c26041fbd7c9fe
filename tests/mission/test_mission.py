"""Mission loading and validation: ``mission.schema.load_mission`` and the CLI's handling of
bad mission files (``longline validate`` / ``longline sim`` as real subprocesses).

A bad mission must raise :class:`MissionError` naming the offending field, and through the CLI
exit with code 2, print the field on stderr and fly nothing (create nothing in ``--out``).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import yaml

from companion.params import Betas
from mission.examples import EXAMPLES
from mission.schema import SCHEMA, Mission, MissionError, load_mission, parse_mission

LONGLINE = [sys.executable, "-m", "longline"]
ENV = dict(os.environ, MPLBACKEND="Agg")

HEAD = "schema: longline.mission/1\nname: bad\n"


def _example_text(name: str) -> str:
    return (EXAMPLES / name).read_text(encoding="utf-8")


# --------------------------------------------------------------------------------------------
# Bad missions: (id, file name, file text or None for "no such file", fields the message must
# name at the start of one of its lines, further substrings the message must contain).
# --------------------------------------------------------------------------------------------
BAD = [
    # unknown fields
    ("unknown-top", "m.yaml", HEAD + "colour: red\n", ["colour"], []),
    ("unknown-nested", "m.yaml", HEAD + "vehicle: {load_masss_kg: 0.085}\n",
     ["vehicle.load_masss_kg"], []),
    ("unknown-deep", "m.yaml", HEAD + "companion: {estimator: {initial_mass: 0.0}}\n",
     ["companion.estimator.initial_mass"], []),
    ("unknown-beta", "m.yaml", HEAD + "betas: {beta12: 1.0}\n", ["betas.beta12"], []),
    ("unknown-event-field", "m.yaml",
     HEAD + "events: [{at_time_s: 5.0, mass_change_kg: -0.01, when: now}]\n",
     ["events.0.when"], []),
    # wrong types
    ("type-string-for-float", "m.yaml", HEAD + 'betas: {cruise_speed_m_s: "fast"}\n',
     ["betas.cruise_speed_m_s"], ["'fast'"]),
    ("type-quoted-number", "m.yaml", HEAD + 'vehicle: {load_mass_kg: "0.085"}\n',
     ["vehicle.load_mass_kg"], ["'0.085'"]),
    ("type-bool-for-float", "m.yaml", HEAD + "betas: {cruise_speed_m_s: true}\n",
     ["betas.cruise_speed_m_s"], []),
    ("type-scalar-for-block", "m.yaml", HEAD + "start: 5\n", ["start"], []),
    ("type-phases", "m.yaml", HEAD + "phases: landing\n", ["phases"], ["'landing'"]),
    ("type-schema", "m.yaml", "schema: longline.mission/2\n", ["schema"], []),
    # negative / zero masses
    ("negative-load-mass", "m.yaml", HEAD + "vehicle: {load_mass_kg: -0.1}\n",
     ["vehicle.load_mass_kg"], ["-0.1"]),
    ("zero-load-mass", "m.yaml", HEAD + "vehicle: {load_mass_kg: 0.0}\n",
     ["vehicle.load_mass_kg"], []),
    ("negative-initial-estimate", "m.yaml",
     HEAD + "companion: {estimator: {initial_mass_kg: -1}}\n",
     ["companion.estimator.initial_mass_kg"], ["-1"]),
    ("negative-quad-mass", "m.yaml", HEAD + "vehicle: {quad_mass_kg: -0.42}\n",
     ["vehicle.quad_mass_kg"], []),
    # NaN and infinity
    ("nan-mass", "m.yaml", HEAD + "vehicle: {load_mass_kg: .nan}\n",
     ["vehicle.load_mass_kg"], ["nan"]),
    ("nan-beta", "m.yaml", HEAD + "betas: {cruise_speed_m_s: .NaN}\n",
     ["betas.cruise_speed_m_s"], []),
    ("inf-beta", "m.yaml", HEAD + "betas: {cruise_speed_m_s: .inf}\n",
     ["betas.cruise_speed_m_s"], ["inf"]),
    ("minus-inf-start", "m.yaml", HEAD + "start: {x_m: -.inf}\n", ["start.x_m"], []),
    ("inf-event-time", "m.yaml", HEAD + "events: [{at_time_s: .inf, mass_change_kg: -0.01}]\n",
     ["events.0.at_time_s"], []),
    ("nan-json", "m.json", '{"schema": "longline.mission/1", "vehicle": {"load_mass_kg": NaN}}',
     ["vehicle.load_mass_kg"], []),
    ("inf-json", "m.json", '{"betas": {"climb_rate_m_s": Infinity}}',
     ["betas.climb_rate_m_s"], []),
    # unreachable landing points
    ("landing-too-far", "m.yaml", HEAD + "landing_point: {x_m: 1000.0, y_m: 0.0, z_m: 0.0}\n",
     ["landing_point"], ["sim.max_duration_s"]),
    ("max-duration-too-short", "m.yaml", HEAD + "sim: {max_duration_s: 30.0}\n",
     ["landing_point"], ["sim.max_duration_s"]),
    ("transit-end-too-far", "m.yaml", HEAD + "phases: transit\nbetas: {transit_end_m: 500.0}\n"
     "landing_point: {x_m: 600.0, y_m: 0.0, z_m: 0.0}\n",
     ["betas.transit_end_m"], ["sim.max_duration_s"]),
    ("transit-end-beyond-landing-point", "m.yaml", HEAD + "phases: transit\nbetas: {transit_end_m: 50.0}\n",
     ["betas.transit_end_m"], ["beyond the landing point"]),
    ("landing-in-the-air", "m.yaml", HEAD + "landing_point: {x_m: 10.0, y_m: 0.0, z_m: 1.0}\n",
     ["landing_point.z_m"], []),
    ("landing-below-raised-start", "m.yaml",
     HEAD + "start: {x_m: 0.0, y_m: 0.0, z_m: 2.0}\n"
            "landing_point: {x_m: 10.0, y_m: 0.0, z_m: 0.0}\n",
     ["landing_point.z_m"], []),
    ("landing-equals-start", "m.yaml",
     HEAD + "start: {x_m: 1.0, y_m: 2.0, z_m: 0.0}\n"
            "landing_point: {x_m: 1.0, y_m: 2.0, z_m: 0.0}\n",
     ["landing_point"], []),
    ("full-at-3.5-m-s", "m.yaml", HEAD + "phases: full\nbetas: {cruise_speed_m_s: 3.5}\n",
     ["betas.cruise_speed_m_s"], ["3.5"]),
    ("paper-fast-as-full", "m.yaml",
     _example_text("paper-fast.yaml").replace("phases: transit", "phases: full"),
     ["betas.cruise_speed_m_s"], []),
    # mass events
    ("event-empties-load", "m.yaml",
     HEAD + "vehicle: {load_mass_kg: 0.085}\n"
            "events: [{at_time_s: 5.0, mass_change_kg: -0.085}]\n",
     ["events.0.mass_change_kg"], []),
    ("second-event-empties-load", "m.yaml",
     HEAD + "vehicle: {load_mass_kg: 0.085}\n"
            "events:\n  - {at_time_s: 5.0, mass_change_kg: -0.03}\n"
            "  - {at_load_along_m: 6.0, mass_change_kg: -0.06}\n",
     ["events.1.mass_change_kg"], []),
    ("event-two-triggers", "m.yaml",
     HEAD + "events: [{at_time_s: 5.0, at_load_along_m: 5.0, mass_change_kg: -0.01}]\n",
     ["events.0"], ["at_time_s", "at_load_along_m"]),
    ("event-no-trigger", "m.yaml", HEAD + "events: [{mass_change_kg: -0.01}]\n",
     ["events.0"], ["at_time_s", "at_load_along_m"]),
    ("events-not-a-list", "m.yaml", HEAD + "events: {at_time_s: 5.0}\n", ["events"], []),
    # estimator and rates
    ("estimator-bounds-inverted", "m.yaml",
     HEAD + "companion: {estimator: {min_mass_kg: 0.5, max_mass_kg: 0.2, initial_mass_kg: 0.3}}\n",
     ["companion.estimator"], ["min_mass_kg", "max_mass_kg"]),
    ("companion-rate-not-divisor", "m.yaml", HEAD + "companion: {rate_hz: 300.0}\n",
     ["companion.rate_hz"], ["sim.physics_rate_hz"]),
    ("companion-faster-than-physics", "m.yaml",
     HEAD + "sim: {physics_rate_hz: 1000.0}\ncompanion: {rate_hz: 2000.0}\n",
     ["companion.rate_hz"], []),
    ("betas-heights", "m.yaml", HEAD + "betas: {touchdown_height_m: 0.6}\n", ["betas"],
     ["touchdown_height_m", "liftoff_height_m"]),
    # files that are not missions
    ("yaml-syntax", "m.yaml", "name: [unclosed\n", [], ["not valid YAML", "line"]),
    ("yaml-syntax-mapping", "m.yaml", "name: a: b\n", [], ["not valid YAML", "line 1"]),
    ("json-syntax", "m.json", '{"name": "x",}', [], ["not valid JSON", "line 1"]),
    ("yaml-list", "m.yaml", "- name: a\n- name: b\n", [], ["mapping", "list"]),
    ("yaml-scalar", "m.yaml", "42\n", [], ["mapping", "int"]),
    ("json-list", "m.json", '[{"name": "a"}]', [], ["mapping", "list"]),
    ("missing-file", "nope.yaml", None, [], ["cannot read"]),
    ("empty-yaml", "m.yaml", "", [], ["mapping"]),
    ("comment-only-yaml", "m.yaml", "# nothing here\n", [], ["mapping"]),
    ("empty-json", "m.json", "", [], ["empty file"]),
]
BAD_IDS = [c[0] for c in BAD]
BAD_BY_ID = {c[0]: c for c in BAD}
# the cases also run through the CLI (two subprocesses each; the rest only through
# load_mission, to keep the run time down)
CLI_IDS = [
    "unknown-top", "unknown-nested", "type-string-for-float", "negative-load-mass",
    "negative-initial-estimate", "nan-mass", "inf-beta", "nan-json", "landing-too-far",
    "max-duration-too-short", "landing-in-the-air", "landing-equals-start", "full-at-3.5-m-s",
    "event-empties-load", "event-two-triggers", "event-no-trigger", "estimator-bounds-inverted",
    "companion-rate-not-divisor", "yaml-syntax", "json-syntax", "yaml-list", "missing-file",
    "empty-yaml", "empty-json",
]
assert set(CLI_IDS) <= set(BAD_IDS)


def _write(dirpath: Path, fname: str, text: str | None) -> Path:
    dirpath.mkdir(parents=True, exist_ok=True)
    p = dirpath / fname
    if text is not None:
        p.write_text(text, encoding="utf-8")
    return p


def _names_field(message: str, field: str) -> bool:
    """The message has a line ``<field>: ...`` (model-level checks prefix ``(mission): ``)."""
    pat = re.compile(rf"^(error: )?(\(mission\): )?{re.escape(field)}: ")
    return any(pat.match(line.strip()) for line in message.splitlines())


@pytest.mark.parametrize("case_id", BAD_IDS)
def test_bad_mission_raises_naming_the_field(tmp_path, case_id):
    _, fname, text, fields, substrings = BAD_BY_ID[case_id]
    path = _write(tmp_path, fname, text)
    with pytest.raises(MissionError) as exc:
        load_mission(path)
    msg = str(exc.value)
    assert str(path) in msg, msg  # the file is named
    for field in fields:
        assert _names_field(msg, field), f"{field!r} not named in:\n{msg}"
    for s in substrings:
        assert s in msg, f"{s!r} not in:\n{msg}"


def test_bad_mission_accepts_string_path(tmp_path):
    path = _write(tmp_path, "m.yaml", HEAD + "vehicle: {load_mass_kg: -0.1}\n")
    with pytest.raises(MissionError, match=r"vehicle\.load_mass_kg"):
        load_mission(str(path))


def test_every_offending_field_is_named(tmp_path):
    path = _write(tmp_path, "m.yaml", HEAD + "colour: red\nvehicle: {load_mass_kg: -1.0}\n"
                                             'betas: {cruise_speed_m_s: "fast"}\n')
    with pytest.raises(MissionError) as exc:
        load_mission(path)
    msg = str(exc.value)
    for field in ("colour", "vehicle.load_mass_kg", "betas.cruise_speed_m_s"):
        assert _names_field(msg, field), f"{field!r} not named in:\n{msg}"


def test_mission_error_is_a_value_error():
    assert issubclass(MissionError, ValueError)
    with pytest.raises(MissionError, match="mapping"):
        parse_mission(["not", "a", "mapping"])


def test_event_order_cannot_hide_an_empty_load(tmp_path):
    # in flight: t = 5 s: 0.085 - 0.1 < 0 (the kernel clamps the mass to 1e-9 and the flight
    # diverges); the list order (+0.05 first) hides it from validation
    path = _write(tmp_path, "m.yaml", HEAD + "vehicle: {load_mass_kg: 0.085}\nevents:\n"
                  "  - {at_time_s: 20.0, mass_change_kg: 0.05}\n"
                  "  - {at_time_s: 5.0, mass_change_kg: -0.1}\n")
    with pytest.raises(MissionError, match=r"events\.\d\.mass_change_kg"):
        load_mission(path)


# --------------------------------------------------------------------------------------------
# The same bad files through the CLI: exit 2, field on stderr, nothing created in --out.
# All subprocesses are started up front (a few at a time) and checked by the tests below.
# --------------------------------------------------------------------------------------------
def _run(args: list[str], cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(args, capture_output=True, text=True, env=ENV, cwd=cwd, timeout=300)


@pytest.fixture(scope="module")
def cli_bad_runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("cli_bad")
    jobs = {}
    for case_id in CLI_IDS:
        _, fname, text, _, _ = BAD_BY_ID[case_id]
        d = base / case_id
        path = _write(d, fname, text)
        out = d / "out"
        jobs[(case_id, "validate")] = (LONGLINE + ["validate", str(path)], out)
        jobs[(case_id, "sim")] = (LONGLINE + ["sim", str(path), "--out", str(out)], out)
    with ThreadPoolExecutor(max_workers=4) as pool:
        futs = {k: pool.submit(_run, argv) for k, (argv, _) in jobs.items()}
        return {k: (f.result(), jobs[k][1]) for k, f in futs.items()}


@pytest.mark.parametrize("command", ["validate", "sim"])
@pytest.mark.parametrize("case_id", CLI_IDS)
def test_cli_rejects_bad_mission(cli_bad_runs, case_id, command):
    _, _, _, fields, substrings = BAD_BY_ID[case_id]
    proc, out = cli_bad_runs[(case_id, command)]
    detail = f"stdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    assert proc.returncode == 2, detail
    assert "Traceback" not in proc.stderr, detail
    assert "error:" in proc.stderr, detail
    flat = " ".join(proc.stderr.split())  # rich wraps stderr at the terminal width
    for s in fields + substrings:
        assert s in flat, f"{s!r} missing\n{detail}"
    assert " ok " not in proc.stdout and "ok —" not in proc.stdout, detail
    assert not out.exists(), f"{command} created {out}: {list(out.iterdir())}"


def test_cli_sim_bad_mission_leaves_existing_out_dir_empty(tmp_path):
    path = _write(tmp_path, "m.yaml", HEAD + "vehicle: {load_mass_kg: -0.1}\n")
    out = tmp_path / "out"
    out.mkdir()
    proc = _run(LONGLINE + ["sim", str(path), "--out", str(out)])
    assert proc.returncode == 2, proc.stderr
    assert "vehicle.load_mass_kg" in proc.stderr
    assert list(out.iterdir()) == []


def test_cli_entry_point_rejects_bad_mission(tmp_path):
    exe = Path(sys.executable).with_name("longline")
    assert exe.exists(), f"no longline entry point next to {sys.executable}"
    path = _write(tmp_path, "m.yaml", HEAD + "vehicle: {load_masss_kg: 0.085}\n")
    out = tmp_path / "out"
    proc = subprocess.run([str(exe), "sim", str(path), "--out", str(out)], capture_output=True,
                          text=True, env=ENV, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert "vehicle.load_masss_kg" in proc.stderr
    assert not out.exists()


def test_cli_prints_bracketed_text_of_the_message(tmp_path):
    path = _write(tmp_path, "m.yaml", HEAD + "companion: {estimator: {initial_mass_kg: 2.0}}\n")
    proc = _run(LONGLINE + ["validate", str(path)])
    assert proc.returncode == 2
    assert "companion.estimator" in proc.stderr
    assert "[min_mass_kg, max_mass_kg]" in proc.stderr, proc.stderr


def test_cli_bad_mission_with_closing_tag_in_message_exits_2(tmp_path):
    path = _write(tmp_path, "m.yaml", HEAD + '"[/x]": 1\n')
    proc = _run(LONGLINE + ["validate", str(path)])
    assert proc.returncode == 2, proc.stderr
    assert "[/x]" in proc.stderr


# --------------------------------------------------------------------------------------------
# Good missions
# --------------------------------------------------------------------------------------------
EXAMPLE_FILES = sorted(p for p in EXAMPLES.iterdir() if p.suffix in (".yaml", ".yml", ".json"))


def test_examples_present():
    names = {p.name for p in EXAMPLE_FILES}
    assert {"paper-mass.yaml", "paper-velocity.yaml", "paper-fast.yaml",
            "firefighting.yaml"} <= names


@pytest.mark.parametrize("path", EXAMPLE_FILES, ids=[p.name for p in EXAMPLE_FILES])
def test_every_example_loads(path):
    m = load_mission(path)
    assert isinstance(m, Mission)
    assert m.schema_ == SCHEMA
    assert m.name
    assert m.distance_m >= 0.05
    assert m.vehicle.load_mass_kg + sum(e.mass_change_kg for e in m.events) > 0.0


def test_example_values():
    pm = load_mission(EXAMPLES / "paper-mass.yaml")
    assert (pm.name, pm.phases) == ("paper-mass", "full")
    assert (pm.landing.x_m, pm.landing.y_m, pm.landing.z_m) == (10.0, 0.0, 0.0)
    assert pm.vehicle.load_mass_kg == 0.085
    assert pm.companion.estimator.initial_mass_kg == 0.0
    assert len(pm.events) == 1
    assert (pm.events[0].at_time_s, pm.events[0].at_load_along_m,
            pm.events[0].mass_change_kg) == (None, 5.0, -0.02)

    pv = load_mission(EXAMPLES / "paper-velocity.yaml")
    assert (pv.name, pv.phases) == ("paper-velocity", "transit")
    assert pv.betas.cruise_speed_m_s == 0.35  # written as beta2
    assert pv.betas.transit_end_m == 8.7

    pf = load_mission(EXAMPLES / "paper-fast.yaml")
    assert (pf.name, pf.phases) == ("paper-fast", "transit")
    assert pf.betas.cruise_speed_m_s == 3.5
    assert pf.betas.transit_end_m == 60.0

    ff = load_mission(EXAMPLES / "firefighting.yaml")
    assert (ff.name, ff.phases) == ("firefighting", "full")
    assert ff.distance_m == pytest.approx(8.0)
    assert ff.vehicle.load_mass_kg == 0.095
    assert ff.betas.cruise_speed_m_s == 0.4
    assert [(e.at_time_s, e.mass_change_kg) for e in ff.events] == [(20.0, -0.04)]


YAML_FORM = """\
schema: longline.mission/1
name: pair
phases: full
start: {x_m: 1.0, y_m: -2.0, z_m: 0.5}
landing_point: {x_m: 7.0, y_m: 6.0, z_m: 0.5}
betas: {cruise_speed_m_s: 0.3, beta11: 0.09}
vehicle: {load_mass_kg: 0.09, cable_length_m: 0.8}
companion:
  rate_hz: 200.0
  estimator: {initial_mass_kg: 0.01, max_mass_kg: 0.5}
  gains: {k1: 0.6}
events:
  - {at_time_s: 12.0, mass_change_kg: -0.03}
  - {at_load_along_m: 7.5, mass_change_kg: 0.01}
sim: {physics_rate_hz: 800.0, hold_after_touchdown_s: 5.0}
"""

JSON_FORM = """\
{
  "schema": "longline.mission/1",
  "name": "pair",
  "phases": "full",
  "start": {"x_m": 1.0, "y_m": -2.0, "z_m": 0.5},
  "landing_point": {"x_m": 7.0, "y_m": 6.0, "z_m": 0.5},
  "betas": {"cruise_speed_m_s": 0.3, "beta11": 0.09},
  "vehicle": {"load_mass_kg": 0.09, "cable_length_m": 0.8},
  "companion": {"rate_hz": 200.0,
                "estimator": {"initial_mass_kg": 0.01, "max_mass_kg": 0.5},
                "gains": {"k1": 0.6}},
  "events": [{"at_time_s": 12.0, "mass_change_kg": -0.03},
             {"at_load_along_m": 7.5, "mass_change_kg": 0.01}],
  "sim": {"physics_rate_hz": 800.0, "hold_after_touchdown_s": 5.0}
}
"""


def test_json_and_yaml_forms_are_equal(tmp_path):
    y = load_mission(_write(tmp_path, "m.yaml", YAML_FORM))
    j = load_mission(_write(tmp_path, "m.json", JSON_FORM))
    yml = load_mission(_write(tmp_path, "m.yml", YAML_FORM))
    assert y == j == yml
    assert y != Mission()
    assert y.betas.forward_decel_m_s2 == 0.09
    assert y.companion.gains.k1 == 0.6 and y.sim.physics_rate_hz == 800.0
    assert y.distance_m == pytest.approx(10.0)
    assert [e.at_load_along_m for e in y.events] == [None, 7.5]


@pytest.mark.parametrize("path", EXAMPLE_FILES, ids=[p.name for p in EXAMPLE_FILES])
def test_example_as_json_equals_yaml(tmp_path, path):
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    jpath = _write(tmp_path, path.stem + ".json", json.dumps(data))
    assert load_mission(jpath) == load_mission(path)


# paper name -> (descriptive name, Table 4 value, a different value the automaton can fly)
BETAS = {
    "beta1": ("liftoff_height_m", 0.5, 0.6),
    "beta2": ("cruise_speed_m_s", 0.35, 0.3),
    "beta3": ("transit_end_m", 8.7, 8.0),
    "beta4": ("descent_speed_m_s", 0.11, 0.1),
    "beta5": ("landing_distance_m", 10.0, 9.0),
    "beta6": ("touchdown_height_m", 0.03, 0.04),
    "beta7": ("final_height_m", 0.0, 0.01),
    "beta8": ("climb_rate_m_s", 0.15, 0.14),
    "beta9": ("vertical_decel_m_s2", 0.04, 0.05),
    "beta10": ("forward_accel_m_s2", 0.3, 0.25),
    "beta11": ("forward_decel_m_s2", 0.08, 0.09),
}


@pytest.mark.parametrize("paper", list(BETAS))
def test_paper_beta_name_is_an_alias(tmp_path, paper):
    name, _, value = BETAS[paper]
    by_paper = load_mission(_write(tmp_path, "a.yaml", f"{HEAD}betas: {{{paper}: {value}}}\n"))
    by_name = load_mission(_write(tmp_path, "b.yaml", f"{HEAD}betas: {{{name}: {value}}}\n"))
    assert getattr(by_paper.betas, name) == value
    assert by_paper == by_name
    assert by_paper != load_mission(_write(tmp_path, "c.yaml", HEAD))


def test_all_paper_beta_names_at_once(tmp_path):
    paper = ", ".join(f"{k}: {v[2]}" for k, v in BETAS.items())
    named = ", ".join(f"{v[0]}: {v[2]}" for v in BETAS.values())
    a = load_mission(_write(tmp_path, "a.yaml", f"{HEAD}betas: {{{paper}}}\n"))
    b = load_mission(_write(tmp_path, "b.json", json.dumps(
        {"name": "bad", "betas": {v[0]: v[2] for v in BETAS.values()}})))
    c = load_mission(_write(tmp_path, "c.yaml", f"{HEAD}betas: {{{named}}}\n"))
    assert a == b == c
    assert {v[0]: getattr(a.betas, v[0]) for v in BETAS.values()} == \
        {v[0]: v[2] for v in BETAS.values()}
    # no landing point given: start + beta5 along x
    assert (a.landing.x_m, a.landing.y_m, a.landing.z_m) == (9.0, 0.0, 0.0)


def test_defaults_are_the_papers_tables(tmp_path):
    m = load_mission(_write(tmp_path, "m.yaml", "schema: longline.mission/1\n"))
    assert m == Mission()
    # Table 2: the vehicle (true plant) and the companion's model of it
    v = m.vehicle
    assert v.quad_mass_kg == 0.42
    assert (v.inertia_x_kg_m2, v.inertia_y_kg_m2, v.inertia_z_kg_m2) == (2.2383e-3, 2.9858e-3,
                                                                         4.8334e-3)
    assert v.cable_length_m == 0.75
    assert m.companion.model.quad_mass_kg == 0.42
    assert m.companion.model.cable_length_m == 0.75
    # Table 3: gains
    g = m.companion.gains
    assert (g.k1, g.k2, g.k3, g.k4) == (0.5, 0.9, 0.125, 3.0)
    assert (m.autopilot.k5, m.autopilot.k6) == (1e-4, 2e-4)
    assert g.nu == 0.02
    assert g.c1 == 0.5
    assert m.autopilot.epsilon == 1e-2
    # Table 4: betas, by descriptive name and by the paper's order
    b = m.betas
    assert b == Betas()
    assert [getattr(b, v[0]) for v in BETAS.values()] == [0.5, 0.35, 8.7, 0.11, 10.0, 0.03, 0.0,
                                                           0.15, 0.04, 0.3, 0.08]
    assert [v[1] for v in BETAS.values()] == [getattr(b, v[0]) for v in BETAS.values()]
    # geometry and estimator defaults
    assert (m.phases, m.events) == ("full", [])
    assert (m.landing.x_m, m.landing.y_m, m.landing.z_m) == (10.0, 0.0, 0.0)
    assert m.companion.estimator.initial_mass_kg == 0.0


def test_yaml_1_2_floats_without_a_decimal_point_are_numbers(tmp_path):
    """``1e-4`` is the paper's k5; YAML 1.1 (PyYAML's default) would read it as a string."""
    p = tmp_path / "m.yaml"
    p.write_text(HEAD + "autopilot: {k5: 1e-4, k6: 2E-4}\n")
    m = load_mission(p)
    assert m.autopilot.k5 == 1e-4 and m.autopilot.k6 == 2e-4


def test_duplicate_yaml_keys_are_refused(tmp_path):
    p = tmp_path / "m.yaml"
    p.write_text(HEAD + "vehicle: {load_mass_kg: 0.08}\nvehicle: {load_mass_kg: 0.09}\n")
    with pytest.raises(MissionError, match="duplicate key 'vehicle'"):
        load_mission(p)
