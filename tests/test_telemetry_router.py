"""The shore set-up: vehicle and shore tools reach each other only through a zenoh router."""

from __future__ import annotations

import asyncio
import logging
import signal
from pathlib import Path

from telemetry_support import endpoint, finish, guidance, reaped, session, start_publisher, wait_for

from guidance.telemetry import schema as telemetry_schema
from guidance.telemetry.config import TelemetryConfig
from guidance.telemetry.publisher import Telemetry
from guidance.telemetry.recording import read_recording
from guidance.telemetry.subscriber import ALIVE, GONE, TelemetrySample, TelemetrySubscription
from guidance.tools.ports import free_tcp_port

LOG = logging.getLogger("test.telemetry.router")
WAIT_S = 30.0
MISSION = {
    "waypoints_ned_m": [[0.0, 0.0, 1.0], [5.0, 0.0, 1.0]],
    "waypoints_global": [[47.0, 8.0, -1.0], [47.000045, 8.0, -1.0]],
    "leg_speeds_m_s": [1.0],
    "skipped_items": [],
    "source_count": 3,
}
STATE = {
    "t_s": 0.5,
    "state": "tracking",
    "controller": "bio",
    "x_m": 0.2,
    "y_m": 0.0,
    "yaw_rad": 0.0,
    "surge_m_s": 0.3,
    "yaw_rate_rad_s": 0.0,
}


async def next_kind(subscription: TelemetrySubscription, kind: str) -> TelemetrySample:
    async def find() -> TelemetrySample:
        while (sample := await subscription.next()).kind != kind:
            pass
        return sample

    return await asyncio.wait_for(find(), WAIT_S)


async def test_two_client_sessions_talk_through_a_router_session() -> None:
    port = free_tcp_port()
    vehicle = TelemetryConfig(mode="client", listen=(), connect=(endpoint(port),), vehicle="sub3")
    with session("router", listen=(endpoint(port),)) as router:
        telemetry = Telemetry.open(vehicle, LOG)
        try:
            assert telemetry.active
            telemetry.mission(MISSION)  # before the shore connects: comes by query
            shore = TelemetrySubscription.open(mode="client", connect=(endpoint(port),))
            with shore:
                assert (await next_kind(shore, ALIVE)).vehicle == "sub3"
                mission = await next_kind(shore, "mission")
                assert mission.valid and mission.message is not None
                assert mission.message["waypoints_ned_m"] == MISSION["waypoints_ned_m"]
                while not telemetry.has_subscribers("state"):
                    await asyncio.sleep(0.02)
                telemetry.state(STATE, now_s=0.5)
                state = await next_kind(shore, "state")
                assert state.valid and state.message is not None
                assert state.message["x_m"] == 0.2
                # Neither client listens anywhere: the router relayed all of it.
                assert not router.info.peers_zid()
                assert len(router.info.transports()) == 2
                telemetry.close()
                assert (await next_kind(shore, GONE)).vehicle == "sub3"
        finally:
            telemetry.close()


def test_a_vehicle_that_starts_before_the_shore_router_reaches_it_once_it_is_up(
    tmp_path: Path,
) -> None:
    router_port = free_tcp_port()
    recording = tmp_path / "shore.jsonl"
    # The vehicle stays a peer (peer mode retries an absent router), connecting out.
    vehicle = start_publisher(
        "--listen", endpoint(free_tcp_port()), "--connect", endpoint(router_port)
    )
    with reaped(vehicle):
        router = guidance("router", "--listen", endpoint(router_port))
        with reaped(router):
            assert router.stderr is not None
            assert "listening on" in router.stderr.readline()
            args = [
                "record",
                str(recording),
                "--mode",
                "client",
                "--connect",
                endpoint(router_port),
            ]
            with reaped(guidance(*args)) as recorder:

                def kinds() -> set[str]:
                    text = recording.read_text() if recording.exists() else ""
                    return {k for k in telemetry_schema.KINDS if f'"kind":"{k}"' in text}

                wait_for(lambda: {"state", "setpoint", "mission"} <= kinds(), what="telemetry")
                finish(recorder, signal.SIGINT)
                assert recorder.returncode == 0
            finish(router, signal.SIGINT)
            assert router.returncode == 0
        finish(vehicle, signal.SIGTERM)
    samples = read_recording(recording).samples
    assert samples and all(s.valid for s in samples)
    assert {s.vehicle for s in samples} == {"sub1"}
