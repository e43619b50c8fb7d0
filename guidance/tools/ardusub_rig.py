"""Flights on a real ArduSub SITL: the service as its own process, the pilot on its own link,
for the real-autopilot test tier and the benchmarks that fly it.

`fly` plays one mission as a person with a ground station would: the pilot
(`guidance.tools.ardusub_pilot.Pilot`, SERIAL2) uploads the mission, waits until the service
(`Service`: `python -m guidance run`, SERIAL1) has downloaded it, sets GUIDED and arms; the
autopilot's LOCAL_POSITION_NED on the pilot's link is the ground truth. The commands the
service sent come from its zenoh telemetry (`setpoint`), its states and events from `event`,
all kept by a `TelemetryLog`. The figures of a flight are a `FlightResult`.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from guidance.protocol.mission import mission_items_from_local
from guidance.telemetry.schema import setpoints_in
from guidance.telemetry.session import ZenohStartError, close_session, open_session, undeclare
from guidance.tools.ardusub_pilot import MODE_GUIDED, MODE_POSHOLD, Pilot, PoseSample
from guidance.tools.ardusub_sitl import stop_process
from guidance.tools.metrics import percentile
from guidance.tools.ports import free_tcp_port

ROOT = Path(__file__).resolve().parents[2]
"""The folder holding the `guidance` package: the checkout the rig runs in (the service
starts there, flights are kept under it)."""
FLIGHTS = ROOT / "out" / "ardusub" / "flights"
"""Where `fly` keeps every flight (`save_flight`)."""
POLYLINE = ((1.0, 1.0), (3.0, 3.0), (3.0, 5.0), (5.0, 7.0))
POLYLINE_START = (0.5, 0.0)
TRAPEZOID = ((1.0, 1.0), (7.0, 1.0), (5.0, 3.0), (3.0, 3.0), (1.0, 1.0), (6.2, 1.0))
TRAPEZOID_START = (0.0, 0.5)
SCENARIOS = {"polyline": (POLYLINE, POLYLINE_START), "trapezoid": (TRAPEZOID, TRAPEZOID_START)}
"""The paper's scenarios: waypoints and start point (metres, the paper's frame)."""
TRACKING_FROM_S = 5.0
"""Seconds after tracking began from which the cross-track error is judged."""


@dataclass(frozen=True)
class Placed:
    """A scenario moved to where the vehicle is: turned by its heading about the scenario's
    start point, which is put at the vehicle's position (the paper's start heading is 0)."""

    waypoints_m: tuple[tuple[float, float], ...]
    start_m: tuple[float, float]
    yaw_rad: float = 0.0
    scenario_start_m: tuple[float, float] = (0.0, 0.0)

    def to_scenario(self, north_m: float, east_m: float) -> tuple[float, float]:
        """A point of the vehicle's frame in the scenario's own (the paper's) frame."""
        dn, de = north_m - self.start_m[0], east_m - self.start_m[1]
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        x0, y0 = self.scenario_start_m
        return x0 + c * dn + s * de, y0 - s * dn + c * de


def place(name: str, pose: PoseSample, depths_m: Sequence[float] | None = None) -> Placed:
    """The scenario `name` moved to where the vehicle is at `pose` (see `Placed`)."""
    waypoints, (x0, y0) = SCENARIOS[name]
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    moved = tuple(
        (pose.north_m + c * (x - x0) - s * (y - y0), pose.east_m + s * (x - x0) + c * (y - y0))
        for x, y in waypoints
    )
    return Placed(moved, (pose.north_m, pose.east_m), pose.yaw_rad, (x0, y0))


def segment_distance(
    p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]
) -> float:
    """Distance from `p` to the segment from `a` to `b` (metres)."""
    ax, ay = b[0] - a[0], b[1] - a[1]
    length2 = ax * ax + ay * ay
    t = (
        0.0
        if length2 == 0
        else max(0.0, min(1.0, ((p[0] - a[0]) * ax + (p[1] - a[1]) * ay) / length2))
    )
    return math.hypot(p[0] - a[0] - t * ax, p[1] - a[1] - t * ay)


