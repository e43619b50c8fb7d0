"""Mission files for the stub: QGroundControl `.plan` and `.waypoints`, as the stub stores them.

The formats are `guidance.protocol.mission_files` (read, checked and written there); this
module reads a file with ArduSub's rules (the stub stores what ArduSub stores) and gives its
items in the stub's stored form. Every problem is a `MissionFileError` naming
the file, the item and what is wrong. Home is not part of the items (seq 0 belongs to the
vehicle).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from guidance.protocol.geodesy import GeoPoint
from guidance.protocol.mission_files import MissionFileError
from guidance.protocol.mission_files import read_mission_file as read_checked_file
from sitl.mission_store import MissionItem

__all__ = ["MissionFile", "MissionFileError", "read_mission_file"]


@dataclass(frozen=True, slots=True)
class MissionFile:
    home: GeoPoint | None
    items: tuple[MissionItem, ...]  # seq 1 onwards


def read_mission_file(path: str | Path) -> MissionFile:
    """A `.plan` or `.waypoints` file, chosen by its suffix, as the stub stores it."""
    mission = read_checked_file(path)
    return MissionFile(mission.home, mission.stored_items())
