"""The telemetry publisher with real zenoh sessions on loopback: what subscribers receive,
rate limiting, setpoint batches, latest-message replies, liveliness, payloads JSON cannot carry,
a publisher that waits for its session (keeps its messages, sends them when it opens), and a
zenoh that cannot start (the publisher goes quiet, says why once, and never raises)."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import socket
import time
from collections.abc import AsyncIterator, Callable

import pytest
from hypothesis import given
from hypothesis import strategies as st
from telemetry_support import endpoint, session

from guidance.config.tables import read_telemetry
from guidance.config.toml_reader import ConfigError, Section
from guidance.telemetry import schema as telemetry_schema
from guidance.telemetry.config import TelemetryConfig
from guidance.telemetry.keys import message_key
from guidance.telemetry.publisher import MAX_WAITING, SampleThrottle, Telemetry
from guidance.telemetry.session import session_config
from guidance.telemetry.subscriber import ALIVE, GONE, TelemetrySample, TelemetrySubscription
from guidance.tools.ports import free_tcp_port

LOG = logging.getLogger("test.telemetry")
WAIT_S = 30.0

STATE = {
    "t_s": 1.0,
    "state": "tracking",
    "controller": "smc",
    "x_m": 1.0,
    "y_m": 2.0,
    "yaw_rad": 0.1,
    "surge_m_s": 0.5,
    "yaw_rate_rad_s": -0.2,
    "leg": 0,
}
SETPOINT = {
    "t_s": 1.0,
    "surge_m_s": 0.5,
    "yaw_rate_rad_s": -0.2,
    "type_mask": 1479,
    "reason": "track",
}
MISSION = {
    "waypoints_ned_m": [[1.0, 1.0, 0.0], [3.0, 3.0, 0.0]],
    "waypoints_global": [[47.0, 8.0, 0.0], [47.00002, 8.00003, 0.0]],
    "leg_speeds_m_s": [0.5],
    "skipped_items": [],
    "source_count": 3,
}


def config(port: int, **changes: object) -> TelemetryConfig:
    values: dict[str, object] = {"listen": (endpoint(port),), "vehicle": "sub7"}
    values.update(changes)
    return TelemetryConfig(**values)  # type: ignore[arg-type]


@pytest.fixture
async def port_and_subscription() -> AsyncIterator[tuple[int, TelemetrySubscription]]:
    port = free_tcp_port()
    subscription = TelemetrySubscription.open(mode="peer", connect=(endpoint(port),))
    try:
        yield port, subscription
    finally:
        subscription.close()


async def next_matching(
    subscription: TelemetrySubscription, predicate: Callable[[TelemetrySample], bool]
) -> TelemetrySample:
    async def find() -> TelemetrySample:
        while True:
            sample = await subscription.next()
            if predicate(sample):
                return sample

    return await asyncio.wait_for(find(), WAIT_S)


async def first_of_each(
    subscription: TelemetrySubscription, kinds: tuple[str, ...]
) -> dict[str, TelemetrySample]:
    """The first sample of each of `kinds`, whatever order they arrive in."""
    found: dict[str, TelemetrySample] = {}
    while set(found) != set(kinds):
        sample = await next_matching(
            subscription, lambda s: s.kind in kinds and s.kind not in found
        )
        found[sample.kind] = sample
    return found


async def until_subscribed(telemetry: Telemetry) -> None:
    """Until every kind's publisher sees a matching subscriber: from then on nothing is lost."""

    async def poll() -> None:
        while not all(telemetry.has_subscribers(kind) for kind in telemetry_schema.KINDS):
            await asyncio.sleep(0.02)

    await asyncio.wait_for(poll(), WAIT_S)


def kind_is(kind: str) -> Callable[[TelemetrySample], bool]:
    return lambda sample: sample.kind == kind