def cross_track_m(point: tuple[float, float], waypoints: Sequence[tuple[float, float]]) -> float:
    """Distance to the nearest leg of the polyline."""
    return min(segment_distance(point, a, b) for a, b in itertools.pairwise(waypoints))


class TelemetryLog:
    """The service's zenoh telemetry, every sample kept with its receipt time: a zenoh client
    of the service's `endpoint`, subscribed to `PREFIX/VEHICLE/guidance/*`."""

    def __init__(self, endpoint: str, prefix: str, vehicle: str) -> None:
        deadline = time.monotonic() + 15.0
        while True:  # the service opens its zenoh session a moment after it starts
            try:
                self.session = open_session("client", (), (endpoint,))
                break
            except ZenohStartError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        self.lock = threading.Lock()
        self.samples: list[tuple[float, str, dict[str, Any]]] = []
        key = f"{prefix}/{vehicle}/guidance/*"
        self.subscriber = self.session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        kind = str(sample.key_expr).rsplit("/", 1)[-1]
        try:
            message = json.loads(sample.payload.to_string())
        except ValueError:
            return
        received_s, received_unix_s = time.monotonic(), time.time()
        entries = [(received_s, kind, message)]
        if kind == "setpoint":  # a batch: each setpoint at its send time, on this clock
            entries = [
                (received_s - (received_unix_s - stamp), kind, sp)
                for sp in setpoints_in(message)
                if isinstance(stamp := sp.get("stamp_unix_s"), int | float)
            ]
        with self.lock:
            self.samples.extend(entries)

    def of(self, kind: str, since_s: float = 0.0) -> list[tuple[float, dict[str, Any]]]:
        """The samples of `kind` received since `since_s` (monotonic), with their times;
        setpoints one by one, at the time the service sent them."""
        with self.lock:
            return [(t, msg) for t, k, msg in self.samples if k == kind and t >= since_s]

    def states(self, since_s: float = 0.0) -> list[tuple[float, str]]:
        """The service's state as told by its state events and state samples, in order."""
        with self.lock:
            return [
                (t, str(msg["state"]))
                for t, kind, msg in self.samples
                if t >= since_s
                and "state" in msg
                and (kind == "state" or (kind == "event" and msg.get("kind") == "state"))
            ]

    def close(self) -> None:
        undeclare(self.subscriber)
        close_session(self.session)


class Service:
    """`python -m guidance run` on the shipped configuration plus `overrides` (TOML text)."""

    def __init__(
        self, workdir: Path, link: str, overrides: str = "", name: str = "service"
    ) -> None:
        self.workdir = workdir
        self.port = free_tcp_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        # The embedded defaults are the shipped configuration (tests/test_config.py checks
        # that they agree); the file holds the telemetry endpoint and the overrides.
        config = workdir / f"{name}.toml"
        config.write_text(f'[telemetry]\nlisten = ["{self.endpoint}"]\n{overrides}\n')
        self.log_path = workdir / f"{name}.log"
        self._log = self.log_path.open("w")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "guidance", "run", "--config", str(config), "--link", link],
            stdout=self._log,
            stderr=subprocess.STDOUT,
            env=dict(os.environ, PYTHONUNBUFFERED="1"),
            cwd=ROOT,
        )

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text()

    def stop(self) -> int:
        stop_process(self.process, 10.0)
        self._log.close()
        return self.process.returncode


