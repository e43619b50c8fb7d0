"""The service's mission source: a poll compares a few items with the mission held, at the
same cost for any mission size, and downloads the mission only when it finds it changed.

The autopilot's side is a client double that serves a mission and records what it is asked
for (the protocol itself is tested in test_mission_protocol.py, over real links too).
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
from collections.abc import Sequence

import pytest

from guidance.config.settings import MissionConfig
from guidance.protocol.geodesy import GeoPoint
from guidance.protocol.mission import Mission, MissionItem, mission_items_from_local
from guidance.service.mission_source import (
    CHECKED_ITEMS,
    CLEARED,
    NONE_ON_AUTOPILOT,
    MissionSource,
)
from guidance.service.reports import Counters, Reporter

ORIGIN = GeoPoint(47.0, 8.0, 0.0)
POLL_S = 0.01


class VehicleMission:
    """Serves `items` as `MissionClient` would, and records each request."""

    def __init__(self, items: list[MissionItem]) -> None:
        self.items = items
        self.full_downloads = 0
        self.checks: list[list[int]] = []

    async def download(self) -> list[MissionItem]:
        self.full_downloads += 1
        return list(self.items)

    async def download_some(self, seqs: Sequence[int]) -> tuple[int, list[MissionItem]]:
        self.checks.append(list(seqs))
        return len(self.items), [self.items[s] for s in seqs if s < len(self.items)]


def survey(waypoints: int, moved: int | None = None) -> list[MissionItem]:
    points = [(float(i), float(i % 2)) for i in range(waypoints)]
    if moved is not None:
        points[moved] = (points[moved][0], 5.0)
    return mission_items_from_local(points, ORIGIN)


async def flying(
    vehicle: VehicleMission, cleared: list[bool] | None = None
) -> tuple[MissionSource, list[Mission], Counters, asyncio.Task[None]]:
    counters, accepted = Counters(), []
    source = MissionSource(
        dataclasses.replace(MissionConfig(), poll_interval_s=POLL_S),
        2,
        counters,
        Reporter(None),
        client=lambda: vehicle,  # type: ignore[arg-type, return-value]
        on_mission=accepted.append,
        on_cleared=lambda: (cleared if cleared is not None else []).append(True),
    )
    source.set_origin(ORIGIN)
    task = asyncio.create_task(source.run())
    source.download()
    return source, accepted, counters, task


async def until(condition: object, what: str) -> None:
    async with asyncio.timeout(5.0):
        while not condition():  # type: ignore[operator]
            await asyncio.sleep(POLL_S / 2)


async def stopped(task: asyncio.Task[None]) -> None:
    task.cancel()
    with contextlib.suppress(asyncio.CancelledError):
        await task


async def test_polls_check_a_few_items_in_turn_and_download_nothing_while_unchanged() -> None:
    vehicle = VehicleMission(survey(20))  # home + 20 waypoints
    _, accepted, counters, task = await flying(vehicle)
    try:
        await until(lambda: len(vehicle.checks) >= 6, "six polls")
    finally:
        await stopped(task)
    assert vehicle.full_downloads == 1 and len(accepted) == 1
    assert all(len(seqs) == CHECKED_ITEMS for seqs in vehicle.checks)
    assert 0 not in {seq for seqs in vehicle.checks for seq in seqs}  # home is not compared
    first_three = [seq for seqs in vehicle.checks[:3] for seq in seqs]
    assert sorted(set(first_three)) == list(range(1, 21))  # round the mission in 3 polls
    assert counters.mission_checks == len(vehicle.checks)


async def test_an_item_moved_with_the_count_kept_is_found_within_a_round_of_polls() -> None:
    vehicle = VehicleMission(survey(20))
    _, accepted, _, task = await flying(vehicle)
    try:
        await until(lambda: len(accepted) == 1 and vehicle.checks, "the first poll")
        polls_before = len(vehicle.checks)
        vehicle.items = survey(20, moved=13)
        await until(lambda: len(accepted) == 2, "the moved waypoint")
        polls_taken = len(vehicle.checks) - polls_before
    finally:
        await stopped(task)
    assert vehicle.full_downloads == 2
    assert polls_taken <= -(-20 // CHECKED_ITEMS)  # within one round of the cursor
    assert accepted[0].waypoints_m[13][1] == pytest.approx(1.0, abs=0.01)
    assert accepted[1].waypoints_m[13][1] == pytest.approx(5.0, abs=0.01)


async def test_a_new_item_count_is_found_by_the_next_poll() -> None:
    vehicle = VehicleMission(survey(4))
    _, accepted, _, task = await flying(vehicle)
    try:
        await until(lambda: len(accepted) == 1 and vehicle.checks, "the first poll")
        assert vehicle.checks[0] == [1, 2, 3, 4]  # a small mission is checked in full
        vehicle.items = survey(6)
        checks_before = len(vehicle.checks)
        await until(lambda: len(accepted) == 2, "the longer mission")
    finally:
        await stopped(task)
    assert len(vehicle.checks) - checks_before == 1
    assert len(accepted[1].waypoints_m) == 6


async def test_a_cleared_mission_is_dropped_and_says_why(caplog: pytest.LogCaptureFixture) -> None:
    """MISSION_CLEAR_ALL (MAVProxy's `wp clear`) leaves home alone on the vehicle: the mission
    held is dropped, not kept in force, and an INFO line and `missing` say why."""
    vehicle, cleared = VehicleMission(survey(4)), []
    source, accepted, _, task = await flying(vehicle, cleared)
    try:
        await until(lambda: len(accepted) == 1, "the first mission")
        with caplog.at_level("INFO", logger="guidance.service"):
            vehicle.items = vehicle.items[:1]  # home only
            await until(lambda: cleared, "the cleared mission")
            await until(lambda: len(vehicle.checks) >= 3, "polls after the clear")
        vehicle.items = survey(5)
        await until(lambda: len(accepted) == 2, "the next mission")
    finally:
        await stopped(task)
    assert cleared == [True]  # once, however many polls saw the empty mission
    assert source.mission is accepted[1]
    assert len(accepted[1].waypoints_m) == 5
    records = [r for r in caplog.records if CLEARED in r.getMessage()]
    assert len(records) == 1 and records[0].levelname == "INFO"
    assert not [r for r in caplog.records if r.levelno >= 40]  # no ERROR


async def test_an_empty_mission_on_a_fresh_autopilot_is_normal_info_once(
    caplog: pytest.LogCaptureFixture,
) -> None:
    vehicle, cleared = VehicleMission(survey(4)[:1]), []
    with caplog.at_level("INFO", logger="guidance.service"):
        source, accepted, _, task = await flying(vehicle, cleared)
        try:
            await until(lambda: vehicle.full_downloads >= 1, "the first download")
            source.download()
            await until(lambda: vehicle.full_downloads >= 2, "a second download")
        finally:
            await stopped(task)
    assert accepted == [] and cleared == [] and source.mission is None
    assert source.missing == NONE_ON_AUTOPILOT
    said = [r for r in caplog.records if NONE_ON_AUTOPILOT in r.getMessage()]
    assert len(said) == 1 and said[0].levelname == "INFO"
    assert not [r for r in caplog.records if r.levelno >= 30]
