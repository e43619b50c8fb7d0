"""The project's extended controller: the bio-inspired SMC made for a real vehicle.

The paper's controller (eqs 14-18, `guidance.control.paper.BioSmcController`) assumes a vehicle
that turns as fast as it is told, in still water. This one keeps its structure (layer 1
smooths the reference into a virtual trajectory, layer 2 smooths the error to it, eq 12 turns
that into bounded commands) and adds what a BlueROV2-class vehicle needs:

1. It knows the actuator limits. The yaw rate is saturated and rate-limited inside the law,
   and the surge of eq 12 is computed with the yaw rate actually commanded (`u_c = e_y r +
   ...` with the limited `r`), so nothing winds up and nothing jumps when a limit releases;
   the commands change by at most `yaw_accel_max * dt` and `surge_accel_max * dt` per tick,
   also on the first ticks after engagement, and eq 10's reaching terms never ask for more
   than those rates can stop in time (a braking curve, `reaching`). With
   `bounds_from_limits` the layer-1 neurons are bounded by the vehicle's surge and yaw-rate
   limits instead of the paper's `B1, D1` (their decay `A1` scaled to keep the small-signal
   gain `B1 / A1`), so the virtual trajectory never asks for more than the vehicle can do.
2. Layer 1 smooths a governed point instead of the timing rule's (`guidance.control.governor`): it
   runs along the polyline, brakes for the corners the vehicle cannot turn at speed, waits
   while an underactuated vehicle turns and then catches up, so the virtual trajectory does
   not cut corners. A fully actuated vehicle's point does not wait for the hull (item 6).
3. A current (and any steady velocity bias of the autopilot) is estimated from the ground
   track (`guidance.control.current_estimate.CurrentObserver`) and cancelled by a crab
   heading: eq 12 acts on `(e_x, e_y, psi_w - psi)` with the water speed `u_w` and `r_d + gamma'`
   (`guidance.control.current_estimate.crab`), so a constant cross current leaves no steady offset.
4. The sliding surface of eq 8 gets a lateral gain: `s2 = e_psi + atan(kappa u_d e_y)`
   (the paper's is `kappa = 1` s/m^2). Eq 6's Lyapunov argument holds for any `kappa > 0`;
   the lateral convergence rate near the path is `kappa u_d^2`: 0.25 /s in the paper at
   0.5 m/s, so a vehicle starting off the path is still converging at the first corner.
   Here `kappa = lambda / U^2` with the leg's speed `U`, so the rate is `lambda` (1 /s by
   default) at any speed: `kappa = 4` at 0.5 m/s, the paper's 1 at 1 m/s.
6. For a fully actuated vehicle (a vectored ROV, `fully_actuated`) it hands the autopilot
   the virtual trajectory itself: each command carries layer 1's point `eta_v` and its
   velocity `V_v` (eq 16) as a moving position target (`TrackTarget`), which the autopilot's
   own position controller follows with surge and sway, and eq 18's yaw rate turns the hull
   along it (the service sends both in a form that stops by itself when the stream stops:
   `guidance.protocol.setpoints.stopping_target`). This departs from the paper where the
   vehicle allows it: the paper's surge law (eq 12's `u_c`) exists because its vehicle cannot move
   sideways; a vectored ROV can, and its autopilot's tuned velocity loop then removes the
   lateral error and the speed deficit that a surge/yaw-rate command leaves (measured on
   ArduSub: a commanded surge reaches about two thirds of itself, and the vehicle slides
   sideways after each turn). The current estimate is off in this form: the autopilot's
   position loop closes on the ground track. If the stream stops, ArduSub holds the last
   point and heading.
7. Its preset (`PRESETS["extended"]`) has a wide boundary layer, `delta2 = 0.3` (the paper's
   0.08 turns a 0.15-0.25 s yaw lag into a limit cycle, docs/vehicle.md) and a gentle
   along-track law (`k1 = 0.5`, `delta1 = 0.5`) that a surge lag cannot make oscillate.

Pure: plain floats, no I/O, time passed in (the `Controller` protocol).

The design behind it: docs/design.md section 3.4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from guidance.control.base import TrackingController
from guidance.control.current_estimate import NO_CRAB, Crab, CurrentObserver, crab
from guidance.control.gains import Gains
from guidance.control.governor import GovernorSettings, PathGovernor
from guidance.control.kinematics import wrap_angle
from guidance.control.limits import Limits, clamp
from guidance.control.path import ReferencePath, ReferenceValues
from guidance.control.shunting import shunting_rate, shunting_step
from guidance.control.smc import MIN_DENOMINATOR, body_error, clip_error
from guidance.control.values import Command, Pose, TrackTarget


@dataclass(frozen=True, slots=True)
class ExtendedOptions:
    """What the extended controller adds to the paper's ten gains (module doc, items 1-4);
    the service reads them from `[controller.extended]` (`guidance.config.extended`)."""

    lateral_rate_1_s: float = 1.0  # lambda: kappa = lambda / U^2 in atan(kappa u_d e_y)
    surge_accel_max_m_s2: float = 1.0  # used where Limits has none (or a larger one)
    yaw_accel_max_rad_s2: float = 2.5  # 0.125 rad/s per tick at 20 Hz (a 60 ms tick: 0.15)
    bounds_from_limits: bool = False  # layer-1 bounds from the surge and yaw-rate limits
    estimate_current: bool = True
    current_time_constant_s: float = 2.0
    current_max_m_s: float = 0.5
    current_plausible_m_s: float = 2.0  # apparent currents beyond this are skipped
    crab_max_rad: float = math.radians(75.0)
    crab_min_headway_m_s: float = 0.05
    govern: bool = True  # False: layer 1 smooths the timing rule's point, as in the paper
    corner_yaw_rate_fraction: float = 0.6  # r_turn = this x the yaw-rate limit
    corner_deviation_m: float = 0.05
    brake_m_s2: float = 0.25
    catch_up_m_s: float = 0.25
    catch_up_gain_1_s: float = 1.0
    aligned_rad: float = math.radians(10.0)
    misaligned_rad: float = math.radians(45.0)
    wait_fraction: float = 0.1
    fully_actuated: bool = False  # hand the autopilot the virtual point (module doc, item 6)

    def __post_init__(self) -> None:
        for field in fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool):
                continue
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"option {field.name} must be finite and > 0, got {value}")
        if self.crab_max_rad >= 0.5 * math.pi:
            raise ValueError(f"crab_max_rad must be below pi/2, got {self.crab_max_rad}")
        if not self.aligned_rad < self.misaligned_rad <= math.pi:
            raise ValueError("need aligned_rad < misaligned_rad <= pi")
        if self.wait_fraction > 1.0 or self.corner_yaw_rate_fraction > 1.0:
            raise ValueError("wait_fraction and corner_yaw_rate_fraction must be <= 1")


DEFAULT_OPTIONS = ExtendedOptions()


def _min_limit(configured: float | None, own: float) -> float:
    return own if configured is None else min(configured, own)


def effective_limits(limits: Limits, options: ExtendedOptions) -> Limits:
    """The configured limits with the options' rate limits where those are tighter."""
    return replace(
        limits,
        surge_accel_max_m_s2=_min_limit(limits.surge_accel_max_m_s2, options.surge_accel_max_m_s2),
        yaw_accel_max_rad_s2=_min_limit(limits.yaw_accel_max_rad_s2, options.yaw_accel_max_rad_s2),
    )


