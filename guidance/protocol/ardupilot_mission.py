"""What ArduSub accepts in an uploaded mission item, and how it stores what it accepts.

The one place for these rules: the mission files (`guidance.protocol.mission_files`) check
items with them before anything is sent, and the stub (`sitl.mission_store`) answers uploads
with them. Each rule was read in ArduPilot's sources and measured on an ArduSub SITL
(4.7.0-dev) by uploading one item of each kind and downloading it back (docs/missions.md):

- `AP_Mission::sanity_check_params` runs first: a NaN in param1..param4 is refused
  (MAV_MISSION_INVALID_PARAMn) except param4 of NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF and
  NAV_VTOL_TAKEOFF and param3/param4 of NAV_VTOL_LAND; an infinity is always refused.
- `AP_Mission::mavlink_int_to_mission_cmd` then knows a fixed list of commands (`COMMANDS`);
  any other is MAV_MISSION_UNSUPPORTED. For a command with a location, latitude and
  longitude out of range are MAV_MISSION_INVALID_PARAM5_X / 6_Y, an altitude that is NaN or
  83 km or more is MAV_MISSION_INVALID_PARAM7, and the frame must be MISSION (2) or GLOBAL (0),
  GLOBAL_RELATIVE_ALT (3), GLOBAL_TERRAIN_ALT (10) or their _INT twins (5, 6, 11); it is
  stored, and returned, as 0, 3 or 10 (MISSION as 0). Anything else is
  MAV_MISSION_UNSUPPORTED_FRAME. A command without a location takes any frame and is
  returned in frame 0 with no position.
- `MissionItemProtocol_Waypoints::append_item` refuses a DO_JUMP to seq 0 (home) or past the
  end of the mission being uploaded with MAV_MISSION_ERROR.
- Storage keeps only some parameters of each command (`CommandRule.kept_params`, those that
  come back as sent) and NAV_WAYPOINT's hold time in whole seconds; it keeps altitudes in
  centimetres (`stored_difference` compares them to that).

Pure: values and functions, no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from guidance.link import MavMessage
from guidance.link import mavlink_dialect as m
from guidance.protocol.mission import MissionItem

LOCATION_ALT_MAX_M = 83000.0
"""ArduPilot's Location altitude limit (LOCATION_ALT_MAX_M)."""
ALTITUDE_STORED_M = 0.01
"""ArduPilot stores a location's altitude in centimetres."""


@dataclass(frozen=True, slots=True)
class CommandRule:
    """How ArduSub stores one command."""

    has_location: bool
    """It keeps a latitude, longitude and altitude (and so checks them and the frame)."""
    kept_params: tuple[int, ...]
    """Which of param1..param4 come back as they were sent."""
    nan_params: tuple[int, ...] = ()
    """Which of param1..param4 may be NaN (`AP_Mission::sanity_check_params`)."""


_LOCATED = True
_BARE = False

