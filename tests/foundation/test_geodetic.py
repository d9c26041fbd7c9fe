"""longline.geodetic: round trips and known distances, for ArduPilot's and PX4's local planes."""

from __future__ import annotations

import math

import pytest

from longline.base.geodetic import (
    ARDUPILOT_EARTH_RADIUS_M,
    PX4_EARTH_RADIUS_M,
    GeoOrigin,
    geodetic_to_ned_aeqd_m,
    geodetic_to_ned_m,
    ned_to_geodetic,
    ned_to_geodetic_aeqd,
)

CANBERRA = GeoOrigin(-35.363261, 149.165230, 584.0)  # ArduPilot SITL's default home
ORIGINS = [CANBERRA, GeoOrigin(0.0, 0.0, 0.0), GeoOrigin(47.397742, 8.545594, 488.0),  # PX4 SITL home
           GeoOrigin(69.5, -20.0, 10.0), GeoOrigin(-10.0, 179.9995, 0.0)]
OFFSETS = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -2.0), (123.4, -56.7, -30.0),
           (-2500.0, 3100.0, 12.5), (0.003, -0.007, 0.001)]
PAIRS = [(geodetic_to_ned_m, ned_to_geodetic), (geodetic_to_ned_aeqd_m, ned_to_geodetic_aeqd)]


def haversine_m(lat1, lon1, lat2, lon2, r):
    p1, p2 = math.radians(lat1), math.radians(lat2)
    dp, dl = p2 - p1, math.radians(lon2 - lon1)
    a = math.sin(dp / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(dl / 2) ** 2
    return 2 * r * math.asin(math.sqrt(a))


@pytest.mark.parametrize("fwd,inv", PAIRS)
@pytest.mark.parametrize("origin", ORIGINS)
@pytest.mark.parametrize("ned", OFFSETS)
def test_round_trip_ned_geodetic_ned(fwd, inv, origin, ned):
    lat, lon, alt = inv(origin, *ned)
    back = fwd(origin, lat, lon, alt)
    for a, b in zip(back, ned):
        assert a == pytest.approx(b, abs=1e-6)


@pytest.mark.parametrize("fwd,inv", PAIRS)
@pytest.mark.parametrize("origin", ORIGINS)
def test_round_trip_geodetic_ned_geodetic(fwd, inv, origin):
    lat, lon, alt = origin.lat_deg + 1e-3, origin.lon_deg - 2e-3, origin.alt_m + 7.0
    lat2, lon2, alt2 = inv(origin, *fwd(origin, lat, lon, alt))
    assert lat2 == pytest.approx(lat, abs=1e-11)
    assert (lon2 - lon + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=1e-11)
    assert alt2 == pytest.approx(alt, abs=1e-9)


def test_origin_maps_to_zero():
    for o in ORIGINS:
        assert geodetic_to_ned_m(o, o.lat_deg, o.lon_deg, o.alt_m) == (0.0, 0.0, 0.0)
        assert ned_to_geodetic(o, 0.0, 0.0, 0.0) == (o.lat_deg, pytest.approx(o.lon_deg), o.alt_m)


def test_known_distances_ardupilot():
    # ArduPilot: LOCATION_SCALING_FACTOR = 0.011131884502145034 m per 1e-7 degree
    o = GeoOrigin(0.0, 0.0, 0.0)
    n, e, _d = geodetic_to_ned_m(o, 1e-7, 0.0, 0.0)
    assert n == pytest.approx(0.011131884502145034, rel=1e-12)
    # one degree of longitude at 60 deg: half a degree of latitude's length (cos 60 = 1/2)
    o60 = GeoOrigin(60.0, 10.0, 0.0)
    _, e, _ = geodetic_to_ned_m(o60, 60.0, 11.0, 0.0)
    assert e == pytest.approx(0.5 * math.radians(1.0) * ARDUPILOT_EARTH_RADIUS_M, rel=1e-12)
    # altitude: d is down; 10 m above the origin is d = -10
    assert geodetic_to_ned_m(CANBERRA, CANBERRA.lat_deg, CANBERRA.lon_deg, 594.0)[2] == pytest.approx(-10.0)


@pytest.mark.parametrize("fwd,radius", [(geodetic_to_ned_m, ARDUPILOT_EARTH_RADIUS_M),
                                        (geodetic_to_ned_aeqd_m, PX4_EARTH_RADIUS_M)])
@pytest.mark.parametrize("origin", ORIGINS[:4])
def test_great_circle_distance_within_a_kilometre(fwd, radius, origin):
    """Within 1 km the plane's horizontal distance is the great-circle distance on the
    autopilot's sphere to better than 1e-4 (azimuthal equidistant: exact)."""
    for dlat, dlon in ((0.005, 0.0), (0.0, 0.005), (0.004, -0.006), (-0.003, 0.002)):
        lat, lon = origin.lat_deg + dlat, origin.lon_deg + dlon
        n, e, _ = fwd(origin, lat, lon, origin.alt_m)
        h = haversine_m(origin.lat_deg, origin.lon_deg, lat, lon, radius)
        tol = 1e-9 if fwd is geodetic_to_ned_aeqd_m else 1e-4
        assert math.hypot(n, e) == pytest.approx(h, rel=tol)


def test_ardupilot_and_px4_planes_agree_to_their_radii():
    for o in ORIGINS[:4]:
        a = geodetic_to_ned_m(o, o.lat_deg + 0.001, o.lon_deg + 0.001, o.alt_m - 3.0)
        p = geodetic_to_ned_aeqd_m(o, o.lat_deg + 0.001, o.lon_deg + 0.001, o.alt_m - 3.0)
        scale = ARDUPILOT_EARTH_RADIUS_M / PX4_EARTH_RADIUS_M
        assert a[0] == pytest.approx(p[0] * scale, abs=2e-3)
        assert a[1] == pytest.approx(p[1] * scale, abs=2e-3)
        assert a[2] == p[2] == 3.0


def test_antimeridian_is_wrapped():
    o = GeoOrigin(-10.0, 179.9995, 0.0)
    _n, e, _d = geodetic_to_ned_m(o, -10.0, -179.9995, 0.0)  # 0.001 deg east, across the date line
    assert e == pytest.approx(math.radians(0.001) * ARDUPILOT_EARTH_RADIUS_M * math.cos(math.radians(10.0)))
    _lat, lon, _ = ned_to_geodetic(o, 0.0, e, 0.0)
    assert lon == pytest.approx(-179.9995)


@pytest.mark.parametrize("bad", [{"lat_deg": 90.0, "lon_deg": 0.0, "alt_m": 0.0},
                                 {"lat_deg": 0.0, "lon_deg": 200.0, "alt_m": 0.0},
                                 {"lat_deg": math.nan, "lon_deg": 0.0, "alt_m": 0.0},
                                 {"lat_deg": 0.0, "lon_deg": 0.0, "alt_m": math.inf}])
def test_bad_origin_is_refused_naming_the_field(bad):
    with pytest.raises(ValueError, match="GeoOrigin"):
        GeoOrigin(**bad)


def test_origin_is_frozen():
    with pytest.raises(AttributeError):
        CANBERRA.lat_deg = 0.0  # type: ignore[misc]
