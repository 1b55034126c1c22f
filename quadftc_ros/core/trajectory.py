"""Emergency and mission trajectories: minimum-jerk segments within the damaged vehicle's limits.

Three pieces, all plain numpy:

- ``flight_limits``: speed, acceleration and tilt limits reduced to what the vehicle can
  still deliver from its remaining thrust margin (effectiveness per motor from the FDI,
  paper Eqs 9-10; steady-state torque balance of Eq 7);
- ``QuinticSegment`` / ``plan_segment``: a minimum-jerk (quintic, continuous position,
  velocity and acceleration) segment between two full states, with the shortest duration
  (searched) whose sampled velocity / acceleration stay within the limits;
- ``Trajectory`` and ``plan_landing``: a chain of segments (transit to above the site at a
  safe altitude, descent to the flare height, then a constant-rate final descent) that is
  sampled at any time; ``TouchdownDetector`` says when the ground has stopped the descent.

Frames: positions [m, map ENU], z up; the ground is z = ground_z.

Size: a little over ~500 lines: limits, segments and the landing plan are built on one
another (the plan is segments within the limits).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from quadftc_ros.core.airframe import Airframe

__all__ = ['FlightLimits', 'LimitsConfig', 'flight_limits', 'available_thrust',
           'QuinticSegment', 'plan_segment', 'plan_path', 'Trajectory', 'LandingPlanConfig',
           'plan_landing', 'plan_hold', 'TouchdownConfig', 'TouchdownDetector']


@dataclass(frozen=True)
class FlightLimits:
    """Kinematic limits a trajectory must respect.

    Attributes:
        speed_xy: horizontal speed [m/s]; climb_rate, descent_rate: vertical speeds [m/s].
        accel_xy: horizontal acceleration [m/s^2]; accel_up, accel_down: vertical [m/s^2].
        tilt: largest tilt the plan may require [rad]; thrust_ratio: usable thrust / weight.

    """

    speed_xy: float
    climb_rate: float
    descent_rate: float
    accel_xy: float
    accel_up: float
    accel_down: float
    tilt: float
    thrust_ratio: float = 2.0


@dataclass(frozen=True)
class LimitsConfig:
    """Nominal limits and the rules that shrink them after a fault.

    Attributes:
        nominal: the healthy vehicle's limits (thrust_ratio is ignored).
        attitude_reserve: thrust kept for attitude control, as a fraction of the weight [-].
        accel_tilt_fraction: share of the tilt limit horizontal acceleration may use [-].
        stop_distance: the vehicle must be able to stop within this horizontally [m].
        stop_height: and to stop a descent within this [m].
        tilt_floor, accel_floor, speed_floor: lower bounds so a plan stays possible at all.

    """

    nominal: FlightLimits = FlightLimits(speed_xy=3.0, climb_rate=1.5, descent_rate=1.5,
                                         accel_xy=2.0, accel_up=2.0, accel_down=2.0,
                                         tilt=math.radians(30.0))
    attitude_reserve: float = 0.1
    accel_tilt_fraction: float = 0.6
    stop_distance: float = 3.0
    stop_height: float = 2.0
    tilt_floor: float = math.radians(5.0)
    accel_floor: float = 0.3
    speed_floor: float = 0.5


def available_thrust(airframe: Airframe, effectiveness, *, yaw_enabled: bool = True) -> float:
    """Largest collective thrust u_z [N] with roll/pitch (and yaw) torques balanced.

    Steady flight needs u_phi = u_theta = 0 (Eq 7: T2 = T4, T1 = T3) and, with yaw held,
    u_psi = 0 (T1 + T3 = T2 + T4), so every motor is limited by the weakest one. With yaw
    given up only the opposite pairs must match. Motor i delivers at most e_i * T_max
    (Eq 9: T_i = (1 - f_i) b Omega_i^2).

    Args:
        airframe: the nominal airframe (T_max from motor_speed_max).
        effectiveness: per motor 1 - f_i, in [0, 1].
        yaw_enabled: whether the yaw torque must be balanced too.

    """
    e = np.clip(np.asarray(effectiveness, dtype=float), 0.0, 1.0)
    if e.shape != (4,) or not np.all(np.isfinite(e)):
        raise ValueError(f'effectiveness must be 4 finite values, got {effectiveness}')
    t_max = airframe.max_thrust_per_motor
    if yaw_enabled:
        return 4.0 * float(e.min()) * t_max
    return 2.0 * t_max * (min(e[0], e[2]) + min(e[1], e[3]))


def flight_limits(airframe: Airframe, effectiveness, config: LimitsConfig = LimitsConfig(),
                  *, yaw_enabled: bool = True) -> FlightLimits:
    """Limits the (possibly damaged) vehicle can still fly [SI].

    With n = (u_z,max - reserve) / W the usable thrust-to-weight ratio:
    climb acceleration <= g (n - 1); horizontal acceleration <= fraction * g tan(tilt); horizontal
    speed such that the vehicle stops within ``stop_distance``; descent rate such that
    it can brake within ``stop_height``. Tilt: cos(tilt) >= 2 / (n + 1), i.e. level flight at
    the tilt limit uses at most half the thrust margin. Each is capped by the nominal value
    and floored so that a plan exists even when the margin is nil (the vehicle then does its best).
    """
    g = airframe.gravity
    nominal = config.nominal
    usable = available_thrust(airframe, effectiveness, yaw_enabled=yaw_enabled)
    usable -= config.attitude_reserve * airframe.weight
    ratio = usable / airframe.weight
    accel_up = min(nominal.accel_up, max(config.accel_floor, g * (ratio - 1.0)))
    # Tilt: level flight at tilt theta needs W / cos(theta); allow at most half of the
    # thrust margin for it, so the other half remains for climbing and corrections.
    tilt = nominal.tilt if ratio <= 1.0 else min(nominal.tilt, math.acos(2.0 / (ratio + 1.0)))
    tilt = max(config.tilt_floor, tilt) if ratio > 1.0 else config.tilt_floor
    accel_xy = min(nominal.accel_xy,
                   max(config.accel_floor, config.accel_tilt_fraction * g * math.tan(tilt)))
    speed_xy = min(nominal.speed_xy,
                   max(config.speed_floor, math.sqrt(2.0 * accel_xy * config.stop_distance)))
    descent = min(nominal.descent_rate,
                  max(config.speed_floor, math.sqrt(2.0 * accel_up * config.stop_height)))
    climb = min(nominal.climb_rate, max(config.speed_floor, accel_up * 1.0))
    return FlightLimits(speed_xy=speed_xy, climb_rate=climb, descent_rate=descent,
                        accel_xy=accel_xy, accel_up=accel_up, accel_down=nominal.accel_down,
                        tilt=tilt, thrust_ratio=ratio)


@dataclass
class QuinticSegment:
    """Minimum-jerk polynomial per axis: p(s) = sum c_j s^j, s = t - t0 in [0, T].

    Attributes:
        t0: start time [s]; duration: T [s]; coeffs: 3 x 6 [m/s^j], axis-major;
        phase: label of the flight phase it belongs to.

    """

    t0: float
    duration: float
    coeffs: np.ndarray
    phase: str = ''

    @classmethod
    def between(cls, t0: float, duration: float, p0, v0, a0, p1, v1, a1,
                phase: str = '') -> QuinticSegment:
        """The unique quintic matching position, velocity, acceleration at both ends."""
        T = float(duration)
        if not T > 0.0:
            raise ValueError(f'segment duration must be > 0, got {duration}')
        p0, v0, a0, p1, v1, a1 = (np.asarray(x, dtype=float) for x in (p0, v0, a0, p1, v1, a1))
        c0, c1, c2 = p0, v0, 0.5 * a0
        # Closed form of the end conditions (standard minimum-jerk boundary solution).
        dp = p1 - (c0 + c1 * T + c2 * T**2)
        dv = v1 - (c1 + 2.0 * c2 * T)
        da = a1 - 2.0 * c2
        c3 = (10.0 * dp - 4.0 * dv * T + 0.5 * da * T**2) / T**3
        c4 = (-15.0 * dp + 7.0 * dv * T - da * T**2) / T**4
        c5 = (6.0 * dp - 3.0 * dv * T + 0.5 * da * T**2) / T**5
        return cls(float(t0), T, np.stack([c0, c1, c2, c3, c4, c5], axis=1), phase)

    @property
    def t_end(self) -> float:
        """End time [s]."""
        return self.t0 + self.duration

    def sample(self, t, order: int = 3) -> list[np.ndarray]:
        """[position, velocity, acceleration(, jerk)] at time(s) t, clamped to the segment.

        Returns arrays of shape (3,) for scalar t, (3, N) for an array of N times.
        """
        if isinstance(t, (float, int)):
            return self._sample_scalar(float(t), order)
        s = np.clip(np.asarray(t, dtype=float) - self.t0, 0.0, self.duration)
        c = self.coeffs
        powers = np.stack([s**j for j in range(6)])  # (6,) or (6, N)
        out = []
        for derivative in range(order + 1):
            shifted = np.stack([s ** max(j - derivative, 0) for j in range(6)]) \
                if derivative else powers
            out.append(_derivative_coefficients(c, derivative) @ shifted)
        return out

    def _sample_scalar(self, t: float, order: int) -> list[np.ndarray]:
        """``sample`` at one time: the same arithmetic, without the array set-up.

        The supervisor samples its plan twice a step; this path gives the same bits as the
        array path (same coefficient products, same powers, the same matrix-vector product)
        at a fraction of its cost (test_trajectory checks the equality).
        """
        s = min(max(t - self.t0, 0.0), self.duration)
        powers = [s**j for j in range(6)]
        cached = self.__dict__.get('_scaled')  # per segment; its coefficients never change
        if cached is None:
            cached = self._scaled = [_derivative_coefficients(self.coeffs, d)
                                     for d in range(4)]
        out = []
        for derivative in range(order + 1):
            shifted = powers if not derivative else \
                [powers[max(j - derivative, 0)] for j in range(6)]
            out.append(cached[derivative] @ np.array(shifted))
        return out


def _derivative_coefficients(coeffs: np.ndarray, derivative: int) -> np.ndarray:
    """Coeffs (3 x 6) times d^k/ds^k's factors j!/(j-k)! (zero for j < k)."""
    factor = np.array([math.perm(j, derivative) if j >= derivative else 0.0
                       for j in range(6)])
    return coeffs * factor