COMMANDS: Mapping[int, CommandRule] = {
    m.MAV_CMD_NAV_WAYPOINT: CommandRule(_LOCATED, (1,), (4,)),
    m.MAV_CMD_NAV_LOITER_UNLIM: CommandRule(_LOCATED, (3,)),
    m.MAV_CMD_NAV_LOITER_TURNS: CommandRule(_LOCATED, (1, 3)),
    m.MAV_CMD_NAV_LOITER_TIME: CommandRule(_LOCATED, (1,)),
    m.MAV_CMD_NAV_RETURN_TO_LAUNCH: CommandRule(_BARE, ()),
    m.MAV_CMD_NAV_LAND: CommandRule(_LOCATED, (1,), (4,)),
    m.MAV_CMD_NAV_TAKEOFF: CommandRule(_LOCATED, (1,), (4,)),
    m.MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT: CommandRule(_LOCATED, (1,)),
    m.MAV_CMD_NAV_LOITER_TO_ALT: CommandRule(_LOCATED, (2,)),
    m.MAV_CMD_NAV_SPLINE_WAYPOINT: CommandRule(_LOCATED, (1,)),
    m.MAV_CMD_NAV_ALTITUDE_WAIT: CommandRule(_BARE, (1, 2, 3)),
    m.MAV_CMD_NAV_VTOL_TAKEOFF: CommandRule(_LOCATED, (), (4,)),
    m.MAV_CMD_NAV_VTOL_LAND: CommandRule(_LOCATED, (1,), (3, 4)),
    m.MAV_CMD_NAV_GUIDED_ENABLE: CommandRule(_LOCATED, (1,)),
    m.MAV_CMD_NAV_DELAY: CommandRule(_BARE, (1, 2, 3, 4)),
    m.MAV_CMD_NAV_PAYLOAD_PLACE: CommandRule(_LOCATED, (1,)),
    m.MAV_CMD_CONDITION_DELAY: CommandRule(_BARE, (1,)),
    m.MAV_CMD_CONDITION_DISTANCE: CommandRule(_BARE, (1,)),
    m.MAV_CMD_CONDITION_YAW: CommandRule(_BARE, (1, 2, 3, 4)),
    m.MAV_CMD_DO_JUMP: CommandRule(_BARE, (1, 2)),
    m.MAV_CMD_DO_CHANGE_SPEED: CommandRule(_BARE, (1, 2, 3)),
    m.MAV_CMD_DO_SET_HOME: CommandRule(_LOCATED, (1,)),
    m.MAV_CMD_DO_SET_RELAY: CommandRule(_BARE, (1, 2)),
    m.MAV_CMD_DO_REPEAT_RELAY: CommandRule(_BARE, (1, 2, 3)),
    m.MAV_CMD_DO_SET_SERVO: CommandRule(_BARE, (1, 2)),
    m.MAV_CMD_DO_REPEAT_SERVO: CommandRule(_BARE, (1, 2, 3, 4)),
    m.MAV_CMD_DO_LAND_START: CommandRule(_LOCATED, ()),
    m.MAV_CMD_DO_GO_AROUND: CommandRule(_LOCATED, ()),
    m.MAV_CMD_DO_SET_REVERSE: CommandRule(_BARE, (1,)),
    m.MAV_CMD_DO_SET_ROI_LOCATION: CommandRule(_LOCATED, (1,)),
    m.MAV_CMD_DO_SET_ROI_NONE: CommandRule(_BARE, (1,)),
    m.MAV_CMD_DO_SET_ROI: CommandRule(_LOCATED, (1,)),
    m.MAV_CMD_DO_DIGICAM_CONFIGURE: CommandRule(_BARE, (1, 2, 3, 4)),
    m.MAV_CMD_DO_DIGICAM_CONTROL: CommandRule(_BARE, (1, 2, 3, 4)),
    m.MAV_CMD_DO_MOUNT_CONTROL: CommandRule(_BARE, (1, 2, 3)),
    m.MAV_CMD_DO_SET_CAM_TRIGG_DIST: CommandRule(_BARE, (1, 3)),
    m.MAV_CMD_DO_FENCE_ENABLE: CommandRule(_BARE, (1,)),
    m.MAV_CMD_DO_PARACHUTE: CommandRule(_BARE, (1,)),
    m.MAV_CMD_DO_INVERTED_FLIGHT: CommandRule(_BARE, (1,)),
    m.MAV_CMD_DO_GRIPPER: CommandRule(_BARE, (1, 2)),
    m.MAV_CMD_DO_AUTOTUNE_ENABLE: CommandRule(_BARE, (1,)),
    m.MAV_CMD_NAV_SET_YAW_SPEED: CommandRule(_BARE, (1, 2, 3)),
    m.MAV_CMD_DO_SET_RESUME_REPEAT_DIST: CommandRule(_BARE, (1,)),
    m.MAV_CMD_DO_SPRAYER: CommandRule(_BARE, (1,)),
    m.MAV_CMD_DO_GUIDED_LIMITS: CommandRule(_BARE, (1, 2, 3, 4)),
    m.MAV_CMD_DO_ENGINE_CONTROL: CommandRule(_BARE, (3,)),
    m.MAV_CMD_SET_CAMERA_ZOOM: CommandRule(_BARE, (1, 2)),
    m.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: CommandRule(_BARE, (1, 2, 3, 4)),
    m.MAV_CMD_IMAGE_START_CAPTURE: CommandRule(_BARE, (1, 2, 3, 4)),
    m.MAV_CMD_IMAGE_STOP_CAPTURE: CommandRule(_BARE, (1,)),
    m.MAV_CMD_VIDEO_START_CAPTURE: CommandRule(_BARE, (1,)),
    m.MAV_CMD_VIDEO_STOP_CAPTURE: CommandRule(_BARE, (1,)),
    m.MAV_CMD_DO_WINCH: CommandRule(_BARE, (1, 2, 3, 4)),
}
"""Every command ArduSub stores in a mission (measured on its SITL; any other is refused)."""

