"""Readers of the service configuration's `[telemetry]` and `[depth]` tables into the
settings values of the parts they configure."""

from __future__ import annotations

from guidance.config.toml_reader import Section
from guidance.control.depth import DepthSettings
from guidance.telemetry.config import TelemetryConfig
from guidance.telemetry.keys import key_problem


def read_telemetry(section: Section) -> TelemetryConfig:
    """Read (and `finish`) the `[telemetry]` table; ConfigError on a bad value.

    Endpoints are only checked for type here: an endpoint zenoh cannot use is reported by
    `Telemetry.open`, which lets the service fly on without telemetry.
    """
    default = TelemetryConfig()
    config = TelemetryConfig(
        enabled=section.boolean("enabled", default.enabled),
        mode=section.string("mode", default.mode, choices=("peer", "client")),
        listen=section.strings("listen", default.listen),
        connect=section.strings("connect", default.connect),
        prefix=section.string("prefix", default.prefix),
        vehicle=section.string("vehicle", default.vehicle),
        state_rate_hz=section.number(
            "state_rate_hz", default.state_rate_hz, positive=True, max=1000.0
        ),
    )
    for name, value, single in (
        ("prefix", config.prefix, False),
        ("vehicle", config.vehicle, True),
    ):
        problem = key_problem(value, single_chunk=single)
        if problem:
            raise section.error(name, f"{problem}; got {value!r}")
    if config.mode == "client" and not config.connect:
        raise section.error("connect", "client mode needs at least one connect endpoint")
    section.finish()
    return config


def read_depth(section: Section) -> DepthSettings:
    """Read (and `finish`) the `[depth]` table; ConfigError on a bad value."""
    d = DepthSettings()
    settings = DepthSettings(
        follow=section.boolean("follow", d.follow),
        max_speed_m_s=section.number("max_speed_m_s", d.max_speed_m_s, positive=True, max=2.0),
        max_accel_m_s2=section.number("max_accel_m_s2", d.max_accel_m_s2, positive=True, max=5.0),
        gain_1_s=section.number("gain_1_s", d.gain_1_s, positive=True, max=10.0),
    )
    section.finish()
    return settings
