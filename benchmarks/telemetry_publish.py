"""What publishing telemetry costs the control loop: microseconds per call of
`Telemetry.state` (published and rate-limited), `setpoint` and `mission`, with nobody
subscribed and with a subscriber in another zenoh session over loopback TCP; and the parts
(schema validation, which subscribers do and the service does not; JSON encoding). Prints
figures; asserts nothing. `setpoint` adds to a batch, published at `state_rate_hz`.

    .venv/bin/python benchmarks/telemetry_publish.py
"""

from __future__ import annotations

import json
import logging
import socket
import statistics
import time
from collections.abc import Callable

from guidance.telemetry import schema as telemetry_schema
from guidance.telemetry.config import TelemetryConfig
from guidance.telemetry.publisher import Telemetry
from guidance.telemetry.schema import FieldType
from guidance.telemetry.session import close_session, open_session


def full_payload(spec: tuple[telemetry_schema.Field, ...]) -> dict[str, object]:
    """A payload with every field of `spec` set (numbers 0.5, integers 1, first choice)."""
    values = {
        FieldType.NUMBER: 0.5,
        FieldType.INTEGER: 1,
        FieldType.STRING: "track",
        FieldType.NUMBERS: [0.5],
        FieldType.STRINGS: [],
    }
    return {f.name: f.choices[0] if f.choices else values[f.type] for f in spec if not f.optional}


STATE = full_payload(telemetry_schema.FIELDS["state"])
SETPOINT = {  # one setpoint as the service hands it over; the publisher stamps it
    name: value
    for name, value in full_payload(telemetry_schema.SETPOINT_SAMPLE).items()
    if name != "stamp_unix_s"
}
MISSION: dict[str, object] = {
    "waypoints_ned_m": [[float(i), float(i % 7), 2.0] for i in range(100)],
    "waypoints_global": [[47.0 + i * 1e-5, 8.0, -2.0] for i in range(100)],
    "leg_speeds_m_s": [0.5] * 99,
    "skipped_items": [],
    "source_count": 101,
}


def per_call_us(call: Callable[[int], object], count: int, repeats: int = 5) -> str:
    """Median and worst of `repeats` runs, microseconds per call."""
    runs = []
    for _ in range(repeats):
        started = time.perf_counter()
        for i in range(count):
            call(i)
        runs.append((time.perf_counter() - started) / count * 1e6)
    return f"median {statistics.median(runs):7.1f} us, worst run {max(runs):7.1f} us"


def measure(label: str, telemetry: Telemetry) -> None:
    print(f"-- {label}")
    envelope = {"schema_version": telemetry_schema.SCHEMA_VERSION, "vehicle": "sub1"}
    message = {**envelope, "stamp_unix_s": time.time(), "seq": 0, **STATE}
    print(
        "  validate(state)        ",
        per_call_us(lambda i: telemetry_schema.validate("state", message), 2000),
    )
    print("  json encode state      ", per_call_us(lambda i: json.dumps(message).encode(), 2000))
    print("  state() published      ", per_call_us(lambda i: telemetry.state(STATE, i * 1.0), 2000))
    print("  state() rate-limited   ", per_call_us(lambda i: telemetry.state(STATE, 1e9), 2000))
    print("  setpoint() (batched)   ", per_call_us(lambda i: telemetry.setpoint(SETPOINT), 2000))
    print("  mission() 100 waypoints", per_call_us(lambda i: telemetry.mission(MISSION), 200))


def main() -> None:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    endpoint = f"tcp/127.0.0.1:{port}"
    log = logging.getLogger("benchmark")
    with Telemetry.open(TelemetryConfig(listen=(endpoint,)), log) as telemetry:
        measure("no subscriber", telemetry)
        received = [0]
        subscriber_session = open_session("peer", (), (endpoint,))
        try:
            subscriber_session.declare_subscriber(
                "uuv/*/guidance/*", lambda _s: received.__setitem__(0, received[0] + 1)
            )
            while not telemetry.has_subscribers("state"):
                time.sleep(0.01)
            measure("a subscriber in another session (loopback TCP)", telemetry)
            time.sleep(0.5)
        finally:
            close_session(subscriber_session)
        published = sum(telemetry.stats.published.values())
        print(f"  published {published} in all; the subscriber got {received[0]} while subscribed")


if __name__ == "__main__":
    main()
