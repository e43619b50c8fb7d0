"""The messages the stub sends about itself, built from the autopilot's state.

Identity (HEARTBEAT, SYS_STATUS, AUTOPILOT_VERSION), pose (ATTITUDE with yawspeed,
LOCAL_POSITION_NED, GLOBAL_POSITION_INT), the EKF origin and home, MISSION_CURRENT, and
the navigation's health (GPS_RAW_INT, EKF_STATUS_REPORT). With the GPS switched off
(`Autopilot.set_gps`) they follow ArduSub's SITL: no fix at once, the EKF's horizontal
position flagged lost after `EKF_KEEPS_POSITION_S`, and no local or global position after
`POSITION_STREAM_LASTS_S` until the GPS is back.
Timestamps are simulation time since boot (the start, or the last `reboot`). Reported
position and heading carry optional Gaussian noise from a seeded generator; the truth stays
in the model. LOCAL_POSITION_NED and GLOBAL_POSITION_INT exist only once an EKF origin is
set, as on ArduSub; GPS_GLOBAL_ORIGIN and HOME_POSITION only once those are set. Latitude
and longitude relate to the local frame as ArduPilot relates them, by its flat scaling
(`guidance.protocol.location`: GLOBAL_POSITION_INT is the origin moved by `offset_e7`, as
the EKF reports it). Pure: builds message objects, sends nothing.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from guidance.link import MavMessage
from guidance.link import mavlink_dialect as m
from guidance.protocol.location import ardupilot_geo_to_ned, offset_e7, to_e7
from sitl.ardusub_rules import (
    CAPABILITIES,
    EKF_GOOD_FLAGS,
    EKF_KEEPS_POSITION_S,
    EKF_NO_POSITION_FLAGS,
    POSITION_STREAM_LASTS_S,
    SENSORS,
    base_mode,
    flight_sw_version,
    system_status,
)
from sitl.autopilot import Autopilot

ATTITUDE = m.MAVLINK_MSG_ID_ATTITUDE
LOCAL_POSITION_NED = m.MAVLINK_MSG_ID_LOCAL_POSITION_NED
GLOBAL_POSITION_INT = m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
POSE_MESSAGES = frozenset({ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT})
"""The messages `pause_pose_streams` holds back."""

DEFAULT_INTERVAL_S: dict[int, float] = {
    m.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    m.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    ATTITUDE: 0.1,
    LOCAL_POSITION_NED: 0.1,
    GLOBAL_POSITION_INT: 0.1,
    m.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    m.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 1.0,
    m.MAVLINK_MSG_ID_HOME_POSITION: 1.0,
    m.MAVLINK_MSG_ID_AUTOPILOT_VERSION: 1.0,
    m.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    m.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 1.0,
}
"""Every message the stub can send on request or as a stream, with the interval that
SET_MESSAGE_INTERVAL's "default rate" (interval 0) selects."""


@dataclass(frozen=True, slots=True)
class NoiseOptions:
    position_std_m: float = 0.0
    heading_std_rad: float = 0.0
    seed: int = 1


@dataclass(frozen=True, slots=True)
class MissionStatus:
    """What MISSION_CURRENT reports."""

    seq: int
    total: int  # mission items, home excluded (MAVLink: home is not counted)
    state: int  # MISSION_STATE
    mode: int  # 1 in a mission mode (AUTO), 2 suspended


def _time_boot_ms(time_s: float) -> int:
    return int(time_s * 1000.0) & 0xFFFFFFFF


def _e7(degrees: float) -> int:
    return round(degrees * 1e7)


