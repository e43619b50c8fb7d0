"""`guidance run`: the daemon."""

from __future__ import annotations

import argparse
import asyncio
import logging
import signal
import sys

from guidance.config import ServiceConfig, load_config
from guidance.configfile import ConfigError
from guidance.debughang import HangSwitch
from guidance.service import GuidanceService
from guidance.telemetry import Telemetry

log = logging.getLogger("guidance")


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser(
        "run",
        help="run the guidance service against an autopilot",
        description="Fly the autopilot's mission with the configured controller. "
        "SIGINT/SIGTERM command zero and exit 0; SIGHUP re-downloads the mission.",
    )
    parser.add_argument("--config", help="configuration file (default: config/guidance.toml)")
    parser.add_argument("--link", help="autopilot link URL, overrides [autopilot] link")
    parser.add_argument(
        "--debug-hang-signal",
        action="store_true",
        help="testing only: SIGUSR1 makes the control loop hang (to rehearse the watchdog)",
    )
    parser.set_defaults(handler=main)


def load(args: argparse.Namespace) -> ServiceConfig:
    config = load_config(args.config)
    return config.with_link(args.link) if args.link else config


async def serve(config: ServiceConfig, debug_hang: bool = False) -> None:
    """Run the service until SIGINT or SIGTERM."""
    loop = asyncio.get_running_loop()
    hang = None
    if debug_hang:
        hang = HangSwitch()
        hang.install(loop)
    telemetry = Telemetry.open(config.telemetry, log) if config.telemetry.enabled else None
    service = GuidanceService(config, telemetry=telemetry, hang=hang)
    stop = asyncio.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(signum, stop.set)
    loop.add_signal_handler(signal.SIGHUP, service.request_mission_download)
    await service.run(stop)


def main(args: argparse.Namespace) -> int:
    try:
        config = load(args)
    except ConfigError as exc:
        print(f"guidance: configuration error: {exc}", file=sys.stderr)
        return 2
    asyncio.run(serve(config, debug_hang=args.debug_hang_signal))
    return 0
