"""The `[telemetry]` table of the service configuration, as a value (docs/telemetry.md)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TelemetryConfig:
    """The `[telemetry]` table of the service configuration (defaults: loopback peer)."""

    enabled: bool = True
    mode: str = "peer"
    listen: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    connect: tuple[str, ...] = ()
    prefix: str = "uuv"
    vehicle: str = "sub1"
    state_rate_hz: float = 10.0
