"""Pose-to-setpoint latency through the guidance service, against the floors, in one run.

The time from a LOCAL_POSITION_NED leaving the autopilot to the resulting setpoint arriving
back, for the service as a separate process (`python -m guidance run`, against
`bench_autopilot.BenchAutopilot`), and for echo processes that show the floors under it
(`echo_peer.py`): a bare UDP echo (the machine), pymavlink parsing one message and packing
one (the library), the same inside asyncio and through `guidance.link` (the layers the
service is built on), and through `guidance.link` with one step of the shipped controller on
each pose (the least a service that flies it has to do).

Every peer is probed at 50 Hz for the same seconds, each at its own phase of one shared
grid, so a load from elsewhere on the machine falls on all of them alike and no two probes
are in flight at once. Then each peer alone is probed back to back (the next probe as soon
as the last is answered) with the peer and the prober pinned to one CPU: the warm path,
whose figures are the work of the peer and a context switch, without waking an idle CPU.
For each peer the CPU its process used is printed too, per round trip.

The service flies a long survey (it tracks throughout); its ATTITUDE goes half a slot
before each LOCAL_POSITION_NED, and more services get them back to back, as the SITL
stub and ArduSub send them: with telemetry off and on, and, in a second run beside the
floors, on missions of 4, 1000 and 10 000 waypoints (how the cost of a pose grows with the
mission). The windows are repeated: the CPU per pose is given as the median and the highest
of them.

    .venv/bin/python benchmarks/pose_latency.py [--quick]
"""

from __future__ import annotations

import asyncio
import contextlib
import statistics
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, cast

from bench_autopilot import flown_service, survey_of, tracking
from benchlib import (
    BENCH_DIR,
    LOOPBACK,
    Child,
    CpuMeter,
    Spread,
    load_line,
    options,
    pinned_to_one_cpu,
)
from probes import Metronome, PingPong, RoundTrips, local_position, now_ns

from guidance.link import mavlink_dialect as m

RATE_HZ = 50.0
FLOORS = (
    ("udp", "bare UDP echo, blocking socket (machine floor)"),
    ("mavlink", "pymavlink parse 1 + pack 1, blocking socket (library floor)"),
    ("asyncio", "pymavlink parse + pack in an asyncio datagram protocol"),
    ("link", "pymavlink parse + pack through guidance.link (Link.recv)"),
    ("controller", "the same and one step of the shipped controller"),
)


@dataclass(frozen=True)
class ServiceCase:
    """A service flown at cadence: telemetry on or off, ATTITUDE back to back with the
    position (as ArduSub and the stub send them) or half a slot before it, and the mission's
    size (None: the bench autopilot's 80-waypoint survey)."""

    label: str
    telemetry: bool
    attitude_with_pose: bool = False
    waypoints: int | None = None


SERVICES = (
    ServiceCase("service, telemetry off", False),
    ServiceCase("service, telemetry on + 1 subscriber", True),
    ServiceCase("service, telemetry off, ATTITUDE back to back", False, True),
    ServiceCase("service, telemetry on + 1 subscriber, ATTITUDE back to back", True, True),
)
MISSION_SIZES = (
    ServiceCase("service, telemetry on + 1 subscriber, 4 waypoints", True, True, 4),
    ServiceCase("  the same, 1000 waypoints", True, True, 1000),
    ServiceCase("  the same, 10 000 waypoints", True, True, 10_000),
)
"""Measured in a run of their own, beside the floors (one prober process keeps up with about
eight peers at 50 Hz; more would time its own queueing)."""
WARM_SERVICES = SERVICES[:2]


