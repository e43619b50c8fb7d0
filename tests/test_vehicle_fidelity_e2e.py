"""The stub's default vehicle answers the service as a real ArduSub does.

Flown with the paper's controller (Table 1 gains, delta 0.08, yaw rates sent as computed) on
a real ArduSub SITL (4.7-dev, frame vectored; docs/vehicle.md), the poly-line's yaw-rate
command is a limit cycle of +-47 to +-51 deg/s at 1.2-1.8 Hz from the first leg to the end.
The stub's identified vehicle shows it too; its ideal vehicle (eq 2 flown exactly) does not.
Judged from the stub's own setpoint log.

The stub flies at `FLIGHT_SPEEDUP`, not the rig's 4x: a loop delay is the more simulated
seconds the faster the stub runs, and on a machine busy with other work (10 processes
spinning on 2 cores) 4x adds enough of it that the ideal vehicle's yaw loop (k2 / delta2 =
25 1/s) starts a cycle of its own on the last leg (+-2 to +-6 deg/s at 3 Hz); at 2x it does
not, with 16 such processes.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

from e2e_support import flight

VELOCITY_MASK = 1479
PAPERS_CONTROLLER = """
[autopilot]
whole_degree_yaw_rate = false
[controller]
name = "bio"
preset = "table1"
"""
LEGS_S = (3.0, 17.0)  # after the first velocity setpoint: the legs, before the last waypoint
FLIGHT_SPEEDUP = 2.0
CROSSING_BAND_DEG_S = 5.0
"""How far past its mean the command has to go to count as on the other side: the ideal
vehicle's rate decays through its mean (-0.7 deg/s) after each corner, and without a band
every wiggle of that slow pass is a crossing."""


def yaw_rate_swing(records: list[dict[str, Any]]) -> tuple[float, float]:
    """Half the 2-98 % spread of the yaw-rate command over the legs (deg/s), and how often
    it crosses its mean (Hz, two crossings a cycle; a crossing goes from
    `CROSSING_BAND_DEG_S` above the mean to as far below it, or back)."""
    flown = [r for r in records if r["type_mask"] == VELOCITY_MASK]
    t0 = flown[0]["t_s"]
    rates = [math.degrees(r["yaw_rate"]) for r in flown if LEGS_S[0] <= r["t_s"] - t0 <= LEGS_S[1]]
    spread = sorted(rates)
    swing = (spread[int(0.98 * len(spread))] - spread[int(0.02 * len(spread))]) / 2.0
    mean = sum(rates) / len(rates)
    sides = [rate > mean for rate in rates if abs(rate - mean) > CROSSING_BAND_DEG_S]
    crossings = sum(1 for a, b in itertools.pairwise(sides) if a != b)
    return swing, crossings / 2.0 / (LEGS_S[1] - LEGS_S[0])


async def fly_polyline(tmp_path: Path, stub_args: list[str]) -> list[dict[str, Any]]:
    async with flight(
        tmp_path, "polyline", PAPERS_CONTROLLER, stub_args, speedup=FLIGHT_SPEEDUP
    ) as f:
        await f.service.wait_log("-> ready")
        await f.pilot.engage()
        await f.service.wait_log("ready -> tracking")
        await f.service.wait_log("mission done", timeout_s=120.0)
        return f.setpoints()


async def test_the_papers_controller_limit_cycles_on_the_identified_vehicle_as_on_ardusub(
    tmp_path: Path,
) -> None:
    (tmp_path / "ardusub").mkdir()
    (tmp_path / "ideal").mkdir()
    swing, frequency_hz = yaw_rate_swing(await fly_polyline(tmp_path / "ardusub", []))
    ideal = yaw_rate_swing(await fly_polyline(tmp_path / "ideal", ["--vehicle", "ideal"]))
    print(
        f"yaw-rate command over the legs: identified vehicle +-{swing:.0f} deg/s crossing its "
        f"mean at {frequency_hz:.2f} Hz, ideal vehicle +-{ideal[0]:.0f} deg/s (the corners) at "
        f"{ideal[1]:.2f} Hz"
    )
    assert swing >= 35.0  # the real ArduSub: +-47 deg/s on the legs
    assert 0.7 <= frequency_hz <= 2.0  # the real ArduSub: 1.75 Hz on the legs, 1.24 at the end
    assert ideal[1] <= 0.4  # no cycle: a few turns at the corners
