"""What the plant sends: the telemetry streams and their default rates, the encoding of each
message from the vehicle state and the plant's reading of it (``make``), and the load tracker's
NAMED_VALUE_FLOATs. Frames are converted at the wire by ``longline.base.frames`` (NED / FRD on the
wire, the paper's z-up frames inside). docs/mavlink.md lists every message."""

from __future__ import annotations

import math
import os

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402
from functools import cache  # noqa: E402
from typing import Any  # noqa: E402

from longline.base import frames  # noqa: E402
from longline.base.geodetic import GeoOrigin, ned_to_geodetic  # noqa: E402
from longline.base.mavwire import WireCodec  # noqa: E402
from sitl_plant import autopilot as ap  # noqa: E402
from sitl_plant.params import PlantConfig  # noqa: E402
from sitl_plant.realistic import SensorReading  # noqa: E402

SYSID = 1
AUTOPILOT_COMP = mavlink.MAV_COMP_ID_AUTOPILOT1
LOAD_COMP = mavlink.MAV_COMP_ID_PERIPHERAL

RETRANSMIT_WINDOW_S = 5.0  # a command retransmission (confirmation > 0) this soon after the original

# telemetry streams: message id -> default rate [Hz] (the component is the one make() sends from)
DEFAULT_RATES_HZ: dict[int, float] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 50.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0,
    mavlink.MAVLINK_MSG_ID_ODOMETRY: 100.0,
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 10.0,
}
#: messages the plant can send once on MAV_CMD_REQUEST_MESSAGE
REQUESTABLE = set(DEFAULT_RATES_HZ) | {mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION}
LOCKSTEP_BUNDLE = (mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                   mavlink.MAVLINK_MSG_ID_ODOMETRY)

#: what lockstep sends once per wall second while no client drives the clock
IDLE_STREAMS = (mavlink.MAVLINK_MSG_ID_SYS_STATUS, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                mavlink.MAVLINK_MSG_ID_HOME_POSITION, mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT)

SENSORS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
           | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
           | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
           | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mavlink.MAV_SYS_STATUS_PREARM_CHECK)
_IMU_FIELDS = 0b111111 | (1 << 9) | (1 << 11) | (1 << 12)  # HIGHRES_IMU fields_updated: acc, gyro, pressures, alt



@cache
def _origin(lat_deg: float, lon_deg: float, alt_m: float) -> GeoOrigin:
    return GeoOrigin(lat_deg, lon_deg, alt_m)

def make(mid: int, st: ap.VehicleState, rd: SensorReading, cfg: PlantConfig,
         start_unix_us: int) -> tuple[int, Any] | None:
    """``(component, message)`` of stream ``mid`` for vehicle state ``st`` reported as ``rd``;
    ``None`` for a message the plant does not send. A message of ``CODECS`` is built from
    ``wire_values``, the one statement of its content."""
    if mid in CODECS:
        comp, values = wire_values(mid, st, rd)
        return comp, CODECS[mid].message(*values)
    t_ms = st.t_us // 1000
    M = mavlink
    if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (M.MAV_MODE_FLAG_SAFETY_ARMED if st.armed else 0)
        status = (M.MAV_STATE_CRITICAL if st.failsafe else
                  M.MAV_STATE_ACTIVE if st.armed else M.MAV_STATE_STANDBY)
        return AUTOPILOT_COMP, M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4,
                                                            base, st.mode, status, 3)
    if mid == M.MAVLINK_MSG_ID_SYS_STATUS:
        return AUTOPILOT_COMP, M.MAVLink_sys_status_message(SENSORS, SENSORS, SENSORS, 200, 16200, -1,
                                                             100, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    if mid == M.MAVLINK_MSG_ID_SYSTEM_TIME:
        return AUTOPILOT_COMP, M.MAVLink_system_time_message(start_unix_us + st.t_us, t_ms)
    quat_ned = frames.quat_ned_frd_from_world_flu(rd.quat)
    pq = frames.ned_from_world(rd.p_q)
    vq = frames.ned_from_world(rd.v_q)
    if mid == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
        # the one local-plane conversion (ArduPilot's Location formulas), as the companion reads it back
        lat, lon, alt = ned_to_geodetic(_origin(cfg.origin_lat_deg, cfg.origin_lon_deg, cfg.origin_alt_m), *pq)
        yaw = frames.euler_from_quat(quat_ned)[2]
        hdg = int(round(math.degrees(yaw) % 360.0 * 100)) % 36000
        return AUTOPILOT_COMP, M.MAVLink_global_position_int_message(
            t_ms, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
            int(round(-pq[2] * 1000)), *(int(round(x * 100)) for x in vq), hdg)
    if mid == M.MAVLINK_MSG_ID_HOME_POSITION:
        return AUTOPILOT_COMP, M.MAVLink_home_position_message(
            int(round(cfg.origin_lat_deg * 1e7)), int(round(cfg.origin_lon_deg * 1e7)),
            int(round(cfg.origin_alt_m * 1000)), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
            st.t_us)
    if mid == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
        landed = (M.MAV_LANDED_STATE_ON_GROUND if st.pinned else
                  M.MAV_LANDED_STATE_LANDING if st.mode == ap.MODE_LAND else M.MAV_LANDED_STATE_IN_AIR)
        return AUTOPILOT_COMP, M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, landed)
    if mid == M.MAVLINK_MSG_ID_BATTERY_STATUS:
        cells = [4050] * 4 + [65535] * 6
        return AUTOPILOT_COMP, M.MAVLink_battery_status_message(
            0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 2500, cells, -1, -1, -1, 100)
    if mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
        caps = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                # the mission protocol (sitl_plant/server/missions.py): INT items, fence, rally
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
        return AUTOPILOT_COMP, M.MAVLink_autopilot_version_message(
            caps, (1 << 24) | (15 << 16) | (0xFF), 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 1)
    return None


