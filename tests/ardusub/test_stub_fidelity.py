"""The stub against the real autopilot: the same missions, the same shipped configuration,
the same pilot, flown on the real ArduSub SITL and on the project's stub (its default
vehicle, identified on the real SITL: docs/vehicle.md). The tracks are compared
time-aligned from the start of tracking (the stub's position at the real one's pose times).

Both target forms are flown and asserted: the shipped stopping targets and the moving
points with their velocity (`target_form = "velocity"`). The stub runs ArduSub's own
jerk-limited shaping of the position target (`sitl.shaping`, 0.5 mm RMS from the point
ArduSub logs) and its rule for a heading sent with a slew rate (a turn at the slew rate
beyond 5 degrees). Measured on this machine in two tier runs: poly-line 0.024-0.025 m RMS
apart (stopping) and 0.036-0.038 m (velocity), trapezoid 0.034 m and 0.033 m. Two real
flights of the trapezoid are themselves 0.012-0.019 m apart (two pairs, each flown one
after the other on one boot with this harness, outside the tier), the floor of this
comparison. The bound is 0.05 m for each. Before the fully actuated form's governed point
stopped waiting for the hull to turn, the trapezoid read 0.077-0.095 m: the stub turned the
hull a little sooner at the 135 degree corners, its point went on sooner, and the tracks
parted by up to 0.25 m.

The real flights of the stopping form are those of `test_missions.py` when it ran first in
the session; otherwise they are flown here. The stub flights run beside them, one form at
a time per thread, each on a stub of its own."""

from __future__ import annotations

import math
import threading
from pathlib import Path

from conftest import record_figures
from harness import (
    FlightResult,
    Service,
    StubAutopilot,
    TelemetryLog,
    fly,
    scenario_track,
    track_difference_m,
)

from guidance.tools.ardusub_pilot import Pilot

DIFFERENCE_RMS_MAX_M = 0.05
"""The largest time-aligned RMS distance between the stub's track and the real one."""
SCENARIOS = (("polyline", 0.5), ("trapezoid", 0.5))
VELOCITY_FORM = '[autopilot]\ntarget_form = "velocity"\n'
FORMS = {"velocity": VELOCITY_FORM, "stopping": ""}
"""The moving points with their velocity, and the shipped stopping targets."""


def fly_on_stub(workdir: Path, scenario: str, speed_m_s: float, form: str) -> FlightResult:
    """`scenario` flown by the service on a stub of its own, the pilot as on the real SITL."""
    name = f"stub-{scenario}-{speed_m_s:g}-{form}"
    stub = StubAutopilot(workdir, name)
    service = Service(workdir, f"tcp:127.0.0.1:{stub.serial1}", FORMS[form], f"service-{name}")
    try:
        with Pilot(f"tcp:127.0.0.1:{stub.serial2}") as pilot:
            pilot.wait_ready(timeout_s=30.0)
            telemetry = TelemetryLog(service.endpoint, "uuv", "sub1")
            try:
                return fly(pilot, telemetry, name, scenario, speed_m_s, hold_s=2.0)
            finally:
                telemetry.close()
    finally:
        service.stop()
        stub.stop()


def test_the_stub_flies_the_default_as_the_real_autopilot_does(
    pilot: Pilot, service_factory: type, flown: dict[str, FlightResult], tmp_path: Path
) -> None:
    stub_flights: dict[tuple[str, str], FlightResult] = {}
    failures: list[BaseException] = []

    def run(form: str) -> None:
        try:
            for scenario, speed_m_s in SCENARIOS:
                stub_flights[scenario, form] = fly_on_stub(tmp_path, scenario, speed_m_s, form)
        except BaseException as exc:  # reported by the test below
            failures.append(exc)

    # One thread per form, its scenarios one after the other: two stubs and their services
    # beside the real flights on two cores (four at once overloaded the machine).
    threads = [threading.Thread(target=run, args=(form,)) for form in FORMS]
    for thread in threads:
        thread.start()
    real: dict[tuple[str, str], FlightResult] = {}
    for scenario, speed_m_s in SCENARIOS:
        for form, overrides in FORMS.items():
            name = f"default {scenario} {speed_m_s}" + ("" if not overrides else f" {form}")
            if name not in flown:  # one service at a time on the SITL's SERIAL1
                service, telemetry = service_factory.start(overrides, name.replace(" ", "-"))
                flown[name] = fly(pilot, telemetry, name, scenario, speed_m_s, hold_s=2.0)
                service.stop()
            real[scenario, form] = flown[name]
    for thread in threads:
        thread.join(180.0)
    if failures:
        raise failures[0]
    checks = []
    for scenario, speed_m_s in SCENARIOS:
        for form in FORMS:
            on_real, on_stub = real[scenario, form], stub_flights[scenario, form]
            differences = track_difference_m(on_real, on_stub)
            rms_m = math.sqrt(sum(d * d for d in differences) / len(differences))
            record_figures(
                f"stub vs real ArduSub, default, {form} form, {scenario}, U {speed_m_s}",
                {
                    "difference_rms_m": round(rms_m, 3),
                    "difference_max_m": round(max(differences), 3),
                    "real_mission_s": round(on_real.mission_time_s, 1),
                    "stub_mission_s": round(on_stub.mission_time_s, 1),
                    "real_rms_m": round(on_real.rms_m, 3),
                    "stub_rms_m": round(on_stub.rms_m, 3),
                    "real_max_m": round(on_real.max_m, 3),
                    "stub_max_m": round(on_stub.max_m, 3),
                },
            )
            checks.append((scenario, form, rms_m, differences, on_real, on_stub))
    for scenario, form, rms_m, differences, on_real, on_stub in checks:
        assert on_stub.done and on_real.done, (on_stub.line(), on_real.line())
        # The comparison covers the real mission (the stub's may end a little earlier).
        assert len(differences) >= 0.9 * len(scenario_track(on_real)[0])
        why = (scenario, form, rms_m, on_stub.line(), on_real.line())
        assert rms_m <= DIFFERENCE_RMS_MAX_M, why