async def test_a_subscriber_receives_every_kind_with_envelope_and_nulls_filled_in(
    port_and_subscription: tuple[int, TelemetrySubscription],
) -> None:
    port, subscription = port_and_subscription
    with Telemetry.open(config(port), LOG) as telemetry:
        assert telemetry.active
        alive = await next_matching(subscription, kind_is(ALIVE))
        assert (alive.vehicle, alive.key) == ("sub7", "uuv/sub7/guidance")
        await until_subscribed(telemetry)
        telemetry.mission(MISSION)
        telemetry.event("state", "ready -> tracking", state="tracking", previous="ready")
        telemetry.setpoint(SETPOINT)
        telemetry.flush_setpoints()
        telemetry.state({**STATE, "vehicle": "spoof", "seq": 99}, now_s=1.0)  # envelope wins
        samples = await first_of_each(subscription, telemetry_schema.KINDS)
    for kind, sample in samples.items():
        assert sample.valid, sample.problems
        assert sample.key == message_key("uuv", "sub7", kind)
    received: dict[str, dict[str, object]] = {}
    for kind, sample in samples.items():
        assert sample.message is not None
        received[kind] = sample.message
    state = received["state"]
    version = telemetry_schema.SCHEMA_VERSION
    assert (state["schema_version"], state["vehicle"], state["seq"]) == (version, "sub7", 0)
    assert state["x_m"] == 1.0 and state["virtual_x_m"] is None and state["cross_track_m"] is None
    assert received["setpoint"] == {**received["setpoint"], "vehicle": "sub7", "seq": 0}
    (sent,) = telemetry_schema.setpoints_in(received["setpoint"])
    assert sent == {**sent, **SETPOINT, "target_x_m": None, "target_y_m": None}
    assert isinstance(sent["stamp_unix_s"], float)
    assert received["mission"] == {**received["mission"], **MISSION}
    assert received["event"] == {**received["event"], "kind": "state", "previous": "ready"}


async def test_state_samples_are_limited_to_the_configured_rate_of_the_callers_clock(
    port_and_subscription: tuple[int, TelemetrySubscription],
) -> None:
    port, subscription = port_and_subscription
    with Telemetry.open(config(port, state_rate_hz=10.0), LOG) as telemetry:
        await until_subscribed(telemetry)
        for step in range(40):  # 2 s of a 20 Hz loop
            t_s = step * 0.05
            telemetry.state({**STATE, "t_s": t_s}, now_s=t_s)
        assert telemetry.stats.published == {"state": 20}
        times = []
        for _ in range(20):
            sample = await next_matching(subscription, kind_is("state"))
            message = sample.message
            assert message is not None
            times.append(message["t_s"])
    assert times == pytest.approx([0.1 * i for i in range(20)])


async def test_a_subscriber_that_connects_later_gets_the_latest_mission_and_state() -> None:
    port = free_tcp_port()
    with Telemetry.open(config(port), LOG) as telemetry:
        telemetry.mission(MISSION)
        telemetry.mission({**MISSION, "source_count": 5})
        telemetry.state(STATE, now_s=0.0)
        with TelemetrySubscription.open(mode="peer", connect=(endpoint(port),)) as subscription:
            samples = await first_of_each(subscription, ("mission", "state"))
    mission, state = samples["mission"], samples["state"]
    assert mission.message is not None and mission.message["source_count"] == 5
    assert mission.message["seq"] == 1
    assert state.message is not None and state.message["x_m"] == 1.0


async def test_the_liveliness_token_appears_and_vanishes_with_the_publisher(
    port_and_subscription: tuple[int, TelemetrySubscription],
) -> None:
    port, subscription = port_and_subscription
    telemetry = Telemetry.open(config(port), LOG)
    await next_matching(subscription, kind_is(ALIVE))
    telemetry.close()
    gone = await next_matching(subscription, kind_is(GONE))
    assert gone.vehicle == "sub7"
    assert not telemetry.active
    telemetry.close()  # idempotent


