"""`guidance demo`: a SITL mission flown end to end, as on a vehicle.

1. start the SITL stub (a separate process) with a paper scenario;
2. upload the mission as a ground station would (MAVSDK MissionRaw);
3. run the guidance service (in this process) on its default configuration;
4. switch the vehicle to GUIDED and arm it, as a pilot would (MAVSDK, raw DO_SET_MODE);
5. wait until the service reports the mission done, then stop everything;
6. print a summary from the stub's own logs and write a PNG of the track and the commands.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from matplotlib.figure import Figure

from guidance.config.scenario import Scenario, load_scenario
from guidance.config.settings import ServiceConfig, load_config
from guidance.control.path import ReferencePath
from guidance.protocol.mission import mission_items_from_local
from guidance.protocol.setpoints import (
    SLEW_PER_YAW_RATE,
    TYPE_MASK_HOLD,
    TYPE_MASK_POSITION_HEADING,
)
from guidance.service.engagement import State
from guidance.service.service import GuidanceService
from guidance.telemetry.publisher import Telemetry
from guidance.tools.flight_summary import (
    FlightSummary,
    SetpointRecord,
    TrackPoint,
    is_hold,
    summarise,
)
from guidance.tools.ground_station import GroundStation
from sitl.process import SitlProcess

log = logging.getLogger("guidance.demo")

COMPANION_PORT = 14551
GCS_PORT = 14550
PORT_STEP = 10


@dataclass(frozen=True)
class DemoOptions:
    scenario: str = "polyline"
    out_dir: Path = Path("out/demo")
    speedup: float = 2.0
    instance: int = 0
    controller: str | None = None
    speed_m_s: float | None = None
    config_path: str | None = None
    telemetry: bool = True
    sitl_args: tuple[str, ...] = ()  # further options for the stub (lag, current, ...)


@dataclass(frozen=True)
class DemoResult:
    summary: FlightSummary
    figure: Path
    track: list[TrackPoint]
    setpoints: list[SetpointRecord]
    waypoints_m: tuple[tuple[float, float], ...]


def _service_config(options: DemoOptions, scenario: Scenario) -> ServiceConfig:
    config = load_config(options.config_path)
    controller = replace(
        config.controller,
        name=options.controller or config.controller.name,
        preset=scenario.preset,
        gains=scenario.gains,
        speed_m_s=options.speed_m_s or scenario.speed_m_s,
    )
    link = f"udpout:127.0.0.1:{COMPANION_PORT + PORT_STEP * options.instance}"
    telemetry = replace(config.telemetry, enabled=options.telemetry and config.telemetry.enabled)
    return replace(config, controller=controller, telemetry=telemetry).with_link(link)


async def _until(condition: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout_s:.0f} s waiting for {what}")
        await asyncio.sleep(0.05)


def _same_points(service: GuidanceService, waypoints_m: tuple[tuple[float, float], ...]) -> bool:
    """The service flies these waypoints (to the 1e-7 degree resolution of the wire)."""
    mission = service.mission
    return (
        mission is not None
        and len(mission.waypoints_m) == len(waypoints_m)
        and all(
            math.hypot(a[0] - b[0], a[1] - b[1]) < 0.05
            for a, b in zip(mission.waypoints_m, waypoints_m, strict=True)
        )
    )


def read_track(path: Path) -> list[TrackPoint]:
    return [
        TrackPoint(r["t_s"], r["x_m"], r["y_m"], r["yaw_rad"])
        for r in map(json.loads, path.read_text().splitlines())
    ]


def read_setpoints(path: Path) -> list[SetpointRecord]:
    """The accepted setpoints as surge and yaw rate: a moving position target's speed in
    north-east stands for the surge; a stopping target's (which carries no velocity) is the
    speed its point moves at, and its yaw rate the slew's (`SLEW_PER_YAW_RATE`), unsigned."""
    records: list[SetpointRecord] = []
    last_stop: dict[str, float] | None = None
    for r in map(json.loads, path.read_text().splitlines()):
        if not r.get("accepted", True):
            continue
        speed_m_s, yaw_rate_rad_s = r["vx"], r["yaw_rate"]
        if r["type_mask"] == TYPE_MASK_HOLD:
            speed_m_s = math.hypot(r["vx"], r["vy"])
        elif r["type_mask"] == TYPE_MASK_POSITION_HEADING:
            dt_s = r["t_s"] - last_stop["t_s"] if last_stop is not None else 0.0
            moved_m = (
                math.hypot(r["x"] - last_stop["x"], r["y"] - last_stop["y"]) if last_stop else 0.0
            )
            speed_m_s = moved_m / dt_s if dt_s > 0.0 else 0.0
            yaw_rate_rad_s = r["yaw_rate"] / SLEW_PER_YAW_RATE
            last_stop = r
        records.append(SetpointRecord(r["t_s"], speed_m_s, yaw_rate_rad_s, r["type_mask"]))
    return records


