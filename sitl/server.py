"""`SitlVehicle`: the stub as an asyncio object, serving its MAVLink links around the model.

One `guidance.link.Link` per "serial port" (UDP listeners replying to whoever spoke last,
a TCP server, ...), each with its own stream schedule. Incoming messages advance the model
to the moment they arrive and are handed to the pure parts: `commands.run_command`,
`Autopilot` (modes, arming, origin, GUIDED setpoints) and `MissionProtocol`. A single tick
task advances the model, sends the streams that are due, records the true track and times
out stalled mission uploads. Everything here is the thin asyncio layer; the behaviour lives
in the modules it calls.

With `signing_key_file` every link signs what it sends and takes only frames signed with
the same key (`Link.enable_signing`, link id = the link's index). `reboot()` restarts the
autopilot as a power cycle would: silent for `reboot_s` of simulation time (nothing sent,
everything received ignored), then back with time_boot_ms from 0, only the configured
streams (the requested ones are forgotten), the initial mode and disarmed.

    async with SitlVehicle(SitlConfig(links=("udpin:127.0.0.1:0",))) as sim:
        url = sim.bound_addresses[0]          # the real port
        ...
        sim.state.pose, sim.track, sim.setpoints
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections import Counter, deque
from dataclasses import dataclass, replace
from types import TracebackType

from guidance.config.scenario import load_scenario
from guidance.link import Link, LinkClosedError, MavMessage, open_link, parse_link_url
from guidance.link import mavlink_dialect as m
from guidance.link.signing import read_key_file
from guidance.protocol.geodesy import GeoPoint
from sitl.ardusub_rules import AUTO, DATA_STREAMS, GPS_ENABLE_PARAM, mode_by_name
from sitl.autopilot import Autopilot, VehicleState
from sitl.badinput import BadInputLog
from sitl.clock import SimClock
from sitl.command_long import run_command
from sitl.config import SitlConfig, shifted_links
from sitl.guided import GuidedOptions, Setpoint
from sitl.mission_files import read_mission_file
from sitl.mission_server import MESSAGE_TYPES as MISSION_MESSAGES
from sitl.mission_server import MissionProtocol, Outgoing
from sitl.mission_store import MissionStore, waypoint_items
from sitl.parameters import STREAM_RATE_SUFFIXES, ParameterTable, stream_rate_param
from sitl.records import JsonLinesWriter, SetpointRecord, TrackSample
from sitl.status_messages import POSE_MESSAGES, MissionStatus, TelemetryBuilder
from sitl.streams import StreamSchedule
from sitl.vehicle import ModelOptions

log = logging.getLogger("sitl")

_RECORD_LIMIT = 200_000  # samples / setpoints kept in memory (hours at test rates)
_MAX_TICK_S = 0.1  # the tick task looks at the links at least this often (wall time)


@dataclass
class _Port:
    """One served link and its own message streams."""

    index: int
    link: Link
    streams: StreamSchedule
    bad_frames_seen: int = 0
    unknown_seen: int = 0


def _param_name(param_id: object) -> str:
    """A PARAM_* message's name field (pymavlink gives a str, NUL padding removed)."""
    return param_id.rstrip("\x00") if isinstance(param_id, str) else ""


def _bound_url(link: Link) -> str:
    """The link's URL with the port it actually got (when configured with port 0)."""
    address = parse_link_url(link.url)
    local = getattr(link.transport, "local_address", None)
    if address.scheme == "serial" or not local:
        return link.url
    host = f"[{local[0]}]" if ":" in local[0] else local[0]
    return f"{address.scheme}:{host}:{local[1]}"


def _addressed_to(msg: MavMessage, sysid: int, compid: int) -> bool:
    """Broadcasts and messages for this system (and component, where the message says)."""
    target_system = getattr(msg, "target_system", 0)
    if target_system not in (0, sysid):
        return False
    return getattr(msg, "target_component", 0) in (0, compid)


def vehicle_text(config: SitlConfig) -> str:
    """Which vehicle the stub flies, for its start-up line."""
    still = replace(config.model, current_n_m_s=0.0, current_e_m_s=0.0)
    whole = "whole-degree yaw rates" if config.ardusub_yaw_rate else "exact yaw rates"
    if still == ModelOptions.ardusub():
        return f"the identified ArduSub vehicle ({whole})"
    if still.ideal:
        return f"the ideal vehicle ({whole})"
    return f"a vehicle with its own dynamics ({whole})"


