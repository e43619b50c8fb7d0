"""The telemetry schema: what each message kind carries, and a validator for it.

Every telemetry message is one JSON object (UTF-8) published under
`<prefix>/<vehicle>/guidance/<kind>`, kind one of `KINDS`. It holds the envelope fields
(`ENVELOPE`: schema version, vehicle, wall-clock stamp, per-kind sequence number) and the
fields of its kind (`FIELDS[kind]`). Units are in the field names (`_m`, `_rad`, `_m_s`,
`_rad_s`, `_s`, `_deg`); local positions are NED metres from the EKF origin (x north,
y east, yaw from north, clockwise). The neuron activities `v_vx` ... `v_spsi` keep the
paper's symbols (V_v, V_s of eqs 14-18).

Every field is present in every message except those marked optional (the fields only the
last state sample carries, some of an event's); a field marked nullable is `null` when its
value does not exist (no pose before the autopilot is heard, no virtual point for plain SMC).
Unknown fields are errors, except in events, which may carry extra flat fields
(`EVENT_EXTRA_RULE`). Integers follow JSON Schema: a number with no fractional part (`2` or
`2.0`). `validate(kind, message)` lists every problem; an empty list means the message
conforms. `schema_markdown()` renders the tables that `docs/telemetry.md` carries;
`json_schema` renders the same definitions as a JSON Schema document.

A `setpoint` message carries a batch: every command sent since the previous one, each an
object with its own wall-clock stamp (`setpoints`), so the 50 Hz commands reach telemetry in
a tenth as many messages.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import Enum

SCHEMA_VERSION = 2
"""2: a `setpoint` message carries a batch of setpoints (`setpoints`), not one."""
VERSION_FIELD = "schema_version"
"""The envelope field that must equal `SCHEMA_VERSION`."""

KINDS = ("state", "setpoint", "mission", "event")

STATES = (
    "waiting_for_autopilot",
    "waiting_for_mission",
    "ready",
    "tracking",
    "done",
    "fault",
    "stopped",
)
"""The engagement states, and `stopped`: the last state sample, sent as the service stops."""

NAME_PATTERN = r"^[a-z][a-z0-9_]*$"
"""Lower-case snake_case: event kinds, the names of extra event fields and of counters."""
_IDENTIFIER = re.compile(NAME_PATTERN)

GEOGRAPHIC_POINTS: Mapping[str, tuple[str, ...]] = {"mission": ("waypoints_global",)}
"""The fields of each kind whose points are [lat_deg, lon_deg, alt_m or null], checked
against `LATITUDE_DEG` and `LONGITUDE_DEG`."""
LATITUDE_DEG = (-90.0, 90.0)
LONGITUDE_DEG = (-180.0, 180.0)

EVENT_EXTRA_RULE = (
    "Events may carry further fields: lower-case snake_case names (units in the name), "
    "each a string, number, boolean, null or an array of those."
)


class FieldType(Enum):
    """JSON shapes a field can take; the value is how the documentation names it."""

    NUMBER = "number"
    INTEGER = "integer"
    STRING = "string"
    NUMBERS = "array of numbers"
    STRINGS = "array of strings"
    POINT = "[number, number, number or null]"
    POINTS = "array of [number, number, number or null]"
    COUNTS = "object of integers ≥ 0"
    RECORDS = "array of objects"


@dataclass(frozen=True)
class Field:
    """One field of a message. `minimum`/`maximum` bound numbers and integers; `choices`
    restricts a string; `pattern` is a regular expression a string must match; `optional`
    fields may be left out; `items` are the fields of each object of a `RECORDS` field."""

    name: str
    type: FieldType
    description: str
    nullable: bool = False
    optional: bool = False
    choices: tuple[str, ...] = ()
    pattern: str = ""
    minimum: float | None = None
    maximum: float | None = None
    items: tuple[Field, ...] = ()


NUM, INT, STR = FieldType.NUMBER, FieldType.INTEGER, FieldType.STRING

ENVELOPE: tuple[Field, ...] = (
    Field(VERSION_FIELD, INT, f"Schema version, {SCHEMA_VERSION} for this document.", minimum=1),
    Field("vehicle", STR, "Vehicle name, the key chunk after the prefix."),
    Field(
        "stamp_unix_s", NUM, "Wall-clock time of publication, seconds since 1970 (UTC).", minimum=0
    ),
    Field("seq", INT, "Sequence number per kind, from 0 when the service starts.", minimum=0),
)

_STATE: tuple[Field, ...] = (
    Field("t_s", NUM, "Service time of the pose sample (monotonic).", nullable=True),
    Field("state", STR, "Service state.", choices=STATES),
    Field("controller", STR, "Controller in use, e.g. `smc` or `bio`."),
    Field("fault", STR, "Why the service is in `fault`.", nullable=True),
    Field("x_m", NUM, "Vehicle north position.", nullable=True),
    Field("y_m", NUM, "Vehicle east position.", nullable=True),
    Field("yaw_rad", NUM, "Vehicle yaw, from north, clockwise.", nullable=True),
    Field("reference_x_m", NUM, "Reference point on the mission path, north.", nullable=True),
    Field("reference_y_m", NUM, "Reference point, east.", nullable=True),
    Field("reference_yaw_rad", NUM, "Reference heading (the current leg's).", nullable=True),
    Field("virtual_x_m", NUM, "Virtual trajectory point (eq 16), north.", nullable=True),
    Field("virtual_y_m", NUM, "Virtual trajectory point, east.", nullable=True),
    Field("virtual_yaw_rad", NUM, "Virtual trajectory heading.", nullable=True),
    Field("error_x_m", NUM, "Body-frame error along the vehicle's axis (eq 4).", nullable=True),
    Field("error_y_m", NUM, "Body-frame error across the vehicle's axis (eq 4).", nullable=True),
    Field("error_yaw_rad", NUM, "Heading error, wrapped to (-pi, pi] (eq 4).", nullable=True),
    Field("v_vx", NUM, "Layer-1 output V_vx: the virtual point's north rate, m/s.", nullable=True),
    Field("v_vy", NUM, "Layer-1 output V_vy: the virtual point's east rate, m/s.", nullable=True),
    Field("v_vpsi", NUM, "Layer-1 output V_vpsi: the virtual yaw rate, rad/s.", nullable=True),
    Field("v_sx", NUM, "Layer-2 output V_sx, in place of e_x in eq 18, m.", nullable=True),
    Field("v_sy", NUM, "Layer-2 output V_sy, in place of e_y in eq 18, m.", nullable=True),
    Field("v_spsi", NUM, "Layer-2 output V_spsi, in place of e_psi in eq 18, rad.", nullable=True),
    Field("surge_m_s", NUM, "Commanded surge speed (u_c)."),
    Field("yaw_rate_rad_s", NUM, "Commanded yaw rate (r_c)."),
    Field("cross_track_m", NUM, "Distance to the nearest mission leg.", nullable=True),
    Field("leg", INT, "Index of the current leg, from 0.", nullable=True, minimum=0),
    Field("path_time_s", NUM, "Time along the reference path since tracking began.", nullable=True),
    Field(
        "stop_reason",
        STR,
        "Only in the last sample (state `stopped`): why the service stopped, e.g. `SIGTERM`, "
        "or `crash in ...`.",
        optional=True,
    ),
    Field(
        "last_fault",
        STR,
        "Only in the last sample: why the service last entered `fault` (null: never).",
        nullable=True,
        optional=True,
    ),
    Field(
        "counters",
        FieldType.COUNTS,
        "Only in the last sample: what the service saw and did, by snake_case name "
        "(`poses_used`, `setpoints_sent`, `faults`, ...), as in its last log line.",
        optional=True,
    ),
)

SETPOINT_SAMPLE: tuple[Field, ...] = (  # each object of a setpoint message's `setpoints`
    Field(
        "stamp_unix_s", NUM, "Wall-clock time the setpoint was sent, seconds since 1970.", minimum=0
    ),
    Field("t_s", NUM, "Service time of the latest pose when it was sent.", nullable=True),
    Field("surge_m_s", NUM, "Surge speed sent (vx of SET_POSITION_TARGET_LOCAL_NED)."),
    Field("yaw_rate_rad_s", NUM, "Yaw rate sent."),
    Field("sway_m_s", NUM, "Sway speed sent (vy); 0 for an underactuated vehicle.", optional=True),
    Field(
        "type_mask",
        INT,
        "MAVLink type_mask: 1479 surge + yaw rate, 448 a stopping target (led point and"
        " heading), 1472 a moving point with its velocity, or a hold.",
        minimum=0,
        maximum=65535,
    ),
    Field("reason", STR, "Why it was sent, e.g. `track`, `done`, `hold`, `fault`, `shutdown`."),
    Field("target_x_m", NUM, "The moving point north (before any lead).", nullable=True),
    Field("target_y_m", NUM, "The moving point east (before any lead).", nullable=True),
)

_SETPOINT: tuple[Field, ...] = (
    Field(
        "setpoints",
        FieldType.RECORDS,
        "Every setpoint sent since the previous `setpoint` message, oldest first (at least"
        " one). A batch goes out at `state_rate_hz`, and at once when the reason changes.",
        items=SETPOINT_SAMPLE,
    ),
)

_MISSION: tuple[Field, ...] = (
    Field("waypoints_ned_m", FieldType.POINTS, "Waypoints [north, east, down or null]."),
    Field("waypoints_global", FieldType.POINTS, "The same [lat_deg, lon_deg, alt_m or null]."),
    Field("leg_speeds_m_s", FieldType.NUMBERS, "Reference speed of each leg."),
    Field("skipped_items", FieldType.STRINGS, "Mission items not flown, and why."),
    Field("source_count", INT, "Items in the autopilot's mission, home included.", minimum=0),
    Field("origin_global", FieldType.POINT, "EKF origin [lat_deg, lon_deg, alt_m].", nullable=True),
)

_EVENT: tuple[Field, ...] = (
    Field(
        "kind",
        STR,
        "What happened: `state`, `fault`, `mission_rejected`, ...",
        pattern=NAME_PATTERN,
    ),
    Field("message", STR, "One line for a human."),
    Field("t_s", NUM, "Service time of the event.", optional=True, nullable=True),
    Field("state", STR, "New state (state events).", optional=True),
    Field("previous", STR, "Previous state (state events).", optional=True),
    Field("reason", STR, "Why (faults, rejected missions).", optional=True),
)

FIELDS: Mapping[str, tuple[Field, ...]] = {
    "state": _STATE,
    "setpoint": _SETPOINT,
    "mission": _MISSION,
    "event": _EVENT,
}


def setpoints_in(message: Mapping[str, object] | None) -> list[dict[str, object]]:
    """The setpoints a `setpoint` message carries, oldest first ([] for any other message or
    a malformed batch); each is an object of the fields of `schema.SETPOINT_SAMPLE`."""
    batch = message.get("setpoints") if message is not None else None
    if not isinstance(batch, list):
        return []
    return [item for item in batch if isinstance(item, dict)]


def fields(kind: str) -> tuple[Field, ...]:
    """Envelope and body fields of a message kind (KeyError for an unknown kind)."""
    return ENVELOPE + FIELDS[kind]


def _json_type(value: object) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int | float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list | tuple):
        return "an array"
    if isinstance(value, Mapping):
        return "an object"
    return type(value).__name__


def _number(value: object) -> str | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return f"expected a number, got {_json_type(value)}"
    if isinstance(value, float) and not math.isfinite(value):  # an int of any size is finite
        return f"must be finite, got {value}"
    return None


def _integer(value: object) -> str | None:
    if isinstance(value, float) and value.is_integer():
        return None
    if isinstance(value, bool) or not isinstance(value, int):
        return f"expected an integer, got {_json_type(value)} {value!r}"
    return None


def _string(value: object) -> str | None:
    return None if isinstance(value, str) else f"expected a string, got {_json_type(value)}"


def _array(value: object, check: Callable[[object], str | None], what: str) -> str | None:
    """None if `value` is an array whose items all pass `check`, else the first problem."""
    if not isinstance(value, list | tuple):
        return f"expected {what}, got {_json_type(value)}"
    for index, item in enumerate(value):
        problem = check(item)
        if problem:
            return _locate(f"[{index}]", problem)
    return None


def _point(value: object) -> str | None:
    """Three numbers; the third (down or altitude) may be null where it is unknown."""
    if not isinstance(value, list | tuple) or len(value) != 3:
        return f"expected an array of 3 numbers, got {_json_type(value)}"
    for index, coordinate in enumerate(value):
        problem = None if index == 2 and coordinate is None else _number(coordinate)
        if problem:
            return f"[{index}]: {problem}"
    return None


def _counts(value: object) -> str | None:
    """An object whose keys are snake_case names and whose values are integers >= 0."""
    if not isinstance(value, Mapping):
        return f"expected an object, got {_json_type(value)}"
    for name, count in value.items():
        if not isinstance(name, str) or not _IDENTIFIER.match(name):
            return f"{name!r}: names must be lower-case snake_case"
        problem = _integer(count) or (None if count >= 0 else f"must be at least 0, got {count}")
        if problem:
            return f"{name}: {problem}"
    return None


def _scalar(value: object) -> str | None:
    if value is None or isinstance(value, bool | str):
        return None
    if isinstance(value, int | float):
        return _number(value)
    return f"expected a string, number, boolean or null, got {_json_type(value)}"


def _locate(name: str, problem: str) -> str:
    """`name: problem`, or `name[i]: problem` for a problem inside an array."""
    return f"{name}{problem}" if problem.startswith("[") else f"{name}: {problem}"


_CHECKS: Mapping[FieldType, Callable[[object], str | None]] = {
    FieldType.NUMBER: _number,
    FieldType.INTEGER: _integer,
    FieldType.STRING: _string,
    FieldType.NUMBERS: lambda v: _array(v, _number, "an array of numbers"),
    FieldType.STRINGS: lambda v: _array(v, _string, "an array of strings"),
    FieldType.POINT: _point,
    FieldType.POINTS: lambda v: _array(v, _point, "an array of points"),
    FieldType.COUNTS: _counts,
}


def _records_problem(field: Field, value: object) -> str | None:
    """None if `value` is a non-empty array of objects that each match `field.items`."""
    if not isinstance(value, list | tuple) or not value:
        return f"expected a non-empty array of objects, got {_json_type(value) if value else '[]'}"
    for index, item in enumerate(value):
        if not isinstance(item, Mapping):
            return f"[{index}]: expected an object, got {_json_type(item)}"
        problems = _object_problems(field.items, item, extra_allowed=False)
        if problems:
            return f"[{index}].{problems[0]}"
    return None


def _field_problem(field: Field, value: object) -> str | None:
    if value is None:
        return None if field.nullable else "must not be null"
    if field.type is FieldType.RECORDS:
        return _records_problem(field, value)
    problem = _CHECKS[field.type](value)
    if problem:
        return problem
    if field.choices and value not in field.choices:
        return f"must be one of {', '.join(field.choices)}; got {value!r}"
    if field.pattern and not re.match(field.pattern, str(value)):
        return f"must match {field.pattern}; got {value!r}"
    if isinstance(value, int | float):
        if field.minimum is not None and value < field.minimum:
            return f"must be at least {field.minimum:g}, got {value}"
        if field.maximum is not None and value > field.maximum:
            return f"must be at most {field.maximum:g}, got {value}"
    return None


def _extra_problem(name: str, value: object) -> str | None:
    if not _IDENTIFIER.match(name):
        return "extra event field names must be lower-case snake_case"
    if isinstance(value, list | tuple):
        return _array(value, _scalar, "an array of scalars")
    return _scalar(value)


def _cross_problems(kind: str, message: Mapping[str, object]) -> list[str]:
    """Checks across fields: version, and the mission's two waypoint lists."""
    problems: list[str] = []
    version = message.get(VERSION_FIELD)
    if isinstance(version, int | float) and version != SCHEMA_VERSION:
        problems.append(f"{VERSION_FIELD}: expected {SCHEMA_VERSION}, got {version}")
    ned, geo = message.get("waypoints_ned_m"), message.get("waypoints_global")
    if (
        kind == "mission"
        and isinstance(ned, list | tuple)
        and isinstance(geo, list | tuple)
        and len(ned) != len(geo)
    ):
        problems.append(f"waypoints_global: {len(geo)} points, waypoints_ned_m has {len(ned)}")
    for name in GEOGRAPHIC_POINTS.get(kind, ()):
        points = message.get(name)
        for index, point in enumerate(points if isinstance(points, list | tuple) else ()):
            if isinstance(point, list | tuple) and _point(point) is None and not _on_globe(point):
                problems.append(f"{name}[{index}]: latitude or longitude out of range")
    return problems


