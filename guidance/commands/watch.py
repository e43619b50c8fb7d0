"""`guidance watch`: a live terminal view of the telemetry of one or more vehicles.

One block per vehicle: whether its service is alive (liveliness token), state, controller,
position, body errors, command, leg, age of the last state sample, the last setpoint, the
mission's size, the last event, and how many invalid samples arrived. On a terminal the view
redraws in place; piped, it prints one block of lines per refresh. Ctrl-C (SIGINT) or SIGTERM
exits 0.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import sys
import time
from dataclasses import dataclass

from guidance.telemetry import schema as telemetry_schema
from guidance.telemetry.subscriber import (
    ALIVE,
    GONE,
    TelemetrySample,
    TelemetrySubscription,
    add_subscriber_arguments,
    run_tool,
)

_CLEAR = "\x1b[H\x1b[2J"

_COLUMNS = (
    ("vehicle", 10),
    ("alive", 5),
    ("state", 21),
    ("ctrl", 4),
    ("x_m", 8),
    ("y_m", 8),
    ("yaw_deg", 7),
    ("xtrack_m", 8),
    ("err_x_m", 7),
    ("err_y_m", 7),
    ("err_yaw_deg", 11),
    ("surge_m_s", 9),
    ("yaw_rate_rad_s", 14),
    ("leg", 3),
    ("age_s", 6),
)


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser(
        "watch",
        help="live terminal view of the vehicles' telemetry",
        description="Show every vehicle's telemetry as it arrives (state, position, errors, "
        "commands, age of the last sample). Ctrl-C exits.",
    )
    add_subscriber_arguments(parser)
    parser.add_argument(
        "--interval", type=float, default=0.5, metavar="S", help="refresh period (default 0.5 s)"
    )
    parser.set_defaults(handler=main)


@dataclass
class VehicleView:
    """What the view knows of one vehicle: the latest valid sample of each kind."""

    name: str
    alive: bool | None = None
    state: TelemetrySample | None = None
    setpoint: TelemetrySample | None = None
    mission: TelemetrySample | None = None
    event: TelemetrySample | None = None
    invalid: int = 0
    last_problem: str = ""

    def apply(self, sample: TelemetrySample) -> None:
        if sample.kind in (ALIVE, GONE):
            self.alive = sample.kind == ALIVE
        elif not sample.valid:
            self.invalid += 1
            self.last_problem = f"{sample.kind}: {sample.problems[0]}"
        elif sample.kind in ("state", "setpoint", "mission", "event"):
            setattr(self, sample.kind, sample)


def _cell(message: dict[str, object] | None, name: str, scale: float = 1.0) -> str:
    value = message.get(name) if message else None
    if isinstance(value, bool) or value is None:
        return "-"
    if isinstance(value, int | float):
        number = value * scale
        return f"{number:.2f}" if math.isfinite(number) else "-"
    return str(value)


def _row(view: VehicleView, now_unix_s: float) -> str:
    state = view.state.message if view.state else None
    to_deg = 180.0 / math.pi
    age = f"{now_unix_s - view.state.received_unix_s:.1f}" if view.state else "-"
    leg = state.get("leg") if state else None
    cells = (
        view.name,
        {None: "?", True: "yes", False: "GONE"}[view.alive],
        _cell(state, "state"),
        _cell(state, "controller"),
        _cell(state, "x_m"),
        _cell(state, "y_m"),
        _cell(state, "yaw_rad", to_deg),
        _cell(state, "cross_track_m"),
        _cell(state, "error_x_m"),
        _cell(state, "error_y_m"),
        _cell(state, "error_yaw_rad", to_deg),
        _cell(state, "surge_m_s"),
        _cell(state, "yaw_rate_rad_s"),
        str(int(leg)) if isinstance(leg, int | float) else "-",
        age,
    )
    return " ".join(f"{cell:>{width}}" for cell, (_, width) in zip(cells, _COLUMNS, strict=True))


def _details(view: VehicleView, now_unix_s: float) -> list[str]:
    lines = []
    batch = telemetry_schema.setpoints_in(view.setpoint.message) if view.setpoint else []
    if batch:
        sp = batch[-1]
        sent_unix_s = sp.get("stamp_unix_s")
        age_s = now_unix_s - sent_unix_s if isinstance(sent_unix_s, int | float) else math.nan
        lines.append(
            f"  setpoint: surge {_cell(sp, 'surge_m_s')} m/s, yaw rate "
            f"{_cell(sp, 'yaw_rate_rad_s')} rad/s, type_mask {sp.get('type_mask')} "
            f"({sp.get('reason')}), {age_s:.1f} s ago"
        )
    if view.mission and view.mission.message:
        waypoints = view.mission.message.get("waypoints_ned_m")
        count = len(waypoints) if isinstance(waypoints, list) else 0
        lines.append(f"  mission: {count} waypoints")
    if view.event and view.event.message:
        event = view.event.message
        ago = now_unix_s - view.event.received_unix_s
        lines.append(f"  event: {event.get('kind')}: {event.get('message')} ({ago:.1f} s ago)")
    if view.invalid:
        lines.append(f"  invalid samples: {view.invalid} (last: {view.last_problem})")
    return lines


def render(views: dict[str, VehicleView], now_unix_s: float, prefix: str) -> str:
    """The view as text (pure: no I/O), vehicles in name order."""
    stamp = time.strftime("%H:%M:%S", time.localtime(now_unix_s))
    lines = [f"guidance watch: {len(views)} vehicle(s) under {prefix}/  {stamp}"]
    lines.append(" ".join(f"{name:>{width}}" for name, width in _COLUMNS))
    if not views:
        lines.append("(no vehicle heard yet)")
    for name in sorted(views):
        lines.append(_row(views[name], now_unix_s))
        lines += _details(views[name], now_unix_s)
    return "\n".join(lines) + "\n"


async def _consume(subscription: TelemetrySubscription, views: dict[str, VehicleView]) -> None:
    while True:
        sample = await subscription.next()
        views.setdefault(sample.vehicle, VehicleView(sample.vehicle)).apply(sample)


async def watch(
    subscription: TelemetrySubscription, interval_s: float, prefix: str, stop: asyncio.Event
) -> None:
    """Redraw the view every `interval_s` until `stop` is set."""
    views: dict[str, VehicleView] = {}
    consumer = asyncio.create_task(_consume(subscription, views))
    tty = sys.stdout.isatty()
    try:
        while not stop.is_set():
            frame = render(views, time.time(), prefix)
            sys.stdout.write(_CLEAR + frame if tty else frame + "\n")
            sys.stdout.flush()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), interval_s)
    finally:
        consumer.cancel()


def main(args: argparse.Namespace) -> int:
    if not args.interval > 0:
        print("guidance watch: --interval must be greater than 0", file=sys.stderr)
        return 2

    async def body(subscription: TelemetrySubscription, stop: asyncio.Event) -> int:
        await watch(subscription, args.interval, args.prefix, stop)
        return 0

    return run_tool(args, "watch", body)
