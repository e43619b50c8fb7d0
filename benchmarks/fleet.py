"""A fleet on one machine: N vehicles publishing telemetry through one zenoh router to one
recorder and one watcher, for N = 1, 4, 8 and 16, and the N at which the machine runs out.

Every vehicle is two processes of its own: a SITL stub (`python -m sitl`, real time, the
identified ArduSub vehicle, its setpoint log on) and a service (`python -m guidance run` on
the shipped configuration, poses at 50 Hz, telemetry in client mode connected to the
router, vehicle `subK`). Each flies the same 80-waypoint survey (16 min: longer than the
whole run); a pilot in this process selects GUIDED and arms it once its service is ready.
Shore side: `guidance router`, `guidance record` and `guidance watch`, both tools in client
mode through the router. Every address is 127.0.0.1, every port from the kernel.

The fleet grows 1 -> 4 -> 8 -> 16 (no restart in between: the router, recorder and watcher
stay up); each size is measured over the same window, `--window-s` (20 s) starting 3 s
after its newest vehicle tracks:

- CPU, % of one core, from /proc: each vehicle's service and stub (median and max over the
  vehicles), the router, the recorder and the watcher; the machine's busy share of its
  cores (/proc/stat: everybody's work, not only ours), its run queue (runnable threads,
  sampled every 0.1 s) and the 1-minute load average at the end of the window; and what
  every other process used, so a window shared with other work says so (a NOTE at the end);
- delivery at the recorder: for every (vehicle, kind) the envelope `seq` numbers the
  recording holds against the range published in the window (from one after the last
  stamped before the window to one before the first stamped after it, so losses at its
  edges count too); only the envelope (`seq`, `stamp_unix_s`) is read, never a message's
  body, so setpoints batched or not count alike; the target is >= 99.9 % at N = 16;
- end-to-end latency: the recorder's arrival time (`received_unix_s`, taken in its zenoh
  callback) minus the message's `stamp_unix_s` (its publication), one wall clock; and, for
  the state samples, the same latency at a quiet zenoh client of the router in this
  script, to tell the recorder's share from the publishers' and the router's;
- each vehicle's loop: setpoints per second that reached its stub (its setpoint log) and
  the largest gap between two; a vehicle below 95 % of 50 Hz misses its loop.

The machine runs out at the first N where its cores are more than 95 % busy, delivery
falls below 99.9 % or a vehicle misses its loop. (A run queue longer than the cores is
shown too: threads wait, latency grows, but the work still gets done. The 1-minute load
average lags the window and carries the start-up of the newest vehicles.) It prints a
table and draws the curves (CPU per role, delivery, latency, setpoint rate against N) to
`--plot` (default docs/fleet.png; `--quick`, N = 1 and 2 over 3 s, writes no figure
unless given --plot). The full run loads every core for about 2.5 minutes.

    .venv/bin/python benchmarks/fleet.py [--quick] [--sizes 1 4 8 16] [--window-s 20]
        [--plot docs/fleet.png]
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import signal
import socket
import statistics
import sys
import tempfile
import time
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import zenoh
from bench_autopilot import survey_waypoints
from benchlib import (
    LOOPBACK,
    ROOT,
    Child,
    CpuMeter,
    JsonLinesTail,
    Spread,
    cpu_seconds,
    free_port,
    load_line,
    machine_line,
    options,
)
from matplotlib.figure import Figure
from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter
from soak import SetpointTail, wait_for_line, write_files

from guidance.telemetry.keys import message_key
from guidance.telemetry.session import close_session, open_session
from guidance.telemetry.subscriber import split_key
from guidance.tools.figures import DPI
from guidance.tools.rig import StubPilot, toml_text
from sitl.process import SitlProcess

POSE_RATE_HZ = 50.0
LOOP_KEPT = 0.95  # a vehicle whose setpoints reach its stub at less than this x 50 Hz misses
DELIVERY_TARGET_PERCENT = 99.9
BUSY_LIMIT_PERCENT = 95.0
PREFIX = "uuv"
SIZES = (1, 4, 8, 16)
QUICK_SIZES = (1, 2)
RUN_QUEUE_PERIOD_S = 0.1
OTHERS_WARN_CORES = 0.3  # other processes' work in a window worth a note
GRACE_S = 1.5  # after a window, for the samples published in it to reach the recording
LATENCY_TICKS_MS = [m * 10.0**e for e in range(-1, 5) for m in (1, 2, 5)]


# -- what the recorder wrote ---------------------------------------------------------------------


class RecordingTail:
    """Follows `guidance record`'s file as it grows: for every (vehicle, kind) the envelope
    of each message, `seq -> (stamp_unix_s, received_unix_s)`. Bodies are not looked at."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.heard: dict[tuple[str, str], dict[int, tuple[float, float]]] = {}
        self.events: list[tuple[float, str, str]] = []  # stamp_unix_s, vehicle, what happened
        self.lines = 0
        self._tail = JsonLinesTail(path)

    def poll(self) -> None:
        for record in self._tail.read():
            self.lines += 1
            message = record.get("message")
            if not isinstance(message, dict) or "format" in record:
                continue  # the header, liveliness, a payload that was not a JSON object
            seq, stamp_s = message.get("seq"), message.get("stamp_unix_s")
            if isinstance(seq, int) and isinstance(stamp_s, int | float):
                key = (str(record["vehicle"]), str(record["kind"]))
                envelopes = self.heard.setdefault(key, {})
                envelopes.setdefault(seq, (float(stamp_s), float(record["received_unix_s"])))
                if record["kind"] == "event":
                    what = f"{message.get('kind')}: {message.get('message')}"
                    self.events.append((float(stamp_s), key[0], what))

    def events_in(self, start_unix_s: float, end_unix_s: float) -> list[str]:
        """`vehicle kind: message` of the events stamped in the window."""
        return [
            f"{vehicle} {what}"
            for stamp_s, vehicle, what in self.events
            if start_unix_s <= stamp_s <= end_unix_s
        ]