@dataclass
class FlightResult:
    """What a flight measured; every figure from the autopilot's poses but the commands."""

    name: str
    done: bool = False
    done_how: str = ""
    tracking_s: float = math.nan  # first `tracking` state
    reference_end_s: float = math.nan
    done_s: float = math.nan
    rms_m: float = math.nan
    max_m: float = math.nan
    p95_yaw_rate_step_rad_s: float = math.nan
    max_yaw_rate_step_rad_s: float = math.nan
    hold_max_m: float = math.nan
    final_error_m: float = math.nan
    mission_time_s: float = math.nan
    waypoints: tuple[tuple[float, float], ...] = ()
    placed: Placed | None = None
    track: list[PoseSample] = field(default_factory=list)
    setpoints: list[tuple[float, dict[str, Any]]] = field(default_factory=list)

    def line(self) -> str:
        return (
            f"{self.name}: done={self.done} ({self.done_how}) mission {self.mission_time_s:.1f} s, "
            f"RMS {self.rms_m:.3f} m, max {self.max_m:.3f} m, p95 |dr| "
            f"{self.p95_yaw_rate_step_rad_s:.3f} rad/s (max {self.max_yaw_rate_step_rad_s:.3f}), "
            f"hold max {self.hold_max_m:.3f} m, final {self.final_error_m:.3f} m"
        )


def yaw_rate_steps(setpoints: Sequence[tuple[float, dict[str, Any]]]) -> list[float]:
    """|change| of the yaw-rate command between consecutive tracking setpoints."""
    rates = [float(msg["yaw_rate_rad_s"]) for _, msg in setpoints if msg.get("reason") == "track"]
    return [abs(b - a) for a, b in itertools.pairwise(rates)]


def measure(
    result: FlightResult,
    waypoints: Sequence[tuple[float, float]],
    track: list[PoseSample],
    hold_s: float,
) -> None:
    """The figures of `result` from the autopilot's `track` and the service's setpoints."""
    window_end = result.reference_end_s if math.isfinite(result.reference_end_s) else result.done_s
    window = [
        cross_track_m((p.north_m, p.east_m), waypoints)
        for p in track
        if result.tracking_s + TRACKING_FROM_S <= p.t_s <= window_end
    ]
    if window:
        result.rms_m = math.sqrt(sum(d * d for d in window) / len(window))
        result.max_m = max(window)
    steps = yaw_rate_steps(result.setpoints)
    if steps:
        result.p95_yaw_rate_step_rad_s = percentile(steps, 0.95)
        result.max_yaw_rate_step_rad_s = max(steps)
    last = waypoints[-1]
    if math.isfinite(result.done_s):
        hold = [
            math.hypot(p.north_m - last[0], p.east_m - last[1])
            for p in track
            if result.done_s <= p.t_s <= result.done_s + hold_s
        ]
        if hold:
            result.hold_max_m = max(hold)
            result.final_error_m = hold[0]
        result.mission_time_s = result.done_s - result.tracking_s
    result.track = track
    result.waypoints = tuple(waypoints)


def reference_end_s(telemetry: TelemetryLog, since_s: float, last: tuple[float, float]) -> float:
    """When the service's reference point reached the last waypoint (its state samples)."""
    for t, msg in telemetry.of("state", since_s):
        x, y = msg.get("reference_x_m"), msg.get("reference_y_m")
        if msg.get("state") != "tracking" or x is None or y is None:
            continue
        if math.hypot(float(x) - last[0], float(y) - last[1]) < 1e-3:
            return t
    return math.nan


def wait_state(telemetry: TelemetryLog, state: str, since_s: float, timeout_s: float) -> float:
    """The time the service entered `state` after `since_s`; AssertionError on timeout."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for t, name in telemetry.states(since_s):
            if name == state:
                return t
        time.sleep(0.05)
    seen = [name for _, name in telemetry.states(since_s)]
    raise AssertionError(f"service not {state} within {timeout_s:.0f} s (states: {seen})")


def wait_mission(
    telemetry: TelemetryLog,
    since_s: float,
    waypoints: Sequence[tuple[float, float]],
    timeout_s: float = 20.0,
) -> None:
    """Until the service publishes a mission with these waypoints (within 5 cm)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for _, msg in telemetry.of("mission", since_s):
            points = [tuple(p[:2]) for p in msg.get("waypoints_ned_m", [])]
            if len(points) == len(waypoints) and all(
                math.hypot(a[0] - b[0], a[1] - b[1]) < 0.05
                for a, b in zip(points, waypoints, strict=True)
            ):
                return
        time.sleep(0.05)
    raise AssertionError("the service did not download the uploaded mission")


