"""What the service costs while it flies, and how soon it flies.

- CPU (percent of one core, from /proc) and memory (RSS now and its peak) of the service
  process flying at 20 Hz with telemetry on and a subscriber process, next to the same
  service with telemetry off; both fly at once against bench autopilots, 25 ms apart.
- Start-up, over repeated launches of `python -m guidance run` with the autopilot already
  there: from the launch to the first datagram of the service (interpreter, imports,
  configuration, link), from the autopilot's first HEARTBEAT to the first setpoint (lock
  on, stream and origin requests, an 81-item mission download, first pose), and the two
  together.

    .venv/bin/python benchmarks/service_resources.py [--quick]
"""

from __future__ import annotations

import asyncio
import contextlib
from dataclasses import dataclass

from bench_autopilot import flown_service, tracking
from benchlib import CpuMeter, Spread, load_line, memory_mb, options

RATE_HZ = 20.0


@dataclass(frozen=True)
class Cost:
    label: str
    cpu_percent: float
    rss_mb: float
    peak_rss_mb: float
    setpoints_per_s: float  # as they arrived at the autopilot


async def flying_cost(duration_s: float, warmup_s: float) -> tuple[list[Cost], str]:
    """What each service cost over `duration_s`, and what its telemetry subscriber said."""
    origin_s = asyncio.get_running_loop().time()
    cases = (("telemetry on + 1 subscriber", True), ("telemetry off", False))
    async with contextlib.AsyncExitStack() as stack:
        flights = [
            await stack.enter_async_context(
                flown_service(
                    pose_rate_hz=RATE_HZ, telemetry=telemetry, grid_origin_s=origin_s,
                    grid_phase_s=0.025 * index,
                )
            )
            for index, (_, telemetry) in enumerate(cases)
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
                label, meter.percent(), *memory_mb(flown.service.pid),
                (len(flown.autopilot.trips.latencies_us()) + flown.autopilot.trips.extra_replies)
                / duration_s,
            )
            for (label, _), meter, flown in zip(cases, meters, flights, strict=True)
        ]  # fmt: skip
    sink = flights[0].sink
    assert sink is not None
    received = next((line for _, line in sink.lines if line.startswith("sink: received")), "")
    return costs, received


async def start_up() -> tuple[float, float, float]:
    """Seconds: launch -> first datagram, autopilot heartbeat -> first setpoint, launch ->
    first setpoint."""
    async with flown_service(pose_rate_hz=RATE_HZ, telemetry=True) as flown:
        await tracking(flown)
        autopilot = flown.autopilot
        assert autopilot.first_heard_ns is not None and autopilot.first_heartbeat_ns is not None
        assert autopilot.first_setpoint_ns is not None
        return (
            (autopilot.first_heard_ns - flown.started_ns) / 1e9,
            (autopilot.first_setpoint_ns - autopilot.first_heartbeat_ns) / 1e9,
            (autopilot.first_setpoint_ns - flown.started_ns) / 1e9,
        )


async def main() -> None:
    args = options(__doc__ or "")
    duration_s, warmup_s, launches = (1.0, 0.5, 1) if args.quick else (10.0, 2.0, 5)
    costs, received = await flying_cost(duration_s, warmup_s)
    print(f"service resources flying at {RATE_HZ:.0f} Hz, {duration_s:.0f} s {load_line()}")
    for cost in costs:
        print(
            f"  {cost.label:30s} CPU {cost.cpu_percent:5.1f} % of one core   RSS "
            f"{cost.rss_mb:6.1f} MB (peak {cost.peak_rss_mb:6.1f} MB)   "
            f"{cost.setpoints_per_s:4.1f} setpoints/s on the wire"
        )
    print(f"  (the subscriber process: {received.removeprefix('sink: ')} telemetry samples)")
    times = [await start_up() for _ in range(launches)]
    print(f"service start-up, {launches} launches, telemetry on, autopilot present:")
    for index, label in enumerate(
        (
            "launch -> first datagram",
            "autopilot HEARTBEAT -> first setpoint",
            "launch -> first setpoint",
        )
    ):
        print(f"  {label:40s} {Spread.of([t[index] * 1000 for t in times]).text('ms', 0, 5)}")


if __name__ == "__main__":
    asyncio.run(main())
