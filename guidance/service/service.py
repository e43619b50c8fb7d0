"""The guidance service: mission and pose in over MAVLink, surge / yaw-rate setpoints out.

`GuidanceService` is composed of parts with one job each: the autopilot connection (the
link, the lock onto the autopilot, heartbeats, stream requests), the mission source
(download, change watching, acceptance), the flight along the mission (path, depth,
completion, hold point), the setpoint stream (encoding, sending, re-sending) and the
reports (counters, telemetry). The service itself holds the engagement state machine and
runs the controller: a new setpoint is computed on every new LOCAL_POSITION_NED, in the link
task (event-driven, so the pose-to-setpoint latency is one controller step). Faults (a
stale or absurd pose, the autopilot's own word on its position, a lost autopilot) command
zero surge and zero yaw rate at once.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections.abc import Callable
from dataclasses import asdict
from typing import ClassVar

from guidance.config.settings import ServiceConfig
from guidance.control.base import Controller
from guidance.control.depth import VerticalSpeedLaw
from guidance.control.factory import make_controller
from guidance.control.values import ZERO_COMMAND, Command
from guidance.link import MavMessage
from guidance.protocol import vocabulary
from guidance.protocol.geodesy import GeoPoint
from guidance.protocol.mission import Mission
from guidance.protocol.navigation import NavigationHealth
from guidance.protocol.pose import PoseAssembler, PoseProblem, PoseRejected, PoseSample
from guidance.service.connection import REQUEST_RETRY_S, STREAM_STALE_S, AutopilotConnection
from guidance.service.engagement import ENGAGED_STATES, Inputs, State, next_state
from guidance.service.flight import Flight
from guidance.service.hang_switch import HangSwitch
from guidance.service.mission_source import MissionSource
from guidance.service.pose_rate import STUBBORN_RETRY_S, PoseRateWatch, ShortRate
from guidance.service.reports import Counters, Reporter, final_line, mission_payload, state_payload
from guidance.service.sdnotify import Notifier, WatchdogPolicy, feed_watchdog
from guidance.service.setpoint_stream import SetpointStream
from guidance.telemetry.publisher import Telemetry

log = logging.getLogger("guidance.service")

SUPERVISE_PERIOD_S = 0.1
"""How often the service looks at the autopilot's presence, the streams and the watchdog."""
STUCK_S = 1.0
"""A reader that has been handling one message this long is stuck (the watchdog stops)."""