@dataclass(frozen=True)
class Delivery:
    """What reached the recorder of what was published in a window."""

    expected: int
    received: int
    gaps: int  # runs of missing seq numbers
    by_kind: dict[str, tuple[int, int]]  # kind -> (received, expected)
    latencies_ms: dict[str, list[float]]  # kind -> arrival minus stamp of each in the window
    silent: list[str]  # vehicles with no state sample stamped in the window
    events: list[str]  # the events stamped in the window

    @property
    def percent(self) -> float:
        return 100.0 * self.received / self.expected if self.expected else float("nan")


def delivery(
    recorded: RecordingTail, vehicles: Sequence[str], start_unix_s: float, end_unix_s: float
) -> Delivery:
    """Per (vehicle, kind), the seq numbers published in [start, end]: from one after the
    last stamped before the window (else the first heard in it) to one before the first
    stamped after it (else the last heard in it); how many of those the recorder holds."""
    expected = received = gaps = 0
    by_kind: dict[str, tuple[int, int]] = {}
    latencies_ms: dict[str, list[float]] = {}
    silent = []
    heard = recorded.heard
    for vehicle in vehicles:
        if not any(
            start_unix_s <= stamp_s <= end_unix_s
            for stamp_s, _ in heard.get((vehicle, "state"), {}).values()
        ):
            silent.append(vehicle)
    for (vehicle, kind), envelopes in heard.items():
        if vehicle not in vehicles:
            continue
        inside = sorted(
            seq for seq, (stamp_s, _) in envelopes.items() if start_unix_s <= stamp_s <= end_unix_s
        )
        before = [seq for seq, (stamp_s, _) in envelopes.items() if stamp_s < start_unix_s]
        after = [seq for seq, (stamp_s, _) in envelopes.items() if stamp_s > end_unix_s]
        low = max(before) + 1 if before else (inside[0] if inside else None)
        high = min(after) - 1 if after else (inside[-1] if inside else None)
        if low is None or high is None or high < low:
            continue
        got = [seq for seq in inside if low <= seq <= high]
        gaps += sum(1 for a, b in zip([low - 1, *got], [*got, high + 1], strict=True) if b > a + 1)
        kind_received, kind_expected = by_kind.get(kind, (0, 0))
        by_kind[kind] = (kind_received + len(got), kind_expected + high - low + 1)
        expected += high - low + 1
        received += len(got)
        latencies_ms.setdefault(kind, []).extend(
            1000.0 * (envelopes[seq][1] - envelopes[seq][0]) for seq in inside
        )
    events = recorded.events_in(start_unix_s, end_unix_s)
    return Delivery(expected, received, gaps, by_kind, latencies_ms, silent, events)


# -- the machine ---------------------------------------------------------------------------------


def machine_ticks() -> tuple[int, int]:
    """(busy, total) CPU ticks of the whole machine so far, all cores (/proc/stat)."""
    fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:9]]
    user, nice, system, idle, iowait, irq, softirq, steal = fields
    busy = user + nice + system + irq + softirq + steal
    return busy, busy + idle + iowait


def command_name(argv: Sequence[str]) -> str:
    """`python -m guidance`, `python3 spin.py`, `python -c`, `pytest`: a command, short."""
    if not argv:
        return ""
    words = [Path(argv[0]).name]
    rest = iter(argv[1:])
    for word in rest:
        if word in ("-m", "-c"):
            words.append(f"-m {next(rest, '')}" if word == "-m" else word)
            break
        if not word.startswith("-"):
            words.append(Path(word).name)
            break
    return " ".join(words)


