"""When the service's telemetry opens: after the first setpoint, or a set time after the
start if no setpoint comes; and what waited meanwhile goes out then (real zenoh sessions on
loopback; the service's `Reporter`, with a waiting publisher)."""

from __future__ import annotations

import asyncio
import logging

import pytest
from telemetry_support import endpoint

from guidance.control.values import Command
from guidance.service import reports
from guidance.service.reports import Reporter
from guidance.telemetry.config import TelemetryConfig
from guidance.telemetry.publisher import Telemetry
from guidance.telemetry.subscriber import ALIVE, TelemetrySubscription
from guidance.tools.ports import free_tcp_port

LOG = logging.getLogger("test.reports")
WAIT_S = 30.0


def waiting_publisher() -> Telemetry:
    config = TelemetryConfig(listen=(endpoint(free_tcp_port()),), vehicle="sub9")
    return Telemetry.waiting(config, LOG)


async def test_the_session_opens_at_the_first_setpoint(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(reports, "TELEMETRY_OPENS_AFTER_S", 3600.0)  # only the setpoint opens it
    telemetry = waiting_publisher()
    reporter = Reporter(telemetry)
    opening = asyncio.create_task(reporter.open_telemetry())
    reporter.event("state", "service started", state="waiting_for_autopilot")
    await asyncio.sleep(0.2)
    assert telemetry.is_waiting and not opening.done()
    reporter.setpoint(0.0, Command(0.0, 0.0), 1479, "zero")  # the first command goes out first
    await asyncio.wait_for(opening, WAIT_S)
    assert telemetry.active
    assert telemetry.stats.published == {"event": 1}  # the setpoint waits for its batch
    await reporter.close()
    assert not telemetry.active
    assert telemetry.stats.published == {"event": 1, "setpoint": 1}


async def test_without_a_setpoint_the_session_opens_after_the_set_time(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(reports, "TELEMETRY_OPENS_AFTER_S", 0.3)
    port = free_tcp_port()
    telemetry = Telemetry.waiting(TelemetryConfig(listen=(endpoint(port),), vehicle="sub9"), LOG)
    reporter = Reporter(telemetry)
    with TelemetrySubscription.open(mode="peer", connect=(endpoint(port),)) as shore:
        opening = asyncio.create_task(reporter.open_telemetry())
        await asyncio.wait_for(opening, WAIT_S)
        assert telemetry.active
        sample = await asyncio.wait_for(shore.next(), WAIT_S)
        assert (sample.kind, sample.vehicle) == (ALIVE, "sub9")
        await reporter.close()


async def test_a_service_stopping_before_its_session_opened_still_sends_its_last_words() -> None:
    telemetry = waiting_publisher()
    reporter = Reporter(telemetry)
    opening = asyncio.create_task(reporter.open_telemetry())
    reporter.event("state", "service stopped", state="stopped", reason="SIGTERM")
    reporter.last_state({"t_s": None, "state": "stopped"})
    opening.cancel()  # as the service's shutdown cancels its tasks
    await reporter.close()
    assert telemetry.stats.published == {"event": 1, "state": 1}
    assert telemetry.stats.not_sent == 0 and not telemetry.active


async def test_a_publisher_already_open_or_absent_is_left_as_it_is() -> None:
    telemetry = Telemetry.open(TelemetryConfig(listen=(endpoint(free_tcp_port()),)), LOG)
    try:
        await asyncio.wait_for(Reporter(telemetry).open_telemetry(), WAIT_S)  # returns at once
        assert telemetry.active
    finally:
        telemetry.close()
    await asyncio.wait_for(Reporter(None).open_telemetry(), WAIT_S)