async def run_demo(options: DemoOptions) -> DemoResult:
    options.out_dir.mkdir(parents=True, exist_ok=True)
    scenario = load_scenario(options.scenario)
    config = _service_config(options, scenario)
    track_log = options.out_dir / "track.jsonl"
    setpoint_log = options.out_dir / "setpoints.jsonl"
    sitl_args = [
        "--scenario",
        options.scenario,
        "--speedup",
        str(options.speedup),
        "--instance",
        str(options.instance),
        "--track-log",
        str(track_log),
        "--setpoint-log",
        str(setpoint_log),
        *options.sitl_args,
    ]
    gcs_url = f"udpout://127.0.0.1:{GCS_PORT + PORT_STEP * options.instance}"
    first = scenario.waypoints_m[0]
    length_m = ReferencePath(scenario.waypoints_m, 1.0).length_m + math.hypot(
        first[0] - scenario.start.x_m, first[1] - scenario.start.y_m
    )
    budget_s = 60.0 + 3.0 * length_m / config.controller.speed_m_s
    async with (
        SitlProcess(sitl_args, log_path=options.out_dir / "sitl.log"),
        GroundStation(gcs_url) as gcs,
    ):
        items = mission_items_from_local(scenario.waypoints_m, scenario.origin)
        await gcs.upload_mission(items)
        print(f"ground station: uploaded {len(items) - 1} waypoints")
        # As `guidance run`: the service opens it after its first setpoint.
        telemetry = Telemetry.waiting(config.telemetry, log) if config.telemetry.enabled else None
        service = GuidanceService(config, telemetry=telemetry)
        stop = asyncio.Event()
        service_task = asyncio.create_task(service.run(stop))
        try:
            await _until(
                lambda: (
                    _same_points(service, scenario.waypoints_m) and service.state is State.READY
                ),
                30.0,
                "the service to load the mission",
            )
            await gcs.engage_guided()
            print("ground station: GUIDED, armed; the service flies")
            await _until(
                lambda: service.state is State.DONE,
                budget_s / options.speedup,
                "the mission to complete",
            )
            print("service: mission done; holding at the last waypoint")
            await asyncio.sleep(1.0)
        finally:
            stop.set()
            await service_task
    track = read_track(track_log)
    setpoints = read_setpoints(setpoint_log)
    moving = [i for i, s in enumerate(setpoints) if not is_hold(s)]
    holds = [s.t_s for s in setpoints[moving[0] :] if is_hold(s)] if moving else []
    done_t = holds[0] if holds else (track[-1].t_s if track else None)
    summary = summarise(track, setpoints, scenario.waypoints_m, end_t_s=done_t)
    figure = plot_flight(
        track, setpoints, scenario, options.out_dir / f"demo-{scenario.name}.png", config
    )
    return DemoResult(summary, figure, track, setpoints, scenario.waypoints_m)


def plot_flight(
    track: list[TrackPoint],
    setpoints: list[SetpointRecord],
    scenario: Scenario,
    path_out: Path,
    config: ServiceConfig,
) -> Path:
    figure = Figure(figsize=(11, 5.5), layout="constrained")
    grid = figure.add_gridspec(2, 2, width_ratios=(1.1, 1))
    axes = figure.add_subplot(grid[:, 0])
    wx = [p[1] for p in scenario.waypoints_m]
    wy = [p[0] for p in scenario.waypoints_m]
    axes.plot(wx, wy, "k--", marker="o", label="mission (waypoints)")
    axes.plot([p.y_m for p in track], [p.x_m for p in track], "C0", label="flown (SITL truth)")
    axes.plot(track[0].y_m, track[0].x_m, "C0s", label="start")
    axes.set_xlabel("east (m)")
    axes.set_ylabel("north (m)")
    axes.set_aspect("equal")
    axes.grid(True, alpha=0.3)
    axes.legend(loc="best")
    axes.set_title(
        f"{scenario.name}: {config.controller.name} controller, U = "
        f"{config.controller.speed_m_s:.2f} m/s, over MAVLink"
    )
    flown = [s for s in setpoints if not is_hold(s)]
    t0 = flown[0].t_s if flown else 0.0
    surge = figure.add_subplot(grid[0, 1])
    surge.plot([s.t_s - t0 for s in setpoints], [s.surge_m_s for s in setpoints], "C1")
    surge.set_ylabel("surge setpoint (m/s)")
    surge.grid(True, alpha=0.3)
    yaw = figure.add_subplot(grid[1, 1], sharex=surge)
    yaw.plot([s.t_s - t0 for s in setpoints], [s.yaw_rate_rad_s for s in setpoints], "C2")
    yaw.set_ylabel("yaw-rate setpoint (rad/s)")
    yaw.set_xlabel("time since engagement (s, simulation)")
    yaw.grid(True, alpha=0.3)
    figure.savefig(path_out, dpi=120)
    return path_out
