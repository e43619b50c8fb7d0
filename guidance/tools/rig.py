"""The stub and the service as processes on loopback, and a pilot on the stub's
ground-station port: for end-to-end tests, benchmarks and rehearsals.

`flight(workdir)` starts the SITL stub (`python -m sitl`, a scenario, `SPEEDUP` unless told)
with a link for the service and one for the pilot, the service (`guidance run`) on its
configuration (`service_config`), and a `StubPilot`; the `StubFlight` it yields reads the stub's
own logs (the vehicle's track and the setpoints that reached it), the truth to judge the
service by.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import signal
import sys
import time
import tomllib
from collections.abc import AsyncIterator, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from guidance.link import Link, MavMessage, open_link
from guidance.link import mavlink_dialect as m
from guidance.protocol.mission import MissionItem
from guidance.protocol.mission_client import MissionClient
from guidance.protocol.vocabulary import MODE_GUIDED
from guidance.tools.ports import free_udp_port
from sitl.process import SitlProcess

SPEEDUP = 4.0
"""The stub's speed-up in a `flight`: simulated seconds per wall-clock second."""
PILOT_SOURCE = (255, 190)
"""The pilot's system and component (a ground station's)."""
SERVICE_COMPONENT = 191
"""The component the service sends its setpoints as."""