async def test_every_setpoint_arrives_once_in_order_in_batches_sent_on_time_and_on_change(
    port_and_subscription: tuple[int, TelemetrySubscription],
) -> None:
    port, subscription = port_and_subscription
    with Telemetry.open(config(port, state_rate_hz=2.0), LOG) as telemetry:
        await until_subscribed(telemetry)
        for step in range(10):  # well within one 0.5 s batch period
            telemetry.setpoint({**SETPOINT, "t_s": float(step)})
        assert "setpoint" not in telemetry.stats.published  # still batched
        telemetry.setpoint({**SETPOINT, "t_s": 10.0, "reason": "fault"})  # sent at once
        assert telemetry.stats.published == {"setpoint": 1}
        telemetry.setpoint({**SETPOINT, "t_s": 11.0, "reason": "fault"})
        telemetry.flush_setpoints(now_s=-1e9)  # the idle tick: not due yet
        assert telemetry.stats.published == {"setpoint": 1}
        await asyncio.sleep(0.6)
        telemetry.flush_setpoints(now_s=math.inf)  # due
        telemetry.setpoint({**SETPOINT, "t_s": 12.0})  # flushed as the publisher closes
        batches = [await next_matching(subscription, kind_is("setpoint")) for _ in range(2)]
    batches.append(await next_matching(subscription, kind_is("setpoint")))
    assert all(b.valid for b in batches), [b.problems for b in batches]
    sent = [[s["t_s"] for s in telemetry_schema.setpoints_in(b.message)] for b in batches]
    assert sent == [[float(i) for i in range(11)], [11.0], [12.0]]
    assert [b.message["seq"] for b in batches if b.message] == [0, 1, 2]


async def test_the_batch_goes_out_with_each_state_sample_ahead_of_it(
    port_and_subscription: tuple[int, TelemetrySubscription],
) -> None:
    port, subscription = port_and_subscription
    with Telemetry.open(config(port, state_rate_hz=10.0), LOG) as telemetry:
        await until_subscribed(telemetry)
        for step in range(3):
            telemetry.setpoint({**SETPOINT, "t_s": float(step)})
            telemetry.state({**STATE, "t_s": float(step)}, now_s=step * 0.02)  # one due
        assert telemetry.stats.published == {"setpoint": 1, "state": 1}
        first = await next_matching(subscription, lambda s: s.kind in ("setpoint", "state"))
        second = await next_matching(subscription, lambda s: s.kind in ("setpoint", "state"))
    assert (first.kind, second.kind) == ("setpoint", "state")
    assert [s["t_s"] for s in telemetry_schema.setpoints_in(first.message)] == [0.0]


async def test_a_waiting_publisher_sends_what_it_kept_in_order_when_its_session_opens() -> None:
    port = free_tcp_port()
    with TelemetrySubscription.open(mode="peer", connect=(), listen=(endpoint(port),)) as shore:
        # It connects to the listening subscriber: zenoh's open returns once the two sessions
        # have exchanged their declarations, so nothing sent after it is lost.
        telemetry = Telemetry.waiting(config(0, listen=(), connect=(endpoint(port),)), LOG)
        with telemetry:
            assert telemetry.is_waiting and not telemetry.active
            before_s = time.time()
            telemetry.event("state", "service started", state="waiting_for_autopilot")
            telemetry.mission(MISSION)
            telemetry.setpoint(SETPOINT)
            telemetry.state(STATE, now_s=0.0)  # takes the setpoint batch with it
            telemetry.event("state", "ready -> tracking", state="tracking", previous="ready")
            assert telemetry.stats.published == {}
            await asyncio.sleep(0.2)  # kept, stamped when made: not when sent
            await telemetry.connect_in_background()
            assert telemetry.active and not telemetry.is_waiting
            assert telemetry.stats.published == {
                "event": 2,
                "mission": 1,
                "setpoint": 1,
                "state": 1,
            }
            received = []
            while len(received) < 5:
                sample = await next_matching(shore, lambda s: s.kind in telemetry_schema.KINDS)
                assert sample.valid, sample.problems
                received.append(sample)
    # In order within each kind (zenoh sends state samples at a lower priority than the rest).
    arrived = [(s.kind, s.message["seq"]) for s in received if s.message is not None]
    assert [seq for kind, seq in arrived if kind == "event"] == [0, 1]
    assert sorted(arrived) == [
        ("event", 0),
        ("event", 1),
        ("mission", 0),
        ("setpoint", 0),
        ("state", 0),
    ]
    messages = {(s.kind, s.message["seq"]): s.message for s in received if s.message is not None}
    assert messages["event", 0]["message"] == "service started"
    assert messages["event", 1]["state"] == "tracking"
    stamps = [m["stamp_unix_s"] for m in messages.values()]
    assert all(isinstance(t, float) and before_s <= t < before_s + 0.2 for t in stamps)


