"""A forger, run as its own process by the signing tests: it sends unsigned messages that
claim to come from the autopilot (system 1, component 1) to a UDP port on loopback.

    python tests/forger.py PORT DURATION_S RATE_HZ

Each round: a HEARTBEAT saying MANUAL and disarmed, an ATTITUDE and a LOCAL_POSITION_NED
with NaN, a MISSION_CURRENT and a MISSION_COUNT announcing a 42-item mission, and that
mission's first items (waypoints 100 m north) addressed to the companion (1, 191).
Prints `forger: sent N` when done.
"""

from __future__ import annotations

import math
import socket
import sys
import time

from pymavlink.dialects.v20 import ardupilotmega as m

COMPANION = (1, 191)


def forged_round(round_index: int) -> list[object]:
    t_ms = 10_000_000 + round_index * 50
    items = [
        m.MAVLink_mission_item_int_message(
            *COMPANION, seq, 3, 16, 0, 1, 0, 0, 0, 0, -353623610 + seq, 1491652300, 0.0, 0
        )
        for seq in range(3)
    ]
    return [
        m.MAVLink_heartbeat_message(12, 3, 81, 19, 3, 3),
        m.MAVLink_attitude_message(t_ms, 0.0, 0.0, math.nan, 0.0, 0.0, 0.0),
        m.MAVLink_local_position_ned_message(t_ms, math.nan, 100.0, 0.0, 0.0, 0.0, 0.0),
        m.MAVLink_mission_current_message(1, 41, 2, 2),
        m.MAVLink_mission_count_message(*COMPANION, 42, 0),
        *items,
    ]


def main(argv: list[str]) -> int:
    port, duration_s, rate_hz = int(argv[1]), float(argv[2]), float(argv[3])
    mav = m.MAVLink(None, 1, 1)
    sent = 0
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        end = time.monotonic() + duration_s
        round_index = 0
        while time.monotonic() < end:
            for msg in forged_round(round_index):
                sock.sendto(msg.pack(mav), ("127.0.0.1", port))  # type: ignore[attr-defined]
                sent += 1
            round_index += 1
            time.sleep(1.0 / rate_hz)
    print(f"forger: sent {sent}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
