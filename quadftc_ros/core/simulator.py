"""The airframe simulator: dynamics + motors + faults + ground contact + sensors, no ROS.

One call of :meth:`Simulator.step` advances one output period Ts = 1/output_rate_hz with the
motor command held (zero-order hold), as N = physics_rate_hz / output_rate_hz RK4 substeps
(core/dynamics.py). The motor lag is evaluated exactly at every RK4 stage time
(core/motors.py). Faults take effect at exact sim times: a scheduled event that falls inside
a substep splits it. Ground contact is a unilateral constraint: the vehicle never goes below
``ground_height``; at the first contact after flight it records a TouchdownReport (vertical
speed and tilt interpolated to the crossing), then rests level (yaw kept) at the contact
point until its thrust lifts it off again. A hop lower than ``REFLIGHT_HEIGHT`` after a
contact is a bounce, not a flight: the report keeps the first (hardest) impact.

Contact with the world's shapes (``set_world``; docs/simulator.md, "Contact with shapes"):
the body is a disc of the airframe's ``body_radius`` around base_link. Descending onto an
obstacle with base_link over its footprint, it touches down on the top exactly as on the
ground (report, rest, lift-off). Any other contact (the grown footprint entered below the
top: a side, the edge of a top, a person, or found inside at the start) is a crash: the
vehicle stops where it struck, is reported in ``crash`` and stays frozen until reset.
The check costs ~1 us per step while the vehicle is inside a cube known to be clear of
every shape (recomputed when it leaves it); only a period that can reach a shape is
integrated substep by substep with the check.

Wind and battery (docs/simulator.md, "Wind", "Battery"): a configured wind (core/wind.py,
its own generator seeded ``[seed, 3]``) is sampled once per output step and held over it;
the physics then runs the air-velocity model of core/dynamics.py (``*_air``). A battery
(core/battery.py) draws the rotors' power once per step and clamps the motor targets to the
voltage's share of Omega_max. Both off (the defaults) leave the still-air simulator as it
was, to the bit.

Size: over ~500 lines: the step that splits substeps at fault times and runs the contact
and crash checks in the same loop.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from quadftc_ros.core.airframe import Airframe
from quadftc_ros.core.battery import Battery, BatteryConfig
from quadftc_ros.core.dynamics import (
    air_thrusts,
    normalize_state,
    params_from_airframe,
    period_integrator,
    period_integrator_air,
    rk4_step,
    rk4_step_air,
    rotor_inputs,
)
from quadftc_ros.core.motors import motor_targets, stage_decay_factors
from quadftc_ros.core.sensors import SensorModel, SensorNoiseConfig
from quadftc_ros.core.types import SensorSample, TouchdownReport, VehicleState
from quadftc_ros.core.wind import WindConfig, WindField
from quadftc_ros.core.world import OBSTACLE, Shape

__all__ = ['CrashReport', 'FaultEvent', 'SimConfig', 'Simulator', 'validate_motor_loss']

# Times within this of each other [s] are the same instant (steps are 1e-3 s apart).
_TIME_EPS = 1e-9
#: Height [m] above the ground a vehicle must climb after a contact for the next contact to
#: count as a new touchdown (below it, a bounce of the same landing).
REFLIGHT_HEIGHT = 0.25
#: Slack [m] added to the distance a vehicle can travel in one period when deciding whether
#: a shape is within reach (covers the quadratic term's rounding; the bound itself is exact).
CONTACT_SLACK = 0.01


@dataclass(frozen=True)
class CrashReport:
    """A contact with a world shape other than a touchdown on an obstacle's top.

    Attributes:
        t: sim time of the contact [s] (interpolated within the substep).
        position: where base_link was at the contact [m, map]; the vehicle stays there.
        shape: the shape struck.
        speed: speed at the contact [m/s].
        kind: 'side' (its side), 'edge' (descending onto it with base_link off its top),
            'person' (any contact with a person) or 'inside' (already inside it: the start
            or the world attached there).

    """

    t: float
    position: np.ndarray
    shape: Shape
    speed: float
    kind: str


@dataclass(frozen=True)
class FaultEvent:
    """A scheduled rotor fault: from sim time t [s], motor motor_index (0..3) loses loss."""

    t: float
    motor_index: int
    loss: float


@dataclass
class SimConfig:
    """Simulator configuration (rates, initial condition, seed, noise, faults, ground).

    Attributes:
        physics_rate_hz: RK4 substep rate [Hz], >= 500, an integer multiple of the output rate.
        output_rate_hz: sample rate of outputs and commands [Hz] (Ts = 1/rate).
        initial_position: [m, map]; at or below ground_height the vehicle starts resting on
            the ground with the rotors stopped, above it level, at rest, rotors at hover.
        initial_yaw: [rad].
        seed: seeds the sensor noise generator when no rng is given.
        noise: sensor noise configuration.
        fault_schedule: FaultEvents applied at their exact times.
        ground_height: z of the ground plane [m, map].
        wind: mean wind, turbulence, gusts, rotor inflow (core/wind.py); default none.
        battery: the flight battery (core/battery.py); default off.

    """

    physics_rate_hz: float = 1000.0
    output_rate_hz: float = 100.0
    initial_position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_yaw: float = 0.0
    seed: int = 0
    noise: SensorNoiseConfig = field(default_factory=SensorNoiseConfig)
    fault_schedule: list[FaultEvent] = field(default_factory=list)
    ground_height: float = 0.0
    wind: WindConfig = field(default_factory=WindConfig)
    battery: BatteryConfig = field(default_factory=BatteryConfig)

    @property
    def substeps(self) -> int:
        """Physics substeps per output period."""
        return round(self.physics_rate_hz / self.output_rate_hz)

    def validate(self) -> None:
        """Raise ValueError (with the reason) on an inconsistent configuration."""
        if not (math.isfinite(self.output_rate_hz) and self.output_rate_hz > 0.0):
            raise ValueError(f'output_rate_hz must be > 0, got {self.output_rate_hz}')
        if not (math.isfinite(self.physics_rate_hz) and self.physics_rate_hz >= 500.0):
            raise ValueError(f'physics_rate_hz must be >= 500, got {self.physics_rate_hz}')
        ratio = self.physics_rate_hz / self.output_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f'physics_rate_hz ({self.physics_rate_hz}) must be an integer '
                             f'multiple of output_rate_hz ({self.output_rate_hz})')
        position = tuple(self.initial_position)
        if len(position) != 3 or not all(math.isfinite(v) for v in position):
            raise ValueError(f'initial_position must be 3 finite numbers, got {position}')
        if position[2] < self.ground_height - 1e-9:
            raise ValueError(f'initial_position z={position[2]} is below the ground '
                             f'({self.ground_height})')
        if not math.isfinite(self.initial_yaw) or not math.isfinite(self.ground_height):
            raise ValueError('initial_yaw and ground_height must be finite')
        for event in self.fault_schedule:
            if not (math.isfinite(event.t) and event.t >= 0.0):
                raise ValueError(f'fault time must be finite and >= 0, got {event.t}')
            if event.motor_index not in (0, 1, 2, 3):
                raise ValueError(f'fault motor_index must be 0..3, got {event.motor_index}')
            if not (math.isfinite(event.loss) and 0.0 <= event.loss <= 1.0):
                raise ValueError(f'fault loss must be in [0, 1], got {event.loss}')
        self.noise.validate()
        self.wind.validate()
        self.battery.validate()


def validate_motor_loss(loss: Sequence[float]) -> list[float]:
    """Check a motor-loss vector: 4 finite numbers in [0, 1]. Returns it as floats.

    Raises:
        ValueError: with the reason (wrong length, wrong type, NaN, out of range).

    """
    if isinstance(loss, (str, bytes)) or not hasattr(loss, '__len__'):
        raise ValueError(f'motor_loss must be a sequence of 4 numbers, got {loss!r}')
    if len(loss) != 4:
        raise ValueError(f'motor_loss must have 4 entries, got {len(loss)}')
    values = []
    for i, value in enumerate(loss):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating,
                                                             np.integer)):
            raise ValueError(f'motor_loss[{i}] must be a number, got {value!r}')
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f'motor_loss[{i}] is not finite ({value})')
        if not 0.0 <= value <= 1.0:
            raise ValueError(f'motor_loss[{i}] = {value} is outside [0, 1]')
        values.append(value)
    return values


class Simulator:
    """Headless 6-DOF quadcopter simulator (paper Eqs 1-10) with sensors.

    Attributes:
        config: the SimConfig (re-read by :meth:`reset`).
        airframe: the truth parameters flown.
        step_index: k, the output step; t = k Ts (k starts at reset's start_step, 0 by
            default, so that a node can keep its clock running across episodes).
        output_period: Ts [s].
        on_ground: True while resting on the ground.
        touchdown: report of the first contact of the latest landing, or None (bounces
            lower than REFLIGHT_HEIGHT belong to the landing they follow).
        touchdown_shape: the obstacle whose top that landing was on (None: the ground).
        crash: the contact with a shape that stopped the vehicle, or None (set_world).

    """

    def __init__(self, config: SimConfig, airframe: Airframe,
                 rng: np.random.Generator | None = None) -> None:
        """Validate the configuration and start in the initial state (see :meth:`reset`)."""
        config.validate()
        self.config = config
        self.airframe = airframe
        self._rng = rng if rng is not None else np.random.default_rng(config.seed)
        # Restored on reset so that every episode sees the same noise sequence.
        self._rng_state = self._rng.bit_generator.state
        # The wind's own stream: adding a wind changes no sensor-noise draw.
        self._wind_rng = np.random.default_rng([int(config.seed), 3])
        self._wind_rng_state = self._wind_rng.bit_generator.state
        self._params = params_from_airframe(airframe)
        # Per shape: (shape, top z, grown bounding box x_lo, x_hi, y_lo, y_hi) [m, map].
        self._shapes: tuple[tuple[Shape, float, float, float, float, float], ...] = ()
        self._body_radius = 0.0
        # Bound on |acceleration| per axis [m/s^2]: all four rotors at T_max, plus gravity.
        self._a_max = 4.0 * airframe.max_thrust_per_motor / airframe.mass + airframe.gravity
        self.reset()

    def set_world(self, world, body_radius: float) -> None:
        """Contact with ``world``'s shapes for a body of ``body_radius`` [m] (None: none).

        Kept across :meth:`reset`. Without a world (or one without shapes) the simulator is
        the ground plane only, to the bit.

        Raises:
            ValueError: a radius that is not finite and > 0 (nothing changes).

        """
        if world is None or not world.shapes:
            self._shapes = ()
            self._free = None
            return
        if not (math.isfinite(body_radius) and body_radius > 0.0):
            raise ValueError(f'body_radius must be > 0, got {body_radius}')
        r = float(body_radius)
        shapes = []
        for shape in world.shapes:
            hx, hy = shape.half_extent()
            top = world.ground_z + shape.height
            # The footprint's bounding box grown by the body radius, up to the top: no
            # contact is possible outside it.
            shapes.append((shape, top, shape.center[0] - hx - r, shape.center[0] + hx + r,
                           shape.center[1] - hy - r, shape.center[1] + hy + r))
        self._shapes = tuple(shapes)
        self._body_radius = r
        self._free = None

    # --- episode ---------------------------------------------------------------------------
    def reset(self, start_step: int = 0) -> None:
        """Back to the initial state: no fault, schedule re-armed, noise re-seeded.

        Above the ground the vehicle is level, at rest, rotors at hover speed (trim); on the
        ground it rests with the rotors stopped.

        Args:
            start_step: step index the new episode starts at (the node keeps sim time
                running across resets so that ROS time never jumps back); fault times are
                relative to the episode start.

        """
        if start_step < 0:
            raise ValueError(f'start_step must be >= 0, got {start_step}')
        cfg = self.config
        cfg.validate()
        self._substeps = cfg.substeps
        self.output_period = 1.0 / cfg.output_rate_hz
        self._h = self.output_period / self._substeps
        self._decay = stage_decay_factors(self.airframe.motor_bandwidth, self._h,
                                          self._substeps)
        self._decay_tuple = tuple(self._decay)
        self._integrate = period_integrator()
        self._integrate_air = period_integrator_air()
        self._decay_period = math.exp(-self.airframe.motor_bandwidth * self.output_period)
        # Per axis, one period moves the body at most |v| Ts + a_max Ts^2 / 2.
        self._reach_slack = 0.5 * self._a_max * self.output_period ** 2 + CONTACT_SLACK
        self._rng.bit_generator.state = self._rng_state
        self._sensors = SensorModel(cfg.noise, self._rng)
        self._events = sorted(cfg.fault_schedule, key=lambda e: e.t)
        self._next_event = 0
        self._loss = [0.0] * 4
        self._eff = [1.0] * 4
        self.step_index = int(start_step)
        self._episode_start = int(start_step)
        self.touchdown: TouchdownReport | None = None
        self.touchdown_shape: Shape | None = None
        self.crash: CrashReport | None = None
        # The surface the vehicle rests on while on_ground: the ground or an obstacle's top.
        self._support = cfg.ground_height
        # (anchor x, y, z, half size) of a cube clear of every shape (None: unknown).
        self._free: tuple[float, float, float, float] | None = None
        x0, y0, z0 = (float(v) for v in cfg.initial_position)
        half_yaw = 0.5 * cfg.initial_yaw
        quat = (math.cos(half_yaw), 0.0, 0.0, math.sin(half_yaw))
        self.on_ground = z0 <= cfg.ground_height + _TIME_EPS
        if self.on_ground:
            z0 = cfg.ground_height
            self._speeds = [0.0] * 4
        else:
            self._speeds = [self.airframe.hover_speed] * 4
        self._x = (x0, y0, z0, 0.0, 0.0, 0.0, *quat, 0.0, 0.0, 0.0)
        self._rest = self._x
        self._height_since_contact = math.inf  # no contact yet: the next one is a touchdown
        self._command = [s / self.airframe.motor_gain for s in self._speeds]
        self._apply_due_events(0.0)
        self._wind_rng.bit_generator.state = self._wind_rng_state
        self._wind: WindField | None = None
        self._air: tuple[float, ...] | None = None
        if cfg.wind.active:
            self._start_wind(cfg.wind)
        self._battery = Battery(cfg.battery) if cfg.battery.enabled else None
        self._speed_max = self.airframe.motor_speed_max

    def _start_wind(self, config: WindConfig) -> None:
        self._wind = WindField(config, 2.0 * self.airframe.arm_length, self.output_period,
                               self._wind_rng)
        self._sample_wind()

    def _sample_wind(self) -> None:
        """The wind of the step that starts now (held over it), at the current altitude."""
        altitude = self._x[2] - self.config.ground_height
        wx, wy, wz, gx, gy = self._wind.evaluate(self.episode_time, altitude)
        self._air = (wx, wy, wz, gx, gy, self._wind.config.rotor_inflow)

    @property
    def wind(self) -> np.ndarray:
        """Wind velocity at the vehicle over the current step [m/s, map] (0 in still air)."""
        return np.zeros(3) if self._air is None else np.array(self._air[0:3])

    @property
    def wind_active(self) -> bool:
        """True while a wind model runs (configured, or set live)."""
        return self._air is not None

    @property
    def wind_gradient(self) -> np.ndarray:
        """Gradient of the vertical wind across the rotor plane [1/s, map x, y]."""
        return np.zeros(2) if self._air is None else np.array(self._air[3:5])

    @property
    def battery(self) -> Battery | None:
        """The battery's state (None when the battery is off)."""
        return self._battery

    def set_wind(self, speed: float, direction_deg: float, turbulence: str) -> None:
        """Change the mean wind [m/s, deg from] and turbulence; applies from the next step.

        Raises:
            ValueError: with the reason; the wind is then unchanged.

        """
        if self._wind is None:
            base = self.config.wind
            candidate = WindConfig(speed=float(speed), direction_deg=float(direction_deg),
                                   turbulence=str(turbulence), speed_min=base.speed_min,
                                   gusts=base.gusts, rotor_inflow=base.rotor_inflow)
            candidate.validate()
            if not candidate.active:
                return  # still calm: nothing to start
            self._start_wind(candidate)
            return
        self._wind.set_mean(speed, direction_deg, turbulence)
        self._sample_wind()

    @property
    def t(self) -> float:
        """Sim time of the current sample [s] (k Ts, computed from k, no drift)."""
        return self.step_index / self.config.output_rate_hz

    @property
    def episode_time(self) -> float:
        """Sim time since the last reset [s] (the time base of the fault schedule)."""
        return (self.step_index - self._episode_start) / self.config.output_rate_hz

    @property
    def state(self) -> VehicleState:
        """A copy of the true state (arrays; see core/types.py)."""
        x = self._x
        return VehicleState(position=np.array(x[0:3]), velocity=np.array(x[3:6]),
                            quaternion=np.array(x[6:10]), angular_velocity=np.array(x[10:13]),
                            rotor_speeds=np.array(self._speeds))

    @property
    def motor_loss(self) -> np.ndarray:
        """Applied loss f_i per motor [-], 0 = healthy, 1 = rotor lost."""
        return np.array(self._loss)

    @property
    def motor_command(self) -> np.ndarray:
        """The last command applied [rad/s]."""
        return np.array(self._command)

    def set_motor_loss(self, loss: Sequence[float]) -> None:
        """Set f_1..4 (4 numbers in [0, 1]); takes effect from the next physics substep.

        Raises:
            ValueError: with the reason; the applied loss is then unchanged.

        """
        values = validate_motor_loss(loss)
        self._loss = values
        self._eff = [1.0 - v for v in values]

    def _next_event_time(self) -> float:
        """Time of the next scheduled event [s since reset], inf when none is left."""
        if self._next_event < len(self._events):
            return self._events[self._next_event].t
        return math.inf

    def _apply_due_events(self, t: float) -> bool:
        """Apply every scheduled event with time <= t; True if any was applied."""
        applied = False
        events = self._events
        while self._next_event < len(events) and events[self._next_event].t <= t + _TIME_EPS:
            event = events[self._next_event]
            self._loss[event.motor_index] = event.loss
            self._eff[event.motor_index] = 1.0 - event.loss
            self._next_event += 1
            applied = True
        return applied

    # --- integration -----------------------------------------------------------------------
    def step(self, motor_command_radps: Sequence[float]) -> None:
        """Advance one output period Ts with the command held.

        Args:
            motor_command_radps: u_1c..u_4c [rad/s] (saturated to the motor limits).

        Raises:
            ValueError: on a command that is not 4 finite numbers (state unchanged).

        """
        if len(motor_command_radps) != 4:
            raise ValueError(f'motor command needs 4 values, got {len(motor_command_radps)}')
        command = [float(u) for u in motor_command_radps]
        if not all(math.isfinite(u) for u in command):
            raise ValueError(f'motor command is not finite: {command}')
        af = self.airframe
        if self._battery is not None:
            # The step's power at its start speeds; the voltage caps what the ESC can reach.
            power = self._battery.electrical_power(
                af.torque_to_thrust_ratio * af.thrust_coefficient, self._speeds, self._eff)
            self._battery.step(power, self.output_period)
            self._speed_max = af.motor_speed_max * self._battery.speed_scale
        targets = motor_targets(command, af.motor_gain, af.motor_speed_min, self._speed_max)
        gaps = [s - c for s, c in zip(self._speeds, targets, strict=True)]
        c1, c2, c3, c4 = targets
        g1, g2, g3, g4 = gaps
        params, decay, h, n = self._params, self._decay, self._h, self._substeps
        t_period = self.episode_time
        t_offset = self.t - t_period
        first = (self.step_index - self._episode_start) * n
        rate = self.config.physics_rate_hz
        x = self._x
        ground = self.config.ground_height
        w_end = None
        air = self._air
        t_event = self._next_event_time()
        done = False
        near = ()
        if self._shapes:
            if self.crash is not None:
                # Crashed: the body stays where it struck; only the rotors follow commands
                # (and the schedule's faults still apply, as /sim/status reports them).
                self._apply_due_events((first + n) / rate)
                self._speeds = [c + g * self._decay_period
                                for c, g in zip(targets, gaps, strict=True)]
                self._command = command
                self.step_index += 1
                self._next_wind()
                return
            # Also at rest: a lift-off within the period is checked from its substep on.
            near = self._near_shapes(x)
        if not self.on_ground and not near and t_event >= (first + n) / rate - _TIME_EPS:
            # No event in this period and in the air: the whole period in one (compiled)
            # call; it equals the loop below to the bit. A touch of the ground falls back
            # to the loop, which handles the contact.
            if air is None:
                x_end, done = self._integrate(params, x, h, self._decay_tuple,
                                              tuple(targets), tuple(gaps), tuple(self._eff),
                                              n, ground)
            else:
                x_end, done = self._integrate_air(params, air, x, h, self._decay_tuple,
                                                  tuple(targets), tuple(gaps),
                                                  tuple(self._eff), n, ground)
            if done:
                x = x_end
        for j in range(0 if done else n):
            t_a = (first + j) / rate
            t_b = (first + j + 1) / rate
            x_prev = x
            if t_event < t_b - _TIME_EPS:
                if t_event <= t_a + _TIME_EPS:
                    self._apply_due_events(t_a)
                    w_end = None  # effectiveness changed: the cached stage inputs are stale
                    t_event = self._next_event_time()
            if t_event < t_b - _TIME_EPS:
                # A fault inside this substep: integrate to its exact time, apply, go on.
                x = self._rk4_piece(x, targets, gaps, t_a - t_period, t_event - t_period)
                self._apply_due_events(t_event)
                x = self._rk4_piece(x, targets, gaps, t_event - t_period, t_b - t_period)
                w_end = None
                t_event = self._next_event_time()
            elif air is not None:
                eff = self._eff
                f0, f1, f2 = decay[2 * j], decay[2 * j + 1], decay[2 * j + 2]
                x = rk4_step_air(params, air, x, h,
                                 (c1 + g1 * f0, c2 + g2 * f0, c3 + g3 * f0, c4 + g4 * f0),
                                 (c1 + g1 * f1, c2 + g2 * f1, c3 + g3 * f1, c4 + g4 * f1),
                                 (c1 + g1 * f2, c2 + g2 * f2, c3 + g3 * f2, c4 + g4 * f2),
                                 eff)
            else:
                # Exact lag speeds c + (Omega0 - c) exp(-w0 tau) at the stage times.
                eff = self._eff
                if w_end is None:
                    f = decay[2 * j]
                    w_end = rotor_inputs(params, (c1 + g1 * f, c2 + g2 * f, c3 + g3 * f,
                                                  c4 + g4 * f), eff)
                f = decay[2 * j + 1]
                w_mid = rotor_inputs(params, (c1 + g1 * f, c2 + g2 * f, c3 + g3 * f,
                                              c4 + g4 * f), eff)
                f = decay[2 * j + 2]
                w_next = rotor_inputs(params, (c1 + g1 * f, c2 + g2 * f, c3 + g3 * f,
                                               c4 + g4 * f), eff)
                x = rk4_step(params, x, h, w_end, w_mid, w_next)
                w_end = w_next
            if near and not self.on_ground:
                x = self._shape_contact(x_prev, x, near, t_offset + t_a, t_offset + t_b)
                if self.crash is not None:
                    break
            if x[2] <= ground or self.on_ground:
                x = self._ground_contact(x_prev, x, t_offset + t_a, t_offset + t_b)
        self._x = x
        # Height above the surface of the last contact (the ground, or an obstacle's top
        # that it may have flown off and then dropped below).
        height = abs(x[2] - self._support)
        if not self.on_ground and height > self._height_since_contact:
            self._height_since_contact = height  # sampled per step: ample for 0.25 m
        self._speeds = [c + g * self._decay_period for c, g in zip(targets, gaps, strict=True)]
        self._command = command
        self.step_index += 1
        self._next_wind()

    def _next_wind(self) -> None:
        """Advance the turbulence one step and sample the wind of the step now current."""
        if self._wind is not None:
            self._wind.advance(self._x[2] - self.config.ground_height)
            self._sample_wind()

    def _rk4_piece(self, x, targets, gaps, tau_a: float, tau_b: float):
        """RK4 from tau_a to tau_b [s after the period start] with exact lag inputs."""
        w0 = self.airframe.motor_bandwidth

        def speeds(tau: float):
            f = math.exp(-w0 * tau)
            return tuple(c + g * f for c, g in zip(targets, gaps, strict=True))

        def inputs(tau: float):
            return rotor_inputs(self._params, speeds(tau), self._eff)

        h = tau_b - tau_a
        if h <= 0.0:
            return x
        if self._air is not None:
            return rk4_step_air(self._params, self._air, x, h, speeds(tau_a),
                                speeds(tau_a + 0.5 * h), speeds(tau_b), tuple(self._eff))
        return rk4_step(self._params, x, h, inputs(tau_a), inputs(tau_a + 0.5 * h),
                        inputs(tau_b))

    def _near_shapes(self, x) -> tuple:
        """The shapes this period can reach from state x (empty: none, the common case).

        The test is against a cube (anchor, half size) clear of every shape's grown bounding
        box: while the body stays inside it with a period's reach to spare, nothing is
        computed per shape. Leaving it recomputes the cube around the current position.
        """
        reach = self.output_period * max(abs(x[3]), abs(x[4]), abs(x[5])) + self._reach_slack
        free = self._free
        if free is not None and max(abs(x[0] - free[0]), abs(x[1] - free[1]),
                                    abs(x[2] - free[2])) + reach < free[3]:
            return ()
        px, py, pz = x[0], x[1], x[2]
        clear = math.inf
        near = []
        for entry in self._shapes:
            _, top, x_lo, x_hi, y_lo, y_hi = entry
            # Chebyshev distance to the box [x_lo, x_hi] x [y_lo, y_hi] x (-inf, top].
            gap = max(x_lo - px, px - x_hi, y_lo - py, py - y_hi, pz - top, 0.0)
            if gap <= reach:
                near.append(entry)
            clear = min(clear, gap)
        self._free = (px, py, pz, clear)
        return tuple(near)

    def _shape_contact(self, x_prev, x, near, t_a: float, t_b: float):
        """Contact with the shapes in ``near`` over the substep x_prev -> x.

        Returns x (no contact), the rest state on an obstacle's top (touchdown), or the
        crash state (``crash`` set).
        """
        r = self._body_radius
        z = x[2]
        for shape, top, *_ in near:
            if z >= top:
                continue
            s = shape.distance(x[0], x[1])
            if s >= r:
                continue
            z_prev = x_prev[2]
            if shape.category == OBSTACLE and z_prev >= top:
                # Came down through the top's plane: on it if base_link is over the top.
                frac = (z_prev - top) / (z_prev - z)
                cx = x_prev[0] + frac * (x[0] - x_prev[0])
                cy = x_prev[1] + frac * (x[1] - x_prev[1])
                if shape.distance(cx, cy) <= 0.0:
                    return self._ground_contact(x_prev, x, t_a, t_b, surface=(top, shape))
                return self._crash(x_prev, x, shape, top, t_a, t_b, 'edge')
            return self._crash(x_prev, x, shape, top, t_a, t_b,
                               'person' if shape.category != OBSTACLE else 'side')
        return x

    def _crash(self, x_prev, x, shape: Shape, top: float, t_a: float, t_b: float,
               kind: str):
        """Stop the vehicle where it entered the shape's grown prism; report the crash."""
        r = self._body_radius
        # Outside when > 0: the larger of the horizontal gap to the grown footprint and the
        # height above the top; interpolated linearly within the (1 ms) substep.
        g_prev = max(shape.distance(x_prev[0], x_prev[1]) - r, x_prev[2] - top)
        g = max(shape.distance(x[0], x[1]) - r, x[2] - top)
        if g_prev <= 0.0:
            frac, kind = 0.0, 'inside'
        else:
            frac = g_prev / (g_prev - g)
        point = [a + frac * (b - a) for a, b in zip(x_prev, x, strict=True)]
        self.crash = CrashReport(t=t_a + frac * (t_b - t_a), position=np.array(point[0:3]),
                                 shape=shape, speed=math.sqrt(point[3] ** 2 + point[4] ** 2
                                                              + point[5] ** 2), kind=kind)
        self.on_ground = False
        return normalize_state((*point[0:3], 0.0, 0.0, 0.0, *point[6:10], 0.0, 0.0, 0.0))

    def _ground_contact(self, x_prev, x, t_a: float, t_b: float,
                        surface: tuple[float, Shape] | None = None):
        """Unilateral ground constraint; records the touchdown at the first contact.

        ``surface``: (height [m], shape) of an obstacle's top the vehicle came down on
        (None: the ground plane, or whatever it rests on already).
        """
        if self.on_ground:
            ground = self._support
        else:
            ground = self.config.ground_height if surface is None else surface[0]
        if x[2] > ground:
            self.on_ground = False
            self._height_since_contact = max(self._height_since_contact, x[2] - ground)
            return x
        if not self.on_ground:
            z_a, z_b = x_prev[2], x[2]
            frac = (z_a - ground) / (z_a - z_b) if z_a > z_b else 1.0
            crossing = [a + frac * (b - a) for a, b in zip(x_prev, x, strict=True)]
            qw, qx, qy, qz = x[6:10]
            if self._height_since_contact >= REFLIGHT_HEIGHT:
                cos_tilt = max(-1.0, min(1.0, 1.0 - 2.0 * (qx * qx + qy * qy)))
                self.touchdown = TouchdownReport(
                    t=t_a + frac * (t_b - t_a),
                    position=np.array([crossing[0], crossing[1], ground]),
                    vertical_speed=min(0.0, crossing[5]), tilt=math.acos(cos_tilt))
                self.touchdown_shape = None if surface is None else surface[1]
            self._height_since_contact = 0.0
            self._support = ground
            yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
            # The legs settle it level where it touched down (no tip-over model).
            self._rest = (crossing[0], crossing[1], ground, 0.0, 0.0, 0.0,
                          math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw), 0.0, 0.0, 0.0)
            self.on_ground = True
        return self._rest

    # --- outputs ---------------------------------------------------------------------------
    def _specific_force(self) -> tuple[float, float, float]:
        """Non-gravitational acceleration (u_z e3 - R^T k v)/m [m/s^2, FLU], as floats."""
        x = self._x
        qw, qx, qy, qz = x[6:10]
        # Rows of R^T are the body axes expressed in the map.
        bx = (1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy + qw * qz), 2 * (qx * qz - qw * qy))
        by = (2 * (qx * qy - qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz + qw * qx))
        bz = (2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy))
        if self.on_ground or self.crash is not None:
            # The ground's (or the struck shape's) reaction: g straight up (map +z), seen
            # in the body frame.
            g = self.airframe.gravity
            return (g * bx[2], g * by[2], g * bz[2])
        kx, ky, kz = self.airframe.translational_drag
        inv_m = 1.0 / self.airframe.mass
        air = self._air
        if air is None:
            fx, fy, fz = kx * x[3], ky * x[4], kz * x[5]
            u_z = rotor_inputs(self._params, self._speeds, self._eff)[0]
        else:
            fx, fy, fz = kx * (x[3] - air[0]), ky * (x[4] - air[1]), kz * (x[5] - air[2])
            u_z = sum(air_thrusts(self._params, air, *x[3:12], self._speeds, self._eff))
        return (-(bx[0] * fx + bx[1] * fy + bx[2] * fz) * inv_m,
                -(by[0] * fx + by[1] * fy + by[2] * fz) * inv_m,
                (u_z - (bz[0] * fx + bz[1] * fy + bz[2] * fz)) * inv_m)

    @property
    def specific_force(self) -> np.ndarray:
        """Non-gravitational acceleration of the body [m/s^2, FLU] (what an IMU reads)."""
        return np.array(self._specific_force())

    def sensors(self) -> SensorSample:
        """Noisy measurement of the current state (draws from the seeded generator)."""
        x = self._x
        return self._sensors.measure(self.t, x[0:3], x[3:6], x[6:10], x[10:13],
                                     self._specific_force(), self._speeds)
