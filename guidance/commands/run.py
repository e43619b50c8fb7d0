"""`guidance run`: the daemon."""

from __future__ import annotations

import argparse
import asyncio
import logging
import signal
import sys

from guidance.config import ServiceConfig, load_config
from guidance.configfile import ConfigError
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
    parser.set_defaults(handler=main)


def load(args: argparse.Namespace) -> ServiceConfig:
    config = load_config(args.config)
    return config.with_link(args.link) if args.link else config


async def serve(config: ServiceConfig) -> None:
    """Run the service until SIGINT or SIGTERM."""
    telemetry = Telemetry.open(config.telemetry, log) if config.telemetry.enabled else None
    service = GuidanceService(config, telemetry=telemetry)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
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
    asyncio.run(serve(config))
    return 0