def _excess(seg: QuinticSegment, v_allow: np.ndarray, a_allow: np.ndarray,
            samples: int = 48) -> float:
    """Largest sampled ratio of |speed| or |acceleration| to its allowance (<= 1: feasible)."""
    t = seg.t0 + np.linspace(0.0, seg.duration, samples)
    _, v, a = seg.sample(t, order=2)
    ratios = (np.hypot(v[0], v[1]) / v_allow[0], v[2] / v_allow[1], -v[2] / v_allow[2],
              np.hypot(a[0], a[1]) / a_allow[0], a[2] / a_allow[1], -a[2] / a_allow[2])
    return float(max(np.max(r) for r in ratios))


def plan_segment(t0: float, start: tuple, end: tuple, limits: FlightLimits,
                 phase: str = '', *, t_min: float = 0.2, t_max: float = 600.0,
                 growth: float = 1.08) -> QuinticSegment:
    """Shortest quintic from ``start`` to ``end`` (each (p, v, a) [m, m/s, m/s^2]) in limits.

    A start state already beyond a limit (e.g. flying faster than the damaged vehicle's
    new speed limit) loosens that limit to the start value, so braking is always possible.
    Durations grow geometrically from a kinematic lower bound; the first feasible one is
    taken (feasibility is not monotonic in T when v0 != 0, so no bisection). A large start
    acceleration can make every duration overshoot it; then the start acceleration is
    dropped (a step in the acceleration feed-forward, not in position or velocity), and if
    even that fails the least-violating segment is returned: the supervisor must always
    have a plan.

    Raises:
        ValueError: non-finite states.

    """
    p0, v0, a0 = (np.asarray(x, dtype=float) for x in start)
    p1, v1, a1 = (np.asarray(x, dtype=float) for x in end)
    for x in (p0, v0, a0, p1, v1, a1):
        if x.shape != (3,) or not np.all(np.isfinite(x)):
            raise ValueError('segment states must be finite 3-vectors')
    v_allow = np.array([max(limits.speed_xy, np.hypot(*v0[:2]), np.hypot(*v1[:2])),
                        max(limits.climb_rate, v0[2], v1[2]),
                        max(limits.descent_rate, -v0[2], -v1[2])])
    d_xy = float(np.hypot(*(p1[:2] - p0[:2])))
    d_z = abs(float(p1[2] - p0[2]))
    best: tuple[float, QuinticSegment] | None = None
    for a_start in (a0, np.zeros(3)) if np.any(a0 != 0.0) else (a0,):
        a_allow = np.array([max(limits.accel_xy, np.hypot(*a_start[:2]), np.hypot(*a1[:2])),
                            max(limits.accel_up, a_start[2], a1[2]),
                            max(limits.accel_down, -a_start[2], -a1[2])])
        # Rest-to-rest minimum-jerk peaks: v = 1.875 d / T, a = 5.774 d / T^2.
        duration = max(t_min, 1.875 * d_xy / v_allow[0], 1.875 * d_z / min(v_allow[1:]),
                       math.sqrt(5.774 * d_xy / a_allow[0]),
                       math.sqrt(5.774 * d_z / min(a_allow[1:])))
        while duration <= t_max:
            seg = QuinticSegment.between(t0, duration, p0, v0, a_start, p1, v1, a1, phase)
            excess = _excess(seg, v_allow, a_allow)
            if excess <= 1.0 + 1e-6:
                return seg
            if best is None or excess < best[0]:
                best = (excess, seg)
            duration *= growth
    return best[1]


