"""The flight along the mission in force: which path to fly from where, the depth along it,
when the mission is done and where to hold after it (pure: poses and times are arguments).

A path starts at the vehicle (or, when a mission is replaced mid-run, at the reference
point) and runs through the waypoints not yet reached; a lead-in leg is prepended unless
the vehicle is already at the next waypoint (or `[controller] start = "first_waypoint"`
flies the mission exactly from its first one). The mission is done when the reference has
finished and the vehicle is within `done_tolerance_m` of the last waypoint and slow, or
`done_timeout_s` after the reference finished; then the vehicle is held at the last
waypoint (docs/design.md section 3.8).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from guidance.config.settings import ControllerConfig, MissionConfig
from guidance.control.depth import DepthProfile, DepthSettings
from guidance.control.path import ReferencePath
from guidance.protocol.geodesy import NedPoint
from guidance.protocol.mission import Mission

SPEED_WINDOW_S = 0.5
"""The vehicle's speed for the done check is its displacement over this long."""
MIN_LEAD_IN_M = 0.01
"""A vehicle closer than this to the next waypoint starts there, without a lead-in leg."""


@dataclass(frozen=True)
class PathBase:
    """How the flown path maps onto the mission: path point 0 is mission waypoint `first`
    unless the vehicle's position was prepended."""

    first: int
    prepended: bool


@dataclass(frozen=True)
class Completion:
    """How the mission ended (`within tolerance` or the done timeout) and how far from the
    last waypoint."""

    how: str
    distance_m: float


class Flight:
    """The mission in force and the progress along it."""

    def __init__(
        self, controller: ControllerConfig, mission: MissionConfig, depth: DepthSettings
    ) -> None:
        self._controller = controller
        self._config = mission
        self._depth = depth
        self.mission: Mission | None = None
        self.complete = False
        self.hold_point: NedPoint | None = None
        self.depth_profile: DepthProfile | None = None
        self._progress = 0  # the mission waypoint the reference was heading to
        self._base = PathBase(0, False)
        self._finished_since_t_s: float | None = None
        self._recent: deque[tuple[float, float, float]] = deque()

    def load(self, mission: Mission | None) -> None:
        """Fly `mission` from its first waypoint; None: nothing to fly (the autopilot's
        mission was cleared)."""
        self.mission = mission
        self._progress = 0
        self.complete = False
        self.hold_point = None

    def path_from(
        self, start: tuple[float, float], resumed: bool, down_m: float | None
    ) -> ReferencePath | None:
        """The path from `start` through the waypoints not yet reached (None when nothing is
        left to fly); `down_m` is the vehicle's depth now (None without a pose)."""
        assert self.mission is not None
        speeds = self.mission.leg_speeds(self._controller.speed_m_s)
        remaining = list(self.mission.waypoints_m[self._progress :])
        first = remaining[0]
        exact = self._controller.start == "first_waypoint" and not resumed
        far = math.hypot(start[0] - first[0], start[1] - first[1]) >= MIN_LEAD_IN_M
        prepend = far and not (exact and self._progress == 0)
        leg_speeds = list(speeds[self._progress :])
        if prepend:
            remaining.insert(0, start)
            leg_speeds.insert(0, self._lead_in_speed(speeds))
        if len(remaining) < 2:
            return None
        self._base = PathBase(self._progress, prepend)
        self.depth_profile = self._depth_profile_for(remaining, prepend, down_m)
        return ReferencePath(remaining, leg_speeds[: len(remaining) - 1])

    def _depth_profile_for(
        self, points: list[tuple[float, float]], prepended: bool, down_m: float | None
    ) -> DepthProfile | None:
        """Depth targets along the flown path (`[depth] follow`); unknown depths (terrain
        frames) and a prepended start point take the vehicle's depth now."""
        if not self._depth.follow or self.mission is None or down_m is None:
            return None
        here_m = max(down_m, 0.0)
        depths = [
            d if math.isfinite(d) else here_m for d in self.mission.depths_m[self._progress :]
        ]
        if prepended:
            depths.insert(0, here_m)
        return DepthProfile(points, depths[: len(points)])

    def _lead_in_speed(self, speeds: tuple[float, ...]) -> float:
        """Speed of the leg from the vehicle to the next waypoint: the mission's speed
        before its first waypoint at the start, the speed of the interrupted leg later."""
        assert self.mission is not None
        if self._progress > 0:
            return speeds[self._progress - 1]
        if self.mission.approach_speed_m_s is not None:
            return self.mission.approach_speed_m_s
        return speeds[0] if speeds else self._controller.speed_m_s

    @property
    def started(self) -> bool:
        """Some of the mission has been flown (a new start resumes it)."""
        return self._progress > 0

    def record_progress(self, leg: float, reference_finished: bool) -> None:
        """Remember which waypoint the reference was heading to (to resume from there):
        `leg` is the controller's leg of the flown path."""
        if self.mission is None:
            return
        last = len(self.mission.waypoints_m) - 1
        if reference_finished:
            self._progress = last
            return
        heading_to = self._base.first + int(leg) + (0 if self._base.prepended else 1)
        self._progress = min(heading_to, last)

    def restart_done_check(self) -> None:
        """Forget the done check's history (a new path is flown)."""
        self._finished_since_t_s = None
        self._recent.clear()

    def check_done(
        self,
        t_s: float,
        position_m: tuple[float, float],
        down_m: float,
        last_waypoint_m: tuple[float, float],
        reference_finished: bool,
    ) -> Completion | None:
        """The mission's completion, once: set `complete` and the hold point then."""
        if not reference_finished:
            self.restart_done_check()
            return None
        if self._finished_since_t_s is None:
            self._finished_since_t_s = t_s
        distance_m = math.hypot(
            position_m[0] - last_waypoint_m[0], position_m[1] - last_waypoint_m[1]
        )
        waited_s = t_s - self._finished_since_t_s
        recent = self._recent
        recent.append((t_s, *position_m))
        while recent[-1][0] - recent[0][0] > SPEED_WINDOW_S and len(recent) > 2:
            recent.popleft()
        (t0_s, x0_m, y0_m), (t1_s, x1_m, y1_m) = recent[0], recent[-1]
        span_s = t1_s - t0_s
        speed_m_s = math.hypot(x1_m - x0_m, y1_m - y0_m) / span_s if span_s > 0.0 else math.inf
        slow = span_s >= 0.5 * SPEED_WINDOW_S and speed_m_s <= self._config.done_speed_m_s
        if distance_m <= self._config.done_tolerance_m and slow:
            how = "within tolerance"
        elif waited_s >= self._config.done_timeout_s:
            how = f"done timeout ({waited_s:.0f} s)"
        else:
            return None
        self.complete = True
        self.hold_point = self.final_hold_point(down_m)
        return Completion(how, distance_m)

    def final_hold_point(self, down_m: float) -> NedPoint:
        """Where the vehicle is held after the mission: its last waypoint, at the
        waypoint's depth when depths are followed, else at `down_m` (the vehicle's)."""
        assert self.mission is not None
        north, east = self.mission.waypoints_m[-1]
        depth_m = self.mission.depths_m[-1]
        follow = self._depth.follow and math.isfinite(depth_m)
        return NedPoint(north, east, depth_m if follow else down_m)

    def hold_here_if_unset(self, down_m: float) -> None:
        """Set the hold point at the mission's end if it is not set yet."""
        if self.hold_point is None:
            self.hold_point = self.final_hold_point(down_m)
