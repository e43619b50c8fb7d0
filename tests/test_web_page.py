"""The live page of `guidance web` without a browser: the per-vehicle state (vehicles
appearing and going, capped tracks, commands and events), and the HTTP server over a real
loopback socket (the page and its assets with their content types, the snapshot, the live
stream fed by recorded samples and by a real subscription to the test publisher, 405 for
anything but GET, 404 for unknown paths, 400 for what is not HTTP)."""

from __future__ import annotations

import asyncio
import contextlib
import json
import signal
from collections.abc import AsyncIterator, Sequence

import pytest
from telemetry_support import endpoint, finish, reaped, start_publisher
from test_telemetry_tools import MISSION, sample, setpoints, state

from guidance.cli import main as guidance_main
from guidance.telemetry.subscriber import ALIVE, GONE, TelemetrySample, TelemetrySubscription
from guidance.tools import web_http
from guidance.tools.ports import free_tcp_port
from guidance.tools.web_fleet import (
    COMMAND_POINTS_MAX,
    EVENTS_MAX,
    GONE_FORGET_S,
    TRACK_POINTS_MAX,
    Fleet,
)
from guidance.tools.web_http import parse_listen
from guidance.tools.web_page import PageServer, serve

WAIT_S = 30.0


def liveliness(kind: str, vehicle: str = "sub1", at_s: float = 200.0) -> TelemetrySample:
    return TelemetrySample(at_s, f"uuv/{vehicle}/guidance", vehicle, kind, None)


def event(text: str, seq: int = 0) -> TelemetrySample:
    return sample(
        "event",
        {"schema_version": 2, "vehicle": "sub1", "stamp_unix_s": 100.0 + seq, "seq": seq}
        | {"kind": "state", "message": text},
    )


# The page's state.


def test_vehicles_appear_are_marked_gone_and_are_forgotten_long_after() -> None:
    fleet = Fleet()
    assert fleet.apply(liveliness(ALIVE)) == {"vehicle": "sub1", "alive": True}
    fleet.apply(liveliness(ALIVE, "sub2"))
    assert sorted(fleet.snapshot()["vehicles"]) == ["sub1", "sub2"]  # type: ignore[call-overload]
    assert fleet.apply(liveliness(GONE, at_s=300.0)) == {"vehicle": "sub1", "alive": False}
    fleet.apply(sample("state", state(1.0, 2.0, 3.0)))
    assert fleet.boards["sub1"].alive is False  # its last samples still show
    assert fleet.forget_gone(300.0 + GONE_FORGET_S - 1.0) == []
    assert fleet.forget_gone(300.0 + GONE_FORGET_S + 1.0) == ["sub1"]
    assert list(fleet.boards) == ["sub2"]
    fleet.apply(liveliness(ALIVE, at_s=1000.0))  # back again: a fresh board
    assert fleet.boards["sub1"].alive is True and not fleet.boards["sub1"].track_m


def test_a_vehicle_that_comes_back_is_not_forgotten() -> None:
    fleet = Fleet()
    fleet.apply(liveliness(GONE, at_s=0.0))
    fleet.apply(liveliness(ALIVE, at_s=10.0))
    assert fleet.forget_gone(10.0 * GONE_FORGET_S) == []


def test_the_track_grows_with_the_vehicles_motion_and_is_capped() -> None:
    fleet = Fleet()
    update = fleet.apply(sample("state", state(0.0, 1.0, 2.0)))
    assert update is not None and update["track_point"] == [1.0, 2.0]
    assert update["state"]["state"] == "tracking"  # type: ignore[index]
    still = fleet.apply(sample("state", state(0.1, 1.001, 2.0)))  # moved 1 mm: no new point
    assert still is not None and "track_point" not in still
    no_pose = fleet.apply(sample("state", state(0.2, None, None)))
    assert no_pose is not None and "track_point" not in no_pose
    for i in range(TRACK_POINTS_MAX + 10):
        fleet.apply(sample("state", state(float(i), 0.1 * i, 0.0)))
    track = fleet.boards["sub1"].track_m
    assert len(track) == TRACK_POINTS_MAX
    assert track[-1] == (pytest.approx(0.1 * (TRACK_POINTS_MAX + 9)), 0.0)


