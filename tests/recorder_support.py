"""Helpers for the flights that a `guidance record` process records: a long mission for the
stub (a lawnmower scenario file), the service's [telemetry] table, the recorder as a child
process with async waits, and the service's last log line parsed.

Everything on loopback; waits are bounded and poll with asyncio.sleep, so the pilot's and
the harness's tasks go on meanwhile.
"""

from __future__ import annotations

import asyncio
import json
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from e2e_support import ServiceProcess, StubFlight
from telemetry_support import endpoint, guidance

from guidance.tools.rig import read_json_lines

ORIGIN = (-35.363261, 149.165230)
WAIT_S = 30.0
SERVICE = 191  # the service's MAVLink component id


def live_setpoints(f: StubFlight) -> list[dict[str, Any]]:
    """The service's setpoints the stub has logged so far (it may be writing a line)."""
    return [r for r in read_json_lines(f.setpoint_log) if r["source_component"] == SERVICE]


def lawnmower_scenario(
    tmp_path: Path, lanes: int = 10, lane_m: float = 20.0, spacing_m: float = 2.0
) -> Path:
    """A scenario file for the stub: a survey of `lanes` lanes east-west, `spacing_m` apart
    northwards (2 waypoints a lane), the vehicle starting at the first one. 10 lanes of 20 m
    take about 450 s of simulated time at 0.5 m/s: long enough that a test's flight is still
    tracking when it ends."""
    points = []
    for lane in range(lanes):
        ends = [0.0, lane_m] if lane % 2 == 0 else [lane_m, 0.0]
        points += [[lane * spacing_m, east] for east in ends]
    path = tmp_path / "lawnmower.toml"
    path.write_text(
        'name = "lawnmower"\ndescription = "a survey for the tests"\n'
        "[start]\nx_m = -0.5\ny_m = 0.0\nyaw_deg = 90.0\n"
        f"[origin]\nlat_deg = {ORIGIN[0]}\nlon_deg = {ORIGIN[1]}\nalt_m = 0.0\n"
        f"[trajectory]\nspeed_m_s = 0.5\nwaypoints_m = {json.dumps(points)}\n"
        '[controller]\npreset = "table1"\n'
    )
    return path


def telemetry_toml(port: int, listen_options: str = "") -> str:
    """The service's [telemetry] table: a zenoh peer listening on loopback `port`
    (`listen_options`: zenoh endpoint options, e.g. `#so_sndbuf=65536`)."""
    return f'[telemetry]\nenabled = true\nlisten = ["{endpoint(port)}{listen_options}"]\n'


async def until(condition: Callable[[], bool], what: str, timeout_s: float = WAIT_S) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out after {timeout_s} s waiting for {what}"
        await asyncio.sleep(0.05)


class Recorder:
    """`guidance record FILE --connect ENDPOINT` as a child process (stderr kept)."""

    def __init__(self, path: Path, connect: str, **popen: Any) -> None:
        self.path = path
        self.process = guidance("record", str(path), "--connect", connect, **popen)

    def text(self) -> str:
        return self.path.read_text(encoding="utf-8") if self.path.exists() else ""

    def lines(self) -> int:
        return self.text().count("\n")

    async def wait_for(self, text: str, timeout_s: float = WAIT_S) -> None:
        await until(lambda: text in self.text(), f"{text!r} in the recording", timeout_s)

    async def exit_code(self, timeout_s: float = WAIT_S) -> int:
        await until(lambda: self.process.poll() is not None, "the recorder to exit", timeout_s)
        return int(self.process.returncode)

    async def stop(self, signum: int = signal.SIGINT) -> tuple[int, str]:
        """Signal it (if still running); its exit code and its stderr."""
        if self.process.poll() is None:
            self.process.send_signal(signum)
        code = await self.exit_code()
        _, err = self.process.communicate()
        return code, err

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGKILL)
        self.process.communicate()


def stopped_line(service: ServiceProcess) -> dict[str, Any]:
    """The service's last log line, `guidance stopped: reason=... counters {...}`, parsed:
    each `key=value` (values as JSON) and `counters`, the JSON object at the end."""
    assert service.lines, "the service logged nothing"
    last = service.lines[-1][1]
    _, found, rest = last.partition("guidance stopped: ")
    assert found, f"the last line is not the final line: {last!r}"
    head, _, counters = rest.partition(" counters ")
    fields: dict[str, Any] = {"counters": json.loads(counters)}
    decoder = json.JSONDecoder()
    while head:
        key, _, head = head.partition("=")
        value, end = decoder.raw_decode(head)
        fields[key.strip()] = value
        head = head[end:].lstrip()
    return fields


def fault_reasons(service: ServiceProcess) -> list[str]:
    """The reason of every entry into `fault` the service logged, in order."""
    reasons = []
    for _, line in service.lines:
        _, found, rest = line.partition(" -> fault (")
        if found:
            reasons.append(rest.removesuffix(")"))
    return reasons


def completed_lines(path: Path) -> tuple[list[Any], str]:
    """Every line of a file that ends in a newline, parsed as JSON (ValueError if one is
    not), and what follows the last newline (a line cut short, or "")."""
    data = path.read_bytes()
    whole, _, tail = data.rpartition(b"\n")
    records = [json.loads(line) for line in whole.split(b"\n")] if whole else []
    return records, tail.decode("utf-8", errors="replace")


def run_quietly(*args: str) -> subprocess.CompletedProcess[str]:
    """`python -m guidance ARGS` to completion, output captured."""
    process = guidance(*args)
    out, err = process.communicate(timeout=WAIT_S)
    return subprocess.CompletedProcess(process.args, process.returncode, out, err)