def _report_failure(task: asyncio.Task[None]) -> None:
    """A serving task that dies of a bug says so at once, not when it is collected."""
    if not task.cancelled() and task.exception() is not None:
        log.error("serving task failed", exc_info=task.exception())


class SitlVehicle:
    """An ArduSub-like vehicle on MAVLink links, simulated in process."""

    def __init__(self, config: SitlConfig | None = None) -> None:
        self.config = config = config if config is not None else SitlConfig()
        scenario = load_scenario(config.scenario) if config.scenario else None
        start = scenario.start if scenario is not None else config.start
        origin = scenario.origin if scenario is not None else config.origin
        self.clock = SimClock(config.speedup)
        self.autopilot = Autopilot(
            start,
            config.model,
            GuidedOptions(
                ardusub_yaw_rate=config.ardusub_yaw_rate,
                body_velocity_follows_heading=config.body_velocity == "follows_heading",
                heading_rate_rad_s=config.model.heading_rate_rad_s,
            ),
            origin if config.set_origin else None,
            mode_by_name(config.initial_mode),
            config.prearm_fail,
        )
        self._declared_origin = origin
        self.mission = MissionStore(config.mission_max_count)
        if config.mission_file:
            self.mission.replace(read_mission_file(config.mission_file).items)
        elif scenario is not None:
            self.mission.replace(waypoint_items(scenario.waypoints_m, origin))
        self.protocol = MissionProtocol(
            self.mission,
            home=self._home,
            mission_current=lambda: self._build(m.MAVLINK_MSG_ID_MISSION_CURRENT),
            upload_timeout_s=config.mission_upload_timeout_s,
            resend_s=config.mission_resend_s,
            request_int=config.mission_request_int,
        )
        self.telemetry = TelemetryBuilder(config.noise, config.firmware_version)
        self.parameters = ParameterTable(config.sysid)
        self.bad_input = BadInputLog(log)
        self.unhandled: Counter[str] = Counter()
        self._ports: list[_Port] = []
        self._tasks: list[asyncio.Task[None]] = []
        self._track: deque[TrackSample] = deque(maxlen=_RECORD_LIMIT)
        self._setpoints: deque[SetpointRecord] = deque(maxlen=_RECORD_LIMIT)
        self._track_log: JsonLinesWriter | None = None
        self._setpoint_log: JsonLinesWriter | None = None
        self._next_track_s = 0.0
        self._pose_paused = False
        self._down_until_s: float | None = None  # rebooting: silent until then (sim time)
        self.boots = 0
        self._mission_version = self.mission.version

    # -- public API -----------------------------------------------------------------------

    @property
    def bound_addresses(self) -> list[str]:
        """The served links' URLs with the ports they got, in configuration order."""
        return [_bound_url(port.link) for port in self._ports]

    @property
    def links(self) -> list[Link]:
        return [port.link for port in self._ports]

    @property
    def state(self) -> VehicleState:
        """The true state now (the model is advanced to the current simulation time)."""
        if self._ports:
            self.autopilot.advance_to(self.clock.now_s())
        return self.autopilot.state()

    @property
    def track(self) -> list[TrackSample]:
        """True-pose samples at `track_rate_hz` of simulation time, oldest first."""
        return list(self._track)

    @property
    def setpoints(self) -> list[SetpointRecord]:
        """Every SET_POSITION_TARGET_LOCAL_NED received, accepted or dropped."""
        return list(self._setpoints)

    def pause_pose_streams(self, paused: bool) -> None:
        """Hold back ATTITUDE, LOCAL_POSITION_NED and GLOBAL_POSITION_INT (heartbeats go on)."""
        self._pose_paused = paused
        log.info("pose streams %s", "paused" if paused else "resumed")

    def reboot(self) -> None:
        """Restart the autopilot (see the module doc); the vehicle stays where it is."""
        now_s = self.clock.now_s()
        self.autopilot.advance_to(now_s)
        self.autopilot.reboot()
        self._down_until_s = now_s + self.config.reboot_s
        log.info("rebooting: silent for %.1f s", self.config.reboot_s)

    def _boot(self, now_s: float) -> None:
        self._down_until_s = None
        self.boots += 1
        self.telemetry.reboot(now_s)
        for port in self._ports:
            port.streams = StreamSchedule()
            self._start_streams(port.streams, now_s)
        log.info("booted (boot %d): %s, disarmed", self.boots, self.autopilot.mode.name)

    @property
    def rebooting(self) -> bool:
        return self._down_until_s is not None

    async def start(self) -> None:
        config = self.config
        key = read_key_file(config.signing_key_file) if config.signing_key_file else None
        try:
            for index, url in enumerate(shifted_links(config.links, config.instance)):
                link = await open_link(url, config.sysid, config.compid)
                if key is not None:
                    link.enable_signing(key, link_id=index)
                self._ports.append(_Port(index, link, StreamSchedule()))
        except BaseException:
            self._close_links()
            raise
        self.clock.start()
        for port in self._ports:
            self._start_streams(port.streams)
        if config.track_log:
            self._track_log = JsonLinesWriter(config.track_log)
        if config.setpoint_log:
            self._setpoint_log = JsonLinesWriter(config.setpoint_log)
        self._tasks = [asyncio.create_task(self._receive(port)) for port in self._ports]
        self._tasks.append(asyncio.create_task(self._tick()))
        for task in self._tasks:
            task.add_done_callback(_report_failure)
        log.info(
            "sysid %d serving %s at speedup %g, %s, %s, mission of %d items%s",
            config.sysid,
            ", ".join(self.bound_addresses),
            config.speedup,
            vehicle_text(config),
            "EKF origin set" if self.autopilot.origin else "no EKF origin",
            self.mission.count - 1,
            ", signing" if key is not None else "",
        )

    async def stop(self) -> None:
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        self._tasks = []
        self._close_links()
        for writer in (self._track_log, self._setpoint_log):
            if writer is not None:
                writer.close()
        self._track_log = self._setpoint_log = None

    async def __aenter__(self) -> SitlVehicle:
        await self.start()
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        await self.stop()

    # -- plumbing -------------------------------------------------------------------------

    def _close_links(self) -> None:
        for port in self._ports:
            with contextlib.suppress(Exception):
                port.link.close()
        self._ports = []

    def _start_streams(self, streams: StreamSchedule, now_s: float = 0.0) -> None:
        config = self.config
        rates = {
            m.MAVLINK_MSG_ID_HEARTBEAT: config.heartbeat_hz,
            m.MAVLINK_MSG_ID_SYS_STATUS: config.sys_status_hz,
            m.MAVLINK_MSG_ID_MISSION_CURRENT: config.mission_current_hz,
        }
        if config.gcs_streams:
            rates.update(dict.fromkeys(POSE_MESSAGES, config.gcs_rate_hz))
        for message_id, rate_hz in rates.items():
            if rate_hz > 0.0:
                streams.set_interval(message_id, 1.0 / rate_hz, now_s)

    def _home(self) -> GeoPoint:
        home = self.autopilot.home
        return home if home is not None else GeoPoint(0.0, 0.0, 0.0)

    def _mission_status(self) -> MissionStatus:
        total = self.mission.count - 1
        in_auto = self.autopilot.mode is AUTO
        if total == 0:
            state = m.MISSION_STATE_NO_MISSION
        else:
            state = m.MISSION_STATE_ACTIVE if in_auto else m.MISSION_STATE_NOT_STARTED
        return MissionStatus(self.mission.current_seq, total, state, 1 if in_auto else 2)

    def _build(self, message_id: int) -> MavMessage | None:
        return self.telemetry.build(message_id, self.autopilot, self._mission_status())

    def _send(self, port: _Port, msg: MavMessage) -> None:
        with contextlib.suppress(LinkClosedError):
            port.link.send(msg)

    def _broadcast(self, msg: MavMessage | None) -> None:
        if msg is not None:
            for port in self._ports:
                self._send(port, msg)

    def _send_outgoing(self, outgoing: list[Outgoing]) -> None:
        for out in outgoing:
            if 0 <= out.link < len(self._ports):
                self._send(self._ports[out.link], out.message)

    def _count_link_noise(self, port: _Port) -> None:
        stats = port.link.stats
        if stats.rx_bad_frames > port.bad_frames_seen:
            new = stats.rx_bad_frames - port.bad_frames_seen
            self.bad_input.note("garbage", f"{new} bad frames on {port.link.url}", new)
            port.bad_frames_seen = stats.rx_bad_frames
        if stats.rx_unknown > port.unknown_seen:
            new = stats.rx_unknown - port.unknown_seen
            self.bad_input.note("unknown message", f"{new} unknown ids on {port.link.url}", new)
            port.unknown_seen = stats.rx_unknown

    # -- receiving ------------------------------------------------------------------------

    async def _receive(self, port: _Port) -> None:
        while True:
            try:
                msg = await port.link.recv()
            except LinkClosedError:
                log.info("link %s closed", port.link.url)
                return
            self._count_link_noise(port)
            if self.rebooting:
                continue  # a rebooting autopilot hears nothing
            try:
                self._handle(port, msg)
            except Exception as exc:  # a message this stub mishandles must not stop it
                log.debug("handling %s failed", msg.get_type(), exc_info=True)
                self.bad_input.note("malformed message", f"{msg.get_type()}: {exc}")

    def _handle(self, port: _Port, msg: MavMessage) -> None:
        config = self.config
        if not _addressed_to(msg, config.sysid, config.compid):
            return
        self.autopilot.advance_to(self.clock.now_s())
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._on_command(port, msg)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            self._on_setpoint(msg)
        elif kind == "SET_MODE":
            self._on_set_mode(msg)
        elif kind == "SET_GPS_GLOBAL_ORIGIN":
            self._on_set_origin(msg)
        elif kind == "PARAM_SET":
            self._on_param_set(msg)
        elif kind == "PARAM_REQUEST_LIST":
            for reply in self.parameters.all_messages():
                self._send(port, reply)
        elif kind == "PARAM_REQUEST_READ":
            self._on_param_read(port, msg)
        elif kind == "REQUEST_DATA_STREAM":
            self._on_request_data_stream(port, msg)
        elif kind in MISSION_MESSAGES:
            self._send_outgoing(self.protocol.handle(msg, port.index, self.clock.wall_s()))
            self._log_mission_change()
        else:
            self.unhandled[kind] += 1

    def _on_command(self, port: _Port, msg: MavMessage) -> None:
        if msg.get_type() == "COMMAND_LONG":
            params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                      msg.param7]  # fmt: skip
        else:
            params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z]
        params = [float(p) for p in params]
        before = (self.autopilot.mode, self.autopilot.armed)
        outcome = run_command(int(msg.command), params, self.autopilot, port.streams, self._build)
        if outcome.malformed:
            self.bad_input.note("malformed command", f"command {msg.command} params {params}")
        ack = m.MAVLink_command_ack_message(
            msg.command, outcome.result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        self._send(port, ack)
        for reply in outcome.replies:
            self._send(port, reply)
        self._log_state_change(before)

    def _log_state_change(self, before: tuple[object, bool]) -> None:
        ap = self.autopilot
        if before != (ap.mode, ap.armed):
            log.info("%s %s", ap.mode.name, "armed" if ap.armed else "disarmed")

    def _on_param_set(self, msg: MavMessage) -> None:
        """PARAM_SET as ArduPilot answers it (sitl/parameters.py): stored and confirmed on
        every link; an unknown name or a value that is not finite gets no answer. The GPS
        switch (`GPS_ENABLE_PARAM`) acts on the autopilot at once."""
        name = _param_name(msg.param_id)
        value = float(msg.param_value)
        index = self.parameters.set(name, value)
        if index is None:
            if math.isfinite(value):
                self.unhandled[f"PARAM_SET {name}"] += 1
            else:
                self.bad_input.note("malformed parameter", f"PARAM_SET {name} {value}")
            return
        if name == GPS_ENABLE_PARAM:
            enabled = self.parameters.value(name) != 0.0
            self.autopilot.set_gps(enabled)
            log.info("GPS %s", "on" if enabled else "off")
        self._broadcast(self.parameters.message(index))

    def _on_param_read(self, port: _Port, msg: MavMessage) -> None:
        index = self.parameters.find(_param_name(msg.param_id), int(msg.param_index))
        if index is not None:
            self._send(port, self.parameters.message(index))

    def _on_request_data_stream(self, port: _Port, msg: MavMessage) -> None:
        """REQUEST_DATA_STREAM as ArduSub handles it (`DATA_STREAMS`): every message of the
        group, on this link, at the rate asked (0 or start_stop 0: stopped), overriding
        what SET_MESSAGE_INTERVAL set, and the link's rate parameter set to match. Stream
        0 is every group; an unknown group or start_stop is ignored."""
        stream_id, start_stop = int(msg.req_stream_id), int(msg.start_stop)
        if start_stop not in (0, 1):
            return
        rate_hz = float(msg.req_message_rate) if start_stop == 1 else 0.0
        if stream_id == m.MAV_DATA_STREAM_ALL:
            groups = list(STREAM_RATE_SUFFIXES)
        else:
            groups = [stream_id] if stream_id in STREAM_RATE_SUFFIXES else []
        for group in groups:
            name = stream_rate_param(port.index, group)
            if name is not None:
                self.parameters.set(name, rate_hz)
            for message_id in DATA_STREAMS.get(group, ()):
                interval_s = 1.0 / rate_hz if rate_hz > 0.0 else None
                port.streams.set_interval(message_id, interval_s, self.autopilot.time_s)

    def _on_set_mode(self, msg: MavMessage) -> None:
        """Legacy SET_MODE: acted on, never acked (confirm through HEARTBEAT)."""
        if not msg.base_mode & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.bad_input.note("malformed command", f"SET_MODE base_mode {msg.base_mode}")
            return
        before = (self.autopilot.mode, self.autopilot.armed)
        self.autopilot.set_mode(int(msg.custom_mode))
        self._log_state_change(before)

    def _on_setpoint(self, msg: MavMessage) -> None:
        setpoint = Setpoint.from_message(msg)
        decision = self.autopilot.apply_setpoint(setpoint)
        if decision.reason.startswith("non-finite"):
            self.bad_input.note("malformed setpoint", decision.reason)
        record = SetpointRecord(
            t_s=self.autopilot.time_s,
            wall_s=time.time(),
            source_system=msg.get_srcSystem(),
            source_component=msg.get_srcComponent(),
            frame=setpoint.frame,
            type_mask=setpoint.type_mask,
            x=setpoint.x_m,
            y=setpoint.y_m,
            z=setpoint.z_m,
            vx=setpoint.vx_m_s,
            vy=setpoint.vy_m_s,
            vz=setpoint.vz_m_s,
            yaw=setpoint.yaw_rad,
            yaw_rate=setpoint.yaw_rate_rad_s,
            accepted=decision.accepted,
            reason=decision.reason,
        )
        self._setpoints.append(record)
        if self._setpoint_log is not None:
            self._setpoint_log.write(record)

    def _on_set_origin(self, msg: MavMessage) -> None:
        lat, lon, alt = msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3
        if not (abs(lat) <= 90.0 and abs(lon) <= 180.0 and math.isfinite(alt)):
            self.bad_input.note("malformed origin", f"SET_GPS_GLOBAL_ORIGIN {lat} {lon} {alt}")
            return
        if self.autopilot.set_origin(GeoPoint(lat, lon, alt)):
            log.info("EKF origin set to %.7f %.7f %.2f", lat, lon, alt)
            self._broadcast(self._build(m.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN))
            self._broadcast(self._build(m.MAVLINK_MSG_ID_HOME_POSITION))

    def _log_mission_change(self) -> None:
        if self.mission.version != self._mission_version:
            self._mission_version = self.mission.version
            log.info("new mission: %d items", self.mission.count - 1)

    # -- the tick -------------------------------------------------------------------------

    def _record_track(self) -> None:
        model = self.autopilot.model
        sample = TrackSample(
            model.time_s,
            model.pose.x_m,
            model.pose.y_m,
            model.pose.yaw_rad,
            model.surge_m_s,
            model.yaw_rate_rad_s,
            self.autopilot.mode.name,
            self.autopilot.armed,
            model.down_m,
        )
        self._track.append(sample)
        if self._track_log is not None:
            self._track_log.write(sample)

    async def _tick(self) -> None:
        period_s = 1.0 / self.config.track_rate_hz
        while True:
            now_s = self.clock.now_s()
            while self._next_track_s <= now_s:
                self.autopilot.advance_to(self._next_track_s)
                self._record_track()
                self._next_track_s += period_s
            self.autopilot.advance_to(now_s)
            if self._down_until_s is not None and now_s >= self._down_until_s:
                self._boot(now_s)
            for port in self._ports:
                self._count_link_noise(port)
                if self.rebooting:
                    continue
                for message_id in port.streams.due(now_s):
                    if self._pose_paused and message_id in POSE_MESSAGES:
                        continue
                    msg = self._build(message_id)
                    if msg is not None:
                        self._send(port, msg)
            wall_s = self.clock.wall_s()
            if self._down_until_s is not None:
                next_sim_s = min(self._next_track_s, self._down_until_s)
            else:
                self._send_outgoing(self.protocol.poll(wall_s))
                next_sim_s = min(
                    [self._next_track_s]
                    + [
                        due
                        for port in self._ports
                        if (due := port.streams.next_due_s()) is not None
                    ]
                )
            delay_s = min(_MAX_TICK_S, self.clock.wall_delay_s(next_sim_s - now_s))
            deadline = self.protocol.next_deadline_s()
            if deadline is not None:
                delay_s = min(delay_s, deadline - wall_s)
            await asyncio.sleep(max(0.0, delay_s))
