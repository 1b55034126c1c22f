"""Safe ranges of the nodes' tunable parameters, derived from the airframe, sensors and world.

A node's declared range (``ParamSpec.minimum``/``maximum``) only says what its type can
hold; a value inside it can still break a flight (issue 17.3: a rate-loop torque bound of
1e-6 N m, EKF noise at the top of its ranges, a waypoint at x = 1e9). The rules here say
what is *physically meaningful* for this vehicle, and where each bound comes from
(docs/parameters.md has the table and the derivations):

* torque bounds: from the rotors' thrust envelope (core/airframe.py, '+' geometry of
  core/rotors.py): at least ``RECOVERY_FACTOR`` x the torque of a ``DESIGN_LOSS``
  single-rotor loss at hover, at most ``TORQUE_HEADROOM`` x what the rotors can produce
  about that axis;
* thrust: at most what four rotors at Omega_max give;
* EKF measurement noise R: within a factor ``NOISE_FACTOR`` of the sensor model's sigma
  (mean normalised innovation squared then within [1/9, 9] of a consistent filter's 1);
  process noise Q: at least the NEES-tuned value / ``NOISE_FACTOR``, at most what the
  airframe can physically produce per second;
* gains: the rate loop's reference pole no faster than the rotor-lag pole, each cascade
  stage well damped against the next (attitude gain x rate tau_m <= 1: damping >= 0.5),
  the position loop Routh-Hurwitz stable and ``POSITION_SEPARATION`` x slower than the
  attitude loop horizontally;
* positions (waypoints, the sim's initial position): inside the world's ground extent and
  between the ground and ``ALTITUDE_CEILING_M`` above it.

Pure: numpy and the core's own modules, no rclpy; the nodes (nodes/common.py) and the
runner's pre-launch check apply these rules through ``ParamSpec.limit``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from quadftc_ros.core.airframe import Airframe, load_airframe
from quadftc_ros.core.param_files import load_node_parameters
from quadftc_ros.core.sensors import SensorNoiseConfig
from quadftc_ros.core.world import World, load_world

__all__ = ['DESIGN_LOSS', 'RECOVERY_FACTOR', 'TORQUE_HEADROOM', 'NOISE_FACTOR',
           'ALTITUDE_CEILING_M', 'POSITION_SEPARATION', 'CASCADE_DAMPING', 'WIND_SPEED_MAX',
           'LimitContext',
           'Bound', 'RULES',
           'TABLE_RULES', 'default_context', 'context_for', 'torque_envelope',
           'loss_torque', 'max_thrust_ratio', 'max_angular_accel', 'max_vertical_accel',
           'max_horizontal_accel', 'motor_pole', 'check_value', 'check_table',
           'position_bounds', 'check_positions', 'describe']

#: [-] The single-rotor thrust loss at hover the rate loop must at least be able to cancel
#: (the paper's mid-size fault: 10-50 % is flown on, 20 % is the FDI's reference case).
DESIGN_LOSS = 0.2
#: [-] The torque bound must hold this many times the loss's torque: as much again as
#: cancelling it takes, to bring back the rate the loss built up before the loop reacted.
#: At 1 x (exactly the loss's torque) the rate loop saturates and the vehicle flipped in
#: the closed loop without FDI; at 2 x it stayed within 2.7 deg of level (2.3 deg with the
#: shipped bounds): test/core/test_live_limits.py.
RECOVERY_FACTOR = 2.0
#: [-] How far a demand bound may exceed the rotors' envelope. The mixer, not the rate
#: loop's bound, saturates at the envelope (roll/pitch > thrust > yaw priority), so a bound
#: a little above it only hands the clipping to the mixer; the shipped yaw bound (0.4 N m)
#: is 1.17 x its 0.34 N m envelope. Far above, the bound is no bound at all (a typo).
TORQUE_HEADROOM = 1.25
#: [-] The factor a noise sigma may be off from its reference: a filter whose R is rho x
#: the true sigma has a mean normalised innovation squared of about 1/rho^2 where the
#: measurement dominates the innovation; rho outside [1/3, 3] puts it beyond 9 (or below
#: 1/9), the one-degree-of-freedom 3-sigma gate of a consistent filter.
NOISE_FACTOR = 3.0
#: [m] Highest waypoint or start above the ground: the 120 m ceiling of small-UAS rules
#: (EU open category, FAA part 107's 400 ft).
ALTITUDE_CEILING_M = 120.0
#: [-] The horizontal position loop's fastest root at most the attitude gain / this (the
#: 1:3 end of the usual 1:2 to 1:3 bandwidth separation of a cascade, docs/control.md). In
#: the closed loop with a 20 % loss at hover, (s + 2)^3 (= 6 / 3) held the tilt at 2.9 deg,
#: (s + 2.5)^3 swung to 21 deg: test/core/test_live_limits.py.
POSITION_SEPARATION = 3.0
#: [-] Attitude gain K and the rate loop's reference model tau_m form tau_m s^2 + s + K
#: (a first-order inner loop under a proportional outer one): damping
#: 1 / (2 sqrt(K tau_m)) >= CASCADE_DAMPING  <=>  K tau_m <= 1 / (4 CASCADE_DAMPING^2).
CASCADE_DAMPING = 0.5


@dataclass(frozen=True)
class LimitContext:
    """What the bounds are derived from: the vehicle, its sensors, its world, its step.

    Attributes:
        airframe: the nominal airframe (what the controllers believe).
        sensors: the simulator's sensor model (config/sim.yaml), the EKF's reference.
        world: the world waypoints and start positions must stay in.
        ts: the loop step [s].
        ekf_tuned: the NEES-tuned EKF process noise (config/ekf.yaml) {name: sigma}.
        rate_time_constant: the rate loop's reference tau_m [s] per axis
            (config/rate_controller.yaml), for the attitude loop's cascade bound.
        attitude_gain: the attitude loop's K [1/s] per axis (config/attitude_controller.yaml),
            for the rate and position loops' cascade bounds.

    """

    airframe: Airframe
    sensors: SensorNoiseConfig
    world: World
    ts: float = 0.01
    ekf_tuned: Mapping[str, float] = field(default_factory=dict)
    rate_time_constant: tuple[float, float, float] = (0.1, 0.1, 0.15)
    attitude_gain: tuple[float, float, float] = (6.0, 6.0, 2.5)


# --- what the airframe can do ---------------------------------------------------------------
def _rotor_thrust_range(af: Airframe) -> tuple[float, float]:
    """(T_min, T_max) of one healthy rotor [N]."""
    return (af.thrust_coefficient * af.motor_speed_min**2,
            af.thrust_coefficient * af.motor_speed_max**2)


def torque_envelope(af: Airframe) -> np.ndarray:
    """Largest torque the rotors can produce per axis [N m, body FLU roll, pitch, yaw].

    '+' geometry (core/rotors.py): u_phi = l (T2 - T4), u_theta = l (T3 - T1),
    u_psi = k (T1 + T3 - T2 - T4), each thrust in [T_min, T_max].
    """
    t_min, t_max = _rotor_thrust_range(af)
    span = t_max - t_min
    return np.array([af.arm_length * span, af.arm_length * span,
                     2.0 * af.torque_to_thrust_ratio * span])


def loss_torque(af: Airframe, loss: float = DESIGN_LOSS) -> np.ndarray:
    """Torque a thrust loss ``loss`` of one rotor at hover puts on each axis [N m].

    The rotor loses loss * mg/4 of thrust; on its arm that is l loss mg/4 of roll (or pitch)
    torque and k loss mg/4 of yaw torque, which the rate loop must cancel.
    """
    lost = loss * af.hover_thrust_per_motor
    return np.array([af.arm_length * lost, af.arm_length * lost,
                     af.torque_to_thrust_ratio * lost])


def max_thrust_ratio(af: Airframe) -> float:
    """Four rotors at Omega_max over the weight [-] (2.10 for the S500 of Table 1)."""
    return 4.0 * _rotor_thrust_range(af)[1] / af.weight


def max_angular_accel(af: Airframe) -> np.ndarray:
    """The torque envelope over the inertia [rad/s^2, per body axis]."""
    return torque_envelope(af) / np.asarray(af.inertia, dtype=float)


def max_vertical_accel(af: Airframe) -> float:
    """Upward acceleration at full thrust, (4 T_max - mg) / m [m/s^2]."""
    return (4.0 * _rotor_thrust_range(af)[1] - af.weight) / af.mass


def max_horizontal_accel(af: Airframe) -> float:
    """Horizontal acceleration at full thrust with the weight still carried [m/s^2]."""
    total = 4.0 * _rotor_thrust_range(af)[1]
    return math.sqrt(max(total**2 - af.weight**2, 0.0)) / af.mass


def motor_pole(af: Airframe, ts: float) -> float:
    """Discrete pole of the first-order rotor lag at step ts, exp(-w0 Ts) [-]."""
    return math.exp(-af.motor_bandwidth * ts)


# --- the context ----------------------------------------------------------------------------
def _xyz(values: Sequence[Any]) -> tuple[float, float, float]:
    a, b, c = (float(v) for v in values)
    return (a, b, c)


@lru_cache(maxsize=16)
def context_for(airframe_file: str = '', ts: float = 0.01, world: str = '') -> LimitContext:
    """The context of a node: its nominal airframe, the package's sensors, world and gains.

    Args:
        airframe_file: the node's airframe YAML ('' = the package's).
        ts: the node's step [s].
        world: a world name or path ('' = the one config/sim.yaml flies in).

    Raises:
        ValueError: an unreadable airframe, world or package config file.

    """
    sim = load_node_parameters('sim')
    noise = SensorNoiseConfig(
        gyro_std=float(sim.get('gyro_noise_std', 0.003)),
        accel_std=float(sim.get('accel_noise_std', 0.05)),
        attitude_std=float(sim.get('attitude_noise_std', 0.005)),
        position_std=float(sim.get('position_noise_std', 0.02)),
        altitude_std=float(sim.get('altitude_noise_std', 0.01)),
        velocity_std=float(sim.get('velocity_noise_std', 0.02)))
    ekf = load_node_parameters('ekf')
    rate = load_node_parameters('rate_controller')
    attitude = load_node_parameters('attitude_controller')
    return LimitContext(
        airframe=load_airframe(airframe_file or None, 'nominal'), sensors=noise,
        world=load_world(world or str(sim.get('world', 'open_field'))), ts=float(ts),
        ekf_tuned={k: float(v) for k, v in ekf.items() if k in _Q_PHYSICAL},
        rate_time_constant=_xyz(rate.get('ndi_reference_time_constant', (0.1, 0.1, 0.15))),
        attitude_gain=_xyz(attitude.get('gain', (6.0, 6.0, 2.5))))


def default_context() -> LimitContext:
    """The package's own vehicle (config/), as a node started without overrides sees it."""
    return context_for()


