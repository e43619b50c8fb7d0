"""How long the mission client takes to move a mission over loopback UDP.

Uploads a mission of N items (home included) with `guidance.protocol.mission_client` and downloads
it back (the client's default window of outstanding requests), against the SITL stub:

- as a separate process (`python -m sitl`), which stores at most 655 items like the
  real ArduSub SITL (600 items: 2.5 s with MAVSDK, 3.1-3.5 s with a
  pymavlink client, over TCP on the real SITL);
- in this process (one event loop for both ends), with room for 1000 items.

Prints the median and worst of a few rounds per size.

    .venv/bin/python benchmarks/mission_download.py
"""

from __future__ import annotations

import asyncio
import statistics
import time

from guidance.link import client_url, open_link
from guidance.protocol.geodesy import GeoPoint
from guidance.protocol.mission import MissionItem, mission_items_from_local
from guidance.protocol.mission_client import download_mission, upload_mission
from sitl import SitlConfig, SitlVehicle
from sitl.process import SitlProcess

ORIGIN = GeoPoint(-35.363261, 149.165230, 0.0)
ROUNDS = 5
COMPANION = (1, 191)
AUTOPILOT = (1, 1)


def items_of(count: int) -> list[MissionItem]:
    points = [(float(i % 25), float(i // 25)) for i in range(1, count)]
    return mission_items_from_local(points, ORIGIN)


async def measure(served_url: str, count: int) -> tuple[list[float], list[float]]:
    link = await open_link(client_url(served_url), *COMPANION)
    uploads, downloads = [], []
    try:
        for _ in range(ROUNDS):
            began = time.perf_counter()
            await upload_mission(link, *AUTOPILOT, items_of(count))
            uploads.append(time.perf_counter() - began)
            began = time.perf_counter()
            items = await download_mission(link, *AUTOPILOT)
            downloads.append(time.perf_counter() - began)
            assert len(items) == count
    finally:
        link.close()
    return uploads, downloads


def report(where: str, count: int, uploads: list[float], downloads: list[float]) -> None:
    def figure(values: list[float]) -> str:
        return (
            f"median {statistics.median(values) * 1e3:8.1f} ms, worst {max(values) * 1e3:8.1f} ms"
        )

    print(f"{where:10s} {count:5d} items  upload {figure(uploads)}  download {figure(downloads)}")


async def main() -> None:
    stub = await SitlProcess.launch("--link", "udpin:127.0.0.1:0")
    try:
        for count in (10, 100, 600):
            report("subprocess", count, *await measure(stub.links[0], count))
    finally:
        await stub.stop()
    config = SitlConfig(links=("udpin:127.0.0.1:0",), mission_max_count=1001)
    async with SitlVehicle(config) as sim:
        for count in (10, 100, 1000):
            report("in-process", count, *await measure(sim.bound_addresses[0], count))


if __name__ == "__main__":
    asyncio.run(main())