@dataclass(slots=True)
class _Neuron:
    """One shunting neuron of eq 15 (with the `D + V` correction), stepped exactly."""

    decay: float
    upper: float
    lower: float
    value: float = 0.0

    @classmethod
    def bounded(cls, decay: float, upper: float, lower: float, bound: float | None) -> _Neuron:
        """A neuron with `B = D = bound` and `A` scaled to keep the gain `B / A`, or the
        given `A, B, D` when there is no (finite) bound."""
        if bound is None or math.isinf(bound):
            return cls(decay, upper, lower)
        return cls(decay * bound / upper, bound, bound)

    def step(self, error: float, dt_s: float) -> float:
        """Advance with `error` held over `dt_s`; returns the integral of the output."""
        self.value, integral = shunting_step(
            self.value, error, dt_s, self.decay, self.upper, self.lower
        )
        return integral

    def rate(self, error: float) -> float:
        return shunting_rate(self.value, error, self.decay, self.upper, self.lower)


def reaching(surface: float, gain: float, delta: float, rate_limit: float) -> float:
    """Eq 10's reaching term `k s / (|s| + delta)`, no larger than `sqrt(2 a |s|)`.

    `sqrt(2 a |s|)` is the fastest a command that may change by at most `a` per second can
    approach and still stop at `s = 0` (a braking curve): beyond it the rate limit would
    carry the command past zero and the loop would swing. With the paper's thin boundary
    layer (`k / delta = 25 /s`) and a rate-limited vehicle that swing is a limit cycle."""
    magnitude = abs(surface)
    term = min(gain * magnitude / (magnitude + delta), math.sqrt(2.0 * rate_limit * magnitude))
    return math.copysign(term, surface)