async def test_a_waiting_publisher_keeps_the_newest_and_counts_what_it_could_not_send(
    caplog: pytest.LogCaptureFixture,
) -> None:
    with _listening_socket() as busy, caplog.at_level(logging.DEBUG, logger=LOG.name):
        telemetry = Telemetry.waiting(config(busy.getsockname()[1]), LOG)
        for index in range(MAX_WAITING + 5):
            telemetry.event("fault", f"fault {index}")
        assert telemetry.stats.not_sent == 5  # the five oldest
        await telemetry.connect_in_background()  # the port is in use: it cannot open
        assert not telemetry.active and not telemetry.is_waiting
        telemetry.event("fault", "after")  # off now: neither kept nor counted
        telemetry.close()
    assert telemetry.stats.not_sent == MAX_WAITING + 5
    assert telemetry.stats.published == {}
    errors = [r.getMessage() for r in caplog.records if r.levelno == logging.ERROR]
    assert len(errors) == 1 and "zenoh cannot start" in errors[0]


def test_a_waiting_publisher_closed_before_it_opens_counts_what_it_kept() -> None:
    telemetry = Telemetry.waiting(config(free_tcp_port()), LOG)
    telemetry.mission(MISSION)
    telemetry.event("state", "service stopped", state="stopped")
    telemetry.close()
    assert (telemetry.stats.not_sent, telemetry.is_waiting, telemetry.active) == (2, False, False)
    telemetry.connect()  # closed: it stays closed
    assert not telemetry.active


def test_a_payload_json_cannot_carry_is_dropped_counted_and_logged_once(
    caplog: pytest.LogCaptureFixture,
) -> None:
    # The publisher does not check the schema (subscribers and the tests do); it only refuses
    # what would not be JSON at all.
    with Telemetry.open(config(free_tcp_port()), LOG) as telemetry:
        with caplog.at_level(logging.WARNING, logger=LOG.name):
            telemetry.state({**STATE, "x_m": math.nan}, now_s=0.0)
            telemetry.state({**STATE, "y_m": math.inf}, now_s=1.0)
            telemetry.setpoint({**SETPOINT, "surge_m_s": math.nan})
            telemetry.flush_setpoints()
            telemetry.state(STATE, now_s=2.0)
        assert telemetry.stats.unencodable == {"state": 2, "setpoint": 1}
        assert telemetry.stats.published == {"state": 1}
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 2  # one per kind, not one per drop
    assert "dropped a state message that JSON cannot carry" in warnings[0]
    assert "dropped a setpoint message" in warnings[1]


def _listening_socket() -> socket.socket:
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen()
    return sock


