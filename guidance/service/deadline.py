"""A deadline that is pushed back on every event, for the service's watch timers (no pose for
`pose_timeout_s`, no setpoint for a re-send period).

Cancelling a loop timer and scheduling a new one on every pose costs a timer object and two
heap operations each time, and leaves the cancelled timers in the loop's heap until their
time comes. A `Deadline` keeps one loop timer: `push` only moves the time when it is later
than the armed one, and a timer that fires before the moved time arms itself again for it.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable


class Deadline:
    """Calls `on_expired` once `delay_s` has passed since the last `push(delay_s)` without
    another push; `cancel` forgets it until the next push."""

    def __init__(self, on_expired: Callable[[], None]) -> None:
        self._on_expired = on_expired
        self._handle: asyncio.TimerHandle | None = None
        self._armed_at_s = 0.0
        self._due_at_s = 0.0

    @property
    def pending(self) -> bool:
        return self._handle is not None

    def push(self, delay_s: float) -> None:
        """The deadline is now `delay_s` from now (earlier or later than before)."""
        loop = asyncio.get_running_loop()
        self._due_at_s = loop.time() + delay_s
        if self._handle is not None and self._armed_at_s <= self._due_at_s:
            return  # it fires first and arms itself again for the new time
        if self._handle is not None:
            self._handle.cancel()
        self._arm(loop)

    def cancel(self) -> None:
        if self._handle is not None:
            self._handle.cancel()
            self._handle = None

    def _arm(self, loop: asyncio.AbstractEventLoop) -> None:
        self._armed_at_s = self._due_at_s
        self._handle = loop.call_at(self._due_at_s, self._fire)

    def _fire(self) -> None:
        if self._due_at_s > self._armed_at_s:
            self._arm(asyncio.get_running_loop())
            return
        self._handle = None
        self._on_expired()
