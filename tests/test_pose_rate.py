"""The pose-rate watch: a stream reset by another client is noticed within a fraction of a
second and asked for again; a link that cannot carry the rate is not flooded with requests."""

from __future__ import annotations

import itertools

import pytest

from guidance.service.pose_rate import (
    RETRY_S,
    STUBBORN_AFTER,
    STUBBORN_RETRY_S,
    PoseRateWatch,
)

TICK_S = 0.1  # the service's supervise period


def _fly(watch: PoseRateWatch, start_s: float, end_s: float, rate_hz: float) -> list[float]:
    """Poses at `rate_hz` from `start_s` to `end_s`, the watch checked every tick and asked
    again whenever it says so; the times it said so."""
    asked: list[float] = []
    next_pose_s, next_tick_s = start_s, start_s
    while min(next_pose_s, next_tick_s) < end_s:
        if next_pose_s <= next_tick_s:
            watch.pose(next_pose_s)
            next_pose_s += 1.0 / rate_hz
        else:
            if watch.check(next_tick_s) is not None:
                asked.append(next_tick_s)
                watch.requested(next_tick_s)
            next_tick_s += TICK_S
    return asked


def test_poses_at_the_asked_rate_are_never_asked_for_again() -> None:
    watch = PoseRateWatch(50.0)
    watch.requested(0.0)
    assert _fly(watch, 0.0, 30.0, 50.0) == []
    assert watch.rate_hz(30.0) == pytest.approx(50.0, abs=2.0)


def test_a_reset_to_4_hz_is_asked_for_again_within_half_a_second() -> None:
    watch = PoseRateWatch(50.0)
    watch.requested(0.0)
    assert _fly(watch, 0.0, 15.0, 50.0) == []
    asked = _fly(watch, 15.0, 16.0, 4.0)
    assert asked and asked[0] - 15.0 <= 0.5
    short = watch.check(asked[0] + RETRY_S)
    assert short is not None and short.measured_hz < 10.0 and not short.stubborn


def test_no_pose_at_all_is_left_to_the_stale_rule() -> None:
    watch = PoseRateWatch(50.0)
    watch.requested(0.0)
    _fly(watch, 0.0, 5.0, 50.0)
    assert watch.check(8.0) is None  # nothing in the window: the stale-stream rule asks


def test_nothing_is_judged_before_the_stream_was_first_asked_for() -> None:
    watch = PoseRateWatch(50.0)
    for i in range(10):
        watch.pose(i * 0.25)
    assert watch.check(3.0) is None


def test_a_link_that_cannot_carry_the_rate_is_asked_only_every_ten_seconds() -> None:
    watch = PoseRateWatch(50.0)
    watch.requested(0.0)
    asked = _fly(watch, 0.0, 60.0, 20.0)  # never more than 20 Hz
    fast = asked[:STUBBORN_AFTER]
    assert len(fast) == STUBBORN_AFTER
    spacing = [b - a for a, b in itertools.pairwise(fast)]
    assert all(g == pytest.approx(RETRY_S, abs=TICK_S + 1e-9) for g in spacing)
    slow = asked[STUBBORN_AFTER:]
    gaps = [b - a for a, b in itertools.pairwise(slow)]
    assert gaps and all(g == pytest.approx(STUBBORN_RETRY_S, abs=TICK_S + 1e-9) for g in gaps)
    assert len(asked) <= STUBBORN_AFTER + 60 / STUBBORN_RETRY_S + 1


def test_a_rate_that_comes_back_is_asked_for_quickly_at_the_next_reset() -> None:
    watch = PoseRateWatch(50.0)
    watch.requested(0.0)
    _fly(watch, 0.0, 5.0, 20.0)  # stubborn by now
    _fly(watch, 5.0, 40.0, 50.0)  # back: the next reset is asked for within a second
    asked = _fly(watch, 40.0, 42.0, 4.0)
    assert asked and asked[0] - 40.0 <= 0.5


def test_a_slow_asked_rate_counts_over_a_longer_window() -> None:
    watch = PoseRateWatch(4.0)
    assert watch.window_s == pytest.approx(1.25)
    watch.requested(0.0)
    assert _fly(watch, 0.0, 20.0, 4.0) == []
    with pytest.raises(ValueError, match="positive"):
        PoseRateWatch(0.0)
