"""ArduCopter specifics of the companion, as a pure core (no pymavlink, no I/O).

What the ``ardupilot`` profile needs beyond the generic link, measured on the arducopter SITL of
``../shared/autopilots/ardupilot`` (docs/ardupilot.md has the numbers):

* **Thrust model** — what the collective thrust of SET_ATTITUDE_TARGET means in newtons. With
  GUID_OPTIONS bit 3, GUIDED/GUIDED_NOGPS hand the 0..1 value to ``set_throttle_out`` as a
  *normalised thrust*: AP_Motors linearises the propeller curve (``thrust_to_actuator`` inverts
  ``actuator_to_thrust(a) = expo·a² + (1 - expo)·a``, expo = MOT_THST_EXPO) and multiplies by its
  compensation gain (``1/lift_max`` for battery sag and ``1/ρ_ratio`` for air density). So,
  **assuming MOT_THST_EXPO matches the propulsion** (it does in SITL, whose frame model uses the
  same curve), thrust is linear in the value: ``T = value · T_max``, ``T_max = m g / hover`` for a
  hover value ``hover`` measured with mass ``m``. Measured on SITL (docs/ardupilot.md): the quad
  alone (payload disabled) hovers at 0.3617 — MOT_THST_HOVER reads 0.39 and is not re-learned in
  GUIDED_NOGPS, so a model from the parameter alone is 7.8 % off; the same at 584 m and at sea
  level. With the payload hanging: 0.4303 (SIM_SLUP_WEIGHT 0.5) and 0.3937 (0.2), i.e. ``T_max``
  = 81.3 N lifting 0.567 and 0.267 kg beyond the quad: the payload loads the vehicle ~0.067 kg more
  than its weight parameter (to be confirmed from the dataflash SLUP tension). Hence
  :func:`thrust_model_from_hover_sample`, the robust way: calibrate ``T_max`` from a measured hover
  of the quad alone (its load still on the ground), with :func:`thrust_model_from_params` (and a
  measured ``compensation_gain``) as the fallback.
* **GUID_OPTIONS** check (:func:`guid_options_problem`).
* **Terrain**: the SITL slung payload falls only when TERRAIN_REQUEST is answered
  (:func:`terrain_data_replies`, flat terrain).
* **The payload's report** (its own system, GLOBAL_POSITION_INT ~10 Hz) as a load observation in
  the paper's world frame (:func:`load_observation_from_payload`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from longline.base import frames
from longline.base.geodetic import GeoOrigin, geodetic_to_ned_m

G_M_S2 = 9.80665  # ArduPilot GRAVITY_MSS
GUID_OPTIONS_THRUST_BIT = 8  # bit 3: SET_ATTITUDE_TARGET thrust is thrust, not a climb rate
TERRAIN_GRID_BITS = 56  # TERRAIN_REQUEST.mask: a 8x7 grid of 4x4 blocks
TERRAIN_BLOCK_POINTS = 16  # TERRAIN_DATA.data: 4x4 heights [m], int16
PAYLOAD_COMPID = 35  # MAV_COMP_ID_USER11, the SITL slung payload's component


# ------------------------------------------------------------------ thrust
@dataclass(frozen=True, slots=True)
class ThrustModel:
    """Collective thrust: normalised 0..1 (what SET_ATTITUDE_TARGET carries) <-> newtons."""

    max_thrust_n: float  # the thrust of value 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_thrust_n) and self.max_thrust_n > 0.0):
            raise ValueError(f"ThrustModel.max_thrust_n = {self.max_thrust_n!r}: must be a positive number")

    def newtons(self, thrust01: float) -> float:
        return thrust01 * self.max_thrust_n

    def normalized(self, thrust_n: float) -> float:
        """The 0..1 value for ``thrust_n`` (not clamped: see :meth:`normalized_clamped`)."""
        return thrust_n / self.max_thrust_n

    def normalized_clamped(self, thrust_n: float, lo: float = 0.0, hi: float = 1.0) -> float:
        return min(hi, max(lo, thrust_n / self.max_thrust_n))


def _check_hover(name: str, hover01: float) -> None:
    if not (math.isfinite(hover01) and 0.0 < hover01 < 1.0):
        raise ValueError(f"{name} = {hover01!r}: a hover thrust must lie in (0, 1)")


def _check_mass(name: str, mass_kg: float, allow_zero: bool = False) -> None:
    ok = math.isfinite(mass_kg) and (mass_kg >= 0.0 if allow_zero else mass_kg > 0.0)
    if not ok:
        raise ValueError(f"{name} = {mass_kg!r}: must be a {'non-negative' if allow_zero else 'positive'} mass in kg")


def thrust_model_from_params(mot_thst_hover: float, vehicle_mass_kg: float, *, mot_thst_expo: float = 0.65,
                             hover_payload_kg: float = 0.0, compensation_gain: float = 1.0,
                             g: float = G_M_S2) -> ThrustModel:
    """``T_max = (m_vehicle + hover_payload) g · compensation_gain / MOT_THST_HOVER``.

    ``hover_payload_kg``: the load the vehicle carried when MOT_THST_HOVER was learned (0: the
    quad alone). ``compensation_gain``: a measured correction of the parameter (1 for a hover
    ArduPilot learned on this vehicle; 0.39/0.3617 = 1.078 for the SITL quad of docs/ardupilot.md). ``mot_thst_expo`` is only checked
    (ArduPilot's own range [-1, 1]): the model is linear because ArduPilot linearises with it —
    the assumption is that it matches the propellers."""
    _check_hover("MOT_THST_HOVER", mot_thst_hover)
    _check_mass("vehicle_mass_kg", vehicle_mass_kg)
    _check_mass("hover_payload_kg", hover_payload_kg, allow_zero=True)
    if not (math.isfinite(mot_thst_expo) and -1.0 <= mot_thst_expo <= 1.0):
        raise ValueError(f"MOT_THST_EXPO = {mot_thst_expo!r}: ArduPilot accepts [-1, 1]")
    if not (math.isfinite(compensation_gain) and 0.5 <= compensation_gain <= 2.0):
        raise ValueError(f"compensation_gain = {compensation_gain!r}: expected within [0.5, 2]")
    return ThrustModel((vehicle_mass_kg + hover_payload_kg) * g * compensation_gain / mot_thst_hover)


def thrust_model_from_hover_sample(hover01: float, hovering_mass_kg: float, g: float = G_M_S2) -> ThrustModel:
    """Calibration: the mean thrust value ``hover01`` that held ``hovering_mass_kg`` (everything
    the rotors lifted: the quad, plus the load if it hung) level, in still air, at zero climb."""
    _check_hover("hover01", hover01)
    _check_mass("hovering_mass_kg", hovering_mass_kg)
    return ThrustModel(hovering_mass_kg * g / hover01)


# ------------------------------------------------------------------ parameters
def guid_options_problem(value: float | None) -> str | None:
    """None when GUID_OPTIONS has bit 3 set; otherwise the refusal, naming the fix."""
    if value is None:
        return "GUID_OPTIONS was not read from the autopilot: cannot tell how it reads thrust; refusing to fly"
    if not math.isfinite(value) or value < 0 or value != int(value):
        return f"GUID_OPTIONS = {value!r} is not a bit mask; refusing to fly"
    if int(value) & GUID_OPTIONS_THRUST_BIT:
        return None
    return (f"GUID_OPTIONS = {int(value)} lacks bit 3 (value 8): ArduPilot would read the companion's thrust as a "
            f"climb rate, not as thrust; set GUID_OPTIONS = {int(value) | GUID_OPTIONS_THRUST_BIT} (or let the "
            f"companion set it) — refusing to fly")


def guid_options_with_thrust(value: float) -> int:
    """The GUID_OPTIONS value to write: the present bits plus bit 3."""
    return int(value) | GUID_OPTIONS_THRUST_BIT


# ------------------------------------------------------------------ terrain
def terrain_data_replies(lat_e7: int, lon_e7: int, grid_spacing_m: int, mask: int,
                         height_m: float) -> list[tuple[int, int, int, int, tuple[int, ...]]]:
    """TERRAIN_DATA ``(lat, lon, grid_spacing, gridbit, data)`` for every bit set in a
    TERRAIN_REQUEST's ``mask``: flat terrain at ``height_m`` AMSL (rounded to whole metres)."""
    h = round(height_m)
    if not -32768 <= h <= 32767:
        raise ValueError(f"height_m = {height_m}: TERRAIN_DATA heights are int16 metres")
    if not 0 <= mask < 1 << 64:
        raise ValueError(f"mask = {mask}: TERRAIN_REQUEST.mask is a uint64")
    if not 0 < grid_spacing_m < 1 << 16:
        raise ValueError(f"grid_spacing_m = {grid_spacing_m}: a uint16 of metres, > 0")
    data = (h,) * TERRAIN_BLOCK_POINTS
    return [(lat_e7, lon_e7, grid_spacing_m, bit, data) for bit in range(TERRAIN_GRID_BITS) if mask >> bit & 1]


# ------------------------------------------------------------------ payload
@dataclass(frozen=True, slots=True)
class LoadObservation:
    """A load position/velocity report in the paper's world frame (x north, y west, z up)."""

    t_us: int  # the autopilot's boot clock (same clock as the vehicle's telemetry)
    p_world_m: tuple[float, float, float]
    v_world_m_s: tuple[float, float, float]


def load_observation_from_payload(origin: GeoOrigin, time_boot_ms: int, lat_e7: int, lon_e7: int, alt_mm: int,
                                  vx_cm_s: int, vy_cm_s: int, vz_cm_s: int) -> LoadObservation:
    """The SITL slung payload's GLOBAL_POSITION_INT fields -> :class:`LoadObservation`.

    Position: ArduPilot's local plane about ``origin`` (pass the EKF origin, GPS_GLOBAL_ORIGIN,
    so the load lands in the frame of the vehicle's LOCAL_POSITION_NED), ``alt`` (mm AMSL), not
    ``relative_alt``. Velocity: vx/vy/vz are cm/s NED. Then NED -> world by ``longline.base.frames``."""
    p_ned = geodetic_to_ned_m(origin, lat_e7 * 1e-7, lon_e7 * 1e-7, alt_mm * 1e-3)
    v_ned = (vx_cm_s * 0.01, vy_cm_s * 0.01, vz_cm_s * 0.01)
    return LoadObservation(int(time_boot_ms) * 1000, frames.world_from_ned(p_ned), frames.world_from_ned(v_ned))


def cable_vector_world_m(quad_p_world_m: tuple[float, float, float],
                         load_p_world_m: tuple[float, float, float]) -> tuple[tuple[float, float, float], float]:
    """``(q, length)``: the unit cable direction from the load to the quad (the paper's q) and
    the distance; raises when the two points coincide (no direction)."""
    d = tuple(a - b for a, b in zip(quad_p_world_m, load_p_world_m))
    n = math.sqrt(sum(x * x for x in d))
    if not n > 1e-9:
        raise ValueError("quad and load at the same point: the cable direction is undefined")
    return (d[0] / n, d[1] / n, d[2] / n), n


__all__ = [
    "GUID_OPTIONS_THRUST_BIT",
    "G_M_S2",
    "PAYLOAD_COMPID",
    "LoadObservation",
    "ThrustModel",
    "cable_vector_world_m",
    "guid_options_problem",
    "guid_options_with_thrust",
    "load_observation_from_payload",
    "terrain_data_replies",
    "thrust_model_from_hover_sample",
    "thrust_model_from_params",
]