def process_cpu_s() -> dict[int, tuple[str, float]]:
    """Every process on the machine now: pid -> (a short name, its CPU seconds so far)."""
    found = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        pid = int(stat.parent.name)
        with contextlib.suppress(OSError, ValueError, IndexError):
            words = [
                w.decode(errors="replace")
                for w in (stat.parent / "cmdline").read_bytes().split(b"\0")
                if w
            ]
            found[pid] = (
                command_name(words) or stat.read_text().split("(", 1)[1].split(")")[0],
                cpu_seconds(pid),
            )
    return found


def other_work(
    before: dict[int, tuple[str, float]], after: dict[int, tuple[str, float]], ours: set[int],
    wall_s: float,
) -> list[tuple[float, str]]:  # fmt: skip
    """Cores the processes that are not ours used between the two snapshots, by name
    (busiest first); a process started meanwhile counts from 0."""
    cores: dict[str, float] = {}
    for pid, (name, cpu_s) in after.items():
        if pid not in ours:
            used_s = cpu_s - (before[pid][1] if pid in before else 0.0)
            cores[name] = cores.get(name, 0.0) + used_s / wall_s
    return sorted(((used, name) for name, used in cores.items() if used > 0.0), reverse=True)


def runnable_tasks() -> int:
    """Threads running or waiting for a CPU right now, on the whole machine, not counting
    the one asking (procs_running of /proc/stat)."""
    for line in Path("/proc/stat").read_text().splitlines():
        if line.startswith("procs_running "):
            return int(line.split()[1]) - 1
    raise RuntimeError("no procs_running in /proc/stat")


class StateProbe:
    """A zenoh client of the router in this (nearly idle) process, subscribed to the state
    samples only (10 Hz a vehicle): when each reaches a quiet subscriber, to set beside when
    it reached the recorder. `arrivals[(vehicle, seq)] = (stamp_unix_s, arrival_unix_s)`."""

    def __init__(self, router: str) -> None:
        self.arrivals: dict[tuple[str, int], tuple[float, float]] = {}
        self._session = open_session("client", [], [router])
        self._subscriber = self._session.declare_subscriber(
            message_key(PREFIX, "*", "state"), self._on_sample
        )

    def _on_sample(self, sample: zenoh.Sample) -> None:  # on a zenoh thread
        arrival_unix_s = time.time()
        where = split_key(PREFIX, str(sample.key_expr))
        with contextlib.suppress(ValueError, KeyError, TypeError):
            message = json.loads(sample.payload.to_bytes())
            if where is not None:
                key = (where[0], int(message["seq"]))
                self.arrivals[key] = (float(message["stamp_unix_s"]), arrival_unix_s)

    def latencies_ms(
        self, recorded: RecordingTail, start_unix_s: float, end_unix_s: float
    ) -> tuple[list[float], list[float]]:
        """For the state samples stamped in the window that both received: publication to
        this probe and publication to the recorder, ms."""
        probe_ms, recorder_ms = [], []
        for (vehicle, seq), (stamp_s, arrival_s) in list(self.arrivals.items()):
            at_recorder = recorded.heard.get((vehicle, "state"), {}).get(seq)
            if start_unix_s <= stamp_s <= end_unix_s and at_recorder is not None:
                probe_ms.append(1000.0 * (arrival_s - stamp_s))
                recorder_ms.append(1000.0 * (at_recorder[1] - at_recorder[0]))
        return probe_ms, recorder_ms

    def close(self) -> None:
        close_session(self._session)


# -- the fleet -----------------------------------------------------------------------------------


@dataclass
class Vehicle:
    """One vehicle: its stub, its service, the pilot on the stub and its setpoint log."""

    name: str
    stub: SitlProcess
    service: Child
    pilot: StubPilot
    setpoints: SetpointTail

    @property
    def stub_pid(self) -> int:
        assert self.stub.process is not None
        return self.stub.process.pid


def vehicle_files(workdir: Path, name: str, companion: int, router: str) -> tuple[Path, Path]:
    """The stub's survey scenario and the service's configuration (soak.py's: the shipped
    one with our link and pose rate), its telemetry a client of the router as `name`."""
    workdir.mkdir(parents=True)
    scenario, config = write_files(workdir, survey_waypoints(), companion, 0, POSE_RATE_HZ)
    data = tomllib.loads(config.read_text())
    data["telemetry"].update(
        enabled=True, mode="client", listen=[], connect=[router], prefix=PREFIX, vehicle=name
    )
    config.write_text(toml_text(data))
    return scenario, config


