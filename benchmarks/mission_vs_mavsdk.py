"""Mission download time: the service's mission client
(`guidance.protocol.mission_client.download_mission`, the spec's timeouts) with one request
at a time (window 1) and with its default window of outstanding requests, against MAVSDK's
MissionRaw download, of the same mission from the same autopilot, in the same run.

1. The SITL stub process (`python -m sitl`) over loopback UDP, 10, 100 and 1000 waypoints
   (plus home): the stub serves two UDP links, one for each client library, and stores up
   to 1001 items (its `[mission] max_count`, 655 by default like ArduSub's SITL, is raised
   in a configuration file). Each size gives median and p99 of each client, its ratio to
   MAVSDK, and a least-squares line through the medians: time = fixed + items x per item.
2. The real ArduSub SITL (`guidance.tools.ardusub_sitl`; `--ardusub LAUNCHER` or
   `ARDUSUB_SITL`), instance 9 (TCP 5850-5853) at speedup 1: a 600-item mission (its limit
   is about 655) uploaded once, MAVSDK on SERIAL2 and this client on SERIAL1. Skipped, with
   the reason, when no SITL is named, and by `--quick`.

The mission is uploaded once per size; the clients then take turns, round after round, each
round begun by the next client in turn, so a load from elsewhere falls on all alike. Every
download is checked to return the mission that was uploaded.

    .venv/bin/python benchmarks/mission_vs_mavsdk.py [--quick] [--ardusub LAUNCHER]
"""

from __future__ import annotations

import argparse
import asyncio
import functools
import os
import tempfile
import time
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from benchlib import LOOPBACK, Spread, load_line, options

from guidance.link import Link, open_link, parse_link_url
from guidance.protocol.geodesy import GeoPoint
from guidance.protocol.mission import MissionError, MissionItem, mission_items_from_local
from guidance.protocol.mission_client import DOWNLOAD_WINDOW, download_mission, upload_mission
from guidance.tools.ardusub_sitl import ArduSubSitl, SitlNotFoundError, sitl_from_environment
from guidance.tools.ground_station import GroundStation
from sitl.process import SitlProcess

ORIGIN = GeoPoint(-35.363261, 149.165230, 0.0)  # the stub's default home
MAX_ITEMS = 1001
STUB_CONFIG = f"""\
[links]
urls = ["udpin:{LOOPBACK}:0", "udpin:{LOOPBACK}:0"]
[mission]
max_count = {MAX_ITEMS}
"""
WINDOWS = (1, DOWNLOAD_WINDOW)
MAVSDK = "MAVSDK MissionRaw"
SITL_INSTANCE = 9
SITL_WAYPOINTS = 599  # 600 items with home
SITL_ROUNDS = 5
SITL_BOOT_S = 60.0  # from start to a mission it accepts: about 5 s here

Download = Callable[[], Awaitable[list[MissionItem]]]


def label(window: int) -> str:
    return f"ours, window {window}"


