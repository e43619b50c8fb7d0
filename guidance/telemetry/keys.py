"""The names telemetry is published under, and the checks of names and endpoints that need
no zenoh: the configuration reader uses them before any session opens.

Key expressions, under a configurable prefix and vehicle name, are listed in
`guidance.telemetry.publisher`; docs/telemetry.md has the schema.
"""

from __future__ import annotations

import re

_IP_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")

# Characters that zenoh reserves in key expressions (wildcards, verbatim chunks, selectors).
_RESERVED = re.compile(r"[*$#?]")


def base_key(prefix: str, vehicle: str) -> str:
    """`<prefix>/<vehicle>/guidance`: the liveliness token, and the parent of message keys."""
    return f"{prefix}/{vehicle}/guidance"


def message_key(prefix: str, vehicle: str, kind: str) -> str:
    """The key expression a message kind is published under."""
    return f"{base_key(prefix, vehicle)}/{kind}"


def endpoint_problem(endpoint: str) -> str | None:
    """Why `endpoint` is malformed, or None. Checks the `PROTOCOL/HOST:PORT` shape of the IP
    protocols; zenoh itself judges the rest when the session opens. (In peer mode zenoh
    retries a connect endpoint it cannot parse forever, so this is checked first.)"""
    protocol, _, rest = endpoint.partition("/")
    if not rest:
        return "expected PROTOCOL/ADDRESS, e.g. tcp/127.0.0.1:7447"
    if protocol not in _IP_PROTOCOLS:
        return None
    address = rest.split("?", 1)[0].split("#", 1)[0]
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit() or int(port) > 65535:
        return f"expected {protocol}/HOST:PORT"
    return None


def key_problem(key: str, *, single_chunk: bool) -> str | None:
    """Why `key` cannot be a literal key expression (or part of one), or None if it can.

    `single_chunk` requires one chunk (no '/'), as for a vehicle name.
    """
    if not key:
        return "must not be empty"
    if _RESERVED.search(key):
        return "must not contain '*', '$', '#' or '?'"
    if single_chunk and "/" in key:
        return "must not contain '/'"
    if key.startswith("/") or key.endswith("/") or "//" in key:
        return "must not start or end with '/' or contain '//'"
    if any(c.isspace() for c in key):
        return "must not contain white space"
    return None