class EchoPinger(asyncio.DatagramProtocol):
    """Sends probes to an echo peer and times its replies."""

    def __init__(self) -> None:
        self.trips = RoundTrips()
        self.mav: Any = m.MAVLink(None, 1, 1)
        self.on_answer: Callable[[], None] | None = None
        self._transport: asyncio.DatagramTransport | None = None
        self._boot_s = asyncio.get_running_loop().time()

    @classmethod
    async def connect(cls, port: int) -> EchoPinger:
        loop = asyncio.get_running_loop()
        _, protocol = await loop.create_datagram_endpoint(cls, remote_addr=(LOOPBACK, port))
        return protocol

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        # asyncio's selector transport does not subclass DatagramTransport on 3.11
        self._transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: Any) -> None:
        if self.trips.replied(now_ns()) and self.on_answer is not None:
            self.on_answer()

    def probe(self) -> None:
        assert self._transport is not None
        time_boot_ms = int((asyncio.get_running_loop().time() - self._boot_s) * 1000.0)
        data = local_position(time_boot_ms, 1.0, 2.0).pack(self.mav)
        self.trips.sent(now_ns())
        self._transport.sendto(data)

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()


async def echo_peer(stack: contextlib.AsyncExitStack, kind: str) -> tuple[EchoPinger, int]:
    """An echo process of `kind` and a pinger towards it (both closed with `stack`)."""
    peer = await Child.start(str(BENCH_DIR / "echo_peer.py"), kind)
    stack.push_async_callback(peer.stop)
    port = int((await peer.wait_line("echo: ready")).split()[-1])
    pinger = await EchoPinger.connect(port)
    stack.callback(pinger.close)
    return pinger, peer.pid


@dataclass
class Rung:
    """One peer: its probes, and what was measured in its windows (the latencies of all of
    them; the CPU per round trip of each)."""

    label: str
    trips: RoundTrips
    pid: int
    cpu: CpuMeter | None = None
    cpu_percent: float = 0.0
    latencies_us: tuple[float, ...] = ()
    unanswered: int = 0
    cpu_per_trip_us: list[float] = field(default_factory=list)

    def open_window(self) -> None:
        self.trips.reset()
        self.cpu = CpuMeter(self.pid)

    def close_window(self, window_s: float) -> None:
        assert self.cpu is not None
        percent = self.cpu.percent()
        latencies = tuple(self.trips.latencies_us())
        windows = len(self.cpu_per_trip_us)
        self.cpu_percent = (self.cpu_percent * windows + percent) / (windows + 1)
        if latencies:
            self.cpu_per_trip_us.append(percent / 100.0 * window_s / len(latencies) * 1e6)
        self.latencies_us += latencies
        self.unanswered += self.trips.unanswered


async def at_cadence(
    services: tuple[ServiceCase, ...], duration_s: float, warmup_s: float, windows: int
) -> list[Rung]:
    """The floors and `services` probed at RATE_HZ at once, each at its own phase of one
    grid, over `windows` windows of `duration_s`."""
    loop = asyncio.get_running_loop()
    period_s = 1.0 / RATE_HZ
    slot_s = period_s / (len(FLOORS) + len(services))
    grid_origin_s = loop.time()
    rungs: list[Rung] = []
    async with contextlib.AsyncExitStack() as stack:
        for index, (kind, label) in enumerate(FLOORS):
            pinger, pid = await echo_peer(stack, kind)
            metronome = Metronome(
                period_s, pinger.probe, origin_s=grid_origin_s, phase_s=index * slot_s
            )
            metronome.start()
            stack.callback(metronome.stop)
            rungs.append(Rung(label, pinger.trips, pid))
        flights = []
        for index, case in enumerate(services, start=len(FLOORS)):
            flown = await stack.enter_async_context(
                flown_service(
                    pose_rate_hz=RATE_HZ, telemetry=case.telemetry,
                    attitude_lead_s=0.0 if case.attitude_with_pose else slot_s / 2,
                    grid_origin_s=grid_origin_s, grid_phase_s=index * slot_s,
                    waypoints=survey_of(case.waypoints) if case.waypoints else None,
                )
            )  # fmt: skip
            flights.append(flown)
            rungs.append(Rung(case.label, flown.autopilot.trips, flown.service.pid))
        for flown in flights:
            await tracking(flown, timeout_s=60.0)
        await asyncio.sleep(warmup_s)
        for _ in range(windows):
            for rung in rungs:
                rung.open_window()
            await asyncio.sleep(duration_s)
            for rung in rungs:
                rung.close_window(duration_s)
    return rungs


