"""An ArduSub-like MAVLink vehicle for tests, demos and rehearsals.

By default the vehicle answers as a real ArduSub does (`ModelOptions.ardusub()`, identified
on ArduPilot's SITL: docs/vehicle.md); `--vehicle ideal` flies the paper's eq 2 exactly.
`SitlVehicle(SitlConfig(...))` runs it in process (`async with sim: ...`); the
`guidance-sitl` command runs it as a process. See `sitl.server` and `config/sitl.toml`.
"""

from sitl.autopilot import VehicleState
from sitl.config import SitlConfig, load_config
from sitl.records import SetpointRecord, TrackSample
from sitl.server import SitlVehicle
from sitl.vehicle import ModelOptions

__all__ = [
    "ModelOptions",
    "SetpointRecord",
    "SitlConfig",
    "SitlVehicle",
    "TrackSample",
    "VehicleState",
    "load_config",
]
