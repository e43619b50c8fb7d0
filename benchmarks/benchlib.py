"""Shared pieces of the benchmarks: percentiles, the machine line, processes and their cost.

Benchmarks print figures; nothing here asserts speed. Every address is loopback.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import os
import platform
import socket
import statistics
import sys
from collections.abc import AsyncIterator, Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
BENCH_DIR = ROOT / "benchmarks"
LOOPBACK = "127.0.0.1"


class JsonLinesTail:
    """Follows a JSON-lines file as it grows (a log or a recording another process writes):
    `read()` gives the records of the lines completed since the last call."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._offset = 0
        self._partial = b""

    def read(self) -> list[Any]:
        if not self.path.exists():
            return []
        with self.path.open("rb") as file:
            file.seek(self._offset)
            data = file.read()
        self._offset += len(data)
        *lines, self._partial = (self._partial + data).split(b"\n")
        return [json.loads(line) for line in lines]


def percentile(values: Sequence[float], q: float) -> float:
    """The q-th percentile (0..100), linear between order statistics (numpy's default)."""
    if not values:
        return math.nan
    ordered = sorted(values)
    rank = (len(ordered) - 1) * q / 100.0
    low = math.floor(rank)
    high = min(low + 1, len(ordered) - 1)
    return ordered[low] + (ordered[high] - ordered[low]) * (rank - low)


@dataclass(frozen=True)
class Spread:
    """Median, 99th percentile and extremes of a sample."""

    n: int
    median: float
    p99: float
    low: float
    high: float

    @classmethod
    def of(cls, values: Sequence[float]) -> Spread:
        if not values:
            return cls(0, math.nan, math.nan, math.nan, math.nan)
        return cls(
            len(values), statistics.median(values), percentile(values, 99.0), min(values),
            max(values),
        )  # fmt: skip

    def text(self, unit: str, digits: int = 1, width: int = 8) -> str:
        """`median 123.4 us  p99 456.7 us  (n 500)`"""
        return (
            f"median {self.median:{width}.{digits}f} {unit}  p99 {self.p99:{width}.{digits}f} "
            f"{unit}  (n {self.n})"
        )


def machine_line() -> str:
    """What the figures were measured on, and how busy it was when they were."""
    model = "unknown CPU"
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    memory_gb = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 1e9
    load = ", ".join(f"{value:.2f}" for value in os.getloadavg())
    return (
        f"machine: {model}, {os.cpu_count()} cores, {memory_gb:.0f} GB, Linux "
        f"{platform.release()}, {platform.python_implementation()} {platform.python_version()}"
        f"; load average {load}"
    )


def load_line() -> str:
    one, five, _ = os.getloadavg()
    return f"(load average now {one:.2f}, 5 min {five:.2f})"


def options(
    description: str, more: Callable[[argparse.ArgumentParser], None] | None = None
) -> argparse.Namespace:
    """The command line every benchmark script shares: `--quick` for a smoke run, and the
    script's own options if `more` adds them to the parser."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument(
        "--quick", action="store_true", help="a tiny run that only shows the script works"
    )
    if more is not None:
        more(parser)
    return parser.parse_args()


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    """A port the kernel has just handed out on loopback (UDP by default)."""
    with socket.socket(socket.AF_INET, kind) as probe:
        probe.bind((LOOPBACK, 0))
        return int(probe.getsockname()[1])


# -- what a process costs, from /proc ---------------------------------------------------------


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def memory_mb(pid: int) -> tuple[float, float]:
    """Resident set size now and its peak (VmRSS, VmHWM), in MB."""
    values = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        key, _, rest = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            values[key] = int(rest.split()[0]) / 1024.0
    return values["VmRSS"], values["VmHWM"]


class CpuMeter:
    """CPU percent of one core a process used between `start()` and `percent()`."""

    def __init__(self, pid: int) -> None:
        self.pid = pid
        loop = asyncio.get_running_loop()
        self._cpu_s, self._wall_s = cpu_seconds(pid), loop.time()

    def percent(self) -> float:
        wall_s = asyncio.get_running_loop().time() - self._wall_s
        return 100.0 * (cpu_seconds(self.pid) - self._cpu_s) / wall_s


# -- child processes ----------------------------------------------------------------------------


class Child:
    """A Python child process whose output is kept (lines, with the loop time they came)."""

    def __init__(self, process: asyncio.subprocess.Process) -> None:
        self.process = process
        self.lines: list[tuple[float, str]] = []
        self._drain = asyncio.create_task(self._read())

    @classmethod
    async def start(cls, *args: str) -> Child:
        process = await asyncio.create_subprocess_exec(
            sys.executable, *args, cwd=ROOT,
            stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )  # fmt: skip
        return cls(process)

    @property
    def pid(self) -> int:
        return self.process.pid

    async def _read(self) -> None:
        assert self.process.stdout is not None
        loop = asyncio.get_running_loop()
        while raw := await self.process.stdout.readline():
            self.lines.append((loop.time(), raw.decode(errors="replace").rstrip()))

    async def wait_line(self, prefix: str, timeout_s: float = 30.0) -> str:
        """The first output line starting with `prefix` (waits for it)."""
        async with asyncio.timeout(timeout_s):
            while True:
                found = next((line for _, line in self.lines if line.startswith(prefix)), None)
                if found is not None:
                    return found
                if self.process.returncode is not None:
                    tail = "\n".join(line for _, line in self.lines[-20:])
                    raise RuntimeError(f"child exited before printing {prefix!r}:\n{tail}")
                await asyncio.sleep(0.01)

    async def stop(self, timeout_s: float = 10.0) -> int:
        """SIGTERM, then SIGKILL if it does not exit in time; the exit code."""
        if self.process.returncode is None:
            self.process.terminate()
            try:
                await asyncio.wait_for(self.process.wait(), timeout_s)
            except TimeoutError:
                self.process.kill()
                await self.process.wait()
        await self._drain
        return int(self.process.returncode or 0)

    def tail(self, count: int = 20) -> str:
        return "\n".join(line for _, line in self.lines[-count:])


@contextlib.contextmanager
def pinned_to_one_cpu() -> Iterator[int]:
    """This process, and every child it starts meanwhile, on one CPU (the last it may use):
    a ping-pong between processes then measures their work and a context switch, not
    where the scheduler happened to wake each one. The CPU affinity is restored after."""
    allowed = os.sched_getaffinity(0)
    cpu = max(allowed)
    os.sched_setaffinity(0, {cpu})
    try:
        yield cpu
    finally:
        os.sched_setaffinity(0, allowed)


@contextlib.asynccontextmanager
async def one_core_loaded() -> AsyncIterator[Child]:
    """Another process spinning on one core for as long as the block runs."""
    spinner = await Child.start("-c", "while True: pass")
    try:
        await asyncio.sleep(0.3)  # let it reach the scheduler's steady state
        yield spinner
    finally:
        await spinner.stop()
