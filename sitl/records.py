"""What the stub records for tests and end-to-end runs: the true track and every setpoint.

In process they are lists on `SitlVehicle`; out of process `--track-log` and
`--setpoint-log` write them as JSON lines (one object per line, flushed as written, NaN
and infinities written as null so every line is strict JSON).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import IO, Any


@dataclass(frozen=True, slots=True)
class TrackSample:
    """The true pose at simulation time `t_s`."""

    t_s: float
    x_m: float
    y_m: float
    yaw_rad: float
    surge_m_s: float
    yaw_rate_rad_s: float
    mode: str
    armed: bool
    down_m: float = 0.0  # depth below the surface


@dataclass(frozen=True, slots=True)
class SetpointRecord:
    """One SET_POSITION_TARGET_LOCAL_NED as received, and what the vehicle did with it."""

    t_s: float  # simulation time at receipt
    wall_s: float  # time.time() at receipt
    source_system: int
    source_component: int
    frame: int
    type_mask: int
    x: float
    y: float
    z: float
    vx: float
    vy: float
    vz: float
    yaw: float
    yaw_rate: float
    accepted: bool
    reason: str  # why it was dropped; "" when accepted


def _strict(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


class JsonLinesWriter:
    """Appends records to a file, one JSON object per line, flushed each time."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file: IO[str] = open(self.path, "w", encoding="utf-8")  # noqa: SIM115

    def write(self, record: TrackSample | SetpointRecord) -> None:
        fields = {key: _strict(value) for key, value in asdict(record).items()}
        self._file.write(json.dumps(fields, allow_nan=False) + "\n")
        self._file.flush()

    def close(self) -> None:
        self._file.close()
