"""Counting bad input (garbage bytes, unknown messages, malformed commands) and logging it
at a bounded rate, so a noisy link cannot flood the log or slow the stub down."""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import Callable


class BadInputLog:
    """Counts bad input by kind; logs at most one line per `interval_s` of wall time."""

    def __init__(
        self,
        logger: logging.Logger,
        interval_s: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.counts: Counter[str] = Counter()
        self._logger = logger
        self._interval_s = interval_s
        self._clock = clock
        self._last_log_s = -float("inf")
        self._suppressed = 0

    def note(self, kind: str, detail: str, count: int = 1) -> None:
        """Count `count` occurrences of `kind`; log this one unless one was logged lately."""
        self.counts[kind] += count
        now = self._clock()
        if now - self._last_log_s < self._interval_s:
            self._suppressed += count
            return
        more = f" ({self._suppressed} more bad inputs not logged)" if self._suppressed else ""
        self._logger.warning("ignored %s: %s%s", kind, detail, more)
        self._last_log_s = now
        self._suppressed = 0
