"""Value types shared by the controller, the service and the SITL stub.

Frames: local NED, `x_m` north, `y_m` east, `yaw_rad` from north, clockwise (DESIGN.md 1).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Pose:
    """Horizontal pose of the vehicle (the paper's eta = [x, y, psi])."""

    x_m: float
    y_m: float
    yaw_rad: float


@dataclass(frozen=True, slots=True)
class Command:
    """Body-frame velocity command (the paper's q_c = [u_c, r_c])."""

    surge_m_s: float
    yaw_rate_rad_s: float


ZERO_COMMAND = Command(0.0, 0.0)