def upload(
    pilot: Pilot,
    waypoints: Sequence[tuple[float, float]],
    speed_m_s: float,
    depths_m: Sequence[float] | None = None,
) -> None:
    assert pilot.origin is not None
    items = mission_items_from_local(
        waypoints,
        pilot.origin,
        depths_m=depths_m,
        leg_speeds_m_s=[speed_m_s] * (len(waypoints) - 1),
        approach_speed_m_s=speed_m_s,
    )
    pilot.upload_mission(items)


def engage(
    pilot: Pilot,
    telemetry: TelemetryLog,
    waypoints: Sequence[tuple[float, float]],
    speed_m_s: float,
    depths_m: Sequence[float] | None = None,
) -> tuple[float, float]:
    """What the pilot does to start a flight: upload the mission, wait until the service has
    it and is ready, select GUIDED and arm. Returns (upload time, tracking start)."""
    since = time.monotonic()
    upload(pilot, waypoints, speed_m_s, depths_m)
    wait_mission(telemetry, since, waypoints)
    wait_state(telemetry, "ready", since, 10.0)
    pilot.set_mode(MODE_GUIDED)
    if not pilot.armed:
        pilot.arm()
    return since, wait_state(telemetry, "tracking", since, 10.0)


def fly(
    pilot: Pilot,
    telemetry: TelemetryLog,
    name: str,
    scenario: str,
    speed_m_s: float,
    *,
    hold_s: float = 10.0,
    depths_m: Sequence[float] | None = None,
    timeout_s: float = 120.0,
) -> FlightResult:
    """Fly `scenario` at `speed_m_s` with the service already running; hand the vehicle
    back (POSHOLD) after `hold_s` of the end hold."""
    placed = place(scenario, pilot.pose(), depths_m)
    result = FlightResult(name, placed=placed)
    since, result.tracking_s = engage(pilot, telemetry, placed.waypoints_m, speed_m_s, depths_m)
    result.done_s = wait_state(telemetry, "done", since, timeout_s)
    done_events = [
        msg for _, msg in telemetry.of("event", since) if msg.get("kind") == "mission_done"
    ]
    result.done = bool(done_events)
    result.done_how = str(done_events[-1].get("message", "")) if done_events else ""
    time.sleep(hold_s)
    pilot.set_mode(MODE_POSHOLD)
    result.reference_end_s = reference_end_s(telemetry, since, placed.waypoints_m[-1])
    result.setpoints = [
        (t, msg) for t, msg in telemetry.of("setpoint", result.tracking_s) if t <= result.done_s
    ]
    measure(result, placed.waypoints_m, pilot.track_since(result.tracking_s), hold_s)
    save_flight(result)
    return result


def save_flight(result: FlightResult) -> None:
    """The flight's poses and the service's setpoints, for a look afterwards:
    `FLIGHTS`/NAME.json."""
    FLIGHTS.mkdir(parents=True, exist_ok=True)
    record = {
        "name": result.name,
        "tracking_s": result.tracking_s,
        "done_s": result.done_s,
        "waypoints_m": result.waypoints,
        "track": [
            [p.t_s, p.boot_s, p.north_m, p.east_m, p.down_m, p.vn_m_s, p.ve_m_s, p.yaw_rad,
             p.yaw_rate_rad_s]
            for p in result.track
        ],
        "setpoints": [[t, msg] for t, msg in result.setpoints],
    }  # fmt: skip
    (FLIGHTS / f"{result.name.replace(' ', '-')}.json").write_text(json.dumps(record))
