"""The start-up floor of `guidance run`: CPython with the standard library the daemon is built
on, and nothing of the project's or pymavlink's, to its first datagram.

    python benchmarks/startup_floor.py PORT

Imports the standard modules the daemon imports before its first datagram (asyncio, logging,
tomllib, dataclasses, pathlib, argparse, json, struct, enum), reads a TOML document, and
sends one UDP datagram to 127.0.0.1:PORT from an asyncio datagram endpoint, with `ssl` and
`_hashlib` kept out as the daemon keeps them. `service_resources.py` times the launch to the
datagram's arrival beside the service's own launch to its first datagram.
"""

from __future__ import annotations

import sys

sys.modules["ssl"] = None  # type: ignore[assignment]
sys.modules["_hashlib"] = None  # type: ignore[assignment]

import argparse  # noqa: E402
import asyncio  # noqa: E402
import dataclasses  # noqa: E402
import enum  # noqa: E402
import json  # noqa: E402
import logging  # noqa: E402
import pathlib  # noqa: E402
import struct  # noqa: E402
import tomllib  # noqa: E402

CONFIG = '[autopilot]\nlink = "udpout:127.0.0.1:14550"\npose_rate_hz = 50.0\n'


async def main(port: int) -> None:
    config = tomllib.loads(CONFIG)
    logging.getLogger("floor").debug("%s", json.dumps(config))
    assert dataclasses and enum and argparse and pathlib
    loop = asyncio.get_running_loop()
    transport, _ = await loop.create_datagram_endpoint(
        asyncio.DatagramProtocol, remote_addr=("127.0.0.1", port)
    )
    transport.sendto(struct.pack("<I", 1))
    transport.close()


if __name__ == "__main__":
    asyncio.run(main(int(sys.argv[1])))
