"""The floors the service's pose-to-setpoint latency is compared against, one process each:

    python benchmarks/echo_peer.py udp       # recvfrom / sendto the same bytes (the machine)
    python benchmarks/echo_peer.py mavlink   # blocking socket; parse one LOCAL_POSITION_NED,
                                             # pack one SET_POSITION_TARGET_LOCAL_NED (pymavlink)
    python benchmarks/echo_peer.py asyncio   # the same in an asyncio datagram protocol
    python benchmarks/echo_peer.py link      # the same through guidance.link (queue, Link.recv)
    python benchmarks/echo_peer.py controller  # the same, and the shipped controller's step
                                               # on each pose gives the setpoint's command

Each binds a free loopback UDP port, prints `echo: ready PORT`, and answers until SIGTERM.
The setpoint is built with `guidance.protocol.setpoints.surge_yaw_rate_setpoint`, as the
service does. `controller` is the least a service that flies the paper's controller on every
pose has to do: the link echo and one step of the shipped default controller (`extended`,
the embedded defaults' gains and limits) along a straight 10 km leg.
"""

from __future__ import annotations

import asyncio
import socket
import sys
import time
from typing import Any, cast

from guidance.config.settings import load_config
from guidance.control.factory import make_controller
from guidance.control.path import ReferencePath
from guidance.control.values import Command, Pose
from guidance.link import MavMessage, open_link
from guidance.link import mavlink_dialect as m
from guidance.protocol import setpoints

LOOPBACK = "127.0.0.1"
KINDS = ("udp", "mavlink", "asyncio", "link", "controller")


def setpoint_for(pose: MavMessage) -> MavMessage:
    return setpoints.surge_yaw_rate_setpoint(pose.time_boot_ms, (1, 1), Command(pose.x, pose.y))


def new_mavlink() -> Any:
    mav = m.MAVLink(None, 1, 191)
    mav.robust_parsing = True
    return mav


def bound_socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((LOOPBACK, 0))
    print(f"echo: ready {sock.getsockname()[1]}", flush=True)
    return sock


def udp_echo() -> None:
    sock = bound_socket()
    while True:
        data, addr = sock.recvfrom(2048)
        sock.sendto(data, addr)


def mavlink_echo() -> None:
    sock = bound_socket()
    mav = new_mavlink()
    while True:
        data, addr = sock.recvfrom(2048)
        for msg in mav.parse_buffer(data) or []:
            if msg.get_msgId() == m.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                sock.sendto(setpoint_for(msg).pack(mav), addr)


class _EchoProtocol(asyncio.DatagramProtocol):
    def __init__(self) -> None:
        self.mav = new_mavlink()
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        # asyncio's selector transport does not subclass DatagramTransport on 3.11
        self.transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: Any) -> None:
        assert self.transport is not None
        for msg in self.mav.parse_buffer(data) or []:
            if msg.get_msgId() == m.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                self.transport.sendto(setpoint_for(msg).pack(self.mav), addr)


async def asyncio_echo() -> None:
    loop = asyncio.get_running_loop()
    await loop.create_datagram_endpoint(_EchoProtocol, sock=bound_socket())
    await asyncio.Event().wait()


async def link_echo() -> None:
    link = await open_link(f"udpin:{LOOPBACK}:0", 1, 191)
    print(f"echo: ready {link.transport.local_address[1]}", flush=True)  # type: ignore[attr-defined]
    while True:
        msg = await link.recv()
        if msg.get_msgId() == m.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            link.send(setpoint_for(msg))


async def controller_echo() -> None:
    config = load_config(None)
    controller = make_controller(
        config.controller.name, config.controller.gains, config.limits, config.controller.extended
    )
    link = await open_link(f"udpin:{LOOPBACK}:0", 1, 191)
    print(f"echo: ready {link.transport.local_address[1]}", flush=True)  # type: ignore[attr-defined]
    started = False
    while True:
        msg = await link.recv()
        if msg.get_msgId() == m.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            pose, t_s = Pose(msg.x, msg.y, 0.0), time.monotonic()
            if not started:
                path = ReferencePath([(msg.x, msg.y), (msg.x + 10_000.0, msg.y)], 0.5)
                controller.start(path, pose, t_s)
                started = True
            command = controller.step(pose, t_s)
            link.send(setpoints.surge_yaw_rate_setpoint(msg.time_boot_ms, (1, 1), command))


def main() -> None:
    kind = sys.argv[1] if len(sys.argv) == 2 else ""
    if kind not in KINDS:
        sys.exit(f"usage: echo_peer.py {{{','.join(KINDS)}}}")
    if kind == "udp":
        udp_echo()
    elif kind == "mavlink":
        mavlink_echo()
    else:
        peers = {"asyncio": asyncio_echo, "link": link_echo, "controller": controller_echo}
        asyncio.run(peers[kind]())


if __name__ == "__main__":
    main()
