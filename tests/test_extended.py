"""The extended controller and its parts: the reference governor, the crab heading and the
current observer, the generalised eq 12, and the controller's contract (bounded, rate-limited
commands for any finite input, a current cancelled, no wind-up)."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from guidance.control.current_estimate import CurrentObserver, crab
from guidance.control.extended import (
    DEFAULT_OPTIONS,
    ExtendedController,
    ExtendedOptions,
    effective_limits,
    lateral_law,
    reaching,
)
from guidance.control.factory import make_controller
from guidance.control.gains import PRESETS, Gains
from guidance.control.governor import (
    GovernorSettings,
    PathArcs,
    PathGovernor,
    alignment,
    corner_speed_m_s,
)
from guidance.control.kinematics import propagate, wrap_angle
from guidance.control.limits import UNLIMITED, Limits
from guidance.control.path import ReferencePath
from guidance.control.smc import smc_law
from guidance.control.values import ZERO_COMMAND, Command, Pose
from guidance.telemetry import schema as telemetry_schema

POLYLINE = [(1.0, 1.0), (3.0, 3.0), (3.0, 5.0), (5.0, 7.0)]
TRAPEZOID = [(1.0, 1.0), (7.0, 1.0), (5.0, 3.0), (3.0, 3.0), (1.0, 1.0), (6.2, 1.0)]
VEHICLE = Limits(surge_max_m_s=1.0, yaw_rate_max_rad_s=1.0)


def extended(
    limits: Limits = VEHICLE, options: ExtendedOptions = DEFAULT_OPTIONS
) -> ExtendedController:
    return ExtendedController(PRESETS["extended"], limits, options)


def fly_eq2(
    controller: ExtendedController | object,
    path: ReferencePath,
    start: Pose,
    seconds: float,
    *,
    dt_s: float = 0.05,
    current: tuple[float, float] = (0.0, 0.0),
    sideways_m_s: float = 0.0,
) -> list[tuple[float, Pose, Command]]:
    """Eq 2 with a current (and a sideways body velocity), commands held over each tick."""
    assert hasattr(controller, "step") and hasattr(controller, "start")
    pose = start
    controller.start(path, pose, 0.0)
    command = controller.step(pose, 0.0)
    rows = [(0.0, pose, command)]
    for k in range(1, round(seconds / dt_s) + 1):
        side_n = -math.sin(pose.yaw_rad) * sideways_m_s
        side_e = math.cos(pose.yaw_rad) * sideways_m_s
        pose = propagate(
            pose,
            command.surge_m_s,
            command.yaw_rate_rad_s,
            dt_s,
            current[0] + side_n,
            current[1] + side_e,
        )
        command = controller.step(pose, k * dt_s)
        rows.append((k * dt_s, pose, command))
    return rows


# --- options, preset, registration ----------------------------------------------------


def test_registered_with_its_preset_and_options() -> None:
    controller = make_controller("extended", PRESETS["extended"], VEHICLE)
    assert controller.name == "extended"
    assert isinstance(controller, ExtendedController)
    assert controller.options == DEFAULT_OPTIONS
    tuned = ExtendedOptions(bounds_from_limits=True)
    chosen = make_controller("extended", PRESETS["extended"], VEHICLE, tuned)
    assert isinstance(chosen, ExtendedController) and chosen.options.bounds_from_limits
    assert PRESETS["extended"] == Gains(0.5, 2.0, 0.5, 0.3, 18.0, 48.0, 25.0, 25.0, 25.0, 25.0)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"lateral_rate_1_s": 0.0}, "lateral_rate_1_s must be finite and > 0"),
        ({"current_time_constant_s": math.nan}, "current_time_constant_s"),
        ({"crab_max_rad": 2.0}, "crab_max_rad must be below pi/2"),
        ({"aligned_rad": 1.0, "misaligned_rad": 0.5}, "aligned_rad < misaligned_rad"),
        ({"wait_fraction": 1.5}, "wait_fraction"),
    ],
)
def test_bad_options_are_refused(change: dict[str, float], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ExtendedOptions(**change)  # type: ignore[arg-type]


def test_effective_limits_take_the_tighter_rate_limits() -> None:
    loose = effective_limits(VEHICLE, DEFAULT_OPTIONS)
    assert loose.yaw_accel_max_rad_s2 == DEFAULT_OPTIONS.yaw_accel_max_rad_s2
    assert loose.surge_accel_max_m_s2 == DEFAULT_OPTIONS.surge_accel_max_m_s2
    tight = effective_limits(
        Limits(surge_accel_max_m_s2=0.2, yaw_accel_max_rad_s2=0.5), DEFAULT_OPTIONS
    )
    assert (tight.surge_accel_max_m_s2, tight.yaw_accel_max_rad_s2) == (0.2, 0.5)


# --- the generalised law --------------------------------------------------------------


@given(
    e_x=st.floats(-3.0, 3.0),
    e_y=st.floats(-3.0, 3.0),
    e_psi=st.floats(-3.0, 3.0),
    u_d=st.floats(0.0, 2.0),
    u_d_dot=st.floats(-2.0, 2.0),
    r_d=st.floats(-1.0, 1.0),
)
def test_with_kappa_1_and_no_rate_limit_the_law_is_eq_12(
    e_x: float, e_y: float, e_psi: float, u_d: float, u_d_dot: float, r_d: float
) -> None:
    gains = PRESETS["table1"]
    _, expected = smc_law(e_x, e_y, e_psi, u_d, u_d_dot, r_d, 2.0, 2.0, 0.08, 0.08, math.inf)
    got = lateral_law(e_x, e_y, e_psi, u_d, u_d_dot, r_d, gains, 1.0, math.inf)
    assert got == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_reaching_term_follows_the_braking_curve_near_the_surface() -> None:
    # k s/(|s| + delta) with k = 2, delta = 0.08; braking curve sqrt(2 a |s|), a = 3
    assert reaching(1.0, 2.0, 0.08, math.inf) == pytest.approx(2.0 / 1.08)
    assert reaching(-0.1, 2.0, 0.08, 3.0) == pytest.approx(-math.sqrt(0.6))  # near: braking
    assert reaching(0.01, 2.0, 0.08, 3.0) == pytest.approx(2.0 * 0.01 / 0.09)
    assert reaching(1.0, 2.0, 0.08, 3.0) == pytest.approx(2.0 / 1.08)  # far: eq 10 unchanged
    assert reaching(0.0, 2.0, 0.08, 3.0) == 0.0


# --- the reference governor -----------------------------------------------------------


def settings_for(yaw_rate_rad_s: float = 0.6) -> GovernorSettings:
    return GovernorSettings(
        corner_yaw_rate_rad_s=yaw_rate_rad_s,
        corner_deviation_m=0.05,
        brake_m_s2=0.25,
        top_speed_m_s=1.0,
        catch_up_m_s=0.25,
        catch_up_gain_1_s=1.0,
        aligned_rad=math.radians(10.0),
        misaligned_rad=math.radians(45.0),
        wait_fraction=0.1,
    )


def test_arcs_measure_the_polyline() -> None:
    path = ReferencePath(TRAPEZOID, 0.5)
    arcs = PathArcs(path)
    assert arcs.length_m == pytest.approx(path.length_m)
    assert arcs.turn_rad == pytest.approx(
        (math.radians(135), math.radians(45), math.radians(45), math.radians(135))
    )
    x, y, leg = arcs.point_at(6.0 + math.sqrt(2.0))  # halfway along leg 1
    assert (x, y, leg) == (pytest.approx(6.0), pytest.approx(2.0), 1)
    for t_s in (0.0, 3.3, 14.0, 30.0, 99.0):
        reference = path.sample_values(t_s)
        x, y, _ = arcs.point_at(arcs.arc_of(reference))
        assert (x, y) == (pytest.approx(reference[0]), pytest.approx(reference[1]))


def test_corner_speed_keeps_the_arc_within_the_deviation() -> None:
    speed = corner_speed_m_s(math.radians(135.0), 0.6, 0.05)
    radius = speed / 0.6
    assert radius * (1.0 - math.cos(math.radians(135.0) / 2.0)) == pytest.approx(0.05)
    assert corner_speed_m_s(0.0, 0.6, 0.05) == math.inf
    assert corner_speed_m_s(math.radians(45), 0.6, 0.05) > speed


def test_alignment_gate() -> None:
    aligned, misaligned = math.radians(10.0), math.radians(45.0)
    assert alignment(0.0, aligned, misaligned) == 1.0
    assert alignment(math.radians(-9.0), aligned, misaligned) == 1.0
    assert alignment(math.radians(50.0), aligned, misaligned) == 0.0
    assert 0.0 < alignment(math.radians(30.0), aligned, misaligned) < 1.0


def test_governor_never_runs_ahead_brakes_for_corners_and_waits_for_the_turn() -> None:
    path = ReferencePath(TRAPEZOID, 0.5)
    governor = PathGovernor(path, settings_for())
    speeds = []
    for k in range(1, 241):  # 12 s; the timing rule reaches the first vertex at 12 s
        target = governor.arcs.arc_of(path.sample_values(k * 0.05))
        governor.step(target, 0.0, 0.05)  # the vehicle is always aligned
        assert governor.arc_m <= target + 1e-12
        speeds.append(governor.speed_m_s)
    assert max(speeds) == pytest.approx(0.5)  # cruising with the timing rule
    v_turn = corner_speed_m_s(math.radians(135.0), 0.6, 0.05)
    assert governor.arc_m < 6.0 and speeds[-1] < 0.5  # braking before the vertex
    while governor.leg == 0:
        governor.step(100.0, 0.0, 0.05)
    assert governor.speed_m_s == pytest.approx(v_turn, rel=0.2)
    # On the next leg, misaligned: it creeps; aligned again: it catches up beyond U.
    for _ in range(10):
        governor.step(100.0, math.radians(90.0), 0.05)
        assert governor.speed_m_s <= 0.1 * 0.75 + 1e-12
    for _ in range(40):
        governor.step(100.0, 0.0, 0.05)
    assert governor.speed_m_s == pytest.approx(0.75)  # U + catch_up


def _along_second_leg_after(options: ExtendedOptions, seconds: float) -> float:
    """How far the governed point has gone along the trapezoid's second leg after `seconds`,
    the vehicle on the point at every tick but never turning (heading 0: the first leg's)."""
    controller = extended(options=options)
    path = ReferencePath(TRAPEZOID, 0.5)
    controller.start(path, Pose(1.0, 1.0, 0.0), 0.0)
    pose = Pose(1.0, 1.0, 0.0)
    for k in range(1, round(seconds / 0.05) + 1):
        controller.step(pose, k * 0.05)
        snapshot = controller.snapshot()
        pose = Pose(snapshot["reference_x_m"], snapshot["reference_y_m"], 0.0)
    vertex = TRAPEZOID[1]
    return math.hypot(pose.x_m - vertex[0], pose.y_m - vertex[1]) if pose.y_m > 1.0 else 0.0


def test_the_point_waits_for_the_hull_only_on_a_vehicle_that_cannot_sway() -> None:
    # The timing rule passes the first vertex at 12 s; by 22 s it is 5 m along the second leg.
    underactuated = _along_second_leg_after(DEFAULT_OPTIONS, 22.0)
    fully_actuated = _along_second_leg_after(replace(DEFAULT_OPTIONS, fully_actuated=True), 22.0)
    # Underactuated: it creeps at a tenth of U + catch-up (0.075 m/s), the hull never turned.
    assert underactuated < 0.1 * 0.75 * 10.0 + 0.05
    assert fully_actuated > 4.0  # moved along the leg whatever the heading


def test_governor_without_a_yaw_rate_limit_follows_the_timing_rule() -> None:
    path = ReferencePath(TRAPEZOID, 0.5)
    governor = PathGovernor(path, settings_for(math.inf))
    for k in range(1, 800):
        reference = path.sample_values(k * 0.05)
        governor.step(governor.arcs.arc_of(reference), 0.0, 0.05)
        x, y = governor.position()
        assert (x, y) == (pytest.approx(reference[0]), pytest.approx(reference[1]))
    assert governor.finished


# --- the crab and the current observer ------------------------------------------------


@given(
    track=st.floats(-math.pi, math.pi),
    ground=st.floats(0.1, 1.0),
    c_n=st.floats(-0.3, 0.3),
    c_e=st.floats(-0.3, 0.3),
)
def test_crab_makes_good_the_ground_velocity(
    track: float, ground: float, c_n: float, c_e: float
) -> None:
    c = crab(track, 0.0, ground, 0.0, c_n, c_e, math.radians(75.0), 0.05)
    assert abs(c.angle_rad) <= math.radians(75.0) + 1e-12
    heading = track + c.angle_rad
    v_n = c.water_speed_m_s * math.cos(heading) + c_n
    v_e = c.water_speed_m_s * math.sin(heading) + c_e
    cross = -math.sin(track) * v_n + math.cos(track) * v_e
    along = math.cos(track) * v_n + math.sin(track) * v_e
    slow = ground - (c_n * math.cos(track) + c_e * math.sin(track)) < max(
        abs(-c_n * math.sin(track) + c_e * math.cos(track)) / math.tan(math.radians(75.0)), 0.05
    )
    if not slow:  # exact: the ground velocity is the desired one
        assert (along, cross) == (pytest.approx(ground, abs=1e-9), pytest.approx(0.0, abs=1e-9))
    else:  # too slow for the current: the best within the crab limit, never astern by turning
        assert abs(cross) <= math.hypot(c_n, c_e) + 1e-9


def test_crab_rates_are_the_derivatives() -> None:
    track, track_rate, ground, accel, c_n, c_e = 0.3, 0.4, 0.5, 0.2, 0.05, 0.15
    h = 1e-6
    now = crab(track, track_rate, ground, accel, c_n, c_e, 1.3, 0.05)
    later = crab(track + track_rate * h, track_rate, ground + accel * h, accel, c_n, c_e, 1.3, 0.05)
    assert now.angle_rate_rad_s == pytest.approx((later.angle_rad - now.angle_rad) / h, rel=1e-4)
    assert now.water_speed_rate_m_s2 == pytest.approx(
        (later.water_speed_m_s - now.water_speed_m_s) / h, rel=1e-4
    )


def test_crab_is_continuous_where_the_speed_floor_takes_over() -> None:
    angles = [crab(0.0, 0.0, g / 1000.0, 0.0, 0.0, 0.2, 1.3, 0.05).angle_rad for g in range(600)]
    steps = [abs(b - a) for a, b in itertools.pairwise(angles)]
    assert max(steps) < 0.01
    assert angles[0] == pytest.approx(-1.3)  # held at the crab limit, into the current


def test_observer_finds_a_constant_current_and_ignores_jumps() -> None:
    observer = CurrentObserver(2.0, 0.5, 2.0)
    pose, command = Pose(0.0, 0.0, 0.3), Command(0.5, 0.1)
    for _ in range(400):  # 20 s at 20 Hz
        moved = propagate(pose, command.surge_m_s, command.yaw_rate_rad_s, 0.05, 0.1, -0.15)
        observer.update(pose, moved, command, 0.05)
        pose = moved
    assert (observer.north_m_s, observer.east_m_s) == (
        pytest.approx(0.1, abs=1e-3),
        pytest.approx(-0.15, abs=1e-3),
    )
    before = (observer.north_m_s, observer.east_m_s)
    observer.update(pose, Pose(pose.x_m + 50.0, pose.y_m, pose.yaw_rad), command, 0.05)
    observer.update(pose, Pose(1e300, -1e300, 0.0), command, 1e-300)
    assert (observer.north_m_s, observer.east_m_s) == before


def test_observer_estimate_is_bounded() -> None:
    observer = CurrentObserver(0.5, 0.3, 2.0)
    pose = Pose(0.0, 0.0, 0.0)
    for _ in range(200):  # a vehicle told to go 1 m/s that does not move (stuck, or aground)
        observer.update(pose, pose, Command(1.0, 0.0), 0.05)
        assert math.hypot(observer.north_m_s, observer.east_m_s) <= 0.3 + 1e-12
    assert observer.north_m_s == pytest.approx(-0.3)


# --- the controller -------------------------------------------------------------------

poses = st.builds(
    Pose,
    st.floats(allow_nan=False, allow_infinity=False),
    st.floats(allow_nan=False, allow_infinity=False),
    st.floats(allow_nan=False, allow_infinity=False),
)
option_sets = st.sampled_from(
    [
        DEFAULT_OPTIONS,
        ExtendedOptions(bounds_from_limits=True),
        ExtendedOptions(govern=False, estimate_current=False),
    ]
)


@settings(max_examples=200)
@given(
    limits=st.sampled_from([VEHICLE, UNLIMITED, Limits(0.3, 0.2, 0.5, 1.0)]),
    options=option_sets,
    preset=st.sampled_from(sorted(PRESETS)),
    start=poses,
    ticks=st.lists(st.tuples(poses, st.floats(0.0, 100.0)), min_size=1, max_size=25),
)
def test_commands_are_bounded_and_rate_limited_for_any_finite_input(
    limits: Limits,
    options: ExtendedOptions,
    preset: str,
    start: Pose,
    ticks: list[tuple[Pose, float]],
) -> None:
    controller = ExtendedController(PRESETS[preset], limits, options)
    rates = effective_limits(limits, options)
    assert rates.surge_accel_max_m_s2 is not None and rates.yaw_accel_max_rad_s2 is not None
    controller.start(ReferencePath(TRAPEZOID, 0.5), start, 0.0)
    previous = controller.step(start, 0.0)
    assert previous == ZERO_COMMAND
    t_s = 0.0
    for pose, dt in ticks:
        t_s += dt
        command = controller.step(pose, t_s)
        assert abs(command.surge_m_s) <= limits.surge_max_m_s
        assert abs(command.yaw_rate_rad_s) <= limits.yaw_rate_max_rad_s
        assert abs(command.surge_m_s - previous.surge_m_s) <= rates.surge_accel_max_m_s2 * dt + 1e-9
        assert (
            abs(command.yaw_rate_rad_s - previous.yaw_rate_rad_s)
            <= rates.yaw_accel_max_rad_s2 * dt + 1e-9
        )
        assert all(math.isfinite(v) for v in controller.snapshot().values())
        assert all(math.isfinite(v) for v in controller.diagnostics().values())
        previous = command


def test_snapshot_has_the_telemetry_fields_and_diagnostics_the_rest() -> None:
    controller = extended()
    controller.start(ReferencePath(POLYLINE, 0.5), Pose(0.5, 0.0, 0.0), 0.0)
    controller.step(Pose(0.52, 0.01, 0.02), 0.5)
    snapshot = controller.snapshot()
    bio = make_controller("bio", PRESETS["table1"], VEHICLE)
    bio.start(ReferencePath(POLYLINE, 0.5), Pose(0.5, 0.0, 0.0), 0.0)
    assert set(snapshot) == set(bio.snapshot())
    assert set(snapshot) <= {field.name for field in telemetry_schema.fields("state")}
    diagnostics = controller.diagnostics()
    assert set(diagnostics) == {
        "timing_x_m",
        "timing_y_m",
        "current_n_m_s",
        "current_e_m_s",
        "crab_rad",
        "water_speed_m_s",
    }
    # The timing rule's point left (1, 1) at 0.5 m/s; the governed point is not ahead of it.
    assert diagnostics["timing_x_m"] == pytest.approx(1.0 + 0.25 / math.sqrt(2.0))
    assert 1.0 <= snapshot["reference_x_m"] <= diagnostics["timing_x_m"]
    assert all(isinstance(v, float) for v in (*snapshot.values(), *diagnostics.values()))


def _steady_cross_track(name: str, current: tuple[float, float], sideways: float = 0.0) -> float:
    """Largest distance from a 30 m straight leg over its last 20 m."""
    path = ReferencePath([(0.0, 0.0), (30.0, 0.0)], 0.5)
    gains = PRESETS["extended"] if name == "extended" else PRESETS["table1"]
    controller = make_controller(name, gains, VEHICLE)
    rows = fly_eq2(
        controller, path, Pose(0.0, 0.0, 0.0), 60.0, current=current, sideways_m_s=sideways
    )
    return max(abs(pose.y_m) for _, pose, _ in rows if 10.0 <= pose.x_m <= 29.0)


def test_a_constant_cross_current_leaves_no_steady_offset() -> None:
    extended_offset = _steady_cross_track("extended", (0.0, 0.2))
    paper_offset = _steady_cross_track("bio", (0.0, 0.2))
    print(f"cross current 0.2 m/s: extended {extended_offset:.3f} m, paper {paper_offset:.3f} m")
    assert extended_offset < 0.02
    assert paper_offset > 0.3


def test_the_autopilots_sideways_bias_is_absorbed_too() -> None:
    extended_offset = _steady_cross_track("extended", (0.0, 0.0), sideways=0.08)
    paper_offset = _steady_cross_track("bio", (0.0, 0.0), sideways=0.08)
    print(f"bias 0.08 m/s: extended {extended_offset:.3f} m, paper {paper_offset:.3f} m")
    assert extended_offset < 0.02
    assert paper_offset > 0.1


def test_bounds_from_limits_keep_the_virtual_motion_within_the_vehicles_limits() -> None:
    limits = Limits(surge_max_m_s=0.6, yaw_rate_max_rad_s=0.5)
    path = ReferencePath(TRAPEZOID, 0.5)
    peaks = {}
    for bounded in (False, True):
        controller = extended(limits, ExtendedOptions(bounds_from_limits=bounded))
        controller.start(path, Pose(5.0, -5.0, 3.0), 0.0)  # far off: layer 1 saturates
        speed, turn = 0.0, 0.0
        for k in range(1, 200):
            controller.step(Pose(5.0, -5.0, 3.0), k * 0.01)
            s = controller.snapshot()
            speed = max(speed, math.hypot(s["v_vx"], s["v_vy"]))
            turn = max(turn, abs(s["v_vpsi"]))
        peaks[bounded] = (speed, turn)
    assert peaks[True][0] <= 0.6 * math.sqrt(2.0) + 1e-9 and peaks[True][1] <= 0.5 + 1e-9
    assert peaks[False][0] > 2.0  # the paper's B1 = 25 lets the virtual point race away


def test_commands_stay_continuous_when_the_path_is_replaced_at_the_reference() -> None:
    controller = extended()
    path = ReferencePath(POLYLINE, 0.5)
    pose, dt = Pose(0.5, 0.0, 0.0), 0.05
    controller.start(path, pose, 0.0)
    command = controller.step(pose, 0.0)
    changes = []
    for k in range(1, 200):
        if k == 100:
            here = controller.snapshot()
            start = (here["reference_x_m"], here["reference_y_m"])
            controller.replace_path(ReferencePath([start, (2.0, 6.0), (8.0, 6.0)], 0.5), k * dt)
        pose = propagate(pose, command.surge_m_s, command.yaw_rate_rad_s, dt)
        new = controller.step(pose, k * dt)
        changes.append(abs(new.yaw_rate_rad_s - command.yaw_rate_rad_s))
        command = new
    assert controller.path.waypoints_m[-1] == (8.0, 6.0)
    assert max(changes) <= DEFAULT_OPTIONS.yaw_accel_max_rad_s2 * dt + 1e-9


def test_paper_gains_and_no_limits_still_converge_without_swinging() -> None:
    """With Table 1's thin boundary layer the reaching term follows the braking curve of the
    rate limits, so the along-track and heading loops settle instead of swinging."""
    controller = ExtendedController(PRESETS["table1"], UNLIMITED)
    path = ReferencePath(POLYLINE, 0.5)
    rows = fly_eq2(controller, path, Pose(0.5, 0.0, 0.0), path.duration_s + 10.0, dt_s=0.01)
    _, final, _ = rows[-1]
    assert math.hypot(final.x_m - 5.0, final.y_m - 7.0) < 0.01
    last_second = [
        abs(c.surge_m_s) + abs(c.yaw_rate_rad_s) for t, _, c in rows if t > rows[-1][0] - 1
    ]
    assert max(last_second) < 0.01
    assert wrap_angle(final.yaw_rad - math.radians(45.0)) == pytest.approx(0.0, abs=0.02)