# --- per-value rules ------------------------------------------------------------------------
@dataclass(frozen=True)
class Bound:
    """A safe interval per element (cycled over a longer array) and where it comes from.

    Attributes:
        bounds: context -> (lower, upper) sequences [the parameter's unit]; None = open.
        source: one line: what the bound is and why.
        unit: the parameter's unit, for messages.

    """

    bounds: Callable[[LimitContext], tuple[Sequence[float | None], Sequence[float | None]]]
    source: str
    unit: str = ''


def _torque(ctx: LimitContext):
    return ((RECOVERY_FACTOR * loss_torque(ctx.airframe)).tolist(),
            (TORQUE_HEADROOM * torque_envelope(ctx.airframe)).tolist())


def _three_rotor_torque(ctx: LimitContext):
    return ([RECOVERY_FACTOR * float(loss_torque(ctx.airframe)[0])],
            [TORQUE_HEADROOM * float(torque_envelope(ctx.airframe)[0])])


def _sensor_sigma(attribute: str) -> Callable[[LimitContext], tuple[list, list]]:
    def bounds(ctx: LimitContext):
        sigma = float(getattr(ctx.sensors, attribute))
        if sigma <= 0.0:
            return [None], [None]  # an exact sensor model: nothing to be consistent with
        return [sigma / NOISE_FACTOR], [sigma * NOISE_FACTOR]
    return bounds