def _cruise_limits(direction: np.ndarray, limits: FlightLimits) -> tuple[float, float]:
    """Largest speed and acceleration along a unit direction within the per-axis limits."""
    h = float(np.hypot(direction[0], direction[1]))
    vz, speed, accel = float(direction[2]), math.inf, math.inf
    if h > 1e-9:
        speed, accel = limits.speed_xy / h, limits.accel_xy / h
    if vz > 1e-9:
        speed = min(speed, limits.climb_rate / vz)
        accel = min(accel, limits.accel_up / vz, limits.accel_down / vz)
    elif vz < -1e-9:
        speed = min(speed, limits.descent_rate / -vz)
        accel = min(accel, limits.accel_up / -vz, limits.accel_down / -vz)
    return speed, accel


def plan_path(t0: float, start: tuple, end: tuple, limits: FlightLimits,
              phase: str = '') -> list[QuinticSegment]:
    """Minimum-jerk path along a straight line, with a constant-speed middle when long.

    A single quintic reaches its peak speed only at mid-time (mean speed 0.53 x peak),
    which makes long transits and descents needlessly slow. When the start is (nearly)
    at rest and the end velocity is along the line, the path is split into a minimum-jerk
    speed-up to the cruise speed, a constant-speed piece and a minimum-jerk slow-down,
    each a quintic (so position, velocity and acceleration stay continuous). Otherwise,
    or when the line is too short for a cruise, one ``plan_segment``.
    """
    p0, v0, a0 = (np.asarray(x, dtype=float) for x in start)
    p1, v1, a1 = (np.asarray(x, dtype=float) for x in end)
    delta = p1 - p0
    length = float(np.linalg.norm(delta))
    direction = delta / length if length > 1e-9 else np.zeros(3)
    v_end = float(v1 @ direction)
    along = (length > 1e-6 and np.linalg.norm(v0) < 0.05 and np.linalg.norm(a0) < 0.05
             and np.linalg.norm(v1 - v_end * direction) < 1e-6 and v_end >= 0.0
             and np.linalg.norm(a1) < 1e-9)
    if along:
        v_c, a_c = _cruise_limits(direction, limits)
        v_c, a_c = 0.9 * v_c, 0.9 * a_c  # margin so the duration search does not stretch
        # A min-jerk change of speed dv over T peaks at 1.875 dv / T and covers mean(v) T.
        t_up = 1.875 * v_c / a_c
        d_up = 0.5 * v_c * t_up
        t_down = 1.875 * max(v_c - v_end, 0.0) / a_c
        d_down = 0.5 * (v_c + v_end) * t_down
        if v_end < v_c and d_up + d_down < length:
            zero = np.zeros(3)
            q1 = p0 + direction * d_up
            q2 = p1 - direction * d_down
            vc = direction * v_c
            first = QuinticSegment.between(t0, t_up, p0, v0, a0, q1, vc, zero, phase)
            mid_t = (length - d_up - d_down) / v_c
            middle = QuinticSegment.between(first.t_end, max(mid_t, 1e-3), q1, vc, zero, q2,
                                            vc, zero, phase)
            last = plan_segment(middle.t_end, (q2, vc, zero), (p1, v1, a1), limits, phase)
            return [first, middle, last]
    return [plan_segment(t0, (p0, v0, a0), (p1, v1, a1), limits, phase)]