class Fleet:
    """The router, the recorder, the watcher and the vehicles, all stopped by `close()`
    whatever happened (every process is registered before anything waits on it)."""

    def __init__(self, workdir: Path) -> None:
        self.workdir = workdir
        self.router_endpoint = f"tcp/{LOOPBACK}:{free_port(socket.SOCK_STREAM)}"
        self.recording = workdir / "recording.jsonl"
        self.recorded = RecordingTail(self.recording)
        self.vehicles: list[Vehicle] = []
        self.router: Child | None = None
        self.recorder: Child | None = None
        self.watch: Child | None = None
        self.probe: StateProbe | None = None
        self._stubs: list[SitlProcess] = []
        self._services: list[Child] = []
        self._pilots: list[StubPilot] = []

    @property
    def shore(self) -> list[tuple[str, Child]]:
        children = (("router", self.router), ("recorder", self.recorder), ("watch", self.watch))
        return [(role, child) for role, child in children if child is not None]

    async def start_shore(self) -> None:
        self.router = await Child.start(
            "-m", "guidance", "router", "--listen", self.router_endpoint
        )
        await self.router.wait_line("guidance router: listening")
        client = ("--mode", "client", "--connect", self.router_endpoint, "--prefix", PREFIX)
        self.recorder = await Child.start(
            "-m", "guidance", "record", str(self.recording), "--force", *client
        )
        self.watch = await Child.start("-m", "guidance", "watch", *client)
        await self.recorder.wait_line("guidance record: recording to")
        self.probe = StateProbe(self.router_endpoint)

    async def add_vehicle(self, number: int) -> None:
        """Start vehicle `sub<number>` and wait until it tracks its survey."""
        name = f"sub{number}"
        companion, gcs = free_port(), free_port()
        folder = self.workdir / name
        scenario, config = vehicle_files(folder, name, companion, self.router_endpoint)
        setpoint_log = folder / "setpoints.jsonl"
        stub = SitlProcess(
            [
                "--scenario", str(scenario), "--link", f"udpin:{LOOPBACK}:{companion}",
                "--link", f"udpin:{LOOPBACK}:{gcs}", "--setpoint-log", str(setpoint_log),
            ],
            log_path=folder / "sitl.log",
        )  # fmt: skip
        self._stubs.append(stub)
        await stub.__aenter__()
        service = await Child.start("-m", "guidance", "run", "--config", str(config))
        self._services.append(service)
        pilot = await StubPilot.open(gcs)
        self._pilots.append(pilot)
        await wait_for_line(service, "-> ready", 1, 90.0)
        await pilot.engage()
        await wait_for_line(service, "ready -> tracking", 1, 60.0)
        self.vehicles.append(Vehicle(name, stub, service, pilot, SetpointTail(setpoint_log)))

    async def grow_to(self, count: int) -> None:
        """Start vehicles, all at once, until there are `count`; sorted by name."""
        first = len(self._services) + 1
        async with asyncio.TaskGroup() as group:
            for number in range(first, count + 1):
                group.create_task(self.add_vehicle(number))
        self.vehicles.sort(key=lambda v: int(v.name.removeprefix("sub")))

    def check_alive(self) -> None:
        """RuntimeError naming any process of the fleet that has exited."""
        for vehicle in self.vehicles:
            if vehicle.service.process.returncode is not None:
                raise RuntimeError(f"{vehicle.name}'s service exited:\n{vehicle.service.tail()}")
            assert vehicle.stub.process is not None
            if vehicle.stub.process.returncode is not None:
                raise RuntimeError(f"{vehicle.name}'s stub exited:\n{vehicle.stub.output}")
        for role, child in self.shore:
            if child.process.returncode is not None:
                raise RuntimeError(f"the {role} exited:\n{child.tail()}")

    def running(self) -> list[int]:
        """The process ids of the fleet's processes that have not exited."""
        processes = [
            *(service.process for service in self._services),
            *(stub.process for stub in self._stubs if stub.process is not None),
            *(child.process for _, child in self.shore),
        ]
        return [process.pid for process in processes if process.returncode is None]

    async def close(self) -> None:
        """Stop everything: pilots, services, stubs, then the shore; in parallel per role,
        each SIGTERM then SIGKILL if it does not exit. Waits for every process."""
        for pilot in self._pilots:
            with contextlib.suppress(Exception):
                await pilot.close()
        await asyncio.gather(*(s.stop() for s in self._services), return_exceptions=True)
        await asyncio.gather(*(s.stop() for s in self._stubs), return_exceptions=True)
        if self.probe is not None:
            self.probe.close()
        await asyncio.gather(*(c.stop() for _, c in self.shore), return_exceptions=True)


# -- one step: N vehicles over a window ----------------------------------------------------------


