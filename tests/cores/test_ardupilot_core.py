"""companion.ardupilot: thrust model, GUID_OPTIONS check, terrain replies, payload -> load observation.

The numbers in the SITL-consistency tests are the ones measured on arducopter SITL
(docs/ardupilot.md): 3.0 kg quad, MOT_THST_HOVER 0.39, home at 584 m, hover command 0.3617 for
the quad alone, 0.4303 with the 0.5 kg payload hanging and 0.3937 with 0.2 kg.
"""

from __future__ import annotations

import math
import os

import pytest

from companion import ardupilot as ap
from longline.base import frames
from longline.base.geodetic import GeoOrigin, ned_to_geodetic

os.environ.setdefault("MAVLINK20", "1")

HOME = GeoOrigin(-35.363261, 149.165230, 584.0)


# ------------------------------------------------------------------ thrust
def test_thrust_model_round_trip_and_hover():
    tm = ap.thrust_model_from_params(0.39, 3.0)
    assert tm.max_thrust_n == pytest.approx(3.0 * ap.G_M_S2 / 0.39)
    assert tm.newtons(0.39) == pytest.approx(3.0 * ap.G_M_S2)
    for t01 in (0.0, 0.1, 0.39, 0.77, 1.0):
        assert tm.normalized(tm.newtons(t01)) == pytest.approx(t01)
    assert tm.normalized_clamped(10 * tm.max_thrust_n) == 1.0
    assert tm.normalized_clamped(-1.0) == 0.0


def test_hover_payload_is_part_of_the_lifted_mass():
    alone = ap.thrust_model_from_params(0.39, 3.0)
    learned_with_load = ap.thrust_model_from_params(0.39, 3.0, hover_payload_kg=0.5)
    assert learned_with_load.max_thrust_n / alone.max_thrust_n == pytest.approx(3.5 / 3.0)


def test_sitl_quad_alone_calibration_and_the_parameter_gap():
    """Measured: the SITL quad alone (3.0 kg) hovers at 0.3617; MOT_THST_HOVER says 0.39 (7.8 % off)."""
    cal = ap.thrust_model_from_hover_sample(0.3617, 3.0)
    assert cal.max_thrust_n == pytest.approx(81.3, abs=0.1)
    naive = ap.thrust_model_from_params(0.39, 3.0)
    assert naive.normalized(3.0 * ap.G_M_S2) / 0.3617 == pytest.approx(1.078, abs=0.002)
    corrected = ap.thrust_model_from_params(0.39, 3.0, compensation_gain=0.39 / 0.3617)
    assert corrected.max_thrust_n == pytest.approx(cal.max_thrust_n)
    # the hovers with the payload hanging, seen through that calibration: 0.567 and 0.267 kg lifted
    assert cal.newtons(0.4303) / ap.G_M_S2 - 3.0 == pytest.approx(0.567, abs=0.005)
    assert cal.newtons(0.3937) / ap.G_M_S2 - 3.0 == pytest.approx(0.266, abs=0.005)


def test_calibration_from_a_measured_hover_recovers_the_mass_step():
    tm = ap.thrust_model_from_hover_sample(0.4303, 3.5)
    # the release step 0.5 -> 0.2 kg, seen through the calibrated model
    assert tm.newtons(0.3937) / ap.G_M_S2 - 3.0 == pytest.approx(0.2, abs=0.01)


@pytest.mark.parametrize("kw,match", [
    ({"mot_thst_hover": 0.0, "vehicle_mass_kg": 3.0}, "MOT_THST_HOVER"),
    ({"mot_thst_hover": 1.0, "vehicle_mass_kg": 3.0}, "MOT_THST_HOVER"),
    ({"mot_thst_hover": math.nan, "vehicle_mass_kg": 3.0}, "MOT_THST_HOVER"),
    ({"mot_thst_hover": 0.39, "vehicle_mass_kg": 0.0}, "vehicle_mass_kg"),
    ({"mot_thst_hover": 0.39, "vehicle_mass_kg": 3.0, "hover_payload_kg": -1.0}, "hover_payload_kg"),
    ({"mot_thst_hover": 0.39, "vehicle_mass_kg": 3.0, "mot_thst_expo": 1.5}, "MOT_THST_EXPO"),
    ({"mot_thst_hover": 0.39, "vehicle_mass_kg": 3.0, "compensation_gain": 0.0}, "compensation_gain"),
])
def test_bad_thrust_parameters_are_refused_by_name(kw, match):
    with pytest.raises(ValueError, match=match):
        ap.thrust_model_from_params(**kw)


def test_thrust_model_refuses_a_bad_scale():
    with pytest.raises(ValueError, match="max_thrust_n"):
        ap.ThrustModel(-1.0)
    with pytest.raises(ValueError, match="hover01"):
        ap.thrust_model_from_hover_sample(1.2, 3.0)


# ------------------------------------------------------------------ GUID_OPTIONS
@pytest.mark.parametrize("value", [8.0, 9.0, 8.0 + 64.0, 255.0])
def test_guid_options_with_bit_3_pass(value):
    assert ap.guid_options_problem(value) is None


@pytest.mark.parametrize("value", [0.0, 1.0, 4.0, 7.0, 16.0])
def test_guid_options_without_bit_3_are_refused_with_the_fix(value):
    why = ap.guid_options_problem(value)
    assert why is not None and "bit 3" in why and "climb rate" in why
    assert f"GUID_OPTIONS = {int(value) | 8}" in why
    assert ap.guid_options_with_thrust(value) == int(value) | 8


