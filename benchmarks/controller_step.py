"""Cost of one control step: both controllers, the shunting layer alone, and the reference
path (sample + cross-track) on the paper's 4-point poly-line and on surveys of 1000 and 10 000
waypoints.

Prints microseconds per step, the median (and the best) of repeated batches. The poses fed
to the controllers are a recorded closed-loop run, so the path cursors move as in service.

    .venv/bin/python benchmarks/controller_step.py
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

from guidance.control.factory import CONTROLLER_NAMES, make_controller
from guidance.control.gains import PRESETS
from guidance.control.limits import Limits
from guidance.control.path import ReferencePath
from guidance.control.shunting import ShuntingLayer
from guidance.control.values import Pose
from guidance.tools.simulate import simulate

DT_S = 0.05  # a 20 Hz loop
STEPS = 300  # steps per timed batch: 15 s, while the poly-line's reference is still moving
REPEATS = 201  # batches; the median (and the best) is printed
POLYLINE = [(1.0, 1.0), (3.0, 3.0), (3.0, 5.0), (5.0, 7.0)]


def survey(count: int) -> list[tuple[float, float]]:
    """A lawn-mower survey of `count` waypoints: 5 m legs north/south, 1 m steps east (the
    recorded run crosses a vertex every few seconds)."""
    points = []
    for row in range(count // 2):
        north = 0.0 if row % 2 == 0 else 5.0
        points.extend([(north, 1.0 * row), (5.0 - north, 1.0 * row)])
    return points


def measure_us(cases: dict[str, Callable[[], Callable[[], None]]]) -> dict[str, list[float]]:
    """Microseconds per step of each case, one batch of STEPS per repeat.

    The cases take turns within every repeat, so a load from other processes on the
    machine falls on all of them alike. `prepare()` builds fresh state (not timed) and
    returns the batch to time."""
    samples: dict[str, list[float]] = {label: [] for label in cases}
    for _ in range(REPEATS):
        for label, prepare in cases.items():
            batch = prepare()
            started = time.perf_counter_ns()
            batch()
            samples[label].append((time.perf_counter_ns() - started) / 1000.0 / STEPS)
    return samples


def recorded_poses(path: ReferencePath, start: Pose) -> list[tuple[Pose, float]]:
    trace = simulate(
        make_controller("bio", PRESETS["table1"], Limits()),
        path,
        start,
        DT_S,
        duration_s=STEPS * DT_S,
    )
    return [
        (Pose(x, y, yaw), t)
        for x, y, yaw, t in zip(trace.x_m, trace.y_m, trace.yaw_rad, trace.t_s, strict=True)
    ][1 : STEPS + 1]


def controller_batch(
    name: str, path: ReferencePath, start: Pose, ticks: list[tuple[Pose, float]]
) -> Callable[[], Callable[[], None]]:
    def prepare() -> Callable[[], None]:
        controller = make_controller(name, PRESETS["table1"], Limits())
        controller.start(path, start, 0.0)
        step = controller.step

        def batch() -> None:
            for pose, t_s in ticks:
                step(pose, t_s)

        return batch

    return prepare


def path_batch(
    path: ReferencePath, ticks: list[tuple[Pose, float]]
) -> Callable[[], Callable[[], None]]:
    def prepare() -> Callable[[], None]:
        sample, cross_track = path.sample, path.cross_track_m
        sample(0.0)
        cross_track(*path.waypoints_m[0])

        def batch() -> None:
            for pose, t_s in ticks:
                sample(t_s)
                cross_track(pose.x_m, pose.y_m)

        return batch

    return prepare


def layer_batch() -> Callable[[], None]:
    layer = ShuntingLayer(18.0, 25.0, 25.0)
    step = layer.step
    inputs = [0.001 * (k % 200) - 0.1 for k in range(STEPS)]

    def batch() -> None:
        for e in inputs:
            step(e, -e, 0.5 * e, DT_S)

    return batch


def main() -> None:
    missions = {
        "paper poly-line (4 waypoints)": POLYLINE,
        "survey (1000 waypoints)": survey(1000),
        "survey (10 000 waypoints)": survey(10_000),
    }
    cases: dict[str, Callable[[], Callable[[], None]]] = {
        "shunting layer alone (3 neurons, exact step)": layer_batch
    }
    for label, waypoints in missions.items():
        start = Pose(waypoints[0][0] - 0.5, waypoints[0][1] - 1.0, 0.0)
        path = ReferencePath(waypoints, 0.5)
        ticks = recorded_poses(path, start)
        cases[f"{label}: path sample + cross-track"] = path_batch(path, ticks)
        for name in CONTROLLER_NAMES:
            cases[f"{label}: {name} controller step"] = controller_batch(name, path, start, ticks)
    results = measure_us(cases)
    print(f"microseconds per step over {REPEATS} batches of {STEPS} steps (dt {DT_S} s)")
    print(f"{'':62s} {'median':>7s} {'best':>7s}")
    for label, samples in results.items():
        print(f"  {label:60s} {statistics.median(samples):7.2f} {min(samples):7.2f}")


if __name__ == "__main__":
    main()