@dataclass(frozen=True)
class Step:
    """The figures of one fleet size over its window."""

    n: int
    window_s: float
    service_cpu_percent: list[float]
    stub_cpu_percent: list[float]
    router_cpu_percent: float
    recorder_cpu_percent: float
    watch_cpu_percent: float
    bench_cpu_percent: float  # this process: pilots and the stubs' output
    others: list[tuple[float, str]]  # cores used by processes not ours, by name
    machine_busy_percent: float  # of all cores, every process on the machine
    load_1min: float
    run_queue: float  # mean runnable threads over the window, the machine's
    delivered: Delivery
    setpoint_rate_hz: list[float]  # per vehicle, at its stub
    setpoint_gap_ms: list[float]  # per vehicle, the largest in the window
    probe_state_ms: list[float]  # state samples: publication -> a quiet subscriber here
    recorder_state_ms: list[float]  # the same samples: publication -> the recorder

    @property
    def latency(self) -> Spread:
        return Spread.of([v for values in self.delivered.latencies_ms.values() for v in values])

    @property
    def missing_loop(self) -> list[int]:
        """Indexes of the vehicles below LOOP_KEPT of the pose rate."""
        return [
            i for i, rate in enumerate(self.setpoint_rate_hz) if rate < LOOP_KEPT * POSE_RATE_HZ
        ]

    def limits(self) -> dict[str, str]:
        """The limits of the machine this step crossed, by name, each with its figure."""
        cores = os.cpu_count() or 1
        crossed = {}
        if self.run_queue > cores:
            crossed["queue"] = f"run queue {self.run_queue:.1f} > {cores} cores"
        if self.machine_busy_percent > BUSY_LIMIT_PERCENT:
            crossed["busy"] = f"cores {self.machine_busy_percent:.0f} % busy"
        if not self.delivered.percent >= DELIVERY_TARGET_PERCENT:
            crossed["delivery"] = (
                f"delivery {self.delivered.percent:.2f} % < {DELIVERY_TARGET_PERCENT} %"
            )
        if self.missing_loop or self.delivered.silent:
            crossed["loop"] = (
                f"{len(self.missing_loop)} of {self.n} vehicles below "
                f"{LOOP_KEPT * POSE_RATE_HZ:.1f} setpoints/s"
                + (
                    f", no state from {', '.join(self.delivered.silent)}"
                    if self.delivered.silent
                    else ""
                )
            )
        return crossed

    def out_of_machine(self) -> dict[str, str]:
        """The limits crossed that mean the machine ran out: the cores all busy, telemetry
        lost, or a vehicle's loop slowed. (A run queue longer than the cores alone means
        waits, hence latency, not yet work left undone.)"""
        return {name: text for name, text in self.limits().items() if name != "queue"}

    @property
    def other_cores(self) -> float:
        """Cores used by processes that are not the fleet's nor this script's."""
        return sum(used for used, _ in self.others)

    @property
    def fleet_cores(self) -> float:
        """Cores the fleet's processes and this script used (the others are not ours)."""
        return (
            sum(self.service_cpu_percent) + sum(self.stub_cpu_percent)
            + self.router_cpu_percent + self.recorder_cpu_percent + self.watch_cpu_percent
            + self.bench_cpu_percent
        ) / 100.0  # fmt: skip


async def measure(fleet: Fleet, window_s: float) -> Step:
    """CPU, delivery, latency and setpoint rates of the fleet as it is, over `window_s`."""
    fleet.check_alive()
    vehicles = fleet.vehicles
    assert fleet.router is not None and fleet.recorder is not None and fleet.watch is not None
    for vehicle in vehicles:
        vehicle.setpoints.poll()
        vehicle.setpoints.new_window()
    counts_before = [vehicle.setpoints.count for vehicle in vehicles]
    loop = asyncio.get_running_loop()
    service_meters = [CpuMeter(v.service.pid) for v in vehicles]
    stub_meters = [CpuMeter(v.stub_pid) for v in vehicles]
    shore_meters = [CpuMeter(child.pid) for _, child in fleet.shore]
    bench_meter = CpuMeter(os.getpid())
    ours = {os.getpid(), *(m.pid for m in (*service_meters, *stub_meters, *shore_meters))}
    processes_before = process_cpu_s()
    busy_before, total_before = machine_ticks()
    start_unix_s, start_s = time.time(), loop.time()
    runnable = []
    while loop.time() - start_s < window_s:
        runnable.append(runnable_tasks())
        await asyncio.sleep(RUN_QUEUE_PERIOD_S)
    end_unix_s, elapsed_s = time.time(), loop.time() - start_s
    busy_after, total_after = machine_ticks()
    others = other_work(processes_before, process_cpu_s(), ours, elapsed_s)
    try:
        service_cpu = [meter.percent() for meter in service_meters]
        stub_cpu = [meter.percent() for meter in stub_meters]
        router_cpu, recorder_cpu, watch_cpu = (meter.percent() for meter in shore_meters)
    except FileNotFoundError:  # a process exited (and was reaped): say which
        await asyncio.sleep(0.5)
        fleet.check_alive()
        raise
    bench_cpu = bench_meter.percent()
    load_1min = os.getloadavg()[0]
    rates, gaps_ms = [], []
    for vehicle, before in zip(vehicles, counts_before, strict=True):
        vehicle.setpoints.poll()
        rates.append((vehicle.setpoints.count - before) / elapsed_s)
        gaps_ms.append(1000.0 * vehicle.setpoints.new_window()[1])
    fleet.check_alive()
    await asyncio.sleep(GRACE_S)
    fleet.recorded.poll()
    delivered = delivery(fleet.recorded, [v.name for v in vehicles], start_unix_s, end_unix_s)
    busy_percent = 100.0 * (busy_after - busy_before) / max(total_after - total_before, 1)
    assert fleet.probe is not None
    probe_ms, recorder_ms = fleet.probe.latencies_ms(fleet.recorded, start_unix_s, end_unix_s)
    return Step(
        len(vehicles), elapsed_s, service_cpu, stub_cpu, router_cpu, recorder_cpu, watch_cpu,
        bench_cpu, others, busy_percent, load_1min, statistics.fmean(runnable), delivered, rates,
        gaps_ms, probe_ms, recorder_ms,
    )  # fmt: skip