class TelemetryBuilder:
    """Builds the stub's outgoing messages; owns the noise generator."""

    def __init__(self, noise: NoiseOptions, firmware_version: str) -> None:
        self.noise = noise
        self._rng = random.Random(noise.seed)
        self._sw_version = flight_sw_version(firmware_version)
        self.boot_s = 0.0  # simulation time of the last boot: time_boot_ms counts from it

    def reboot(self, now_s: float) -> None:
        """The autopilot boots at `now_s`: time_boot_ms starts over from 0."""
        self.boot_s = now_s

    def _since_boot_s(self, ap: Autopilot) -> float:
        return max(0.0, ap.time_s - self.boot_s)

    def _noisy(self, std: float) -> float:
        return self._rng.gauss(0.0, std) if std > 0.0 else 0.0

    def build(self, message_id: int, ap: Autopilot, mission: MissionStatus) -> MavMessage | None:
        """The message `message_id` now, or None if the vehicle has nothing to say."""
        match message_id:
            case m.MAVLINK_MSG_ID_HEARTBEAT:
                return self.heartbeat(ap)
            case m.MAVLINK_MSG_ID_SYS_STATUS:
                return self.sys_status()
            case m.MAVLINK_MSG_ID_ATTITUDE:
                return self.attitude(ap)
            case m.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                return self.local_position(ap)
            case m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
                return self.global_position(ap)
            case m.MAVLINK_MSG_ID_MISSION_CURRENT:
                return m.MAVLink_mission_current_message(
                    mission.seq, mission.total, mission.state, mission.mode
                )
            case m.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:
                return self.origin(ap)
            case m.MAVLINK_MSG_ID_HOME_POSITION:
                return self.home(ap)
            case m.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
                return self.autopilot_version()
            case m.MAVLINK_MSG_ID_GPS_RAW_INT:
                return self.gps_raw(ap)
            case m.MAVLINK_MSG_ID_EKF_STATUS_REPORT:
                return self.ekf_status(ap)
        return None

    def heartbeat(self, ap: Autopilot) -> MavMessage:
        return m.MAVLink_heartbeat_message(
            m.MAV_TYPE_SUBMARINE,
            m.MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode(ap.mode, ap.armed),
            ap.mode.number,
            system_status(ap.armed),
            3,
        )

    def sys_status(self) -> MavMessage:
        present, enabled, health = SENSORS
        return m.MAVLink_sys_status_message(
            present, enabled, health, 0, 12600, 0, 100, 0, 0, 0, 0, 0, 0, 0, 0, 0
        )

    def autopilot_version(self) -> MavMessage:
        return m.MAVLink_autopilot_version_message(
            CAPABILITIES,
            self._sw_version,
            0,
            0,
            0,
            [0] * 8,
            [0] * 8,
            [0] * 8,
            0,
            0,
            0,
            [0] * 18,
        )

    def attitude(self, ap: Autopilot) -> MavMessage:
        yaw = math.remainder(
            ap.model.pose.yaw_rad + self._noisy(self.noise.heading_std_rad), math.tau
        )
        return m.MAVLink_attitude_message(
            _time_boot_ms(self._since_boot_s(ap)), 0.0, 0.0, yaw, 0.0, 0.0, ap.model.yaw_rate_rad_s
        )

    def _reported_position(self, ap: Autopilot) -> tuple[float, float]:
        std = self.noise.position_std_m
        return ap.model.pose.x_m + self._noisy(std), ap.model.pose.y_m + self._noisy(std)

    def gps_raw(self, ap: Autopilot) -> MavMessage:
        fix = m.GPS_FIX_TYPE_RTK_FIXED if ap.gps_off_since_s is None else m.GPS_FIX_TYPE_NO_FIX
        lat_e7 = lon_e7 = 0
        if ap.origin is not None and ap.gps_off_since_s is None:
            pose = ap.model.pose
            lat_e7, lon_e7 = offset_e7(
                to_e7(ap.origin.lat_deg), to_e7(ap.origin.lon_deg), pose.x_m, pose.y_m
            )
        satellites = 10 if ap.gps_off_since_s is None else 3
        time_us = int(self._since_boot_s(ap) * 1e6)
        return m.MAVLink_gps_raw_int_message(
            time_us, fix, lat_e7, lon_e7, 0, 121, 200, 0, 0, satellites
        )

    def ekf_status(self, ap: Autopilot) -> MavMessage:
        lost = ap.origin is None or ap.gps_off_for_s > EKF_KEEPS_POSITION_S
        flags = EKF_NO_POSITION_FLAGS if lost else EKF_GOOD_FLAGS
        return m.MAVLink_ekf_status_report_message(flags, 0.01, 0.01, 0.01, 0.03, 0.0)

    @staticmethod
    def _position_lost(ap: Autopilot) -> bool:
        return ap.gps_off_for_s > POSITION_STREAM_LASTS_S

    def local_position(self, ap: Autopilot) -> MavMessage | None:
        if ap.origin is None or self._position_lost(ap):
            return None
        north, east = self._reported_position(ap)
        vn, ve = ap.model.ground_velocity_m_s
        model = ap.model
        return m.MAVLink_local_position_ned_message(
            _time_boot_ms(self._since_boot_s(ap)),
            north,
            east,
            model.down_m,
            vn,
            ve,
            model.vertical_velocity_m_s if model.active else 0.0,
        )

    def global_position(self, ap: Autopilot) -> MavMessage | None:
        if ap.origin is None or self._position_lost(ap):
            return None
        north, east = self._reported_position(ap)
        # As ArduPilot's EKF reports its position: the origin moved by Location::offset.
        lat_e7, lon_e7 = offset_e7(to_e7(ap.origin.lat_deg), to_e7(ap.origin.lon_deg), north, east)
        alt_m = ap.origin.alt_m - ap.model.down_m
        home_alt_m = ap.home.alt_m if ap.home is not None else ap.origin.alt_m
        vn, ve = ap.model.ground_velocity_m_s
        heading_deg = math.degrees(ap.model.pose.yaw_rad + self._noisy(self.noise.heading_std_rad))
        return m.MAVLink_global_position_int_message(
            _time_boot_ms(self._since_boot_s(ap)),
            lat_e7,
            lon_e7,
            round(alt_m * 1000.0),
            round((alt_m - home_alt_m) * 1000.0),
            round(vn * 100.0),
            round(ve * 100.0),
            round((ap.model.vertical_velocity_m_s if ap.model.active else 0.0) * 100.0),
            round(heading_deg * 100.0) % 36000,
        )

    def origin(self, ap: Autopilot) -> MavMessage | None:
        if ap.origin is None:
            return None
        return m.MAVLink_gps_global_origin_message(
            _e7(ap.origin.lat_deg),
            _e7(ap.origin.lon_deg),
            round(ap.origin.alt_m * 1000.0),
            int(self._since_boot_s(ap) * 1e6),
        )

    def home(self, ap: Autopilot) -> MavMessage | None:
        if ap.home is None or ap.origin is None:
            return None
        local = ardupilot_geo_to_ned(ap.home, ap.origin)
        return m.MAVLink_home_position_message(
            _e7(ap.home.lat_deg),
            _e7(ap.home.lon_deg),
            round(ap.home.alt_m * 1000.0),
            local.north_m,
            local.east_m,
            local.down_m,
            [1.0, 0.0, 0.0, 0.0],
            0.0,
            0.0,
            0.0,
            int(self._since_boot_s(ap) * 1e6),
        )
