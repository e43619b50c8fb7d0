"""The `guidance` command line. Each subcommand lives in its own module under
`guidance.commands` and exposes `register(subparsers)`; this module only wires them."""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Sequence
from typing import Any, cast

# Subcommand modules, in the order `guidance --help` lists them.
COMMAND_MODULES: tuple[str, ...] = (
    "run",
    "demo",
    "reproduce",
    "watch",
    "web",
    "record",
    "plot",
    "router",
    "mission",
)
TOOLS_EXTRA = frozenset({"mavsdk", "numpy", "matplotlib"})
"""The packages of the `tools` extra: a daemon-only install has none of them."""
DAEMON_ONLY_SCRIPT = (
    "import sys\n"
    f"for name in {sorted(TOOLS_EXTRA)!r}:\n"
    "    sys.modules[name] = None\n"
    "from guidance.cli import main\n"
    "sys.exit(main(sys.argv[1:]))\n"
)
"""`python -c DAEMON_ONLY_SCRIPT COMMAND ...`: the command line as a daemon-only install runs
it, the tools extra unimportable (for the tests and benchmarks of such an install)."""


def terminal_width() -> int:
    """The width help is wrapped to, as `shutil.get_terminal_size` finds it: $COLUMNS, else
    the terminal's, else 80."""
    try:
        return int(os.environ["COLUMNS"])
    except (KeyError, ValueError):
        pass
    try:
        return os.get_terminal_size(sys.__stdout__.fileno()).columns  # type: ignore[union-attr]
    except (AttributeError, ValueError, OSError):
        return 80


class Parser(argparse.ArgumentParser):
    """argparse's parser with its help wrapped to `terminal_width()`: argparse would import
    `shutil` for the width, and with it bz2, lzma and zlib, 0.6 MB of the daemon's memory."""

    def _get_formatter(self) -> argparse.HelpFormatter:
        formatter: Any = self.formatter_class  # typeshed's protocol has no width
        return cast(argparse.HelpFormatter, formatter(prog=self.prog, width=terminal_width() - 2))


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser with every subcommand, or with `only` that one (so `guidance run` does not
    import the plotting and reproduction code: faster start-up on a small vehicle computer)."""
    parser = Parser(
        prog="guidance",
        description="Bio-inspired sliding-mode trajectory tracking for ArduSub vehicles.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    subparsers: argparse._SubParsersAction[argparse.ArgumentParser] = cast(
        Any, parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    )  # parsers of this class, as the parent (argparse's default)
    for name in COMMAND_MODULES:
        if only is None or name == only:
            try:
                module = importlib.import_module(f"guidance.commands.{name}")
            except ModuleNotFoundError as exc:
                missing = (exc.name or "").partition(".")[0]
                if missing not in TOOLS_EXTRA:
                    raise
                _register_without_tools(subparsers, name, missing)
                continue
            module.register(subparsers)
    return parser


def _register_without_tools(
    subparsers: argparse._SubParsersAction[argparse.ArgumentParser], name: str, missing: str
) -> None:
    """A command of the tools on a daemon-only install: it says what to install."""
    needs = f"needs the tools extra ({missing} is not installed)"
    parser = subparsers.add_parser(name, help=needs, add_help=False)
    parser.add_argument("rest", nargs=argparse.REMAINDER)

    def explain(args: argparse.Namespace) -> int:
        print(f"guidance {name} {needs}: pip install 'uuv-guidance[tools]'", file=sys.stderr)
        return 2

    parser.set_defaults(handler=explain)


DAEMON_COMMAND = "run"
"""The daemon: it opens no TLS connection from Python (zenoh's TLS endpoints are its own, in
Rust), so it runs without Python's `ssl` module, which asyncio would load for nothing: 4.5 MB
of OpenSSL less in its memory, 15 ms less start-up. It also runs without `_hashlib`, OpenSSL's
libcrypto behind `hashlib`, which pymavlink imports for MAVLink signing: `hashlib` then uses
Python's own SHA-256, all that signing needs (BENCHMARKS.md, section 4)."""


def main(argv: Sequence[str] | None = None) -> int:
    arguments = list(sys.argv[1:] if argv is None else argv)
    chosen = next((a for a in arguments if not a.startswith("-")), None)
    if chosen == DAEMON_COMMAND and "asyncio" not in sys.modules:
        sys.modules.setdefault("ssl", None)  # type: ignore[arg-type]  # asyncio runs without it
        sys.modules.setdefault("_hashlib", None)  # type: ignore[arg-type]  # built-in SHA-256
    args = build_parser(chosen if chosen in COMMAND_MODULES else None).parse_args(arguments)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    result: int = args.handler(args)
    return result
