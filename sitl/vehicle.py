"""The stub's vehicle: the paper's kinematic model (eq 2) under ArduSub-like targets.

State is the pose `eta = [x, y, psi]` (NED, DESIGN.md 1), the velocity through the water
and the yaw rate. The vehicle follows a horizontal target and a yaw target:

- `VelocityTarget`: a velocity fixed in north-east, as ArduSub stores a GUIDED velocity
  (a body-frame setpoint is rotated once, at receipt, by the caller);
- `BodyVelocityTarget`: a velocity fixed to the hull, so surge stays along the heading
  while the vehicle turns: exactly eq 2, `x' = u cos psi`, `y' = u sin psi`, `psi' = r`;
- `PositionTarget`: drive to a point at bounded speed and hold it, as ArduSub's position
  controller does (a feed-forward velocity moves the point, for position+velocity targets);

and a yaw target (`YawRateTarget`, or `HeadingTarget` slewed at a bounded rate). A constant
ocean current `(c_n, c_e)` adds to the ground velocity (the paper's future work). Depth
(`down_m`, metres below the surface, never above it) follows a vertical target of its own,
decoupled from the horizontal motion: `DepthTarget` (drive to a depth at bounded speed and
hold it) or `VerticalVelocityTarget` (NED vz), with the velocity lag; the vehicle starts at
the surface holding its depth.

With no lag and a velocity target held over a step the motion is integrated in closed form
(`guidance.kinematics.propagate` for eq 2), so the result does not depend on how the time
is cut into steps. Closed loops (position, heading) and the optional first-order lags are
integrated in sub-steps of at most `max_substep_s`, each exact for its held inputs.
Velocity targets expire `velocity_timeout_s` after they were set (ArduSub: 3 s), the yaw
rate does not. Pure: no I/O; time advances only through `advance(dt_s)`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from guidance.kinematics import propagate, wrap_angle
from guidance.types import Pose


@dataclass(frozen=True, slots=True)
class ModelOptions:
    """Dynamics of the stub; the defaults are the paper's ideal kinematic vehicle."""

    surge_lag_s: float = 0.0  # first-order time constant of the horizontal velocity
    yaw_rate_lag_s: float = 0.0  # first-order time constant of the yaw rate
    max_speed_m_s: float = math.inf  # horizontal speed through the water
    max_yaw_rate_rad_s: float = math.inf
    current_n_m_s: float = 0.0  # ocean current, towards north
    current_e_m_s: float = 0.0  # ocean current, towards east
    position_gain_1_s: float = 1.0  # position controller: speed per metre of error
    position_speed_m_s: float = 0.5  # position controller: top speed (WPNAV_SPEED)
    heading_gain_1_s: float = 2.0  # heading controller: yaw rate per radian of error
    heading_rate_rad_s: float = math.radians(60.0)  # heading controller: default slew
    velocity_timeout_s: float = 3.0  # velocity targets are zeroed after this
    max_substep_s: float = 0.01
    depth_gain_1_s: float = 1.0  # depth targets: vertical speed per metre of error
    depth_speed_m_s: float = 0.5  # depth targets: top vertical speed
    max_vertical_speed_m_s: float = math.inf  # vertical speed limit


@dataclass(frozen=True, slots=True)
class VelocityTarget:
    """A velocity through the water fixed in north-east."""

    north_m_s: float
    east_m_s: float


@dataclass(frozen=True, slots=True)
class BodyVelocityTarget:
    """A velocity fixed to the hull (forward, right): eq 2's surge when `right_m_s` = 0."""

    forward_m_s: float
    right_m_s: float = 0.0


@dataclass(frozen=True, slots=True)
class PositionTarget:
    """A point to reach and hold; a feed-forward velocity moves the point itself."""

    north_m: float
    east_m: float
    north_m_s: float = 0.0
    east_m_s: float = 0.0


HorizontalTarget = VelocityTarget | BodyVelocityTarget | PositionTarget


@dataclass(frozen=True, slots=True)
class YawRateTarget:
    rate_rad_s: float