def test_commands_come_from_the_setpoint_batches_thinned_and_capped() -> None:
    fleet = Fleet()
    update = fleet.apply(sample("setpoint", setpoints({"surge_m_s": 0.1}, {})))
    # Both setpoints were sent at the same stamp: one point per COMMAND_STEP_S of send time.
    assert update == {"vehicle": "sub1", "commands": [[99.9, 0.1, -0.5]]}
    for i in range(COMMAND_POINTS_MAX + 5):
        fleet.apply(sample("setpoint", setpoints({"stamp_unix_s": 100.0 + 0.2 * i})))
    commands = fleet.boards["sub1"].commands
    assert len(commands) == COMMAND_POINTS_MAX
    assert commands[-1] == (pytest.approx(100.0 + 0.2 * (COMMAND_POINTS_MAX + 4)), 0.25, -0.5)


def test_the_mission_events_and_invalid_samples_are_kept() -> None:
    fleet = Fleet()
    assert fleet.apply(sample("mission", MISSION)) == {
        "vehicle": "sub1",
        "mission": [[0.0, 0.0], [4.0, 0.0]],
    }
    for i in range(EVENTS_MAX + 3):
        fleet.apply(event(f"change {i}", i))
    events = fleet.snapshot()["vehicles"]["sub1"]["events"]  # type: ignore[index]
    assert [e["message"] for e in events] == [f"change {i}" for i in range(EVENTS_MAX + 2, 2, -1)]
    broken = TelemetrySample(1.0, "uuv/sub1/guidance/state", "sub1", "state", None, ("bad",))
    assert fleet.apply(broken) == {
        "vehicle": "sub1",
        "invalid": 1,
        "last_problem": "state: bad",
    }
    assert fleet.boards["sub1"].state is None  # an invalid sample changes nothing shown


def test_the_snapshot_is_json_with_every_vehicle_in_name_order() -> None:
    fleet = Fleet()
    for name in ("zeta", "alpha"):
        fleet.apply(sample("state", state(1.0, 1.0, 1.0), vehicle=name))
    snapshot = json.loads(web_http.to_json(fleet.snapshot()))
    assert list(snapshot["vehicles"]) == ["alpha", "zeta"]
    assert snapshot["limits"]["track_points_max"] == TRACK_POINTS_MAX


def test_listen_addresses() -> None:
    assert parse_listen("127.0.0.1:8090") == ("127.0.0.1", 8090)
    assert parse_listen("[::1]:0") == ("::1", 0)
    for bad in ("8090", "127.0.0.1:", "127.0.0.1:http", "127.0.0.1:70000"):
        with pytest.raises(ValueError, match="HOST:PORT"):
            parse_listen(bad)


# The server, over loopback.


