"""ArduSub's MAVLink vocabulary as the service uses it (DESIGN.md section 2).

Constants, and builders for the few messages the service sends. No I/O.
"""

from __future__ import annotations

from guidance.link import MavMessage, mavlink_dialect
from guidance.types import Command, TrackTarget

m = mavlink_dialect

MODE_GUIDED = 4
"""ArduSub's custom_mode number of GUIDED."""

MAV_TYPE_SUBMARINE = 12
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
ARMED_FLAG = 128  # MAV_MODE_FLAG_SAFETY_ARMED in base_mode

FRAME_LOCAL_NED = 1
FRAME_BODY_NED = 8

TYPE_MASK_SURGE_YAW_RATE = 1479
"""Velocity and yaw rate used; position, acceleration and yaw ignored (0x05C7)."""
TYPE_MASK_HOLD = 1472
"""Position, velocity and yaw rate used; acceleration and yaw ignored (0x05C0)."""

MSG_ATTITUDE = 30
MSG_LOCAL_POSITION_NED = 32
MSG_MISSION_CURRENT = 42
MSG_GPS_GLOBAL_ORIGIN = 49


def is_armed(heartbeat: MavMessage) -> bool:
    return bool(heartbeat.base_mode & ARMED_FLAG)


def is_autopilot_heartbeat(heartbeat: MavMessage) -> bool:
    """A HEARTBEAT sent by a flight controller (not a GCS, companion or camera)."""
    return bool(
        heartbeat.autopilot != MAV_AUTOPILOT_INVALID
        and heartbeat.type not in (m.MAV_TYPE_GCS, MAV_TYPE_ONBOARD_CONTROLLER)
    )


def companion_heartbeat() -> MavMessage:
    """The 1 Hz HEARTBEAT of an onboard controller (type 18, autopilot 8)."""
    return m.MAVLink_heartbeat_message(
        MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, m.MAV_STATE_ACTIVE, 3
    )


def _position_target(
    time_boot_ms: int,
    target: tuple[int, int],
    frame: int,
    type_mask: int,
    position_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
    surge_m_s: float = 0.0,
    yaw_rate_rad_s: float = 0.0,
    vz_m_s: float = 0.0,
    sway_m_s: float = 0.0,
) -> MavMessage:
    """SET_POSITION_TARGET_LOCAL_NED; fields a type_mask ignores are sent as zero."""
    return m.MAVLink_set_position_target_local_ned_message(
        time_boot_ms, target[0], target[1], frame, type_mask, *position_m,
        surge_m_s, sway_m_s, vz_m_s,  # velocity: forward, right and down
        0.0, 0.0, 0.0,  # acceleration
        0.0, yaw_rate_rad_s,  # yaw, yaw rate
    )  # fmt: skip


def surge_yaw_rate_setpoint(
    time_boot_ms: int, target: tuple[int, int], command: Command, vz_m_s: float = 0.0
) -> MavMessage:
    """Body frame, type_mask 1479: vx = surge, vy = sway (0 for an underactuated vehicle),
    vz (0: hold depth) and the yaw rate."""
    return _position_target(
        time_boot_ms,
        target,
        FRAME_BODY_NED,
        TYPE_MASK_SURGE_YAW_RATE,
        surge_m_s=command.surge_m_s,
        sway_m_s=command.sway_m_s,
        vz_m_s=vz_m_s,
        yaw_rate_rad_s=command.yaw_rate_rad_s,
    )


def track_setpoint(
    time_boot_ms: int,
    target: tuple[int, int],
    track: TrackTarget,
    yaw_rate_rad_s: float,
    down_m: float,
    vz_m_s: float,
) -> MavMessage:
    """A moving position target with its velocity and a yaw rate (local NED, type_mask 1472):
    ArduSub's position controller keeps the vehicle on the point (surge and sway), and holds
    the last point if the stream stops."""
    return m.MAVLink_set_position_target_local_ned_message(
        time_boot_ms, target[0], target[1], FRAME_LOCAL_NED, TYPE_MASK_HOLD,
        track.north_m, track.east_m, down_m,
        track.north_m_s, track.east_m_s, vz_m_s,
        0.0, 0.0, 0.0,  # acceleration
        0.0, yaw_rate_rad_s,  # yaw, yaw rate
    )  # fmt: skip


def hold_setpoint(
    time_boot_ms: int, target: tuple[int, int], north_m: float, east_m: float, down_m: float
) -> MavMessage:
    """Position target with zero velocity and yaw rate (type_mask 1472, local NED).

    Zero velocity alone lets a real ArduSub coast metres; this holds it (DESIGN.md 2a).
    """
    return _position_target(
        time_boot_ms, target, FRAME_LOCAL_NED, TYPE_MASK_HOLD, (north_m, east_m, down_m)
    )


def command_long(target: tuple[int, int], command: int, *params: float) -> MavMessage:
    values = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
    return m.MAVLink_command_long_message(target[0], target[1], command, 0, *values)


def message_interval(target: tuple[int, int], message_id: int, rate_hz: float) -> MavMessage:
    """MAV_CMD_SET_MESSAGE_INTERVAL (511): ArduSub streams nothing unless asked."""
    return command_long(target, m.MAV_CMD_SET_MESSAGE_INTERVAL, message_id, 1e6 / rate_hz)


def request_message(target: tuple[int, int], message_id: int) -> MavMessage:
    """MAV_CMD_REQUEST_MESSAGE (512), e.g. GPS_GLOBAL_ORIGIN."""
    return command_long(target, m.MAV_CMD_REQUEST_MESSAGE, message_id)


def set_mode(target: tuple[int, int], mode: int) -> MavMessage:
    """MAV_CMD_DO_SET_MODE (176) with the custom-mode flag; ArduSub answers COMMAND_ACK."""
    return command_long(
        target, m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, float(mode)
    )


def arm(target: tuple[int, int]) -> MavMessage:
    """MAV_CMD_COMPONENT_ARM_DISARM (400), param1 = 1."""
    return command_long(target, m.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
