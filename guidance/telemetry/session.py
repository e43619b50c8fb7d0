"""Opening zenoh sessions the way this project wants them: explicit, loopback by default.

Zenoh's defaults scout by UDP multicast and listen on every interface. Every session this
project opens (the service's publisher, the `watch` / `record` tools, the `router`) states
its mode and its listen and connect endpoints, and turns multicast scouting off, so a
session only talks to the endpoints its configuration names (docs/telemetry.md).

Configuration values go to zenoh as JSON5 strings (`Config.insert_json5`).

The design behind it: docs/design.md section 5.3.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence

import zenoh

from guidance.telemetry.keys import endpoint_problem

MODES = ("peer", "client", "router")

# ZError texts end with the Rust source location: " at /root/.cargo/.../lib.rs:183."
_SOURCE_LOCATION = re.compile(r"\s+at /\S+\.rs:\d+\.?")


# Retry unreachable connect endpoints every 0.25 s at first, backing off to every 2 s (zenoh's
# default backs off to 4 s), so a tool started before its vehicle, or a vehicle that boots
# before the shore router, connects soon after the other side appears.
_CONNECT_RETRY = "{period_init_ms: 250, period_max_ms: 2000, period_increase_factor: 2}"


class ZenohStartError(RuntimeError):
    """A zenoh session could not be opened; the message says why, without Rust file paths."""


def session_config(mode: str, listen: Sequence[str], connect: Sequence[str]) -> zenoh.Config:
    """A zenoh configuration with the given mode and endpoints, multicast scouting off and
    shared memory off (with it on, zenoh maps and locks a 16 MB segment in /dev/shm as soon
    as a peer on the same machine connects, for messages of a few hundred bytes).

    An empty `listen` means the session listens nowhere (it only connects out). Endpoints
    that cannot be reached yet are retried in the background (`_CONNECT_RETRY`), except in
    client mode, where opening fails if no connect endpoint answers.
    """
    if mode not in MODES:
        raise ZenohStartError(f"zenoh mode must be one of {', '.join(MODES)}; got {mode!r}")
    config = zenoh.Config()
    try:
        config.insert_json5("mode", json.dumps(mode))
        config.insert_json5("scouting/multicast/enabled", "false")
        config.insert_json5("transport/shared_memory/enabled", "false")
        config.insert_json5("listen/endpoints", json.dumps(list(listen)))
        config.insert_json5("connect/endpoints", json.dumps(list(connect)))
        config.insert_json5("connect/retry", _CONNECT_RETRY)
    except zenoh.ZError as exc:
        raise ZenohStartError(describe_error(exc)) from None
    return config


def open_session(mode: str, listen: Sequence[str], connect: Sequence[str]) -> zenoh.Session:
    """Open a session; a malformed endpoint, a port in use or an unreachable router (client
    mode) raises `ZenohStartError` naming the mode and endpoints."""
    for role, endpoints in (("listen", listen), ("connect", connect)):
        for endpoint in endpoints:
            problem = endpoint_problem(endpoint)
            if problem:
                raise ZenohStartError(f"{role} endpoint {endpoint!r}: {problem}")
    config = session_config(mode, listen, connect)
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        where = f"mode {mode}, listen {list(listen)}, connect {list(connect)}"
        raise ZenohStartError(f"{describe_error(exc)} ({where})") from None


def describe_error(exc: BaseException) -> str:
    """The text of a zenoh error with the Rust source locations removed."""
    return _SOURCE_LOCATION.sub("", str(exc)).strip()


# zenoh's stubs declare `close()` and `undeclare()` without a return type, which mypy --strict
# treats as untyped; these two wrappers keep that to one place.
def close_session(session: zenoh.Session) -> None:
    """Close a session (everything it declared goes with it)."""
    session.close()  # type: ignore[no-untyped-call]


def undeclare(
    entity: zenoh.LivelinessToken | zenoh.Subscriber[None] | zenoh.Queryable[None],
) -> None:
    """Undeclare a token, subscriber or queryable."""
    entity.undeclare()  # type: ignore[no-untyped-call]