# -- the report ----------------------------------------------------------------------------------

LIMIT_NAMES = {
    "queue": "run queue above the cores (contended, not out)",
    "busy": f"cores over {BUSY_LIMIT_PERCENT:.0f} % busy",
    "delivery": f"delivery below {DELIVERY_TARGET_PERCENT} %",
    "loop": f"a vehicle below {LOOP_KEPT:.0%} of its {POSE_RATE_HZ:.0f} Hz loop",
}


def table(steps: Sequence[Step]) -> list[str]:
    lines = [
        "    N   service CPU %   stub CPU %   router recorder   watch  delivered  latency ms"
        "      setpoints/s   cores   run    load",
        "        median   max  median   max    CPU %    CPU %   CPU %          %  median    p99"
        "   min median  busy %  queue   1 min",
    ]
    for step in steps:
        services, stubs = Spread.of(step.service_cpu_percent), Spread.of(step.stub_cpu_percent)
        rates, latency = Spread.of(step.setpoint_rate_hz), step.latency
        lines.append(
            f"  {step.n:3d}  {services.median:6.1f} {services.high:5.1f}  {stubs.median:6.1f} "
            f"{stubs.high:5.1f}   {step.router_cpu_percent:6.1f}   {step.recorder_cpu_percent:6.1f}"
            f"  {step.watch_cpu_percent:6.1f}   {step.delivered.percent:8.3f}  "
            f"{latency.median:6.1f} {latency.p99:6.1f}  {rates.low:5.1f} {rates.median:6.1f}  "
            f"{step.machine_busy_percent:6.0f}  {step.run_queue:5.1f}  {step.load_1min:6.2f}"
        )
    return lines


def details(step: Step) -> list[str]:
    cores = os.cpu_count() or 1
    delivered = step.delivered
    busiest = ", ".join(f"{name} {used:.2f}" for used, name in step.others[:4] if used >= 0.01)
    busiest = f" ({busiest})" if busiest else ""
    kinds = ", ".join(
        f"{kind} {got}/{expected}" for kind, (got, expected) in sorted(delivered.by_kind.items())
    )
    per_kind = "; ".join(
        f"{kind} {Spread.of(values).median:.1f} / {Spread.of(values).p99:.1f} ms"
        for kind, values in sorted(delivered.latencies_ms.items())
        if kind in ("state", "setpoint")
    )
    return [
        f"  N = {step.n:2d} end-to-end latency at the recorder {step.latency.text('ms', 1, 6)}"
        f"; median / p99 by kind: {per_kind}",
        f"         delivered {delivered.received}/{delivered.expected} ({kinds}; "
        f"{delivered.gaps} gaps); largest setpoint gap at a stub {max(step.setpoint_gap_ms):.0f}"
        f" ms; vehicles missing their loop: {len(step.missing_loop)}",
        f"         cores used: services {sum(step.service_cpu_percent) / 100:.2f}, stubs "
        f"{sum(step.stub_cpu_percent) / 100:.2f}, router {step.router_cpu_percent / 100:.2f}, "
        f"recorder {step.recorder_cpu_percent / 100:.2f}, watch {step.watch_cpu_percent / 100:.2f}"
        f", this script {step.bench_cpu_percent / 100:.2f}: {step.fleet_cores:.2f} of {cores}"
        f" (the machine: {step.machine_busy_percent * cores / 100:.2f} busy)",
        f"         other processes on the machine: {step.other_cores:.2f} cores{busiest}",
        f"         events: {'; '.join(delivered.events) if delivered.events else 'none'}",
        f"         the same state samples at a quiet subscriber in this script: "
        f"{Spread.of(step.probe_state_ms).text('ms', 1, 6)}; at the recorder: "
        f"{Spread.of(step.recorder_state_ms).text('ms', 1, 6)}",
    ]