@dataclass
class Trajectory:
    """Segments back to back, then a tail: hold the last point, or keep a constant velocity.

    Attributes:
        segments: in time order, contiguous.
        tail_velocity: velocity after the last segment [m/s, map] (zero = hold).
        tail_floor_z: the tail's z never goes below this [m] (final descent into the ground).

    """

    segments: list[QuinticSegment]
    tail_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tail_floor_z: float = -math.inf

    @property
    def t_start(self) -> float:
        """Start time [s]."""
        return self.segments[0].t0

    @property
    def t_end(self) -> float:
        """End of the last segment [s] (the tail goes on after it)."""
        return self.segments[-1].t_end

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, acceleration) at time t [s] (clamped before the start)."""
        if t >= self.t_end:
            p, v, _ = self.segments[-1].sample(self.t_end, order=2)
            dt = t - self.t_end
            pos = p + self.tail_velocity * dt
            vel = self.tail_velocity.copy()
            if pos[2] <= self.tail_floor_z:
                pos[2] = self.tail_floor_z
                vel[2] = 0.0
            return pos, vel, np.zeros(3)
        for seg in self.segments:
            if t < seg.t_end:
                p, v, a = seg.sample(t, order=2)
                return p, v, a
        raise AssertionError('unreachable')

    def positions(self, step: float = 0.1) -> np.ndarray:
        """Sampled path (N x 3) [m, map] over the segments, e.g. for markers and checks."""
        t = np.arange(self.t_start, self.t_end + step, step)
        return np.array([self.sample(float(ti))[0] for ti in t])


@dataclass(frozen=True)
class LandingPlanConfig:
    """Shape of the landing manoeuvre.

    Attributes:
        approach_altitude_min: transit height above ground at least [m] (obstacles below).
        flare_height: height above ground where the final constant-rate descent starts [m].
        final_descent_rate: touchdown speed the plan aims at [m/s] (> 0).
        sink_depth: how far below the ground the final descent's setpoint may go [m].
        direct_radius: closer than this horizontally, no transit segment [m].

    """

    approach_altitude_min: float = 4.0
    flare_height: float = 1.0
    final_descent_rate: float = 0.3
    sink_depth: float = 0.3
    direct_radius: float = 0.05


def plan_landing(t0: float, start: tuple, site, limits: FlightLimits,
                 config: LandingPlanConfig = LandingPlanConfig(), *,
                 ground_z: float = 0.0, rest_height: float = 0.0) -> Trajectory:
    """Transit to above ``site`` at a safe height, descend, then a final constant-rate descent.

    Args:
        t0: start time [s].
        start: current (p, v, a) [m, m/s, m/s^2, map].
        site: landing point (x, y[, z]) [m, map]; None = where the vehicle stops.
        limits: from ``flight_limits``.
        config: manoeuvre shape.
        ground_z: ground height at the site [m].
        rest_height: base_link height above the ground when resting on the gear [m].

    The transit is flown at max(current height, approach_altitude_min) so the only part
    of the path near the ground is the vertical descent over the (clear) site.

    """
    p0, v0, a0 = (np.asarray(x, dtype=float) for x in start)
    touch_z = ground_z + rest_height
    z_transit = max(p0[2], touch_z + config.approach_altitude_min)
    zero = np.zeros(3)
    segments: list[QuinticSegment] = []
    t = t0
    state = (p0, v0, a0)
    if np.linalg.norm(v0) > 0.05 or np.linalg.norm(a0) > 0.05:
        # Moving: first stop (at the damaged vehicle's acceleration) on a straight line,
        # then fly the rest from rest, which the cruise profile of plan_path makes fast.
        v_xy = float(np.hypot(v0[0], v0[1]))
        stop = p0.copy()
        stop[:2] += v0[:2] * v_xy / (2.0 * limits.accel_xy)
        stop[2] = max(p0[2] + v0[2] * abs(v0[2]) / (2.0 * limits.accel_up), touch_z
                      + config.flare_height) if v0[2] < 0.0 else p0[2]
        segments.append(plan_segment(t, state, (stop, zero, zero), limits, 'brake'))
        t = segments[-1].t_end
        state = (stop, zero, zero)
        z_transit = max(stop[2], touch_z + config.approach_altitude_min)
    site = state[0][:2] if site is None else np.asarray(site, dtype=float)
    if np.hypot(*(site[:2] - state[0][:2])) > config.direct_radius or (
            abs(z_transit - state[0][2]) > 0.05):
        above = np.array([site[0], site[1], z_transit])
        segments += plan_path(t, state, (above, zero, zero), limits, 'transit')
        t = segments[-1].t_end
        state = (above, zero, zero)
    flare = np.array([site[0], site[1], touch_z + config.flare_height])
    v_final = np.array([0.0, 0.0, -config.final_descent_rate])
    if state[0][2] > flare[2] + 1e-3:
        segments += plan_path(t, state, (flare, v_final, zero), limits, 'descent')
    else:
        # Already at or below the flare height: go straight into the final descent.
        segments.append(plan_segment(t, state, (state[0] - [0.0, 0.0, 0.02], v_final, zero),
                                     limits, 'descent'))
    return Trajectory(segments, tail_velocity=v_final, tail_floor_z=touch_z - config.sink_depth)


def plan_hold(t0: float, start: tuple, target, limits: FlightLimits,
              phase: str = 'hold') -> Trajectory:
    """Fly to ``target`` (x, y, z) [m, map] and hold it (mission legs, braking)."""
    zero = np.zeros(3)
    return Trajectory(plan_path(t0, start, (np.asarray(target, dtype=float), zero, zero),
                                limits, phase))


@dataclass(frozen=True)
class TouchdownConfig:
    """Touchdown detection (ground contact stops the commanded descent).

    Attributes:
        max_height: only below this height above the resting height [m].
        speed_threshold: |vertical speed| below this counts as stopped [m/s].
        lag_threshold: estimate above the descending setpoint by at least this [m].
        confirm_time: conditions held this long [s].
        rest_tolerance: at most this above the resting height counts as on the ground
            whatever the setpoint [m].

    """

    max_height: float = 0.4
    speed_threshold: float = 0.12
    lag_threshold: float = 0.1
    confirm_time: float = 0.2
    rest_tolerance: float = 0.05


class TouchdownDetector:
    """Touchdown: near the ground, not descending, while the setpoint keeps going down.

    The ground, not the controller, is then holding the vehicle up.
    """

    def __init__(self, config: TouchdownConfig = TouchdownConfig(), *, ground_z: float = 0.0,
                 rest_height: float = 0.0):
        self.config = config
        self.ground_z = ground_z
        self.rest_height = rest_height
        self.reset()

    def reset(self) -> None:
        """Forget the pending detection."""
        self._since: float | None = None
        self.touchdown_time: float | None = None

    def update(self, t: float, z: float, vz: float, z_setpoint: float) -> bool:
        """Feed one estimate [s, m, m/s, m]; True once touchdown is confirmed (latched)."""
        if self.touchdown_time is not None:
            return True
        cfg = self.config
        height = z - (self.ground_z + self.rest_height)
        # Either the ground holds the vehicle above a still-descending setpoint, or it is
        # simply resting at the ground (a hard landing or a fall while the plan was higher).
        contact = (height < cfg.max_height and abs(vz) < cfg.speed_threshold
                   and (z - z_setpoint > cfg.lag_threshold or height < cfg.rest_tolerance))
        if not contact:
            self._since = None
            return False
        if self._since is None:
            self._since = t
        if t - self._since >= cfg.confirm_time - 1e-9:
            self.touchdown_time = t
            return True
        return False
