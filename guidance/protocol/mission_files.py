"""Mission files: QGroundControl `.plan` (JSON) and QGC WPL 110 `.waypoints`, read and written.

- `.plan`: `{"fileType": "Plan", "mission": {"items": [...], "plannedHomePosition":
  [lat, lon, alt]}, ...}`; each item a `SimpleItem` with `command`, `frame`, `params` (seven
  numbers, `null` for NaN), `autoContinue`, `doJumpId`, and for an item with a position
  QGroundControl's `AltitudeMode` (1 relative to home: frame 3; 2 above mean sea level:
  frame 0; 3 "calculated above terrain": frame 0 with `AMSLAltAboveTerrain` in param7;
  4 terrain frame: frame 10), `Altitude` and `AMSLAltAboveTerrain`. The frame and params are
  what is sent; the altitude fields must agree with them, or the item is refused. A
  DO_JUMP's param1 names the `doJumpId` of its target. Complex items (surveys, corridor and
  structure scans) are refused: QGroundControl turns them into simple items only when it
  uploads them.
- `.waypoints` (QGC WPL 110): the header `QGC WPL 110`, then one item per line, tab or space
  separated: `index current frame command p1 p2 p3 p4 lat lon alt autocontinue`; line
  index 0 is home, the indices count up from 0.

Seq 0 is home: ArduSub counts it in the mission but keeps its own home there whatever is
uploaded (docs/missions.md), so a file's home is carried beside the items and the items are
seq 1 onwards. Every item is checked as ArduSub checks an upload
(`guidance.protocol.ardupilot_mission`); a problem is a `MissionFileError` naming the file,
the item and the reason. Pure (text in, items out, and back) apart from `read_mission_file`,
which reads a file.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from guidance.link import mavlink_dialect as m
from guidance.protocol.ardupilot_mission import (
    ItemFields,
    StoredItem,
    has_location,
    jump_target_ok,
    refusal_reason,
    to_stored_item,
)
from guidance.protocol.geodesy import GeoPoint
from guidance.protocol.mission import DEG_E7, MissionItem, command_name
from guidance.protocol.mission_client import result_name

WPL_HEADER = "QGC WPL 110"
PLAN_SUFFIX = ".plan"
WAYPOINTS_SUFFIXES = (".waypoints", ".txt")

ALTITUDE_MODE_RELATIVE = 1
ALTITUDE_MODE_ABSOLUTE = 2
ALTITUDE_MODE_CALC_ABOVE_TERRAIN = 3
ALTITUDE_MODE_TERRAIN_FRAME = 4
"""QGroundControl's `AltitudeMode` of an item (QGroundControlQmlGlobal::AltMode; 0 is
"mixed", a mission-wide setting, and 5 "none", a distance not tied to the ground)."""

_FRAMES_OF_MODE = {
    ALTITUDE_MODE_RELATIVE: (m.MAV_FRAME_GLOBAL_RELATIVE_ALT, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT),
    ALTITUDE_MODE_ABSOLUTE: (m.MAV_FRAME_GLOBAL, m.MAV_FRAME_GLOBAL_INT),
    ALTITUDE_MODE_CALC_ABOVE_TERRAIN: (m.MAV_FRAME_GLOBAL, m.MAV_FRAME_GLOBAL_INT),
    ALTITUDE_MODE_TERRAIN_FRAME: (
        m.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        m.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    ),
}
_MODE_NAMES = {
    ALTITUDE_MODE_RELATIVE: "relative to home",
    ALTITUDE_MODE_ABSOLUTE: "above mean sea level",
    ALTITUDE_MODE_CALC_ABOVE_TERRAIN: "calculated above terrain",
    ALTITUDE_MODE_TERRAIN_FRAME: "terrain frame",
}
_ALTITUDE_AGREES_M = 0.01

_COMPLEX_ADVICE = (
    "QGroundControl expands a complex item into waypoints only when it uploads it; export "
    "it as simple items (upload the plan from QGroundControl to a vehicle or SITL and "
    "download it back, then save), or plan it as waypoints"
)


class MissionFileError(ValueError):
    """A mission file that cannot be used, located by file and item."""

    def __init__(self, file: str, where: str, problem: str) -> None:
        self.file = file
        self.where = where
        self.problem = problem
        super().__init__(f"{file}: {where}: {problem}" if where else f"{file}: {problem}")


@dataclass(frozen=True, slots=True)
class MissionFile:
    """A mission read from a file: its home (None when it has none), its items from seq 1
    as the file gives them, and remarks on what of the file is not part of the mission."""

    home: GeoPoint | None
    items: tuple[MissionItem, ...]
    notes: tuple[str, ...] = ()

    def stored_items(self) -> tuple[StoredItem, ...]:
        """The items as ArduSub stores them (they were checked when read)."""
        stored = []
        for item in self.items:
            converted = to_stored_item(ItemFields.from_mission_item(item))
            assert isinstance(converted, StoredItem), "checked when read"
            stored.append(converted)
        return tuple(stored)

    def upload_items(self) -> list[MissionItem]:
        """What to upload: the home at seq 0 (ArduSub keeps its own there), then the items."""
        home = self.home or GeoPoint(0.0, 0.0, 0.0)
        seq0 = MissionItem(
            0, m.MAV_FRAME_GLOBAL, m.MAV_CMD_NAV_WAYPOINT, 1, 1, 0.0, 0.0, 0.0, 0.0,
            round(home.lat_deg * DEG_E7), round(home.lon_deg * DEG_E7), home.alt_m,
        )  # fmt: skip
        return [seq0, *self.items]


def mission_from_download(items: Sequence[MissionItem]) -> MissionFile:
    """A downloaded mission (seq 0 the vehicle's home) as a `MissionFile`."""
    if not items:
        return MissionFile(None, ())
    home = items[0]
    point = GeoPoint(home.x / DEG_E7, home.y / DEG_E7, home.z)
    return MissionFile(point, tuple(items[1:]))


# -- checking ---------------------------------------------------------------------------


def _number(value: Any) -> float:
    """A JSON number; `null` is QGroundControl's NaN."""
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TypeError(f"expected a number, got {value!r}")
    return float(value)


def _checked(
    file: str,
    where: str,
    seq: int,
    fields: tuple[int, int, Sequence[float], int],
) -> MissionItem:
    """The item at `seq`, or MissionFileError with ArduSub's refusal and the reason."""
    command, frame, values, auto = fields
    converted = ItemFields.from_float(
        command, frame, values[:4], values[4], values[5], values[6], auto
    )
    if isinstance(converted, ItemFields):
        item_fields = converted
        result = to_stored_item(converted)
    else:
        params = (values[0], values[1], values[2], values[3])
        item_fields = ItemFields(command, frame, params, 0, 0, values[6], auto)
        result = converted
    if not isinstance(result, StoredItem):
        raise MissionFileError(
            file,
            where,
            f"{command_name(command)} refused as ArduSub refuses it "
            f"({result_name(result)}): {refusal_reason(result, item_fields)}",
        )
    p = item_fields.params
    return MissionItem(
        seq, frame, command, 0, auto, p[0], p[1], p[2], p[3],
        item_fields.x, item_fields.y, item_fields.z,
    )  # fmt: skip


def _check_jumps(file: str, items: Sequence[MissionItem], places: Sequence[str]) -> None:
    for item, where in zip(items, places, strict=True):
        stored = to_stored_item(ItemFields.from_mission_item(item))
        if isinstance(stored, StoredItem) and not jump_target_ok(stored, len(items) + 1):
            fields = ItemFields.from_mission_item(item)
            reason = refusal_reason(m.MAV_MISSION_ERROR, fields)
            raise MissionFileError(file, where, f"{reason} (the mission has {len(items)} items)")


# -- .plan ------------------------------------------------------------------------------


def parse_plan(text: str, file: str = "<plan>") -> MissionFile:
    """A QGroundControl `.plan` document."""
    try:
        document = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(file, "", f"not valid JSON: {exc}") from None
    if not isinstance(document, dict) or document.get("fileType") != "Plan":
        raise MissionFileError(file, "fileType", 'not a QGroundControl plan (fileType "Plan")')
    mission = document.get("mission")
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise MissionFileError(file, "mission.items", "missing or not an array")
    raw_items: list[Any] = mission["items"]
    places = [f"mission.items[{i}] (item {i + 1})" for i in range(len(raw_items))]
    jump_ids = _jump_ids(raw_items)
    items = [_plan_item(file, places[i], i + 1, raw, jump_ids) for i, raw in enumerate(raw_items)]
    _check_jumps(file, items, places)
    return MissionFile(_planned_home(file, mission), tuple(items), _plan_notes(document))


def _jump_ids(raw_items: Sequence[Any]) -> dict[int, int]:
    """doJumpId -> seq, for the items that have one."""
    ids: dict[int, int] = {}
    for seq, raw in enumerate(raw_items, start=1):
        if isinstance(raw, dict) and isinstance(raw.get("doJumpId"), int):
            ids.setdefault(raw["doJumpId"], seq)
    return ids


def _planned_home(file: str, mission: dict[str, Any]) -> GeoPoint | None:
    planned = mission.get("plannedHomePosition")
    if planned is None:
        return None
    try:
        lat, lon, alt = (_number(v) for v in planned)
    except (TypeError, ValueError):
        raise MissionFileError(
            file, "mission.plannedHomePosition", "expected [lat, lon, alt]"
        ) from None
    return GeoPoint(lat, lon, alt)


def _plan_notes(document: dict[str, Any]) -> tuple[str, ...]:
    notes = []
    fence = document.get("geoFence")
    if isinstance(fence, dict) and (fence.get("polygons") or fence.get("circles")):
        notes.append("the plan's geofence is not part of the mission and is not transferred")
    rally = document.get("rallyPoints")
    if isinstance(rally, dict) and rally.get("points"):
        notes.append("the plan's rally points are not part of the mission and are not transferred")
    return tuple(notes)


def _plan_item(
    file: str,
    where: str,
    seq: int,
    raw: Any,
    jump_ids: Mapping[int, int],
) -> MissionItem:
    if not isinstance(raw, dict):
        raise MissionFileError(file, where, "expected an object")
    if raw.get("type") != "SimpleItem":
        kind = raw.get("complexItemType", raw.get("type"))
        raise MissionFileError(
            file,
            where,
            f"{kind!r} is a complex item, which a vehicle cannot take: {_COMPLEX_ADVICE}",
        )
    try:
        command, frame = raw["command"], raw["frame"]
        params = raw["params"]
        if not isinstance(command, int) or not isinstance(frame, int):
            raise TypeError("command and frame must be integers")
        if not isinstance(params, list) or len(params) != 7:
            raise TypeError("params must be an array of 7 numbers")
        values = [_number(v) for v in params]
        auto = 1 if raw.get("autoContinue", True) else 0
    except KeyError as exc:
        raise MissionFileError(file, where, f"missing key {exc.args[0]!r}") from None
    except TypeError as exc:
        raise MissionFileError(file, where, str(exc)) from None
    if has_location(command):
        _check_altitude_mode(file, where, raw, frame, values[6])
    if command == m.MAV_CMD_DO_JUMP and jump_ids:
        target = values[0]
        if not (target.is_integer() and int(target) in jump_ids):
            raise MissionFileError(
                file, where, f"DO_JUMP to {target:g} (a doJumpId): no item of the plan has it"
            )
        values[0] = float(jump_ids[int(target)])
    return _checked(file, where, seq, (command, frame, values, auto))


def _check_altitude_mode(
    file: str, where: str, raw: dict[str, Any], frame: int, param7: float
) -> None:
    """QGroundControl's altitude fields must say what the frame and param7 say."""
    mode = raw.get("AltitudeMode")
    if mode is None or mode in (0, 5):
        return
    if not isinstance(mode, int) or mode not in _FRAMES_OF_MODE:
        raise MissionFileError(
            file, where, f"AltitudeMode {mode!r} is not one QGroundControl writes"
        )
    name = f"AltitudeMode {mode} ({_MODE_NAMES[mode]})"
    if frame not in _FRAMES_OF_MODE[mode]:
        frames = " or ".join(str(f) for f in _FRAMES_OF_MODE[mode])
        raise MissionFileError(file, where, f"{name} needs frame {frames}, the item has {frame}")
    try:
        if mode == ALTITUDE_MODE_CALC_ABOVE_TERRAIN:
            amsl_m = _number(raw.get("AMSLAltAboveTerrain"))
            if math.isnan(amsl_m):
                raise MissionFileError(
                    file,
                    where,
                    f"{name}: AMSLAltAboveTerrain is null (QGroundControl had no terrain "
                    "heights to turn the altitude above terrain into one above sea level); "
                    "open the plan in QGroundControl with terrain data, or use another "
                    "altitude mode",
                )
            expected_m, field = amsl_m, "AMSLAltAboveTerrain"
        else:
            expected_m, field = _number(raw.get("Altitude")), "Altitude"
    except TypeError as exc:
        raise MissionFileError(file, where, f"{name}: {exc}") from None
    if not math.isnan(expected_m) and not abs(expected_m - param7) <= _ALTITUDE_AGREES_M:
        raise MissionFileError(
            file, where, f"{name}: {field} {expected_m:g} m but param7 {param7:g} m"
        )


def format_plan(mission: MissionFile) -> str:
    """A QGroundControl `.plan` document of the mission (simple items, doJumpId = seq)."""
    home = mission.home or GeoPoint(0.0, 0.0, 0.0)
    items = [_plan_item_json(item) for item in mission.items]
    document = {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "uuv-guidance",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "mission": {
            "version": 2,
            "firmwareType": m.MAV_AUTOPILOT_ARDUPILOTMEGA,
            "vehicleType": m.MAV_TYPE_SUBMARINE,
            "globalPlanAltitudeMode": ALTITUDE_MODE_RELATIVE,
            "cruiseSpeed": 1,
            "hoverSpeed": 1,
            "items": items,
            "plannedHomePosition": [home.lat_deg, home.lon_deg, home.alt_m],
        },
    }
    return json.dumps(document, indent=4, allow_nan=False) + "\n"


_MODE_OF_FRAME = {
    frame: mode
    for mode in (ALTITUDE_MODE_RELATIVE, ALTITUDE_MODE_ABSOLUTE, ALTITUDE_MODE_TERRAIN_FRAME)
    for frame in _FRAMES_OF_MODE[mode]
}


def _json_number(value: float) -> float | int | None:
    if not math.isfinite(value):
        return None
    return int(value) if value.is_integer() and abs(value) < 2**53 else value


def _plan_item_json(item: MissionItem) -> dict[str, Any]:
    located = has_location(item.command)
    lat = item.x / DEG_E7 if located else float(item.x)
    lon = item.y / DEG_E7 if located else float(item.y)
    params = [item.param1, item.param2, item.param3, item.param4, lat, lon, item.z]
    out: dict[str, Any] = {}
    if located:
        mode = _MODE_OF_FRAME.get(item.frame, ALTITUDE_MODE_ABSOLUTE)
        out = {"AMSLAltAboveTerrain": None, "Altitude": _json_number(item.z), "AltitudeMode": mode}
    out.update(
        {
            "autoContinue": bool(item.autocontinue),
            "command": item.command,
            "doJumpId": item.seq,
            "frame": item.frame,
            "params": [_json_number(v) for v in params],
            "type": "SimpleItem",
        }
    )
    return out


# -- .waypoints -------------------------------------------------------------------------


def parse_waypoints(text: str, file: str = "<waypoints>") -> MissionFile:
    """A QGC WPL 110 `.waypoints` document (as Mission Planner, MAVProxy and QGroundControl
    write it)."""
    lines = text.splitlines()
    if not lines or lines[0].strip() != WPL_HEADER:
        raise MissionFileError(file, "line 1", f"expected the header {WPL_HEADER!r}")
    home = None
    items: list[MissionItem] = []
    places: list[str] = []
    expected_index = 0
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        where = f"line {number}"
        fields = line.split()
        if len(fields) != 12:
            raise MissionFileError(file, where, f"expected 12 fields, got {len(fields)}")
        try:
            index, _current, frame, command = (int(v) for v in fields[:4])
            values = [float(v) for v in fields[4:11]]
            auto = int(fields[11])
        except ValueError:
            raise MissionFileError(file, where, "fields must be numbers") from None
        if index != expected_index:
            raise MissionFileError(file, where, f"index {index}, expected {expected_index}")
        expected_index += 1
        if index == 0:
            home = GeoPoint(values[4], values[5], values[6])
            continue
        items.append(_checked(file, where, index, (command, frame, values, auto)))
        places.append(where)
    if home is None:
        raise MissionFileError(file, "line 2", "missing the home line (index 0)")
    _check_jumps(file, items, places)
    return MissionFile(home, tuple(items))


def _wpl_number(value: float, digits: int = 8) -> str:
    if not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    text = f"{value:.{digits}f}".rstrip("0")
    return text + "0" if text.endswith(".") else text


def format_waypoints(mission: MissionFile) -> str:
    """A QGC WPL 110 document of the mission, home on line index 0."""
    home = mission.home or GeoPoint(0.0, 0.0, 0.0)
    rows = [WPL_HEADER]
    home_values = (0.0, 0.0, 0.0, 0.0, home.lat_deg, home.lon_deg, home.alt_m)
    rows.append("\t".join(["0", "1", "0", "16", *(_wpl_number(v) for v in home_values), "1"]))
    for item in mission.items:
        located = has_location(item.command)
        lat = item.x / DEG_E7 if located else float(item.x)
        lon = item.y / DEG_E7 if located else float(item.y)
        params = (item.param1, item.param2, item.param3, item.param4)
        cells = [str(item.seq), "0", str(item.frame), str(item.command)]
        cells += [_wpl_number(v) for v in params]
        cells += [_wpl_number(lat, 7), _wpl_number(lon, 7), _wpl_number(item.z, 6)]
        cells.append(str(item.autocontinue))
        rows.append("\t".join(cells))
    return "\n".join(rows) + "\n"


# -- by file name -----------------------------------------------------------------------


def _kind(file: str) -> str:
    suffix = Path(file).suffix.lower()
    if suffix == PLAN_SUFFIX:
        return "plan"
    if suffix in WAYPOINTS_SUFFIXES:
        return "waypoints"
    raise MissionFileError(file, "", "unknown mission file type (.plan or .waypoints)")


def check_file_name(file: str) -> None:
    """MissionFileError unless `file` names a `.plan` or `.waypoints` file."""
    _kind(file)


def parse_mission(text: str, file: str) -> MissionFile:
    """A `.plan` or `.waypoints` document, chosen by the file name's suffix."""
    if _kind(file) == "plan":
        return parse_plan(text, file)
    return parse_waypoints(text, file)


def format_mission(mission: MissionFile, file: str) -> str:
    """The document for `file`, `.plan` or `.waypoints` by its suffix."""
    return format_plan(mission) if _kind(file) == "plan" else format_waypoints(mission)


def read_mission_file(
    path: str | Path,
) -> MissionFile:
    """Read and check a `.plan` or `.waypoints` file."""
    file = str(path)
    _kind(file)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise MissionFileError(file, "", f"cannot read: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise MissionFileError(file, "", f"not text: {exc}") from None
    return parse_mission(text, file)
