"""The live page's state, pure (no I/O): one `VehicleBoard` per vehicle heard on zenoh (its
liveliness, its latest state sample, its mission, a capped track, capped surge and yaw-rate
commands, its last events), kept by `Fleet`, which turns each `TelemetrySample` into the
update the browsers are sent and gives the snapshot a browser starts from
(`guidance.tools.web_page` serves them).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field

from guidance.telemetry import schema as telemetry_schema
from guidance.telemetry.subscriber import ALIVE, GONE, TelemetrySample

TRACK_POINTS_MAX = 5000
"""Track points kept per vehicle (the oldest go first)."""
TRACK_STEP_M = 0.02
"""A state sample adds a track point once the vehicle has moved this far from the last."""
COMMAND_POINTS_MAX = 3000
"""Surge and yaw-rate command samples kept per vehicle for the plots."""
COMMAND_STEP_S = 0.1
"""At most one command sample per this interval of send time goes to the plots."""
EVENTS_MAX = 8
"""Events kept per vehicle, the newest first."""
GONE_FORGET_S = 600.0
"""A vehicle whose service has been gone this long leaves the page."""

STATE_FIELDS = (
    "stamp_unix_s",
    "seq",
    "state",
    "controller",
    "fault",
    "x_m",
    "y_m",
    "yaw_rad",
    "reference_x_m",
    "reference_y_m",
    "reference_yaw_rad",
    "virtual_x_m",
    "virtual_y_m",
    "virtual_yaw_rad",
    "cross_track_m",
    "leg",
    "surge_m_s",
    "yaw_rate_rad_s",
    "path_time_s",
    "stop_reason",
)
"""The fields of a state sample the page shows."""

JsonObject = dict[str, object]


def _number(message: Mapping[str, object], name: str) -> float | None:
    value = message.get(name)
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value) if math.isfinite(value) else None


@dataclass
class VehicleBoard:
    """What the page knows of one vehicle."""

    name: str
    alive: bool | None = None
    gone_since_unix_s: float | None = None
    state: JsonObject | None = None
    received_unix_s: float | None = None
    mission_m: list[list[float]] = field(default_factory=list)
    track_m: deque[tuple[float, float]] = field(
        default_factory=lambda: deque(maxlen=TRACK_POINTS_MAX)
    )
    commands: deque[tuple[float, float, float]] = field(
        default_factory=lambda: deque(maxlen=COMMAND_POINTS_MAX)
    )
    events: deque[JsonObject] = field(default_factory=lambda: deque(maxlen=EVENTS_MAX))
    invalid: int = 0
    last_problem: str = ""

    def apply(self, sample: TelemetrySample) -> JsonObject | None:
        """Take one sample; the update for the browsers (None if nothing they show changed)."""
        if sample.kind in (ALIVE, GONE):
            self.alive = sample.kind == ALIVE
            self.gone_since_unix_s = None if self.alive else sample.received_unix_s
            return {"alive": self.alive}
        if not sample.valid or sample.message is None:
            self.invalid += 1
            problem = sample.problems[0] if sample.problems else "no message"
            self.last_problem = f"{sample.kind}: {problem}"
            return {"invalid": self.invalid, "last_problem": self.last_problem}
        message = sample.message
        if sample.kind == "state":
            return self._state(message, sample.received_unix_s)
        if sample.kind == "setpoint":
            return self._setpoints(message)
        if sample.kind == "mission":
            return self._mission(message)
        if sample.kind == "event":
            event: JsonObject = {
                "kind": message.get("kind"),
                "message": message.get("message"),
                "stamp_unix_s": message.get("stamp_unix_s"),
            }
            self.events.appendleft(event)
            return {"event": event}
        return None

    def _state(self, message: Mapping[str, object], received_unix_s: float) -> JsonObject:
        self.state = {name: message.get(name) for name in STATE_FIELDS if name in message}
        self.received_unix_s = received_unix_s
        update: JsonObject = {"state": self.state, "received_unix_s": received_unix_s}
        x_m, y_m = _number(message, "x_m"), _number(message, "y_m")
        if x_m is not None and y_m is not None:
            last = self.track_m[-1] if self.track_m else None
            if last is None or math.hypot(x_m - last[0], y_m - last[1]) >= TRACK_STEP_M:
                self.track_m.append((x_m, y_m))
                update["track_point"] = [x_m, y_m]
        return update

    def _setpoints(self, message: Mapping[str, object]) -> JsonObject | None:
        added = []
        for setpoint in telemetry_schema.setpoints_in(message):
            stamp_s = _number(setpoint, "stamp_unix_s")
            surge_m_s = _number(setpoint, "surge_m_s")
            yaw_rate_rad_s = _number(setpoint, "yaw_rate_rad_s")
            if stamp_s is None or surge_m_s is None or yaw_rate_rad_s is None:
                continue
            last = self.commands[-1] if self.commands else None
            if last is not None and 0.0 <= stamp_s - last[0] < COMMAND_STEP_S:
                continue
            point = (stamp_s, surge_m_s, yaw_rate_rad_s)
            self.commands.append(point)
            added.append(list(point))
        return {"commands": added} if added else None

    def _mission(self, message: Mapping[str, object]) -> JsonObject:
        waypoints = message.get("waypoints_ned_m")
        points = []
        for waypoint in waypoints if isinstance(waypoints, list) else []:
            if isinstance(waypoint, list) and len(waypoint) >= 2:
                north_m, east_m = waypoint[0], waypoint[1]
                if isinstance(north_m, int | float) and isinstance(east_m, int | float):
                    points.append([float(north_m), float(east_m)])
        self.mission_m = points
        return {"mission": points}

    def snapshot(self) -> JsonObject:
        """Everything the page shows of this vehicle, as JSON-ready values."""
        return {
            "alive": self.alive,
            "state": self.state,
            "received_unix_s": self.received_unix_s,
            "mission": self.mission_m,
            "track": [list(point) for point in self.track_m],
            "commands": [list(point) for point in self.commands],
            "events": list(self.events),
            "invalid": self.invalid,
            "last_problem": self.last_problem,
        }


LIMITS: JsonObject = {
    "track_points_max": TRACK_POINTS_MAX,
    "command_points_max": COMMAND_POINTS_MAX,
    "events_max": EVENTS_MAX,
}
"""The caps the page's script applies to what it adds, the same as the boards'."""


@dataclass
class Fleet:
    """Every vehicle heard, by name: the page's whole state (pure: no I/O, no clock)."""

    prefix: str = "uuv"
    boards: dict[str, VehicleBoard] = field(default_factory=dict)

    def apply(self, sample: TelemetrySample) -> JsonObject | None:
        """Take one sample; the update for the browsers, naming its vehicle, or None."""
        board = self.boards.get(sample.vehicle)
        if board is None:
            board = self.boards[sample.vehicle] = VehicleBoard(sample.vehicle)
        update = board.apply(sample)
        return None if update is None else {"vehicle": sample.vehicle, **update}

    def forget_gone(self, now_unix_s: float, after_s: float = GONE_FORGET_S) -> list[str]:
        """Drop the vehicles gone for longer than `after_s`; their names."""
        stale = [
            name
            for name, board in self.boards.items()
            if board.gone_since_unix_s is not None
            and now_unix_s - board.gone_since_unix_s > after_s
        ]
        for name in stale:
            del self.boards[name]
        return stale

    def snapshot(self) -> JsonObject:
        """The whole page's state, as JSON-ready values."""
        return {
            "prefix": self.prefix,
            "limits": LIMITS,
            "vehicles": {name: self.boards[name].snapshot() for name in sorted(self.boards)},
        }
