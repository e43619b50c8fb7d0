"""Loop timing: how evenly the service's setpoints arrive at 20 Hz and at 50 Hz, with the
machine idle and with another process spinning on one core.

The service (a separate process, telemetry on as shipped, with a subscriber process) is
event-driven: it computes a setpoint on every pose, so its setpoints can only be as even as
the pose stream it is fed. Each case therefore shows the pose stream's own intervals (the
bench autopilot's timer, the source) next to the intervals of the setpoints that answer
them, the part the service adds (how much the latency changes from one pose to the next)
and the latency in that condition. Jitter is |interval - period|. The minimum-rate
re-sends of the service (when no pose came for 0.9 of 1 / setpoint_rate_hz) are counted
apart: they are not the control loop.

Both rates fly at once, on one grid at phases that never coincide.

    .venv/bin/python benchmarks/loop_timing.py [--quick]
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
from dataclasses import dataclass

from bench_autopilot import FlownService, flown_service, tracking
from benchlib import Spread, load_line, one_core_loaded, options

RATES_HZ = (20.0, 50.0)
PHASES_S = (0.0, 0.005)  # 5 ms apart: a 20 ms and a 50 ms grid never meet


@dataclass(frozen=True)
class Timing:
    rate_hz: float
    condition: str
    pose_intervals_ms: tuple[float, ...]
    setpoint_intervals_ms: tuple[float, ...]
    latencies_us: tuple[float, ...]
    resends_per_s: float
    unanswered: int


def window(flown: FlownService, rate_hz: float, condition: str, duration_s: float) -> Timing:
    trips = flown.autopilot.trips
    return Timing(
        rate_hz,
        condition,
        tuple(trips.send_intervals_ms()),
        tuple(trips.reply_intervals_ms()),
        tuple(trips.latencies_us()),
        trips.extra_replies / duration_s,
        trips.unanswered,
    )


async def measure(duration_s: float, warmup_s: float) -> list[Timing]:
    loop = asyncio.get_running_loop()
    origin_s = loop.time()
    results: list[Timing] = []
    async with contextlib.AsyncExitStack() as stack:
        flights = [
            await stack.enter_async_context(
                flown_service(
                    pose_rate_hz=rate_hz, telemetry=True, grid_origin_s=origin_s,
                    grid_phase_s=phase_s, attitude_lead_s=0.0025,
                )
            )
            for rate_hz, phase_s in zip(RATES_HZ, PHASES_S, strict=True)
        ]  # fmt: skip
        for flown in flights:
            await tracking(flown)
        await asyncio.sleep(warmup_s)
        for condition in ("idle", "one core loaded"):
            async with contextlib.AsyncExitStack() as load:
                if condition != "idle":
                    await load.enter_async_context(one_core_loaded())
                for flown in flights:
                    flown.autopilot.trips.reset()
                await asyncio.sleep(duration_s)
                results.extend(
                    window(flown, rate_hz, condition, duration_s)
                    for flown, rate_hz in zip(flights, RATES_HZ, strict=True)
                )
    return results


def jitter(intervals_ms: tuple[float, ...], period_ms: float) -> Spread:
    return Spread.of([abs(interval - period_ms) for interval in intervals_ms])


def report(results: list[Timing], duration_s: float) -> None:
    print(
        f"loop timing: service at 20 and 50 Hz (telemetry on), {duration_s:.0f} s per "
        f"condition {load_line()}"
    )
    for timing in results:
        period_ms = 1000.0 / timing.rate_hz
        poses = Spread.of(timing.pose_intervals_ms)
        setpoints = Spread.of(timing.setpoint_intervals_ms)
        print(f"  {timing.rate_hz:.0f} Hz, {timing.condition}:")
        print(
            f"    pose stream interval      {poses.text('ms', 2, 6)}"
            f"  jitter p99 {jitter(timing.pose_intervals_ms, period_ms).p99:5.2f} ms"
        )
        print(
            f"    setpoint interval         {setpoints.text('ms', 2, 6)}"
            f"  jitter p99 {jitter(timing.setpoint_intervals_ms, period_ms).p99:5.2f} ms,"
            f" max {setpoints.high:6.2f} ms"
        )
        latencies = timing.latencies_us
        added = Spread.of([abs(b - a) / 1000.0 for a, b in itertools.pairwise(latencies)])
        print(
            f"    added by the service      {added.text('ms', 2, 6)}"
            "  (|change of latency| between poses)"
        )
        print(
            f"    pose-to-setpoint latency  {Spread.of(timing.latencies_us).text('us', 0, 6)}"
            f"  re-sends {timing.resends_per_s:4.1f}/s, unanswered poses {timing.unanswered}"
        )


async def main() -> None:
    args = options(__doc__ or "")
    duration_s, warmup_s = (1.0, 0.5) if args.quick else (10.0, 2.0)
    report(await measure(duration_s, warmup_s), duration_s)


if __name__ == "__main__":
    asyncio.run(main())
