"""The common companion set-up on the real ArduSub: autopilot -> MAVProxy (1.8.75, its
defaults) -> the service, MAVProxy on the SITL's SERIAL1 with `--out`s to the service and to a
listener; the pilot on SERIAL2 as in every flight of the tier.

MAVProxy re-sends REQUEST_DATA_STREAM for all streams at 4 Hz every 15 s, and ArduSub lets
each one override the service's SET_MESSAGE_INTERVAL. The poly-line at 0.5 m/s is flown
to done within the tier's figures plus 50 %; the service asks for its streams again after
each reset and says so once; and the listener (which hears what the service hears) sees
the poses back at >= 90 % of the asked 50 Hz within 1 s of every gap in them while the
service tracks and holds.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from conftest import record_figures
from harness import fly
from test_missions import CROSS_TRACK_MAX_M, RMS_MAX_M, figures

from guidance.tools.ardusub_pilot import Pilot
from guidance.tools.ardusub_sitl import ArduSubSitl
from guidance.tools.mavproxy import MavProxy, PoseTap, rate_recoveries
from guidance.tools.ports import free_udp_port

MARGIN = 1.5
POSE_RATE_HZ = 50.0  # the shipped [autopilot] pose_rate_hz
RECOVERED_WITHIN_S = 1.0
HOLD_S = 3.0
"""Held this long after done (the hold is measured by the tier's mission flights)."""


def test_the_polyline_is_flown_behind_mavproxy_and_its_stream_resets_are_undone(
    pilot: Pilot, sitl: ArduSubSitl, service_factory: type, tmp_path: Path
) -> None:
    to_service, to_tap = free_udp_port(), free_udp_port()
    tap = PoseTap(to_tap)
    outs = [f"udp:127.0.0.1:{to_service}", f"udp:127.0.0.1:{to_tap}"]
    try:
        with MavProxy(tmp_path, f"tcp:127.0.0.1:{sitl.ports.serial1}", outs) as proxy:
            proxy.wait_output("online system 1", 30.0)
            service, telemetry = service_factory.start(
                name="behind_mavproxy", link=f"udpin:127.0.0.1:{to_service}"
            )
            result = fly(
                pilot, telemetry, "default polyline 0.5 behind MAVProxy", "polyline", 0.5,
                hold_s=HOLD_S,
            )  # fmt: skip
            stopped_s = time.monotonic()
            assert service.stop() == 0
            log = service.log()
    finally:
        tap.close()
    # The gaps while the service was there to undo them: from tracking until it stopped,
    # less the time it is given to undo one.
    recoveries = rate_recoveries(
        tap.arrivals_s,
        POSE_RATE_HZ,
        since_s=result.tracking_s,
        until_s=stopped_s - 2 * RECOVERED_WITHIN_S,
    )
    after = sorted(round(r.recovered_after_s, 2) for r in recoveries)
    final = next(line for line in log.splitlines() if "guidance stopped" in line)
    requests = json.loads(final.split(" counters ", 1)[1])["stream_rate_resets"]
    record_figures(
        "behind MAVProxy 1.8.75 (defaults), polyline, U 0.5",
        {
            **figures(result),
            "streams asked again": requests,
            "gaps in the poses": len(recoveries),
            "poses back after, worst (s)": max(after, default=None),
        },
    )
    assert "within tolerance" in result.done_how, result.line()
    assert result.rms_m <= MARGIN * RMS_MAX_M, result.line()
    assert result.max_m <= MARGIN * CROSS_TRACK_MAX_M, result.line()
    assert requests >= 1, "MAVProxy resets the streams every 15 s, within the flight"
    assert recoveries
    assert all(r.recovered_after_s <= RECOVERED_WITHIN_S for r in recoveries), after
    warnings = [line for line in log.splitlines() if " WARNING " in line or " ERROR " in line]
    assert len([line for line in warnings if "poses arrive at" in line]) == 1, warnings
    assert all("poses arrive at" in line for line in warnings), warnings
