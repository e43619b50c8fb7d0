"""Mission storage with ArduPilot's conventions (docs/vehicle.md).

- Seq 0 is home, counted in MISSION_COUNT; a download returns the vehicle's own home there
  (NAV_WAYPOINT, frame GLOBAL, absolute altitude), whatever was uploaded at seq 0.
- Items are checked and stored by ArduSub's own rules, `guidance.protocol.ardupilot_mission`
  (the one place they are written down): frames collapse to the non-_INT numbers, only the
  parameters a command keeps survive, a NaN or infinite parameter, an unknown command, a
  frame it cannot store, a position out of range are refused with ArduSub's
  MAV_MISSION_RESULT. The stub stores every command ArduSub stores, aircraft commands such as
  NAV_TAKEOFF among them, though it flies none of them (it has no AUTO).

Pure: no I/O.
"""

from __future__ import annotations

from collections.abc import Sequence

from guidance.link import MavMessage
from guidance.link import mavlink_dialect as m
from guidance.protocol.ardupilot_mission import (
    ItemFields,
    StoredItem,
    has_location,
    jump_target_ok,
    to_stored_item,
)
from guidance.protocol.geodesy import GeoPoint, NedPoint
from guidance.protocol.location import ardupilot_ned_to_geo

__all__ = [
    "ItemFields",
    "MissionItem",
    "MissionStore",
    "home_item",
    "item_float_message",
    "item_int_message",
    "jump_target_ok",
    "to_stored_item",
    "waypoint_items",
]

MissionItem = StoredItem
"""One stored mission item (`guidance.protocol.ardupilot_mission.StoredItem`)."""


def home_item(home: GeoPoint) -> MissionItem:
    """Seq 0 as ArduPilot returns it: the vehicle's home, absolute altitude."""
    return MissionItem(
        m.MAV_CMD_NAV_WAYPOINT,
        m.MAV_FRAME_GLOBAL,
        lat_e7=round(home.lat_deg * 1e7),
        lon_e7=round(home.lon_deg * 1e7),
        alt_m=home.alt_m,
    )


def waypoint_items(
    points_m: Sequence[tuple[float, float]], origin: GeoPoint
) -> tuple[MissionItem, ...]:
    """NAV_WAYPOINTs at local (north, east) points, at the surface (relative altitude 0),
    placed where ArduPilot's own conversion puts those local points
    (`guidance.protocol.location`), as a ground station converting through the EKF origin
    would have to for the autopilot to fly them there."""
    items = []
    for north, east in points_m:
        point = ardupilot_ned_to_geo(NedPoint(north, east, 0.0), origin)
        items.append(
            MissionItem(
                m.MAV_CMD_NAV_WAYPOINT,
                m.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                lat_e7=round(point.lat_deg * 1e7),
                lon_e7=round(point.lon_deg * 1e7),
            )
        )
    return tuple(items)


def item_int_message(
    item: MissionItem, seq: int, target: tuple[int, int], mission_type: int
) -> MavMessage:
    return m.MAVLink_mission_item_int_message(
        target[0], target[1], seq, item.frame, item.command, 0, item.autocontinue,
        item.param1, item.param2, item.param3, item.param4,
        item.lat_e7, item.lon_e7, item.alt_m, mission_type,
    )  # fmt: skip


def item_float_message(
    item: MissionItem, seq: int, target: tuple[int, int], mission_type: int
) -> MavMessage:
    scale = 1e-7 if has_location(item.command) else 1.0
    return m.MAVLink_mission_item_message(
        target[0], target[1], seq, item.frame, item.command, 0, item.autocontinue,
        item.param1, item.param2, item.param3, item.param4,
        item.lat_e7 * scale, item.lon_e7 * scale, item.alt_m, mission_type,
    )  # fmt: skip


class MissionStore:
    """The vehicle's mission: items after home, and the current item."""

    def __init__(self, max_count: int) -> None:
        self.max_count = max_count  # MISSION_COUNT limit, home included
        self.items: tuple[MissionItem, ...] = ()
        self.current_seq = 0
        self.version = 0  # bumped on every change, for logs and tests

    @property
    def count(self) -> int:
        """MISSION_COUNT's count: home plus the items."""
        return 1 + len(self.items)

    def replace(self, items: Sequence[MissionItem]) -> None:
        if len(items) + 1 > self.max_count:
            raise ValueError(f"{len(items)} items: the vehicle stores {self.max_count - 1}")
        self.items = tuple(items)
        self.current_seq = 0
        self.version += 1

    def clear(self) -> None:
        self.replace(())

    def item(self, seq: int, home: GeoPoint) -> MissionItem:
        """Item `seq` (0 is home); IndexError past the end."""
        if seq == 0:
            return home_item(home)
        if not 0 < seq <= len(self.items):
            raise IndexError(seq)
        return self.items[seq - 1]

    def set_current(self, seq: int) -> bool:
        if not 0 <= seq < self.count:
            return False
        self.current_seq = seq
        return True
