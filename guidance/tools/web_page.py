"""The live page of `guidance web`: every vehicle's telemetry in a browser, read only.

A small HTTP/1.1 server on asyncio streams (`PageServer`, `serve`): one request per
connection, answered by `guidance.tools.web_http.route` (GET only, anything else 405), and
the live updates as Server-Sent Events at `api/stream` (a snapshot event, then one update
event per sample) to every browser that follows it, each with a bounded backlog. The state
it serves is `guidance.tools.web_fleet.Fleet`, fed from a telemetry subscription. Nothing it
serves can reach the vehicle: it only subscribes.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

from guidance.telemetry.subscriber import TelemetrySample
from guidance.tools.web_fleet import Fleet
from guidance.tools.web_http import (
    Assets,
    BadRequestError,
    parse_request_head,
    route,
    sse_event,
    text_response,
)

STREAM_CLIENTS_MAX = 32
"""Browsers following the live stream at once; more are answered 503."""
STREAM_BACKLOG_MAX = 2000
"""Updates waiting for one slow browser before its stream is closed (it reconnects and
starts again from a snapshot)."""
STREAM_PING_S = 15.0
"""A comment line goes down an idle stream this often, so proxies keep it open."""
STREAM_RETRY_MS = 2000
"""How long a browser waits before it reconnects a dropped stream."""
HEAD_BYTES_MAX = 16384
"""The longest request head (request line and headers) read."""
HEAD_TIMEOUT_S = 10.0
"""How long a connection may take to send its request head."""


class SampleSource(Protocol):
    """Where samples come from: a `TelemetrySubscription`, or a test's stand-in."""

    async def next(self) -> TelemetrySample: ...


@dataclass(eq=False)
class StreamClient:
    """One browser on the live stream: its backlog of encoded events."""

    backlog: deque[bytes] = field(default_factory=deque)
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    ending: bool = False
    """Set when the stream is to close: the browser fell too far behind, or the server stops."""

    def offer(self, event: bytes) -> None:
        if len(self.backlog) >= STREAM_BACKLOG_MAX:
            self.ending = True
        else:
            self.backlog.append(event)
        self.wake.set()


class PageServer:
    """The HTTP server of the page over `fleet`; `take(sample)` feeds it."""

    def __init__(self, fleet: Fleet, assets: Assets | None = None) -> None:
        self.fleet = fleet
        self.assets = assets or Assets()
        self.clients: set[StreamClient] = set()
        self.port = 0
        self._server: asyncio.Server | None = None
        self._connections: set[asyncio.Task[None]] = set()

    async def start(self, host: str, port: int) -> None:
        """Listen on `host`:`port` (0: any free port; `self.port` says which)."""
        self._server = await asyncio.start_server(
            self._connection, host, port, limit=HEAD_BYTES_MAX
        )
        self.port = int(self._server.sockets[0].getsockname()[1])

    def take(self, sample: TelemetrySample) -> None:
        """Apply one sample and send its update to every browser on the stream."""
        update = self.fleet.apply(sample)
        if update is not None:
            self.publish(sse_event("update", update))

    def forget_gone(self, now_unix_s: float) -> None:
        for name in self.fleet.forget_gone(now_unix_s):
            self.publish(sse_event("removed", {"vehicle": name}))

    def publish(self, event: bytes) -> None:
        for client in self.clients:
            client.offer(event)

    async def close(self) -> None:
        """Stop listening, end the streams, and wait for the connections to close."""
        if self._server is not None:
            self._server.close()
        for client in self.clients:
            client.ending = True
            client.wake.set()
        if self._connections:
            _, stuck = await asyncio.wait(set(self._connections), timeout=HEAD_TIMEOUT_S)
            for task in stuck:
                task.cancel()
        if self._server is not None:
            await self._server.wait_closed()

    async def _connection(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        self._connections.add(task)
        try:
            await self._answer(reader, writer)
        except (ConnectionError, TimeoutError, asyncio.IncompleteReadError):
            pass
        except asyncio.CancelledError:
            # Cancelled by `close` (a connection stuck in a write): asyncio would log the
            # cancelled handler as an error, and there is nothing more to do.
            pass
        finally:
            self._connections.discard(task)
            writer.close()
            with contextlib.suppress(Exception):
                await writer.wait_closed()

    async def _answer(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            async with asyncio.timeout(HEAD_TIMEOUT_S):
                raw = await reader.readuntil(b"\r\n\r\n")
            head = parse_request_head(raw[:-4])
        except asyncio.LimitOverrunError:
            response = text_response(431, "request head too large")
        except BadRequestError as exc:
            response = text_response(exc.status, str(exc))
        else:
            response = route(head, self.fleet, self.assets, self.port)
        if response.stream and len(self.clients) >= STREAM_CLIENTS_MAX:
            response = text_response(503, "too many live streams open; try again later")
        writer.write(response.to_bytes(time.time()))
        await writer.drain()
        if response.stream:
            await self._stream(reader, writer)

    async def _stream(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        client = StreamClient()
        # The snapshot and the registration happen in one step of the loop: no update is
        # lost or sent twice between them.
        client.offer(f"retry: {STREAM_RETRY_MS}\n\n".encode())
        client.offer(sse_event("snapshot", self.fleet.snapshot()))
        self.clients.add(client)
        hung_up = asyncio.create_task(_until_hang_up(reader, client))
        try:
            while not client.ending:
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(STREAM_PING_S):
                        await client.wake.wait()
                client.wake.clear()
                if client.ending and not client.backlog:
                    break
                chunk = b"".join(client.backlog) if client.backlog else b": ping\n\n"
                client.backlog.clear()
                writer.write(chunk)
                await writer.drain()
        finally:
            self.clients.discard(client)
            hung_up.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await hung_up


async def _until_hang_up(reader: asyncio.StreamReader, client: StreamClient) -> None:
    """Read (and drop) whatever a stream's browser sends; end its stream when it hangs up."""
    with contextlib.suppress(ConnectionError):
        while await reader.read(4096):
            pass
    client.ending = True
    client.wake.set()


async def serve(
    source: SampleSource,
    host: str,
    port: int,
    stop: asyncio.Event,
    *,
    prefix: str = "uuv",
    started: asyncio.Future[int] | None = None,
) -> None:
    """Serve the page on `host`:`port`, fed from `source`, until `stop` is set; `started`
    gets the port once it listens."""
    server = PageServer(Fleet(prefix))
    await server.start(host, port)
    if started is not None:
        started.set_result(server.port)

    async def consume() -> None:
        while True:
            server.take(await source.next())

    async def sweep() -> None:
        while True:
            await asyncio.sleep(10.0)
            server.forget_gone(time.time())

    tasks = [asyncio.create_task(consume()), asyncio.create_task(sweep())]
    stopped = asyncio.create_task(stop.wait())
    try:
        await asyncio.wait([stopped, *tasks], return_when=asyncio.FIRST_COMPLETED)
        for task in tasks:
            if task.done():
                task.result()  # the source failed: say why
    finally:
        stopped.cancel()
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        await server.close()