def lateral_law(
    e_x: float,
    e_y: float,
    e_psi: float,
    speed_m_s: float,
    accel_m_s2: float,
    yaw_rate_d_rad_s: float,
    gains: Gains,
    kappa: float,
    yaw_accel_max_rad_s2: float,
) -> float:
    """Eq 12's yaw rate for `s2 = e_psi + atan(kappa u e_y)` (unsaturated).

    `r = [r_d + (da/du) u' + (da/de_y) u sin(e_psi) + k2 s2/(|s2| + delta2)]
    / (1 + (da/de_y) e_x)` with `da/du = kappa e_y / q`, `da/de_y = kappa u / q`,
    `q = 1 + (kappa u e_y)^2`; the reaching term is `reaching` with the yaw-acceleration
    limit, and the denominator is guarded as in `guidance.control.smc`."""
    scaled = kappa * speed_m_s * e_y
    q = 1.0 + scaled * scaled
    da_du = kappa * e_y / q
    da_de_y = kappa * speed_m_s / q
    s2 = e_psi + math.atan(scaled)
    numerator = (
        yaw_rate_d_rad_s
        + da_du * accel_m_s2
        + da_de_y * speed_m_s * math.sin(e_psi)
        + reaching(s2, gains.k2, gains.delta2, yaw_accel_max_rad_s2)
    )
    return numerator / max(1.0 + da_de_y * e_x, MIN_DENOMINATOR)