def verdict(steps: Sequence[Step]) -> list[str]:
    """Where the machine ran out, and when each limit was first crossed."""
    cores = os.cpu_count() or 1
    out = next((step for step in steps if step.out_of_machine()), None)
    if out is None:
        head = f"the machine did not run out up to N = {steps[-1].n}"
    else:
        head = (
            f"the machine runs out at N = {out.n}: {'; '.join(out.out_of_machine().values())}"
            f" (the fleet used {out.fleet_cores:.2f} of {cores} cores, other processes "
            f"{out.other_cores:.2f})"
        )
    firsts = []
    for name, text in LIMIT_NAMES.items():
        first = next((step.n for step in steps if name in step.limits()), None)
        firsts.append(f"{text}: {'never' if first is None else f'from N = {first}'}")
    lines = [head, "  (" + "; ".join(firsts) + ")"]
    busy = [step for step in steps if step.other_cores > OTHERS_WARN_CORES]
    if busy:
        lines.append(
            "NOTE: other processes used "
            + ", ".join(f"{step.other_cores:.2f} cores at N = {step.n}" for step in busy)
            + ": those figures are not the fleet's alone (rerun on a quiet machine)"
        )
    return lines


def plot(steps: Sequence[Step], path: Path, title: str) -> None:
    """CPU per role, delivery, latency and setpoint rate against N."""
    ns = [step.n for step in steps]
    figure = Figure(figsize=(7.2, 9.0), layout="constrained")
    cpu_axis, delivered_axis, latency_axis, rate_axis = figure.subplots(4, 1, sharex=True)
    for label, values, color in (
        ("service", [s.service_cpu_percent for s in steps], "tab:blue"),
        ("stub", [s.stub_cpu_percent for s in steps], "tab:orange"),
    ):
        cpu_axis.plot(ns, [statistics.median(v) for v in values], "o-", color=color,
                      label=f"{label} (median of vehicles)")  # fmt: skip
        cpu_axis.plot(ns, [max(v) for v in values], "--", color=color, label=f"{label} (max)")
    for label, percents, color in (
        ("router", [s.router_cpu_percent for s in steps], "tab:green"),
        ("recorder", [s.recorder_cpu_percent for s in steps], "tab:red"),
        ("watch", [s.watch_cpu_percent for s in steps], "tab:purple"),
    ):
        cpu_axis.plot(ns, percents, "s-", color=color, label=label)
    cpu_axis.set_ylabel("CPU, % of one core")
    highest = max(max(s.service_cpu_percent + s.stub_cpu_percent) for s in steps)
    highest = max(highest, *(s.recorder_cpu_percent for s in steps))
    cpu_axis.set_ylim(0, 2.0 * highest)  # room for the legend above the curves
    cpu_axis.legend(loc="upper left", fontsize="x-small", ncols=2)
    machine_axis = cpu_axis.twinx()
    machine_axis.plot(ns, [s.machine_busy_percent for s in steps], "^:", color="black",
                      label="whole machine (right)")  # fmt: skip
    machine_axis.set_ylim(0, 105)
    machine_axis.set_ylabel(f"busy, % of its {os.cpu_count()} cores")
    machine_axis.legend(loc="lower right", fontsize="x-small")
    delivered_axis.plot(ns, [s.delivered.percent for s in steps], "o-", color="tab:blue")
    delivered_axis.axhline(DELIVERY_TARGET_PERCENT, color="black", linestyle=":", linewidth=1,
                           label=f"target {DELIVERY_TARGET_PERCENT} %")  # fmt: skip
    lowest = min(s.delivered.percent for s in steps)
    delivered_axis.set_ylim(min(lowest - 0.05, 99.8), 100.02)
    delivered_axis.set_ylabel("delivered at the\nrecorder, %")
    delivered_axis.legend(loc="lower left", fontsize="small")
    latency_axis.plot(ns, [s.latency.median for s in steps], "o-", color="tab:blue", label="median")
    latency_axis.plot(ns, [s.latency.p99 for s in steps], "s--", color="tab:red", label="p99")
    latency_axis.set_yscale("log")
    latency_axis.yaxis.set_major_locator(FixedLocator(LATENCY_TICKS_MS))
    latency_axis.yaxis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
    latency_axis.yaxis.set_minor_formatter(NullFormatter())
    latency_axis.set_ylabel("publication to\nrecorder, ms")
    latency_axis.legend(loc="upper left", fontsize="small")
    rate_axis.plot(ns, [statistics.median(s.setpoint_rate_hz) for s in steps], "o-",
                   color="tab:blue", label="median of vehicles")  # fmt: skip
    rate_axis.plot(ns, [min(s.setpoint_rate_hz) for s in steps], "s--", color="tab:red",
                   label="slowest vehicle")  # fmt: skip
    rate_axis.axhline(LOOP_KEPT * POSE_RATE_HZ, color="black", linestyle=":", linewidth=1,
                      label=f"{LOOP_KEPT:.0%} of {POSE_RATE_HZ:.0f} Hz")  # fmt: skip
    rate_axis.set_ylabel("setpoints/s\nat the stub")
    rate_axis.set_xlabel("vehicles N")
    rate_axis.set_xticks(ns)
    rate_axis.legend(loc="lower left", fontsize="small")
    out = next((step.n for step in steps if step.out_of_machine()), None)
    for axis in (cpu_axis, delivered_axis, latency_axis, rate_axis):
        axis.grid(True, alpha=0.3)
        if out is not None:
            axis.axvline(out, color="0.5", linewidth=1.0, linestyle="-.", zorder=0)
    cpu_axis.set_title(title, fontsize=9)
    figure.savefig(path, dpi=DPI)


