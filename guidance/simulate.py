"""Closed-loop simulation of a controller on the kinematic model (eq 2).

The loop is sampled-data, exactly as the service runs it: at every tick `t_k = k dt` the
controller sees the pose and returns a command, which is held until the next tick while the
vehicle moves on the exact arc of eq 2 (`guidance.kinematics.propagate`). With a small `dt`
this is the paper's continuous-time simulation; with `dt = 0.05` it is a 20 Hz service.
Pure code, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from guidance.controllers import Controller
from guidance.kinematics import propagate
from guidance.path import ReferencePath
from guidance.types import Pose

SETTLE_S = 8.0
"""How long a run continues after the reference has stopped at the last waypoint."""


@dataclass(frozen=True)
class Trace:
    """Everything recorded at the ticks of one run (index k is time `t_s[k]`)."""

    controller: str
    dt_s: float
    path: ReferencePath
    t_s: tuple[float, ...]
    x_m: tuple[float, ...]
    y_m: tuple[float, ...]
    yaw_rad: tuple[float, ...]  # wrapped to (-pi, pi]
    surge_m_s: tuple[float, ...]  # command issued at t_s[k], held until t_s[k + 1]
    yaw_rate_rad_s: tuple[float, ...]
    reference_x_m: tuple[float, ...]
    reference_y_m: tuple[float, ...]
    reference_yaw_rad: tuple[float, ...]
    virtual_x_m: tuple[float, ...] | None  # bio-inspired only
    virtual_y_m: tuple[float, ...] | None


def simulate(
    controller: Controller,
    path: ReferencePath,
    start: Pose,
    dt_s: float,
    *,
    duration_s: float | None = None,
) -> Trace:
    """Fly `path` from `start` with `controller` stepped every `dt_s` seconds.

    The run lasts `duration_s` (default: the path's duration plus `SETTLE_S`).
    """
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt must be finite and > 0, got {dt_s}")
    total_s = path.duration_s + SETTLE_S if duration_s is None else duration_s
    steps = round(total_s / dt_s)
    columns: dict[str, list[float]] = {
        key: []
        for key in ("t", "x", "y", "yaw", "u", "r", "ref_x", "ref_y", "ref_yaw", "virt_x", "virt_y")
    }
    append = {key: values.append for key, values in columns.items()}
    pose = start
    controller.start(path, pose, 0.0)
    command = controller.step(pose, 0.0)
    has_virtual = "virtual_x_m" in controller.snapshot()
    for k in range(steps + 1):
        if k:
            pose = propagate(pose, command.surge_m_s, command.yaw_rate_rad_s, dt_s)
            command = controller.step(pose, k * dt_s)
        snapshot = controller.snapshot()
        append["t"](k * dt_s)
        append["x"](pose.x_m)
        append["y"](pose.y_m)
        append["yaw"](pose.yaw_rad)
        append["u"](command.surge_m_s)
        append["r"](command.yaw_rate_rad_s)
        append["ref_x"](snapshot["reference_x_m"])
        append["ref_y"](snapshot["reference_y_m"])
        append["ref_yaw"](snapshot["reference_yaw_rad"])
        if has_virtual:
            append["virt_x"](snapshot["virtual_x_m"])
            append["virt_y"](snapshot["virtual_y_m"])
    return Trace(
        controller=controller.name,
        dt_s=dt_s,
        path=path,
        t_s=tuple(columns["t"]),
        x_m=tuple(columns["x"]),
        y_m=tuple(columns["y"]),
        yaw_rad=tuple(columns["yaw"]),
        surge_m_s=tuple(columns["u"]),
        yaw_rate_rad_s=tuple(columns["r"]),
        reference_x_m=tuple(columns["ref_x"]),
        reference_y_m=tuple(columns["ref_y"]),
        reference_yaw_rad=tuple(columns["ref_yaw"]),
        virtual_x_m=tuple(columns["virt_x"]) if has_virtual else None,
        virtual_y_m=tuple(columns["virt_y"]) if has_virtual else None,
    )
