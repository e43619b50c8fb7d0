"""The stub's parameters: an ArduSub-like set that a ground station can list, read and set.

The names, values and types are those of an ArduSub 4.7 SITL with its default parameters
(read off one with PARAM_REQUEST_LIST; a real one has about 1400). The stub answers the
parameter protocol as ArduPilot does (its GCS_Param code, measured on the SITL):
- PARAM_REQUEST_LIST: every parameter as PARAM_VALUE, with its index and the count;
- PARAM_REQUEST_READ: by name, or by index when the index is not -1; an unknown name or
  index gets no answer;
- PARAM_SET: an unknown name or a value that is not finite gets no answer; a known one is
  stored, converted to its type as ArduPilot converts it (integers: +-0.01, then towards
  zero, clamped to the type's range), and confirmed with PARAM_VALUE on every link.
Most parameters are only stored and reported. The stub acts on `SIM_GPS1_ENABLE` (its GPS
switch), and REQUEST_DATA_STREAM sets the link's stream-rate parameters (`MAVn_POSITION`
and the rest, link n - 1) as ArduPilot sets its `SRn_` / `MAVn_` rates.
Pure: builds messages, sends nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from guidance.link import MavMessage
from guidance.link import mavlink_dialect as m

_INT8 = m.MAV_PARAM_TYPE_INT8
_INT16 = m.MAV_PARAM_TYPE_INT16
_INT32 = m.MAV_PARAM_TYPE_INT32
_REAL32 = m.MAV_PARAM_TYPE_REAL32
_INTEGER_RANGES = {
    _INT8: (-(2**7), 2**7 - 1),
    _INT16: (-(2**15), 2**15 - 1),
    _INT32: (-(2**31), 2**31 - 1),
}
_ROUNDING = 0.01
"""ArduPilot adds this (away from zero) before it truncates a value for an integer type."""

STREAM_RATE_LINKS = 3
"""Links with stream-rate parameters (`MAV1_*` .. `MAV3_*`), as on a SITL's three serials."""
STREAM_RATE_SUFFIXES: dict[int, str] = {
    m.MAV_DATA_STREAM_RAW_SENSORS: "RAW_SENS",
    m.MAV_DATA_STREAM_EXTENDED_STATUS: "EXT_STAT",
    m.MAV_DATA_STREAM_RC_CHANNELS: "RC_CHAN",
    m.MAV_DATA_STREAM_RAW_CONTROLLER: "RAW_CTRL",
    m.MAV_DATA_STREAM_POSITION: "POSITION",
    m.MAV_DATA_STREAM_EXTRA1: "EXTRA1",
    m.MAV_DATA_STREAM_EXTRA2: "EXTRA2",
    m.MAV_DATA_STREAM_EXTRA3: "EXTRA3",
}
"""REQUEST_DATA_STREAM's stream ids and the names of their rate parameters."""

