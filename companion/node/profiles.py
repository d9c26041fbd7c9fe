"""Autopilot profiles: how the companion enters offboard attitude control, holds, lands and
normalises thrust on each autopilot. See docs/companion.md.

- ``longline``: the built-in SITL plant (PX4 custom modes); max thrust read from LL_THR_MAX_N.
- ``px4``: OFFBOARD (custom main mode 6); hold = AUTO.LOITER, land = MAV_CMD_NAV_LAND;
  thrust normalised so that MPC_THR_HOVER (read from the vehicle) lifts the quad alone
  (``max_thrust = m_q g / MPC_THR_HOVER``, PX4's thrust curve taken as linear); offboard loss
  after COM_OF_LOSS_T.
- ``ardupilot``: GUIDED_NOGPS (mode 20, entered before arming); GUID_OPTIONS bit 3 (value 8,
  thrust read as thrust, not as a climb rate) is checked by ``companion.node.ardupilot_flight``:
  the companion refuses to fly without it unless allowed to set it (``--set-params``); hold =
  mode BRAKE (17), land = mode LAND (9); ``max_thrust = m_q g / MOT_THST_HOVER`` only until the
  hover calibration (docs/ardupilot.md) replaces it; setpoint timeout GUID_TIMEOUT.
"""

from __future__ import annotations

from dataclasses import dataclass

from companion.node.mavlink_link import M


def px4_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


@dataclass(frozen=True)
class Profile:
    name: str
    offboard_mode: tuple[int, int]  # DO_SET_MODE param2, param3
    offboard_custom_mode: int  # what the heartbeat shows in offboard
    hold_mode: tuple[int, int]
    land_mode: tuple[int, int] | None  # None: MAV_CMD_NAV_LAND
    thrust_param: str  # parameter that gives the thrust scale
    thrust_param_is_hover: bool  # True: hover throttle (normalised); False: max thrust [N]
    required_params: tuple[tuple[str, float, int], ...] = ()  # (name, bits, mask) to set and verify

    def max_thrust_n(self, value: float, quad_mass_kg: float, g: float) -> float:
        if self.thrust_param_is_hover:
            if not 0.0 < value < 1.0:
                raise ValueError(f"{self.thrust_param} = {value}: a hover throttle must lie in (0, 1)")
            return quad_mass_kg * g / value
        if not value > 0.0:
            raise ValueError(f"{self.thrust_param} = {value}: must be positive")
        return value


PROFILES: dict[str, Profile] = {
    "longline": Profile("longline", (6, 0), px4_mode(6), (4, 3), None, "LL_THR_MAX_N", False),
    "px4": Profile("px4", (6, 0), px4_mode(6), (4, 3), None, "MPC_THR_HOVER", True),
    "ardupilot": Profile("ardupilot", (20, 0), 20, (17, 0), (9, 0), "MOT_THST_HOVER", True),
}

#: PX4 custom modes (main << 16 | sub << 24) by name, as the heartbeat shows them
PX4_MODE_NAMES = {px4_mode(1): "MANUAL", px4_mode(2): "ALTCTL", px4_mode(3): "POSCTL",
                  px4_mode(4, 1): "AUTO.READY", px4_mode(4, 2): "AUTO.TAKEOFF", px4_mode(4, 3): "AUTO.LOITER",
                  px4_mode(4, 4): "AUTO.MISSION", px4_mode(4, 5): "AUTO.RTL", px4_mode(4, 6): "AUTO.LAND",
                  px4_mode(4, 7): "AUTO.RTGS", px4_mode(4, 9): "AUTO.PRECLAND", px4_mode(5): "ACRO",
                  px4_mode(6): "OFFBOARD", px4_mode(7): "STABILIZED"}
#: ArduCopter flight modes (custom_mode is the mode number)
COPTER_MODE_NAMES = {0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
                     7: "CIRCLE", 9: "LAND", 16: "POSHOLD", 17: "BRAKE", 20: "GUIDED_NOGPS", 21: "SMART_RTL"}


def mode_name(profile: Profile, custom_mode: int) -> str:
    """The heartbeat's ``custom_mode`` by name (``0x...`` when unknown)."""
    names = COPTER_MODE_NAMES if profile.name == "ardupilot" else PX4_MODE_NAMES
    return names.get(custom_mode, f"{custom_mode:#x}")


def land_custom_mode(profile: Profile) -> int:
    """What the heartbeat shows while the autopilot lands (AUTO.LAND; ArduPilot LAND)."""
    return px4_mode(4, 6) if profile.land_mode is None else profile.land_mode[0]


__all__ = ["PROFILES", "Profile", "M", "mode_name", "land_custom_mode"]
