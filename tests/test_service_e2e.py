"""The service and the SITL stub as separate processes over real UDP on loopback.

Everything is judged from the stub's own logs: the true track and every setpoint it
received (with the wall time it arrived), so nothing here trusts the service's word.
"""

from __future__ import annotations

import asyncio
import itertools
import math
import signal
import time
from pathlib import Path
from typing import Any

import pytest
from e2e_support import GUIDED, MANUAL, SPEEDUP, ServiceProcess, StubFlight, StubPilot, flight
from fault_support import STOP_MASK, is_stop_at, pose_at

from guidance.config.scenario import load_scenario
from guidance.control.factory import make_controller
from guidance.control.limits import Limits
from guidance.control.path import ReferencePath
from guidance.link import mavlink_dialect as m
from guidance.protocol.mission import mission_items_from_local
from guidance.tools.metrics import compute_metrics
from guidance.tools.ports import free_tcp_port, free_udp_port
from guidance.tools.simulate import simulate
from sitl.process import SitlProcess

IDEAL = ["--vehicle", "ideal"]  # eq 2 flown exactly: the paper's continuous-time reference
LIMIT_SURGE_M_S = 1.0
LIMIT_YAW_RATE_RAD_S = math.radians(60.0)
SETPOINT_PERIOD_S = 1.0 / 20.0
# Scheduling latency a busy 2-core CI machine adds to a timer before a datagram leaves.
SCHEDULING_SLACK_S = 0.03
VELOCITY_MASK, HOLD_MASK = 1479, 1472
FLOAT32_ROUNDING = 1.0 + 2.0**-23
CONTROL_TICK_S = 1.0 / 50.0  # the default pose rate
STALLED_TICKS = 3
# Rates judged over this many control ticks (0.1 s): a command's change belongs to the pose
# times it was computed between, and arrival times at the stub jitter by up to a tick or two.
SPAN_TICKS = 5
IN_FLIGHT_S = 0.02  # a datagram sent just before a state change may arrive this much later


def velocity_setpoints(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in records if r["type_mask"] == VELOCITY_MASK]


def is_zero(record: dict[str, Any]) -> bool:
    return (
        record["type_mask"] == VELOCITY_MASK and record["vx"] == 0.0 and record["yaw_rate"] == 0.0
    )


def distance_to(track_point: dict[str, Any], point: tuple[float, float]) -> float:
    return math.hypot(track_point["x_m"] - point[0], track_point["y_m"] - point[1])


async def engage_and_wait_tracking(f: StubFlight) -> None:
    await f.service.wait_log("-> ready")
    await f.pilot.engage()
    await f.service.wait_log("ready -> tracking")


