"""`guidance run`: the daemon.

However it stops (SIGINT, SIGTERM, a crash it catches, a configuration error at start-up),
its last log line is `guidance stopped: reason=... poses=... setpoints=... faults=...
last_fault=... counters {...}`. Exit codes: 0 stopped by a signal, 1 a crash (systemd's
`Restart=on-failure` restarts it), 2 a configuration error.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import signal
import sys

from guidance.config.settings import ServiceConfig, load_config
from guidance.config.toml_reader import ConfigError
from guidance.service.hang_switch import HangSwitch
from guidance.service.reports import Counters, final_line
from guidance.service.service import GuidanceService
from guidance.telemetry.publisher import Telemetry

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
    parser.add_argument(
        "--debug-crash-signal",
        action="store_true",
        help="testing only: SIGUSR2 makes the control loop raise (to rehearse a crash)",
    )
    parser.set_defaults(handler=main)


def load(args: argparse.Namespace) -> ServiceConfig:
    config = load_config(args.config)
    return config.with_link(args.link) if args.link else config


async def serve(config: ServiceConfig, debug_hang: bool = False, debug_crash: bool = False) -> int:
    """Run the service until SIGINT or SIGTERM (exit code 0) or a crash (1)."""
    loop = asyncio.get_running_loop()
    hang = None
    if debug_hang or debug_crash:
        hang = HangSwitch()
        if debug_hang:
            hang.install(loop)
        if debug_crash:
            hang.install_crash(loop)
    # Opened by the service after its first setpoint (guidance.service.reports).
    telemetry = Telemetry.waiting(config.telemetry, log) if config.telemetry.enabled else None
    service = GuidanceService(config, telemetry=telemetry, hang=hang)
    stop = asyncio.Event()

    def on_signal(signum: signal.Signals) -> None:
        if not stop.is_set():
            service.stop_reason = signum.name
        stop.set()

    for signum in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(signum, on_signal, signum)
    loop.add_signal_handler(signal.SIGHUP, service.request_mission_download)
    await service.run(stop)
    return 1 if service.crashed else 0


def main(args: argparse.Namespace) -> int:
    try:
        config = load(args)
    except ConfigError as exc:
        print(f"guidance: configuration error: {exc}", file=sys.stderr)
        reason = f"configuration error: {exc}"
        log.error("%s", final_line(reason, Counters(), None, zero_sent=False))
        return 2
    return asyncio.run(
        serve(config, debug_hang=args.debug_hang_signal, debug_crash=args.debug_crash_signal)
    )