STORED_FRAME: Mapping[int, int] = {
    m.MAV_FRAME_MISSION: m.MAV_FRAME_GLOBAL,
    m.MAV_FRAME_GLOBAL: m.MAV_FRAME_GLOBAL,
    m.MAV_FRAME_GLOBAL_INT: m.MAV_FRAME_GLOBAL,
    m.MAV_FRAME_GLOBAL_RELATIVE_ALT: m.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: m.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    m.MAV_FRAME_GLOBAL_TERRAIN_ALT: m.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    m.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: m.MAV_FRAME_GLOBAL_TERRAIN_ALT,
}
"""The frames a located command may use, and the frame ArduSub returns it in."""

_INVALID_PARAM = {
    1: m.MAV_MISSION_INVALID_PARAM1,
    2: m.MAV_MISSION_INVALID_PARAM2,
    3: m.MAV_MISSION_INVALID_PARAM3,
    4: m.MAV_MISSION_INVALID_PARAM4,
}


def has_location(command: int) -> bool:
    """Whether ArduSub stores a position with `command` (False for an unknown one)."""
    rule = COMMANDS.get(command)
    return rule is not None and rule.has_location


@dataclass(frozen=True, slots=True)
class StoredItem:
    """One mission item as ArduSub stores it (its seq is its place in the mission)."""

    command: int
    frame: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    lat_e7: int = 0
    lon_e7: int = 0
    alt_m: float = 0.0
    autocontinue: int = 1


@dataclass(frozen=True, slots=True)
class ItemFields:
    """A received item as MISSION_ITEM_INT carries it (lat/lon in 1e-7 degrees)."""

    command: int
    frame: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float
    autocontinue: int = 1

    @classmethod
    def from_item_int(cls, msg: MavMessage) -> ItemFields:
        params = (float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4))
        return cls(
            int(msg.command),
            int(msg.frame),
            params,
            int(msg.x),
            int(msg.y),
            float(msg.z),
            int(msg.autocontinue),
        )

    @classmethod
    def from_mission_item(cls, item: MissionItem) -> ItemFields:
        """The fields of a `guidance.protocol.mission.MissionItem` (the client's items)."""
        params = (item.param1, item.param2, item.param3, item.param4)
        return cls(item.command, item.frame, params, item.x, item.y, item.z, item.autocontinue)

    @classmethod
    def from_float(
        cls,
        command: int,
        frame: int,
        params: Sequence[float],
        lat_deg: float,
        lon_deg: float,
        alt_m: float,
        autocontinue: int = 1,
    ) -> ItemFields | int:
        """From degrees (MISSION_ITEM, mission files); a MAV_MISSION_RESULT if out of range."""
        if has_location(command):
            if not abs(lat_deg) <= 90.0:
                return int(m.MAV_MISSION_INVALID_PARAM5_X)
            if not abs(lon_deg) <= 180.0:
                return int(m.MAV_MISSION_INVALID_PARAM6_Y)
            x, y = round(lat_deg * 1e7), round(lon_deg * 1e7)
        else:
            x = round(lat_deg) if math.isfinite(lat_deg) else 0
            y = round(lon_deg) if math.isfinite(lon_deg) else 0
        p = tuple(float(v) for v in params)
        return cls(command, frame, (p[0], p[1], p[2], p[3]), x, y, alt_m, autocontinue)

    @classmethod
    def from_item_float(cls, msg: MavMessage) -> ItemFields | int:
        return cls.from_float(
            int(msg.command),
            int(msg.frame),
            (msg.param1, msg.param2, msg.param3, msg.param4),
            float(msg.x),
            float(msg.y),
            float(msg.z),
            int(msg.autocontinue),
        )


def _nan_allowed(command: int) -> tuple[int, ...]:
    rule = COMMANDS.get(command)
    return rule.nan_params if rule is not None else ()


def to_stored_item(fields: ItemFields) -> StoredItem | int:
    """ArduSub's conversion of a received item, or the MAV_MISSION_RESULT it refuses it
    with."""
    nan_ok = _nan_allowed(fields.command)
    for index, value in enumerate(fields.params, start=1):
        if math.isinf(value) or (math.isnan(value) and index not in nan_ok):
            return int(_INVALID_PARAM[index])
    rule = COMMANDS.get(fields.command)
    if rule is None:
        return int(m.MAV_MISSION_UNSUPPORTED)
    kept = [0.0, 0.0, 0.0, 0.0]
    for index in rule.kept_params:
        kept[index - 1] = fields.params[index - 1]
    if fields.command == m.MAV_CMD_NAV_WAYPOINT:
        kept[0] = float(min(65535, max(0, math.trunc(kept[0]))))  # hold time, whole seconds
    p1, p2, p3, p4 = kept
    if not rule.has_location:
        return StoredItem(fields.command, m.MAV_FRAME_GLOBAL, p1, p2, p3, p4)
    if abs(fields.x) > 900_000_000:
        return int(m.MAV_MISSION_INVALID_PARAM5_X)
    if abs(fields.y) > 1_800_000_000:
        return int(m.MAV_MISSION_INVALID_PARAM6_Y)
    if not abs(fields.z) < LOCATION_ALT_MAX_M:
        return int(m.MAV_MISSION_INVALID_PARAM7)
    frame = STORED_FRAME.get(fields.frame)
    if frame is None:
        return int(m.MAV_MISSION_UNSUPPORTED_FRAME)
    return StoredItem(fields.command, frame, p1, p2, p3, p4, fields.x, fields.y, fields.z)


