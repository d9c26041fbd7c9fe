"""Local tangent plane about a geodetic origin: latitude/longitude/altitude <-> north/east/down.

Pure functions, no I/O. Two projections, both as the autopilots compute them:

* **ArduPilot** (the default functions, :func:`geodetic_to_ned_m` / :func:`ned_to_geodetic`):
  the flat-earth scaling of ``libraries/AP_Common/Location.cpp`` — ``Location::get_distance_NED``
  (north = Δlat·k, east = Δlon·k·cos(mean latitude), k = ``LOCATION_SCALING_FACTOR`` =
  1e-7·π/180·``RADIUS_OF_EARTH`` per 1e-7 degree, ``RADIUS_OF_EARTH`` = 6 378 100 m in
  ``AP_Math/definitions.h``) and its inverse ``Location::offset_latlng`` (Δlat first, then Δlon
  scaled by cos(lat0 + Δlat/2)). ArduPilot's EKF (LOCAL_POSITION_NED about the EKF origin), its
  SITL and its slung payload (whose GLOBAL_POSITION_INT the companion converts) all use it, so
  converting with the same formula puts the load and the vehicle in one frame without a
  projection mismatch. Longitudes are wrapped as ``diff_longitude`` does (across ±180°).
* **PX4** (:func:`geodetic_to_ned_aeqd_m` / :func:`ned_to_geodetic_aeqd`): the azimuthal
  equidistant projection of PX4's ``MapProjection::project`` / ``reproject``
  (``src/lib/geo/geo.cpp``) on a sphere of ``CONSTANTS_RADIUS_OF_EARTH`` = 6 371 000 m.

The two agree to ~1e-3 relative (the radii differ by 0.11 %) and to a few millimetres in shape
over a few hundred metres; pick the one of the autopilot whose local frame you are matching.
Altitude: ``d = origin.alt_m - alt_m`` (metres above mean sea level in, down out), for both.

These return NED (the wire's frame); the core's z-up world is one ``longline.base.frames`` call away.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: ArduPilot ``RADIUS_OF_EARTH`` [m] (AP_Math/definitions.h)
ARDUPILOT_EARTH_RADIUS_M = 6_378_100.0
#: PX4 ``CONSTANTS_RADIUS_OF_EARTH`` [m] (src/lib/geo/geo.h)
PX4_EARTH_RADIUS_M = 6_371_000.0
#: ArduPilot ``longitude_scale`` floor (so the east scale never reaches 0 at the poles)
_MIN_LON_SCALE = 0.01


@dataclass(frozen=True, slots=True)
class GeoOrigin:
    """The origin of a local tangent plane: WGS-84 latitude/longitude [deg], altitude AMSL [m]."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def __post_init__(self) -> None:
        for name in ("lat_deg", "lon_deg", "alt_m"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"GeoOrigin.{name} = {getattr(self, name)!r}: must be finite")
        if not -90.0 < self.lat_deg < 90.0:
            raise ValueError(f"GeoOrigin.lat_deg = {self.lat_deg}: must lie in (-90, 90) (no plane at a pole)")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError(f"GeoOrigin.lon_deg = {self.lon_deg}: must lie in [-180, 180]")


def _wrap180(deg: float) -> float:
    """A longitude difference into [-180, 180) (ArduPilot ``diff_longitude``)."""
    return (deg + 180.0) % 360.0 - 180.0


def _lon_scale(lat_deg: float) -> float:
    """ArduPilot ``Location::longitude_scale``: cos(lat), floored at 0.01."""
    return max(math.cos(math.radians(lat_deg)), _MIN_LON_SCALE)


def geodetic_to_ned_m(origin: GeoOrigin, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
    """``(n, e, d)`` [m] of a geodetic point about ``origin``, as ArduPilot's
    ``Location::get_distance_NED`` (east scaled by the cosine of the mean latitude)."""
    k = math.radians(1.0) * ARDUPILOT_EARTH_RADIUS_M  # metres per degree
    n = (lat_deg - origin.lat_deg) * k
    e = _wrap180(lon_deg - origin.lon_deg) * k * _lon_scale(0.5 * (lat_deg + origin.lat_deg))
    return (n, e, origin.alt_m - alt_m)


def ned_to_geodetic(origin: GeoOrigin, n_m: float, e_m: float, d_m: float) -> tuple[float, float, float]:
    """``(lat_deg, lon_deg, alt_m)`` of a local NED point, as ArduPilot's
    ``Location::offset_latlng`` (latitude first, east scaled at lat0 + Δlat/2: the exact inverse
    of :func:`geodetic_to_ned_m`, which scales at the same mean latitude)."""
    k = math.radians(1.0) * ARDUPILOT_EARTH_RADIUS_M
    dlat = n_m / k
    lat = origin.lat_deg + dlat
    lon = origin.lon_deg + e_m / (k * _lon_scale(origin.lat_deg + 0.5 * dlat))
    return (lat, _wrap180(lon), origin.alt_m - d_m)


def geodetic_to_ned_aeqd_m(origin: GeoOrigin, lat_deg: float, lon_deg: float,
                           alt_m: float) -> tuple[float, float, float]:
    """``(n, e, d)`` [m]: PX4's azimuthal equidistant ``MapProjection::project``."""
    lat0, lon0 = math.radians(origin.lat_deg), math.radians(origin.lon_deg)
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    dlon = lon - lon0
    c = math.sin(lat0) * math.sin(lat) + math.cos(lat0) * math.cos(lat) * math.cos(dlon)
    c = max(-1.0, min(1.0, c))
    arg = math.acos(c)
    k = 1.0 if arg == 0.0 else arg / math.sin(arg)
    n = k * (math.cos(lat0) * math.sin(lat) - math.sin(lat0) * math.cos(lat) * math.cos(dlon)) * PX4_EARTH_RADIUS_M
    e = k * math.cos(lat) * math.sin(dlon) * PX4_EARTH_RADIUS_M
    return (n, e, origin.alt_m - alt_m)


def ned_to_geodetic_aeqd(origin: GeoOrigin, n_m: float, e_m: float, d_m: float) -> tuple[float, float, float]:
    """``(lat_deg, lon_deg, alt_m)``: PX4's ``MapProjection::reproject``."""
    lat0, lon0 = math.radians(origin.lat_deg), math.radians(origin.lon_deg)
    x, y = n_m / PX4_EARTH_RADIUS_M, e_m / PX4_EARTH_RADIUS_M
    c = math.hypot(x, y)
    if c == 0.0:
        return (origin.lat_deg, origin.lon_deg, origin.alt_m - d_m)
    sc, cc = math.sin(c), math.cos(c)
    lat = math.asin(cc * math.sin(lat0) + (x * sc * math.cos(lat0)) / c)
    lon = lon0 + math.atan2(y * sc, c * math.cos(lat0) * cc - x * math.sin(lat0) * sc)
    return (math.degrees(lat), _wrap180(math.degrees(lon)), origin.alt_m - d_m)


__all__ = [
    "ARDUPILOT_EARTH_RADIUS_M",
    "PX4_EARTH_RADIUS_M",
    "GeoOrigin",
    "geodetic_to_ned_aeqd_m",
    "geodetic_to_ned_m",
    "ned_to_geodetic",
    "ned_to_geodetic_aeqd",
]
