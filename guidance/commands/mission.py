"""`guidance mission`: move missions between files and a vehicle, without a ground station.

- `guidance mission upload FILE --link URL`: read a QGroundControl `.plan` or a QGC WPL 110
  `.waypoints` file, check every item as ArduSub checks an upload, upload it, then download
  it back and compare it with what was sent as ArduSub stores it (`--no-verify` skips that).
- `guidance mission download FILE --link URL`: write the vehicle's mission to FILE, `.plan`
  or `.waypoints` by its suffix, seq 0 (the vehicle's home) as the file's home.
- `guidance mission clear --link URL`: delete the vehicle's mission (MISSION_CLEAR_ALL).

The link is any `guidance run --link` URL (`guidance.link.urls`). A bad file is refused
before the link is opened, so nothing reaches the vehicle: exit status 2, with the file, the
item and the reason. A vehicle that does not answer (no HEARTBEAT from the target within
`--timeout`, or the mission protocol's own timeouts) or refuses: exit status 1. Only the
mission protocol and pymavlink are used: it runs on a daemon-only install.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import sys
from pathlib import Path

from guidance.link import Link, LinkClosedError, LinkUrlError, mavlink_dialect, open_link
from guidance.protocol.ardupilot_mission import stored_differences
from guidance.protocol.mission import MissionError
from guidance.protocol.mission_client import MissionClient, standalone_client
from guidance.protocol.mission_files import (
    MissionFile,
    MissionFileError,
    check_file_name,
    format_mission,
    mission_from_download,
    read_mission_file,
)

SOURCE_SYSTEM = 255
"""This tool's MAVLink system id by default: a ground station's."""
SOURCE_COMPONENT: int = mavlink_dialect.MAV_COMP_ID_MISSIONPLANNER
HEARTBEAT_PERIOD_S = 1.0
DEFAULT_TIMEOUT_S = 10.0


class VehicleError(Exception):
    """The vehicle did not answer, or refused; the message says what happened."""


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser(
        "mission",
        help="upload, download or clear a vehicle's mission (.plan / .waypoints files)",
        description="Move missions between QGroundControl .plan or QGC WPL 110 .waypoints "
        "files and a vehicle over a MAVLink link. Exit status: 0 done, 1 the vehicle did not "
        "answer or refused, 2 a bad file or argument (nothing sent).",
    )
    actions = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    upload = actions.add_parser("upload", help="upload FILE, then read it back and compare")
    upload.add_argument("file", metavar="FILE", help=".plan or .waypoints file")
    upload.add_argument(
        "--no-verify", action="store_true", help="do not download the mission back to compare"
    )
    download = actions.add_parser("download", help="write the vehicle's mission to FILE")
    download.add_argument("file", metavar="FILE", help=".plan or .waypoints file to write")
    clear = actions.add_parser("clear", help="delete the vehicle's mission")
    for sub in (upload, download, clear):
        sub.add_argument(
            "--link", required=True, help="link URL as for `guidance run --link`, e.g. "
            "tcp:127.0.0.1:5760 or udpin:127.0.0.1:14550",
        )  # fmt: skip
        sub.add_argument("--sysid", type=int, default=1, help="vehicle system id (default 1)")
        sub.add_argument("--compid", type=int, default=1, help="autopilot component id (default 1)")
        sub.add_argument(
            "--timeout",
            type=float,
            default=DEFAULT_TIMEOUT_S,
            metavar="S",
            help=f"wait for the vehicle's heartbeat (default {DEFAULT_TIMEOUT_S:g} s)",
        )
        sub.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    command = f"guidance mission {args.action}"
    mission: MissionFile | None = None
    try:
        if args.action == "upload":
            mission = read_mission_file(args.file)
            for note in mission.notes:
                print(f"{command}: note: {args.file}: {note}", file=sys.stderr)
        elif args.action == "download":
            check_file_name(args.file)
    except MissionFileError as exc:
        print(f"{command}: {exc}", file=sys.stderr)
        return 2
    try:
        print(asyncio.run(_transfer(args, mission)))
    except LinkUrlError as exc:
        print(f"{command}: {exc}", file=sys.stderr)
        return 2
    except (VehicleError, MissionError, LinkClosedError, OSError) as exc:
        print(f"{command}: {exc}", file=sys.stderr)
        return 1
    return 0


async def _transfer(args: argparse.Namespace, mission: MissionFile | None) -> str:
    """Do the action over the link; a one-line summary of what was done."""
    link = await open_link(args.link, SOURCE_SYSTEM, SOURCE_COMPONENT)
    try:
        await _wait_for_vehicle(link, args.sysid, args.compid, args.timeout, args.link)
        async with standalone_client(link, args.sysid, args.compid) as client:
            if mission is not None:
                return await _upload(client, mission, args.file, verify=not args.no_verify)
            if args.action == "download":
                return await _download(client, args.file)
            await client.clear()
            return f"cleared the mission of system {args.sysid}"
    finally:
        link.close()


async def _wait_for_vehicle(
    link: Link, sysid: int, compid: int, timeout_s: float, url: str
) -> None:
    """Until a HEARTBEAT of the target comes, sending ours once a second (so that a vehicle
    on a link that waits to hear a peer, such as a `udpin:` one, learns where we are)."""
    heartbeat = mavlink_dialect.MAVLink_heartbeat_message(
        mavlink_dialect.MAV_TYPE_GCS, mavlink_dialect.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
    )

    async def announce() -> None:
        while True:
            with contextlib.suppress(LinkClosedError):
                link.send(heartbeat)
            await asyncio.sleep(HEARTBEAT_PERIOD_S)

    async def heard() -> None:
        while True:
            msg = await link.recv()
            if msg.get_type() == "HEARTBEAT" and (
                msg.get_srcSystem(),
                msg.get_srcComponent(),
            ) == (sysid, compid):
                return

    announcer = asyncio.create_task(announce())
    try:
        async with asyncio.timeout(timeout_s):
            await heard()
    except TimeoutError:
        raise VehicleError(
            f"no HEARTBEAT from system {sysid} component {compid} on {url} within "
            f"{timeout_s:g} s: no vehicle on this link (check the URL, and --sysid/--compid)"
        ) from None
    finally:
        announcer.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await announcer


async def _upload(client: MissionClient, mission: MissionFile, file: str, *, verify: bool) -> str:
    sent = mission.upload_items()
    await client.upload(sent)
    done = f"uploaded {len(mission.items)} items from {file} (seq 1-{len(mission.items)})"
    if not verify:
        return done
    differences = stored_differences(sent[1:], (await client.download())[1:])
    if differences:
        raise VehicleError(
            f"{done}, but the mission read back differs: " + "; ".join(differences[:5])
        )
    return f"{done}; read back, the same as ArduSub stores it"


async def _download(client: MissionClient, file: str) -> str:
    items = await client.download()
    mission = mission_from_download(items)
    Path(file).write_text(format_mission(mission, file), encoding="utf-8")
    return f"downloaded {len(mission.items)} items and the home (seq 0) to {file}"
