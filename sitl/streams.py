"""Per-link message streams at the intervals asked for with MAV_CMD_SET_MESSAGE_INTERVAL.

Each link of the stub has its own schedule, as each of ArduPilot's serial ports does. Times
are simulation seconds, so a faster-than-real-time run streams at the same simulated rates.
A stream that falls behind (the loop was busy) skips ahead instead of sending a burst.
Pure: no I/O.
"""

from __future__ import annotations

from collections.abc import Mapping


class StreamSchedule:
    """Message id -> interval, and when each stream is next due."""

    def __init__(self, intervals_s: Mapping[int, float] | None = None, now_s: float = 0.0) -> None:
        self._interval_s: dict[int, float] = {}
        self._next_s: dict[int, float] = {}
        for message_id, interval_s in (intervals_s or {}).items():
            self.set_interval(message_id, interval_s, now_s)

    def set_interval(self, message_id: int, interval_s: float | None, now_s: float) -> None:
        """Stream `message_id` every `interval_s` from `now_s` on; None stops it."""
        if interval_s is None:
            self._interval_s.pop(message_id, None)
            self._next_s.pop(message_id, None)
            return
        if not interval_s > 0.0:
            raise ValueError(f"interval must be positive, got {interval_s}")
        self._interval_s[message_id] = interval_s
        self._next_s[message_id] = now_s

    def interval_s(self, message_id: int) -> float | None:
        return self._interval_s.get(message_id)

    def due(self, now_s: float) -> list[int]:
        """The streams due at `now_s`, each rescheduled one interval on."""
        ready = [mid for mid, next_s in self._next_s.items() if next_s <= now_s]
        for message_id in ready:
            interval = self._interval_s[message_id]
            next_s = self._next_s[message_id] + interval
            self._next_s[message_id] = next_s if next_s > now_s else now_s + interval
        return ready

    def next_due_s(self) -> float | None:
        return min(self._next_s.values(), default=None)
