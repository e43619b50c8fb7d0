"""The `guidance` command line. Each subcommand lives in its own module under
`guidance.commands` and exposes `register(subparsers)`; this module only wires them."""

from __future__ import annotations

import argparse
import importlib
import logging
from collections.abc import Sequence

# Subcommand modules, in the order `guidance --help` lists them.
COMMAND_MODULES: tuple[str, ...] = ()


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="guidance",
        description="Bio-inspired sliding-mode trajectory tracking for ArduSub vehicles.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"guidance.commands.{name}").register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    result: int = args.handler(args)
    return result
