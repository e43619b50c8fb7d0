"""Simulation time: wall-clock time since start, multiplied by the speedup.

The model, the stream rates and every `time_boot_ms` follow this clock, so a run at
`--speedup 10` flies the same trajectory as one at 1, ten times sooner. Protocol timeouts
that a ground station or companion sees (mission upload) stay in wall-clock time.
"""

from __future__ import annotations

import time
from collections.abc import Callable


class SimClock:
    """Simulation seconds since `start()`."""

    def __init__(self, speedup: float = 1.0, wall: Callable[[], float] = time.monotonic) -> None:
        if not speedup > 0.0:
            raise ValueError(f"speedup must be positive, got {speedup}")
        self.speedup = speedup
        self._wall = wall
        self._wall_start_s = wall()

    def start(self) -> None:
        """Make now simulation time 0."""
        self._wall_start_s = self._wall()

    def wall_s(self) -> float:
        """The wall clock this simulation clock runs from (monotonic seconds)."""
        return self._wall()

    def now_s(self) -> float:
        return (self._wall() - self._wall_start_s) * self.speedup

    def wall_delay_s(self, sim_s: float) -> float:
        """How long, in wall-clock seconds, `sim_s` of simulation lasts."""
        return sim_s / self.speedup