class GuidanceService:
    """The daemon. `await run(stop)` flies until `stop` is set, then commands zero and exits."""

    def __init__(
        self,
        config: ServiceConfig,
        telemetry: Telemetry | None = None,
        notifier: Notifier | None = None,
        clock: Callable[[], float] = time.monotonic,
        hang: HangSwitch | None = None,
    ) -> None:
        self.config = config
        self.clock = clock
        self.counters = Counters()
        self.reports = Reporter(telemetry)
        self.notifier = notifier if notifier is not None else Notifier.from_environment()
        self.watchdog = WatchdogPolicy(self.notifier.watchdog_interval_s())
        self.state = State.WAITING_FOR_AUTOPILOT
        self.fault_reason = ""
        self.last_fault: str | None = None  # why the service last entered `fault`
        # Why it stopped: set by whoever sets the stop event (a signal's name), or a crash.
        self.stop_reason = "stop requested"
        self.crashed = False
        self._stop: asyncio.Event | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self.controller: Controller = make_controller(
            config.controller.name,
            config.controller.gains,
            config.limits,
            config.controller.extended,
        )
        self.connection = AutopilotConnection(
            config.autopilot,
            self.counters,
            self.reports,
            clock,
            on_found=self._on_autopilot_found,
            on_message=self._on_message,
            on_lost=self._on_link_lost,
            hang=hang,
        )
        self.missions = MissionSource(
            config.mission,
            1 if config.controller.start == "vehicle" else 2,
            self.counters,
            self.reports,
            client=lambda: self.connection.mission_client,
            on_mission=self._on_mission,
            on_cleared=self._on_mission_cleared,
        )
        self.flight = Flight(config.controller, config.mission, config.depth)
        self.stream = SetpointStream(
            config,
            self.counters,
            self.reports,
            send=self.connection.send,
            target=lambda: self.connection.target,
            time_boot_ms=self.connection.time_boot_ms,
            on_due=self._resend,
            guarded=self._guarded,
        )
        self._depth_law = VerticalSpeedLaw(config.depth)
        self._vz_m_s = 0.0
        self._target_down_m = 0.0
        # The autopilot's mode and arming, and whether the pilot has engaged: a vehicle
        # found armed in GUIDED (the service restarted under it) is not flown until it has
        # been out of it once.
        self.mode: int | None = None
        self.armed = False
        self._engage_allowed = False
        # Pose, and the autopilot's own word on its position (EKF_STATUS_REPORT,
        # GPS_RAW_INT) with the problem last reported of it (a change is told once).
        self._assembler = PoseAssembler(config.loop.max_pose_range_m)
        self.last_pose: PoseSample | None = None
        self._last_pose_s = -math.inf
        self._pose_rate = PoseRateWatch(config.autopilot.pose_rate_hz)
        self._pose_rate_said: set[bool] = set()  # ShortRate.stubborn values logged
        self._pose_ok = False
        self._pose_timer: asyncio.TimerHandle | None = None
        self.navigation = NavigationHealth()
        self._navigation_problem: str | None = None

    @property
    def mission(self) -> Mission | None:
        """The mission in force."""
        return self.flight.mission

    @property
    def origin(self) -> GeoPoint | None:
        """The autopilot's EKF origin, once it has said it."""
        return self.missions.origin

    # ------------------------------------------------------------------ life cycle

    async def run(self, stop: asyncio.Event) -> None:
        """Fly until `stop` is set (or a task or timer of the service raises: `crashed`);
        then send zero setpoints, close everything and log the final line."""
        log.info(
            "starting: controller %s (%s), U %.2f m/s, link %s",
            self.config.controller.name,
            self.config.controller.preset,
            self.config.controller.speed_m_s,
            self.config.autopilot.link,
        )
        self.reports.event("state", f"service started, {self.state}", state=str(self.state))
        self._stop = stop
        self._tasks = [
            asyncio.create_task(self.connection.run(), name="link"),
            asyncio.create_task(self._supervise_task(), name="supervise"),
            asyncio.create_task(self.connection.heartbeat_task(), name="heartbeat"),
            asyncio.create_task(self.missions.run(), name="mission"),
            asyncio.create_task(self._watchdog_task(), name="watchdog"),
            asyncio.create_task(self.reports.open_telemetry(), name="telemetry"),
        ]
        for task in self._tasks:
            task.add_done_callback(self._on_task_done)
        self.notifier.ready()
        self.notifier.status(str(self.state))
        try:
            await stop.wait()
        finally:
            await self._shutdown()

    async def _shutdown(self) -> None:
        self.notifier.stopping()
        was_engaged = self.state in ENGAGED_STATES or self.mode == vocabulary.MODE_GUIDED
        self._cancel_timers()
        if was_engaged:
            try:
                for _ in range(3):
                    self._send_stop()
            except Exception as exc:  # still close everything and say why it stopped
                self._crash("shutdown", exc)
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        self.reports.event("state", "service stopped", state="stopped", reason=self.stop_reason)
        self.connection.count_link_noise()
        counters = asdict(self.counters)
        self.reports.event("counters", "what the service saw and did", **counters)
        # The last state sample says why it stopped and what it did, as the last log line.
        last = self.stream.last_command
        self.reports.last_state(
            {
                **self._state_payload(self.last_pose),
                "state": "stopped",
                "fault": None,
                "surge_m_s": last.surge_m_s,  # what was left on the wire
                "yaw_rate_rad_s": last.yaw_rate_rad_s,
                "stop_reason": self.stop_reason,
                "last_fault": self.last_fault,
                "counters": counters,
            }
        )
        self.connection.close()
        await self.reports.close()
        self.notifier.close()
        level = logging.ERROR if self.crashed else logging.INFO
        log.log(
            level, "%s", final_line(self.stop_reason, self.counters, self.last_fault, was_engaged)
        )

    def _on_task_done(self, task: asyncio.Task[None]) -> None:
        if not task.cancelled() and task.exception() is not None:
            self._crash(f"the {task.get_name()} task", task.exception())

    def _guarded(self, where: str, callback: Callable[[], None]) -> None:
        """Run a timer's callback; an exception in it stops the service as a crash."""
        try:
            callback()
        except Exception as exc:
            self._crash(where, exc)

    def _crash(self, where: str, exc: BaseException | None) -> None:
        """A bug: log it with its traceback and stop (zero is commanded on the way out)."""
        log.error("crash in %s: %r; stopping", where, exc, exc_info=exc)
        if not self.crashed:
            self.crashed = True
            self.stop_reason = f"crash in {where}: {type(exc).__name__}: {exc}"
        if self._stop is not None:
            self._stop.set()

    def request_mission_download(self) -> None:
        """Re-download the mission (SIGHUP)."""
        log.info("mission download requested")
        self.missions.download()

    # ------------------------------------------------------------------ the autopilot

    def _on_autopilot_found(self, heartbeat: MavMessage) -> None:
        assert self.connection.target is not None
        self._on_heartbeat(heartbeat)
        self._request_streams()
        self.missions.watch(self.connection.target)

    def _on_link_lost(self) -> None:
        self._pose_ok = False
        self.fault_reason = "link lost, no pose since"
        self._update_state()

    def _request_streams(self) -> None:
        self.connection.request_streams(
            self.config.autopilot.pose_rate_hz, origin_known=self.origin is not None
        )
        self._pose_rate.requested(self.clock())

    def _on_short_pose_rate(self, short: ShortRate) -> None:
        """Poses fell short of the asked rate (someone else on the link reset the streams,
        docs/design.md section 4.3): ask again, and say so the first time, and the first
        time asking again does not help."""
        self.counters.stream_rate_resets += 1
        said = f"poses arrive at {short.measured_hz:.1f} Hz, asked {short.asked_hz:g} Hz"
        if short.stubborn not in self._pose_rate_said:
            self._pose_rate_said.add(short.stubborn)
            if short.stubborn:
                message = f"{said} after asking again: asking every {STUBBORN_RETRY_S:g} s"
            else:
                message = f"{said} (another client on the link reset the streams?): asked again"
            log.warning("%s (counted as stream_rate_resets)", message)
            self.reports.event("streams", message, measured_hz=short.measured_hz)
        else:
            log.debug("%s: asking again", said)
        self._request_streams()

    def _on_message(self, msg: MavMessage) -> None:
        kind = msg.get_type()
        handler = self._handlers.get(kind)
        if handler is not None:
            handler(self, msg)
        elif kind.startswith("MISSION_"):
            self.missions.observe(msg)

    def _on_heartbeat(self, msg: MavMessage) -> None:
        mode, armed = int(msg.custom_mode), vocabulary.is_armed(msg)
        if (mode, armed) != (self.mode, self.armed):
            log.info("autopilot mode %d, %s", mode, "armed" if armed else "disarmed")
            engaged = mode == vocabulary.MODE_GUIDED and armed
            if engaged and self.mode is None:
                message = (
                    "the vehicle is already armed in GUIDED: nothing is sent until the pilot "
                    "engages again (another mode for 2 s and back to GUIDED, or disarm and arm)"
                )
                log.warning("%s", message)
                self.reports.event("engagement", message)
            self._engage_allowed = self._engage_allowed or not engaged
            self.mode, self.armed = mode, armed
        self._update_state()

    def _on_origin(self, msg: MavMessage) -> None:
        self.missions.set_origin(
            GeoPoint(msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
        )

    def _on_attitude(self, msg: MavMessage) -> None:
        problem = self._assembler.attitude(msg.time_boot_ms, msg.yaw, msg.yawspeed)
        if problem is not None:
            self._on_pose_problem(problem)

    def _on_local_position(self, msg: MavMessage) -> None:
        arrived_s = self.clock()
        self._pose_rate.pose(arrived_s)
        result = self._assembler.position(msg.time_boot_ms, msg.x, msg.y, msg.z)
        if isinstance(result, PoseRejected):
            self._on_pose_problem(result)
        else:
            self._on_pose(result, arrived_s)

    def _on_ekf_status(self, msg: MavMessage) -> None:
        self.navigation.on_ekf_status(int(msg.flags))
        self._on_navigation()

    def _on_gps_raw(self, msg: MavMessage) -> None:
        self.navigation.on_gps_fix(int(msg.fix_type))
        self._on_navigation()

    def _on_navigation(self) -> None:
        """The autopilot's own word on its position: a problem is a fault (zero commanded)
        until it clears, whatever the poses say."""
        problem = self.navigation.problem
        if problem == self._navigation_problem:
            return
        self._navigation_problem = problem
        if problem is not None:
            log.warning("navigation: %s", problem)
            self.reports.event("navigation", problem, ok=False)
            self.fault_reason = problem
        else:
            log.info("navigation: the autopilot's position is good again")
            self.reports.event("navigation", "the autopilot's position is good again", ok=True)
        self._update_state()

    _handlers: ClassVar[dict[str, Callable[[GuidanceService, MavMessage], None]]] = {
        "HEARTBEAT": _on_heartbeat,
        "GPS_GLOBAL_ORIGIN": _on_origin,
        "ATTITUDE": _on_attitude,
        "LOCAL_POSITION_NED": _on_local_position,
        "EKF_STATUS_REPORT": _on_ekf_status,
        "GPS_RAW_INT": _on_gps_raw,
    }

    # ------------------------------------------------------------------ pose and control

    def _on_pose_problem(self, problem: PoseRejected) -> None:
        if problem.problem is PoseProblem.STALE_ORDER or problem.problem is PoseProblem.NO_ATTITUDE:
            return
        if problem.problem is PoseProblem.REBOOT:
            self._on_reboot(problem.detail)
            return
        self.counters.poses_rejected += 1
        if problem.problem is PoseProblem.TIME_JUMP:
            log.warning("pose time jumped %s: dropped until confirmed", problem.detail)
            return
        self._pose_fault(f"{problem.problem.value}: {problem.detail}")

    def _pose_fault(self, reason: str) -> None:
        self._pose_ok = False
        self.fault_reason = reason
        self._update_state()

    def _on_reboot(self, detail: str) -> None:
        self.counters.reboots += 1
        log.warning("autopilot restarted (%s): re-requesting streams and mission", detail)
        self.reports.event("fault", "autopilot restarted", detail=detail)
        self._assembler.reset()
        self.navigation.reset()
        self._navigation_problem = None
        self._pose_ok = False
        self.fault_reason = "autopilot restarted"
        self.missions.set_origin(None)
        self._update_state()
        if self.connection.target is not None:
            self._request_streams()
        self.missions.download()

    def _on_pose(self, sample: PoseSample, arrived_s: float) -> None:
        self.counters.poses_used += 1
        self.last_pose = sample
        self._last_pose_s = arrived_s
        self._pose_ok = True
        self._arm_pose_timer()
        was_tracking = self.state is State.TRACKING
        self._update_state()  # entering TRACKING sends the initial command itself
        if was_tracking and self.state is State.TRACKING:
            self._control_step(sample)
        elif self.state is State.DONE:
            self.flight.hold_here_if_unset(sample.down_m)
        self._publish_state(sample)

    def _control_step(self, sample: PoseSample) -> None:
        # The controller saturates and rate-limits its commands itself (config [limits]).
        command = self.controller.step(sample.pose, sample.t_s)
        profile = self.flight.depth_profile
        if profile is not None:
            # The depth of the point the vehicle is sent to: the moving position target of
            # a fully actuated vehicle, else the reference point.
            snapshot = self.controller.snapshot()
            x_m, y_m = snapshot["reference_x_m"], snapshot["reference_y_m"]
            if command.target is not None:
                x_m, y_m = command.target.north_m, command.target.east_m
            target_down_m = profile.target_down_m(int(snapshot["leg"]), x_m, y_m)
            self._vz_m_s = self._depth_law.step(target_down_m, sample.down_m, sample.t_s)
            self._target_down_m = target_down_m
        else:
            self._target_down_m = sample.down_m
        self._send_command(command, "track")
        self._check_done(sample)

    def _check_done(self, sample: PoseSample) -> None:
        done = self.flight.check_done(
            sample.t_s,
            (sample.pose.x_m, sample.pose.y_m),
            sample.down_m,
            self.controller.path.last_waypoint_m,
            self.controller.reference_finished,
        )
        if done is None:
            return
        log.info("mission done (%s): %.3f m from the last waypoint", done.how, done.distance_m)
        self.reports.event(
            "mission_done", f"mission done ({done.how})", final_error_m=done.distance_m
        )
        self._update_state()

    def _begin_tracking(self, sample: PoseSample, previous: State) -> bool:
        """Start the controller from the vehicle's pose; False when nothing is left to fly."""
        vehicle = (sample.pose.x_m, sample.pose.y_m)
        resumed = previous is not State.READY or self.flight.started
        path = self.flight.path_from(vehicle, resumed, sample.down_m)
        if path is None:
            self.flight.complete = True
            return False
        self.controller.start(path, sample.pose, sample.t_s)
        self._depth_law.reset()
        self._vz_m_s = 0.0
        self.stream.restart()
        self.flight.restart_done_check()
        return True

    def _on_mission(self, mission: Mission) -> None:
        replacing = self.flight.mission is not None
        self.flight.load(mission)
        for note in mission.skipped:
            log.warning("mission item not flown: %s", note)
        for note in mission.notes:
            log.info("mission: %s", note)
        log.info(
            "%s mission: %d waypoints, %d items (%d skipped)",
            "new" if replacing else "loaded",
            len(mission.waypoints_m),
            mission.item_count,
            len(mission.skipped),
        )
        if self.origin is not None:
            self.reports.mission(
                mission_payload(mission, self.origin, self.config.controller.speed_m_s)
            )
        if self.state is State.TRACKING and self.last_pose is not None:
            # Continue from where the reference is, so the bio-inspired layers see no jump
            # in their input and the commands stay continuous.
            snapshot = self.controller.snapshot()
            here = (snapshot["reference_x_m"], snapshot["reference_y_m"])
            path = self.flight.path_from(here, resumed=True, down_m=self.last_pose.down_m)
            if path is not None:
                self.controller.replace_path(path, self.last_pose.t_s)
                self.flight.restart_done_check()
        self._update_state()

    def _on_mission_cleared(self) -> None:
        self.flight.load(None)
        self._update_state()

    # ------------------------------------------------------------------ state machine

    def _inputs(self) -> Inputs:
        return Inputs(
            autopilot_present=self.connection.present(self.clock()),
            mission_ready=self.flight.mission is not None and self.origin is not None,
            guided_and_armed=self._engage_allowed
            and self.mode == vocabulary.MODE_GUIDED
            and self.armed,
            pose_ok=self._pose_ok
            and self.last_pose is not None
            and self.navigation.problem is None,
            mission_complete=self.flight.complete,
        )

    def _update_state(self) -> None:
        previous = self.state
        inputs = self._inputs()
        new = next_state(previous, inputs)
        engaged = previous in ENGAGED_STATES and inputs.guided_and_armed
        if new is State.WAITING_FOR_MISSION and engaged:
            # Still engaged, but the mission or its frame is gone (cleared by a ground
            # station; the autopilot restarted and the EKF origin is being learnt again):
            # zero until it is back, as in a fault, or the last command would stay in force.
            if self.origin is None:
                self.fault_reason = "EKF origin lost (autopilot restarted): waiting for it"
            else:
                self.fault_reason = f"{self.missions.missing}: commanding zero"
            new = State.FAULT
        if new is State.TRACKING and previous is not State.TRACKING:
            assert self.last_pose is not None
            if not self._begin_tracking(self.last_pose, previous):
                new = next_state(previous, self._inputs())
        if new is previous:
            return
        if previous is State.TRACKING:
            leg = self.controller.snapshot().get("leg", 0.0)
            self.flight.record_progress(leg, self.controller.reference_finished)
        self.state = new
        reason = self.fault_reason if new is State.FAULT else ""
        if new is State.WAITING_FOR_MISSION and self.connection.target is not None:
            reason = self.missions.missing if self.flight.mission is None else "no EKF origin yet"
        if new is State.FAULT:
            self.counters.faults += 1
            self.last_fault = reason
        log.info("state %s -> %s%s", previous, new, f" ({reason})" if reason else "")
        self.reports.event(
            "state", f"{previous} -> {new}", state=str(new), previous=str(previous), reason=reason
        )
        self.notifier.status(f"{new}{': ' + reason if reason else ''}")
        if new is State.TRACKING:
            assert self.last_pose is not None
            self._control_step(self.last_pose)  # at the start time: the initial command
        elif new is State.FAULT:
            self._send_command(ZERO_COMMAND, "fault")
        elif new is State.DONE:
            if self.last_pose is not None:
                self.flight.hold_here_if_unset(self.last_pose.down_m)
            self.stream.hold(self.flight.hold_point, self.last_pose)
        else:
            self.stream.cancel()

    # ------------------------------------------------------------------ sending

    def _send_command(self, command: Command, reason: str) -> None:
        """Send `command`; the stream uses the vertical speed only for a flying command."""
        self.stream.command(command, reason, self.last_pose, self._vz_m_s, self._target_down_m)

    def _send_stop(self) -> None:
        """The last setpoint before the service stops: the hold after a mission done, a
        stop where the vehicle is with a sane pose, else zero surge and yaw rate."""
        sample = self.last_pose
        if self.state is State.DONE and self.flight.hold_point is not None:
            self.stream.hold(self.flight.hold_point, sample)
        elif not self._pose_ok or sample is None:
            self.stream.command(ZERO_COMMAND, "shutdown", sample)
        else:
            self.stream.stop_at(sample)

    def _resend(self) -> None:
        if self.state is State.TRACKING:
            self._send_command(self.stream.last_command, "resend")
        elif self.state is State.FAULT:
            self._send_command(ZERO_COMMAND, "fault")
        elif self.state is State.DONE:
            self.stream.hold(self.flight.hold_point, self.last_pose)

    def _arm_pose_timer(self) -> None:
        if self._pose_timer is not None:
            self._pose_timer.cancel()
        loop = asyncio.get_running_loop()
        self._pose_timer = loop.call_at(
            loop.time() + self.config.loop.pose_timeout_s,
            self._guarded,
            "pose timeout",
            self._pose_timeout,
        )

    def _pose_timeout(self) -> None:
        self._pose_timer = None
        self._pose_fault(f"no pose for {self.config.loop.pose_timeout_s:.2f} s")

    def _cancel_timers(self) -> None:
        self.stream.cancel()
        if self._pose_timer is not None:
            self._pose_timer.cancel()
            self._pose_timer = None

    # ------------------------------------------------------------------ periodic work

    async def _supervise_task(self) -> None:
        """Autopilot presence, stream re-requests, engagement requests, idle telemetry."""
        connection = self.connection
        while True:
            await asyncio.sleep(SUPERVISE_PERIOD_S)
            now = self.clock()
            busy_since = connection.reader_busy_since_s
            if busy_since is None or now - busy_since < STUCK_S:
                self.watchdog.loop_alive(now)  # the reader is waiting or working, not stuck
            self._update_state()
            if self.state not in ENGAGED_STATES:
                self._publish_state(self.last_pose)  # engaged: published on every pose
            connection.report_noise(now)
            self.reports.flush_setpoints()
            if connection.target is None or connection.link is None:
                continue
            streams_stale = now - self._last_pose_s > STREAM_STALE_S or self.origin is None
            if streams_stale and now - connection.last_request_s > REQUEST_RETRY_S:
                self._request_streams()
            elif (short := self._pose_rate.check(now)) is not None:
                self._on_short_pose_rate(short)
            if self.config.autopilot.engage and self.state is State.READY:
                connection.request_engagement(now, self.mode, self.armed)

    async def _watchdog_task(self) -> None:
        """WATCHDOG=1 while the control loop is healthy (systemd restarts a hung one)."""
        interval_s = self.notifier.watchdog_interval_s()
        if interval_s is not None:
            await feed_watchdog(self.notifier, self.watchdog, interval_s, self.clock)

    # ------------------------------------------------------------------ telemetry

    def _publish_state(self, sample: PoseSample | None) -> None:
        self.reports.state(lambda: self._state_payload(sample), self.clock())

    def _state_payload(self, sample: PoseSample | None) -> dict[str, object]:
        return state_payload(
            self.state, sample, self.controller, self.stream.last_command, self.fault_reason
        )
