"""Depth following: the bounded, smooth vertical-speed law, the depth profile of a mission,
and the SITL stub's depth model, in process and over MAVLink on loopback."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from sitl_helpers import guided_and_armed, running, sim_sleep, stub_config

from guidance.config.tables import read_depth
from guidance.config.toml_reader import ConfigError, Section
from guidance.control.depth import DepthProfile, DepthSettings, VerticalSpeedLaw
from guidance.control.values import Pose
from guidance.link import mavlink_dialect as m
from sitl.guided import GuidedOptions, Setpoint, interpret
from sitl.vehicle import (
    HOLD_YAW,
    DepthTarget,
    ModelOptions,
    VehicleModel,
    VelocityTarget,
    VerticalVelocityTarget,
)

SURGE_YAW_RATE, HOLD = 1479, 1472
SETTINGS = DepthSettings(follow=True, max_speed_m_s=0.25, max_accel_m_s2=0.2, gain_1_s=0.5)


def dive(target_down_m: float, lag_s: float, seconds: float = 30.0) -> list[tuple[float, float]]:
    """The law flying the stub's model at 20 Hz: (vz, depth) per tick."""
    model = VehicleModel(Pose(0.0, 0.0, 0.0), ModelOptions(surge_lag_s=lag_s))
    model.set_active(True)
    law = VerticalSpeedLaw(SETTINGS)
    rows = []
    for k in range(round(seconds / 0.05)):
        vz = law.step(target_down_m, model.down_m, k * 0.05)
        model.set_targets(VelocityTarget(0.0, 0.0), HOLD_YAW, VerticalVelocityTarget(vz))
        model.advance(0.05)
        rows.append((vz, model.down_m))
    return rows


@pytest.mark.parametrize("lag_s", [0.0, 0.2])
def test_the_law_is_bounded_smooth_and_stops_at_the_depth(lag_s: float) -> None:
    rows = dive(2.0, lag_s)
    speeds = [0.0] + [vz for vz, _ in rows]
    assert max(abs(v) for v in speeds) <= SETTINGS.max_speed_m_s
    steps = [abs(b - a) for a, b in itertools.pairwise(speeds)]
    assert max(steps) <= SETTINGS.max_accel_m_s2 * 0.05 + 1e-12  # also the first step
    depths = [d for _, d in rows]
    assert depths[-1] == pytest.approx(2.0, abs=0.01)
    assert max(depths) <= 2.0 + (0.02 if lag_s else 1e-6)  # no overshoot to speak of


@given(
    target=st.floats(0.0, 50.0),
    depths=st.lists(st.floats(0.0, 50.0), min_size=1, max_size=40),
    dts=st.lists(st.floats(0.001, 1.0), min_size=40, max_size=40),
)
def test_any_input_gives_bounded_rate_limited_vertical_speeds(
    target: float, depths: list[float], dts: list[float]
) -> None:
    law = VerticalSpeedLaw(SETTINGS)
    previous, t_s = 0.0, 0.0
    for depth, dt in zip(depths, dts, strict=False):
        t_s += dt
        vz = law.step(target, depth, t_s)
        assert abs(vz) <= SETTINGS.max_speed_m_s
        assert abs(vz - previous) <= SETTINGS.max_accel_m_s2 * dt + 1e-12
        previous = vz


def test_the_law_refuses_bad_input_and_repeats_itself_for_old_times() -> None:
    law = VerticalSpeedLaw(SETTINGS)
    law.step(1.0, 0.0, 0.0)
    vz = law.step(1.0, 0.0, 0.5)
    assert law.step(5.0, 0.0, 0.5) == vz and law.step(5.0, 0.0, 0.1) == vz
    with pytest.raises(ValueError, match="must be finite"):
        law.step(math.nan, 0.0, 1.0)
    assert law.vz_m_s == vz
    law.reset()
    assert law.vz_m_s == 0.0


def test_the_profile_moves_the_depth_along_each_leg() -> None:
    profile = DepthProfile([(0.0, 0.0), (10.0, 0.0), (10.0, 10.0)], [0.0, 2.0, 3.0])
    assert profile.target_down_m(0, 0.0, 0.0) == 0.0
    assert profile.target_down_m(0, 5.0, 0.3) == pytest.approx(1.0)
    assert profile.target_down_m(1, 10.0, 5.0) == pytest.approx(2.5)
    assert profile.target_down_m(1, 10.0, 50.0) == pytest.approx(3.0)  # clamped to the leg
    assert profile.target_down_m(7, 10.0, 10.0) == pytest.approx(3.0)  # past the last leg
    with pytest.raises(ValueError, match="one depth per waypoint"):
        DepthProfile([(0.0, 0.0), (1.0, 0.0)], [1.0])
    with pytest.raises(ValueError, match="finite and >= 0"):
        DepthProfile([(0.0, 0.0), (1.0, 0.0)], [1.0, math.nan])


