"""The service's watch deadline on a real asyncio loop: it fires once, `delay_s` after the
last push, whether pushes move it later or earlier; a cancel forgets it; and a push per pose
does not schedule a loop timer per pose."""

from __future__ import annotations

import asyncio

import pytest

from guidance.service.deadline import Deadline


class Expiries:
    def __init__(self) -> None:
        self.at_s: list[float] = []

    def __call__(self) -> None:
        self.at_s.append(asyncio.get_running_loop().time())


async def test_it_fires_once_after_the_delay() -> None:
    loop, expired = asyncio.get_running_loop(), Expiries()
    deadline = Deadline(expired)
    start_s = loop.time()
    deadline.push(0.05)
    assert deadline.pending
    await asyncio.sleep(0.3)
    assert len(expired.at_s) == 1
    assert expired.at_s[0] - start_s >= 0.05 - 0.002
    assert not deadline.pending


async def test_pushes_move_it_later_and_it_fires_after_the_last() -> None:
    loop, expired = asyncio.get_running_loop(), Expiries()
    deadline = Deadline(expired)
    for _ in range(10):  # a pose every 20 ms, a 50 ms timeout: never due
        deadline.push(0.05)
        await asyncio.sleep(0.02)
    assert expired.at_s == []
    last_push_s = loop.time()
    deadline.push(0.05)
    await asyncio.sleep(0.4)
    assert len(expired.at_s) == 1
    assert expired.at_s[0] - last_push_s >= 0.05 - 0.002


async def test_a_push_to_an_earlier_time_fires_then() -> None:
    loop, expired = asyncio.get_running_loop(), Expiries()
    deadline = Deadline(expired)
    deadline.push(10.0)
    start_s = loop.time()
    deadline.push(0.05)
    await asyncio.sleep(0.4)
    assert len(expired.at_s) == 1
    assert expired.at_s[0] - start_s < 1.0


async def test_cancel_forgets_it_until_the_next_push() -> None:
    expired = Expiries()
    deadline = Deadline(expired)
    deadline.push(0.05)
    deadline.cancel()
    assert not deadline.pending
    await asyncio.sleep(0.2)
    assert expired.at_s == []
    deadline.push(0.05)
    await asyncio.sleep(0.3)
    assert len(expired.at_s) == 1


async def test_a_push_per_pose_does_not_schedule_a_timer_per_pose(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    loop = asyncio.get_running_loop()
    expired = Expiries()
    deadline = Deadline(expired)
    scheduled: list[float] = []
    call_at = loop.call_at

    def counting_call_at(when, callback, *args, **kwargs):  # type: ignore[no-untyped-def]
        if getattr(callback, "__self__", None) is deadline:
            scheduled.append(when)
        return call_at(when, callback, *args, **kwargs)

    monkeypatch.setattr(loop, "call_at", counting_call_at)
    start_s = loop.time()
    for _ in range(50):  # 50 poses, 2 ms apart (at least), a 30 ms timeout
        deadline.push(0.03)
        await asyncio.sleep(0.002)
    pushing_s = loop.time() - start_s
    await asyncio.sleep(0.3)
    assert len(expired.at_s) == 1
    # one timer, and one more each time it fired before the moved deadline (30 ms apart at
    # the least), not one per push
    assert 1 <= len(scheduled) <= 2 + pushing_s / 0.03, (len(scheduled), pushing_s)
