"""The setpoint stream: every command of the service as the SET_POSITION_TARGET_LOCAL_NED
ArduSub flies, sent and re-sent so that the stream never pauses longer than the minimum-rate
period, and told to telemetry.

A command with a moving target goes as a stopping target (`[autopilot] target_form =
"stopping"`: a point led along its velocity and a heading led by the yaw rate, which ArduSub
holds by itself when the stream stops) or as the point with its velocity and the yaw rate
(`"velocity"`); any other command as surge and yaw rate in the body frame, its yaw rate in
whole degrees per second when `whole_degree_yaw_rate` (docs/design.md sections 4.7-4.9).
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from dataclasses import replace

from guidance.config.settings import ServiceConfig
from guidance.control.values import ZERO_COMMAND, Command, TrackTarget
from guidance.link import MavMessage
from guidance.protocol import setpoints
from guidance.protocol.geodesy import NedPoint
from guidance.protocol.pose import PoseSample
from guidance.protocol.yaw_rate_quantizer import YawRateQuantizer
from guidance.service.reports import Counters, Reporter

RESEND_FRACTION = 0.9
"""Re-send a little before the period is up, so timer latency never stretches a gap past it."""
POSE_GRACE_PERIODS = 1.5
"""After a command, the re-send waits at least this many pose periods: while poses come, each
one brings the next command and no re-send doubles it (at `pose_rate_hz` equal to
`setpoint_rate_hz` the re-send would otherwise fire just before every pose)."""
FLYING_REASONS = ("track", "resend")
"""The reasons of the commands that fly the mission (every other one stops the vehicle)."""


class SetpointStream:
    """Sends the service's commands; `on_due` is called when a re-send is due."""

    def __init__(
        self,
        config: ServiceConfig,
        counters: Counters,
        reporter: Reporter,
        *,
        send: Callable[[MavMessage], bool],
        target: Callable[[], tuple[int, int] | None],
        time_boot_ms: Callable[[], int],
        on_due: Callable[[], None],
        guarded: Callable[[str, Callable[[], None]], None],
    ) -> None:
        self._autopilot = config.autopilot
        self._end_action = config.mission.end_action
        self._period_s = 1.0 / config.loop.setpoint_rate_hz
        self._first_resend_s = max(
            RESEND_FRACTION * self._period_s, POSE_GRACE_PERIODS / config.autopilot.pose_rate_hz
        )
        self._counters = counters
        self._reporter = reporter
        self._send = send
        self._target = target
        self._time_boot_ms = time_boot_ms
        self._on_due = on_due
        self._guarded = guarded
        # ArduSub flies yaw rates in whole deg/s: carry the truncated remainder forward.
        self._quantizer = (
            YawRateQuantizer(1.0 / config.autopilot.pose_rate_hz, config.limits.yaw_rate_max_rad_s)
            if config.autopilot.whole_degree_yaw_rate
            else None
        )
        self.last_command = ZERO_COMMAND
        self._resend_timer: asyncio.TimerHandle | None = None

    def restart(self) -> None:
        """Tracking starts again: nothing carried over from an earlier flight."""
        if self._quantizer is not None:
            self._quantizer.reset()

    def command(
        self,
        command: Command,
        reason: str,
        pose: PoseSample | None,
        vz_m_s: float = 0.0,
        down_m: float = 0.0,
    ) -> None:
        """Send `command` for `reason` (`FLYING_REASONS`, or why the vehicle is stopped),
        computed on `pose`; `vz_m_s` and `down_m` are the vertical speed and the depth
        target of a flying command."""
        assert math.isfinite(command.surge_m_s) and math.isfinite(command.yaw_rate_rad_s)
        self.last_command = command
        flying = reason in FLYING_REASONS
        wire, vz_m_s = command, vz_m_s if flying else 0.0
        tracking_target = flying and command.target is not None
        stopping = self._autopilot.target_form == "stopping" and pose is not None
        # A stopping target carries a heading, not a rate: nothing for ArduSub to truncate.
        rate_on_wire = not (tracking_target and stopping)
        if self._quantizer is not None:
            if flying and rate_on_wire and pose is not None:
                yaw_rate = self._quantizer.quantize(command.yaw_rate_rad_s, pose.t_s)
                wire = replace(command, yaw_rate_rad_s=yaw_rate)
            else:
                self._quantizer.reset()
        if not tracking_target:
            type_mask = setpoints.TYPE_MASK_SURGE_YAW_RATE
        elif stopping:
            type_mask = setpoints.TYPE_MASK_POSITION_HEADING
        else:
            type_mask = setpoints.TYPE_MASK_HOLD
        target = self._target()
        if target is not None:
            message = self._setpoint(target, wire, pose, vz_m_s, down_m, tracking_target, stopping)
            if self._send(message):
                self._counters.setpoints_sent += 1
        self._sent(reason, command, type_mask, pose)

    def _setpoint(
        self,
        target: tuple[int, int],
        wire: Command,
        pose: PoseSample | None,
        vz_m_s: float,
        down_m: float,
        tracking_target: bool,
        stopping: bool,
    ) -> MavMessage:
        """The SET_POSITION_TARGET_LOCAL_NED for a command: a moving position target when
        the controller gives one (`[autopilot] target_form`: led and stopping, or with its
        velocity and the yaw rate), else surge and yaw rate in the body frame."""
        time_boot_ms = self._time_boot_ms()
        if tracking_target and wire.target is not None:
            if stopping and pose is not None:
                stop = setpoints.stopping_target(
                    wire.target,
                    pose.pose.yaw_rad,
                    wire.yaw_rate_rad_s,
                    self._autopilot.target_lead_s,
                    self._autopilot.yaw_lead_s,
                )
                return setpoints.stopping_setpoint(time_boot_ms, target, stop, down_m)
            return setpoints.track_setpoint(
                time_boot_ms, target, wire.target, wire.yaw_rate_rad_s, down_m, vz_m_s
            )
        return setpoints.surge_yaw_rate_setpoint(time_boot_ms, target, wire, vz_m_s)

    def stop_at(self, pose: PoseSample) -> None:
        """The last setpoint before the service stops: hold where the vehicle is, on its
        heading led by the last yaw rate as a stopping target leads it (a vehicle mid-turn
        ends the turn as after a lost stream). Zero velocity alone would let ArduSub coast
        on for metres."""
        target = self._target()
        if target is None:
            self.command(ZERO_COMMAND, "shutdown", pose)
            return
        here = TrackTarget(pose.pose.x_m, pose.pose.y_m, 0.0, 0.0)
        stop = setpoints.stopping_target(
            here, pose.pose.yaw_rad, self.last_command.yaw_rate_rad_s, 0.0,
            self._autopilot.yaw_lead_s,
        )  # fmt: skip
        self.last_command = ZERO_COMMAND
        if self._send(setpoints.stopping_setpoint(self._time_boot_ms(), target, stop, pose.down_m)):
            self._counters.setpoints_sent += 1
        self._sent("shutdown", ZERO_COMMAND, setpoints.TYPE_MASK_POSITION_HEADING, pose)

    def hold(self, point: NedPoint | None, pose: PoseSample | None) -> None:
        """The mission is done: hold at `point` (`[mission] end_action = "hold"`), or zero."""
        target = self._target()
        if self._end_action == "zero" or point is None or target is None:
            self.command(ZERO_COMMAND, "done", pose)
            return
        self.last_command = ZERO_COMMAND
        message = setpoints.hold_setpoint(
            self._time_boot_ms(), target, point.north_m, point.east_m, point.down_m
        )
        if self._send(message):
            self._counters.setpoints_sent += 1
        self._sent("hold", ZERO_COMMAND, setpoints.TYPE_MASK_HOLD, pose)

    def _sent(self, reason: str, command: Command, type_mask: int, pose: PoseSample | None) -> None:
        self._arm_resend_timer(
            RESEND_FRACTION * self._period_s if reason == "resend" else self._first_resend_s
        )
        self._reporter.setpoint(pose.t_s if pose else None, command, type_mask, reason)

    def _arm_resend_timer(self, delay_s: float) -> None:
        if self._resend_timer is not None:
            self._resend_timer.cancel()
        loop = asyncio.get_running_loop()
        self._resend_timer = loop.call_at(loop.time() + delay_s, self._guarded, "resend", self._due)

    def _due(self) -> None:
        self._resend_timer = None
        self._on_due()

    def cancel(self) -> None:
        """No more re-sends (until the next command)."""
        if self._resend_timer is not None:
            self._resend_timer.cancel()
            self._resend_timer = None