class StubPilot:
    """A ground station on the stub's second port: modes, arming, mission uploads."""

    def __init__(self, link: Link) -> None:
        self.link = link
        self.missions = MissionClient(link, 1, 1)
        self._acks: asyncio.Queue[MavMessage] = asyncio.Queue()
        self._reader = asyncio.create_task(self._read())
        self._beat = asyncio.create_task(self._heartbeat())

    @classmethod
    async def open(cls, port: int) -> StubPilot:
        """A pilot on the stub's UDP `port` of 127.0.0.1."""
        return cls(await open_link(f"udpout:127.0.0.1:{port}", *PILOT_SOURCE))

    async def _read(self) -> None:
        while True:
            msg = await self.link.recv()
            if msg.get_type() == "COMMAND_ACK":
                self._acks.put_nowait(msg)
            else:
                self.missions.handle(msg)

    async def _heartbeat(self) -> None:
        while True:
            self.link.send(m.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
            await asyncio.sleep(0.5)

    async def command(self, command: int, *params: float) -> int:
        """Send COMMAND_LONG (five tries, 1 s each) and return its COMMAND_ACK's result."""
        values = [*params, 0, 0, 0, 0, 0, 0, 0][:7]
        while not self._acks.empty():
            self._acks.get_nowait()
        for _ in range(5):
            self.link.send(m.MAVLink_command_long_message(1, 1, command, 0, *values))
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(1.0):
                    while True:
                        ack = await self._acks.get()
                        if ack.command == command:
                            return int(ack.result)
        raise TimeoutError(f"no COMMAND_ACK for {command}")

    async def set_mode(self, mode: int) -> None:
        result = await self.command(m.MAV_CMD_DO_SET_MODE, 1, mode)
        assert result == 0, f"mode {mode} refused ({result})"

    async def engage(self) -> None:
        """GUIDED, then arm: what a pilot does to hand the vehicle to the service."""
        await self.set_mode(MODE_GUIDED)
        assert await self.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0

    async def upload(self, items: Sequence[MissionItem]) -> None:
        await self.missions.upload(items)

    async def close(self) -> None:
        for task in (self._reader, self._beat):
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        self.link.close()


@dataclass
class ServiceProcess:
    """`guidance run` as a child process, its output (stdout and stderr) kept line by line
    with the wall time each line was read."""

    process: asyncio.subprocess.Process
    lines: list[tuple[float, str]] = field(default_factory=list)
    _drain: asyncio.Task[None] | None = None

    @classmethod
    async def start(cls, config: Path, *args: str) -> ServiceProcess:
        """`guidance run --config CONFIG ARGS` as a child process."""
        process = await asyncio.create_subprocess_exec(
            sys.executable,
            "-m",
            "guidance",
            "run",
            "--config",
            str(config),
            *args,
            stdout=asyncio.subprocess.PIPE,
            stderr=asyncio.subprocess.STDOUT,
        )
        self = cls(process)
        self._drain = asyncio.create_task(self._read())
        return self

    async def _read(self) -> None:
        assert self.process.stdout is not None
        while raw := await self.process.stdout.readline():
            self.lines.append((time.time(), raw.decode(errors="replace").rstrip()))

    def stamped_at(self, text: str) -> float | None:
        """The service's own timestamp (its log's asctime) of the first line with `text`."""
        line = next((line for _, line in self.lines if text in line), None)
        if line is None:
            return None
        stamp = datetime.strptime(line[:23], "%Y-%m-%d %H:%M:%S,%f")
        return stamp.timestamp()

    def log_has(self, text: str) -> bool:
        return any(text in line for _, line in self.lines)

    def log_time(self, text: str) -> float | None:
        """The wall time the first line with `text` was read, or None."""
        return next((t for t, line in self.lines if text in line), None)

    async def wait_log(self, text: str, timeout_s: float = 30.0) -> float:
        """The wall time of the first line with `text`, waiting for it up to `timeout_s`
        (AssertionError with the last lines if it never comes or the service exits)."""
        deadline = time.monotonic() + timeout_s
        while (found := self.log_time(text)) is None:
            if self.process.returncode is not None or time.monotonic() > deadline:
                log = "\n".join(line for _, line in self.lines[-40:])
                raise AssertionError(f"service never logged {text!r}; last lines:\n{log}")
            await asyncio.sleep(0.02)
        return found

    async def stop(self, signum: signal.Signals = signal.SIGTERM) -> tuple[int, float]:
        """Signal the service; its exit code and how long it took to exit."""
        if self.process.returncode is None:
            self.process.send_signal(signum)
        started = time.monotonic()
        try:
            await asyncio.wait_for(self.process.wait(), 10.0)
        except TimeoutError:
            self.process.kill()
            await self.process.wait()
        elapsed_s = time.monotonic() - started
        if self._drain is not None:
            await self._drain
        return int(self.process.returncode or 0), elapsed_s


def read_json_lines(path: Path) -> list[dict[str, Any]]:
    """A JSON-lines log the stub may still be writing: a last line cut short is left out."""
    lines = path.read_text().splitlines()
    records = [json.loads(line) for line in lines[:-1]]
    if lines:
        with contextlib.suppress(json.JSONDecodeError):
            records.append(json.loads(lines[-1]))
    return records


@dataclass
class StubFlight:
    """A running `flight`: the stub, the service, the pilot and the stub's two logs."""

    stub: SitlProcess
    service: ServiceProcess
    pilot: StubPilot
    track_log: Path
    setpoint_log: Path

    def setpoints(self, source_component: int = SERVICE_COMPONENT) -> list[dict[str, Any]]:
        """The setpoints that reached the vehicle from `source_component`, as logged."""
        records = read_json_lines(self.setpoint_log)
        return [r for r in records if r["source_component"] == source_component]

    def track(self) -> list[dict[str, Any]]:
        """The vehicle's true poses, as the stub logged them."""
        return read_json_lines(self.track_log)

    def pause_poses(self) -> None:
        self.stub.signal(signal.SIGUSR1)

    def resume_poses(self) -> None:
        self.stub.signal(signal.SIGUSR2)


def service_config(workdir: Path, port: int, extra: str = "") -> Path:
    """The service's configuration in `workdir`: its link to the stub, no telemetry, plus
    `extra` (whose own [autopilot] or [telemetry] table, if any, is merged)."""
    link = f'link = "udpout:127.0.0.1:{port}"\n'
    if "[autopilot]\n" in extra:
        extra = extra.replace("[autopilot]\n", f"[autopilot]\n{link}")
    else:
        extra = f"[autopilot]\n{link}{extra}"
    if "[telemetry]\n" not in extra:
        extra += "[telemetry]\nenabled = false\n"
    path = workdir / "guidance.toml"
    path.write_text(surge_and_yaw_rate(extra))
    return path


def toml_text(data: dict[str, Any]) -> str:
    """TOML for a configuration's tables (one level of sub-tables, plain values)."""
    lines: list[str] = []

    def table(name: str, values: dict[str, Any]) -> None:
        lines.append(f"[{name}]")
        lines.extend(f"{k} = {json.dumps(v)}" for k, v in values.items() if not isinstance(v, dict))
        for key, value in values.items():
            if isinstance(value, dict):
                table(f"{name}.{key}", value)

    for name, values in data.items():
        table(name, values)
    return "\n".join(lines) + "\n"


def surge_and_yaw_rate(toml: str) -> str:
    """`toml` flying the paper's controller with surge and yaw-rate setpoints (type_mask
    1479) unless it chooses a controller: the stub flights were written for those setpoints
    and judge the service by them (the default's moving position targets are flown in
    tests/test_default_e2e.py and on the real ArduSub)."""
    data = tomllib.loads(toml)
    controller = data.setdefault("controller", {})
    controller.setdefault("name", "bio")
    if controller["name"] == "extended":
        controller.setdefault("extended", {}).setdefault("fully_actuated", False)
    return toml_text(data)


@contextlib.asynccontextmanager
async def flight(
    workdir: Path,
    scenario: str = "polyline",
    service_toml: str = "",
    stub_args: Sequence[str] = (),
    service_args: Sequence[str] = (),
    speedup: float = SPEEDUP,
) -> AsyncIterator[StubFlight]:
    """The stub with `scenario` at `speedup`, the service on it (`guidance run` with
    `service_args` after its configuration), a pilot on the stub's GCS port; logs and
    configuration in `workdir`."""
    companion, gcs = free_udp_port(), free_udp_port()
    track_log, setpoint_log = workdir / "track.jsonl", workdir / "setpoints.jsonl"
    stub_argv = [
        "--scenario",
        scenario,
        "--speedup",
        str(speedup),
        "--link",
        f"udpin:127.0.0.1:{companion}",
        "--link",
        f"udpin:127.0.0.1:{gcs}",
        "--track-log",
        str(track_log),
        "--setpoint-log",
        str(setpoint_log),
        *stub_args,
    ]
    async with SitlProcess(stub_argv, log_path=workdir / "sitl.log") as stub:
        config = service_config(workdir, companion, service_toml)
        service = await ServiceProcess.start(config, *service_args)
        pilot = await StubPilot.open(gcs)
        try:
            yield StubFlight(stub, service, pilot, track_log, setpoint_log)
        finally:
            await pilot.close()
            await service.stop()
