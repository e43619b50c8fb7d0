"""Configuration of the SITL stub: `config/sitl.toml` (every key documented there).

`load_config(path)` reads a file with `guidance.config.toml_reader.Section`, so every problem names
the file, the key and what is wrong, and unknown keys are rejected. Every key is optional;
the defaults here are the ones the shipped file spells out. `shifted_links` applies
`--instance N` the way ArduPilot's SITL does: every port + 10 N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from guidance.config.locations import CONFIG_DIR
from guidance.config.toml_reader import Section, read_toml
from guidance.control.kinematics import wrap_angle
from guidance.control.values import Pose
from guidance.link import LinkUrlError, parse_link_url
from guidance.protocol.geodesy import GeoPoint
from sitl.ardusub_rules import MODES_BY_NAME, flight_sw_version
from sitl.status_messages import NoiseOptions
from sitl.vehicle import ModelOptions

DEFAULT_SITL_CONFIG = CONFIG_DIR / "sitl.toml"
DEFAULT_LINKS = ("udpin:127.0.0.1:14551", "udpin:127.0.0.1:14550", "tcpin:127.0.0.1:14550")
"""The companion's UDP port, a ground station's, and a TCP server on the ground station's
number: none of them is a port of ArduPilot's SITL (TCP 5760 + 10 N and up), so the stub
runs beside a real one."""
DEFAULT_ORIGIN = GeoPoint(-35.363261, 149.165230, 0.0)  # ArduPilot SITL's home (CMAC)
DEFAULT_START = Pose(0.0, 0.0, 0.0)
BODY_VELOCITY_MODES = ("at_receipt", "follows_heading")
VEHICLES = ("ardusub", "ideal")
"""The stub's vehicles: "ardusub", the response identified on a real ArduSub SITL
(`ModelOptions.ardusub()`, ArduSub's whole-degree yaw rate; docs/vehicle.md), and "ideal",
the paper's eq 2 flown exactly and at once (`ModelOptions()`, rates as commanded)."""
DEFAULT_VEHICLE = "ardusub"


def vehicle_model(vehicle: str) -> ModelOptions:
    """The dynamics of one of `VEHICLES`."""
    if vehicle not in VEHICLES:
        raise ValueError(f"unknown vehicle {vehicle!r} (one of {', '.join(VEHICLES)})")
    return ModelOptions.ardusub() if vehicle == "ardusub" else ModelOptions()


def vehicle_truncates_yaw_rate(vehicle: str) -> bool:
    """Whether one of `VEHICLES` flies yaw rates in whole degrees per second, as ArduSub."""
    return vehicle == "ardusub"


@dataclass(frozen=True)
class SitlConfig:
    """Everything a `SitlVehicle` needs; build one directly in tests."""

    sysid: int = 1
    compid: int = 1
    firmware_version: str = "4.5.7"
    signing_key_file: str = ""  # MAVLink 2 signing on every link (guidance.link.signing key file)
    links: tuple[str, ...] = DEFAULT_LINKS
    instance: int = 0  # every port of `links` + 10 x instance, as ArduPilot's SITL
    speedup: float = 1.0
    track_rate_hz: float = 20.0
    reboot_s: float = 4.0  # a reboot (SIGHUP, `SitlVehicle.reboot`) is silent this long
    scenario: str = ""  # "", "polyline", "trapezoid" or a scenario file
    start: Pose = DEFAULT_START  # used when no scenario is given
    origin: GeoPoint = DEFAULT_ORIGIN  # used when no scenario is given
    set_origin: bool = True  # False: no EKF origin until SET_GPS_GLOBAL_ORIGIN
    initial_mode: str = "MANUAL"
    mission_file: str = ""  # .plan or .waypoints to preload (wins over the scenario's)
    gcs_streams: bool = False  # stream pose messages on every link without being asked
    gcs_rate_hz: float = 10.0
    heartbeat_hz: float = 1.0
    sys_status_hz: float = 1.0
    mission_current_hz: float = 1.0
    model: ModelOptions = field(default_factory=lambda: vehicle_model(DEFAULT_VEHICLE))
    body_velocity: str = "at_receipt"  # or "follows_heading" (the paper's eq 2)
    ardusub_yaw_rate: bool = vehicle_truncates_yaw_rate(DEFAULT_VEHICLE)
    noise: NoiseOptions = field(default_factory=NoiseOptions)
    prearm_fail: bool = False
    mission_max_count: int = 655  # MISSION_COUNT limit, home included
    mission_upload_timeout_s: float = 8.0
    mission_resend_s: float = 1.0
    mission_request_int: bool = False  # request upload items with MISSION_REQUEST_INT
    track_log: str = ""  # JSON lines of the true pose
    setpoint_log: str = ""  # JSON lines of every setpoint received


def shifted_links(links: tuple[str, ...], instance: int) -> tuple[str, ...]:
    """The links with every network port moved up by 10 x `instance` (port 0 stays 0)."""
    if instance == 0:
        return links
    shifted = []
    for url in links:
        address = parse_link_url(url)
        if address.scheme == "serial" or address.port == 0:
            shifted.append(url)
            continue
        port = address.port + 10 * instance
        if port > 65535:
            raise LinkUrlError(f"link {url!r}: instance {instance} moves the port past 65535")
        host = f"[{address.host}]" if ":" in address.host else address.host
        shifted.append(f"{address.scheme}:{host}:{port}")
    return tuple(shifted)


def _links(section: Section) -> tuple[tuple[str, ...], int]:
    urls = section.strings("urls", DEFAULT_LINKS)
    if not urls:
        raise section.error("urls", "at least one link is needed")
    for index, url in enumerate(urls):
        try:
            parse_link_url(url)
        except LinkUrlError as exc:
            raise section.error(f"urls[{index}]", str(exc)) from None
    instance = section.integer("instance", 0, min=0, max=100)
    section.finish()
    try:
        shifted_links(urls, instance)
    except LinkUrlError as exc:
        raise section.error("instance", str(exc)) from None
    return urls, instance


def _optional_limit(section: Section, name: str, default: float = math.inf) -> float:
    """A limit where 0 means none."""
    value = section.number(name, 0.0 if math.isinf(default) else default, min=0.0)
    return math.inf if value == 0.0 else value


def _model(model: Section, current: Section, base: ModelOptions) -> ModelOptions:
    """The [model] and [current] tables over the vehicle's dynamics `base` (a key left out
    keeps the vehicle's value)."""
    speed = current.number("speed_m_s", 0.0, min=0.0)
    direction = math.radians(current.number("direction_deg", 0.0))
    current.finish()

    def at_least_0(name: str) -> float:
        value: float = getattr(base, name)
        return model.number(name, value, min=0.0)

    def positive(name: str) -> float:
        value: float = getattr(base, name)
        return model.number(name, value, positive=True)

    return ModelOptions(
        surge_lag_s=at_least_0("surge_lag_s"),
        yaw_rate_lag_s=at_least_0("yaw_rate_lag_s"),
        velocity_fast_gain=positive("velocity_fast_gain"),
        velocity_integral_time_s=at_least_0("velocity_integral_time_s"),
        velocity_delay_s=at_least_0("velocity_delay_s"),
        yaw_fast_gain=positive("yaw_fast_gain"),
        yaw_heading_gain_1_s=at_least_0("yaw_heading_gain_1_s"),
        yaw_integral_time_s=at_least_0("yaw_integral_time_s"),
        yaw_delay_s=at_least_0("yaw_delay_s"),
        max_speed_m_s=_optional_limit(model, "max_speed_m_s", base.max_speed_m_s),
        max_yaw_rate_rad_s=math.radians(
            _optional_limit(model, "max_yaw_rate_deg_s", math.degrees(base.max_yaw_rate_rad_s))
        ),
        current_n_m_s=speed * math.cos(direction),
        current_e_m_s=speed * math.sin(direction),
        position_gain_1_s=positive("position_gain_1_s"),
        position_speed_m_s=positive("position_speed_m_s"),
        position_accel_m_s2=_optional_limit(model, "position_accel_m_s2", base.position_accel_m_s2),
        track_gain_1_s=positive("track_gain_1_s"),
        track_correction_m_s=positive("track_correction_m_s"),
        track_accel_m_s2=_optional_limit(model, "track_accel_m_s2", base.track_accel_m_s2),
        track_feedforward_gain=at_least_0("track_feedforward_gain"),
        heading_pull_gain_1_s=at_least_0("heading_pull_gain_1_s"),
        shape_gain_1_s=_optional_limit(model, "shape_gain_1_s", base.shape_gain_1_s),
        shape_speed_m_s=positive("shape_speed_m_s"),
        shape_accel_m_s2=positive("shape_accel_m_s2"),
        shape_jerk_m_s3=positive("shape_jerk_m_s3"),
        shape_clock_ratio=positive("shape_clock_ratio"),
        heading_turn_band_rad=math.radians(
            model.number("heading_turn_band_deg", math.degrees(base.heading_turn_band_rad), min=0.0)
        ),
        heading_slew_max_rad_s=math.radians(
            _optional_limit(
                model, "heading_slew_max_deg_s", math.degrees(base.heading_slew_max_rad_s)
            )
        ),
        heading_gain_1_s=positive("heading_gain_1_s"),
        heading_rate_rad_s=math.radians(
            model.number("heading_rate_deg_s", math.degrees(base.heading_rate_rad_s), positive=True)
        ),
        velocity_timeout_s=positive("velocity_timeout_s"),
    )


def load_config(path: str | Path = DEFAULT_SITL_CONFIG, vehicle: str | None = None) -> SitlConfig:
    """Read and check a stub configuration file; `vehicle` (one of `VEHICLES`) replaces its
    `[vehicle] model` (the command line's `--vehicle`)."""
    file = str(path)
    root = Section(read_toml(path), file)

    vehicle_section = root.section("vehicle")
    chosen = vehicle_section.string("model", DEFAULT_VEHICLE, choices=VEHICLES)
    vehicle_section.finish()
    if vehicle is not None:
        chosen = vehicle

    identity = root.section("identity")
    sysid = identity.integer("sysid", 1, min=1, max=255)
    compid = identity.integer("compid", 1, min=1, max=255)
    firmware = identity.string("firmware_version", "4.5.7")
    try:
        flight_sw_version(firmware)
    except ValueError as exc:
        raise identity.error("firmware_version", str(exc)) from None
    signing_key_file = identity.string("signing_key_file", "")
    identity.finish()

    links, instance = _links(root.section("links"))

    time = root.section("time")
    speedup = time.number("speedup", 1.0, min=0.01, max=1000.0)
    track_rate_hz = time.number("track_rate_hz", 20.0, min=0.1, max=1000.0)
    reboot_s = time.number("reboot_s", 4.0, min=0.0, max=600.0)
    time.finish()

    start = root.section("start")
    scenario = start.string("scenario", "")
    pose = Pose(
        start.number("x_m", 0.0),
        start.number("y_m", 0.0),
        wrap_angle(math.radians(start.number("yaw_deg", 0.0))),
    )
    origin = GeoPoint(
        start.number("origin_lat_deg", DEFAULT_ORIGIN.lat_deg, min=-90.0, max=90.0),
        start.number("origin_lon_deg", DEFAULT_ORIGIN.lon_deg, min=-180.0, max=180.0),
        start.number("origin_alt_m", 0.0),
    )
    set_origin = start.boolean("set_origin", True)
    initial_mode = start.string("mode", "MANUAL", choices=tuple(MODES_BY_NAME))
    if MODES_BY_NAME[initial_mode].needs_position and not set_origin:
        raise start.error("mode", f"{initial_mode} needs an EKF origin (set_origin = true)")
    mission_file = start.string("mission_file", "")
    start.finish()

    streams = root.section("streams")
    gcs_streams = streams.boolean("gcs_streams", False)
    gcs_rate_hz = streams.number("gcs_rate_hz", 10.0, positive=True, max=1000.0)
    heartbeat_hz = streams.number("heartbeat_hz", 1.0, positive=True, max=100.0)
    sys_status_hz = streams.number("sys_status_hz", 1.0, min=0.0, max=100.0)
    mission_current_hz = streams.number("mission_current_hz", 1.0, min=0.0, max=100.0)
    streams.finish()

    model_section = root.section("model")
    model = _model(model_section, root.section("current"), vehicle_model(chosen))
    body_velocity = model_section.string("body_velocity", "at_receipt", choices=BODY_VELOCITY_MODES)
    ardusub_yaw_rate = model_section.boolean("ardusub_yaw_rate", vehicle_truncates_yaw_rate(chosen))
    model_section.finish()

    noise_section = root.section("noise")
    noise = NoiseOptions(
        position_std_m=noise_section.number("position_std_m", 0.0, min=0.0),
        heading_std_rad=math.radians(noise_section.number("heading_std_deg", 0.0, min=0.0)),
        seed=noise_section.integer("seed", 1),
    )
    noise_section.finish()

    arming = root.section("arming")
    prearm_fail = arming.boolean("prearm_fail", False)
    arming.finish()

    mission = root.section("mission")
    max_count = mission.integer("max_count", 655, min=1, max=65535)
    upload_timeout_s = mission.number("upload_timeout_s", 8.0, positive=True)
    resend_s = mission.number("resend_s", 1.0, positive=True)
    request_int = mission.boolean("request_int", False)
    mission.finish()

    logs = root.section("logs")
    track_log = logs.string("track_log", "")
    setpoint_log = logs.string("setpoint_log", "")
    logs.finish()
    root.finish()

    return SitlConfig(
        sysid=sysid,
        compid=compid,
        firmware_version=firmware,
        signing_key_file=signing_key_file,
        links=links,
        instance=instance,
        speedup=speedup,
        track_rate_hz=track_rate_hz,
        reboot_s=reboot_s,
        scenario=scenario,
        start=pose,
        origin=origin,
        set_origin=set_origin,
        initial_mode=initial_mode,
        mission_file=mission_file,
        gcs_streams=gcs_streams,
        gcs_rate_hz=gcs_rate_hz,
        heartbeat_hz=heartbeat_hz,
        sys_status_hz=sys_status_hz,
        mission_current_hz=mission_current_hz,
        model=model,
        body_velocity=body_velocity,
        ardusub_yaw_rate=ardusub_yaw_rate,
        noise=noise,
        prearm_fail=prearm_fail,
        mission_max_count=max_count,
        mission_upload_timeout_s=upload_timeout_s,
        mission_resend_s=resend_s,
        mission_request_int=request_int,
        track_log=track_log,
        setpoint_log=setpoint_log,
    )