async def wait_for(condition: Any, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        await asyncio.sleep(0.02)


@pytest.mark.parametrize("scenario", ["polyline", "trapezoid"])
async def test_paper_scenario_flown_through_mavlink(tmp_path: Path, scenario: str) -> None:
    waypoints = load_scenario(scenario).waypoints_m
    preset = "table1" if scenario == "polyline" else "table2"
    # Judged against the controller's own run on eq 2, so flown on the ideal vehicle.
    toml = f'[controller]\nname = "bio"\npreset = "{preset}"\n'
    async with flight(tmp_path, scenario, toml, stub_args=IDEAL) as f:
        await engage_and_wait_tracking(f)
        await f.service.wait_log("mission done", timeout_s=120.0)
        await wait_for(lambda: any(r["type_mask"] == HOLD_MASK for r in f.setpoints()), 10, "hold")
        await asyncio.sleep(1.0)  # hold a moment at the end
        records = f.setpoints()
    flown = velocity_setpoints(records)
    assert len(flown) > 100
    # Mission completed at the last waypoint: the true position, from the stub.
    final = f.track()[-1]
    assert distance_to(final, waypoints[-1]) <= 0.1
    # Never a setpoint outside the limits (to the float32 rounding of the wire).
    assert max(abs(r["vx"]) for r in flown) <= LIMIT_SURGE_M_S * FLOAT32_ROUNDING
    assert max(abs(r["yaw_rate"]) for r in flown) <= LIMIT_YAW_RATE_RAD_S * FLOAT32_ROUNDING
    # The stream never pauses longer than the minimum-rate period (wall time at the stub).
    engaged = [r for r in records if r["wall_s"] >= flown[0]["wall_s"]]
    gaps = [b["wall_s"] - a["wall_s"] for a, b in itertools.pairwise(engaged)]
    late = [g for g in gaps if g > SETPOINT_PERIOD_S + SCHEDULING_SLACK_S]
    print(
        f"{scenario}: {len(engaged)} setpoints, longest gap {max(gaps) * 1000:.1f} ms, "
        f"{len(late)} over {(SETPOINT_PERIOD_S + SCHEDULING_SLACK_S) * 1000:.0f} ms"
    )
    # At most one scheduling hiccup of a loaded machine, and never near ArduSub's 3 s timeout.
    assert len(late) <= 1
    assert max(gaps) <= 0.25
    # Bio-inspired commands start at zero and are no less smooth over MAVLink than the
    # controller is in continuous time (its own run on eq 2 at dt = 1 ms).
    assert abs(flown[0]["vx"]) < 0.05 and abs(flown[0]["yaw_rate"]) < 0.05
    surge_rates, yaw_accels = command_rates(flown, SPAN_TICKS)
    surge_rate, yaw_accel = peak_beyond_stalls(surge_rates), peak_beyond_stalls(yaw_accels)
    tick_surge_rates, tick_yaw_accels = command_rates(flown)
    fine = continuous_time_rates(scenario)
    print(
        f"{scenario}: peak |du/dt| over {SPAN_TICKS} ticks {surge_rate:.2f} m/s2 (continuous "
        f"{fine[0]:.2f}; worst single tick {tick_surge_rates[0]:.2f}), peak |dr/dt| "
        f"{yaw_accel:.1f} rad/s2 (continuous {fine[1]:.1f}; worst single tick "
        f"{tick_yaw_accels[0]:.1f}), {STALLED_TICKS} spans set aside"
    )
    # Per single tick, the change of one command over the arrival interval of two datagrams
    # is as jittery as that interval: on a loaded CI machine the trapezoid's peak per-tick
    # surge rate has read 4.4 m/s2 with three ticks set aside (2.3-2.9 on a quiet one). Over
    # 0.1 s of ticks the trapezoid reads 1.9-2.0 m/s2 against the continuous-time 1.64 (its
    # corners, sampled at 50 Hz), the poly-line 0.5-0.7 against 0.83; the plain SMC reads
    # 6.3 on the poly-line over the same spans (the test below).
    assert surge_rate <= 1.5 * fine[0] + 0.5
    assert yaw_accel <= fine[1] + 5.0


def command_rates(
    flown: list[dict[str, Any]], span_ticks: int = 1
) -> tuple[list[float], list[float]]:
    """|du/dt| and |dr/dt| across `span_ticks` successive distinct commands, largest first.

    A command is computed on each pose, so successive distinct commands are one control
    tick (1 / pose rate of vehicle time) apart; their arrival times at the stub jitter, and
    a burst of them after a stall arrives at once, so a span is never taken as shorter than
    its ticks.
    """
    distinct = [flown[0]]
    for record in flown[1:]:
        last = distinct[-1]
        if (record["vx"], record["yaw_rate"]) != (last["vx"], last["yaw_rate"]):
            distinct.append(record)
    surge, yaw = [], []
    for a, b in zip(distinct, distinct[span_ticks:], strict=False):
        dt_s = max(b["t_s"] - a["t_s"], span_ticks * CONTROL_TICK_S)
        surge.append(abs(b["vx"] - a["vx"]) / dt_s)
        yaw.append(abs(b["yaw_rate"] - a["yaw_rate"]) / dt_s)
    return sorted(surge, reverse=True), sorted(yaw, reverse=True)


def peak_beyond_stalls(rates: list[float]) -> float:
    """The largest rate once `STALLED_TICKS` rates are set aside: a stall of the shared
    machine (stub or service) can put more control steps' change into a span's arrival
    interval than it has ticks (1-3 such per flight over ten runs of the poly-line)."""
    return rates[STALLED_TICKS]


def continuous_time_rates(scenario_name: str, controller: str = "bio") -> tuple[float, float]:
    scenario = load_scenario(scenario_name)
    start = scenario.start
    path = ReferencePath([(start.x_m, start.y_m), *scenario.waypoints_m], scenario.speed_m_s)
    limits = Limits(surge_max_m_s=LIMIT_SURGE_M_S, yaw_rate_max_rad_s=LIMIT_YAW_RATE_RAD_S)
    trace = simulate(make_controller(controller, scenario.gains, limits), path, start, 0.001)
    metrics = compute_metrics(trace)
    return metrics.peak_surge_rate_m_s2, metrics.peak_yaw_accel_rad_s2


async def test_plain_smc_jumps_where_bio_does_not(tmp_path: Path) -> None:
    """The contrast that makes the smoothness assertion above meaningful (the same vehicle)."""
    async with flight(tmp_path, "polyline", '[controller]\nname = "smc"\n', IDEAL) as f:
        await engage_and_wait_tracking(f)
        await f.service.wait_log("mission done", timeout_s=120.0)
        flown = velocity_setpoints(f.setpoints())
    surge_rates, yaw_accels = command_rates(flown)
    surge_rate, yaw_accel = surge_rates[0], yaw_accels[0]
    span_surge_rate = peak_beyond_stalls(command_rates(flown, SPAN_TICKS)[0])
    bio = continuous_time_rates("polyline")
    print(
        f"plain SMC over MAVLink: peak |du/dt| {surge_rate:.1f} (over {SPAN_TICKS} ticks "
        f"{span_surge_rate:.1f}), |dr/dt| {yaw_accel:.1f}"
    )
    assert surge_rate > 10 * bio[0]
    assert span_surge_rate > 1.5 * bio[0] + 0.5  # what the bio controller is held to
    assert yaw_accel > 2 * bio[1]


async def test_pose_loss_commands_zero_then_resumes(tmp_path: Path) -> None:
    async with flight(tmp_path) as f:
        await engage_and_wait_tracking(f)
        await asyncio.sleep(1.0)
        paused_at = time.time()
        f.pause_poses()
        await f.service.wait_log("-> fault")
        await asyncio.sleep(0.5)
        records = f.setpoints()
        first_zero = next(r for r in records if r["wall_s"] >= paused_at and is_zero(r))
        latency_s = first_zero["wall_s"] - paused_at
        print(f"pose stopped -> zero setpoint in {latency_s * 1000:.0f} ms")
        assert latency_s <= 0.5 + SETPOINT_PERIOD_S + SCHEDULING_SLACK_S
        # While faulted, only zero is sent, at the stream rate.
        after = [r for r in records if r["wall_s"] > first_zero["wall_s"]]
        assert after and all(is_zero(r) for r in after)
        resumed_at = time.time()
        f.resume_poses()
        await f.service.wait_log("fault -> tracking")
        await asyncio.sleep(1.0)
        moving = [r for r in f.setpoints() if r["wall_s"] > resumed_at and not is_zero(r)]
        assert len(moving) > 10


async def test_mode_change_stops_setpoints_and_resume_starts_from_zero(tmp_path: Path) -> None:
    async with flight(tmp_path) as f:
        await engage_and_wait_tracking(f)
        await asyncio.sleep(1.5)
        await f.pilot.set_mode(MANUAL)
        left_at = time.time()
        # The service learns the mode from the autopilot's 1 Hz HEARTBEAT (sim time).
        await f.service.wait_log("tracking -> ready")
        noticed_at = f.service.stamped_at("tracking -> ready")
        assert noticed_at is not None
        assert noticed_at - left_at <= 1.0 / SPEEDUP + 0.5
        await asyncio.sleep(1.0)
        # Nothing sent after the service saw it (allowing a datagram already on its way).
        late = [r for r in f.setpoints() if r["wall_s"] > noticed_at + IN_FLIGHT_S]
        assert late == [], f"{len(late)} setpoints after the service saw the pilot take over"
        await f.pilot.set_mode(4)
        back_at = time.time()
        await f.service.wait_log("ready -> tracking", timeout_s=10)
        await asyncio.sleep(0.5)
        resumed = velocity_setpoints([r for r in f.setpoints() if r["wall_s"] > back_at])
        assert len(resumed) > 5
        assert abs(resumed[0]["vx"]) < 0.05 and abs(resumed[0]["yaw_rate"]) < 0.05


async def test_mission_replaced_mid_run_and_malformed_rejected(tmp_path: Path) -> None:
    scenario = load_scenario("polyline")
    new_waypoints = ((2.0, 1.0), (4.0, 1.5), (5.0, 3.0))
    async with flight(tmp_path) as f:
        await engage_and_wait_tracking(f)
        await asyncio.sleep(1.0)
        await f.pilot.upload(mission_items_from_local(new_waypoints, scenario.origin))
        await f.service.wait_log("new mission: 3 waypoints")
        far = ((1.0, 1.0), (60000.0, 0.0))  # 60 km: beyond max_range_m
        await f.pilot.upload(mission_items_from_local(far, scenario.origin))
        await f.service.wait_log("mission rejected")
        await f.service.wait_log("mission done", timeout_s=120.0)
        await asyncio.sleep(1.0)
        final = f.track()[-1]
    assert distance_to(final, new_waypoints[-1]) <= 0.1
    assert f.service.log_has("previous mission stays in force")


async def test_sigterm_mid_mission_leaves_a_hold_on_the_wire(tmp_path: Path) -> None:
    """The paper's controller (surge and yaw rate): on SIGTERM its last setpoint holds the
    vehicle where it is (zero velocity alone would let ArduSub coast on)."""
    async with flight(tmp_path) as f:
        await engage_and_wait_tracking(f)
        await asyncio.sleep(1.5)
        code, elapsed_s = await f.service.stop(signal.SIGTERM)
        await asyncio.sleep(0.3)
        records, track = f.setpoints(), f.track()
    print(f"SIGTERM -> exit {code} in {elapsed_s * 1000:.0f} ms")
    assert code == 0
    assert elapsed_s < 1.0
    assert is_stop_at(records[-1], pose_at(track, records[-1]["t_s"]))
    assert any(r["type_mask"] == VELOCITY_MASK and not is_zero(r) for r in records)


async def test_sigterm_mid_mission_with_the_default_leaves_a_hold_on_the_wire(
    tmp_path: Path,
) -> None:
    """The shipped default flies stopping targets led ahead of the vehicle; on SIGTERM its
    last setpoint holds the vehicle where it is, not at the led point."""
    default = '[controller]\nname = "extended"\n[controller.extended]\nfully_actuated = true\n'
    async with flight(tmp_path, service_toml=default) as f:
        await engage_and_wait_tracking(f)
        await asyncio.sleep(1.5)
        code, _ = await f.service.stop(signal.SIGTERM)
        await asyncio.sleep(0.3)
        records, track = f.setpoints(), f.track()
    assert code == 0
    flying = [r for r in records[:-3] if r["type_mask"] == STOP_MASK]
    assert flying and not is_stop_at(flying[-1], pose_at(track, flying[-1]["t_s"]))  # led
    assert is_stop_at(records[-1], pose_at(track, records[-1]["t_s"]))


async def test_a_service_started_under_an_engaged_vehicle_waits_for_the_pilot(
    tmp_path: Path,
) -> None:
    """Killed mid-mission and started again (as systemd restarts it) while the vehicle is
    still armed in GUIDED: the new service says so, stays `ready` and sends nothing until
    the pilot engages again (another mode, then GUIDED)."""
    async with flight(tmp_path) as f:
        await engage_and_wait_tracking(f)
        await asyncio.sleep(1.0)
        f.service.process.kill()
        await f.service.process.wait()
        sent = len(f.setpoints())
        again = await ServiceProcess.start(tmp_path / "guidance.toml")
        try:
            await again.wait_log("already armed in GUIDED")
            await again.wait_log("-> ready")
            await asyncio.sleep(2.0)
            assert len(f.setpoints()) == sent, "the restarted service sent a setpoint"
            assert not again.log_has("-> tracking")
            await f.pilot.set_mode(MANUAL)
            await again.wait_log("autopilot mode 19")  # the next HEARTBEAT, up to 1 s on
            await f.pilot.set_mode(GUIDED)
            await again.wait_log("ready -> tracking")
            await asyncio.sleep(1.0)
            assert len(f.setpoints()) > sent
        finally:
            await again.stop()


async def test_engage_option_switches_to_guided_and_arms(tmp_path: Path) -> None:
    async with flight(tmp_path, service_toml="[autopilot]\nengage = true\n") as f:
        await f.service.wait_log("ready -> tracking", timeout_s=30.0)
        await f.service.wait_log("mission done", timeout_s=120.0)
        assert f.service.log_has("autopilot mode 4, armed")


async def test_waits_for_the_ekf_origin(tmp_path: Path) -> None:
    scenario = load_scenario("polyline")
    async with flight(tmp_path, stub_args=["--no-origin"]) as f:
        await f.service.wait_log("waits for the EKF origin")
        await asyncio.sleep(1.0)
        assert not f.service.log_has("-> ready")
        origin = scenario.origin
        f.pilot.link.send(
            m.MAVLink_set_gps_global_origin_message(
                1, round(origin.lat_deg * 1e7), round(origin.lon_deg * 1e7), 0
            )
        )
        await f.service.wait_log("-> ready", timeout_s=15.0)
        await f.pilot.engage()
        await f.service.wait_log("ready -> tracking")


async def test_end_action_zero_sends_zero_instead_of_holding(tmp_path: Path) -> None:
    async with flight(tmp_path, service_toml='[mission]\nend_action = "zero"\n') as f:
        await engage_and_wait_tracking(f)
        done_at = await f.service.wait_log("mission done", timeout_s=120.0)
        await asyncio.sleep(0.5)
        after = [r for r in f.setpoints() if r["wall_s"] > done_at + 0.05]
    assert after and all(is_zero(r) for r in after)
    assert not any(r["type_mask"] == HOLD_MASK for r in after)


async def test_reconnects_over_tcp_after_the_autopilot_goes_away(tmp_path: Path) -> None:
    """A TCP link (BlueOS's 5777, ArduPilot SITL's 5760): the stub stops and comes back on
    the same port; the service reopens the link, finds the autopilot and flies again."""
    tcp_port, gcs = free_tcp_port(), free_udp_port()
    stub_argv = [
        "--scenario", "polyline", "--speedup", str(SPEEDUP),
        "--link", f"tcpin:127.0.0.1:{tcp_port}", "--link", f"udpin:127.0.0.1:{gcs}",
    ]  # fmt: skip
    config = tmp_path / "guidance.toml"
    config.write_text(
        f'[autopilot]\nlink = "tcp:127.0.0.1:{tcp_port}"\nreconnect_delay_s = 0.2\n'
        "[telemetry]\nenabled = false\n"
    )
    service = await ServiceProcess.start(config)
    try:
        async with SitlProcess(stub_argv):
            await service.wait_log("-> ready")
        # The stub is gone: the TCP peer closed the connection.
        await service.wait_log("link lost", timeout_s=15.0)
        async with SitlProcess(stub_argv):
            await wait_for(
                lambda: sum("link open" in line for _, line in service.lines) >= 2,
                30.0,
                "the link to reopen",
            )
            pilot = await StubPilot.open(gcs)
            try:
                await pilot.engage()
                await service.wait_log("-> tracking", timeout_s=30.0)
            finally:
                await pilot.close()
    finally:
        code, _ = await service.stop()
    assert code == 0


async def mission_duration_s(tmp_path: Path, start: str) -> float:
    """Vehicle (simulation) time from the first velocity setpoint to the first hold, on the
    ideal vehicle: on the identified ArduSub the shipped controller overshoots the last
    waypoint and circles it for tens of seconds, as on a real ArduSub (docs/vehicle.md), so
    the mission's time would measure that, not the reference's timing rule."""
    toml = f'[controller]\nname = "bio"\nstart = "{start}"\n'
    async with flight(tmp_path, service_toml=toml, stub_args=IDEAL) as f:
        await engage_and_wait_tracking(f)
        await f.service.wait_log("mission done", timeout_s=120.0)
        await wait_for(lambda: any(r["type_mask"] == HOLD_MASK for r in f.setpoints()), 10, "hold")
        records = f.setpoints()
        final = f.track()[-1]
    assert distance_to(final, load_scenario("polyline").waypoints_m[-1]) <= 0.1
    first_hold = next(r for r in records if r["type_mask"] == HOLD_MASK)
    return float(first_hold["t_s"] - velocity_setpoints(records)[0]["t_s"])


async def test_first_waypoint_start_follows_the_papers_timing_rule(tmp_path: Path) -> None:
    """`start = "first_waypoint"`: the reference leaves the first waypoint at engagement, as
    in the paper, instead of leading the vehicle there along a first leg: the mission is
    shorter by that leg (1.12 m from the start pose to (1, 1), 2.2 s at 0.5 m/s)."""
    for name in ("vehicle", "exact"):
        (tmp_path / name).mkdir()
    led = await mission_duration_s(tmp_path / "vehicle", "vehicle")
    exact = await mission_duration_s(tmp_path / "exact", "first_waypoint")
    print(f"mission time: lead-in leg {led:.1f} s, paper's timing rule {exact:.1f} s")
    assert 1.5 < led - exact < 3.5


async def test_poses_at_the_setpoint_rate_are_answered_once_not_doubled_by_re_sends(
    tmp_path: Path,
) -> None:
    # pose_rate_hz = setpoint_rate_hz = 20: each pose brings the next command, so the minimum
    # rate re-send must not fire in between (it would double the setpoints on the wire).
    toml = "[autopilot]\npose_rate_hz = 20.0\n[loop]\nsetpoint_rate_hz = 20.0\n"
    async with flight(tmp_path, "polyline", toml, stub_args=["--speedup", "1"]) as f:
        await engage_and_wait_tracking(f)
        started_s = time.time()
        await asyncio.sleep(3.0)
        ended_s = time.time()
        records = f.setpoints()
    window = [r["wall_s"] for r in records if started_s <= r["wall_s"] < ended_s]
    rate_hz = len(window) / (ended_s - started_s)
    gaps = [b - a for a, b in itertools.pairwise(window)]
    print(f"20 Hz poses: {rate_hz:.1f} setpoints/s, longest gap {max(gaps) * 1000:.0f} ms")
    assert 17.0 <= rate_hz <= 23.0  # one per pose; re-sends between poses would give 40
    assert max(gaps) <= 1.5 / 20.0 + SCHEDULING_SLACK_S
