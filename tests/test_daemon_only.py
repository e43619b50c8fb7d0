"""A daemon-only install (`pip install uuv-guidance`, without the `tools` extra) runs the
daemon and its telemetry commands; the tools' commands say what to install."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from guidance.cli import DAEMON_ONLY_SCRIPT  # the tools extra made unimportable
from guidance.tools.ports import free_tcp_port


def python_c(script: str, *args: str) -> subprocess.CompletedProcess[str]:
    """`python -c script args...` in a fresh interpreter, its output captured."""
    return subprocess.run(
        [sys.executable, "-c", script, *args],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def guidance(*args: str) -> subprocess.CompletedProcess[str]:
    return python_c(DAEMON_ONLY_SCRIPT, *args)


def test_the_daemon_and_the_telemetry_commands_need_no_tools() -> None:
    for command in ("run", "watch", "record", "router"):
        result = guidance(command, "--help")
        assert result.returncode == 0, (command, result.stderr)
        assert f"usage: guidance {command}" in result.stdout


def test_the_full_help_lists_every_command_and_what_the_tools_need() -> None:
    result = guidance("--help")
    assert result.returncode == 0, result.stderr
    for command in ("run", "demo", "reproduce", "watch", "record", "plot", "router"):
        assert command in result.stdout
    assert "needs the tools extra" in result.stdout


def test_a_tools_command_says_what_to_install() -> None:
    result = guidance("plot", "recording.jsonl", "--out", "x.png")
    assert result.returncode == 2
    assert "guidance plot needs the tools extra (matplotlib is not installed)" in result.stderr
    assert "pip install 'uuv-guidance[tools]'" in result.stderr
    assert "Traceback" not in result.stderr


def test_the_daemon_imports_no_openssl_and_the_other_commands_still_can() -> None:
    # `guidance run` keeps Python's ssl and _hashlib (OpenSSL, 4.5 + 3.4 MB) out of the
    # daemon; asyncio runs without the first, and hashlib's own SHA-256 (MAVLink signing)
    # without the second. Any other command imports what it likes.
    probe = (
        "import sys, contextlib\n"
        "from guidance.cli import main\n"
        "with contextlib.suppress(SystemExit):\n"
        "    main(sys.argv[1:])\n"
        "shutil = 'shutil' if 'shutil' in sys.modules else 'no shutil'\n"
        "import pymavlink.dialects.v20.ardupilotmega, hashlib\n"
        "assert hashlib.sha256(b'abc').hexdigest().startswith('ba7816bf8f01cfea')\n"
        "print(shutil, 'ssl' if sys.modules.get('ssl') else 'no ssl',\n"
        "      '_hashlib' if sys.modules.get('_hashlib') else 'no _hashlib')\n"
    )
    # argparse would import shutil (and bz2, lzma) for the terminal's width: the command
    # line finds the width itself
    for command, expected in (("run", "no shutil no ssl no _hashlib"), ("watch", " ssl _hashlib")):
        result = python_c(probe, command, "--help")
        assert result.returncode == 0, result.stderr
        assert result.stdout.strip().endswith(expected), (command, result.stdout[-200:])


@pytest.mark.parametrize("columns", [50, 120])
def test_help_is_wrapped_to_the_terminal_width(columns: int) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "guidance", "run", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
        env={**os.environ, "COLUMNS": str(columns)},
    )
    widest = max(len(line) for line in result.stdout.splitlines())
    assert columns - 20 < widest <= columns - 2, result.stdout


def test_the_daemon_loads_zenoh_only_when_its_telemetry_session_opens() -> None:
    # The service starts with a waiting publisher and opens it after its first setpoint;
    # with telemetry off zenoh is never loaded (BENCHMARKS.md, section 4).
    probe = (
        "import sys, logging\n"
        "import guidance.commands.run, guidance.service.service\n"
        "from guidance.telemetry.config import TelemetryConfig\n"
        "from guidance.telemetry.publisher import Telemetry\n"
        "print('zenoh' in sys.modules, end=' ')\n"
        "config = TelemetryConfig(listen=('tcp/127.0.0.1:' + sys.argv[1],))\n"
        "telemetry = Telemetry.waiting(config, logging.getLogger('probe'))\n"
        "print('zenoh' in sys.modules, end=' ')\n"
        "telemetry.connect()\n"
        "print('zenoh' in sys.modules, telemetry.active)\n"
        "telemetry.close()\n"
    )
    result = python_c(probe, str(free_tcp_port()))
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["False", "False", "True", "True"]