#: The EKF's process-noise parameters and the physical bound of each (context -> sigma).
_Q_PHYSICAL: dict[str, Callable[[LimitContext], float]] = {
    'angular_accel_std': lambda c: float(np.max(max_angular_accel(c.airframe))),
    'disturbance_walk_std': lambda c: float(np.max(max_angular_accel(c.airframe))),
    'vertical_accel_std': lambda c: max_vertical_accel(c.airframe),
    'vertical_disturbance_walk_std': lambda c: max_vertical_accel(c.airframe),
    'horizontal_accel_std': lambda c: max_horizontal_accel(c.airframe),
    'horizontal_bias_walk_std': lambda c: max_horizontal_accel(c.airframe),
}


_Q_UNITS = {'angular_accel_std': 'rad/s^2', 'disturbance_walk_std': 'rad/s^2/sqrt(s)',
            'vertical_accel_std': 'm/s^2', 'vertical_disturbance_walk_std': 'm/s^2/sqrt(s)',
            'horizontal_accel_std': 'm/s^2', 'horizontal_bias_walk_std': 'm/s^2/sqrt(s)'}


def _process_sigma(name: str) -> Callable[[LimitContext], tuple[list, list]]:
    def bounds(ctx: LimitContext):
        tuned = ctx.ekf_tuned.get(name)
        lower = None if tuned is None else tuned / NOISE_FACTOR
        return [lower], [_Q_PHYSICAL[name](ctx)]
    return bounds