def _on_globe(point: list[object] | tuple[object, ...]) -> bool:
    """Whether a point [lat_deg, lon_deg, ...] is within `LATITUDE_DEG` and `LONGITUDE_DEG`."""
    (south, north), (west, east) = LATITUDE_DEG, LONGITUDE_DEG
    latitude, longitude = point[0], point[1]
    return (
        isinstance(latitude, int | float)
        and isinstance(longitude, int | float)
        and south <= latitude <= north
        and west <= longitude <= east
    )


def validate(kind: str, message: object) -> list[str]:
    """Every way `message` (a decoded JSON object) departs from the schema of `kind`.

    An empty list means it conforms. Problems read `field: what is wrong`.
    """
    if kind not in FIELDS:
        return [f"unknown message kind {kind!r}; expected one of {', '.join(KINDS)}"]
    if not isinstance(message, Mapping):
        return [f"message: expected an object, got {_json_type(message)}"]
    problems = _object_problems(fields(kind), message, extra_allowed=kind == "event")
    return problems + _cross_problems(kind, message)


def _object_problems(
    spec: tuple[Field, ...], message: Mapping[str, object], *, extra_allowed: bool
) -> list[str]:
    """Every field of `spec` present (unless optional) and valid; other fields are errors,
    or with `extra_allowed` checked against `EVENT_EXTRA_RULE`."""
    problems: list[str] = []
    for field in spec:
        if field.name in message:
            problem = _field_problem(field, message[field.name])
            if problem:
                problems.append(_locate(field.name, problem))
        elif not field.optional:
            problems.append(f"{field.name}: required field is missing")
    known = {field.name for field in spec}
    for name in sorted(set(message) - known, key=str):
        if not extra_allowed:
            problems.append(f"{name}: unknown field")
        else:
            problem = _extra_problem(str(name), message[name])
            if problem:
                problems.append(_locate(str(name), problem))
    return problems


