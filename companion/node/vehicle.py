"""The autopilot as the companion sees it: how it is described, and what is asked of its link.

:func:`vehicle_text` describes the vehicle as its autopilot reports it (events, refusals).
:class:`LinkSetup` asks for the telemetry streams and parameters the companion needs once the
autopilot is connected, asks again for what a lossy link lost, and sets the profile's required
parameter bits (ArduPilot: GUID_OPTIONS bit 3, thrust read as thrust).
"""

from __future__ import annotations

from typing import Any, Callable

from companion.node.mavlink_link import M
from companion.node.profiles import Profile, mode_name


def vehicle_text(view: Any, profile: Profile) -> str:
    """The vehicle as its autopilot reports it: armed, mode, system status, landed state."""
    st = M.enums["MAV_STATE"].get(view.system_status)
    ls = M.enums["MAV_LANDED_STATE"].get(view.landed_state)
    failsafe = view.system_status in (M.MAV_STATE_CRITICAL, M.MAV_STATE_EMERGENCY,
                                      M.MAV_STATE_FLIGHT_TERMINATION)
    return (f"{'armed' if view.armed else 'disarmed'}, mode {mode_name(profile, view.custom_mode)}, "
            f"system status {st.name.removeprefix('MAV_STATE_') if st else view.system_status}"
            f"{' (failsafe)' if failsafe else ''}, landed state "
            f"{ls.name.removeprefix('MAV_LANDED_STATE_') if ls else view.landed_state}")


class LinkSetup:
    """Streams and parameters asked of the autopilot (``link``: the ``MavlinkLink``)."""

    def __init__(self, link: Any, profile: Profile, event: Callable[[str, str], None]):
        self.link = link
        self.profile = profile
        self.event = event
        self.streams_wanted: list[tuple[int, float]] = []  # (message id, rate [Hz])
        self.checked: float | None = None  # monotonic time of the last check (None: not connected)
        self.param_set_sent = False

    def names(self) -> tuple[str, ...]:
        """The parameters the companion reads: the thrust scale and the required ones."""
        return (self.profile.thrust_param, *(n for n, _, _ in self.profile.required_params))

    def connected(self, rate_hz: float, load_rate_hz: float | None, now: float) -> None:
        """Ask for the state streams at ``rate_hz`` (the load's ODOMETRY at ``load_rate_hz``,
        default the same; a lower one makes the control loop step on the quad's position), the
        NAMED_VALUE_FLOATs at 50 Hz, and the parameters."""
        link = self.link
        for mid in (M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
            link.set_interval(mid, rate_hz)
        if link.load_source == "odometry":
            load_rate = load_rate_hz or rate_hz
            link.set_interval(M.MAVLINK_MSG_ID_ODOMETRY, load_rate)
            link.trigger_on_position = load_rate < 0.99 * rate_hz
        link.set_interval(M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, 50.0)
        self.streams_wanted = [(mid, rate_hz) for mid in (M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
                                                          M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)]
        if link.load_source == "odometry":
            self.streams_wanted.append((M.MAVLINK_MSG_ID_ODOMETRY, load_rate))
        self.checked = now
        for name in self.names():
            link.request_param(name)

    def check(self, now: float) -> None:
        """A lossy link may lose a SET_MESSAGE_INTERVAL (an ack does not say which stream it
        answers) or a PARAM_VALUE: once a second (the loop calls this while idle), ask again for
        a stream whose stamps step slower than asked (only seen while the vehicle's clock runs)
        and for a parameter not read yet (docs/faults.md)."""
        if self.checked is None or now - self.checked < 1.0:
            return
        self.checked = now
        for mid, rate in self.streams_wanted:
            step = self.link.stream_step_us.get(mid)
            if step is not None and step > 1.5e6 / rate:
                self.link.set_interval(mid, rate)
        for name in self.names():
            if name not in self.link.view.params:
                self.link.request_param(name)

    def set_required(self) -> None:
        """Set the profile's required parameter bits where they are read and differ (once)."""
        for name, bits, mask in self.profile.required_params:
            have = self.link.view.params.get(name)
            if have is None or (int(have) & mask) == bits:
                continue
            if not self.param_set_sent:
                self.param_set_sent = True
                self.link.set_param(name, float((int(have) & ~mask) | bits))
                self.event("link", f"setting {name} to {(int(have) & ~mask) | bits} (thrust read as thrust)")

    def verified(self) -> bool:
        """The required parameter bits are read back as set."""
        params = self.link.view.params
        return all(name in params and (int(params[name]) & mask) == bits
                   for name, bits, mask in self.profile.required_params)
