"""Full release (issue 12 item 3): the realistic plant drops the whole load (it falls, lands and
rests where it fell; no cable force), the robust controller detects it and flies the quad alone
to the landing point; the summary judges the quad's landing, not a load that is gone."""

from __future__ import annotations

import numpy as np
import pytest

from longline.records import columns as C
from longline.records.summary import summarize
from longline.sim.run import build, run
from mission.examples import EXAMPLES
from mission.schema import parse_mission, read_mapping
from sitl_plant.payload import apply_mass_change, detached
from sitl_plant.realistic import real_step, real_tension

COL = {n: i for i, n in enumerate(C.COLUMNS)}


def _mission(**over):
    data = read_mapping(EXAMPLES / "paper-mass-realistic.yaml")
    data.update(over)
    return parse_mission(data, "full-release")


def test_a_detached_load_falls_freely_and_rests_on_the_ground():
    m = _mission()
    s0, rc, *_ = build(m).real
    s = s0._replace(p_q=(0.0, 0.0, 2.0), p_l=(0.0, 0.0, 1.25), v_l=(1.0, 0.0, 0.0), taut=1.0,
                    load_on_ground=0.0, quad_on_ground=0.0, rotors=(1.0, 1.0, 1.0, 1.0))
    m_l = apply_mass_change(0.085, -0.085)
    assert m_l == 0.0 and detached(m_l)
    for _ in range(100):  # 0.1 s: free fall, no cable (the quad climbs away from it)
        s = real_step(s, 5.0, (0.0, 0.0, 0.0), m_l, 0.001, rc)
    assert s.p_l[2] == pytest.approx(1.25 - 0.5 * rc.g * 0.1 ** 2, abs=2e-3) and s.taut == 0.0
    assert real_tension(s, m_l, rc) == 0.0
    for _ in range(1000):
        s = real_step(s, 5.0, (0.0, 0.0, 0.0), m_l, 0.001, rc)
    assert s.load_on_ground == 1.0 and s.p_l[2] == rc.ground_z and s.v_l == (0.0, 0.0, 0.0)
    rest = s.p_l
    for _ in range(200):
        s = real_step(s, 5.0, (0.0, 0.0, 0.0), m_l, 0.001, rc)
    assert s.p_l == rest  # it stays where it fell


def test_full_release_mid_cruise_lands_the_quad_at_the_landing_point():
    m = _mission(events=[{"at_load_along_m": 5.0, "mass_change_kg": -0.085}])  # the whole load
    r = run(m)
    s = summarize(r)
    assert s["status"] == "completed" and s["stable"] and s["quad_landed_disarmed"], s
    fr = s["full_release"]
    assert fr is not None and fr["quad_landing_error_m"] < 0.1 and s["landing_error_m"] == fr["quad_landing_error_m"]
    assert s["rotors_within_limits"] and s["min_body_z_m"] >= -1e-9
    assert s["mass_final_estimate_kg"] == 0.0
    L = r.log
    k = r.event_steps[0] + 1
    x_rel = L[k, COL["load_x_m"]]
    # the load rests on the ground a little ahead of where it was released (it keeps its speed)
    assert fr["load_rest_m"][2] == pytest.approx(m.start.z_m) and x_rel <= fr["load_rest_m"][0] < x_rel + 0.5
    assert np.all(L[k:, COL["tension_n"]] == 0.0)
    airborne = L[k:, COL["location"]] < 9
    assert np.min(L[k:, COL["quad_z_m"]][airborne]) > 0.5  # no drop of the quad at the switch
    print("full release:", fr, "peak thrust", float(np.max(L[k:, COL["thrust_n"]])))
