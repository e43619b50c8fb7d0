"""ArduSub's identity and fixed rules, as the stub reproduces them (docs/vehicle.md).

Flight modes and which of them need a position estimate, the HEARTBEAT `base_mode` flags,
AUTOPILOT_VERSION's version word and capability bits, the arming magic numbers, and
ArduSub's handling of a commanded yaw rate. Constants come from the pymavlink dialect where
it has them. Pure: no I/O, no state.

The design behind it: docs/design.md sections 4.1, 4.2, 4.8 and 4.9.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from guidance.link import mavlink_dialect as m


@dataclass(frozen=True, slots=True)
class FlightMode:
    """One ArduSub flight mode: its `custom_mode` number and what it needs."""

    number: int
    name: str
    needs_position: bool  # refused without a position estimate and an EKF origin
    guided_flag: bool  # sets MAV_MODE_FLAG_GUIDED_ENABLED in HEARTBEAT.base_mode


MODES: tuple[FlightMode, ...] = (
    FlightMode(m.SUB_MODE_STABILIZE, "STABILIZE", False, False),
    FlightMode(m.SUB_MODE_ACRO, "ACRO", False, False),
    FlightMode(m.SUB_MODE_ALT_HOLD, "ALT_HOLD", False, False),
    FlightMode(m.SUB_MODE_AUTO, "AUTO", True, True),
    FlightMode(m.SUB_MODE_GUIDED, "GUIDED", True, True),
    FlightMode(m.SUB_MODE_CIRCLE, "CIRCLE", True, True),
    FlightMode(m.SUB_MODE_SURFACE, "SURFACE", False, False),
    FlightMode(m.SUB_MODE_POSHOLD, "POSHOLD", True, True),
    FlightMode(m.SUB_MODE_MANUAL, "MANUAL", False, False),
    FlightMode(m.SUB_MODE_MOTORDETECT, "MOTOR_DETECT", False, False),
    FlightMode(m.SUB_MODE_SURFTRAK, "SURFTRAK", False, False),
)
MODES_BY_NUMBER = {mode.number: mode for mode in MODES}
MODES_BY_NAME = {mode.name: mode for mode in MODES}

GUIDED = MODES_BY_NAME["GUIDED"]
AUTO = MODES_BY_NAME["AUTO"]

ARM_FORCE_MAGIC = 2989.0
"""COMPONENT_ARM_DISARM param2 that skips the arming checks."""
DISARM_FORCE_MAGIC = 21196.0
"""COMPONENT_ARM_DISARM param2 that forces a disarm."""

_BASE_MODE_DISARMED = (
    m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    | m.MAV_MODE_FLAG_STABILIZE_ENABLED
    | m.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
)  # 81, as ArduSub reports it

SETPOINT_FRAMES = frozenset(
    {
        m.MAV_FRAME_LOCAL_NED,
        m.MAV_FRAME_LOCAL_OFFSET_NED,
        m.MAV_FRAME_BODY_NED,
        m.MAV_FRAME_BODY_OFFSET_NED,
        m.MAV_FRAME_BODY_FRD,
    }
)
"""Frames ArduSub accepts in SET_POSITION_TARGET_LOCAL_NED; others are dropped silently."""
BODY_FRAMES = frozenset({m.MAV_FRAME_BODY_NED, m.MAV_FRAME_BODY_OFFSET_NED, m.MAV_FRAME_BODY_FRD})
"""Frames whose position and velocity are rotated by the yaw at receipt."""
OFFSET_FRAMES = frozenset({m.MAV_FRAME_LOCAL_OFFSET_NED} | BODY_FRAMES)
"""Frames whose position is an offset from the vehicle's current position."""

YAW_RATE_CAP_DEG_S = 60
"""ArduSub caps positive commanded yaw rates at 60 deg/s (docs/vehicle.md)."""

DATA_STREAMS: dict[int, tuple[int, ...]] = {
    m.MAV_DATA_STREAM_EXTENDED_STATUS: (
        m.MAVLINK_MSG_ID_SYS_STATUS,
        m.MAVLINK_MSG_ID_GPS_RAW_INT,
        m.MAVLINK_MSG_ID_MISSION_CURRENT,
    ),
    m.MAV_DATA_STREAM_POSITION: (
        m.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
        m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    ),
    m.MAV_DATA_STREAM_EXTRA1: (m.MAVLINK_MSG_ID_ATTITUDE,),
    m.MAV_DATA_STREAM_EXTRA3: (m.MAVLINK_MSG_ID_EKF_STATUS_REPORT,),
}
"""REQUEST_DATA_STREAM's groups, as far as the stub sends their messages. Measured on an
ArduSub 4.7 SITL, one stream requested at a time: POSITION is LOCAL_POSITION_NED and
GLOBAL_POSITION_INT; EXTRA1 ATTITUDE (with AHRS2, SIMSTATE); EXTENDED_STATUS SYS_STATUS,
GPS_RAW_INT, MISSION_CURRENT (with MEMINFO, POWER_STATUS, NAV_CONTROLLER_OUTPUT); EXTRA3
EKF_STATUS_REPORT (with AHRS, SYSTEM_TIME, VIBRATION and more); RAW_SENSORS, RC_CHANNELS
and EXTRA2 hold none of the stub's messages. A request sets the interval of every message of
its group on that link to 1 / rate, overriding a SET_MESSAGE_INTERVAL; rate 0 or
start_stop 0 stops them; stream 0 (ALL) sets every group."""
GPS_ENABLE_PARAM = "SIM_GPS1_ENABLE"
"""The SITL's parameter that switches its simulated GPS on (1) and off (0)."""
EKF_GOOD_FLAGS = 0x33F
"""EKF_STATUS_REPORT flags of a healthy EKF on GPS (attitude, velocities, positions and
their predictions), as ArduSub's SITL reports them."""
EKF_NO_POSITION_FLAGS = 0x25
"""The flags once the EKF has dropped its horizontal position: attitude, vertical velocity
and vertical position only."""
EKF_KEEPS_POSITION_S = 7.0
"""With the GPS off, the EKF still flags a horizontal position this long (measured on the
SITL: 7.1 s)."""
POSITION_STREAM_LASTS_S = 15.0
"""With the GPS off, LOCAL_POSITION_NED goes on (dead reckoning) this long (SITL: 15.1 s)."""