class ExtendedController(TrackingController):
    """The extended bio-inspired SMC (module doc)."""

    name = "extended"

    def __init__(
        self, gains: Gains, limits: Limits, options: ExtendedOptions = DEFAULT_OPTIONS
    ) -> None:
        super().__init__(gains, effective_limits(limits, options))
        self.options = options
        surge_bound = limits.surge_max_m_s if options.bounds_from_limits else None
        yaw_bound = limits.yaw_rate_max_rad_s if options.bounds_from_limits else None
        g = gains
        self._layer1 = (
            _Neuron.bounded(g.a1, g.b1, g.d1, surge_bound),
            _Neuron.bounded(g.a1, g.b1, g.d1, surge_bound),
            _Neuron.bounded(g.a1, g.b1, g.d1, yaw_bound),
        )
        self._layer2 = tuple(_Neuron(g.a2, g.b2, g.d2) for _ in range(3))
        self.observer = CurrentObserver(
            options.current_time_constant_s, options.current_max_m_s, options.current_plausible_m_s
        )
        self._governor: PathGovernor | None = None
        self.virtual_x_m = self.virtual_y_m = self.virtual_yaw_rad = 0.0
        self._e1 = (0.0, 0.0, 0.0)
        self._previous_pose = Pose(0.0, 0.0, 0.0)
        self._crab = NO_CRAB
        self._timing: ReferenceValues = (0.0, 0.0, 0.0, 0.0, 0, False)
        self._track: TrackTarget | None = None
        self._sway_m_s = 0.0

    def _governor_settings(self) -> GovernorSettings:
        o, limits = self.options, self.limits
        return GovernorSettings(
            corner_yaw_rate_rad_s=o.corner_yaw_rate_fraction * limits.yaw_rate_max_rad_s,
            corner_deviation_m=o.corner_deviation_m,
            brake_m_s2=o.brake_m_s2,
            top_speed_m_s=limits.surge_max_m_s,
            catch_up_m_s=o.catch_up_m_s,
            catch_up_gain_1_s=o.catch_up_gain_1_s,
            aligned_rad=o.aligned_rad,
            misaligned_rad=o.misaligned_rad,
            wait_fraction=o.wait_fraction,
        )

    def replace_path(self, path: ReferencePath, t_s: float) -> None:
        """As for the bio-inspired controller; the governed point starts again at the new
        path's first waypoint (the service starts the new path at `reference_*`, which is
        the governed point)."""
        super().replace_path(path, t_s)
        self._governor = PathGovernor(path, self._governor_settings())

    def _begin(self, pose: Pose) -> None:
        for neuron in (*self._layer1, *self._layer2):
            neuron.value = 0.0
        self.virtual_x_m, self.virtual_y_m = pose.x_m, pose.y_m
        self.virtual_yaw_rad = wrap_angle(pose.yaw_rad)
        self._e1 = (0.0, 0.0, 0.0)
        self._previous_pose = pose
        self.observer.reset()
        self._crab = NO_CRAB
        self._governor = PathGovernor(self.path, self._governor_settings())

    def _target(self, reference: ReferenceValues, pose: Pose, dt_s: float) -> ReferenceValues:
        """Layer 1's input point: the governed point, or the timing rule's without governor."""
        governor = self._governor
        if governor is None or not self.options.govern:
            return reference
        governor.step(governor.arcs.arc_of(reference), self._heading_error(pose), dt_s)
        x_m, y_m = governor.position()
        return (
            x_m,
            y_m,
            governor.leg_heading_rad,
            governor.speed_m_s,
            governor.leg,
            reference[5],  # `reference_finished` keeps the timing rule's meaning
        )

    def _heading_error(self, pose: Pose) -> float:
        """What the governed point waits on (item 2): the hull's heading against the one the
        current leg needs. An underactuated vehicle moves only where it points, so its point
        waits while it turns. A fully actuated one is moved along the leg by the autopilot's
        position controller whatever its heading: its point does not wait for the hull (0),
        and the translation does not hang on how fast the autopilot turns the hull."""
        governor = self._governor
        if governor is None or self.options.fully_actuated:
            return 0.0
        leg_heading = governor.leg_heading_rad
        speed = math.hypot(self._layer1[0].value, self._layer1[1].value)
        needed = self._crab_for(leg_heading, 0.0, speed, 0.0).angle_rad
        return wrap_angle(leg_heading + needed - pose.yaw_rad)

    def _crab_for(self, track: float, track_rate: float, speed: float, accel: float) -> Crab:
        o, observer = self.options, self.observer
        return crab(
            track,
            track_rate,
            speed,
            accel,
            observer.north_m_s,
            observer.east_m_s,
            o.crab_max_rad,
            o.crab_min_headway_m_s,
        )

    def _control(self, pose: Pose, reference: ReferenceValues, dt_s: float) -> tuple[float, float]:
        g, o = self.gains, self.options
        vx, vy, vpsi = self._layer1
        if dt_s > 0.0:
            if o.estimate_current and not o.fully_actuated:
                self.observer.update(self._previous_pose, pose, self._limiter.last, dt_s)
            self.virtual_x_m += vx.step(self._e1[0], dt_s)
            self.virtual_y_m += vy.step(self._e1[1], dt_s)
            self.virtual_yaw_rad += vpsi.step(self._e1[2], dt_s)
        self._previous_pose = pose
        self._timing = reference
        self._reference = target = self._target(reference, pose, dt_s)
        # Layer-1 input (eq 16) for the next interval, and the desired motion it implies.
        self._e1 = e1 = (
            clip_error(target[0] - self.virtual_x_m),
            clip_error(target[1] - self.virtual_y_m),
            wrap_angle(target[2] - self.virtual_yaw_rad),
        )
        speed = math.hypot(vx.value, vy.value)
        ax, ay = vx.rate(e1[0]), vy.rate(e1[1])
        accel = (vx.value * ax + vy.value * ay) / speed if speed > 1e-12 else math.hypot(ax, ay)
        self._crab = c = self._crab_for(self.virtual_yaw_rad, vpsi.value, speed, accel)
        # Layer 2 (eq 17) on the error to the virtual point and the crab heading.
        self._error = e2 = body_error(
            self.virtual_x_m,
            self.virtual_y_m,
            self.virtual_yaw_rad + c.angle_rad,
            pose.x_m,
            pose.y_m,
            pose.yaw_rad,
        )
        sx, sy, spsi = self._layer2
        if dt_s > 0.0:
            for neuron, error in zip(self._layer2, e2, strict=True):
                neuron.step(error, dt_s)
        yaw_rate = lateral_law(
            sx.value,
            sy.value,
            spsi.value,
            c.water_speed_m_s,
            c.water_speed_rate_m_s2,
            vpsi.value + c.angle_rate_rad_s,
            g,
            o.lateral_rate_1_s / self.path.leg_speeds_m_s[target[4]] ** 2,
            self._yaw_accel_max_rad_s2,
        )
        yaw_rate = self._rate_limited_yaw_rate(
            clamp(yaw_rate, self.limits.yaw_rate_max_rad_s), dt_s
        )
        surge = (
            sy.value * yaw_rate
            + c.water_speed_m_s * math.cos(spsi.value)
            + reaching(sx.value, g.k1, g.delta1, self._surge_accel_max_m_s2)
        )
        if o.fully_actuated:
            cos_yaw, sin_yaw = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
            self._track = TrackTarget(self.virtual_x_m, self.virtual_y_m, vx.value, vy.value)
            surge = vx.value * cos_yaw + vy.value * sin_yaw
            self._sway_m_s = -vx.value * sin_yaw + vy.value * cos_yaw
        return surge, yaw_rate

    def step(self, pose: Pose, t_s: float) -> Command:
        """The base step; a fully actuated vehicle's command carries the virtual point."""
        command = super().step(pose, t_s)
        if not self.options.fully_actuated:
            return command
        return replace(command, sway_m_s=self._sway_m_s, target=self._track)

    @property
    def _surge_accel_max_m_s2(self) -> float:
        value = self.limits.surge_accel_max_m_s2
        assert value is not None  # effective_limits always sets it
        return value

    @property
    def _yaw_accel_max_rad_s2(self) -> float:
        value = self.limits.yaw_accel_max_rad_s2
        assert value is not None  # effective_limits always sets it
        return value

    def _rate_limited_yaw_rate(self, yaw_rate: float, dt_s: float) -> float:
        """The yaw rate the limiter will let through, so eq 12's surge uses the real one."""
        previous = self._limiter.last.yaw_rate_rad_s
        step = self._yaw_accel_max_rad_s2 * max(dt_s, 0.0)
        return min(max(yaw_rate, previous - step), previous + step)

    def _extra_snapshot(self) -> dict[str, float]:
        """The bio-inspired controller's fields (the telemetry schema's state fields):
        `reference_*` is the governed point; the rest is in `diagnostics`."""
        vx, vy, vpsi = self._layer1
        sx, sy, spsi = self._layer2
        return {
            "virtual_x_m": self.virtual_x_m,
            "virtual_y_m": self.virtual_y_m,
            "virtual_yaw_rad": wrap_angle(self.virtual_yaw_rad),
            "v_vx": vx.value,
            "v_vy": vy.value,
            "v_vpsi": vpsi.value,
            "v_sx": sx.value,
            "v_sy": sy.value,
            "v_spsi": spsi.value,
        }

    def diagnostics(self) -> dict[str, float]:
        """What only this controller has, units in the names: the timing rule's point (the
        governed point is `snapshot()["reference_*"]`), the current estimate, the crab."""
        x_t, y_t, _, _, _, _ = self._timing
        return {
            "timing_x_m": x_t,
            "timing_y_m": y_t,
            "current_n_m_s": self.observer.north_m_s,
            "current_e_m_s": self.observer.east_m_s,
            "crab_rad": self._crab.angle_rad,
            "water_speed_m_s": self._crab.water_speed_m_s,
        }
