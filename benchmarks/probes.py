"""Timed probes: a metronome on a fixed grid, and the bookkeeping of probes and replies.

A probe is a LOCAL_POSITION_NED sent at a tick of a `Metronome` (the cadence of a real
pose stream) or by a `PingPong` (the next as soon as the last is answered); its reply is
the first setpoint (or echo) that arrives before the next probe. Send times are taken just
before `sendto`, reply times on entry to `datagram_received`, both with
`time.perf_counter_ns`, so every peer (the bare UDP echo as much as the guidance service) is
timed by the same code.
"""

from __future__ import annotations

import asyncio
import itertools
import math
import time
from collections.abc import Callable

from guidance.link import MavMessage, mavlink_dialect


class Metronome:
    """Calls `tick()` at `origin_s + phase_s + k * period_s` (the loop's clock), from the
    first such time after `start()`; without `origin_s` the grid starts at `start()`.

    A tick the loop was too busy to run on time is run late and the next one keeps to the
    grid: missed ticks are skipped, never bunched.
    """

    def __init__(
        self,
        period_s: float,
        tick: Callable[[], None],
        *,
        origin_s: float | None = None,
        phase_s: float = 0.0,
    ) -> None:
        self.period_s = period_s
        self._tick = tick
        self._loop = asyncio.get_running_loop()
        self._origin_s = origin_s
        self._phase_s = phase_s
        self._handle: asyncio.TimerHandle | None = None
        self._last_index: int | None = None

    def start(self) -> None:
        """Tick from the next grid time on (at once, and from now on, without an origin)."""
        now_s = self._loop.time()
        if self._origin_s is None:
            self._origin_s = now_s
        self._schedule(now_s)

    def stop(self) -> None:
        if self._handle is not None:
            self._handle.cancel()
            self._handle = None

    def _schedule(self, after_s: float) -> None:
        assert self._origin_s is not None
        start_s = self._origin_s + self._phase_s
        index = math.ceil((after_s - start_s) / self.period_s)
        if self._last_index is not None:
            index = max(index, self._last_index + 1)
        self._last_index = index
        self._handle = self._loop.call_at(start_s + index * self.period_s, self._run)

    def _run(self) -> None:
        self._tick()
        self._schedule(self._loop.time())


class PingPong:
    """Sends the next probe as soon as the last one is answered (`answered()`), or after
    `timeout_s` without an answer: the warm path, with no idle time between probes."""

    def __init__(self, probe: Callable[[], None], timeout_s: float = 0.05) -> None:
        self._probe = probe
        self._timeout_s = timeout_s
        self._loop = asyncio.get_running_loop()
        self._timer: asyncio.TimerHandle | asyncio.Handle | None = None
        self.running = False

    def start(self) -> None:
        self.running = True
        self._fire()

    def stop(self) -> None:
        self.running = False
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    def answered(self) -> None:
        if self.running:
            if self._timer is not None:
                self._timer.cancel()
            self._timer = self._loop.call_soon(self._fire)  # once the reply is handled

    def _fire(self) -> None:
        self._timer = self._loop.call_later(self._timeout_s, self._fire)
        self._probe()


class RoundTrips:
    """Send times of numbered probes, and the first reply to each."""

    def __init__(self) -> None:
        self.sent_ns: list[int] = []
        self.reply_ns: list[int | None] = []
        self.extra_replies = 0  # replies when the latest probe was already answered
        self.uncounted: set[int] = set()  # probes left out of the latencies

    def reset(self) -> None:
        """Forget everything so far (after a warm-up)."""
        self.sent_ns.clear()
        self.reply_ns.clear()
        self.extra_replies = 0
        self.uncounted.clear()

    def sent(self, t_ns: int, counted: bool = True) -> None:
        """A probe left at `t_ns`; `counted=False` leaves it out of `latencies_us`."""
        if not counted:
            self.uncounted.add(len(self.sent_ns))
        self.sent_ns.append(t_ns)
        self.reply_ns.append(None)

    def replied(self, t_ns: int) -> bool:
        """Note a reply; True when it answers the latest probe, False for an extra one."""
        if not self.reply_ns or self.reply_ns[-1] is not None:
            self.extra_replies += 1
            return False
        self.reply_ns[-1] = t_ns
        return True

    @property
    def unanswered(self) -> int:
        """Probes that got no reply before the next probe was sent."""
        return sum(reply is None for reply in self.reply_ns[:-1])

    def latencies_us(self) -> list[float]:
        return [
            (reply - sent) / 1000.0
            for index, (sent, reply) in enumerate(zip(self.sent_ns, self.reply_ns, strict=True))
            if reply is not None and index not in self.uncounted
        ]

    def send_intervals_ms(self) -> list[float]:
        return [(b - a) / 1e6 for a, b in itertools.pairwise(self.sent_ns)]

    def reply_intervals_ms(self) -> list[float]:
        """Intervals between the replies to consecutive probes (both answered)."""
        return [
            (b - a) / 1e6
            for a, b in itertools.pairwise(self.reply_ns)
            if a is not None and b is not None
        ]


def local_position(time_boot_ms: int, x_m: float, y_m: float) -> MavMessage:
    """The probe: a LOCAL_POSITION_NED as ArduSub streams it (at rest, at the surface)."""
    return mavlink_dialect.MAVLink_local_position_ned_message(
        time_boot_ms, x_m, y_m, 0.0, 0.0, 0.0, 0.0
    )


def now_ns() -> int:
    return time.perf_counter_ns()