SENSORS = (0x1331FD2F, 0x12219D2F, 0x13319D2F)
"""SYS_STATUS's sensors present, enabled and healthy, as an ArduSub 4.7 SITL reports them
(with a battery at 12.6 V, 100 %): the geofence present, not enabled, healthy. Ground
stations read these bits (MAVProxy says "fence breach" for an unhealthy geofence)."""

CAPABILITIES = (
    m.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | m.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | m.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | m.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | m.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION
    | m.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | m.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | m.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)
"""AUTOPILOT_VERSION.capabilities (MAVSDK needs MISSION_INT to use the _INT messages)."""


def mode_by_name(name: str) -> FlightMode:
    """A mode by its name (case-insensitive); KeyError lists the valid names."""
    try:
        return MODES_BY_NAME[name.upper()]
    except KeyError:
        raise KeyError(f"unknown mode {name!r} (one of {', '.join(MODES_BY_NAME)})") from None


def base_mode(mode: FlightMode, armed: bool) -> int:
    """HEARTBEAT.base_mode: 81 disarmed, +8 in AUTO/GUIDED/CIRCLE/POSHOLD, +128 armed."""
    flags = int(_BASE_MODE_DISARMED)
    if mode.guided_flag:
        flags |= m.MAV_MODE_FLAG_GUIDED_ENABLED
    if armed:
        flags |= m.MAV_MODE_FLAG_SAFETY_ARMED
    return flags


def system_status(armed: bool) -> int:
    """HEARTBEAT.system_status: STANDBY on the bench, ACTIVE when armed."""
    return int(m.MAV_STATE_ACTIVE if armed else m.MAV_STATE_STANDBY)


def flight_sw_version(version: str) -> int:
    """AUTOPILOT_VERSION.flight_sw_version for "MAJOR.MINOR.PATCH", an official release.

    ArduPilot packs it as major << 24 | minor << 16 | patch << 8 | FIRMWARE_VERSION_TYPE.
    """
    parts = version.split(".")
    if len(parts) != 3 or not all(part.isdigit() and int(part) < 256 for part in parts):
        raise ValueError(f"firmware version {version!r}: expected MAJOR.MINOR.PATCH")
    major, minor, patch = (int(part) for part in parts)
    return (major << 24) | (minor << 16) | (patch << 8) | int(m.FIRMWARE_VERSION_TYPE_OFFICIAL)


HEADING_TURN_BAND_RAD = math.radians(5.0)
"""A GUIDED heading further than this from the vehicle's is flown as a turn at the slew rate
sent; a nearer one as the heading itself (ArduSub's MAX_YAW_ERROR)."""
HEADING_SLEW_MAX_RAD_S = math.radians(60.0)
"""The fastest ArduSub moves its heading target for a GUIDED heading: the slew rate sent is
capped there, and a near heading is slewed to at this rate (ATC_SLEW_YAW, 6000 cdeg/s)."""


def heading_turn(
    error_rad: float,
    slew_rad_s: float,
    band_rad: float = HEADING_TURN_BAND_RAD,
    max_rad_s: float = HEADING_SLEW_MAX_RAD_S,
) -> tuple[float, bool]:
    """How ArduSub moves its heading target for a GUIDED heading `error_rad` from the
    vehicle's heading, sent with `slew_rad_s` (docs/vehicle.md): beyond `band_rad` it turns
    towards it at the slew rate (at most `max_rad_s`) as a yaw-rate target, without
    stopping; within, it slews to the heading at `max_rad_s` and stops there. Returns the
    rate (signed when turning) and whether it stops at the heading. `band_rad` 0: always a
    heading, at the slew rate sent."""
    if band_rad <= 0.0:
        return min(slew_rad_s, max_rad_s), True
    if abs(error_rad) > band_rad:
        return math.copysign(min(slew_rad_s, max_rad_s), error_rad), False
    return max_rad_s, True


def ardusub_yaw_rate(yaw_rate_rad_s: float) -> float:
    """The yaw rate ArduSub actually flies for a commanded one (docs/vehicle.md).

    The rate passes through whole degrees per second (truncated toward zero, so anything
    below 1 deg/s does not turn at all) and positive rates are capped at 60 deg/s.
    """
    whole_deg_s = math.trunc(math.degrees(yaw_rate_rad_s))
    return math.radians(min(whole_deg_s, YAW_RATE_CAP_DEG_S))
