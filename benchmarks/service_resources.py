"""What the service costs while it flies, and how soon it flies.

- CPU (percent of one core, from /proc) and memory (RSS now and its peak, and PSS, which
  shares the pages of libraries other processes map too) of the service process flying at
  50 Hz with telemetry on and a subscriber process, the same with the tools extra
  unimportable (a daemon-only install), and with telemetry off; all fly at once against
  bench autopilots, on one grid at their own phases.
- Start-up, over repeated launches of `python -m guidance run` with the autopilot already
  there: from the launch to the first datagram of the service (interpreter, imports,
  configuration, link), from the autopilot's first HEARTBEAT to the first setpoint (lock
  on, stream and origin requests, an 81-item mission download, first pose), and the two
  together; with the telemetry subscriber already running (as one on the vehicle or ashore
  is), launched beside the service (its own start-up then shares the two cores with the
  service's), and running with a shore router in the service's `connect` that is down (a
  loopback port nobody listens on: zenoh tries it for half a second as its session opens).
  The package's bytecode is compiled first, as pip does when it installs (this machine's
  PYTHONDONTWRITEBYTECODE=1 would otherwise have every launch compile the sources), and the
  slowest imports of `guidance run` are listed (`python -X importtime`).

    .venv/bin/python benchmarks/service_resources.py [--quick]
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import socket
import subprocess
import sys
from dataclasses import dataclass

from bench_autopilot import flown_service, tracking
from benchlib import (
    BENCH_DIR,
    LOOPBACK,
    ROOT,
    Child,
    CpuMeter,
    Spread,
    load_line,
    memory_mb,
    options,
)
from probes import now_ns

RATE_HZ = 50.0
IMPORTS_LISTED = 12


@dataclass(frozen=True)
class Cost:
    label: str
    cpu_percent: float
    rss_mb: float
    peak_rss_mb: float
    pss_mb: float
    setpoints_per_s: float  # as they arrived at the autopilot


async def flying_cost(duration_s: float, warmup_s: float) -> tuple[list[Cost], str]:
    """What each service cost over `duration_s`, and what its telemetry subscriber said."""
    origin_s = asyncio.get_running_loop().time()
    cases = (
        ("telemetry on + 1 subscriber", True, False),
        ("  the same, daemon-only install", True, True),
        ("telemetry off", False, False),
    )
    slot_s = 1.0 / RATE_HZ / len(cases)
    async with contextlib.AsyncExitStack() as stack:
        flights = [
            await stack.enter_async_context(
                flown_service(
                    pose_rate_hz=RATE_HZ, telemetry=telemetry, grid_origin_s=origin_s,
                    grid_phase_s=slot_s * index, attitude_lead_s=0.0, daemon_only=daemon_only,
                )
            )
            for index, (_, telemetry, daemon_only) in enumerate(cases)
        ]  # fmt: skip
        for flown in flights:
            await tracking(flown)
        await asyncio.sleep(warmup_s)
        for flown in flights:
            flown.autopilot.trips.reset()
        meters = [CpuMeter(flown.service.pid) for flown in flights]
        await asyncio.sleep(duration_s)
        costs = [
            Cost(
                label, meter.percent(), *memory_mb(flown.service.pid), pss_mb(flown.service.pid),
                (len(flown.autopilot.trips.latencies_us()) + flown.autopilot.trips.extra_replies)
                / duration_s,
            )
            for (label, _, _), meter, flown in zip(cases, meters, flights, strict=True)
        ]  # fmt: skip
    sink = flights[0].sink
    assert sink is not None
    received = next((line for _, line in sink.lines if line.startswith("sink: received")), "")
    return costs, received


def pss_mb(pid: int) -> float:
    """Proportional set size: private pages, and shared ones divided among their users."""
    with open(f"/proc/{pid}/smaps_rollup") as rollup:
        for line in rollup:
            if line.startswith("Pss:"):
                return int(line.split()[1]) / 1024.0
    return math.nan


def slowest_imports(count: int) -> list[tuple[float, str]]:
    """The `count` modules of `guidance run` that take longest to import, with their
    children (`python -X importtime`), milliseconds."""
    result = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "guidance", "run", "--help"],
        capture_output=True, text=True, check=True, cwd=ROOT,
    )  # fmt: skip
    rows = []
    for line in result.stderr.splitlines():
        if line.startswith("import time:") and "|" in line and "cumulative" not in line:
            _, cumulative, name = line.split("|")
            rows.append((int(cumulative) / 1000.0, name.rstrip()))
    total = sum(ms for ms, name in rows if not name.startswith("  "))  # one space: top level
    top = sorted(((ms, name.strip()) for ms, name in rows), reverse=True)[:count]
    return [(total, "(all imports)"), *top]


async def start_up(subscriber_first: bool, router_down: bool = False) -> tuple[float, float, float]:
    """Seconds: launch -> first datagram, autopilot heartbeat -> first setpoint, launch ->
    first setpoint; the telemetry subscriber already running, or launched with the service;
    with `router_down`, the telemetry connecting to a shore router that is not there too."""
    async with flown_service(
        pose_rate_hz=RATE_HZ,
        telemetry=True,
        subscriber_first=subscriber_first,
        router_down=router_down,
    ) as flown:
        await tracking(flown)
        autopilot = flown.autopilot
        assert autopilot.first_heard_ns is not None and autopilot.first_heartbeat_ns is not None
        assert autopilot.first_setpoint_ns is not None
        return (
            (autopilot.first_heard_ns - flown.started_ns) / 1e9,
            (autopilot.first_setpoint_ns - autopilot.first_heartbeat_ns) / 1e9,
            (autopilot.first_setpoint_ns - flown.started_ns) / 1e9,
        )


async def start_up_floor() -> float:
    """Seconds from the launch of `startup_floor.py` to its datagram's arrival."""
    loop = asyncio.get_running_loop()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((LOOPBACK, 0))
        sock.setblocking(False)
        started_ns = now_ns()
        floor = await Child.start(str(BENCH_DIR / "startup_floor.py"), str(sock.getsockname()[1]))
        try:
            await asyncio.wait_for(loop.sock_recv(sock, 64), 30.0)
            return (now_ns() - started_ns) / 1e9
        finally:
            await floor.stop()


