"""The paper's kinematic model (eq 2), integrated exactly for a command held over a step.

`x' = u cos(psi) + c_n`, `y' = u sin(psi) + c_e`, `psi' = r`, where `(c_n, c_e)` is an
optional constant ocean current (zero in the paper). With `u` and `r` constant over the step
the vehicle moves on a circular arc (a straight line when `r` = 0), which this module
integrates in closed form, so the result does not depend on the step size.
"""

from __future__ import annotations

import math

from guidance.types import Pose

_SMALL_TURN_RAD = 1e-9


def wrap_angle(angle_rad: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    wrapped = math.remainder(angle_rad, math.tau)
    return math.pi if wrapped == -math.pi else wrapped


def propagate(
    pose: Pose,
    surge_m_s: float,
    yaw_rate_rad_s: float,
    dt_s: float,
    current_n_m_s: float = 0.0,
    current_e_m_s: float = 0.0,
) -> Pose:
    """Advance eq 2 by `dt_s` with surge and yaw rate held (exact arc integration)."""
    dyaw = yaw_rate_rad_s * dt_s
    yaw0 = pose.yaw_rad
    if abs(dyaw) < _SMALL_TURN_RAD:
        # Second-order expansion of the arc: exact to rounding for tiny turns.
        mid = yaw0 + 0.5 * dyaw
        dx = surge_m_s * dt_s * math.cos(mid)
        dy = surge_m_s * dt_s * math.sin(mid)
    else:
        radius = surge_m_s / yaw_rate_rad_s
        dx = radius * (math.sin(yaw0 + dyaw) - math.sin(yaw0))
        dy = radius * (math.cos(yaw0) - math.cos(yaw0 + dyaw))
    return Pose(
        pose.x_m + dx + current_n_m_s * dt_s,
        pose.y_m + dy + current_e_m_s * dt_s,
        wrap_angle(yaw0 + dyaw),
    )
