"""The link layer over real sockets and a pty: framing, noise, URLs, reconnect."""

from __future__ import annotations

import asyncio
import os
import random

import pytest

from guidance.link import (
    Link,
    LinkClosedError,
    LinkUrlError,
    memory_link_pair,
    open_link,
    parse_link_url,
)
from guidance.link import mavlink_dialect as m


def heartbeat(kind: int = 18) -> object:
    return m.MAVLink_heartbeat_message(kind, 8, 0, 0, 4, 3)


async def recv(link: Link, timeout_s: float = 2.0) -> object:
    return await asyncio.wait_for(link.recv(), timeout_s)


async def test_udp_in_replies_to_last_peer() -> None:
    server = await open_link("udpin:127.0.0.1:0", 1, 1)
    port = server.transport.local_address[1]  # type: ignore[attr-defined]
    server.send(heartbeat(12))  # nobody heard yet: dropped and counted
    assert server.stats.tx_dropped_no_peer == 1
    client = await open_link(f"udpout:127.0.0.1:{port}", 1, 191)
    client.send(heartbeat())
    got = await recv(server)
    assert got.get_type() == "HEARTBEAT"  # type: ignore[attr-defined]
    assert (got.get_srcSystem(), got.get_srcComponent()) == (1, 191)  # type: ignore[attr-defined]
    server.send(heartbeat(12))
    reply = await recv(client)
    assert reply.type == 12  # type: ignore[attr-defined]
    client.close()
    server.close()


async def test_tcp_server_and_client_survive_garbage() -> None:
    server = await open_link("tcpin:127.0.0.1:0", 1, 1)
    port = server.transport.local_address[1]  # type: ignore[attr-defined]
    client = await open_link(f"tcp:127.0.0.1:{port}", 1, 191)
    noise = random.Random(1).randbytes(5000)
    client.send_bytes(noise)
    # A bogus frame start in the noise may swallow up to 280 bytes of real frames.
    for _ in range(20):
        client.send(heartbeat())
    got = await recv(server)
    assert got.get_type() == "HEARTBEAT"  # type: ignore[attr-defined]
    assert server.stats.rx_bad_frames + server.stats.rx_unknown > 0
    await asyncio.sleep(0.05)
    server.send(heartbeat(12))
    assert (await recv(client)).type == 12  # type: ignore[attr-defined]
    server.close()
    with pytest.raises(LinkClosedError):
        await recv(client)
    client.close()


async def test_serial_over_pty() -> None:
    controller_fd, device_fd = os.openpty()
    device = os.ttyname(device_fd)
    link = await open_link(f"serial:{device}:115200", 1, 191)
    other = m.MAVLink(None, 1, 1)
    os.write(controller_fd, heartbeat(12).pack(other))  # type: ignore[attr-defined]
    assert (await recv(link)).type == 12  # type: ignore[attr-defined]
    link.send(heartbeat())
    await asyncio.sleep(0.05)
    parsed = other.parse_buffer(os.read(controller_fd, 1024))
    assert parsed and parsed[0].type == 18
    link.close()
    os.close(controller_fd)
    os.close(device_fd)


async def test_memory_pair_with_loss_is_reproducible() -> None:
    def run(seed: int) -> int:
        a, b = memory_link_pair((1, 191), (1, 1))
        a.transport.loss = 0.5  # type: ignore[attr-defined]
        a.transport.rng = random.Random(seed)  # type: ignore[attr-defined]
        for _ in range(200):
            a.send(heartbeat())
        return b.transport._queue._chunks.qsize()  # type: ignore[attr-defined]

    delivered = run(7)
    assert 60 < delivered < 140
    assert run(7) == delivered


@pytest.mark.parametrize(
    ("url", "scheme", "where"),
    [
        ("udpin:127.0.0.1:14551", "udpin", ("127.0.0.1", 14551)),
        ("udpout:127.0.0.1:14550", "udpout", ("127.0.0.1", 14550)),
        ("udp:127.0.0.1:14550", "udpin", ("127.0.0.1", 14550)),
        ("tcp:127.0.0.1:5777", "tcp", ("127.0.0.1", 5777)),
        ("tcpin:[::1]:5760", "tcpin", ("::1", 5760)),
    ],
)
def test_parse_network_urls(url: str, scheme: str, where: tuple[str, int]) -> None:
    address = parse_link_url(url)
    assert (address.scheme, address.host, address.port) == (scheme, *where)


def test_parse_serial_urls() -> None:
    assert parse_link_url("serial:/dev/ttyACM0:57600").baud == 57600
    assert parse_link_url("/dev/ttyUSB0,921600").device == "/dev/ttyUSB0"
    assert parse_link_url("/dev/serial0").baud == 115200


@pytest.mark.parametrize(
    ("url", "problem"),
    [
        ("ftp:127.0.0.1:1", "unknown scheme"),
        ("udpin:127.0.0.1", "expected"),
        ("tcp:127.0.0.1:http", "not a number"),
        ("tcp:127.0.0.1:70000", "out of range"),
        ("serial:/dev/ttyS0:fast", "not a number"),
    ],
)
def test_bad_urls_say_why(url: str, problem: str) -> None:
    with pytest.raises(LinkUrlError, match=problem):
        parse_link_url(url)
