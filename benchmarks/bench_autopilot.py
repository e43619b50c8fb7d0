"""A bench autopilot: just enough of ArduSub to fly the guidance service, with a stopwatch.

It listens on UDP (as ArduSub's companion port does; the service connects with `udpout`),
and from the first datagram it hears from the service on it:

- sends HEARTBEAT at 1 Hz from the first datagram on: one in GUIDED disarmed and at once
  one armed, then armed at 1 Hz (the pilot arms in GUIDED: a service that first hears a
  vehicle already armed in GUIDED waits for the pilot to engage again), so the service
  tracks as soon as it has the mission, the origin and a pose;
- acknowledges every COMMAND_LONG; MAV_CMD_SET_MESSAGE_INTERVAL for LOCAL_POSITION_NED
  starts the pose stream at the rate asked for, MAV_CMD_REQUEST_MESSAGE for
  GPS_GLOBAL_ORIGIN answers with the origin;
- serves a mission download (a long lawn-mower survey, so the service keeps tracking);
- streams ATTITUDE, then LOCAL_POSITION_NED `attitude_lead_s` later, on a fixed grid, and
  flies the surge / yaw-rate setpoints it receives on the kinematic model (eq 2).

Each LOCAL_POSITION_NED is a probe (`probes.RoundTrips`): its send time, and the arrival of
the first setpoint after it. The setpoint the service computes for a pose is the first one
it sends after receiving it; a re-send from its minimum-rate timer can only come once a
pose has been answered, and is counted apart (`extra_replies`). `back_to_back()` switches
from the timed stream to poses sent as soon as the last one is answered (the warm path).

`flown_service(...)` runs the service as a separate process (`python -m guidance run`)
against one of these, optionally with telemetry on and a zenoh subscriber process.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
import tempfile
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, cast

from benchlib import BENCH_DIR, LOOPBACK, Child, free_port
from probes import Metronome, PingPong, RoundTrips, local_position, now_ns

from guidance.cli import DAEMON_ONLY_SCRIPT
from guidance.control.kinematics import propagate
from guidance.control.values import Pose
from guidance.link import MavMessage
from guidance.link import mavlink_dialect as m
from guidance.protocol.geodesy import GeoPoint
from guidance.protocol.mission import mission_items_from_local
from guidance.protocol.mission_client import message_from_item

SYSTEM, COMPONENT = 1, 1
ORIGIN = GeoPoint(-35.363261, 149.165230, 0.0)
GUIDED = 4
ARMED_GUIDED_BASE_MODE = 217  # custom mode enabled, guided, stabilize, armed
DISARMED_GUIDED_BASE_MODE = ARMED_GUIDED_BASE_MODE - m.MAV_MODE_FLAG_SAFETY_ARMED
SURGE_YAW_RATE_MASK = 1479


def survey_waypoints(
    legs: int = 40, leg_m: float = 10.0, step_m: float = 2.0
) -> list[tuple[float, float]]:
    """A lawn-mower survey: `legs` legs north and south, `step_m` apart (minutes to fly)."""
    points: list[tuple[float, float]] = []
    for leg in range(legs):
        north = (0.0, leg_m) if leg % 2 == 0 else (leg_m, 0.0)
        points.extend((n, step_m * leg + 1.0) for n in north)
    return points


def survey_of(waypoints: int) -> list[tuple[float, float]]:
    """A survey of `waypoints` waypoints (even), its legs closer together as it grows, so that
    even 10 000 waypoints stay within 2.5 km of the origin."""
    legs = max(waypoints // 2, 1)
    return survey_waypoints(legs=legs, step_m=min(2.0, 2500.0 / legs))


class BenchAutopilot(asyncio.DatagramProtocol):
    """See the module docstring. The pose stream keeps to `grid_origin_s + grid_phase_s +
    k / rate` (from when it starts, without an origin); ATTITUDE goes `attitude_lead_s`
    before each LOCAL_POSITION_NED."""

    def __init__(
        self,
        *,
        attitude_lead_s: float,
        grid_origin_s: float | None = None,
        grid_phase_s: float = 0.0,
        waypoints: list[tuple[float, float]] | None = None,
    ) -> None:
        self.mav: Any = m.MAVLink(None, SYSTEM, COMPONENT)
        self.mav.robust_parsing = True
        self.trips = RoundTrips()
        self.items = mission_items_from_local(waypoints or survey_waypoints(), ORIGIN)
        self.attitude_lead_s = attitude_lead_s
        self.pose = Pose(0.0, 0.0, 0.0)
        self.surge_m_s = self.yaw_rate_rad_s = 0.0
        self.pose_period_s: float | None = None
        self.first_heard_ns: int | None = None
        self.first_heartbeat_ns: int | None = None
        self.first_setpoint_ns: int | None = None
        self._grid = (grid_origin_s, grid_phase_s)
        self._transport: asyncio.DatagramTransport | None = None
        self._peer: Any = None
        self._loop = asyncio.get_running_loop()
        self._model_s = self._loop.time()
        self._boot_s = self._loop.time()
        self._streams: list[Metronome] = []
        self._heartbeat: Metronome | None = None
        self._virtual_s: float | None = None  # the clock, while poses go back to back
        self._probes = 0
        self.on_answer: Callable[[], None] | None = None

    # -- the socket ------------------------------------------------------------------------

    @classmethod
    async def listen(cls, **options: Any) -> tuple[BenchAutopilot, int]:
        """Listen on a free loopback port; the autopilot and its port."""
        loop = asyncio.get_running_loop()
        transport, protocol = await loop.create_datagram_endpoint(
            lambda: cls(**options), local_addr=(LOOPBACK, 0)
        )
        return protocol, int(transport.get_extra_info("sockname")[1])

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        # asyncio's selector transport does not subclass DatagramTransport on 3.11
        self._transport = cast(asyncio.DatagramTransport, transport)

    def close(self) -> None:
        for metronome in [*self._streams, self._heartbeat]:
            if metronome is not None:
                metronome.stop()
        if self._transport is not None:
            self._transport.close()

    def datagram_received(self, data: bytes, addr: Any) -> None:
        arrived_ns = now_ns()
        self._peer = addr
        if self.first_heard_ns is None:
            self.first_heard_ns = arrived_ns
            self._start_heartbeat()
        for msg in self.mav.parse_buffer(data) or []:
            handler = self._handlers.get(msg.get_type())
            if handler is not None:
                handler(self, msg, arrived_ns)

    def _send(self, msg: MavMessage) -> None:
        if self._transport is not None and self._peer is not None:
            self._transport.sendto(msg.pack(self.mav), self._peer)

    def _now_s(self) -> float:
        return self._loop.time() if self._virtual_s is None else self._virtual_s

    def _time_boot_ms(self) -> int:
        return int((self._now_s() - self._boot_s) * 1000.0)

    # -- what the service asks for -----------------------------------------------------

    def _start_heartbeat(self) -> None:
        self.first_heartbeat_ns = now_ns()
        self._send_heartbeat(DISARMED_GUIDED_BASE_MODE)
        self._heartbeat = Metronome(1.0, self._send_heartbeat)
        self._heartbeat.start()

    def _send_heartbeat(self, base_mode: int = ARMED_GUIDED_BASE_MODE) -> None:
        self._send(
            m.MAVLink_heartbeat_message(
                m.MAV_TYPE_SUBMARINE, m.MAV_AUTOPILOT_ARDUPILOTMEGA, base_mode,
                GUIDED, m.MAV_STATE_ACTIVE, 3,
            )
        )  # fmt: skip

    def _on_command(self, msg: MavMessage, _arrived_ns: int) -> None:
        self._send(
            m.MAVLink_command_ack_message(
                msg.command, m.MAV_RESULT_ACCEPTED, 0, 0, msg.get_srcSystem(),
                msg.get_srcComponent(),
            )
        )  # fmt: skip
        if msg.command == m.MAV_CMD_SET_MESSAGE_INTERVAL and int(msg.param1) == (
            m.MAVLINK_MSG_ID_LOCAL_POSITION_NED
        ):
            self._start_pose_stream(msg.param2 / 1e6)
        elif msg.command == m.MAV_CMD_REQUEST_MESSAGE and int(msg.param1) == (
            m.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN
        ):
            self._send(
                m.MAVLink_gps_global_origin_message(
                    round(ORIGIN.lat_deg * 1e7), round(ORIGIN.lon_deg * 1e7),
                    round(ORIGIN.alt_m * 1000), 0,
                )
            )  # fmt: skip

    def _on_request_list(self, msg: MavMessage, _arrived_ns: int) -> None:
        self._send(
            m.MAVLink_mission_count_message(
                msg.get_srcSystem(), msg.get_srcComponent(), len(self.items), 0
            )
        )

    def _on_request_item(self, msg: MavMessage, _arrived_ns: int) -> None:
        if 0 <= msg.seq < len(self.items):
            item = self.items[msg.seq]
            self._send(message_from_item(item, msg.get_srcSystem(), msg.get_srcComponent(), 0))

    def _on_setpoint(self, msg: MavMessage, arrived_ns: int) -> None:
        if self.trips.replied(arrived_ns) and self.on_answer is not None:
            self.on_answer()
        if self.first_setpoint_ns is None:
            self.first_setpoint_ns = arrived_ns
        self._advance()
        if msg.type_mask == SURGE_YAW_RATE_MASK:
            self.surge_m_s, self.yaw_rate_rad_s = float(msg.vx), float(msg.yaw_rate)
        else:
            self.surge_m_s = self.yaw_rate_rad_s = 0.0

    _handlers: ClassVar[dict[str, Any]] = {
        "COMMAND_LONG": _on_command,
        "MISSION_REQUEST_LIST": _on_request_list,
        "MISSION_REQUEST_INT": _on_request_item,
        "MISSION_REQUEST": _on_request_item,
        "SET_POSITION_TARGET_LOCAL_NED": _on_setpoint,
    }

    # -- the pose stream ---------------------------------------------------------------

    def _advance(self) -> None:
        now_s = self._now_s()
        self.pose = propagate(self.pose, self.surge_m_s, self.yaw_rate_rad_s, now_s - self._model_s)
        self._model_s = now_s

    def _start_pose_stream(self, period_s: float) -> None:
        if period_s <= 0.0 or period_s == self.pose_period_s:
            return
        for metronome in self._streams:
            metronome.stop()
        self.pose_period_s = period_s
        origin_s, phase_s = self._grid
        self._streams = [
            Metronome(period_s, self._send_attitude, origin_s=origin_s,
                      phase_s=phase_s - self.attitude_lead_s),
            Metronome(period_s, self._send_position, origin_s=origin_s, phase_s=phase_s),
        ]  # fmt: skip
        self._send_attitude()  # the stream begins at once, with the yaw
        for metronome in self._streams:
            metronome.start()

    def _send_attitude(self) -> None:
        self._advance()
        self._send(
            m.MAVLink_attitude_message(
                self._time_boot_ms(), 0.0, 0.0, self.pose.yaw_rad, 0.0, 0.0, self.yaw_rate_rad_s
            )
        )

    def _send_position(self, counted: bool = True) -> None:
        if self._transport is None or self._peer is None:
            return
        self._advance()
        data = local_position(self._time_boot_ms(), self.pose.x_m, self.pose.y_m).pack(self.mav)
        self.trips.sent(now_ns(), counted)
        self._transport.sendto(data, self._peer)

    # -- poses back to back ----------------------------------------------------------------

    def back_to_back(self) -> PingPong:
        """Stop the timed stream; from now on each pose goes as soon as the last one was
        answered, stamped one pose period later than it (simulated time, as the SITL stub
        at a high speedup). Every tenth pose comes right after an ATTITUDE and is left out
        of the latencies."""
        assert self.pose_period_s is not None, "the service has not asked for poses yet"
        for metronome in self._streams:
            metronome.stop()
        self._virtual_s = self._loop.time()
        ping_pong = PingPong(self._next_pose)
        self.on_answer = ping_pong.answered
        ping_pong.start()
        return ping_pong

    def _next_pose(self) -> None:
        assert self._virtual_s is not None and self.pose_period_s is not None
        self._virtual_s += self.pose_period_s
        self._probes += 1
        with_attitude = self._probes % 10 == 0
        if with_attitude:
            self._send_attitude()
        self._send_position(counted=not with_attitude)


@dataclass
class FlownService:
    """A service process flying against a bench autopilot (and its telemetry sink)."""

    autopilot: BenchAutopilot
    service: Child
    sink: Child | None
    started_ns: int


def service_toml(
    port: int, pose_rate_hz: float, telemetry_endpoint: str | None, connect: str | None = None
) -> str:
    """The service's configuration: our autopilot, a pose rate, telemetry on or off (and
    connecting to `connect` too, if given)."""
    telemetry = (
        f'enabled = true\nlisten = ["{telemetry_endpoint}"]\n'
        if telemetry_endpoint
        else "enabled = false\n"
    )
    if connect is not None:
        telemetry += f'connect = ["{connect}"]\n'
    return (
        f'[autopilot]\nlink = "udpout:{LOOPBACK}:{port}"\npose_rate_hz = {pose_rate_hz}\n'
        f"[telemetry]\n{telemetry}"
    )


@contextlib.asynccontextmanager
async def flown_service(
    *,
    pose_rate_hz: float = 50.0,
    telemetry: bool = False,
    attitude_lead_s: float = 0.005,
    grid_origin_s: float | None = None,
    grid_phase_s: float = 0.0,
    waypoints: list[tuple[float, float]] | None = None,
    daemon_only: bool = False,
    subscriber_first: bool = False,
    router_down: bool = False,
) -> AsyncIterator[FlownService]:
    """`python -m guidance run` against a `BenchAutopilot` (flying `waypoints`, by default
    an 80-waypoint survey); with `telemetry`, the service publishes on a free loopback port
    and a subscriber process counts what arrives (started before the service with
    `subscriber_first`, as a subscriber that is already running: it connects on zenoh's next
    retry, and its own start-up does not share the cores with the service's); with
    `daemon_only`, the packages of the tools extra cannot be imported, as on a daemon-only
    install; with `router_down`, the service's telemetry also connects to a shore router that
    is not there (a loopback port nobody listens on), as on a vehicle whose tether is down."""
    autopilot, port = await BenchAutopilot.listen(
        attitude_lead_s=attitude_lead_s, grid_origin_s=grid_origin_s, grid_phase_s=grid_phase_s,
        waypoints=waypoints,
    )  # fmt: skip
    sink: Child | None = None
    service: Child | None = None
    with tempfile.TemporaryDirectory(prefix="bench-service-") as tmp:
        endpoint = f"tcp/{LOOPBACK}:{free_port(socket.SOCK_STREAM)}" if telemetry else None
        config = Path(tmp) / "guidance.toml"
        router = f"tcp/{LOOPBACK}:{free_port(socket.SOCK_STREAM)}" if router_down else None
        config.write_text(service_toml(port, pose_rate_hz, endpoint, router))
        try:
            if endpoint is not None and subscriber_first:
                sink = await Child.start(str(BENCH_DIR / "telemetry_sink.py"), endpoint)
                await sink.wait_line("sink: ready")
            started_ns = now_ns()
            launcher = ("-c", DAEMON_ONLY_SCRIPT) if daemon_only else ("-m", "guidance")
            service = await Child.start(*launcher, "run", "--config", str(config))
            if endpoint is not None and sink is None:
                sink = await Child.start(str(BENCH_DIR / "telemetry_sink.py"), endpoint)
                await sink.wait_line("sink: ready")
            yield FlownService(autopilot, service, sink, started_ns)
        finally:
            for child in (service, sink):
                if child is not None:
                    await child.stop()
            autopilot.close()


async def until(
    condition: Callable[[], bool], timeout_s: float, what: str, child: Child | None = None
) -> None:
    """Wait for `condition()` (polled every 10 ms); TimeoutError naming `what`."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while not condition():
        if loop.time() > deadline:
            tail = f"; last output:\n{child.tail()}" if child is not None else ""
            raise TimeoutError(f"timed out after {timeout_s:.0f} s waiting for {what}{tail}")
        await asyncio.sleep(0.01)


async def tracking(flown: FlownService, timeout_s: float = 30.0) -> None:
    """Wait until the service answers poses with setpoints."""
    await until(
        lambda: flown.autopilot.first_setpoint_ns is not None, timeout_s,
        "the first setpoint", flown.service,
    )  # fmt: skip
