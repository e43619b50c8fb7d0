"""The service's configuration: `config/guidance.toml`, validated on load.

Every key has a default (the embedded defaults are those of `config/guidance.toml`); a file
only needs the keys it changes. Errors name the file, the key and the problem
(`guidance.config.toml_reader.ConfigError`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from guidance.config.extended import read_extended_options
from guidance.config.locations import DEFAULT_CONFIG
from guidance.config.tables import read_depth, read_telemetry
from guidance.config.toml_reader import ConfigError, Section, read_toml
from guidance.control.depth import DepthSettings
from guidance.control.extended import DEFAULT_OPTIONS, ExtendedOptions
from guidance.control.factory import CONTROLLER_NAMES
from guidance.control.gains import PRESETS, Gains
from guidance.control.limits import Limits
from guidance.link import LinkUrlError, parse_link_url
from guidance.link.signing import KeyFileError, read_key_file
from guidance.telemetry.config import TelemetryConfig

SERVICE_OPTIONS = replace(DEFAULT_OPTIONS, fully_actuated=True)
"""The service's default `[controller.extended]`: ArduSub's vectored frames (the BlueROV2
and its kin) are fully actuated in the horizontal plane; `fully_actuated = false` flies
surge and yaw rate only."""
_DEFAULT_PRESETS = {"extended": "extended", "bio": "table1", "smc": "table1"}
"""The gains each controller flies unless a preset is named."""

TARGET_FORMS = ("stopping", "velocity")
"""How a moving target goes on the wire (`[autopilot] target_form`, guidance.protocol.setpoints)."""

_GAIN_KEYS = ("k1", "k2", "delta1", "delta2", "a1", "a2", "b1", "b2", "d1", "d2")


@dataclass(frozen=True)
class AutopilotConfig:
    link: str = "udpout:127.0.0.1:14551"
    system_id: int = 0
    component_id: int = 191
    target_system: int = 0
    target_component: int = 1
    heartbeat_timeout_s: float = 3.0
    pose_rate_hz: float = 50.0
    engage: bool = False
    reconnect_delay_s: float = 1.0
    whole_degree_yaw_rate: bool = True
    target_form: str = "stopping"
    target_lead_s: float = 1.0
    yaw_lead_s: float = 0.12
    signing_key_file: str = ""
    signing_key: bytes | None = field(default=None, repr=False)  # read from signing_key_file


@dataclass(frozen=True)
class ControllerConfig:
    name: str = "extended"
    preset: str = "extended"
    gains: Gains = PRESETS["extended"]
    speed_m_s: float = 0.5
    start: str = "vehicle"
    extended: ExtendedOptions = SERVICE_OPTIONS  # [controller.extended], for "extended"


@dataclass(frozen=True)
class LoopConfig:
    setpoint_rate_hz: float = 20.0
    pose_timeout_s: float = 0.4
    max_pose_range_m: float = 10000.0


@dataclass(frozen=True)
class MissionConfig:
    max_range_m: float = 5000.0
    done_tolerance_m: float = 0.05
    done_timeout_s: float = 30.0
    done_speed_m_s: float = 0.1
    end_action: str = "hold"
    poll_interval_s: float = 2.0


@dataclass(frozen=True)
class ServiceConfig:
    autopilot: AutopilotConfig = field(default_factory=AutopilotConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    limits: Limits = field(default_factory=lambda: Limits(surge_max_m_s=1.0))
    loop: LoopConfig = field(default_factory=LoopConfig)
    mission: MissionConfig = field(default_factory=MissionConfig)
    telemetry: TelemetryConfig = field(default_factory=TelemetryConfig)
    depth: DepthSettings = field(default_factory=DepthSettings)
    source: str = "<defaults>"

    def with_link(self, url: str) -> ServiceConfig:
        """The same configuration talking to another autopilot link (`--link`)."""
        try:
            parse_link_url(url)
        except LinkUrlError as exc:
            raise ConfigError("--link", "", str(exc)) from None
        return replace(self, autopilot=replace(self.autopilot, link=url))


def _autopilot(section: Section) -> AutopilotConfig:
    d = AutopilotConfig()
    link = section.string("link", d.link)
    try:
        parse_link_url(link)
    except LinkUrlError as exc:
        raise section.error("link", str(exc)) from None
    config = AutopilotConfig(
        link=link,
        system_id=section.integer("system_id", d.system_id, min=0, max=255),
        component_id=section.integer("component_id", d.component_id, min=1, max=255),
        target_system=section.integer("target_system", d.target_system, min=0, max=255),
        target_component=section.integer("target_component", d.target_component, min=1, max=255),
        heartbeat_timeout_s=section.number(
            "heartbeat_timeout_s", d.heartbeat_timeout_s, min=0.5, max=60.0
        ),
        pose_rate_hz=section.number("pose_rate_hz", d.pose_rate_hz, min=1.0, max=200.0),
        engage=section.boolean("engage", d.engage),
        reconnect_delay_s=section.number(
            "reconnect_delay_s", d.reconnect_delay_s, min=0.05, max=60.0
        ),
        whole_degree_yaw_rate=section.boolean("whole_degree_yaw_rate", d.whole_degree_yaw_rate),
        target_form=section.string("target_form", d.target_form, choices=TARGET_FORMS),
        target_lead_s=section.number("target_lead_s", d.target_lead_s, min=0.0, max=5.0),
        yaw_lead_s=section.number("yaw_lead_s", d.yaw_lead_s, min=0.0, max=2.0),
        **_signing(section),
    )
    section.finish()
    return config


def _signing(section: Section) -> dict[str, Any]:
    """`signing_key_file` and the key read from it (a path relative to the config file's
    directory); a key file that is missing, empty or readable by others is refused."""
    name = section.string("signing_key_file", "")
    if not name:
        return {}
    path = Path(section.file).parent / Path(name).expanduser()
    try:
        return {"signing_key_file": str(path), "signing_key": read_key_file(path)}
    except KeyFileError as exc:
        raise section.error("signing_key_file", str(exc)) from None


def _controller(section: Section) -> ControllerConfig:
    d = ControllerConfig()
    name = section.string("name", d.name, choices=CONTROLLER_NAMES)
    preset = section.string("preset", _DEFAULT_PRESETS[name], choices=tuple(PRESETS))
    base = PRESETS[preset]
    overrides = {
        key: section.number(key, getattr(base, key), positive=True)
        for key in _GAIN_KEYS
        if section.has(key)
    }
    config = ControllerConfig(
        name=name,
        preset=preset,
        gains=replace(base, **overrides),
        speed_m_s=section.number("speed_m_s", d.speed_m_s, positive=True, max=5.0),
        start=section.string("start", d.start, choices=("vehicle", "first_waypoint")),
        extended=read_extended_options(section.section("extended"), d.extended),
    )
    section.finish()
    return config


def _limits(section: Section) -> Limits:
    surge = section.number("surge_max_m_s", 1.0, positive=True, max=5.0)
    yaw_rate_deg = section.number("yaw_rate_max_deg_s", 60.0, positive=True, max=60.0)
    surge_accel = section.number("surge_accel_max_m_s2", 0.0, min=0.0, max=100.0)
    yaw_accel_deg = section.number("yaw_accel_max_deg_s2", 0.0, min=0.0, max=10000.0)
    section.finish()
    return Limits(
        surge_max_m_s=surge,
        yaw_rate_max_rad_s=math.radians(yaw_rate_deg),
        surge_accel_max_m_s2=surge_accel or None,
        yaw_accel_max_rad_s2=math.radians(yaw_accel_deg) or None,
    )


def _loop(section: Section) -> LoopConfig:
    d = LoopConfig()
    config = LoopConfig(
        setpoint_rate_hz=section.number("setpoint_rate_hz", d.setpoint_rate_hz, min=1.0, max=100.0),
        pose_timeout_s=section.number("pose_timeout_s", d.pose_timeout_s, min=0.05, max=10.0),
        max_pose_range_m=section.number("max_pose_range_m", d.max_pose_range_m, positive=True),
    )
    section.finish()
    return config


def _mission(section: Section) -> MissionConfig:
    d = MissionConfig()
    config = MissionConfig(
        max_range_m=section.number("max_range_m", d.max_range_m, positive=True, max=100000.0),
        done_tolerance_m=section.number(
            "done_tolerance_m", d.done_tolerance_m, positive=True, max=100.0
        ),
        done_timeout_s=section.number("done_timeout_s", d.done_timeout_s, positive=True),
        done_speed_m_s=section.number("done_speed_m_s", d.done_speed_m_s, positive=True, max=5.0),
        end_action=section.string("end_action", d.end_action, choices=("hold", "zero")),
        poll_interval_s=section.number("poll_interval_s", d.poll_interval_s, min=0.0, max=3600.0),
    )
    section.finish()
    return config


def parse_config(data: dict[str, object], source: str) -> ServiceConfig:
    """Validate a parsed TOML document."""
    root = Section(data, source)
    config = ServiceConfig(
        autopilot=_autopilot(root.section("autopilot")),
        controller=_controller(root.section("controller")),
        limits=_limits(root.section("limits")),
        loop=_loop(root.section("loop")),
        mission=_mission(root.section("mission")),
        telemetry=read_telemetry(root.section("telemetry")),
        depth=read_depth(root.section("depth")),
        source=source,
    )
    root.finish()
    return config


def load_config(path: str | Path | None = None) -> ServiceConfig:
    """Load and validate a configuration file (the shipped default when `path` is None)."""
    target = DEFAULT_CONFIG if path is None else Path(path)
    return parse_config(read_toml(target), str(target))
