"""COMMAND_LONG / COMMAND_INT as ArduSub answers them (results as in ArduPilot's GCS code).

- MAV_CMD_DO_SET_MODE (176): param1 must carry MAV_MODE_FLAG_CUSTOM_MODE_ENABLED (else
  DENIED), param2 is the mode; refusals (unknown mode, no EKF origin) are FAILED.
- MAV_CMD_COMPONENT_ARM_DISARM (400): param1 1 arms (param2 2989 skips the checks), 0
  disarms; anything else is UNSUPPORTED.
- MAV_CMD_SET_MESSAGE_INTERVAL (511): param1 message id, param2 interval in us; -1 stops,
  0 selects the default rate, below 1 ms means 1 ms, above 60 s means 60 s. A message the
  stub cannot send is FAILED. MAV_CMD_GET_MESSAGE_INTERVAL (510) answers MESSAGE_INTERVAL.
- MAV_CMD_REQUEST_MESSAGE (512): any message the stub can send; ACCEPTED even when there
  is nothing to send yet (no origin: no GPS_GLOBAL_ORIGIN follows), as ArduPilot does.
- MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES (520): AUTOPILOT_VERSION.
- MAV_CMD_GET_HOME_POSITION (410): HOME_POSITION, or FAILED while home is not set (ArduPilot
  sends the HOME_POSITION just before its ACCEPTED; here it follows the ack).
- Every other command: UNSUPPORTED. A used parameter that is not finite: DENIED, and the
  command counts as malformed.

Pure: returns the result and the messages to send after the COMMAND_ACK.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from guidance.link import MavMessage
from guidance.link import mavlink_dialect as m
from sitl.ardusub_rules import ARM_FORCE_MAGIC
from sitl.autopilot import Autopilot
from sitl.status_messages import DEFAULT_INTERVAL_S
from sitl.streams import StreamSchedule

MIN_INTERVAL_S = 0.001
MAX_INTERVAL_S = 60.0


@dataclass(frozen=True, slots=True)
class CommandResult:
    result: int  # MAV_RESULT for the COMMAND_ACK
    replies: tuple[MavMessage, ...] = ()  # sent after the ack
    malformed: bool = False


_DENIED = CommandResult(int(m.MAV_RESULT_DENIED), malformed=True)
_FAILED = CommandResult(int(m.MAV_RESULT_FAILED))
_ACCEPTED = CommandResult(int(m.MAV_RESULT_ACCEPTED))


def _message_id(value: float) -> int | None:
    """A message id given as a float parameter, or None if it is not a whole number."""
    if not math.isfinite(value) or value != math.floor(value) or not 0 <= value < 2**24:
        return None
    return int(value)


def run_command(
    command: int,
    params: Sequence[float],
    ap: Autopilot,
    streams: StreamSchedule,
    build: Callable[[int], MavMessage | None],
) -> CommandResult:
    """Act on one command; `streams` is the schedule of the link it came on."""
    p1, p2 = params[0], params[1]
    match command:
        case m.MAV_CMD_DO_SET_MODE:
            if not (math.isfinite(p1) and math.isfinite(p2)):
                return _DENIED
            if not int(p1) & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return CommandResult(int(m.MAV_RESULT_DENIED))
            mode = _message_id(p2)
            return CommandResult(ap.set_mode(mode)) if mode is not None else _FAILED
        case m.MAV_CMD_COMPONENT_ARM_DISARM:
            if p1 == 1.0:
                return CommandResult(ap.arm(force=p2 == ARM_FORCE_MAGIC))
            if p1 == 0.0:
                return CommandResult(ap.disarm())
            return CommandResult(int(m.MAV_RESULT_UNSUPPORTED), malformed=not math.isfinite(p1))
        case m.MAV_CMD_SET_MESSAGE_INTERVAL:
            return _set_interval(p1, p2, ap, streams)
        case m.MAV_CMD_GET_MESSAGE_INTERVAL:
            message_id = _message_id(p1)
            if message_id is None:
                return _DENIED
            interval = streams.interval_s(message_id)
            if message_id not in DEFAULT_INTERVAL_S:
                interval_us = 0
            else:
                interval_us = -1 if interval is None else round(interval * 1e6)
            reply = m.MAVLink_message_interval_message(message_id, interval_us)
            return CommandResult(int(m.MAV_RESULT_ACCEPTED), (reply,))
        case m.MAV_CMD_REQUEST_MESSAGE:
            message_id = _message_id(p1)
            if message_id is None:
                return _DENIED
            if message_id not in DEFAULT_INTERVAL_S:
                return _FAILED
            reply = build(message_id)
            return CommandResult(int(m.MAV_RESULT_ACCEPTED), () if reply is None else (reply,))
        case m.MAV_CMD_GET_HOME_POSITION:
            reply = build(m.MAVLINK_MSG_ID_HOME_POSITION)
            return _FAILED if reply is None else CommandResult(int(m.MAV_RESULT_ACCEPTED), (reply,))
        case m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            if p1 != 1.0:
                return _ACCEPTED
            reply = build(m.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            return CommandResult(int(m.MAV_RESULT_ACCEPTED), () if reply is None else (reply,))
    return CommandResult(int(m.MAV_RESULT_UNSUPPORTED))


def _set_interval(p1: float, p2: float, ap: Autopilot, streams: StreamSchedule) -> CommandResult:
    message_id = _message_id(p1)
    if message_id is None or not math.isfinite(p2) or p2 < -1.0:
        return _DENIED
    if message_id not in DEFAULT_INTERVAL_S:
        return _FAILED
    interval_s: float | None
    if p2 == -1.0:
        interval_s = None
    elif p2 == 0.0:
        interval_s = DEFAULT_INTERVAL_S[message_id]
    else:
        interval_s = min(MAX_INTERVAL_S, max(MIN_INTERVAL_S, p2 * 1e-6))
    streams.set_interval(message_id, interval_s, ap.time_s)
    return _ACCEPTED