def named_values(st: ap.VehicleState, rd: SensorReading) -> list[tuple[bytes, float]]:
    """The load tracker's NAMED_VALUE_FLOATs (name, value)."""
    out = [(b"TENSION_N", rd.tension_n), (b"LOAD_KG", st.m_l), (b"RELEASE_KG", st.released_kg)]
    if st.real is not None:  # the realistic plant's contact state (truth, for tests and logs)
        out += [(b"LOAD_GND", st.real.load_on_ground), (b"CABLE_TAUT", st.real.taut)]
    return out


#: the messages of every period or most (the lockstep bundle, ATTITUDE, HIGHRES_IMU, the load
#: tracker's NAMED_VALUE_FLOATs) packed by ``struct`` directly (``longline.base.mavwire``): the
#: same bytes as ``make`` / ``named_values`` + pymavlink's pack, a fraction of the time
#: (docs/performance.md; ``tests/processes/test_telemetry_wire.py``)
CODECS = {cls.id: WireCodec(cls) for cls in (mavlink.MAVLink_attitude_quaternion_message,
                                             mavlink.MAVLink_local_position_ned_message,
                                             mavlink.MAVLink_odometry_message,
                                             mavlink.MAVLink_attitude_message,
                                             mavlink.MAVLink_highres_imu_message)}
NAMED_VALUE = WireCodec(mavlink.MAVLink_named_value_float_message)  # wire order: time_boot_ms, value, name
_NAN = float("nan")
_ODOM_TAIL = (_NAN,) * 4  # q: a point mass has no attitude
_ODOM_COV = (_NAN,) + (0.0,) * 20  # NaN first element: covariance unknown


def wire_values(mid: int, st: ap.VehicleState, rd: SensorReading) -> tuple[int, tuple]:
    """``(component, values in wire order)`` of a message of ``CODECS``: what ``make`` puts in it."""
    M = mavlink
    if mid == M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
        return AUTOPILOT_COMP, (st.t_us // 1000, *frames.quat_ned_frd_from_world_flu(rd.quat),
                                *frames.frd_from_flu(rd.w_q), 0.0, 0.0, 0.0, 0.0)
    if mid == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
        return AUTOPILOT_COMP, (st.t_us // 1000, *frames.ned_from_world(rd.p_q), *frames.ned_from_world(rd.v_q))
    if mid == M.MAVLINK_MSG_ID_ODOMETRY:
        return LOAD_COMP, (st.t_us, *frames.ned_from_world(rd.p_l), *_ODOM_TAIL, *frames.ned_from_world(rd.v_l),
                           _NAN, _NAN, _NAN, *_ODOM_COV, *_ODOM_COV, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_NED,
                           0, M.MAV_ESTIMATOR_TYPE_UNKNOWN, 100)
    if mid == M.MAVLINK_MSG_ID_ATTITUDE:
        return AUTOPILOT_COMP, (st.t_us // 1000, *frames.euler_from_quat(frames.quat_ned_frd_from_world_flu(rd.quat)),
                                *frames.frd_from_flu(rd.w_q))
    if mid == M.MAVLINK_MSG_ID_HIGHRES_IMU:  # acc: the specific force, body (see Sensing._exact_reading)
        alt = -frames.ned_from_world(rd.p_q)[2]
        return AUTOPILOT_COMP, (st.t_us, *frames.frd_from_flu(rd.acc_b), *frames.frd_from_flu(rd.w_q), 0.2, 0.0, 0.4,
                                1013.25 - 0.12 * alt, 0.0, alt, 25.0, _IMU_FIELDS, 0)
    raise KeyError(mid)
