"""Whether the autopilot streams poses at the rate the service asked for (pure, no I/O).

ArduPilot keeps one interval per message and link, and a REQUEST_DATA_STREAM from anyone on
that link (MAVProxy sends one for all streams at 4 Hz every 15 s by default) overwrites the
interval that the service's SET_MESSAGE_INTERVAL set (docs/design.md section 4.3). The
service counts the poses it receives over a short window; when they fall short of the asked
rate it asks again. A link that cannot carry the asked rate is asked less often, so that the
service does not fill it with requests.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

SHORT_FRACTION = 0.75
"""Poses are short when fewer than this fraction of the asked rate arrived over the window."""
WINDOW_S = 0.5
"""The window over which poses are counted (at least `WINDOW_POSES` poses long)."""
WINDOW_POSES = 5
SETTLE_S = 0.3
"""After a request, the autopilot's next pose at the new interval is awaited this long
before the window is judged again."""
RETRY_S = 1.0
"""A short rate is asked again at most this often..."""
STUBBORN_AFTER = 3
"""...until this many requests in a row have not brought the rate back; then every
`STUBBORN_RETRY_S`."""
STUBBORN_RETRY_S = 10.0


@dataclass(frozen=True, slots=True)
class ShortRate:
    """The window's pose rate fell short of the asked rate: ask again."""

    measured_hz: float
    asked_hz: float
    stubborn: bool
    """Requests in a row have not brought the rate back (a link too slow for the rate, or
    an autopilot that caps it): the service asks again only every `STUBBORN_RETRY_S`."""


class PoseRateWatch:
    """Pose arrivals over the last window, and when to ask for the stream again."""

    def __init__(self, asked_hz: float) -> None:
        if not asked_hz > 0.0:
            raise ValueError(f"asked pose rate must be positive, got {asked_hz}")
        self.asked_hz = asked_hz
        self.window_s = max(WINDOW_S, WINDOW_POSES / asked_hz)
        self._arrivals_s: deque[float] = deque()
        self._last_request_s: float | None = None
        self._unanswered = 0

    def pose(self, now_s: float) -> None:
        """A pose arrived at `now_s`."""
        self._arrivals_s.append(now_s)
        if self._unanswered and self.rate_hz(now_s) >= SHORT_FRACTION * self.asked_hz:
            self._unanswered = 0

    def requested(self, now_s: float) -> None:
        """The stream was asked for at `now_s`."""
        self._last_request_s = now_s

    def rate_hz(self, now_s: float) -> float:
        """Poses per second over the window ending at `now_s`."""
        arrivals = self._arrivals_s
        while arrivals and arrivals[0] <= now_s - self.window_s:
            arrivals.popleft()
        return len(arrivals) / self.window_s

    def check(self, now_s: float) -> ShortRate | None:
        """A `ShortRate` when the stream should be asked for again at `now_s`, else None.
        The window is judged only once it can hold poses at the interval last asked for
        (`SETTLE_S` and a window after the request); no pose at all is the stale-stream
        rule's case, not this one."""
        if self._last_request_s is None:
            return None
        stubborn = self._unanswered >= STUBBORN_AFTER
        wait_s = max(STUBBORN_RETRY_S if stubborn else RETRY_S, SETTLE_S + self.window_s)
        if now_s - self._last_request_s < wait_s:
            return None
        measured_hz = self.rate_hz(now_s)
        if measured_hz == 0.0 or measured_hz >= SHORT_FRACTION * self.asked_hz:
            return None
        self._unanswered += 1
        return ShortRate(measured_hz, self.asked_hz, stubborn)