def survey(waypoints: int) -> list[MissionItem]:
    """`waypoints` waypoints on a 25 m-wide grid, plus home (seq 0)."""
    points = [(float(i % 25), float(i // 25)) for i in range(1, waypoints + 1)]
    return mission_items_from_local(points, ORIGIN)


def essentials(items: list[MissionItem]) -> list[tuple[int, int, int, int]]:
    """What must survive the round trip (seq 0 is the autopilot's own home, not compared)."""
    return [(item.seq, item.command, item.x, item.y) for item in items[1:]]


def served_port(url: str) -> int:
    return parse_link_url(url).port


def clients(ours: Link, gcs: GroundStation) -> dict[str, Download]:
    """Every client under test by its label: this one at each window, and MAVSDK."""
    downloads: dict[str, Download] = {
        label(window): functools.partial(download_mission, ours, 1, 1, window=window)
        for window in WINDOWS
    }
    downloads[MAVSDK] = gcs.download_mission
    return downloads


async def take_turns(
    downloads: dict[str, Download], uploaded: list[MissionItem], rounds: int
) -> dict[str, Spread]:
    """Milliseconds per download of each client, the clients taking turns."""
    times_ms: dict[str, list[float]] = {name: [] for name in downloads}
    names = list(downloads)
    for round_index in range(rounds):
        shift = round_index % len(names)
        for name in names[shift:] + names[:shift]:
            began = time.perf_counter()
            items = await downloads[name]()
            times_ms[name].append((time.perf_counter() - began) * 1000.0)
            if essentials(items) != essentials(uploaded):
                raise RuntimeError(f"{name}: {len(uploaded)} items came back wrong")
    return {name: Spread.of(values) for name, values in times_ms.items()}


@dataclass(frozen=True)
class Line:
    """time = fixed_ms + items x per_item_ms, least squares."""

    per_item_ms: float
    fixed_ms: float

    @classmethod
    def fit(cls, items: Sequence[float], times_ms: Sequence[float]) -> Line:
        mean_x, mean_y = sum(items) / len(items), sum(times_ms) / len(times_ms)
        spread_x = sum((x - mean_x) ** 2 for x in items)
        slope = sum((x - mean_x) * (y - mean_y) for x, y in zip(items, times_ms, strict=True))
        per_item_ms = slope / spread_x
        return cls(per_item_ms, mean_y - per_item_ms * mean_x)


def print_sizes(results: dict[int, dict[str, Spread]]) -> None:
    for waypoints, spreads in results.items():
        mavsdk = spreads[MAVSDK].median
        for index, (name, spread) in enumerate(spreads.items()):
            size = f"{waypoints:5d} waypoints" if index == 0 else ""
            ratio = "" if name == MAVSDK else f"  / MAVSDK {spread.median / mavsdk:4.2f}"
            print(f"  {size:15s}  {name:18s} {spread.text('ms', 1, 7)}{ratio}")


def print_lines(results: dict[int, dict[str, Spread]]) -> None:
    sizes = list(results)
    if len(sizes) < 2:
        return
    items = [waypoints + 1 for waypoints in sizes]
    names = list(results[sizes[0]])
    over = ", ".join(str(n) for n in items)
    print(f"  time = fixed + items x per item, least squares through the medians ({over} items):")
    for name in names:
        line = Line.fit(items, [results[size][name].median for size in sizes])
        what = "MAVSDK" if name == MAVSDK else name.replace("ours", "this client")
        print(f"    {what:26s} per item {line.per_item_ms:6.3f} ms  fixed {line.fixed_ms:6.2f} ms")


async def measure_stub(
    sizes: Sequence[int], rounds: dict[int, int]
) -> dict[int, dict[str, Spread]]:
    with tempfile.TemporaryDirectory(prefix="bench-mission-") as tmp:
        config = Path(tmp) / "sitl.toml"
        config.write_text(STUB_CONFIG)
        async with SitlProcess(["--config", str(config)]) as stub:
            links = stub.links
            ours = await open_link(f"udpout:{LOOPBACK}:{served_port(links[0])}", 255, 190)
            try:
                async with GroundStation(f"udpout://{LOOPBACK}:{served_port(links[1])}") as gcs:
                    results = {}
                    for size in sizes:
                        uploaded = survey(size)
                        await upload_mission(ours, 1, 1, uploaded)
                        results[size] = await take_turns(clients(ours, gcs), uploaded, rounds[size])
                    return results
            finally:
                ours.close()


async def connect_when_listening(url: str, timeout_s: float) -> Link:
    async with asyncio.timeout(timeout_s):
        while True:
            try:
                return await open_link(url, 255, 190)
            except OSError:
                await asyncio.sleep(0.1)


async def upload_when_ready(link: Link, items: list[MissionItem], timeout_s: float) -> None:
    """Upload once the SITL takes a mission (it has room for none until it is ready)."""
    async with asyncio.timeout(timeout_s):
        while True:
            try:
                await upload_mission(link, 1, 1, items)
                return
            except MissionError as exc:
                if "NO_SPACE" not in str(exc):
                    raise
                await asyncio.sleep(0.5)


async def measure_ardusub(sitl_path: Path, rounds: int) -> dict[str, Spread]:
    with (
        tempfile.TemporaryDirectory(prefix="bench-ardusub-") as workdir,
        ArduSubSitl(sitl_path, SITL_INSTANCE, speedup=1.0, workdir=Path(workdir)) as sitl,
    ):
        ours = await connect_when_listening(f"tcp:{LOOPBACK}:{sitl.ports.serial1}", SITL_BOOT_S)
        try:
            uploaded = survey(SITL_WAYPOINTS)
            await upload_when_ready(ours, uploaded, SITL_BOOT_S)
            async with GroundStation(f"tcpout://{LOOPBACK}:{sitl.ports.serial2}") as gcs:
                return await take_turns(clients(ours, gcs), uploaded, rounds)
        finally:
            ours.close()


def named_sitl(args: argparse.Namespace) -> tuple[Path | None, str]:
    """The SITL to measure, or None and why none is."""
    if args.quick:
        return None, "--quick"
    if args.ardusub is None:
        try:
            return sitl_from_environment(), ""
        except SitlNotFoundError as exc:
            return None, f"no --ardusub LAUNCHER, and {exc}"
    path = Path(args.ardusub).expanduser()
    if not (path.is_file() and os.access(path, os.X_OK)):
        return None, f"--ardusub {args.ardusub} is not an executable file"
    return path.resolve(), ""


def add_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--ardusub",
        metavar="LAUNCHER",
        help="an ArduSub SITL launcher or binary (default: $ARDUSUB_SITL)",
    )


async def main() -> None:
    args = options(__doc__ or "", add_options)
    sizes = (10, 100) if args.quick else (10, 100, 1000)
    rounds = {10: 1, 100: 1} if args.quick else {10: 30, 100: 15, 1000: 7}
    results = await measure_stub(sizes, rounds)
    print(f"mission download over loopback UDP from the SITL stub process {load_line()}")
    print_sizes(results)
    print_lines(results)
    sitl_path, why_not = named_sitl(args)
    if sitl_path is None:
        print(f"mission download from the real ArduSub SITL: skipped ({why_not})")
        return
    spreads = await measure_ardusub(sitl_path, SITL_ROUNDS)
    print(
        f"mission download over loopback TCP from the real ArduSub SITL ({sitl_path.name}, "
        f"instance {SITL_INSTANCE}, speedup 1) {load_line()}"
    )
    print_sizes({SITL_WAYPOINTS: spreads})


if __name__ == "__main__":
    asyncio.run(main())