def _fdi_threshold(ctx: LimitContext):
    # The residual is a difference of two gyro samples (sigma sqrt 2); 3 of its sigmas.
    return [math.degrees(3.0 * math.sqrt(2.0) * ctx.sensors.gyro_std)], [None]


def _reference_tau(ctx: LimitContext):
    af = ctx.airframe
    # a_m = exp(-Ts/tau_m) >= exp(-w0 Ts)  <=>  tau_m >= 1/w0.
    lower = 1.0 / af.motor_bandwidth
    limit = 1.0 / (4.0 * CASCADE_DAMPING**2)
    return [lower] * 3, [limit / k for k in ctx.attitude_gain]


def _attitude_gain(ctx: LimitContext):
    limit = 1.0 / (4.0 * CASCADE_DAMPING**2)
    return [None] * 3, [limit / tau for tau in ctx.rate_time_constant]


def position_bounds(world: World) -> tuple[list[float], list[float]]:
    """(lower, upper) of an (x, y, z) position [m, map]: the ground's extent, up to the ceiling."""
    x_min, x_max, y_min, y_max = world.extent
    return ([x_min, y_min, world.ground_z],
            [x_max, y_max, world.ground_z + ALTITUDE_CEILING_M])


def _waypoints(ctx: LimitContext):
    return position_bounds(ctx.world)


_R = 'within 1/3..3 x the sensor model sigma (config/sim.yaml): mean NIS within [1/9, 9]'
_Q = ('at least the NEES-tuned value (config/ekf.yaml) / 3, at most what the airframe can '
      'physically produce (rotor envelope)')

#: [m/s] Wind speeds beyond the severe W20 of MIL-HDBK-1797 (45 kt) leave the scope of the
#: turbulence model (core/wind.py) and the S500's envelope.
WIND_SPEED_MAX = 45.0 * 1852.0 / 3600.0

#: Rule name (``ParamSpec.limit``) -> its bound.
RULES: dict[str, Bound] = {
    'torque_limit': Bound(_torque, f'at least {RECOVERY_FACTOR:g} x the torque of a '
                          f'{DESIGN_LOSS:.0%} one-rotor loss at hover (l, l, k x '
                          f'{DESIGN_LOSS:g} mg/4: cancel it and recover), at most '
                          f'{TORQUE_HEADROOM:g} x the rotor envelope (l, l, 2k x T_max)',
                          'N m'),
    'three_rotor_torque': Bound(_three_rotor_torque, 'as torque_limit, roll/pitch axis',
                                'N m'),
    'thrust_max_ratio': Bound(lambda c: ([None], [max_thrust_ratio(c.airframe)]),
                              'at most 4 T_max / mg (four rotors at Omega_max)', '-'),
    'ekf_gyro': Bound(_sensor_sigma('gyro_std'), _R, 'rad/s'),
    'ekf_attitude': Bound(_sensor_sigma('attitude_std'), _R, 'rad'),
    'ekf_altimeter': Bound(_sensor_sigma('altitude_std'), _R, 'm'),
    'ekf_position': Bound(_sensor_sigma('position_std'), _R, 'm'),
    'ekf_velocity': Bound(_sensor_sigma('velocity_std'), _R, 'm/s'),
    **{f'ekf_q:{name}': Bound(_process_sigma(name), _Q, unit)
       for name, unit in _Q_UNITS.items()},
    'fdi_threshold': Bound(_fdi_threshold, 'at least 3 sigma of a two-sample gyro residual '
                           '(3 sqrt(2) x the gyro sigma): below, sensor noise alone '
                           'raises false alarms', 'deg/s'),
    'reference_tau': Bound(_reference_tau, 'reference pole exp(-Ts/tau_m) no faster than the '
                           'rotor-lag pole exp(-w0 Ts) (tau_m >= 1/w0); attitude gain x tau_m '
                           '<= 1 (cascade damping >= 0.5, config/attitude_controller.yaml)',
                           's'),
    'attitude_gain': Bound(_attitude_gain, 'K x the rate loop tau_m <= 1 per axis (cascade '
                           'tau_m s^2 + s + K, damping >= 0.5; config/rate_controller.yaml)',
                           '1/s'),
    'wind_speed': Bound(lambda c: ([0.0], [WIND_SPEED_MAX]),
                        f'at most the severe W20 of MIL-HDBK-1797 (45 kt = '
                        f'{WIND_SPEED_MAX:.2f} m/s): beyond it the low-altitude turbulence '
                        'model and the airframe are out of scope', 'm/s'),
    'waypoints': Bound(_waypoints, f"x, y inside the world's ground extent; z from the ground "
                       f'to {ALTITUDE_CEILING_M:g} m above it (small-UAS ceiling)', 'm'),
}


