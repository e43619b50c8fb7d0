"""A debug switch that makes the control loop hang, to rehearse the systemd watchdog.

The service creates a `HangSwitch` only when asked to (`guidance run --debug-hang-signal`),
installs it on SIGUSR1, and its control loop awaits `checkpoint()` on every tick. Until the
signal arrives a checkpoint returns at once; after it, every checkpoint waits forever. The
control task is then stuck while the event loop stays alive (SIGTERM is still handled and the
wait is cancellable), which is exactly the failure `sdnotify.WatchdogPolicy` must catch: the
ticks stop, so the watchdog pings stop, so systemd restarts the service.

Without the option SIGUSR1 keeps its default action (terminate), so a stray signal cannot
freeze a vehicle in service.
"""

from __future__ import annotations

import asyncio
import logging
import signal

_log = logging.getLogger(__name__)


class HangSwitch:
    """Once tripped, `await checkpoint()` never returns (until cancelled)."""

    def __init__(self) -> None:
        self._tripped = False

    @property
    def tripped(self) -> bool:
        """True once `trip()` has been called."""
        return self._tripped

    def trip(self) -> None:
        """Make every later checkpoint hang."""
        if not self._tripped:
            _log.warning("debug hang switch tripped: the control loop stops here")
        self._tripped = True

    def install(
        self, loop: asyncio.AbstractEventLoop, signum: signal.Signals = signal.SIGUSR1
    ) -> None:
        """Trip the switch when the process receives `signum` (handled on `loop`)."""
        loop.add_signal_handler(signum, self.trip)

    async def checkpoint(self) -> None:
        """Return at once, or hang for good once the switch is tripped."""
        if self._tripped:
            await asyncio.get_running_loop().create_future()