def _markdown_row(field: Field) -> str:
    notes = []
    if field.nullable:
        notes.append("nullable")
    if field.optional:
        notes.append("optional")
    if field.choices:
        notes.append("one of " + ", ".join(f"`{c}`" for c in field.choices))
    if field.pattern:
        notes.append(f"matches `{field.pattern}`")
    if field.minimum is not None:
        notes.append(f"≥ {field.minimum:g}")
    if field.maximum is not None:
        notes.append(f"≤ {field.maximum:g}")
    return f"| `{field.name}` | {field.type.value} | {'; '.join(notes)} | {field.description} |"


def schema_markdown() -> str:
    """Markdown tables of the envelope and of every kind's fields, for docs/telemetry.md."""
    lines: list[str] = []
    sections = [("envelope (every message)", ENVELOPE)]
    for kind in KINDS:
        sections.append((kind, FIELDS[kind]))
        sections += [
            (f"{kind}: each object of `{f.name}`", f.items) for f in FIELDS[kind] if f.items
        ]
    for title, spec in sections:
        lines += [
            f"#### {title}",
            "",
            "| field | type | constraints | meaning |",
            "|---|---|---|---|",
        ]
        lines += [_markdown_row(field) for field in spec]
        lines.append("")
    lines.append(EVENT_EXTRA_RULE)
    return "\n".join(lines) + "\n"