@pytest.mark.parametrize(
    ("make_config", "reason"),
    [
        (config, "Address already in use"),
        (lambda busy: config(0, listen=("tcp/not-an-address",)), "expected tcp/HOST:PORT"),
        (
            lambda busy: config(0, connect=("tcp/127.0.0.1:99999",)),
            "connect endpoint 'tcp/127.0.0.1:99999': expected tcp/HOST:PORT",
        ),
        (lambda busy: config(0, listen=("carrier-pigeon/127.0.0.1:7447",)), "carrier-pigeon"),
        (
            lambda busy: config(0, mode="client", listen=(), connect=(endpoint(free_tcp_port()),)),
            "Unable to connect",
        ),
    ],
    ids=["port-in-use", "garbage", "bad-port", "unknown-protocol", "client-router-unreachable"],
)
def test_when_zenoh_cannot_start_the_publisher_is_inactive_and_says_why_once(
    make_config: Callable[[int], TelemetryConfig], reason: str, caplog: pytest.LogCaptureFixture
) -> None:
    with _listening_socket() as busy, caplog.at_level(logging.DEBUG, logger=LOG.name):
        telemetry = Telemetry.open(make_config(busy.getsockname()[1]), LOG)
        assert not telemetry.active
        telemetry.mission(MISSION)
        telemetry.event("fault", "x")
        for step in range(5):
            telemetry.state(STATE, now_s=float(step))
            telemetry.setpoint(SETPOINT)
        telemetry.close()
    assert telemetry.stats.published == {}
    records = [r for r in caplog.records if r.name == LOG.name]
    assert [r.levelno for r in records] == [logging.ERROR]
    text = records[0].getMessage()
    assert "telemetry off, the service flies without it" in text and reason in text
    assert ".rs:" not in text  # no Rust source locations in the message


def test_a_disabled_publisher_does_nothing_and_reports_no_error(
    caplog: pytest.LogCaptureFixture,
) -> None:
    with caplog.at_level(logging.DEBUG, logger=LOG.name):
        telemetry = Telemetry.open(config(free_tcp_port(), enabled=False), LOG)
        telemetry.state(STATE, now_s=0.0)
        telemetry.close()
    assert not telemetry.active
    assert [r.levelno for r in caplog.records if r.name == LOG.name] == [logging.INFO]


async def test_subscribers_report_garbage_and_foreign_payloads_without_losing_them(
    port_and_subscription: tuple[int, TelemetrySubscription],
) -> None:
    port, subscription = port_and_subscription
    with session(listen=(endpoint(port),)) as rogue:

        async def keep_putting_garbage() -> None:
            # Until the subscription has connected, puts go nowhere; repeat until one lands.
            while True:
                rogue.put("uuv/sub9/guidance/other", b"ignored: not a telemetry kind")
                rogue.put("uuv/sub9/guidance/state", b"\xff\x00garbage")
                await asyncio.sleep(0.05)

        putting = asyncio.create_task(keep_putting_garbage())
        garbage = await next_matching(subscription, kind_is("state"))
        putting.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await putting
        rogue.put("uuv/sub9/guidance/event", b'{"kind": "state"}')
        rogue.put("uuv/sub9/guidance/setpoint", b"[1, 2]")
        partial = await next_matching(subscription, kind_is("event"))
        array = await next_matching(subscription, kind_is("setpoint"))
    assert garbage.message is None and garbage.problems[0].startswith("not JSON")
    assert garbage.raw is not None and "garbage" in garbage.raw
    assert partial.message == {"kind": "state"}
    assert "message: required field is missing" in partial.problems
    assert array.problems == ("message: expected an object, got an array",)
    assert array.raw == "[1, 2]"


def test_config_defaults_are_a_loopback_peer() -> None:
    telemetry = read_telemetry(Section({}, "guidance.toml", "telemetry."))
    assert telemetry == TelemetryConfig()
    assert telemetry.listen == ("tcp/127.0.0.1:7447",) and telemetry.mode == "peer"