def jump_target_ok(item: StoredItem, count: int) -> bool:
    """DO_JUMP must land on a real item of the mission of `count` items, home included (not
    home, not past the end): `MissionItemProtocol_Waypoints::append_item`."""
    if item.command != m.MAV_CMD_DO_JUMP:
        return True
    return 0 < item.param1 < count


def refusal_reason(result: int, fields: ItemFields) -> str:
    """In words, why ArduSub refuses an item with `result` (a MAV_MISSION_RESULT)."""
    if result == m.MAV_MISSION_UNSUPPORTED:
        return "ArduSub does not store this command in a mission"
    if result == m.MAV_MISSION_UNSUPPORTED_FRAME:
        return (
            f"frame {fields.frame}: ArduSub stores a position only in frames 0, 3, 10 "
            "(GLOBAL, GLOBAL_RELATIVE_ALT, GLOBAL_TERRAIN_ALT), their _INT twins 5, 6, 11, "
            "or 2 (MISSION, as 0)"
        )
    if result == m.MAV_MISSION_INVALID_PARAM5_X:
        return "latitude out of range (-90..90 degrees)"
    if result == m.MAV_MISSION_INVALID_PARAM6_Y:
        return "longitude out of range (-180..180 degrees)"
    if result == m.MAV_MISSION_INVALID_PARAM7:
        return f"altitude {fields.z:g} m is not a number or beyond {LOCATION_ALT_MAX_M:g} m"
    for index, code in _INVALID_PARAM.items():
        if result == code:
            value = fields.params[index - 1]
            return f"param{index} is {value}: ArduSub refuses a parameter that is not finite"
    if result == m.MAV_MISSION_ERROR and fields.command == m.MAV_CMD_DO_JUMP:
        return f"DO_JUMP to {fields.params[0]:g}: no such item (not home, not past the end)"
    return "refused"


def stored_difference(sent: ItemFields, got: ItemFields) -> str:
    """How an item read back from the vehicle differs from the one sent, as ArduSub stores
    both ('' when it is the same: the command, the kept parameters, the frame, position and
    altitude of a located command)."""
    want = to_stored_item(sent)
    have = to_stored_item(got)
    if not isinstance(want, StoredItem) or not isinstance(have, StoredItem):
        return "not an item ArduSub stores"
    if want.command != have.command:
        return f"command {have.command}, sent {want.command}"
    rule = COMMANDS[want.command]
    for index in rule.kept_params:
        a = (want.param1, want.param2, want.param3, want.param4)[index - 1]
        b = (have.param1, have.param2, have.param3, have.param4)[index - 1]
        if not math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-6):  # float32 on the wire
            return f"param{index} {b:g}, sent {a:g}"
    if rule.has_location:
        if want.frame != have.frame:
            return f"frame {have.frame}, sent {want.frame} (stored as {want.frame})"
        if (want.lat_e7, want.lon_e7) != (have.lat_e7, have.lon_e7):
            return f"position {have.lat_e7}, {have.lon_e7}, sent {want.lat_e7}, {want.lon_e7}"
        if not abs(want.alt_m - have.alt_m) <= ALTITUDE_STORED_M:
            return f"altitude {have.alt_m:g} m, sent {want.alt_m:g} m"
    return ""


def stored_differences(sent: Sequence[MissionItem], got: Sequence[MissionItem]) -> list[str]:
    """How items read back differ from the items sent, item by item as ArduSub stores them
    (`stored_difference`; both from the same seq on, home aside): one line per item that
    differs, or one for a different number of items."""
    if len(sent) != len(got):
        return [f"{len(got)} items on the vehicle, {len(sent)} sent"]
    differences = []
    for want, have in zip(sent, got, strict=True):
        difference = stored_difference(
            ItemFields.from_mission_item(want), ItemFields.from_mission_item(have)
        )
        if difference:
            differences.append(f"seq {want.seq}: {difference}")
    return differences
