"""MAVLink links: one narrow async interface over UDP, TCP, serial and in-memory transports.

A `Link` sends and receives whole MAVLink 2 messages of the ArduPilot dialect. What carries
the bytes is a `Transport`; the same `Link` class serves the service (a client towards the
autopilot), the SITL stub (a server for its "serial ports") and the tests, so code written
against one transport works against every other.

URLs are spelled as `mavutil` spells them:

- `udpin:HOST:PORT`  listen on HOST:PORT, reply to the last peer heard sending a valid
  message (garbage or a frame refused for its signature does not count; what is sent
  before any peer was heard is dropped and counted),
- `udpout:HOST:PORT` send to HOST:PORT, receive the replies,
- `tcp:HOST:PORT`    TCP client (BlueOS 127.0.0.1:5777, ArduPilot SITL 5760/5762),
- `tcpin:HOST:PORT`  TCP server, every connected client hears everything,
- `serial:DEVICE:BAUD` (or `DEVICE,BAUD` / a bare `/dev/...` path) a serial port, raw 8N1.

Noise on the wire (bytes that do not frame, frames whose CRC fails, message ids outside the
dialect, with signing on: unsigned or badly signed frames) is dropped and counted in
`LinkStats`; it never reaches the caller. On UDP a frame never spans datagrams, so every
datagram is parsed afresh: a frame cut short cannot swallow the next datagram's frames.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import termios
import time
import tty
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from guidance.signing import KEY_LENGTH, SignatureChecker, signing_timestamp

MavMessage = Any
"""A pymavlink message object (`mavlink.MAVLink_message`); pymavlink ships no types."""

mavlink_dialect: Any = mavlink
"""The ArduPilot dialect module, for message classes and constants."""

_QUEUE_LIMIT = 4096
_READ_SIZE = 65536


class LinkClosedError(ConnectionError):
    """The transport under a link has closed (peer gone, device unplugged, link closed)."""


class LinkUrlError(ValueError):
    """A link URL that cannot be understood."""


@dataclass
class LinkStats:
    """Counters a link keeps; read them, never reset them."""

    rx_messages: int = 0
    rx_bad_frames: int = 0
    rx_unknown: int = 0
    rx_bytes: int = 0
    rx_dropped_overflow: int = 0
    rx_unsigned_rejected: int = 0  # signing on: unsigned frames refused
    rx_bad_signature: int = 0  # signing on: wrong key, replayed or corrupted signature
    tx_messages: int = 0
    tx_dropped_no_peer: int = 0


class Transport(Protocol):
    """Moves bytes. `read` returns the next chunk (a datagram, or what a stream had)."""

    async def read(self) -> bytes: ...

    def write(self, data: bytes) -> None: ...

    def close(self) -> None: ...


class _ChunkQueue:
    """A bounded queue of received chunks that can be closed; the base of every transport."""

    def __init__(self, stats: LinkStats) -> None:
        self._chunks: asyncio.Queue[bytes | None] = asyncio.Queue(_QUEUE_LIMIT)
        self._stats = stats
        self.closed = False

    def put(self, data: bytes) -> bool:
        """Queue a chunk; False when it was dropped (closed, or the queue is full)."""
        if self.closed:
            return False
        if self._chunks.full():
            self._stats.rx_dropped_overflow += 1
            return False
        self._chunks.put_nowait(data)
        return True

    def end(self) -> None:
        if not self.closed:
            self.closed = True
            with contextlib.suppress(asyncio.QueueFull):
                self._chunks.put_nowait(None)

    async def get(self) -> bytes:
        if self.closed and self._chunks.empty():
            raise LinkClosedError("link closed")
        chunk = await self._chunks.get()
        if chunk is None:
            raise LinkClosedError("link closed")
        return chunk


class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, on_datagram: Callable[[bytes, Any], None]) -> None:
        self._on_datagram = on_datagram

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self._on_datagram(data, addr)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable when nobody listens yet: the link stays up.
        pass


class UdpTransport:
    """UDP, listening (`udpin`) or sending (`udpout`).

    A listening transport replies to the last peer that sent a valid message (the `Link`
    calls `confirm_sender` after parsing one): a stray datagram of garbage, or a frame
    refused for its signature, does not redirect the replies to its sender.
    """

    datagrams = True
    """Every datagram holds whole frames (a frame cut short ends with its datagram)."""

    def __init__(self, stats: LinkStats) -> None:
        self._queue = _ChunkQueue(stats)
        self._stats = stats
        self._transport: asyncio.DatagramTransport | None = None
        self._senders: deque[tuple[str, int]] = deque()
        self._last_sender: tuple[str, int] | None = None
        self.peer: tuple[str, int] | None = None
        self.local_address: tuple[str, int] = ("", 0)

    @classmethod
    async def listen(cls, host: str, port: int, stats: LinkStats) -> UdpTransport:
        self = cls(stats)
        loop = asyncio.get_running_loop()
        transport, _ = await loop.create_datagram_endpoint(
            lambda: _UdpProtocol(self._received), local_addr=(host, port)
        )
        self._transport = transport
        self.local_address = transport.get_extra_info("sockname")[:2]
        return self

    @classmethod
    async def send_to(cls, host: str, port: int, stats: LinkStats) -> UdpTransport:
        self = cls(stats)
        loop = asyncio.get_running_loop()
        transport, _ = await loop.create_datagram_endpoint(
            lambda: _UdpProtocol(self._received), remote_addr=(host, port)
        )
        self._transport = transport
        self.peer = (host, port)
        self.local_address = transport.get_extra_info("sockname")[:2]
        return self

    def _listening(self) -> bool:
        return self._transport is not None and self._transport.get_extra_info("peername") is None

    def _received(self, data: bytes, addr: Any) -> None:
        if self._queue.put(data) and self._listening():
            self._senders.append((addr[0], addr[1]))

    async def read(self) -> bytes:
        data = await self._queue.get()
        self._last_sender = self._senders.popleft() if self._senders else None
        return data

    def confirm_sender(self) -> None:
        """The datagram read last held a valid message: reply to its sender from now on."""
        if self._last_sender is not None:
            self.peer = self._last_sender

    def write(self, data: bytes) -> None:
        if self._transport is None or self._queue.closed:
            raise LinkClosedError("link closed")
        if self._transport.get_extra_info("peername") is not None:
            self._transport.sendto(data)
        elif self.peer is None:
            self._stats.tx_dropped_no_peer += 1
        else:
            self._transport.sendto(data, self.peer)

    def close(self) -> None:
        self._queue.end()
        if self._transport is not None:
            self._transport.close()


class TcpClientTransport:
    """A TCP client; the link closes when the server goes away."""

    def __init__(
        self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter, stats: LinkStats
    ) -> None:
        self._reader = reader
        self._writer = writer
        self._stats = stats
        self._closed = False

    @classmethod
    async def connect(cls, host: str, port: int, stats: LinkStats) -> TcpClientTransport:
        reader, writer = await asyncio.open_connection(host, port)
        return cls(reader, writer, stats)

    async def read(self) -> bytes:
        if self._closed:
            raise LinkClosedError("link closed")
        try:
            data = await self._reader.read(_READ_SIZE)
        except OSError as exc:
            self.close()
            raise LinkClosedError(f"TCP link lost: {exc}") from exc
        if not data:
            self.close()
            raise LinkClosedError("TCP peer closed the connection")
        return data

    def write(self, data: bytes) -> None:
        if self._closed or self._writer.is_closing():
            raise LinkClosedError("link closed")
        self._writer.write(data)

    def close(self) -> None:
        self._closed = True
        self._writer.close()


class TcpServerTransport:
    """A TCP server: every client hears everything, and everything any client sends is read.

    Like an autopilot's TCP port it keeps serving after a client leaves.
    """

    def __init__(self, stats: LinkStats) -> None:
        self._queue = _ChunkQueue(stats)
        self._clients: set[asyncio.StreamWriter] = set()
        self._server: asyncio.Server | None = None
        self.local_address: tuple[str, int] = ("", 0)

    @classmethod
    async def listen(cls, host: str, port: int, stats: LinkStats) -> TcpServerTransport:
        self = cls(stats)
        self._server = await asyncio.start_server(self._serve, host, port)
        self.local_address = self._server.sockets[0].getsockname()[:2]
        return self

    @property
    def client_count(self) -> int:
        return len(self._clients)

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self._clients.add(writer)
        try:
            while data := await reader.read(_READ_SIZE):
                self._queue.put(data)
        except (OSError, asyncio.CancelledError):
            pass  # a client gone, or the loop shutting down: the server serves on
        finally:
            self._clients.discard(writer)
            writer.close()

    async def read(self) -> bytes:
        return await self._queue.get()

    def write(self, data: bytes) -> None:
        if self._queue.closed:
            raise LinkClosedError("link closed")
        for writer in list(self._clients):
            if writer.is_closing():
                self._clients.discard(writer)
            else:
                writer.write(data)

    def close(self) -> None:
        self._queue.end()
        for writer in self._clients:
            writer.close()
        self._clients.clear()
        if self._server is not None:
            self._server.close()


_BAUD_RATES = {
    rate: getattr(termios, f"B{rate}")
    for rate in (9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600, 1500000)
    if hasattr(termios, f"B{rate}")
}


class SerialTransport:
    """A serial device (or a pty) in raw 8N1 mode, read through the event loop."""

    def __init__(self, fd: int, stats: LinkStats) -> None:
        self._fd = fd
        self._queue = _ChunkQueue(stats)
        self._out = bytearray()
        asyncio.get_running_loop().add_reader(fd, self._readable)

    @classmethod
    async def open(cls, device: str, baud: int, stats: LinkStats) -> SerialTransport:
        if baud not in _BAUD_RATES:
            raise LinkUrlError(f"unsupported baud rate {baud} (one of {sorted(_BAUD_RATES)})")
        fd = os.open(device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        try:
            if os.isatty(fd):
                tty.setraw(fd)
                attrs = termios.tcgetattr(fd)
                attrs[4] = attrs[5] = _BAUD_RATES[baud]
                termios.tcsetattr(fd, termios.TCSANOW, attrs)
        except BaseException:
            os.close(fd)
            raise
        return cls(fd, stats)

    def _readable(self) -> None:
        try:
            data = os.read(self._fd, _READ_SIZE)
        except BlockingIOError:
            return
        except OSError:
            self.close()
            return
        if data:
            self._queue.put(data)
        else:
            self.close()

    def _writable(self) -> None:
        try:
            written = os.write(self._fd, self._out)
        except BlockingIOError:
            return
        except OSError:
            self.close()
            return
        del self._out[:written]
        if not self._out:
            asyncio.get_running_loop().remove_writer(self._fd)

    async def read(self) -> bytes:
        return await self._queue.get()

    def write(self, data: bytes) -> None:
        if self._queue.closed:
            raise LinkClosedError("link closed")
        pending = bool(self._out)
        self._out += data
        if not pending:
            asyncio.get_running_loop().add_writer(self._fd, self._writable)

    def close(self) -> None:
        if self._queue.closed:
            return
        self._queue.end()
        loop = asyncio.get_running_loop()
        loop.remove_reader(self._fd)
        loop.remove_writer(self._fd)
        os.close(self._fd)


class MemoryTransport:
    """One end of an in-memory pipe, for unit tests of protocol state machines.

    `loss` in [0, 1] drops that fraction of what this end writes, drawn from `rng`
    (a `random.Random`, so runs repeat from a seed).
    """

    def __init__(self, stats: LinkStats) -> None:
        self._queue = _ChunkQueue(stats)
        self.peer: MemoryTransport | None = None
        self.loss = 0.0
        self.rng: Any = None

    async def read(self) -> bytes:
        return await self._queue.get()

    def write(self, data: bytes) -> None:
        if self._queue.closed:
            raise LinkClosedError("link closed")
        if self.loss > 0.0 and self.rng is not None and self.rng.random() < self.loss:
            return
        if self.peer is not None:
            self.peer._queue.put(data)

    def close(self) -> None:
        self._queue.end()
        if self.peer is not None:
            self.peer._queue.end()


class Link:
    """Whole MAVLink 2 messages over a transport: the one interface every component uses."""

    def __init__(
        self,
        transport: Transport,
        source_system: int,
        source_component: int,
        url: str = "",
        stats: LinkStats | None = None,
    ) -> None:
        self.transport = transport
        self.url = url
        self.stats = stats if stats is not None else LinkStats()
        self.mav: Any = mavlink.MAVLink(None, source_system, source_component)
        self.mav.robust_parsing = True
        self._pending: deque[MavMessage] = deque()
        self._datagrams = bool(getattr(transport, "datagrams", False))
        self._confirm_sender: Callable[[], None] | None = getattr(transport, "confirm_sender", None)

    @property
    def source_system(self) -> int:
        return int(self.mav.srcSystem)

    @property
    def source_component(self) -> int:
        return int(self.mav.srcComponent)

    def send(self, msg: MavMessage) -> None:
        """Pack and send one message now; never blocks. Raises LinkClosedError."""
        self.transport.write(msg.pack(self.mav))
        self.stats.tx_messages += 1

    def enable_signing(
        self,
        secret_key: bytes,
        link_id: int = 0,
        allow_unsigned_ids: frozenset[int] = frozenset(),
    ) -> None:
        """MAVLink 2 signing: sign everything sent, accept only frames signed with
        `secret_key` (and unsigned ones whose message id is in `allow_unsigned_ids`).

        Refused frames are counted in `stats.rx_unsigned_rejected` and
        `stats.rx_bad_signature`. The signature is checked before a frame's timestamp is
        believed (`guidance.signing.SignatureChecker`), so a forged frame cannot block the
        genuine stream. The first timestamp is the wall clock (MAVLink's 2015 epoch).
        """
        if len(secret_key) != KEY_LENGTH:
            raise ValueError(f"a signing key has {KEY_LENGTH} bytes, got {len(secret_key)}")
        if not 0 <= link_id <= 255:
            raise ValueError(f"link id must be 0..255, got {link_id}")
        signing = self.mav.signing
        signing.secret_key = bytes(secret_key)
        signing.link_id = link_id
        signing.timestamp = max(signing.timestamp, signing_timestamp(time.time()))
        signing.sign_outgoing = True
        signing.allow_unsigned_callback = lambda _mav, msg_id: msg_id in allow_unsigned_ids
        self.mav.check_signature = SignatureChecker(self.mav).check

    @property
    def signing(self) -> bool:
        """Whether this link signs and verifies (see `enable_signing`)."""
        return self.mav.signing.secret_key is not None

    def send_bytes(self, data: bytes) -> None:
        """Send raw bytes (already framed, or deliberately not: fault injection)."""
        self.transport.write(data)

    async def recv(self) -> MavMessage:
        """The next valid message. Raises LinkClosedError when the transport closes."""
        while not self._pending:
            data = await self.transport.read()
            self.stats.rx_bytes += len(data)
            if self._datagrams:
                self._new_datagram()
            self._parse(data)
            if self._pending and self._confirm_sender is not None:
                self._confirm_sender()
        return self._pending.popleft()

    def _new_datagram(self) -> None:
        """Forget a frame the previous datagram cut short (counted as bad), so that it cannot
        swallow the frames of this one."""
        mav = self.mav
        if mav.buf_len() > 0:
            self.stats.rx_bad_frames += 1
        mav.buf, mav.buf_index = bytearray(), 0
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2

    def _parse(self, data: bytes) -> None:
        try:
            messages = self.mav.parse_buffer(data) or []
        except Exception:  # pymavlink raises on some malformed frames despite robust mode
            self.stats.rx_bad_frames += 1
            self.mav.buf = bytearray()
            self.mav.buf_index = 0
            return
        for msg in messages:
            kind = msg.get_type()
            if kind == "BAD_DATA" and msg.reason == "Invalid signature":
                signed = msg.data[0] == mavlink.PROTOCOL_MARKER_V2 and msg.data[2] & 1
                if signed:
                    self.stats.rx_bad_signature += 1
                else:
                    self.stats.rx_unsigned_rejected += 1
            elif kind == "BAD_DATA":
                self.stats.rx_bad_frames += 1
            elif kind.startswith("UNKNOWN_"):
                self.stats.rx_unknown += 1
            else:
                self.stats.rx_messages += 1
                self._pending.append(msg)

    def close(self) -> None:
        self.transport.close()


@dataclass(frozen=True)
class LinkAddress:
    """A parsed link URL."""

    scheme: str  # udpin | udpout | tcp | tcpin | serial
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0


def parse_link_url(url: str) -> LinkAddress:
    """Parse a mavutil-style URL; raises LinkUrlError with the reason."""
    text = url.strip()
    if text.startswith("/dev/") or text.startswith("serial:"):
        body = text.removeprefix("serial:")
        device, sep, baud_text = body.rpartition(":") if ":" in body else body.rpartition(",")
        if not sep:
            device, baud_text = body, "115200"
        if not device:
            raise LinkUrlError(f"link {url!r}: no serial device")
        try:
            baud = int(baud_text)
        except ValueError:
            raise LinkUrlError(f"link {url!r}: baud rate {baud_text!r} is not a number") from None
        return LinkAddress("serial", device=device, baud=baud)
    scheme, sep, rest = text.partition(":")
    if not sep:
        raise LinkUrlError(f"link {url!r}: expected SCHEME:HOST:PORT")
    scheme = {"udp": "udpin"}.get(scheme, scheme)
    if scheme not in {"udpin", "udpout", "tcp", "tcpin"}:
        raise LinkUrlError(
            f"link {url!r}: unknown scheme {scheme!r} (udpin, udpout, tcp, tcpin, serial)"
        )
    host, sep, port_text = rest.rpartition(":")
    host = host.strip("[]")
    if not sep or not host:
        raise LinkUrlError(f"link {url!r}: expected {scheme}:HOST:PORT")
    try:
        port = int(port_text)
    except ValueError:
        raise LinkUrlError(f"link {url!r}: port {port_text!r} is not a number") from None
    if not 0 <= port <= 65535:
        raise LinkUrlError(f"link {url!r}: port {port} out of range")
    return LinkAddress(scheme, host=host, port=port)


async def open_transport(address: LinkAddress, stats: LinkStats) -> Transport:
    """Open the transport an address names."""
    match address.scheme:
        case "udpin":
            return await UdpTransport.listen(address.host, address.port, stats)
        case "udpout":
            return await UdpTransport.send_to(address.host, address.port, stats)
        case "tcp":
            return await TcpClientTransport.connect(address.host, address.port, stats)
        case "tcpin":
            return await TcpServerTransport.listen(address.host, address.port, stats)
        case "serial":
            return await SerialTransport.open(address.device, address.baud, stats)
    raise LinkUrlError(f"unknown scheme {address.scheme!r}")


async def open_link(url: str, source_system: int, source_component: int) -> Link:
    """Open a MAVLink 2 link from a mavutil-style URL."""
    stats = LinkStats()
    transport = await open_transport(parse_link_url(url), stats)
    return Link(transport, source_system, source_component, url, stats)


def memory_link_pair(system_a: tuple[int, int], system_b: tuple[int, int]) -> tuple[Link, Link]:
    """Two links joined in memory, for unit tests (set `.transport.loss` to drop packets)."""
    stats_a, stats_b = LinkStats(), LinkStats()
    end_a, end_b = MemoryTransport(stats_a), MemoryTransport(stats_b)
    end_a.peer, end_b.peer = end_b, end_a
    return (
        Link(end_a, *system_a, url="memory:a", stats=stats_a),
        Link(end_b, *system_b, url="memory:b", stats=stats_b),
    )
