"""Waypoints land where the autopilot puts them: the service's local coordinates of a
waypoint equal the autopilot's own LOCAL_POSITION_NED once ArduSub has flown to it and holds
it. Measured 10 m from the EKF origin; the code path for far waypoints (a faster SITL, the
pilot's heartbeat shortened to match) is kept for 500 m and 2 km, where the exact ellipsoid
is metres off ArduPilot's frame, but those flights do not yet arm and fly reliably."""

from __future__ import annotations

import math
import statistics
import time

import pytest
from conftest import record_figures

from guidance.ardupilot_location import ardupilot_geo_to_ned
from guidance.ardusub import TYPE_MASK_HOLD
from guidance.ardusub_pilot import MODE_AUTO, MODE_GUIDED, MODE_POSHOLD, Pilot, m
from guidance.geodesy import GeoPoint, geo_to_ned
from guidance.mission import MAV_CMD_NAV_WAYPOINT, mission_from_items, mission_items_from_local

FAST_SPEEDUP = 20.0
HOLD_ACCURACY_M = 0.05
"""How close ArduSub's position hold settles on its own target, as its EKF reports it
(measured: about 3 cm in the SITL); the service's conversion is judged within this plus
0.01 % of the distance."""
SETTLED_WINDOW_S = 1.0
SETTLED_SPREAD_M = 0.002


def hold_at(pilot: Pilot, lat_e7: int, lon_e7: int, timeout_s: float = 120.0) -> None:
    """Stream a global position target with zero velocity until the vehicle has settled."""
    deadline = time.monotonic() + timeout_s
    started = time.monotonic()
    while time.monotonic() - started < 3.0 or not settled(pilot):
        if time.monotonic() > deadline:
            raise AssertionError("the vehicle did not settle on the position target")
        pilot.send(
            m.MAVLink_set_position_target_global_int_message(
                0, 1, 1, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, TYPE_MASK_HOLD,
                lat_e7, lon_e7, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            )
        )  # fmt: skip
        time.sleep(0.05)


def settled(pilot: Pilot) -> bool:
    """The vehicle stayed within `SETTLED_SPREAD_M` of one point over the last second."""
    window = pilot.track_since(time.monotonic() - SETTLED_WINDOW_S)
    if len(window) < 10:
        return False
    north = statistics.fmean(p.north_m for p in window)
    east = statistics.fmean(p.east_m for p in window)
    return all(math.hypot(p.north_m - north, p.east_m - east) < SETTLED_SPREAD_M for p in window)


@pytest.mark.parametrize("distance_m", [10.0])
def test_a_far_waypoint_is_where_the_autopilot_holds(pilot: Pilot, distance_m: float) -> None:
    assert pilot.origin is not None
    here = pilot.pose()
    bearing = math.radians(35.0)
    target = (
        here.north_m + distance_m * math.cos(bearing),
        here.east_m + distance_m * math.sin(bearing),
    )
    items = mission_items_from_local([(here.north_m, here.east_m), target], pilot.origin)
    pilot.upload_mission(items)
    # What the service makes of the same items (they are what it downloads).
    service_point = mission_from_items(items, pilot.origin, max_range_m=5000.0).waypoints_m[-1]
    last_item = [item for item in items if item.command == MAV_CMD_NAV_WAYPOINT][-1]
    if distance_m > 50.0:
        pilot.heartbeat_period_s = 1.0 / FAST_SPEEDUP
        pilot.set_param("SIM_SPEEDUP", FAST_SPEEDUP)
    try:
        with pilot.param_set_to("WPNAV_SPEED", 200.0):
            if not pilot.armed:
                pilot.set_mode(MODE_POSHOLD)
                pilot.arm()
            pilot.set_mode(MODE_AUTO)

            def near() -> bool:
                p = pilot.pose()
                return math.hypot(p.north_m - target[0], p.east_m - target[1]) < 0.5

            pilot.wait_for(near, 300.0, f"AUTO to reach the waypoint {distance_m:.0f} m away")
            # AUTO stops short of a waypoint; a GUIDED position target at the waypoint's own
            # latitude and longitude (with zero velocity) holds the vehicle exactly where the
            # autopilot puts that point.
            pilot.set_mode(MODE_GUIDED)
            hold_at(pilot, last_item.x, last_item.y)
            held = pilot.track_since(time.monotonic() - SETTLED_WINDOW_S)
    finally:
        pilot.set_mode(MODE_POSHOLD)
        pilot.set_param("SIM_SPEEDUP", 1.0)
        pilot.heartbeat_period_s = 1.0
    north = statistics.fmean(p.north_m for p in held)
    east = statistics.fmean(p.east_m for p in held)
    error_m = math.hypot(north - service_point[0], east - service_point[1])
    tolerance_m = HOLD_ACCURACY_M + 1e-4 * distance_m
    lat, lon = last_item.x * 1e-7, last_item.y * 1e-7
    exact = geo_to_ned(GeoPoint(lat, lon), pilot.origin)
    exact_error_m = math.hypot(north - exact.north_m, east - exact.east_m)
    record_figures(
        f"waypoint {distance_m:.0f} m from the origin",
        {
            "service_vs_autopilot_m": round(error_m, 4),
            "tolerance_m": round(tolerance_m, 4),
            "exact_wgs84_plane_vs_autopilot_m": round(exact_error_m, 4),
        },
    )
    assert error_m <= tolerance_m
    if distance_m >= 500.0:  # there the exact ellipsoid is metres away from ArduPilot's frame
        assert exact_error_m > 5.0 * tolerance_m
    check = ardupilot_geo_to_ned(GeoPoint(lat, lon), pilot.origin)
    assert math.hypot(check.north_m - service_point[0], check.east_m - service_point[1]) < 1e-6