async def request(port: int, raw: bytes) -> tuple[int, dict[str, str], bytes]:
    """Send `raw`, read the whole answer: status, headers (lower-case names), body."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    try:
        writer.write(raw)
        await writer.drain()
        async with asyncio.timeout(WAIT_S):
            answer = await reader.read()
    finally:
        writer.close()
    head, _, body = answer.partition(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    headers = dict(line.split(": ", 1) for line in lines[1:])
    headers = {name.lower(): value for name, value in headers.items()}
    assert len(body) == int(headers["content-length"])
    return int(lines[0].split(" ")[1]), headers, body


async def get(port: int, path: str, method: str = "GET") -> tuple[int, dict[str, str], bytes]:
    return await request(port, f"{method} {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n".encode())


@contextlib.asynccontextmanager
async def page_server(fleet: Fleet | None = None) -> AsyncIterator[PageServer]:
    server = PageServer(fleet or Fleet())
    await server.start("127.0.0.1", 0)
    try:
        yield server
    finally:
        await server.close()


async def test_the_page_and_its_assets_are_served_with_their_content_types() -> None:
    async with page_server() as server:
        status, headers, body = await get(server.port, "/")
        assert status == 200
        assert headers["content-type"] == "text/html; charset=utf-8"
        assert b'<script src="app.js">' in body and b"uPlot.iife.min.js" in body
        assert headers["x-content-type-options"] == "nosniff"
        for path, content_type, inside in (
            ("/app.js", "text/javascript; charset=utf-8", b"EventSource"),
            ("/app.css", "text/css; charset=utf-8", b".vehicle"),
            ("/uplot/uPlot.iife.min.js", "text/javascript; charset=utf-8", b"uPlot"),
            ("/uplot/uPlot.min.css", "text/css; charset=utf-8", b".uplot"),
            ("/uplot/LICENSE", "text/plain; charset=utf-8", b"MIT License"),
            ("/?from=blueos", "text/html; charset=utf-8", b"<!doctype html>"),
        ):
            status, headers, body = await get(server.port, path)
            assert (status, headers["content-type"]) == (200, content_type), path
            assert inside in body, path


async def test_only_get_is_answered_and_unknown_paths_are_not_found() -> None:
    async with page_server() as server:
        for method in ("POST", "PUT", "DELETE", "PATCH", "HEAD", "OPTIONS"):
            for path in ("/", "/api/stream", "/api/fleet", "/nowhere"):
                status, headers, _ = await get(server.port, path, method)
                assert status == 405, (method, path)
                assert headers["allow"] == "GET"
        posted = b"POST /api/fleet HTTP/1.1\r\nContent-Length: 4\r\n\r\narm!"
        assert (await request(server.port, posted))[0] == 405
        for path in ("/nowhere", "/../pyproject.toml", "/web_page.py", "/uplot/"):
            assert (await get(server.port, path))[0] == 404, path
        assert (await request(server.port, b"hello\r\n\r\n"))[0] == 400
        assert (await request(server.port, b"GET / SMTP/1.0\r\n\r\n"))[0] == 400
        huge = b"GET / HTTP/1.1\r\nX: " + b"a" * 20000 + b"\r\n\r\n"
        assert (await request(server.port, huge))[0] == 431


async def test_the_snapshot_and_the_blueos_registration_are_json() -> None:
    fleet = Fleet()
    fleet.apply(sample("mission", MISSION))
    async with page_server(fleet) as server:
        status, headers, body = await get(server.port, "/api/fleet")
        assert (status, headers["content-type"]) == (200, "application/json")
        assert json.loads(body)["vehicles"]["sub1"]["mission"] == [[0.0, 0.0], [4.0, 0.0]]
        status, _, body = await get(server.port, "/register_service")
        assert status == 200
        service = json.loads(body)
        assert service["name"] and service["works_in_relative_paths"] is True


async def read_events(
    reader: asyncio.StreamReader, until: int
) -> list[tuple[str, dict[str, object]]]:
    """The first `until` events of a Server-Sent Events stream (after its head)."""
    events: list[tuple[str, dict[str, object]]] = []
    name = ""
    async with asyncio.timeout(WAIT_S):
        while len(events) < until:
            line = (await reader.readline()).decode().rstrip("\n")
            if line.startswith("event: "):
                name = line[len("event: ") :]
            elif line.startswith("data: "):
                events.append((name, json.loads(line[len("data: ") :])))
    return events


async def open_stream(port: int) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    writer.write(
        b"GET /api/stream HTTP/1.1\r\nHost: 127.0.0.1\r\nAccept: text/event-stream\r\n\r\n"
    )
    head = await reader.readuntil(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 200 OK\r\n")
    assert b"Content-Type: text/event-stream; charset=utf-8\r\n" in head
    return reader, writer


class Replay:
    """A recorded subscription: its samples, handed out when released."""

    def __init__(self, samples: Sequence[TelemetrySample]) -> None:
        self.samples = list(samples)
        self.go = asyncio.Event()

    async def next(self) -> TelemetrySample:
        await self.go.wait()
        if not self.samples:
            await asyncio.Event().wait()  # nothing more: as quiet as a real one
        return self.samples.pop(0)


async def test_the_stream_starts_with_a_snapshot_and_carries_every_update_in_order() -> None:
    recorded = [
        liveliness(ALIVE),
        sample("mission", MISSION),
        sample("state", state(1.0, 0.0, 0.0)),
        sample("setpoint", setpoints({})),
        sample("state", state(1.1, 0.5, 0.0)),
        event("ready -> tracking"),
        liveliness(GONE),
    ]
    expected_fleet = Fleet()
    expected = [expected_fleet.apply(s) for s in recorded]
    replay = Replay(recorded)
    stop = asyncio.Event()
    started: asyncio.Future[int] = asyncio.get_running_loop().create_future()
    serving = asyncio.create_task(serve(replay, "127.0.0.1", 0, stop, started=started))
    port = await started
    reader, writer = await open_stream(port)
    try:
        snapshot = await read_events(reader, 1)
        assert snapshot == [("snapshot", json.loads(web_http.to_json(Fleet().snapshot())))]
        replay.go.set()
        updates = await read_events(reader, len(recorded))
        assert [name for name, _ in updates] == ["update"] * len(recorded)
        assert [data for _, data in updates] == json.loads(web_http.to_json(expected))
        # A browser that connects now gets the same state as a snapshot.
        late_reader, late_writer = await open_stream(port)
        late = await read_events(late_reader, 1)
        assert late[0][1] == json.loads(web_http.to_json(expected_fleet.snapshot()))
        late_writer.close()
    finally:
        writer.close()
        stop.set()
        await serving


async def test_a_browser_that_hangs_up_leaves_the_stream() -> None:
    async with page_server() as server:
        reader, writer = await open_stream(server.port)
        await read_events(reader, 1)
        assert len(server.clients) == 1
        writer.close()
        async with asyncio.timeout(WAIT_S):
            while server.clients:
                await asyncio.sleep(0.02)
        server.take(liveliness(ALIVE))  # nobody left to send to: nothing breaks


async def test_the_stream_carries_a_real_subscriptions_flight() -> None:
    # The test publisher flies its short mission and publishes as the service does; the
    # page's stream must show the mission, the vehicle tracking along it, and its events.
    port = free_tcp_port()
    publisher = start_publisher(
        "--listen", endpoint(port), "--wait-for-subscriber", "--duration", "60"
    )
    with reaped(publisher):
        subscription = TelemetrySubscription.open(mode="peer", connect=[endpoint(port)])
        stop = asyncio.Event()
        started: asyncio.Future[int] = asyncio.get_running_loop().create_future()
        with subscription:
            serving = asyncio.create_task(
                serve(subscription, "127.0.0.1", 0, stop, started=started)
            )
            reader, writer = await open_stream(await started)
            seen: dict[str, set[object]] = {"alive": set(), "state": set(), "event": set()}
            mission: object = None
            track_points = 0
            try:
                async with asyncio.timeout(WAIT_S):
                    while not ("done" in seen["state"] and mission and track_points > 10):
                        ((name, data),) = await read_events(reader, 1)
                        if name == "snapshot":
                            vehicles = data["vehicles"]
                            assert isinstance(vehicles, dict)
                            if "sub1" in vehicles:
                                seen["alive"].add(vehicles["sub1"]["alive"])
                            continue
                        assert data["vehicle"] == "sub1"
                        mission = data.get("mission", mission)
                        track_points += "track_point" in data
                        if "alive" in data:
                            seen["alive"].add(data["alive"])
                        if isinstance(data.get("state"), dict):
                            seen["state"].add(data["state"]["state"])  # type: ignore[index]
                        if isinstance(data.get("event"), dict):
                            seen["event"].add(data["event"]["message"])  # type: ignore[index]
            except TimeoutError:
                raise AssertionError(
                    f"seen {seen}, mission {mission}, {track_points} points"
                ) from None
            finally:
                writer.close()
                stop.set()
                await serving
        finish(publisher, signal.SIGINT)
    assert mission == [[0.0, 0.0], [3.0, 0.0], [3.0, 2.0]]
    assert seen["alive"] == {True}
    assert {"tracking", "done"} <= seen["state"]


def test_the_command_refuses_a_listen_address_it_cannot_use(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert guidance_main(["web", "--listen", "nowhere"]) == 2
    assert "--listen wants HOST:PORT" in capsys.readouterr().err


def test_the_command_keeps_zenohs_listen_endpoints_apart(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with pytest.raises(SystemExit):
        guidance_main(["web", "--help"])
    out = capsys.readouterr().out
    assert "--zenoh-listen ENDPOINT" in out and "--listen HOST:PORT" in out
    assert "127.0.0.1:8090" in out