def test_config_reads_every_key() -> None:
    data = {
        "enabled": False,
        "mode": "client",
        "listen": [],
        "connect": ["tcp/127.0.0.1:7448"],
        "prefix": "fleet/uuv",
        "vehicle": "sub-2",
        "state_rate_hz": 5,
    }
    telemetry = read_telemetry(Section(data, "g.toml", "telemetry."))
    assert telemetry == TelemetryConfig(
        False, "client", (), ("tcp/127.0.0.1:7448",), "fleet/uuv", "sub-2", 5.0
    )


@pytest.mark.parametrize(
    ("data", "key", "problem"),
    [
        ({"mode": "router"}, "telemetry.mode", "must be one of peer, client"),
        ({"vehicle": "sub/1"}, "telemetry.vehicle", "must not contain '/'"),
        ({"vehicle": "sub*"}, "telemetry.vehicle", "must not contain '*'"),
        ({"vehicle": ""}, "telemetry.vehicle", "must not be empty"),
        ({"prefix": "uuv/"}, "telemetry.prefix", "must not start or end with '/'"),
        ({"prefix": "a$b"}, "telemetry.prefix", "must not contain"),
        ({"state_rate_hz": 0}, "telemetry.state_rate_hz", "must be greater than 0"),
        ({"listen": "tcp/127.0.0.1:7447"}, "telemetry.listen", "expected an array of strings"),
        ({"mode": "client"}, "telemetry.connect", "client mode needs at least one"),
        ({"rate_hz": 10}, "telemetry.rate_hz", "unknown key"),
    ],
)
def test_config_errors_name_the_key(data: dict[str, object], key: str, problem: str) -> None:
    with pytest.raises(ConfigError) as caught:
        read_telemetry(Section(data, "g.toml", "telemetry."))
    assert caught.value.key == key
    assert problem in caught.value.problem


@given(
    rate_hz=st.floats(0.5, 100.0),
    gaps=st.lists(st.floats(0.0, 0.5), min_size=1, max_size=300),
)
def test_the_sample_throttle_never_exceeds_its_rate(rate_hz: float, gaps: list[float]) -> None:
    throttle = SampleThrottle(rate_hz)
    now_s, passed = 0.0, []
    for gap in gaps:
        now_s += gap
        if throttle.due(now_s):
            passed.append(now_s)
    for i, start in enumerate(passed):
        # In any window [start, end] at most (end - start) * rate + 2 samples pass.
        for j in range(i, len(passed)):
            assert j - i + 1 <= (passed[j] - start) * rate_hz + 2


@given(
    multiple=st.integers(1, 10),
    jitter=st.lists(st.floats(-0.1, 0.1), min_size=400, max_size=400),
)
def test_a_loop_at_a_multiple_of_the_rate_is_sampled_at_the_full_rate(
    multiple: int, jitter: list[float]
) -> None:
    rate_hz = 10.0
    dt_s = 1.0 / (rate_hz * multiple)
    throttle = SampleThrottle(rate_hz)
    passed = sum(throttle.due((i + j) * dt_s) for i, j in enumerate(jitter))
    expected = len(jitter) / multiple
    assert expected - 1 <= passed <= expected + 1


def test_the_sample_throttle_restarts_after_a_pause_or_a_clock_step_back() -> None:
    throttle = SampleThrottle(10.0)
    assert throttle.due(0.0) and not throttle.due(0.05) and throttle.due(0.1)
    assert throttle.due(5.0)  # after a pause: at once, then every period again
    assert not throttle.due(5.05) and throttle.due(5.1)
    assert throttle.due(1.0)  # clock stepped back
    assert not throttle.due(1.05) and throttle.due(1.1)


def test_the_zenoh_sessions_keep_out_of_shared_memory() -> None:
    # With it on, zenoh maps and locks 16 MB of /dev/shm once a local peer connects.
    config = session_config("peer", ["tcp/127.0.0.1:0"], [])
    assert config.get_json("transport/shared_memory/enabled") == "false"