async def back_to_back(duration_s: float) -> list[Rung]:
    """Each peer alone, the next probe as soon as the last is answered (warm caches), the
    peer and this process on one CPU."""
    with pinned_to_one_cpu():
        return await _back_to_back(duration_s)


async def _back_to_back(duration_s: float) -> list[Rung]:
    rungs: list[Rung] = []
    for kind, label in FLOORS:
        async with contextlib.AsyncExitStack() as stack:
            pinger, pid = await echo_peer(stack, kind)
            ping_pong = PingPong(pinger.probe)
            pinger.on_answer = ping_pong.answered
            ping_pong.start()
            stack.callback(ping_pong.stop)
            rungs.append(await _window(Rung(label, pinger.trips, pid), duration_s))
    for case in WARM_SERVICES:  # back to back, one pose in ten follows an ATTITUDE
        async with flown_service(pose_rate_hz=RATE_HZ, telemetry=case.telemetry) as flown:
            await tracking(flown)
            await asyncio.sleep(0.5)
            ping_pong = flown.autopilot.back_to_back()
            try:
                rung = Rung(case.label, flown.autopilot.trips, flown.service.pid)
                rungs.append(await _window(rung, duration_s))
            finally:
                ping_pong.stop()
    return rungs


async def _window(rung: Rung, duration_s: float) -> Rung:
    await asyncio.sleep(0.2)  # past the first probes
    rung.open_window()
    await asyncio.sleep(duration_s)
    rung.close_window(duration_s)
    return rung


def report(rungs: list[Rung], title: str, window_s: float) -> None:
    """One row per peer: latency, its ratios to the two floors, and the CPU the peer
    process spent (percent of one core, and per round trip: its own cost of a pose, the
    median and the highest of the windows)."""
    print(f"{title} {load_line()}")
    spreads = [Spread.of(rung.latencies_us) for rung in rungs]
    machine, library = spreads[0], spreads[1]
    print(
        f"  {'':62s} {'':44s} {'x machine':>10s} {'x library':>10s}"
        f"  {'trips/s':>7s} {'peer cpu':>8s} {'per trip med/max':>17s}"
    )
    for rung, spread in zip(rungs, spreads, strict=True):
        extra = f", {rung.unanswered} unanswered" if rung.unanswered else ""
        per_second = spread.n / window_s / max(len(rung.cpu_per_trip_us), 1)
        per_trip = rung.cpu_per_trip_us or [0.0]
        print(
            f"  {rung.label:62s} {spread.text('us')}"
            f"  {spread.median / machine.median:4.1f}/{spread.p99 / machine.p99:<4.1f}"
            f" {spread.median / library.median:4.1f}/{spread.p99 / library.p99:<4.1f}"
            f"  {per_second:7.0f} {rung.cpu_percent:6.1f} %"
            f" {statistics.median(per_trip):6.0f}/{max(per_trip):<6.0f}us{extra}"
        )


async def main() -> None:
    args = options(__doc__ or "")
    cadence_s, windows, warmup_s, warm_s = (1.0, 1, 0.5, 0.3) if args.quick else (6.0, 5, 3.0, 2.0)
    title = (
        f"pose-to-setpoint latency at {RATE_HZ:.0f} Hz, every peer in the same {windows} windows"
        f" of {cadence_s:.0f} s"
    )
    report(await at_cadence(SERVICES, cadence_s, warmup_s, windows), title, cadence_s)
    title = f"the same, the service on missions of 4, 1000 and 10 000 waypoints, {windows} windows"
    report(await at_cadence(MISSION_SIZES, cadence_s, warmup_s, windows), title, cadence_s)
    title = f"back to back (warm), {warm_s:.1f} s each, the peer and the prober on one CPU"
    report(await back_to_back(warm_s), title, warm_s)
    print("  (ratios: median/p99 of the row over the same figure of the floor)")


if __name__ == "__main__":
    asyncio.run(main())
