"""`guidance reproduce`: the paper's Section 6 as metrics.json, report.md and figures."""

from __future__ import annotations

import argparse
import logging
import math
import time
from pathlib import Path
from typing import Any

from guidance.reproduce import DTS_S, SPEEDS_M_S, reproduce
from guidance.scenario import SCENARIO_NAMES

log = logging.getLogger("guidance.reproduce")


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "reproduce",
        help="reproduce the paper's simulations (metrics.json, report.md, figures)",
        description=(
            "Fly both scenarios with plain and bio-inspired SMC on the kinematic model and "
            "write metrics.json, report.md and PNG figures. Without --speed/--dt the whole "
            f"grid runs: speeds {', '.join(f'{s:g}' for s in SPEEDS_M_S)} m/s x control steps "
            f"{', '.join(f'{d:g}' for d in DTS_S)} s."
        ),
    )
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument(
        "--speed",
        type=_positive,
        action="append",
        metavar="M_S",
        help="trajectory speed U in m/s (repeatable; default: the grid)",
    )
    parser.add_argument(
        "--dt",
        type=_positive,
        action="append",
        metavar="S",
        help="control step in seconds (repeatable; default: the grid)",
    )
    parser.add_argument(
        "--scenario",
        choices=SCENARIO_NAMES,
        action="append",
        help="scenario to run (repeatable; default: all)",
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    written = reproduce(
        args.out,
        scenarios=args.scenario or SCENARIO_NAMES,
        speeds_m_s=args.speed or SPEEDS_M_S,
        dts_s=args.dt or DTS_S,
    )
    log.info(
        "wrote %d files to %s in %.1f s", len(written), args.out, time.perf_counter() - started
    )
    print(f"report: {args.out / 'report.md'}")
    return 0
