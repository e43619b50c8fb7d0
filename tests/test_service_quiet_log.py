"""The service's log stays quiet on a healthy link that a ground station and the vehicle's
other components also talk on, and says once that another autopilot is there.

Over real UDP: the SITL stub and the service as processes, the fault proxy between them
injecting what a real ArduSub routes to its companion (a ground station's HEARTBEAT and
SYSTEM_TIME, a camera's and a gimbal's HEARTBEAT) for longer than the service's noise
report period, then a second vehicle's autopilot as well. The service's own output is the
log judged.
"""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

from fault_support import FaultFlight, engage_and_track, fault_flight, service_counters

from guidance.link import MavMessage
from guidance.link import mavlink_dialect as m
from sitl.faultproxy import DOWNLINK

GCS = (255, 190)
CAMERA = (1, m.MAV_COMP_ID_CAMERA)
GIMBAL = (1, m.MAV_COMP_ID_GIMBAL)
OTHER_AUTOPILOT = (2, 1)
PERIOD_S = 0.2
PHASE_S = 6.0  # longer than the service's 5 s noise report period
ARMED_GUIDED = 89 + m.MAV_MODE_FLAG_SAFETY_ARMED


def heartbeat(vehicle_type: int, autopilot: int, base_mode: int = 0, mode: int = 0) -> MavMessage:
    return m.MAVLink_heartbeat_message(vehicle_type, autopilot, base_mode, mode, 4, 3)


def peer_round() -> list[tuple[MavMessage, tuple[int, int]]]:
    """What a ground station and two components of the vehicle send, once."""
    return [
        (heartbeat(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID), GCS),
        (m.MAVLink_system_time_message(int(time.time() * 1e6), 0), GCS),
        (heartbeat(m.MAV_TYPE_CAMERA, m.MAV_AUTOPILOT_INVALID), CAMERA),
        (heartbeat(m.MAV_TYPE_GIMBAL, m.MAV_AUTOPILOT_INVALID), GIMBAL),
    ]


def other_autopilot_round() -> list[tuple[MavMessage, tuple[int, int]]]:
    """A second submarine: an armed GUIDED ArduSub's HEARTBEAT and its attitude."""
    return [
        (
            heartbeat(m.MAV_TYPE_SUBMARINE, m.MAV_AUTOPILOT_ARDUPILOTMEGA, ARMED_GUIDED, 4),
            OTHER_AUTOPILOT,
        ),
        (m.MAVLink_attitude_message(1000, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0), OTHER_AUTOPILOT),
    ]


async def inject_for(
    f: FaultFlight, duration_s: float, with_other_autopilot: bool
) -> tuple[int, int]:
    """Inject rounds every PERIOD_S for `duration_s`; (peer, other autopilot) messages sent."""
    peers = others = 0
    end = time.monotonic() + duration_s
    while time.monotonic() < end:
        for msg, source in peer_round():
            f.proxy.inject_message(DOWNLINK, msg, source)
            peers += 1
        if with_other_autopilot:
            for msg, source in other_autopilot_round():
                f.proxy.inject_message(DOWNLINK, msg, source)
                others += 1
        await asyncio.sleep(PERIOD_S)
    return peers, others


def warnings(lines: list[str]) -> list[str]:
    return [line for line in lines if " WARNING " in line]


async def test_ground_station_and_components_log_no_warning_another_autopilot_one(
    tmp_path: Path,
) -> None:
    async with fault_flight(tmp_path) as f:
        await engage_and_track(f)
        peers_alone, _ = await inject_for(f, PHASE_S, with_other_autopilot=False)
        await asyncio.sleep(0.3)
        quiet_until = len(f.service.lines)
        peers_along, others = await inject_for(f, PHASE_S, with_other_autopilot=True)
        await asyncio.sleep(0.3)
        await f.service.stop()
    lines = [line for _, line in f.service.lines]
    counters = service_counters(f.service)
    assert warnings(lines[:quiet_until]) == [], "\n".join(lines[:quiet_until])
    later = warnings(lines[quiet_until:])
    assert len(later) == 1, later
    assert "another autopilot" in later[0] and "system 2 component 1" in later[0], later
    assert not any(" -> fault" in line or "mission change" in line for line in lines), lines
    assert counters["peer_messages"] == peers_alone + peers_along, counters
    assert counters["foreign_messages"] == others, counters