def test_settings_from_the_configuration_table() -> None:
    read = read_depth(Section({"follow": True, "max_speed_m_s": 0.3}, "f.toml"))
    assert read == DepthSettings(follow=True, max_speed_m_s=0.3)
    with pytest.raises(ConfigError, match=r"f\.toml: depth\.gain_1_s: must be greater than 0"):
        read_depth(Section({"gain_1_s": 0}, "f.toml", "depth."))
    with pytest.raises(ConfigError, match=r"depth\.folow: unknown key"):
        read_depth(Section({"folow": True}, "f.toml", "depth."))


# --- the stub's depth model -----------------------------------------------------------


def test_the_model_holds_its_depth_reaches_targets_and_stops_at_the_surface() -> None:
    model = VehicleModel(Pose(0.0, 0.0, 0.0), ModelOptions(depth_speed_m_s=0.5))
    model.set_active(True)
    model.advance(5.0)
    assert model.down_m == 0.0  # starts at the surface, holding
    model.set_targets(VelocityTarget(0.0, 0.0), HOLD_YAW, DepthTarget(3.0))
    model.advance(2.0)
    assert model.down_m == pytest.approx(1.0)  # at the top vertical speed
    model.advance(20.0)
    assert model.down_m == pytest.approx(3.0, abs=1e-6)
    model.set_targets(VelocityTarget(0.0, 0.0), HOLD_YAW, VerticalVelocityTarget(-0.4))
    model.advance(10.0)  # 3 s of climbing (the velocity expires), not above the surface
    assert model.down_m == pytest.approx(3.0 - 1.2)
    model.set_targets(VelocityTarget(0.0, 0.0), HOLD_YAW, VerticalVelocityTarget(-1.0))
    model.advance(2.5)
    assert model.down_m == 0.0
    model.hold()
    assert model.vertical == DepthTarget(0.0)


def test_the_stubs_reading_of_depth_in_setpoints() -> None:
    options, pose = GuidedOptions(), Pose(0.0, 0.0, 0.0)

    def vertical(frame: int, mask: int, z: float, vz: float) -> object:
        sp = Setpoint(frame, mask, 1.0, 2.0, z, 0.1, 0.0, vz, 0.0, 0.0)
        return interpret(sp, pose, True, options, down_m=1.5).vertical

    assert vertical(m.MAV_FRAME_BODY_NED, SURGE_YAW_RATE, 9.0, 0.2) == VerticalVelocityTarget(0.2)
    assert vertical(m.MAV_FRAME_LOCAL_NED, HOLD, 2.5, 0.0) == DepthTarget(2.5)
    assert vertical(m.MAV_FRAME_LOCAL_OFFSET_NED, HOLD, 0.5, 0.0) == DepthTarget(2.0)


async def test_depth_followed_over_mavlink_with_the_law_in_the_setpoints() -> None:
    """What the service does with depth following on: vz from the law on every pose, in the
    surge / yaw-rate setpoint; the stub dives, reports its depth, and the hold keeps it."""
    async with running(stub_config(speedup=5.0, model=ModelOptions(surge_lag_s=0.2))) as (
        sim,
        gcs,
    ):
        await guided_and_armed(gcs)
        assert await gcs.stream(m.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20) == m.MAV_RESULT_ACCEPTED
        law = VerticalSpeedLaw(SETTINGS)
        sent = []
        while True:
            position = await gcs.wait_for("LOCAL_POSITION_NED")
            t_s = position.time_boot_ms / 1000.0
            vz = law.step(1.5, position.z, t_s)
            sent.append((t_s, vz))
            gcs.send(
                m.MAVLink_set_position_target_local_ned_message(
                    0, 1, 1, m.MAV_FRAME_BODY_NED, SURGE_YAW_RATE,
                    0.0, 0.0, 0.0, 0.2, 0.0, vz, 0.0, 0.0, 0.0, 0.0, 0.0,
                )
            )  # fmt: skip
            if abs(position.z - 1.5) < 0.01 and abs(position.vz) < 0.01:
                break
        state = sim.state
        gcs.send(
            m.MAVLink_set_position_target_local_ned_message(
                0, 1, 1, m.MAV_FRAME_LOCAL_NED, HOLD,
                state.pose.x_m, state.pose.y_m, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            )
        )  # fmt: skip
        await sim_sleep(sim, 5.0)
        held = sim.state.down_m
    assert held == pytest.approx(1.5, abs=0.02)
    assert max(sim.track, key=lambda s: s.down_m).down_m <= 1.5 + 0.03
    assert max(abs(vz) for _, vz in sent) <= SETTINGS.max_speed_m_s
    # Limited by the law's acceleration over the time between the poses it was given (the
    # simulated time: a busy machine that skips poses makes larger, not steeper, steps).
    assert sent[0][1] == 0.0
    for (t0, vz0), (t1, vz1) in itertools.pairwise(sent):
        assert abs(vz1 - vz0) <= SETTINGS.max_accel_m_s2 * (t1 - t0) + 1e-9
