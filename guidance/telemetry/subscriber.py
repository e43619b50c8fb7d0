"""The subscriber side of the telemetry (used by `guidance watch` and `guidance record`).

`TelemetrySubscription` subscribes to every message kind and to the liveliness tokens of
all vehicles under a prefix (or one vehicle). Whenever a vehicle's token appears it asks that
vehicle's queryable for its latest messages, so the mission is known even if it was
published before we connected. It hands each sample to asyncio: zenoh runs callbacks on its
own threads, which pass samples on with `loop.call_soon_threadsafe`.

Every sample is kept, valid or not: `TelemetrySample.problems` lists what is wrong with it
(not JSON, schema violations, a vehicle field that disagrees with the key).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import signal
import sys
import time
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass
from typing import Self

import zenoh

from guidance.telemetry import schema as telemetry_schema
from guidance.telemetry.keys import base_key, key_problem
from guidance.telemetry.session import ZenohStartError, close_session, open_session

ALIVE = "alive"
GONE = "gone"
"""Pseudo-kinds of liveliness samples: the vehicle's service appeared / vanished."""


@dataclass(frozen=True)
class TelemetrySample:
    """One received sample. `message` is the decoded JSON object (None for liveliness and for
    payloads that are not a JSON object, whose text is then in `raw`)."""

    received_unix_s: float
    key: str
    vehicle: str
    kind: str
    message: dict[str, object] | None
    problems: tuple[str, ...] = ()
    raw: str | None = None

    @property
    def valid(self) -> bool:
        return not self.problems


def split_key(prefix: str, key: str) -> tuple[str, str] | None:
    """(vehicle, kind) of `<prefix>/<vehicle>/guidance[/<kind>]`; kind "" for the token key;
    None for a key outside that layout."""
    if not key.startswith(prefix + "/"):
        return None
    chunks = key[len(prefix) + 1 :].split("/")
    if len(chunks) == 2 and chunks[1] == "guidance":
        return chunks[0], ""
    if len(chunks) == 3 and chunks[1] == "guidance":
        return chunks[0], chunks[2]
    return None


def parse_sample(
    prefix: str, key: str, payload: bytes, received_unix_s: float
) -> TelemetrySample | None:
    """Decode and validate one message; None if `key` is not a telemetry message key."""
    where = split_key(prefix, key)
    if where is None or where[1] not in telemetry_schema.KINDS:
        return None
    vehicle, kind = where
    text = payload.decode("utf-8", errors="replace")
    try:
        decoded = json.loads(payload.decode("utf-8"), parse_constant=_not_json)
    except (ValueError, RecursionError) as exc:  # UnicodeDecodeError, JSONDecodeError too
        return TelemetrySample(
            received_unix_s, key, vehicle, kind, None, (f"not JSON: {exc}",), text
        )
    problems = telemetry_schema.validate(kind, decoded)
    if not isinstance(decoded, dict):
        return TelemetrySample(received_unix_s, key, vehicle, kind, None, tuple(problems), text)
    if decoded.get("vehicle", vehicle) != vehicle:
        problems.append(f"vehicle: {decoded['vehicle']!r} disagrees with the key {key!r}")
    return TelemetrySample(received_unix_s, key, vehicle, kind, decoded, tuple(problems))


def _not_json(constant: str) -> object:
    """`NaN`, `Infinity` and `-Infinity`, which Python's json accepts, are not JSON."""
    raise ValueError(f"{constant} is not a JSON value")


