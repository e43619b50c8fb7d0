"""What the service tells: its counters, its final log line and its telemetry payloads.

`Reporter` is the service's one way to the telemetry (optional: without a publisher every
call does nothing); the payload builders are pure.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

from guidance.control.base import Controller
from guidance.control.values import Command
from guidance.protocol.geodesy import GeoPoint, NedPoint
from guidance.protocol.location import ardupilot_ned_to_geo
from guidance.protocol.mission import Mission
from guidance.protocol.pose import PoseSample
from guidance.service.engagement import State
from guidance.telemetry.publisher import Telemetry


@dataclass
class Counters:
    """What the service has seen and done; published in telemetry, read by tests."""

    setpoints_sent: int = 0
    poses_used: int = 0
    poses_rejected: int = 0
    faults: int = 0  # times the service entered `fault`
    # Messages from another autopilot, or from another system that sent no HEARTBEAT yet.
    foreign_messages: int = 0
    # Messages from ground stations and the vehicle's other components: normal traffic.
    peer_messages: int = 0
    mission_downloads: int = 0
    mission_checks: int = 0  # polls that compared a few items with the mission held
    missions_rejected: int = 0
    reconnects: int = 0
    stream_rate_resets: int = 0  # times the poses fell short of the asked rate, asked again
    reboots: int = 0
    # Noise on the link (from `LinkStats`, summed over reconnects).
    bad_frames: int = 0
    unknown_messages: int = 0
    unsigned_rejected: int = 0
    bad_signatures: int = 0

    def link_noise(self) -> int:
        """Frames the link dropped: malformed, of unknown ids, unsigned or badly signed."""
        return (
            self.bad_frames + self.unknown_messages + self.unsigned_rejected + self.bad_signatures
        )


def final_line(reason: str, counters: Counters, last_fault: str | None, zero_sent: bool) -> str:
    """The last line the service logs, however it stops: why, the headline counts, the
    reason of its last fault (null if none), and every counter as JSON at the end."""
    c = counters
    return (
        f"guidance stopped: reason={json.dumps(reason)} poses={c.poses_used} "
        f"setpoints={c.setpoints_sent} faults={c.faults} last_fault={json.dumps(last_fault)} "
        f"zero_sent={json.dumps(zero_sent)} counters {json.dumps(asdict(c), sort_keys=True)}"
    )


def state_payload(
    state: State,
    sample: PoseSample | None,
    controller: Controller,
    command: Command,
    fault_reason: str,
) -> dict[str, object]:
    """The `state` telemetry message (docs/telemetry.md): the pose, the command, and while
    tracking the controller's own snapshot and the cross-track error."""
    payload: dict[str, object] = {
        "t_s": sample.t_s if sample else None,
        "state": str(state),
        "controller": controller.name,
        "x_m": sample.pose.x_m if sample else None,
        "y_m": sample.pose.y_m if sample else None,
        "yaw_rad": sample.pose.yaw_rad if sample else None,
        "surge_m_s": command.surge_m_s,
        "yaw_rate_rad_s": command.yaw_rate_rad_s,
        "fault": fault_reason if state is State.FAULT else None,
    }
    if state is State.TRACKING and sample is not None:
        payload.update(controller.snapshot())
        payload["cross_track_m"] = controller.path.cross_track_m(sample.pose.x_m, sample.pose.y_m)
    return payload


def setpoint_payload(
    t_s: float | None, command: Command, type_mask: int, reason: str
) -> dict[str, object]:
    """The `setpoint` telemetry message: what was sent and why."""
    return {
        "t_s": t_s,
        "surge_m_s": command.surge_m_s,
        "yaw_rate_rad_s": command.yaw_rate_rad_s,
        "sway_m_s": command.sway_m_s,
        "type_mask": type_mask,
        "reason": reason,
        **(
            {"target_x_m": command.target.north_m, "target_y_m": command.target.east_m}
            if command.target is not None
            else {}
        ),
    }


def mission_payload(mission: Mission, origin: GeoPoint, speed_m_s: float) -> dict[str, object]:
    """The `mission` telemetry message: the waypoints flown, local and global."""
    ned = [
        (north, east, depth if math.isfinite(depth) else None)
        for (north, east), depth in zip(mission.waypoints_m, mission.depths_m, strict=True)
    ]
    return {
        "waypoints_ned_m": [list(p) for p in ned],
        "waypoints_global": [
            [g.lat_deg, g.lon_deg, g.alt_m]
            for g in (ardupilot_ned_to_geo(NedPoint(n, e, d or 0.0), origin) for n, e, d in ned)
        ],
        "leg_speeds_m_s": list(mission.leg_speeds(speed_m_s)),
        "skipped_items": list(mission.skipped),
        "source_count": mission.item_count,
    }


TELEMETRY_OPENS_AFTER_S = 1.0
"""A waiting publisher's session opens once the service has sent its first setpoint, or this
long after the service started if it has sent none by then (no autopilot yet)."""


class Reporter:
    """The service's telemetry: events, state, setpoints and the mission, when a publisher
    is given; nothing otherwise. A publisher given waiting (`Telemetry.waiting`) is opened
    by `open_telemetry`, after the first setpoint: zenoh's start never delays it."""

    def __init__(self, telemetry: Telemetry | None) -> None:
        self.telemetry = telemetry
        self._setpoint_sent = asyncio.Event()

    async def open_telemetry(self) -> None:
        """Open a waiting publisher's session (in a worker thread) once the first setpoint
        is out, or `TELEMETRY_OPENS_AFTER_S` after this is called if none is by then."""
        if self.telemetry is None or not self.telemetry.is_waiting:
            return
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._setpoint_sent.wait(), TELEMETRY_OPENS_AFTER_S)
        await self.telemetry.connect_in_background()

    def event(self, kind: str, message: str, **fields: object) -> None:
        if self.telemetry is not None:
            self.telemetry.event(kind, message, **fields)

    def state(self, payload: Callable[[], dict[str, object]], now_s: float) -> None:
        """A state sample, built only when the publisher's rate lets one through."""
        if self.telemetry is not None:
            self.telemetry.state_from(payload, now_s)

    def setpoint(self, t_s: float | None, command: Command, type_mask: int, reason: str) -> None:
        if self.telemetry is not None:
            self.telemetry.setpoint(setpoint_payload(t_s, command, type_mask, reason))
            self._setpoint_sent.set()

    def flush_setpoints(self) -> None:
        """Publish the batch of setpoints if it is due (the service's idle tick)."""
        if self.telemetry is not None:
            self.telemetry.flush_setpoints(time.monotonic())

    def mission(self, payload: dict[str, object]) -> None:
        if self.telemetry is not None:
            self.telemetry.mission(payload)

    def last_state(self, payload: dict[str, object]) -> None:
        if self.telemetry is not None:
            self.telemetry.last_state(payload)

    async def close(self) -> None:
        """Send what is left and close the publisher; one still waiting opens first, so
        the service's last words (its final state, its counters) go out too."""
        if self.telemetry is not None:
            await self.telemetry.connect_in_background()
            self.telemetry.close()
