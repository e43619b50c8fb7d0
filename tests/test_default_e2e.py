"""The shipped default (the extended controller, fully actuated: stopping position targets
led along the moving point, with a heading) on the stub's identified ArduSub vehicle: the
paper's two scenarios at 0.5 m/s flown to done within tolerance and held, with the
real-autopilot tier's figures (tests/ardusub), judged from the stub's own logs: RMS
cross-track from 5 s after tracking starts to the reference end <= 0.10 m, max <= 0.25 m,
p95 per-tick |change of the yaw-rate command| <= 0.15 rad/s, within 0.1 m of the last
waypoint for 10 s after done. The yaw-rate command is the service's own (its telemetry,
recorded): on the wire it is a heading."""

from __future__ import annotations

import asyncio
import itertools
import math
from pathlib import Path

import pytest
from e2e_support import flight
from recorder_support import Recorder, telemetry_toml
from telemetry_support import endpoint

from guidance.config.scenario import load_scenario
from guidance.telemetry.recording import read_recording
from guidance.telemetry.schema import setpoints_in
from guidance.tools.ports import free_tcp_port

DEFAULT = '[controller]\nname = "extended"\n[controller.extended]\nfully_actuated = true\n'
TRACK_MASK, HOLD_MASK = 448, 1472
FROM_S = 5.0
HOLD_S = 10.0


def cross_track_m(x: float, y: float, waypoints: list[tuple[float, float]]) -> float:
    best = math.inf
    for (x0, y0), (x1, y1) in itertools.pairwise(waypoints):
        dx, dy = x1 - x0, y1 - y0
        t = max(0.0, min(1.0, ((x - x0) * dx + (y - y0) * dy) / (dx * dx + dy * dy)))
        best = min(best, math.hypot(x - x0 - t * dx, y - y0 - t * dy))
    return best


@pytest.mark.parametrize("scenario", ["polyline", "trapezoid"])
async def test_the_default_tracks_the_papers_scenarios_on_the_identified_vehicle(
    tmp_path: Path, scenario: str
) -> None:
    waypoints = [tuple(p) for p in load_scenario(scenario).waypoints_m]
    port = free_tcp_port()
    async with flight(tmp_path, scenario, DEFAULT + telemetry_toml(port)) as f:
        recorder = Recorder(tmp_path / "flight.jsonl", endpoint(port))
        try:
            await f.service.wait_log("-> ready")
            await recorder.wait_for('"state":"ready"')
            await f.pilot.engage()
            await f.service.wait_log("ready -> tracking")
            await f.service.wait_log("mission done (within tolerance)", timeout_s=150.0)
            await asyncio.sleep(HOLD_S + 0.5)
            setpoints, track = f.setpoints(), f.track()
        finally:
            recorder.kill()
    accepted = [r for r in setpoints if r.get("accepted", True)]
    moving = [r for r in accepted if r["type_mask"] == TRACK_MASK]
    assert len(moving) > 100, "the default sends stopping position targets"
    assert all(r["vx"] == r["vy"] == 0.0 for r in moving), "with zero velocity"
    commands = [
        setpoint
        for s in read_recording(tmp_path / "flight.jsonl").samples
        if s.kind == "setpoint"
        for setpoint in setpoints_in(s.message)
        if setpoint["reason"] == "track"
    ]
    assert len(commands) > 100
    t0, t_end = moving[0]["t_s"], moving[-1]["t_s"]
    window = [
        cross_track_m(p["x_m"], p["y_m"], waypoints)
        for p in track
        if t0 + FROM_S <= p["t_s"] <= t_end
    ]
    rms_m = math.sqrt(sum(d * d for d in window) / len(window))
    steps = sorted(
        abs(b["yaw_rate_rad_s"] - a["yaw_rate_rad_s"]) for a, b in itertools.pairwise(commands)
    )
    p95 = steps[int(0.95 * len(steps))]
    done_s = next(r["t_s"] for r in accepted if r["type_mask"] == HOLD_MASK and r["t_s"] > t_end)
    last = waypoints[-1]
    hold = [
        math.hypot(p["x_m"] - last[0], p["y_m"] - last[1])
        for p in track
        if done_s <= p["t_s"] <= done_s + HOLD_S
    ]
    print(
        f"default on the identified stub, {scenario}: RMS {rms_m:.3f} m, max {max(window):.3f}"
        f" m, p95 |dr| {p95:.3f} rad/s, mission {done_s - t0:.1f} s, hold max {max(hold):.3f} m"
    )
    assert rms_m <= 0.10
    assert max(window) <= 0.25
    assert p95 <= 0.15
    assert hold and max(hold) <= 0.10
