"""A daemon-only install (`pip install uuv-guidance`, without the `tools` extra) runs the
daemon and its telemetry commands; the tools' commands say what to install."""

from __future__ import annotations

import subprocess
import sys

from guidance.cli import DAEMON_ONLY_SCRIPT  # the tools extra made unimportable


def guidance(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", DAEMON_ONLY_SCRIPT, *args],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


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


def test_the_daemon_imports_no_tls_and_the_other_commands_still_can() -> None:
    # `guidance run` keeps Python's ssl (OpenSSL, 4.5 MB) out of the daemon; asyncio runs
    # without it. Any other command imports what it likes.
    probe = (
        "import sys, contextlib\n"
        "from guidance.cli import main\n"
        "with contextlib.suppress(SystemExit):\n"
        "    main(sys.argv[1:])\n"
        "print('ssl loaded' if sys.modules.get('ssl') else 'no ssl')\n"
    )
    for command, expected in (("run", "no ssl"), ("watch", "ssl loaded")):
        result = subprocess.run(
            [sys.executable, "-c", probe, command, "--help"],
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
        )
        assert result.returncode == 0, result.stderr
        assert result.stdout.strip().endswith(expected), (command, result.stdout[-200:])
