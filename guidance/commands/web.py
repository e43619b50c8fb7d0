"""`guidance web`: the live page of every vehicle's telemetry, served to browsers.

For every vehicle heard on zenoh: the mission polyline, the vehicle's track, the reference
and virtual points, the state and its last events, and live plots of the surge and
yaw-rate commands. Read only: the page is served to GET requests, and nothing on it can
reach a vehicle. `--listen HOST:PORT` is where the page is served (default loopback,
127.0.0.1:8090); the zenoh options are those of `guidance watch`, except that zenoh's own
listen endpoints are `--zenoh-listen`. Ctrl-C (SIGINT) or SIGTERM exits 0.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
from typing import Any

from guidance.telemetry.subscriber import (
    TelemetrySubscription,
    add_subscriber_arguments,
    run_tool,
)
from guidance.tools.web_http import DEFAULT_LISTEN, parse_listen
from guidance.tools.web_page import serve


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser(
        "web",
        help="live page of the vehicles' telemetry in a browser (read only)",
        description="Serve a read-only web page showing every vehicle's mission, track, "
        "reference and virtual points, state, last events and commands as they arrive.",
        conflict_handler="resolve",  # --listen is the page's; zenoh's is --zenoh-listen
    )
    add_subscriber_arguments(parser)
    parser.add_argument(
        "--listen",
        default=DEFAULT_LISTEN,
        metavar="HOST:PORT",
        help=f"where to serve the page (default {DEFAULT_LISTEN}: this computer only; "
        "port 0 takes a free one)",
    )
    parser.add_argument(
        "--zenoh-listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="zenoh endpoint to listen on, for vehicles that connect to this tool (peer mode)",
    )
    parser.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    try:
        host, port = parse_listen(args.listen)
    except ValueError as exc:
        print(f"guidance web: {exc}", file=sys.stderr)
        return 2
    page_listen = args.listen
    zenoh_args = argparse.Namespace(**{**vars(args), "listen": args.zenoh_listen})

    async def body(subscription: TelemetrySubscription, stop: asyncio.Event) -> int:
        started: asyncio.Future[int] = asyncio.get_running_loop().create_future()
        server = asyncio.create_task(
            serve(subscription, host, port, stop, prefix=args.prefix, started=started)
        )
        first: list[asyncio.Future[Any]] = [started, server]
        await asyncio.wait(first, return_when=asyncio.FIRST_COMPLETED)
        if not started.done():  # it could not listen
            try:
                server.result()
            except OSError as exc:
                print(f"guidance web: cannot serve on {page_listen}: {exc}", file=sys.stderr)
                return 2
            return 0
        served_port = started.result()
        shown = f"[{host}]" if ":" in host else host
        print(
            f"guidance web: serving http://{shown}:{served_port}/ (telemetry under {args.prefix}/)",
            file=sys.stderr,
            flush=True,
        )
        await server
        return 0

    return run_tool(zenoh_args, "web", body)