@pytest.mark.parametrize("value", [None, math.nan, -1.0, 8.5])
def test_guid_options_unknown_or_garbage(value):
    assert "refusing to fly" in ap.guid_options_problem(value)


# ------------------------------------------------------------------ terrain
def test_terrain_replies_one_block_per_mask_bit():
    mask = (1 << 0) | (1 << 7) | (1 << 55) | (1 << 60)  # bit 60 is outside the 56-block grid
    out = ap.terrain_data_replies(-353632610, 1491652300, 100, mask, 584.2)
    assert [r[3] for r in out] == [0, 7, 55]
    for lat, lon, spacing, _bit, data in out:
        assert (lat, lon, spacing) == (-353632610, 1491652300, 100)
        assert data == (584,) * 16
    assert ap.terrain_data_replies(0, 0, 100, 0, 0.0) == []
    assert len(ap.terrain_data_replies(0, 0, 100, (1 << 56) - 1, 0.0)) == 56


def test_terrain_replies_are_accepted_by_pymavlink():
    """The tuples are exactly TERRAIN_DATA's fields: a real pymavlink encoder packs them."""
    from pymavlink.dialects.v20 import ardupilotmega as mav

    m = mav.MAVLink(None, srcSystem=1, srcComponent=191)
    for fields in ap.terrain_data_replies(-353632610, 1491652300, 100, 0b101, 584):
        msg = m.terrain_data_encode(*fields)
        buf = msg.pack(m)
        back = mav.MAVLink(None).decode(bytearray(buf))
        assert (back.lat, back.lon, back.grid_spacing, back.gridbit) == fields[:4]
        assert list(back.data) == list(fields[4])


@pytest.mark.parametrize("kw,match", [({"height_m": 40000.0}, "int16"), ({"mask": -1}, "uint64"),
                                      ({"grid_spacing_m": 0}, "grid_spacing")])
def test_terrain_bad_inputs(kw, match):
    args = {"lat_e7": 0, "lon_e7": 0, "grid_spacing_m": 100, "mask": 1, "height_m": 0.0} | kw
    with pytest.raises(ValueError, match=match):
        ap.terrain_data_replies(**args)


# ------------------------------------------------------------------ payload
def _payload_fields(n, e, d, vn, ve, vd, origin=HOME):
    lat, lon, alt = ned_to_geodetic(origin, n, e, d)
    return round(lat * 1e7), round(lon * 1e7), round(alt * 1000), round(vn * 100), round(ve * 100), round(vd * 100)


def test_payload_report_to_world_frame():
    # 3 m north, 1 m east, hanging 3 m above the origin, moving north-east and down
    f = _payload_fields(3.0, 1.0, -3.0, 1.5, 0.5, 0.2)
    obs = ap.load_observation_from_payload(HOME, 123456, *f)
    assert obs.t_us == 123_456_000
    # paper frame: x north, y west, z up
    assert obs.p_world_m == pytest.approx((3.0, -1.0, 3.0), abs=0.012)  # 1e-7 deg ~ 1.1 cm
    assert obs.v_world_m_s == pytest.approx((1.5, -0.5, -0.2))
    assert frames.ned_from_world(obs.v_world_m_s) == pytest.approx((1.5, 0.5, 0.2))


def test_payload_two_metres_below_the_quad_gives_q_up():
    """The measured hover: the payload 2 m straight below the vehicle -> q = e3, length 2."""
    quad = ap.load_observation_from_payload(HOME, 0, *_payload_fields(10.0, 0.0, -5.0, 0, 0, 0))
    load = ap.load_observation_from_payload(HOME, 0, *_payload_fields(10.0, 0.0, -3.0, 0, 0, 0))
    q, length = ap.cable_vector_world_m(quad.p_world_m, load.p_world_m)
    assert length == pytest.approx(2.0, abs=0.01)
    assert q == pytest.approx((0.0, 0.0, 1.0), abs=0.01)
    with pytest.raises(ValueError, match="undefined"):
        ap.cable_vector_world_m(quad.p_world_m, quad.p_world_m)


def test_payload_report_from_a_real_pymavlink_message():
    """GLOBAL_POSITION_INT as the SITL payload sends it (sysid 2, comp 35), decoded by pymavlink."""
    from pymavlink.dialects.v20 import ardupilotmega as mav

    enc = mav.MAVLink(None, srcSystem=2, srcComponent=ap.PAYLOAD_COMPID)
    lat, lon, alt, vx, vy, vz = _payload_fields(-4.0, 2.5, -1.0, 0.0, -0.3, 0.0)
    buf = enc.global_position_int_encode(5000, lat, lon, alt, 1000, vx, vy, vz, 0).pack(enc)
    msg = mav.MAVLink(None).decode(bytearray(buf))
    assert (msg.get_srcSystem(), msg.get_srcComponent()) == (2, 35)
    obs = ap.load_observation_from_payload(HOME, msg.time_boot_ms, msg.lat, msg.lon, msg.alt, msg.vx, msg.vy, msg.vz)
    assert obs.p_world_m == pytest.approx((-4.0, -2.5, 1.0), abs=0.012)
    assert obs.v_world_m_s == pytest.approx((0.0, 0.3, 0.0))
