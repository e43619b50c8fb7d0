"""Run the SITL stub as a separate process (for the demo, end-to-end tests and benchmarks).

The stub prints a line starting with `sitl: ready` once its links listen; this waits for
it, keeps draining its output into a log file, and stops it with SIGTERM.
"""

from __future__ import annotations

import asyncio
import contextlib
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Self, TextIO

READY_PREFIX = "sitl: ready"


class SitlStartError(RuntimeError):
    pass


class SitlProcess:
    """`async with SitlProcess(["--scenario", "polyline"], log_path=...) as sitl: ...`"""

    def __init__(
        self, args: Sequence[str], log_path: Path | None = None, start_timeout_s: float = 30.0
    ) -> None:
        self.args = list(args)
        self.log_path = log_path
        self.start_timeout_s = start_timeout_s
        self.process: asyncio.subprocess.Process | None = None
        self.ready_line = ""
        self._drain: asyncio.Task[None] | None = None

    async def __aenter__(self) -> Self:
        self.process = await asyncio.create_subprocess_exec(
            sys.executable,
            "-m",
            "sitl",
            *self.args,
            stdout=asyncio.subprocess.PIPE,
            stderr=asyncio.subprocess.STDOUT,
        )
        assert self.process.stdout is not None
        log = self.log_path.open("w") if self.log_path else None
        try:
            async with asyncio.timeout(self.start_timeout_s):
                while True:
                    raw = await self.process.stdout.readline()
                    if not raw:
                        raise SitlStartError(f"the SITL stub exited ({self.process.returncode})")
                    line = raw.decode(errors="replace")
                    if log:
                        log.write(line)
                    if line.startswith(READY_PREFIX):
                        self.ready_line = line.strip()
                        break
        except BaseException:
            if log:
                log.close()
            await self.stop()
            raise
        self._drain = asyncio.create_task(self._drain_output(log))
        return self

    async def _drain_output(self, log: TextIO | None) -> None:
        assert self.process is not None and self.process.stdout is not None
        while raw := await self.process.stdout.readline():
            if log is not None:
                log.write(raw.decode(errors="replace"))
        if log is not None:
            log.close()

    def signal(self, signum: signal.Signals) -> None:
        if self.process is not None and self.process.returncode is None:
            self.process.send_signal(signum)

    async def stop(self, timeout_s: float = 5.0) -> int | None:
        if self.process is None:
            return None
        if self.process.returncode is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                await asyncio.wait_for(self.process.wait(), timeout_s)
            except TimeoutError:
                self.process.kill()
                await self.process.wait()
        if self._drain is not None:
            with contextlib.suppress(asyncio.CancelledError):
                await self._drain
        return self.process.returncode

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self.stop()