async def main() -> None:
    args = options(__doc__ or "")
    duration_s, warmup_s, launches = (1.0, 0.5, 1) if args.quick else (10.0, 2.0, 5)
    costs, received = await flying_cost(duration_s, warmup_s)
    print(f"service resources flying at {RATE_HZ:.0f} Hz, {duration_s:.0f} s {load_line()}")
    for cost in costs:
        print(
            f"  {cost.label:32s} CPU {cost.cpu_percent:5.1f} % of one core   RSS "
            f"{cost.rss_mb:5.1f} MB (peak {cost.peak_rss_mb:5.1f} MB, PSS {cost.pss_mb:5.1f} MB)  "
            f"{cost.setpoints_per_s:4.1f} setpoints/s on the wire"
        )
    print(f"  (the subscriber process: {received.removeprefix('sink: ')} telemetry samples)")
    subprocess.run([sys.executable, "-m", "compileall", "-q", "guidance"], check=True, cwd=ROOT)
    for subscriber_first, router_down, subscriber in (
        (True, False, "the subscriber already running"),
        (False, False, "the subscriber launched beside"),
        (True, True, "the subscriber running, a shore router to connect to down"),
    ):
        times = [await start_up(subscriber_first, router_down) for _ in range(launches)]
        print(
            f"service start-up, {launches} launches, telemetry on, autopilot present, {subscriber}:"
        )
        for index, label in enumerate(
            (
                "launch -> first datagram",
                "autopilot HEARTBEAT -> first setpoint",
                "launch -> first setpoint",
            )
        ):
            spread = Spread.of([t[index] * 1000 for t in times])
            print(f"  {label:40s} {spread.text('ms', 0, 5)}")
    floor = Spread.of([await start_up_floor() * 1000 for _ in range(launches)])
    print(
        "  the floor: the standard library the daemon imports, to its first datagram "
        f"(startup_floor.py) {floor.text('ms', 0, 5)}"
    )
    print("slowest imports of `guidance run` (cumulative, python -X importtime):")
    for milliseconds, name in slowest_imports(IMPORTS_LISTED):
        print(f"  {milliseconds:6.1f} ms  {name}")


if __name__ == "__main__":
    asyncio.run(main())
