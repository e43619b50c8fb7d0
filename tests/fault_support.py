"""Fault-injection flights: the SITL stub and the service as processes, the fault proxy
(`sitl.faultproxy`, in this test process) between them, and a pilot on the stub's GCS port.

    service --udpout--> FaultProxy --> stub companion port (udpin)
    pilot   --udpout------------------> stub GCS port (udpin)

The stub's logs are the ground truth, as in `e2e_support`; the service's own counters are
read from the `counters {...}` that ends the last line it logs when it stops.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import time
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from e2e_support import SPEEDUP, ServiceProcess, StubFlight, StubPilot, surge_and_yaw_rate

from guidance.link import open_link
from guidance.link.signing import read_key_file
from guidance.tools.ports import free_udp_port
from guidance.tools.rig import read_json_lines
from sitl.faultproxy import FaultProxy, FaultSpec
from sitl.process import SitlProcess

VELOCITY_MASK = 1479
LIMIT_SURGE_M_S = 1.0
LIMIT_YAW_RATE_RAD_S = math.radians(60.0)
FLOAT32_ROUNDING = 1.0 + 2.0**-23
PASSPHRASE = "correct horse battery staple"
LOG_SLACK_S = 0.2
"""How late the test may read a service log line on a loaded two-core machine (the line's
time is when the test read it from the service's pipe, not when it was written)."""


@dataclass
class LiveFlight(StubFlight):
    """A `StubFlight` whose logs may be read while the stub writes them."""

    def setpoints(self, source_component: int = 191) -> list[dict[str, Any]]:
        records = read_json_lines(self.setpoint_log)
        return [r for r in records if r["source_component"] == source_component]

    def track(self) -> list[dict[str, Any]]:
        return read_json_lines(self.track_log)


@dataclass
class FaultFlight(LiveFlight):
    proxy: FaultProxy

    async def counters(self) -> dict[str, int]:
        """Stop the service and return the counters it logged on the way out."""
        await self.service.stop()
        return service_counters(self.service)


def service_counters(service: ServiceProcess) -> dict[str, int]:
    for _, line in service.lines:
        _, found, text = line.partition(" counters ")
        if found:
            counters: dict[str, int] = json.loads(text)
            return counters
    tail = "\n".join(line for _, line in service.lines[-20:])
    raise AssertionError(f"the service logged no counters; last lines:\n{tail}")


def write_key_file(tmp_path: Path, passphrase: str = PASSPHRASE, mode: int = 0o600) -> Path:
    path = tmp_path / "signing.key"
    path.write_text(passphrase + "\n")
    os.chmod(path, mode)
    return path


def write_service_config(
    tmp_path: Path,
    link: str,
    autopilot: str = "",
    extra: str = "",
    telemetry_port: int | None = None,
    name: str = "guidance.toml",
) -> Path:
    """A service configuration on `link`; `autopilot` adds keys to the [autopilot] table,
    `extra` adds tables. Telemetry is off unless `telemetry_port` is given (a zenoh peer
    listening there on loopback)."""
    telemetry = (
        "enabled = false"
        if telemetry_port is None
        else f'enabled = true\nlisten = ["tcp/127.0.0.1:{telemetry_port}"]'
    )
    path = tmp_path / name
    text = f'[autopilot]\nlink = "{link}"\n{autopilot}\n[telemetry]\n{telemetry}\n{extra}'
    path.write_text(surge_and_yaw_rate(text))
    return path


def stub_argv(
    tmp_path: Path, scenario: str, companion: str, gcs_port: int, extra: Sequence[str]
) -> list[str]:
    return [
        "--scenario",
        scenario,
        "--speedup",
        str(SPEEDUP),
        "--link",
        companion,
        "--link",
        f"udpin:127.0.0.1:{gcs_port}",
        "--track-log",
        str(tmp_path / "track.jsonl"),
        "--setpoint-log",
        str(tmp_path / "setpoints.jsonl"),
        *extra,
    ]


@contextlib.asynccontextmanager
async def fault_flight(
    tmp_path: Path,
    *,
    scenario: str = "polyline",
    service_toml: str = "",
    stub_args: Sequence[str] = (),
    uplink: FaultSpec | None = None,
    downlink: FaultSpec | None = None,
    seed: int = 1,
    signing_key: Path | None = None,
    telemetry_port: int | None = None,
) -> AsyncIterator[FaultFlight]:
    """The stub with `scenario`, the service on it through the proxy, a pilot on the stub's
    GCS port. With `signing_key` the stub, the service and the pilot all sign."""
    companion, gcs = free_udp_port(), free_udp_port()
    extra = [*signing_args(signing_key), *stub_args]
    argv = stub_argv(tmp_path, scenario, f"udpin:127.0.0.1:{companion}", gcs, extra)
    async with SitlProcess(argv, log_path=tmp_path / "sitl.log") as stub:
        proxy = FaultProxy(
            ("127.0.0.1", companion), seed, uplink or FaultSpec(), downlink or FaultSpec()
        )
        async with proxy:
            link = f"udpout:127.0.0.1:{proxy.listen_address[1]}"
            config = write_service_config(
                tmp_path, link, key_line(signing_key), service_toml, telemetry_port
            )
            async with service_and_pilot(config, gcs, signing_key) as (service, pilot):
                logs = (tmp_path / "track.jsonl", tmp_path / "setpoints.jsonl")
                yield FaultFlight(stub, service, pilot, *logs, proxy)


def signing_args(signing_key: Path | None) -> list[str]:
    """The stub's command-line flags for a key (none without one)."""
    return ["--signing-key", str(signing_key)] if signing_key else []


def key_line(signing_key: Path | None) -> str:
    """The [autopilot] line of the service's configuration for a key."""
    return f'signing_key_file = "{signing_key}"' if signing_key else ""


@contextlib.asynccontextmanager
async def service_and_pilot(
    config: Path, gcs_port: int, signing_key: Path | None
) -> AsyncIterator[tuple[ServiceProcess, StubPilot]]:
    """The service process on `config` and a pilot on the stub's GCS port."""
    service = await ServiceProcess.start(config)
    pilot = await open_pilot(gcs_port, signing_key)
    try:
        yield service, pilot
    finally:
        await pilot.close()
        await service.stop()


async def open_pilot(port: int, signing_key: Path | None = None) -> StubPilot:
    link = await open_link(f"udpout:127.0.0.1:{port}", 255, 190)
    if signing_key is not None:
        link.enable_signing(read_key_file(signing_key), link_id=7)
    return StubPilot(link)


async def wait_until(condition: Callable[[], bool], timeout_s: float, what: str) -> float:
    """Poll `condition` until it holds; the wall time (time.time()) when it did."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out after {timeout_s} s waiting for {what}"
        await asyncio.sleep(0.02)
    return time.time()


def is_zero(record: dict[str, Any]) -> bool:
    return bool(
        record["type_mask"] == VELOCITY_MASK and record["vx"] == 0.0 and record["yaw_rate"] == 0.0
    )


STOP_MASK = 448  # position with zero velocity, and a heading


def pose_at(track: Sequence[dict[str, Any]], t_s: float) -> dict[str, Any]:
    """The stub's true pose (a track record) nearest simulation time `t_s`."""
    return min(track, key=lambda p: abs(p["t_s"] - t_s))


def is_stop_at(record: dict[str, Any], pose: dict[str, Any], within_m: float = 0.1) -> bool:
    """What the service leaves on the wire when it stops (SIGTERM, SIGINT, a crash) with a
    sane pose: a hold at the vehicle's position `pose` (a track record), zero velocity."""
    return bool(
        record["type_mask"] == STOP_MASK
        and record["vx"] == record["vy"] == 0.0
        and math.hypot(record["x"] - pose["x_m"], record["y"] - pose["y_m"]) <= within_m
    )


def is_moving(record: dict[str, Any]) -> bool:
    return bool(record["type_mask"] == VELOCITY_MASK and not is_zero(record))


def assert_commands_safe(records: list[dict[str, Any]]) -> None:
    """Every setpoint finite and within the limits (to the float32 rounding of the wire)."""
    assert records, "no setpoints at all"
    for record in records:
        for key in ("vx", "vy", "vz", "yaw_rate"):
            value = record[key]
            assert value is not None and math.isfinite(value), f"non-finite {key}: {record}"
        if record["type_mask"] == VELOCITY_MASK:
            assert abs(record["vx"]) <= LIMIT_SURGE_M_S * FLOAT32_ROUNDING, record
            assert abs(record["yaw_rate"]) <= LIMIT_YAW_RATE_RAD_S * FLOAT32_ROUNDING, record


def describe(record: dict[str, Any]) -> str:
    return f"u {record['vx']:+.3f} m/s, r {record['yaw_rate']:+.3f} rad/s"


@dataclass
class ListeningFlight(LiveFlight):
    service_port: int


@contextlib.asynccontextmanager
async def listening_flight(
    tmp_path: Path, signing_key: Path | None = None
) -> AsyncIterator[ListeningFlight]:
    """The service listening (`udpin:`, as behind BlueOS's router), the stub sending to it
    (`udpout:`), a pilot on the stub's GCS port; anyone can send to the service's port."""
    service_port, gcs = free_udp_port(), free_udp_port()
    companion = f"udpout:127.0.0.1:{service_port}"
    argv = stub_argv(tmp_path, "polyline", companion, gcs, signing_args(signing_key))
    async with SitlProcess(argv, log_path=tmp_path / "sitl.log") as stub:
        link = f"udpin:127.0.0.1:{service_port}"
        config = write_service_config(tmp_path, link, key_line(signing_key))
        async with service_and_pilot(config, gcs, signing_key) as (service, pilot):
            logs = (tmp_path / "track.jsonl", tmp_path / "setpoints.jsonl")
            yield ListeningFlight(stub, service, pilot, *logs, service_port)


async def engage_and_track(f: StubFlight) -> None:
    """Wait for a mission, engage as the pilot, wait until the service tracks."""
    await f.service.wait_log("-> ready", timeout_s=30.0)
    await f.pilot.engage()
    await f.service.wait_log("ready -> tracking")


def setpoint_rate_hz(
    records: list[dict[str, Any]], start_wall_s: float, end_wall_s: float
) -> float:
    """Setpoints received per second of wall time in [start, end)."""
    inside = [r for r in records if start_wall_s <= r["wall_s"] < end_wall_s]
    return len(inside) / (end_wall_s - start_wall_s)