class TelemetrySubscription:
    """Telemetry of all vehicles under `prefix` (or of one `vehicle`).

    Create it from a running event loop. `await next()` returns samples in arrival order;
    duplicates (a latest-message reply of a sample that also arrived live) are dropped.
    """

    def __init__(self, session: zenoh.Session, prefix: str, vehicle: str = "*") -> None:
        self.prefix = prefix
        self._session = session
        self._loop = asyncio.get_running_loop()
        self._queue: asyncio.Queue[TelemetrySample] = asyncio.Queue()
        self._last: dict[str, tuple[object, object]] = {}
        base = base_key(prefix, vehicle)
        self._subscriber = session.declare_subscriber(f"{base}/*", self._on_sample)
        self._liveliness = session.liveliness().declare_subscriber(
            base, self._on_liveliness, history=True
        )

    @classmethod
    def open(
        cls,
        *,
        mode: str,
        connect: Sequence[str],
        listen: Sequence[str] = (),
        prefix: str = "uuv",
        vehicle: str = "*",
    ) -> Self:
        """Open a session (ZenohStartError if it cannot start) and subscribe."""
        session = open_session(mode, listen, connect)
        try:
            return cls(session, prefix, vehicle)
        except BaseException:
            close_session(session)
            raise

    async def next(self) -> TelemetrySample:
        """The next sample."""
        return await self._queue.get()

    def received(self) -> list[TelemetrySample]:
        """The samples that have arrived and not been taken yet, without waiting."""
        samples = []
        while not self._queue.empty():
            samples.append(self._queue.get_nowait())
        return samples

    def close(self) -> None:
        """Close the session (idempotent)."""
        if not self._session.is_closed():
            close_session(self._session)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    # The callbacks below run on zenoh's threads.

    def _hand_over(self, sample: TelemetrySample | None, *, reply: bool) -> None:
        if sample is None:
            return
        with contextlib.suppress(RuntimeError):  # the event loop closed: we are shutting down
            self._loop.call_soon_threadsafe(self._deliver, sample, reply)

    def _on_sample(self, sample: zenoh.Sample, *, reply: bool = False) -> None:
        payload = sample.payload.to_bytes()
        parsed = parse_sample(self.prefix, str(sample.key_expr), payload, time.time())
        self._hand_over(parsed, reply=reply)

    def _on_reply(self, reply: zenoh.Reply) -> None:
        if reply.ok is not None:
            self._on_sample(reply.ok, reply=True)

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        where = split_key(self.prefix, key)
        if where is None or where[1]:
            return
        kind = ALIVE if sample.kind == zenoh.SampleKind.PUT else GONE
        self._hand_over(TelemetrySample(time.time(), key, where[0], kind, None), reply=False)

    # This runs in the event loop.

    def _deliver(self, sample: TelemetrySample, reply: bool) -> None:
        if self._session.is_closed():
            return
        if sample.kind == ALIVE:  # a vehicle appeared: ask for its latest messages
            self._ask_latest(sample.key)
            # Through a router the vehicle's queryable can arrive after its liveliness token
            # (the first question then reaches nobody): ask again; answers for keys already
            # heard are dropped.
            for delay_s in _ASK_AGAIN_S:
                self._loop.call_later(delay_s, self._ask_latest, sample.key)
        if sample.message is not None:
            stamp = (sample.message.get("stamp_unix_s"), sample.message.get("seq"))
            last = self._last.get(sample.key)
            # A reply stands in for messages not heard yet: once a key has been heard,
            # live or in an earlier reply, a reply for it is stale or a duplicate.
            if last == stamp or (reply and last is not None):
                return
            self._last[sample.key] = stamp
        self._queue.put_nowait(sample)

    def _ask_latest(self, key: str) -> None:
        if not self._session.is_closed():
            self._session.get(f"{key}/**", self._on_reply)


_ASK_AGAIN_S = (0.5, 2.0)
"""When a vehicle's latest messages are asked for again after it appeared."""


DEFAULT_CONNECT = ("tcp/127.0.0.1:7447",)


def add_subscriber_arguments(parser: argparse.ArgumentParser) -> None:
    """The zenoh options shared by the subscriber tools (`watch`, `record`)."""
    parser.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="zenoh endpoint to connect to, e.g. a vehicle's tcp/HOST:7447 or a router; "
        f"repeat for several vehicles (default: {DEFAULT_CONNECT[0]}, unless --listen)",
    )
    parser.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="zenoh endpoint to listen on, for vehicles that connect to this tool (peer mode)",
    )
    parser.add_argument(
        "--mode",
        choices=("peer", "client"),
        default="peer",
        help="zenoh mode (default peer; client talks through the one router it connects to)",
    )
    parser.add_argument("--prefix", default="uuv", help="key prefix (default uuv)")
    parser.add_argument("--vehicle", default="*", help="only this vehicle (default: all)")


def subscription_from_arguments(args: argparse.Namespace) -> TelemetrySubscription:
    """Open the subscription the options describe (ZenohStartError if zenoh cannot start,
    ValueError for a prefix or vehicle that cannot be part of a key)."""
    for name, value, single in (
        ("--prefix", args.prefix, False),
        ("--vehicle", args.vehicle, True),
    ):
        problem = None if value == "*" and single else key_problem(value, single_chunk=single)
        if problem:
            raise ValueError(f"{name} {problem}; got {value!r}")
    if args.listen and args.mode == "client":
        raise ValueError("--listen needs peer mode: a client only connects")
    return TelemetrySubscription.open(
        mode=args.mode,
        connect=tuple(args.connect or (() if args.listen else DEFAULT_CONNECT)),
        listen=tuple(args.listen),
        prefix=args.prefix,
        vehicle=args.vehicle,
    )


def run_tool(
    args: argparse.Namespace,
    command: str,
    body: Callable[[TelemetrySubscription, asyncio.Event], Awaitable[int]],
) -> int:
    """Run a subscriber tool: in a new event loop, open the subscription its options describe
    and await `body(subscription, stop)`, `stop` being set by SIGINT or SIGTERM. If zenoh
    cannot start, print `guidance COMMAND: why` to stderr and return 2. The signal handlers
    stay until the loop closes, so a second Ctrl-C during shutdown is harmless too."""

    async def main() -> int:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for signum in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(signum, stop.set)
        try:
            subscription = subscription_from_arguments(args)
        except (ZenohStartError, ValueError) as exc:
            print(f"guidance {command}: {exc}", file=sys.stderr)
            return 2
        with subscription:
            return await body(subscription, stop)

    return asyncio.run(main())
