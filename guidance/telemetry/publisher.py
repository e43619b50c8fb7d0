"""The service's telemetry publisher over Eclipse Zenoh (schema in docs/telemetry.md).

Key expressions, under a configurable prefix and vehicle name:

- `<prefix>/<vehicle>/guidance/state`     the controller's state, at `state_rate_hz`
- `<prefix>/<vehicle>/guidance/setpoint`  every command sent to the autopilot, in batches
- `<prefix>/<vehicle>/guidance/mission`   the active mission, on change
- `<prefix>/<vehicle>/guidance/event`     state changes, faults, rejected missions
- `<prefix>/<vehicle>/guidance`           liveliness token, alive while the service runs

A queryable on `<prefix>/<vehicle>/guidance/**` answers `get` with the latest message of each
kind, so a subscriber that starts mid-flight still learns the mission. Nothing the service
declares takes commands: telemetry cannot move the vehicle.

Telemetry is not safety critical. `Telemetry.open` never raises: if zenoh cannot start it logs
one error and returns a publisher whose methods do nothing (`active` is False). Publishing
never blocks: puts use `CongestionControl.DROP`, so a slow or stalled subscriber loses samples
instead of stalling the control loop.

A publisher can also start waiting (`Telemetry.waiting`): it builds, stamps and numbers its
messages as they come and keeps them, in order (the last `MAX_WAITING`), until its session
opens (`connect`, or `connect_in_background`, which opens it in a worker thread) and sends
them then. The service starts so, and opens the session after its first setpoint: zenoh's
import and start, and its first attempt at a connect endpoint (half a second for one that
does not answer), never stand between the launch and the first command. The zenoh side
(`guidance.telemetry.outlet`) is imported only when the session opens.

Setpoints are batched: each one is stamped and kept, and the batch goes out as one `setpoint`
message with each state sample (so zenoh carries both in one write, at `state_rate_hz`), at
once when the reason changes (a fault, the end of a mission), and when the service stops.
The messages are not validated here, on the control loop's path: the test suite validates
what the service publishes (tests/test_telemetry_service.py), and subscribers validate what
they receive. A payload that JSON cannot carry (NaN, infinity) is dropped and logged once per
kind (the counts are in `stats`).
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Self

from guidance.telemetry import schema as telemetry_schema
from guidance.telemetry.config import TelemetryConfig
from guidance.telemetry.keys import message_key

if TYPE_CHECKING:
    from guidance.telemetry.outlet import Outlet


def _nulls(spec: tuple[telemetry_schema.Field, ...]) -> dict[str, object]:
    """The fields of `spec` that are null when absent (nullable, not optional)."""
    return {field.name: None for field in spec if field.nullable and not field.optional}


class SampleThrottle:
    """Lets through at most `rate_hz` events per second on average, judged by the caller's
    clock `now_s`.

    Samples are due on a grid of one period. A call up to a quarter period early is let
    through, so a loop running at a multiple of the rate, with jitter, is sampled at the full
    rate rather than every other tick. A call that comes late by more than three quarters of
    a period (a pause) restarts the grid from now; so does a clock that steps back.
    """

    def __init__(self, rate_hz: float) -> None:
        self.period_s = 1.0 / rate_hz
        self._early_s = 0.25 * self.period_s
        self._next_s = -math.inf

    def due(self, now_s: float) -> bool:
        if now_s < self._next_s - self._early_s:
            if now_s >= self._next_s - 2.0 * self.period_s:
                return False
            self._next_s = now_s  # the clock stepped back: restart
        self._next_s += self.period_s
        if self._next_s - self._early_s <= now_s:
            self._next_s = now_s + self.period_s
        return True


MAX_BATCH = 100
"""Setpoints in one `setpoint` message at most (2 s at 50 Hz, should the flushes stop)."""
BATCH_AGE_PERIODS = 1.5
"""A batch older than this many state periods goes out on its own; normally it goes with the
state sample, once a period."""


MAX_WAITING = 1000
"""Messages a waiting publisher keeps at most (the oldest go first): 20 s of the service's
state samples and setpoint batches at the default rate, with its events."""


@dataclass
class TelemetryStats:
    """Counts per message kind: published, dropped as not encodable in JSON, failed puts, and
    messages never sent: dropped while waiting for the session (the oldest, beyond
    `MAX_WAITING`), or kept for a session that did not open."""

    published: dict[str, int] = field(default_factory=dict)
    unencodable: dict[str, int] = field(default_factory=dict)
    failed: int = 0
    not_sent: int = 0


class Telemetry:
    """Publishes the service's telemetry; see the module docstring. Use `Telemetry.open` or
    `Telemetry.waiting`; built directly it is off (publishes nothing)."""

    def __init__(self, config: TelemetryConfig, logger: logging.Logger) -> None:
        self.config = config
        self.logger = logger
        self.stats = TelemetryStats()
        self._outlet: Outlet | None = None
        self._waiting: deque[tuple[str, bytes]] | None = None
        self._opening: asyncio.Task[None] | None = None
        self._state_throttle = SampleThrottle(config.state_rate_hz)
        self._batch_age_s = BATCH_AGE_PERIODS / config.state_rate_hz
        self._batch: list[dict[str, object]] = []
        self._batch_started_s = 0.0
        self._nulls = {
            kind: _nulls(telemetry_schema.FIELDS[kind]) for kind in telemetry_schema.KINDS
        }
        self._sample_nulls = _nulls(telemetry_schema.SETPOINT_SAMPLE)
        self._keys = {
            kind: message_key(config.prefix, config.vehicle, kind)
            for kind in telemetry_schema.KINDS
        }
        self._seq = dict.fromkeys(telemetry_schema.KINDS, 0)
        self._latest: dict[str, bytes] = {}  # read by the outlet's queryable (a zenoh thread)
        self._warned: set[str] = set()

    @classmethod
    def waiting(cls, config: TelemetryConfig, logger: logging.Logger) -> Telemetry:
        """A publisher that keeps its messages until `connect` or `connect_in_background`
        opens its session (off, if the configuration disables telemetry)."""
        telemetry = cls(config, logger)
        if config.enabled:
            telemetry._waiting = deque(maxlen=MAX_WAITING)
        else:
            logger.info("telemetry disabled in the configuration")
        return telemetry

    @classmethod
    def open(cls, config: TelemetryConfig, logger: logging.Logger) -> Telemetry:
        """Start publishing now. Never raises: on failure logs one error, returns an inactive
        one."""
        telemetry = cls.waiting(config, logger)
        telemetry.connect()
        return telemetry

    def connect(self) -> None:
        """Open the session now and send the messages kept meanwhile (a waiting publisher;
        otherwise nothing). Never raises: on failure logs one error and stays off."""
        if self._waiting is not None and self._opening is None:
            self._attach(_open_outlet(self.config, self._keys, self._latest))

    async def connect_in_background(self) -> None:
        """`connect`, with the session opened in a worker thread: the event loop, and the
        control loop on it, go on meanwhile. A second call waits for the first's opening."""
        if self._waiting is None:
            return
        if self._opening is None:
            self._opening = asyncio.create_task(self._open_in_thread())
        await asyncio.shield(self._opening)

    async def _open_in_thread(self) -> None:
        opened = await asyncio.to_thread(_open_outlet, self.config, self._keys, self._latest)
        self._attach(opened)

    def _attach(self, outlet: Outlet | str) -> None:
        """Take the opened outlet (or why it could not open) and send what waited for it."""
        waiting, self._waiting = self._waiting, None
        if isinstance(outlet, str):
            self.logger.error("telemetry off, the service flies without it: %s", outlet)
            self.stats.not_sent += len(waiting or ())
            return
        if waiting is None:  # closed while it opened
            outlet.close()
            return
        self._outlet = outlet
        for kind, data in waiting:
            self._put(kind, data)

    @property
    def active(self) -> bool:
        """True while a zenoh session is open and publishing."""
        return self._outlet is not None

    @property
    def is_waiting(self) -> bool:
        """True while the messages are kept for a session not opened yet."""
        return self._waiting is not None

    @property
    def keys(self) -> dict[str, str]:
        """Key expression of each message kind."""
        return dict(self._keys)

    def has_subscribers(self, kind: str) -> bool:
        """Whether any subscriber on the network matches the key of `kind`."""
        return self._outlet is not None and self._outlet.has_subscribers(kind)

    def state(self, payload: dict[str, object], now_s: float) -> None:
        """Publish a state sample, at most `state_rate_hz` per second of `now_s`."""
        self.state_from(lambda: payload, now_s)

    def state_from(self, build: Callable[[], dict[str, object]], now_s: float) -> None:
        """As `state`, but the payload is built only when a sample is due: the control loop
        calls this on every pose and most calls publish nothing."""
        if self._taking and self._state_throttle.due(now_s):
            self.flush_setpoints()  # with the state: zenoh sends the two in one write
            self._publish("state", build())

    def last_state(self, payload: dict[str, object]) -> None:
        """Publish the setpoints not yet sent and the service's final state sample (state
        `stopped`), now, whatever the rate."""
        self.flush_setpoints()
        self._publish("state", payload)

    def setpoint(self, payload: dict[str, object]) -> None:
        """Add a command sent to the autopilot to the batch (every one), stamped now; the
        batch goes out with the next state sample, at once when `reason` changes, and when
        it is `BATCH_AGE_PERIODS` state periods old (no state sample came meanwhile)."""
        if not self._taking:
            return
        now_s = time.monotonic()
        batch = self._batch
        if not batch:
            self._batch_started_s = now_s
        changed = bool(batch) and batch[-1].get("reason") != payload.get("reason")
        batch.append({"stamp_unix_s": time.time(), **self._sample_nulls, **payload})
        if changed or len(batch) >= MAX_BATCH or now_s - self._batch_started_s >= self._batch_age_s:
            self.flush_setpoints()

    def flush_setpoints(self, now_s: float | None = None) -> None:
        """Publish the batch of setpoints: now, or with `now_s` (time.monotonic()) only if
        it is `BATCH_AGE_PERIODS` old (the service calls this on its idle tick, so a batch
        never waits for the next setpoint)."""
        if not self._batch or (
            now_s is not None and now_s - self._batch_started_s < self._batch_age_s
        ):
            return
        batch, self._batch = self._batch, []
        self._publish("setpoint", {"setpoints": batch})

    def mission(self, payload: dict[str, object]) -> None:
        """Publish the active mission (call on change)."""
        self._publish("mission", payload)

    def event(self, kind: str, message: str, **fields: object) -> None:
        """Publish an event: `kind` a snake_case word, `message` one line for a human."""
        self._publish("event", {"kind": kind, "message": message, **fields})

    @property
    def _taking(self) -> bool:
        """Whether messages are published or kept (the publisher is not off)."""
        return self._outlet is not None or self._waiting is not None

    def _publish(self, kind: str, payload: dict[str, object]) -> None:
        if not self._taking:
            return
        message = self._message(kind, payload)
        try:
            data = json.dumps(message, allow_nan=False, separators=(",", ":")).encode()
        except (ValueError, TypeError) as exc:
            self._count(self.stats.unencodable, kind)
            self._warn_once(
                f"unencodable-{kind}",
                f"telemetry: dropped a {kind} message that JSON cannot carry: {exc} "
                "(further drops are counted in stats, not logged)",
            )
            return
        self._seq[kind] += 1
        self._latest[kind] = data
        waiting = self._waiting
        if waiting is None:
            self._put(kind, data)
            return
        if len(waiting) == waiting.maxlen:
            self.stats.not_sent += 1
        waiting.append((kind, data))

    def _put(self, kind: str, data: bytes) -> None:
        if self._outlet is None:
            return
        problem = self._outlet.put(kind, data)
        if problem is not None:
            self.stats.failed += 1
            self._warn_once("put", f"telemetry: publishing failed: {problem}")
            return
        self._count(self.stats.published, kind)

    def _message(self, kind: str, payload: dict[str, object]) -> dict[str, object]:
        """The payload with the envelope added (envelope fields in the payload are overridden)
        and absent nullable fields set to null (optional ones are left out)."""
        envelope: dict[str, object] = {
            "schema_version": telemetry_schema.SCHEMA_VERSION,
            "vehicle": self.config.vehicle,
            "stamp_unix_s": time.time(),
            "seq": self._seq[kind],
        }
        return {**envelope, **self._nulls[kind], **payload, **envelope}

    @staticmethod
    def _count(counts: dict[str, int], kind: str) -> None:
        counts[kind] = counts.get(kind, 0) + 1

    def _warn_once(self, topic: str, text: str) -> None:
        if topic not in self._warned:
            self._warned.add(topic)
            self.logger.warning("%s", text)

    def close(self) -> None:
        """Undeclare the liveliness token and close the session (idempotent). A publisher
        still waiting drops what it kept (counted in `stats.not_sent`)."""
        if self._waiting is not None:
            self.stats.not_sent += len(self._waiting)
            self._waiting = None
            return
        if self._outlet is None:
            return
        self.flush_setpoints()
        outlet, self._outlet = self._outlet, None
        outlet.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


def _open_outlet(
    config: TelemetryConfig, keys: dict[str, str], latest: dict[str, bytes]
) -> Outlet | str:
    """The opened outlet, or why it could not open."""
    # Imported here so that zenoh loads when the session opens, not at the service's start.
    from guidance.telemetry.outlet import Outlet  # noqa: PLC0415
    from guidance.telemetry.session import ZenohStartError  # noqa: PLC0415

    try:
        return Outlet.open(config, keys, latest)
    except ZenohStartError as exc:
        return str(exc)
