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

Setpoints are batched: each one is stamped and kept, and the batch goes out as one `setpoint`
message with each state sample (so zenoh carries both in one write, at `state_rate_hz`), at
once when the reason changes (a fault, the end of a mission), and when the service stops.
The messages are not validated here, on the control loop's path: the test suite validates
what the service publishes (tests/test_telemetry_service.py), and subscribers validate what
they receive. A payload that JSON cannot carry (NaN, infinity) is dropped and logged once per
kind (the counts are in `stats`).
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Self

import zenoh

from guidance.telemetry import schema as telemetry_schema
from guidance.telemetry.session import (
    ZenohStartError,
    close_session,
    describe_error,
    open_session,
    undeclare,
)

_JSON = zenoh.Encoding.APPLICATION_JSON


def base_key(prefix: str, vehicle: str) -> str:
    """`<prefix>/<vehicle>/guidance`: the liveliness token, and the parent of message keys."""
    return f"{prefix}/{vehicle}/guidance"


def message_key(prefix: str, vehicle: str, kind: str) -> str:
    """The key expression a message kind is published under."""
    return f"{base_key(prefix, vehicle)}/{kind}"


@dataclass(frozen=True)
class TelemetryConfig:
    """The `[telemetry]` table of the service configuration (defaults: loopback peer)."""

    enabled: bool = True
    mode: str = "peer"
    listen: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    connect: tuple[str, ...] = ()
    prefix: str = "uuv"
    vehicle: str = "sub1"
    state_rate_hz: float = 10.0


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


@dataclass
class TelemetryStats:
    """Counts per message kind: published, dropped as not encodable in JSON, failed puts."""

    published: dict[str, int] = field(default_factory=dict)
    unencodable: dict[str, int] = field(default_factory=dict)
    failed: int = 0


class Telemetry:
    """Publishes the service's telemetry; see the module docstring. Use `Telemetry.open`."""

    def __init__(
        self,
        config: TelemetryConfig,
        logger: logging.Logger,
        session: zenoh.Session | None = None,
    ) -> None:
        self.config = config
        self.logger = logger
        self.stats = TelemetryStats()
        self._session = session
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
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._token: zenoh.LivelinessToken | None = None
        self._queryable: zenoh.Queryable[None] | None = None
        self._seq = dict.fromkeys(telemetry_schema.KINDS, 0)
        self._latest: dict[str, bytes] = {}
        self._warned: set[str] = set()
        if session is not None:
            self._declare(session)

    @classmethod
    def open(cls, config: TelemetryConfig, logger: logging.Logger) -> Telemetry:
        """Start publishing. Never raises: on failure logs one error, returns an inactive one."""
        if not config.enabled:
            logger.info("telemetry disabled in the configuration")
            return cls(config, logger)
        try:
            session = open_session(config.mode, config.listen, config.connect)
        except ZenohStartError as exc:
            logger.error("telemetry off, the service flies without it: zenoh cannot start: %s", exc)
            return cls(config, logger)
        try:
            return cls(config, logger, session)
        except zenoh.ZError as exc:
            close_session(session)
            logger.error(
                "telemetry off, the service flies without it: cannot declare %s: %s",
                base_key(config.prefix, config.vehicle),
                describe_error(exc),
            )
            return cls(config, logger)

    def _declare(self, session: zenoh.Session) -> None:
        for kind, key in self._keys.items():
            self._publishers[kind] = session.declare_publisher(
                key,
                encoding=_JSON,
                congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.DATA if kind == "state" else zenoh.Priority.DATA_HIGH,
            )
        base = base_key(self.config.prefix, self.config.vehicle)
        self._queryable = session.declare_queryable(f"{base}/**", self._answer)
        self._token = session.liveliness().declare_token(base)

    @property
    def active(self) -> bool:
        """True while a zenoh session is open and publishing."""
        return self._session is not None

    @property
    def keys(self) -> dict[str, str]:
        """Key expression of each message kind."""
        return dict(self._keys)

    def has_subscribers(self, kind: str) -> bool:
        """Whether any subscriber on the network matches the key of `kind`."""
        publisher = self._publishers.get(kind)
        if self._session is None or publisher is None:
            return False
        # zenoh's stub says bool; at run time it is a MatchingStatus (always truthy).
        status: object = publisher.matching_status
        return isinstance(status, zenoh.MatchingStatus) and status.matching

    def state(self, payload: dict[str, object], now_s: float) -> None:
        """Publish a state sample, at most `state_rate_hz` per second of `now_s`."""
        self.state_from(lambda: payload, now_s)

    def state_from(self, build: Callable[[], dict[str, object]], now_s: float) -> None:
        """As `state`, but the payload is built only when a sample is due: the control loop
        calls this on every pose and most calls publish nothing."""
        if self._session is not None and self._state_throttle.due(now_s):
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
        if self._session is None:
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

    def _publish(self, kind: str, payload: dict[str, object]) -> None:
        if self._session is None:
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
        try:
            self._publishers[kind].put(data)
        except zenoh.ZError as exc:
            self.stats.failed += 1
            self._warn_once("put", f"telemetry: publishing failed: {describe_error(exc)}")
            return
        self._seq[kind] += 1
        self._latest[kind] = data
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

    def _answer(self, query: zenoh.Query) -> None:
        """Queryable callback (a zenoh thread): reply with the latest message of each kind."""
        for kind, data in list(self._latest.items()):
            key = self._keys[kind]
            if query.key_expr.intersects(key):
                try:
                    query.reply(key, data, encoding=_JSON)
                except zenoh.ZError:
                    return

    @staticmethod
    def _count(counts: dict[str, int], kind: str) -> None:
        counts[kind] = counts.get(kind, 0) + 1

    def _warn_once(self, topic: str, text: str) -> None:
        if topic not in self._warned:
            self._warned.add(topic)
            self.logger.warning("%s", text)

    def close(self) -> None:
        """Undeclare the liveliness token and close the session (idempotent)."""
        if self._session is None:
            return
        self.flush_setpoints()
        session, self._session = self._session, None
        if self._token is not None:
            undeclare(self._token)
        close_session(session)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
