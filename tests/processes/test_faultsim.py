"""``longline/sim/faultsim.py``: a mission flown in process through the link fault model, in
vehicle time. Short flights (``max_time_s``); the full numbers are docs/faults.md's."""

from __future__ import annotations

import pytest

from longline.sim import faultsim
from longline.sim.faultmodel import FaultSpec, ProxySpec
from mission.examples import EXAMPLES

MISSION = EXAMPLES / "paper-mass.yaml"


@pytest.fixture(scope="module")
def clean():
    return faultsim.fly(MISSION, ProxySpec(), max_time_s=4.0)


def test_a_clean_link_flies_every_control_period(clean):
    assert clean["sim_time_s"] == pytest.approx(4.0, abs=0.01)
    assert clean["control_periods"] > 0 and clean["control_steps"] == pytest.approx(clean["control_periods"], abs=2)
    assert 0 <= clean["max_psi_q"] < 0.5 and clean["max_load_pos_err_m"] < 0.5
    assert clean["spec"] == ProxySpec().model_dump()


def test_same_seed_same_flight_and_loss_costs_control_steps(clean):
    lossy = ProxySpec(seed=3, uplink=FaultSpec(loss_probability=0.3), downlink=FaultSpec(loss_probability=0.3))
    a = faultsim.fly(MISSION, lossy, max_time_s=4.0)
    b = faultsim.fly(MISSION, lossy, max_time_s=4.0)
    assert a == b  # deterministic: vehicle time and a seeded model, nothing from the machine
    assert a["control_steps"] < 0.85 * clean["control_steps"]  # 30 % of the reports lost
    assert a["sim_time_s"] == clean["sim_time_s"]


pytestmark = pytest.mark.slow  # flies processes (tests/conftest.py: the quick subset is -m "not slow")