@dataclass(frozen=True, slots=True)
class HeadingTarget:
    """A heading to turn to, at up to `rate_rad_s`."""

    yaw_rad: float
    rate_rad_s: float


YawTarget = YawRateTarget | HeadingTarget


@dataclass(frozen=True, slots=True)
class DepthTarget:
    """A depth to reach and hold (metres below the surface)."""

    down_m: float


@dataclass(frozen=True, slots=True)
class VerticalVelocityTarget:
    """A vertical velocity, positive down (NED vz)."""

    down_m_s: float


VerticalTarget = DepthTarget | VerticalVelocityTarget

HOLD_YAW = YawRateTarget(0.0)


def _clamp_norm(north: float, east: float, limit: float) -> tuple[float, float]:
    norm = math.hypot(north, east)
    if norm <= limit or norm == 0.0:
        return north, east
    scale = limit / norm
    return north * scale, east * scale


def _clamp(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


def _lagged(value: float, target: float, lag_s: float, dt_s: float) -> tuple[float, float]:
    """A first-order lag held at `target` over `dt_s`: (end value, mean over the step)."""
    if lag_s <= 0.0:
        return target, target
    decay = math.exp(-dt_s / lag_s)
    end = target + (value - target) * decay
    mean = target + (value - target) * (lag_s / dt_s) * (1.0 - decay)
    return end, mean


def _body_to_ne(forward: float, right: float, yaw_rad: float) -> tuple[float, float]:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return forward * c - right * s, forward * s + right * c


class VehicleModel:
    """Pose, velocity and yaw rate of the simulated vehicle under its current targets."""

    def __init__(self, pose: Pose, options: ModelOptions | None = None) -> None:
        self.options = options if options is not None else ModelOptions()
        self.time_s = 0.0
        self.pose = pose
        self.velocity_n_m_s = 0.0  # through the water
        self.velocity_e_m_s = 0.0
        self.yaw_rate_rad_s = 0.0
        self.horizontal: HorizontalTarget = PositionTarget(pose.x_m, pose.y_m)
        self.yaw: YawTarget = HOLD_YAW
        self.velocity_expires_s: float | None = None
        self.active = False
        self.down_m = 0.0
        self.vertical_velocity_m_s = 0.0  # positive down
        self.vertical: VerticalTarget = DepthTarget(0.0)

    # -- targets --------------------------------------------------------------------------

    def set_targets(
        self,
        horizontal: HorizontalTarget,
        yaw: YawTarget,
        vertical: VerticalTarget | None = None,
    ) -> None:
        """New targets; any velocity in them expires after `velocity_timeout_s`. Without a
        vertical target the vehicle holds the depth it has."""
        self.horizontal = horizontal
        self.yaw = yaw
        self.vertical = DepthTarget(self.down_m) if vertical is None else vertical
        self.velocity_expires_s = self.time_s + self.options.velocity_timeout_s

    def hold(self) -> None:
        """Hold the current position and heading (what GUIDED starts with)."""
        self.horizontal = PositionTarget(self.pose.x_m, self.pose.y_m)
        self.yaw = HOLD_YAW
        self.vertical = DepthTarget(self.down_m)
        self.velocity_expires_s = None

    def set_active(self, active: bool) -> None:
        """An inactive vehicle (disarmed, or not in GUIDED) does not move at all."""
        self.active = active
        if not active:
            self.velocity_n_m_s = self.velocity_e_m_s = self.yaw_rate_rad_s = 0.0
            self.vertical_velocity_m_s = 0.0

    @property
    def ground_velocity_m_s(self) -> tuple[float, float]:
        """North and east velocity over ground: through the water plus the current."""
        if not self.active:
            return 0.0, 0.0
        return (
            self.velocity_n_m_s + self.options.current_n_m_s,
            self.velocity_e_m_s + self.options.current_e_m_s,
        )

    @property
    def surge_m_s(self) -> float:
        """Velocity through the water along the heading."""
        c, s = math.cos(self.pose.yaw_rad), math.sin(self.pose.yaw_rad)
        return self.velocity_n_m_s * c + self.velocity_e_m_s * s

    # -- time -----------------------------------------------------------------------------

    def advance(self, dt_s: float) -> None:
        """Advance the model by `dt_s` seconds, expiring velocity targets on time."""
        if not dt_s >= 0.0 or math.isinf(dt_s):
            raise ValueError(f"dt_s must be finite and >= 0, got {dt_s}")
        end_s = self.time_s + dt_s
        while True:
            stop_s = end_s
            expires = self.velocity_expires_s
            if expires is not None and expires <= end_s:
                stop_s = max(self.time_s, expires)
            self._advance_span(stop_s - self.time_s)
            self.time_s = stop_s
            if expires is not None and stop_s >= expires:
                self._expire_velocity()
            if stop_s >= end_s:
                return

    def _expire_velocity(self) -> None:
        target = self.horizontal
        if isinstance(target, VelocityTarget):
            self.horizontal = VelocityTarget(0.0, 0.0)
        elif isinstance(target, BodyVelocityTarget):
            self.horizontal = BodyVelocityTarget(0.0, 0.0)
        else:
            self.horizontal = replace(target, north_m_s=0.0, east_m_s=0.0)
        if isinstance(self.vertical, VerticalVelocityTarget):
            self.vertical = VerticalVelocityTarget(0.0)
        self.velocity_expires_s = None

    def _advance_span(self, dt_s: float) -> None:
        if dt_s <= 0.0 or not self.active:
            return
        self._advance_vertical(dt_s)
        opts = self.options
        closed_loop = isinstance(self.horizontal, PositionTarget) or isinstance(
            self.yaw, HeadingTarget
        )
        if not closed_loop and opts.surge_lag_s <= 0.0 and opts.yaw_rate_lag_s <= 0.0:
            self._exact_step(dt_s)
            return
        steps = max(1, math.ceil(dt_s / opts.max_substep_s))
        for _ in range(steps):
            self._substep(dt_s / steps)

    def _vertical_settled(self) -> bool:
        """Nothing moves vertically (a reached depth snaps to its target)."""
        target, speed = self.vertical, self.vertical_velocity_m_s
        if isinstance(target, VerticalVelocityTarget):
            return target.down_m_s == 0.0 and abs(speed) < 1e-9
        goal = max(target.down_m, 0.0)
        if abs(goal - self.down_m) < 1e-6 and abs(speed) < 1e-6:
            self.down_m, self.vertical_velocity_m_s = goal, 0.0
            return True
        return False

    def _advance_vertical(self, dt_s: float) -> None:
        """Depth over `dt_s` under the vertical target, with the velocity lag, in sub-steps
        each exact for its held demand; the surface stops the vehicle."""
        if self._vertical_settled():
            return
        opts, target = self.options, self.vertical
        steps = max(1, math.ceil(dt_s / opts.max_substep_s))
        step_s = dt_s / steps
        for _ in range(steps):
            if isinstance(target, VerticalVelocityTarget):
                demand = target.down_m_s
            else:
                error = max(target.down_m, 0.0) - self.down_m
                demand = _clamp(opts.depth_gain_1_s * error, opts.depth_speed_m_s)
            demand = _clamp(demand, opts.max_vertical_speed_m_s)
            self.vertical_velocity_m_s, mean = _lagged(
                self.vertical_velocity_m_s, demand, opts.surge_lag_s, step_s
            )
            self.down_m += mean * step_s
            if self.down_m < 0.0:
                self.down_m = 0.0
                self.vertical_velocity_m_s = max(self.vertical_velocity_m_s, 0.0)

    def _limited_rate(self, rate_rad_s: float) -> float:
        return _clamp(rate_rad_s, self.options.max_yaw_rate_rad_s)

    def _exact_step(self, dt_s: float) -> None:
        """Velocity and yaw rate held over the step: closed-form motion (eq 2)."""
        opts = self.options
        assert isinstance(self.yaw, YawRateTarget)
        rate = self._limited_rate(self.yaw.rate_rad_s)
        target = self.horizontal
        if isinstance(target, VelocityTarget):
            vn, ve = _clamp_norm(target.north_m_s, target.east_m_s, opts.max_speed_m_s)
            self.pose = Pose(
                self.pose.x_m + (vn + opts.current_n_m_s) * dt_s,
                self.pose.y_m + (ve + opts.current_e_m_s) * dt_s,
                wrap_angle(self.pose.yaw_rad + rate * dt_s),
            )
        else:
            assert isinstance(target, BodyVelocityTarget)
            forward, right = _clamp_norm(target.forward_m_s, target.right_m_s, opts.max_speed_m_s)
            # Eq 2 for a velocity at angle beta off the bow: the same arc, heading shifted.
            beta = math.atan2(right, forward)
            moved = propagate(
                Pose(self.pose.x_m, self.pose.y_m, self.pose.yaw_rad + beta),
                math.hypot(forward, right),
                rate,
                dt_s,
                opts.current_n_m_s,
                opts.current_e_m_s,
            )
            self.pose = Pose(moved.x_m, moved.y_m, wrap_angle(moved.yaw_rad - beta))
            vn, ve = _body_to_ne(forward, right, self.pose.yaw_rad)
        self.velocity_n_m_s, self.velocity_e_m_s, self.yaw_rate_rad_s = vn, ve, rate

    def _velocity_demand(self) -> tuple[float, float]:
        """The north-east velocity through the water the vehicle is asked for now."""
        opts = self.options
        target = self.horizontal
        if isinstance(target, VelocityTarget):
            vn, ve = target.north_m_s, target.east_m_s
        elif isinstance(target, BodyVelocityTarget):
            vn, ve = _body_to_ne(target.forward_m_s, target.right_m_s, self.pose.yaw_rad)
        else:
            # P law on the position error with the target's own velocity fed forward and
            # the current cancelled, as an integrating position controller settles to.
            vn, ve = _clamp_norm(
                target.north_m_s
                + opts.position_gain_1_s * (target.north_m - self.pose.x_m)
                - opts.current_n_m_s,
                target.east_m_s
                + opts.position_gain_1_s * (target.east_m - self.pose.y_m)
                - opts.current_e_m_s,
                opts.position_speed_m_s,
            )
        return _clamp_norm(vn, ve, opts.max_speed_m_s)

    def _rate_demand(self) -> float:
        yaw = self.yaw
        if isinstance(yaw, YawRateTarget):
            rate = yaw.rate_rad_s
        else:
            error = wrap_angle(yaw.yaw_rad - self.pose.yaw_rad)
            rate = _clamp(self.options.heading_gain_1_s * error, yaw.rate_rad_s)
        return self._limited_rate(rate)

    def _substep(self, dt_s: float) -> None:
        """One short step with the demands held and the lags integrated exactly."""
        opts = self.options
        demand_n, demand_e = self._velocity_demand()
        demand_rate = self._rate_demand()
        self.velocity_n_m_s, mean_n = _lagged(self.velocity_n_m_s, demand_n, opts.surge_lag_s, dt_s)
        self.velocity_e_m_s, mean_e = _lagged(self.velocity_e_m_s, demand_e, opts.surge_lag_s, dt_s)
        self.yaw_rate_rad_s, mean_rate = _lagged(
            self.yaw_rate_rad_s, demand_rate, opts.yaw_rate_lag_s, dt_s
        )
        self.pose = Pose(
            self.pose.x_m + (mean_n + opts.current_n_m_s) * dt_s,
            self.pose.y_m + (mean_e + opts.current_e_m_s) * dt_s,
            wrap_angle(self.pose.yaw_rad + mean_rate * dt_s),
        )
        target = self.horizontal
        if isinstance(target, PositionTarget) and (target.north_m_s or target.east_m_s):
            self.horizontal = replace(
                target,
                north_m=target.north_m + target.north_m_s * dt_s,
                east_m=target.east_m + target.east_m_s * dt_s,
            )