ARDUSUB_DEFAULTS: tuple[tuple[str, float, int], ...] = (
    ("FORMAT_VERSION", 1.0, _INT16),
    ("MAV_SYSID", 1.0, _INT16),
    ("MAV_GCS_SYSID", 255.0, _INT16),
    ("FRAME_CONFIG", 1.0, _INT8),
    ("SURFACE_DEPTH", -10.0, _REAL32),
    ("FS_GCS_ENABLE", 2.0, _INT8),
    ("FS_GCS_TIMEOUT", 5.0, _REAL32),
    ("FS_PILOT_INPUT", 2.0, _INT8),
    ("FS_PILOT_TIMEOUT", 3.0, _REAL32),
    ("FS_LEAK_ENABLE", 1.0, _INT8),
    ("FS_EKF_ACTION", 0.0, _INT8),
    ("ARMING_CHECK", 448.0, _INT32),
    ("PILOT_SPEED_UP", 200.0, _INT16),
    ("PILOT_SPEED_DN", 0.0, _INT16),
    ("JS_GAIN_DEFAULT", 0.5, _REAL32),
    ("WP_YAW_BEHAVIOR", 4.0, _INT8),
    ("WPNAV_SPEED", 100.0, _REAL32),
    ("WPNAV_RADIUS", 200.0, _REAL32),
    ("WPNAV_SPEED_UP", 250.0, _REAL32),
    ("WPNAV_SPEED_DN", 150.0, _REAL32),
    ("WPNAV_ACCEL", 250.0, _REAL32),
    ("ATC_RAT_YAW_P", 0.18, _REAL32),
    ("PSC_POSXY_P", 2.5, _REAL32),
    ("AHRS_EKF_TYPE", 3.0, _INT8),
    ("EK3_ENABLE", 1.0, _INT8),
    ("GPS1_TYPE", 1.0, _INT8),
    ("LOG_BITMASK", 180222.0, _INT32),
    ("SERIAL0_PROTOCOL", 2.0, _INT8),
    ("SERIAL1_PROTOCOL", 2.0, _INT8),
    ("SERIAL2_PROTOCOL", 2.0, _INT8),
    *(
        (f"MAV{link}_{suffix}", 0.0, _INT16)
        for link in range(1, STREAM_RATE_LINKS + 1)
        for suffix in STREAM_RATE_SUFFIXES.values()
    ),
    ("SIM_GPS1_ENABLE", 1.0, _INT8),
    ("SIM_SPEEDUP", 1.0, _REAL32),
)
"""(name, value, MAV_PARAM_TYPE) of every parameter, in the order of their indices."""
SYSID_PARAM = "MAV_SYSID"


def stream_rate_param(link_index: int, stream_id: int) -> str | None:
    """The rate parameter of a stream on the stub's link `link_index` (0-based), if any."""
    suffix = STREAM_RATE_SUFFIXES.get(stream_id)
    if suffix is None or not 0 <= link_index < STREAM_RATE_LINKS:
        return None
    return f"MAV{link_index + 1}_{suffix}"


def as_type(value: float, param_type: int) -> float:
    """`value` as ArduPilot stores it in a parameter of `param_type`."""
    bounds = _INTEGER_RANGES.get(param_type)
    if bounds is None:
        return float(value)
    low, high = bounds
    return float(min(high, max(low, math.trunc(value + math.copysign(_ROUNDING, value)))))


@dataclass(slots=True)
class Parameter:
    name: str
    value: float
    param_type: int


class ParameterTable:
    """The parameters by index and by name."""

    def __init__(self, sysid: int) -> None:
        self._params = [Parameter(name, value, kind) for name, value, kind in ARDUSUB_DEFAULTS]
        self._index = {p.name: i for i, p in enumerate(self._params)}
        self.set(SYSID_PARAM, float(sysid))

    @property
    def count(self) -> int:
        return len(self._params)

    def value(self, name: str) -> float | None:
        index = self._index.get(name)
        return None if index is None else self._params[index].value

    def find(self, name: str, index: int) -> int | None:
        """PARAM_REQUEST_READ's choice: `index` unless it is -1, then `name`."""
        if index != -1:
            return index if 0 <= index < len(self._params) else None
        return self._index.get(name)

    def set(self, name: str, value: float) -> int | None:
        """Store `value` (converted to the parameter's type); its index, or None for an
        unknown name or a value that is not finite (no answer, as ArduPilot)."""
        index = self._index.get(name)
        if index is None or not math.isfinite(value):
            return None
        parameter = self._params[index]
        parameter.value = as_type(value, parameter.param_type)
        return index

    def message(self, index: int) -> MavMessage:
        """PARAM_VALUE of the parameter at `index`."""
        p = self._params[index]
        return m.MAVLink_param_value_message(
            p.name.encode(), p.value, p.param_type, len(self._params), index
        )

    def all_messages(self) -> list[MavMessage]:
        """The answer to PARAM_REQUEST_LIST."""
        return [self.message(index) for index in range(len(self._params))]