# -- the run -------------------------------------------------------------------------------------


def add_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--sizes", type=int, nargs="+", metavar="N",
        help=f"fleet sizes, grown in this order (default {' '.join(map(str, SIZES))}; "
        f"--quick {' '.join(map(str, QUICK_SIZES))})",
    )  # fmt: skip
    parser.add_argument(
        "--window-s", type=float, metavar="S", help="the window measured per size (20; --quick 3)"
    )
    parser.add_argument(
        "--plot", type=Path, metavar="PNG",
        help="the figure to write (default docs/fleet.png; --quick: none unless given)",
    )  # fmt: skip


_interrupted: list[int] = []


def interrupt(task: asyncio.Task[int]) -> None:
    """Cancel the run (its `finally` stops the fleet). Ctrl-C on a terminal signals the
    children too: the ones that exit first must not read as a failure."""
    _interrupted.append(1)
    task.cancel()


async def run(args: argparse.Namespace) -> int:
    sizes = sorted(set(args.sizes or (QUICK_SIZES if args.quick else SIZES)))
    if sizes[0] < 1:
        raise SystemExit("fleet.py: --sizes must be 1 or more")
    window_s = args.window_s or (3.0 if args.quick else 20.0)
    settle_s = 1.0 if args.quick else 3.0
    plot_path: Path | None = args.plot or (None if args.quick else ROOT / "docs" / "fleet.png")
    loop = asyncio.get_running_loop()
    task = asyncio.current_task()
    assert task is not None
    for signum in (signal.SIGINT, signal.SIGTERM):  # stop the fleet, then exit 130
        loop.add_signal_handler(signum, interrupt, task)
    print(machine_line(), flush=True)
    steps: list[Step] = []
    with tempfile.TemporaryDirectory(prefix="bench-fleet-") as workdir:
        fleet = Fleet(Path(workdir))
        print(
            f"fleet: {' -> '.join(map(str, sizes))} vehicles (stub + service each, poses at "
            f"{POSE_RATE_HZ:g} Hz, an {len(survey_waypoints())}-waypoint survey), one router "
            f"({fleet.router_endpoint}), one recorder, one watch; window {window_s:g} s, "
            f"{settle_s:g} s after the newest vehicle tracks; files in {workdir}",
            flush=True,
        )
        try:
            await fleet.start_shore()
            for size in sizes:
                began_s = loop.time()
                await fleet.grow_to(size)
                print(
                    f"  N = {size}: tracking {loop.time() - began_s:.1f} s after the start of "
                    f"the new vehicles {load_line()}; measuring {window_s:g} s",
                    flush=True,
                )
                await asyncio.sleep(settle_s)
                steps.append(await measure(fleet, window_s))
        finally:
            await fleet.close()
            left = fleet.running()
            print(f"stopped every process of the fleet{f', NOT {left}' if left else ''}")
        recorded_lines = fleet.recorded.lines
    print(f"\nfleet telemetry through one router, {window_s:g} s window per size, "
          f"{recorded_lines} lines recorded in all")  # fmt: skip
    for line in table(steps):
        print(line)
    print("(CPU in % of one core; latency from publication to the recorder's zenoh callback; "
          "setpoints/s at the stubs, over the vehicles)")  # fmt: skip
    for step in steps:
        for line in details(step):
            print(line)
    for line in verdict(steps):
        print(line)
    if plot_path is not None:
        title = (
            f"{len(steps[-1].service_cpu_percent)} vehicles at most, {POSE_RATE_HZ:g} Hz each, "
            f"through one zenoh router; {os.cpu_count()} cores"
        )
        plot(steps, plot_path, title)
        print(f"wrote {plot_path}")
    print(machine_line())
    return 0


def main() -> int:
    args = options(__doc__ or "", add_options)
    try:
        return asyncio.run(run(args))
    except (KeyboardInterrupt, asyncio.CancelledError, RuntimeError):
        if not _interrupted:
            raise
        print("fleet.py: interrupted; the processes it started were stopped", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