def _items(value: Any) -> list[Any]:
    # rclpy hands double arrays over as array.array('d'): any sized non-string is an array.
    if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
        return [value]
    return list(value)


def _fmt(value: float | None) -> str:
    return '-inf' if value is None else f'{value:.4g}'


def check_value(rule: str, name: str, value: Any, ctx: LimitContext | None = None
                ) -> str | None:
    """The reason ``value`` of parameter ``name`` is outside its safe range, or None.

    Args:
        rule: a key of RULES.
        name: the parameter's name (for the message).
        value: a number or an array of numbers (each element against its own bound; the
            bounds repeat over a longer array, e.g. waypoint triples).
        ctx: the node's context; default the package's own vehicle.

    """
    bound = RULES[rule]
    lower, upper = bound.bounds(ctx or default_context())
    items = _items(value)
    for index, item in enumerate(items):
        if isinstance(item, bool) or not isinstance(item, (int, float)):
            continue  # types are the declared range's business
        lo, hi = lower[index % len(lower)], upper[index % len(upper)]
        if (lo is not None and item < lo) or (hi is not None and item > hi):
            where = f'{name}[{index}]' if len(items) > 1 else name
            unit = f' {bound.unit}' if bound.unit and bound.unit != '-' else ''
            return (f'{where} = {item:g} is outside its safe range '
                    f'[{_fmt(lo)}, {_fmt(hi).replace("-inf", "inf")}]{unit}: {bound.source}')
    return None


def describe(rule: str, ctx: LimitContext | None = None) -> str:
    """The safe range of ``rule`` in words, e.g. '[0.193, 2.5] [0.193, 2.5] [0.0163, 0.427]'."""
    lower, upper = RULES[rule].bounds(ctx or default_context())
    parts = []
    for lo, hi in zip(lower, upper, strict=True):
        hi_text = 'inf' if hi is None else f'{hi:.4g}'
        parts.append(f'[{_fmt(lo)}, {hi_text}]')
    return ' '.join(parts)


# --- whole-table rules ----------------------------------------------------------------------
def check_positions(name: str, flat: Sequence[float], world: World) -> str | None:
    """The reason a flat list of (x, y, z) triples [m, map] leaves ``world``'s bounds, or None."""
    lower, upper = position_bounds(world)
    values = [float(v) for v in flat]
    for index, value in enumerate(values):
        lo, hi = lower[index % 3], upper[index % 3]
        if not (math.isfinite(value) and lo <= value <= hi):
            axis = 'xyz'[index % 3]
            return (f'{name}[{index}] ({axis}) = {value:g} m is outside world '
                    f'{world.name!r}: {axis} must be in [{lo:g}, {hi:g}] m (ground extent'
                    f' {list(world.extent)}, ceiling {ALTITUDE_CEILING_M:g} m above the '
                    'ground)')
    return None


def _axis_roots(kp: float, ki: float, kd: float) -> np.ndarray:
    return np.roots([1.0, kd, kp, ki])


