"""Where the service's mission comes from: the autopilot's, downloaded when the autopilot is
found, when it says its mission changed, on request (SIGHUP) and when a slow poll finds it
changed; checked against the EKF origin and accepted, or rejected with the reason (the
previous mission stays in force).

A poll does not download the whole mission: it asks for the item count and `CHECKED_ITEMS`
items, the next ones of a cursor that goes round the mission, and compares them with the
mission last downloaded (home, seq 0, aside: ArduPilot moves it when it arms). A different
count or item starts a full download. So a poll costs the same for 4 waypoints as for 600,
and an edit that keeps the item count is found within `ceil(items / CHECKED_ITEMS)` polls
(a change of count at the next one, and ArduPilot's own signs of a change at once).

A mission of home alone (count 1, or 0) is no mission: a fresh autopilot's, or one a ground
station cleared (MISSION_CLEAR_ALL, MAVProxy's `wp clear`). The mission held is dropped
(`on_cleared`), so engaging flies nothing, and `missing` says why there is nothing to fly.
A mission that arrives before the EKF origin waits for it. A download that fails is retried
after `RETRY_S`; one refused while a ground station uploads is normal traffic, not a
warning (docs/design.md section 4.13).
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Callable

from guidance.config.settings import MissionConfig
from guidance.link import MavMessage
from guidance.protocol.geodesy import GeoPoint
from guidance.protocol.mission import (
    Mission,
    MissionBusyError,
    MissionError,
    MissionItem,
    MissionWatcher,
    mission_from_items,
)
from guidance.protocol.mission_client import MissionClient
from guidance.service.reports import Counters, Reporter

log = logging.getLogger("guidance.service")

RETRY_S = 2.0
"""A failed download is tried again this long after."""
POLL_DUTY_FACTOR = 20.0
"""Mission polls are spaced at least this many download durations apart."""
NOT_DOWNLOADED = "no mission downloaded yet"
NONE_ON_AUTOPILOT = "the autopilot holds no mission"
CLEARED = "the mission was cleared on the autopilot"
CHECKED_ITEMS = 8
"""Items a poll compares with the mission held (all of them for a mission of up to 8 waypoints,
which a poll checks in full)."""


def flies_alike(a: Mission, b: Mission) -> bool:
    """The same flight: waypoints, depths (unknown ones alike) and speeds."""

    def depths(mission: Mission) -> tuple[float | None, ...]:
        return tuple(d if math.isfinite(d) else None for d in mission.depths_m)

    return (
        a.waypoints_m == b.waypoints_m
        and depths(a) == depths(b)
        and a.leg_speeds_m_s == b.leg_speeds_m_s
        and a.approach_speed_m_s == b.approach_speed_m_s
    )


class MissionSource:
    """Downloads and accepts the autopilot's mission; `run()` is the mission task.

    `client` gives the mission client of the current link (None before the autopilot is
    found); `on_mission` is called with every new mission accepted, `on_cleared` when the
    autopilot's mission was cleared.
    """

    def __init__(
        self,
        config: MissionConfig,
        min_waypoints: int,
        counters: Counters,
        reporter: Reporter,
        *,
        client: Callable[[], MissionClient | None],
        on_mission: Callable[[Mission], None],
        on_cleared: Callable[[], None],
    ) -> None:
        self._config = config
        self._min_waypoints = min_waypoints
        self._counters = counters
        self._reporter = reporter
        self._client = client
        self._on_mission = on_mission
        self._on_cleared = on_cleared
        self._trigger = asyncio.Event()
        self._watcher: MissionWatcher | None = None
        self._pending: list[MissionItem] | None = None
        self._downloaded: list[MissionItem] | None = None  # the last full download
        self._check_cursor = 0
        self.origin: GeoPoint | None = None
        self.mission: Mission | None = None
        self.missing = NOT_DOWNLOADED
        """Why there is no mission to fly, while `mission` is None."""

    def watch(self, target: tuple[int, int]) -> None:
        """The autopilot is found: watch its mission messages, and download."""
        self._watcher = MissionWatcher(*target)
        self.download()

    def download(self) -> None:
        """Download the mission now (the mission task does it)."""
        self._trigger.set()

    def observe(self, msg: MavMessage) -> None:
        """A MISSION_* message of the autopilot: a change noticed, or the client's reply."""
        if self._watcher is not None and self._watcher.observe(msg):
            log.info("mission change noticed (%s)", msg.get_type())
            self.download()
        client = self._client()
        if client is not None:
            client.handle(msg)

    def set_origin(self, origin: GeoPoint | None) -> None:
        """The EKF origin (None: lost, as after a restart); a mission waiting for it is
        accepted now."""
        if origin == self.origin:
            return
        self.origin = origin
        if origin is not None:
            log.info(
                "EKF origin %.7f, %.7f, %.2f m", *(origin.lat_deg, origin.lon_deg, origin.alt_m)
            )
            if self._pending is not None:
                self.accept(self._pending)

    async def run(self) -> None:
        """Download when triggered; poll every `poll_interval_s` (but at most 5 % of the
        time: never sooner than 20 durations of the last poll after it), and download when
        the poll finds the mission changed."""
        configured_s = self._config.poll_interval_s
        poll_s = configured_s or None
        while True:
            triggered = True
            try:
                await asyncio.wait_for(self._trigger.wait(), poll_s)
            except TimeoutError:
                triggered = False
            self._trigger.clear()
            client = self._client()
            if client is None:
                continue
            started_s = time.monotonic()
            if not triggered and self._downloaded is not None:
                unchanged = await self._still_on_vehicle(client, self._downloaded)
                if configured_s:
                    poll_s = max(configured_s, POLL_DUTY_FACTOR * (time.monotonic() - started_s))
                if unchanged:
                    continue
                log.info("mission change noticed (poll)")
            self._counters.mission_downloads += 1
            try:
                items = await client.download()
                if configured_s and self._downloaded is None:  # no poll timed yet
                    poll_s = max(configured_s, POLL_DUTY_FACTOR * (time.monotonic() - started_s))
            except MissionError as exc:
                if self._watcher is not None:
                    self._watcher.note_download_failed()
                level = logging.INFO if isinstance(exc, MissionBusyError) else logging.WARNING
                log.log(level, "mission download failed: %s (retrying in %.0f s)", exc, RETRY_S)
                self._reporter.event("mission_rejected", f"mission download failed: {exc}")
                asyncio.get_running_loop().call_later(RETRY_S, self._trigger.set)
                continue
            if self._watcher is not None:
                self._watcher.note_downloaded(len(items))
            self._downloaded = items
            self.accept(items)

    async def _still_on_vehicle(self, client: MissionClient, held: list[MissionItem]) -> bool:
        """Whether the vehicle's item count and the next `CHECKED_ITEMS` items of the cursor
        are those of `held` (a failed check says yes: the next poll tries again)."""
        others = len(held) - 1  # home aside
        if others <= 0:
            seqs: list[int] = []
        else:
            start = self._check_cursor % others
            seqs = [1 + (start + i) % others for i in range(min(CHECKED_ITEMS, others))]
            self._check_cursor = start + len(seqs)
        self._counters.mission_checks += 1
        try:
            count, items = await client.download_some(seqs)
        except MissionError as exc:
            log.debug("mission check failed: %s", exc)
            return True
        return count == len(held) and all(item == held[item.seq] for item in items)

    def accept(self, items: list[MissionItem]) -> None:
        """Check `items` against the EKF origin; a new mission goes to `on_mission`."""
        if len(items) <= 1:
            self._no_mission()
            return
        if self.origin is None:
            log.info("mission of %d items waits for the EKF origin", len(items))
            if self.mission is None:
                self.missing = "the mission waits for the EKF origin"
            self._pending = items
            return
        self._pending = None
        try:
            mission = mission_from_items(
                items,
                self.origin,
                max_range_m=self._config.max_range_m,
                min_waypoints=self._min_waypoints,
            )
        except MissionError as exc:
            self._counters.missions_rejected += 1
            kept = "the previous mission stays in force" if self.mission else "nothing to fly"
            log.error("mission rejected: %s (%s)", exc, kept)
            if self.mission is None:
                self.missing = f"mission rejected: {exc}"
            self._reporter.event(
                "mission_rejected", f"mission rejected: {exc}; {kept}", reason=str(exc)
            )
            return
        if self.mission is not None and flies_alike(mission, self.mission):
            return
        self.mission = mission
        self._on_mission(mission)

    def _no_mission(self) -> None:
        """The autopilot holds home alone: normal on a fresh autopilot (said once), a
        cleared mission when one was held (dropped: nothing is flown)."""
        self._pending = None
        if self.mission is not None:
            self.mission = None
            self.missing = CLEARED
            log.info("%s: nothing to fly until a mission is uploaded", CLEARED)
            self._reporter.event("mission_cleared", f"{CLEARED}: nothing to fly")
            self._on_cleared()
        elif self.missing not in (NONE_ON_AUTOPILOT, CLEARED):
            self.missing = NONE_ON_AUTOPILOT
            log.info("%s: waiting for one", NONE_ON_AUTOPILOT)
