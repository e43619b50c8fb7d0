"""A small stand-in for the guidance service in telemetry tests: flies a kinematic vehicle
(guidance.control.kinematics.propagate, eq 2) along a short mission by heading-to-waypoint steering
and publishes through guidance.telemetry.publisher exactly as the service does. After the mission it
stays `done` and keeps publishing until --duration elapses or SIGINT / SIGTERM.

Prints `ready active=True|False` once telemetry is open. --track-log writes every step's pose
as JSON lines, the ground truth a recording is compared with.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import signal
import sys
import time

from guidance.control.kinematics import propagate, wrap_angle
from guidance.control.values import Pose
from guidance.telemetry.config import TelemetryConfig
from guidance.telemetry.publisher import Telemetry

WAYPOINTS_M = ((0.0, 0.0), (3.0, 0.0), (3.0, 2.0))
SPEED_M_S = 0.5
DT_S = 0.05


def parse() -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    parser.add_argument("--vehicle", default="sub1")
    parser.add_argument("--prefix", default="uuv")
    parser.add_argument("--mode", default="peer")
    parser.add_argument("--listen", action="append", default=[])
    parser.add_argument("--connect", action="append", default=[])
    parser.add_argument("--state-rate-hz", type=float, default=10.0)
    parser.add_argument("--speedup", type=float, default=4.0, help="simulated s per real s")
    parser.add_argument("--duration", type=float, default=math.inf, help="real seconds")
    parser.add_argument("--track-log")
    parser.add_argument(
        "--wait-for-subscriber", action="store_true", help="fly once someone subscribes to state"
    )
    return parser.parse_args()


def cross_track_m(x_m: float, y_m: float, a: tuple[float, float], b: tuple[float, float]) -> float:
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    s = max(0.0, min(1.0, ((x_m - ax) * dx + (y_m - ay) * dy) / (dx * dx + dy * dy)))
    return math.hypot(x_m - ax - s * dx, y_m - ay - s * dy)


def main() -> int:
    args = parse()
    logging.basicConfig(level=logging.INFO, stream=sys.stderr)
    config = TelemetryConfig(
        mode=args.mode,
        listen=tuple(args.listen),
        connect=tuple(args.connect),
        prefix=args.prefix,
        vehicle=args.vehicle,
        state_rate_hz=args.state_rate_hz,
    )
    telemetry = Telemetry.open(config, logging.getLogger("publisher"))
    stop = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.append(True))
    print(f"ready active={telemetry.active}", flush=True)
    while args.wait_for_subscriber and not stop and not telemetry.has_subscribers("state"):
        time.sleep(0.02)
    track = open(args.track_log, "w", encoding="utf-8") if args.track_log else None  # noqa: SIM115

    telemetry.mission(
        {
            "waypoints_ned_m": [[x, y, 1.0] for x, y in WAYPOINTS_M],
            "waypoints_global": [[47.0 + x * 1e-5, 8.0 + y * 1e-5, -1.0] for x, y in WAYPOINTS_M],
            "leg_speeds_m_s": [SPEED_M_S] * (len(WAYPOINTS_M) - 1),
            "skipped_items": ["seq 2: DO_CHANGE_SPEED ignored"],
            "source_count": len(WAYPOINTS_M) + 2,
        }
    )
    state = "tracking"
    telemetry.event("state", "ready -> tracking", state=state, previous="ready", t_s=0.0)
    pose, leg, t_s = Pose(0.0, -0.3, 0.0), 0, 0.0
    started = time.monotonic()
    while not stop and time.monotonic() - started < args.duration:
        a, b = WAYPOINTS_M[leg], WAYPOINTS_M[leg + 1]
        bearing = math.atan2(b[1] - pose.y_m, b[0] - pose.x_m)
        error_yaw = wrap_angle(bearing - pose.yaw_rad)
        distance = math.hypot(b[0] - pose.x_m, b[1] - pose.y_m)
        if state == "tracking":
            surge, yaw_rate = (
                SPEED_M_S * max(0.0, math.cos(error_yaw)),
                max(-1.0, min(1.0, 2 * error_yaw)),
            )
        else:
            surge, yaw_rate = 0.0, 0.0
        telemetry.setpoint(
            {
                "t_s": t_s,
                "surge_m_s": surge,
                "yaw_rate_rad_s": yaw_rate,
                "type_mask": 1479,
                "reason": "track",
            }
        )
        telemetry.state(
            {
                "t_s": t_s,
                "state": state,
                "controller": "test",
                "x_m": pose.x_m,
                "y_m": pose.y_m,
                "yaw_rad": pose.yaw_rad,
                "reference_x_m": b[0],
                "reference_y_m": b[1],
                "reference_yaw_rad": bearing,
                "error_x_m": distance * math.cos(error_yaw),
                "error_y_m": distance * math.sin(error_yaw),
                "error_yaw_rad": error_yaw,
                "surge_m_s": surge,
                "yaw_rate_rad_s": yaw_rate,
                "cross_track_m": cross_track_m(pose.x_m, pose.y_m, a, b),
                "leg": leg,
                "path_time_s": t_s,
            },
            t_s,
        )
        if track is not None:
            track.write(
                json.dumps({"t_s": t_s, "x_m": pose.x_m, "y_m": pose.y_m, "yaw_rad": pose.yaw_rad})
                + "\n"
            )
        if state == "tracking" and distance < 0.2:
            leg += 1
            if leg == len(WAYPOINTS_M) - 1:
                leg -= 1
                state = "done"
                telemetry.event(
                    "state", "tracking -> done", state=state, previous="tracking", t_s=t_s
                )
        pose = propagate(pose, surge, yaw_rate, DT_S)
        t_s += DT_S
        time.sleep(DT_S / args.speedup)
    if track is not None:
        track.close()
    telemetry.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