def _position_table(ctx: LimitContext, table: Mapping[str, Any]) -> str | None:
    """Position loop: Routh-Hurwitz, separation from the attitude loop, thrust at the tilt."""
    kp, ki, kd = (list(table[k]) for k in ('kp', 'ki', 'kd'))
    for axis in range(3):
        p, i, d = float(kp[axis]), float(ki[axis]), float(kd[axis])
        # Error dynamics s^3 + Kd s^2 + Kp s + Ki (docs/control.md): stable iff all > 0
        # and Kd Kp > Ki (Ki = 0 leaves the PD's s^2 + Kd s + Kp).
        if p <= 0.0 or d <= 0.0 or i < 0.0 or d * p <= i:
            return (f'position gains of axis {"xyz"[axis]} (kp {p:g}, ki {i:g}, kd {d:g}) are '
                    'not stable: s^3 + kd s^2 + kp s + ki needs kp, kd > 0, ki >= 0 and '
                    'kd kp > ki (Routh-Hurwitz)')
        if axis < 2:
            fastest = float(np.max(np.abs(_axis_roots(p, i, d))))
            limit = ctx.attitude_gain[axis] / POSITION_SEPARATION
            if fastest > limit:
                return (f'position loop {"xyz"[axis]} too fast for the attitude loop: its '
                        f'fastest root {fastest:.3g} 1/s must stay below attitude gain '
                        f'{ctx.attitude_gain[axis]:g} / {POSITION_SEPARATION:g} = {limit:.3g} '
                        '1/s (cascade separation)')
    tilt = math.radians(float(table['tilt_max_deg']))
    ratio = float(table['thrust_max_ratio'])
    if ratio * math.cos(tilt) < 1.0:
        return (f'thrust_max_ratio {ratio:g} cannot hold the weight at tilt_max_deg '
                f'{math.degrees(tilt):g}: needs thrust_max_ratio cos(tilt) >= 1 (>= '
                f'{1.0 / math.cos(tilt):.3g})')
    if float(table['thrust_min_ratio']) >= ratio:
        return 'thrust_min_ratio must be below thrust_max_ratio'
    return None


def _rate_table(ctx: LimitContext, table: Mapping[str, Any]) -> str | None:
    """Rate loop: the slowest C2 root no faster than the rotor-lag pole (docs/control.md)."""
    poles = [float(p) for p in table['ndi_c2_poles']]
    pole = motor_pole(ctx.airframe, ctx.ts)
    if max(poles) < pole:
        return (f'ndi_c2_poles {poles}: the slower root must be at least the rotor-lag pole '
                f'exp(-w0 Ts) = {pole:.3f} (a C2 faster than the rotors goes unstable with '
                'their lag)')
    return None


@lru_cache(maxsize=8)
def _load_world(name: str) -> World:
    # Cached: the sim checks its table on every live change (a fault injection included).
    return load_world(name)


def _world_of(table: Mapping[str, Any], ctx: LimitContext) -> World:
    name = table.get('world')
    return _load_world(str(name)) if name else ctx.world


def _sim_table(ctx: LimitContext, table: Mapping[str, Any]) -> str | None:
    """The simulator: the initial position inside its world, below the ceiling."""
    return check_positions('initial_position', table['initial_position'],
                           _world_of(table, ctx))


def _supervisor_table(ctx: LimitContext, table: Mapping[str, Any]) -> str | None:
    """The supervisor: every mission waypoint inside its world, below the ceiling."""
    return check_positions('mission.waypoints', table['mission.waypoints'],
                           _world_of(table, ctx))


#: Node name -> whole-table rule (context, complete candidate table) -> reason or None.
TABLE_RULES: dict[str, Callable[[LimitContext, Mapping[str, Any]], str | None]] = {
    'position_controller': _position_table,
    'rate_controller': _rate_table,
    'sim': _sim_table,
    'supervisor': _supervisor_table,
}


def check_table(node: str, table: Mapping[str, Any], ctx: LimitContext | None = None
                ) -> str | None:
    """The reason node ``node``'s complete table breaks a whole-table rule, or None.

    Args:
        node: the node's name (a key of TABLE_RULES; others have no such rule).
        table: every parameter's value {name: value} (the candidate after a change).
        ctx: the node's context; default the package's own vehicle.

    """
    rule = TABLE_RULES.get(node)
    if rule is None:
        return None
    try:
        return rule(ctx or default_context(), table)
    except (KeyError, TypeError, ValueError) as error:
        return f'{node} parameters: {error}'
