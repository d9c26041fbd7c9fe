"""One flyable-mass rule (issue 16 items 1, 2, 5; issue 12 item 3): ``mission.schema`` decides
what mass the drops may leave for the mission's controller and plant, and ``validate``, ``sim``,
``fly`` and the companion's ``release-load`` all apply it; the CLI's ``release-load`` arguments
agree with ``--help``."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from companion.node.request import RequestError, check_release, mission_for_mavlink
from mission.examples import EXAMPLES
from mission.schema import MissionError, min_flyable_mass, parse_mission, read_mapping

ENV = dict(os.environ, MAVLINK20="1")


def _mission(name: str, **over):
    data = read_mapping(EXAMPLES / name)
    for path, val in over.items():
        node = data
        *head, last = path.split("__")
        for k in head:
            node = node.setdefault(k, {})
        node[last] = val
    return data


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "longline", *args], capture_output=True, text=True,
                          env=ENV, timeout=300)


def test_the_floor_names_the_controller_and_its_bound():
    paper = parse_mission(_mission("paper-mass.yaml"))
    floor, why = min_flyable_mass(paper)
    assert floor == pytest.approx(1.1 * 0.9 * 0.1 / 2) and "paper controller" in why and "Routh" in why
    robust = parse_mission(_mission("paper-mass-realistic.yaml"))
    floor_r, why_r = min_flyable_mass(robust)
    assert floor_r < 0.02 and "robust controller" in why_r  # a 0.02 kg load flies with robust


def test_drops_leaving_004_kg_are_refused_on_the_paper_controller_with_the_reason():
    data = _mission("paper-mass.yaml", vehicle__load_mass_kg=0.06)  # the 0.02 kg drop leaves 0.04
    with pytest.raises(MissionError, match=r"events\.0\.mass_change_kg: .*0\.04 kg, below the flyable "
                                           r"minimum 0\.0495 kg of the paper controller"):
        parse_mission(data)
    # the robust controller on the same plant flies it
    parse_mission(_mission("paper-mass.yaml", vehicle__load_mass_kg=0.06, companion__controller="robust"))


def test_full_release_only_on_the_realistic_plant_with_robust():
    whole = [{"at_load_along_m": 5.0, "mass_change_kg": -0.085}]
    parse_mission(_mission("paper-mass-realistic.yaml", events=whole))
    with pytest.raises(MissionError, match="needs plant.model: realistic"):
        parse_mission(_mission("paper-mass.yaml", events=whole))
    with pytest.raises(MissionError, match="needs companion.controller: robust"):
        parse_mission(_mission("paper-mass-realistic.yaml", events=whole, companion__controller="paper"))
    with pytest.raises(MissionError, match="more than the load"):
        parse_mission(_mission("paper-mass-realistic.yaml", events=[{"at_time_s": 3.0, "mass_change_kg": -0.09}]))


def test_validate_sim_and_fly_give_one_verdict(tmp_path):
    f = tmp_path / "light.yaml"
    import yaml

    f.write_text(yaml.safe_dump(_mission("paper-mass.yaml", vehicle__load_mass_kg=0.06)))
    outs = [_cli("validate", str(f)), _cli("sim", str(f), "--out", str(tmp_path / "s")),
            _cli("fly", str(f), "--out", str(tmp_path / "f"))]
    for p in outs:
        assert p.returncode == 2, (p.args, p.stdout, p.stderr)
        assert "flyable minimum 0.0495 kg of the paper controller" in " ".join((p.stdout + p.stderr).split())


# ------------------------------------------------------- release-load against the events to come
def test_release_is_checked_against_the_events_still_to_come():
    m = parse_mission(_mission("paper-mass.yaml"))  # one 0.02 kg drop at x = 5 m still to come
    with pytest.raises(RequestError, match=r"events\.0\.mass_change_kg \(still to come\).*0\.035 kg"):
        check_release("flying", {"amount_kg": 0.03}, 0.085, m, [False])
    assert check_release("flying", {"amount_kg": 0.03}, 0.085, m, [True]) == 0.03  # the drop is past
    assert check_release("flying", {"amount_kg": 0.01}, 0.085, m, [False]) == 0.01  # leaves 0.055


def test_release_without_amount_is_a_full_release_where_the_plant_allows_it():
    paper = parse_mission(_mission("paper-mass.yaml"))
    with pytest.raises(RequestError, match="full release.*needs plant.model: realistic"):
        check_release("flying", {}, 0.085, paper, [True])
    real = parse_mission(_mission("paper-mass-realistic.yaml"))
    with pytest.raises(RequestError, match=r"leaves nothing for events\.0"):
        check_release("flying", {}, 0.085, real, [False])
    assert check_release("flying", {}, 0.085, real, [True]) == 0.0  # 0: gripper open, the whole load
    with pytest.raises(RequestError, match="positive number"):
        check_release("flying", {"amount_kg": 0}, 0.085, real, [True])
    with pytest.raises(RequestError, match="whole load or more.*no amount_kg for a full release"):
        check_release("flying", {"amount_kg": 0.1}, 0.085, real, [True])


def test_mavlink_mission_uses_the_same_rule():
    data = _mission("paper-mass.yaml")
    m = parse_mission(data)
    mission_for_mavlink(m)  # fine
    bad = m.model_construct(**{**m.__dict__, "vehicle": m.vehicle.model_copy(update={"load_mass_kg": 0.06})})
    with pytest.raises(RequestError, match="flyable minimum"):
        mission_for_mavlink(bad)


def test_cli_amount_zero_is_bad_input_and_help_says_full_release():
    p = _cli("cmd", "release-load", "--amount-kg", "0", "--vehicle", "nobody", "--timeout-s", "0.5")
    assert p.returncode == 2 and "give a mass > 0 kg" in p.stderr + p.stdout
    h = subprocess.run([sys.executable, "-m", "longline", "cmd", "--help"], capture_output=True, text=True,
                       env=dict(ENV, COLUMNS="400", TERMINAL_WIDTH="400"), timeout=300)
    text = " ".join(h.stdout.replace("│", " ").split())
    assert h.returncode == 0 and "the whole load is released" in text and "configured amount" not in text
