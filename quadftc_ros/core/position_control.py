"""Position loop: velocity-form PID (Eq 40) with anti-windup, and thrust/attitude (Eq 41).

Per world axis (x, y, z [m, map ENU]) the demanded acceleration is accumulated in velocity
(incremental) form, Eq 40:
    a(t) = a(t-1) + Kp (Pe(t) - Pe(t-1)) + Ki Ts Pe(t) + Kd (Ve(t) - Ve(t-1)),
with Pe = P_d - P. The paper's derivative term -Kd (P(t) - 2P(t-1) + P(t-2)) / Ts is the
first difference of the velocity; the EKF velocity is used instead of differencing the
noisy position twice, and the setpoint's velocity enters (Ve = V_d - V) so the derivative
acts on the velocity error. The setpoint's acceleration is added as feed-forward outside
the accumulator. Anti-windup (Ermeydan & Kiyak 2017 style back-calculation): whenever the
tilt or thrust limit clips the demand, the accumulator is reset to the value actually
delivered, so it can never integrate beyond what the vehicle can do.

Eq 41 generalised to any heading: the demanded specific force F = a + g e_z is rotated into
the heading frame (by -psi_d) and its direction gives
    theta_c = atan2(F_x', F_z),  phi_c = -asin(F_y' / |F|),  u_z = m |F|,
which reduces to the paper's arcsin form for psi_d = 0. The loop runs two steps ahead of
the rate loop, so the state is predicted over that delay first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadftc_ros.core.airframe import Airframe
from quadftc_ros.core.frames import vector_norm, wrap_angle
from quadftc_ros.core.params import SAMPLE_TIME, ParamSpec, config_from_params, param_field
from quadftc_ros.core.types import (
    AttitudeSetpoint,
    EstimatedState,
    Setpoint,
    axis_vector,
    is_non_negative,
    is_positive,
)

__all__ = ['PositionControlConfig', 'PositionController', 'WaypointReference']


def _vec3(values, what='(x, y, z)') -> np.ndarray:
    return axis_vector(values, what)


@dataclass
class PositionControlConfig:
    """Gains and limits of the position loop.

    Attributes:
        ts: sample time [s].
        kp: [1/s^2]; ki: [1/s^3]; kd: [1/s] per world axis (x, y, z).
        accel_limit: |accumulated PID acceleration| per axis [m/s^2] (integrator bound).
        tilt_max: maximum tilt of the thrust axis from vertical [rad].
        thrust_min_ratio: lower bound of u_z as a fraction of the weight [-] (keeps the
            thrust direction defined).
        thrust_max_ratio: upper bound of u_z as a fraction of the weight [-].
        delay_steps: transport delay compensated by prediction [steps] (2 in the graph).
        yaw_rate_limit: |heading-rate feed-forward| bound [rad/s].
        jerk_limit: |setpoint jerk| used for the feed-forward [m/s^3] (the jerk is the
            setpoint acceleration differenced per step: a jump in a new plan must not kick).
        tilt_rate_ff_limit: |roll/pitch-rate feed-forward| bound [rad/s].

    """

    ts: float = param_field(SAMPLE_TIME)
    kp: np.ndarray = param_field(ParamSpec(
        'kp', [3.0, 3.0, 6.75], 'proportional gain per axis [1/s^2]', 0.0, 1e3, 3))
    ki: np.ndarray = param_field(ParamSpec(
        'ki', [1.0, 1.0, 3.4], 'integral gain per axis [1/s^3]', 0.0, 1e3, 3))
    kd: np.ndarray = param_field(ParamSpec(
        'kd', [3.0, 3.0, 4.5], 'derivative gain per axis [1/s]', 0.0, 1e3, 3))
    accel_limit: np.ndarray = param_field(ParamSpec(
        'accel_limit', [4.0, 4.0, 4.0], 'bound of the PID acceleration [m/s^2]', 1e-3, 50.0, 3))
    tilt_max: float = param_field(ParamSpec('tilt_max_deg', 30.0, 'tilt limit [deg]', 1.0,
                                            79.0), convert=lambda deg: math.radians(deg))
    thrust_min_ratio: float = param_field(ParamSpec(
        'thrust_min_ratio', 0.3, 'minimum thrust / weight [-]', 0.01, 0.99))
    thrust_max_ratio: float = param_field(ParamSpec(
        'thrust_max_ratio', 1.9, 'maximum thrust / weight [-]', 1.01, 4.0,
        limit='thrust_max_ratio'))
    delay_steps: int = param_field(ParamSpec(
        'delay_steps', 2, 'transport delay compensated by prediction [steps]', 0, 10))
    yaw_rate_limit: float = param_field(ParamSpec(
        'yaw_rate_limit', 1.5, 'heading-rate feed-forward bound [rad/s]', 1e-3, 10.0))
    jerk_limit: float = param_field(ParamSpec(
        'jerk_limit', 10.0, 'bound of the setpoint jerk used for feed-forward [m/s^3]', 0.0,
        1e3))
    tilt_rate_ff_limit: float = param_field(ParamSpec(
        'tilt_rate_ff_limit', 1.0, 'roll/pitch-rate feed-forward bound [rad/s]', 0.0, 10.0))

    @classmethod
    def from_params(cls, values: dict) -> PositionControlConfig:
        """From the flat position-controller parameters (config/position_controller.yaml).

        ``tilt_max_deg`` [deg] becomes ``tilt_max`` [rad] (its field's convert).
        """
        return config_from_params(cls, values)

    from_dict = from_params  # the older name

    def validate(self) -> None:
        """Raise ValueError on a negative gain, an empty range or a bad limit."""
        if not (math.isfinite(self.ts) and self.ts > 0.0):
            raise ValueError('ts must be > 0')
        for name in ('kp', 'ki', 'kd'):
            if np.any(_vec3(getattr(self, name)) < 0.0):
                raise ValueError(f'{name} must be >= 0')
        if np.any(_vec3(self.accel_limit) <= 0.0):
            raise ValueError('accel_limit must be > 0')
        if not 0.0 < self.tilt_max < math.radians(80.0):
            raise ValueError('tilt_max must be in (0, 80) deg')
        if not 0.0 < self.thrust_min_ratio < 1.0 < self.thrust_max_ratio:
            raise ValueError('need 0 < thrust_min_ratio < 1 < thrust_max_ratio')
        if not 0 <= self.delay_steps <= 10 or not is_positive(self.yaw_rate_limit):
            raise ValueError('delay_steps in [0, 10] and yaw_rate_limit > 0 required')
        if not (is_non_negative(self.jerk_limit) and is_non_negative(self.tilt_rate_ff_limit)):
            raise ValueError('jerk_limit and tilt_rate_ff_limit must be finite and >= 0')


class PositionController:
    """Trajectory setpoint -> attitude + thrust setpoint (Eqs 40, 41)."""

    def __init__(self, config: PositionControlConfig | None, airframe_nominal: Airframe) -> None:
        """Build from gains and the nominal airframe (mass, gravity)."""
        self._af = airframe_nominal
        self.config = None
        self.set_config(config or PositionControlConfig())
        self.reset()

    def set_config(self, config: PositionControlConfig) -> None:
        """New gains from the next ``update`` on; the PID accumulator and history kept.

        The velocity-form accumulator holds the integral action (the hover thrust share
        that trims a fault, the wind): a retuned gain must not drop it, which would be a
        height loss of its own.

        Raises:
            ValueError: an invalid config, or another ts (nothing changed).

        """
        config.validate()
        if self.config is not None and config.ts != self.config.ts:
            raise ValueError(f'ts is fixed at {self.config.ts} s (the PID is per sample)')
        # Per-axis gains as floats for the hot path.
        self._gains = tuple(_vec3(v).tolist() for v in (config.kp, config.ki, config.kd))
        self._accel_limit = _vec3(config.accel_limit).tolist()
        self.config = config

    def reset(self) -> None:
        """Zero the accumulator and the error history."""
        self._accum = np.zeros(3)
        self._pe_prev: np.ndarray | None = None
        self._ve_prev: np.ndarray | None = None
        self._acc_prev: np.ndarray | None = None
        self._tilt_ff_prev: np.ndarray | None = None
        self.last_accel = np.zeros(3)
        self.saturated = False

    @property
    def accumulator(self) -> np.ndarray:
        """The velocity-form PID output a(t) [m/s^2, map] (holds the integral action)."""
        return self._accum.copy()

    def attitude_from_acceleration(self, accel, yaw: float) -> tuple[np.ndarray, float, bool]:
        """Eq 41 for any heading: acceleration [m/s^2, map] -> (euler [rad], u_z [N], clipped).

        Applies the thrust and tilt limits; ``clipped`` says whether they were active.
        """
        ax, ay, az = np.asarray(accel, dtype=float).tolist()
        roll, pitch, thrust, clipped = self._attitude(ax, ay, az, float(yaw))
        return np.array([roll, pitch, yaw]), thrust, clipped

    def _attitude(self, ax: float, ay: float, az: float, yaw: float
                  ) -> tuple[float, float, float, bool]:
        """attitude_from_acceleration in floats: (roll, pitch [rad], u_z [N], clipped)."""
        cfg = self.config
        g = self._af.gravity
        # + (0, 0, g) as the vector form adds it (x + 0.0 also turns a -0.0 into 0.0).
        fx, fy, fz = ax + 0.0, ay + 0.0, az + g
        clipped = False
        fz_min = cfg.thrust_min_ratio * g
        if fz < fz_min:
            fz = fz_min
            clipped = True
        horizontal = float(np.hypot(fx, fy))
        h_max = fz * math.tan(cfg.tilt_max)
        if horizontal > h_max:
            ratio = h_max / horizontal
            fx, fy = fx * ratio, fy * ratio
            clipped = True
        norm = vector_norm((fx, fy, fz))
        f_max = cfg.thrust_max_ratio * g
        if norm > f_max:
            ratio = f_max / norm
            fx, fy, fz = fx * ratio, fy * ratio, fz * ratio
            norm = f_max
            clipped = True
        c, s = math.cos(yaw), math.sin(yaw)
        hx = c * fx + s * fy       # rotate by -psi_d into the heading frame
        hy = -s * fx + c * fy
        pitch = math.atan2(hx, fz)
        roll = -math.asin(max(-1.0, min(1.0, hy / norm)))
        return roll, pitch, self._af.mass * norm, clipped

    def update(self, t: float, est: EstimatedState, sp: Setpoint) -> AttitudeSetpoint:
        """Estimate and trajectory point -> attitude setpoint (roll, pitch, yaw, thrust).

        Per world axis in floats, with the operations of the vector form in the same order
        (bit-identical to it).

        Raises:
            ValueError: on non-finite inputs (no state change).

        """
        values = {}
        for name, arr in (('position', est.position), ('velocity', est.velocity),
                          ('sp.position', sp.position), ('sp.velocity', sp.velocity),
                          ('sp.acceleration', sp.acceleration)):
            arr = np.asarray(arr, dtype=float)
            listed = arr.tolist() if arr.shape == (3,) else None
            if listed is None or not all(math.isfinite(v) for v in listed):
                raise ValueError(f'position loop: non-finite or malformed {name}: {arr}')
            values[name] = listed
        if not (math.isfinite(sp.yaw) and math.isfinite(sp.yaw_rate)):
            raise ValueError('position loop: non-finite yaw setpoint')
        cfg = self.config
        if not sp.motors_armed:
            self.reset()
            return AttitudeSetpoint(t=t, euler=np.array([0.0, 0.0, float(est.euler[2])]),
                                    thrust=0.0, yaw_enabled=sp.yaw_enabled)
        delay = cfg.delay_steps * cfg.ts
        ts = cfg.ts
        pos, vel = values['position'], values['velocity']
        sp_pos, sp_vel = values['sp.position'], values['sp.velocity']
        sp_acc = values['sp.acceleration']
        kp, ki, kd = self._gains
        limit = self._accel_limit
        # This output acts `delay` later: compare the setpoint and the state both predicted
        # to that instant (a reference left at step k would lag by delay * velocity).
        pe = [(sp_pos[i] + delay * sp_vel[i]) - (pos[i] + delay * vel[i]) for i in range(3)]
        ve = [sp_vel[i] - vel[i] for i in range(3)]
        if self._acc_prev is None:
            jerk = [0.0, 0.0, 0.0]
        else:
            jerk = [_clip_as_numpy((sp_acc[i] - self._acc_prev[i]) / ts, -cfg.jerk_limit,
                                   cfg.jerk_limit) for i in range(3)]
        self._acc_prev = np.array(sp_acc)
        if self._pe_prev is None:
            self._pe_prev, self._ve_prev = np.array(pe), np.array(ve)
            # Start from the proportional/derivative part so the first output has no jump.
            accum = [_clip_as_numpy(kp[i] * pe[i] + kd[i] * ve[i], -limit[i], limit[i])
                     for i in range(3)]
        else:
            accum = self._accum.tolist()
            pe_prev, ve_prev = self._pe_prev.tolist(), self._ve_prev.tolist()
            accum = [accum[i] + kp[i] * (pe[i] - pe_prev[i]) + ki[i] * ts * pe[i]
                     + kd[i] * (ve[i] - ve_prev[i]) for i in range(3)]         # Eq 40
        accum = [_clip_as_numpy(accum[i], -limit[i], limit[i]) for i in range(3)]
        ff = [sp_acc[i] + delay * jerk[i] for i in range(3)]
        demand = [accum[i] + ff[i] for i in range(3)]
        # The thrust direction is decomposed on the heading the vehicle will have when this
        # setpoint acts (the prediction over the pipeline delay), not on psi_d: the same as
        # psi_d in normal flight, and still right while the heading error is large or the
        # vehicle spins with yaw given up.
        yaw_tilt = wrap_angle(float(est.euler[2]) + delay * float(est.euler_rates[2]))
        if sp.yaw_enabled:
            yaw_cmd = float(sp.yaw)
            yaw_rate_ff = _clip_as_numpy(float(sp.yaw_rate), -cfg.yaw_rate_limit,
                                         cfg.yaw_rate_limit)
        else:
            yaw_cmd, yaw_rate_ff = yaw_tilt, 0.0
        roll, pitch, thrust, clipped = self._attitude(*demand, yaw_tilt)
        # The wanted thrust direction [map] (body z of that attitude), also for a law that
        # steers by it (the three-rotor law): roll/pitch mean it only together with yaw_tilt.
        # (Third column of frames.rotation_matrix_from_euler.)
        cr, sr = math.cos(roll), math.sin(roll)
        cp, sp_ = math.cos(pitch), math.sin(pitch)
        cy, sy = math.cos(yaw_tilt), math.sin(yaw_tilt)
        direction = (cy * sp_ * cr + sy * sr, sy * sp_ * cr - cy * sr, cp * cr)
        if clipped:
            # Back-calculation: hold the accumulator at what was delivered.
            per_mass = thrust / self._af.mass
            delivered = (per_mass * direction[0] - 0.0, per_mass * direction[1] - 0.0,
                         per_mass * direction[2] - self._af.gravity)
            accum = [_clip_as_numpy(delivered[i] - ff[i], -limit[i], limit[i])
                     for i in range(3)]
        self._accum = np.array(accum)
        # Roll/pitch-rate feed-forward: the rate of the attitude that the feed-forward
        # acceleration alone needs (the jerk of the setpoint, through Eq 41).
        tilt_ff = self._attitude(*ff, yaw_tilt)[:2]
        if self._tilt_ff_prev is None:
            tilt_rate_ff = (0.0, 0.0)
        else:
            bound = cfg.tilt_rate_ff_limit
            tilt_rate_ff = tuple(_clip_as_numpy((tilt_ff[i] - self._tilt_ff_prev[i]) / ts,
                                                -bound, bound) for i in range(2))
        self._tilt_ff_prev = np.array(tilt_ff)
        self.saturated = clipped
        self.last_accel = np.array(demand)
        self._pe_prev, self._ve_prev = np.array(pe), np.array(ve)
        return AttitudeSetpoint(t=t + delay, euler=np.array([roll, pitch, yaw_cmd]),
                                thrust=thrust,
                                euler_rates_ff=np.array([*tilt_rate_ff, yaw_rate_ff]),
                                yaw_enabled=sp.yaw_enabled, thrust_direction=np.array(direction))


def _clip_as_numpy(value: float, low: float, high: float) -> float:
    """np.clip of one float (its comparisons, so that even the sign of a zero is the same)."""
    value = value if value > low else low
    return value if value < high else high


class WaypointReference:
    """The paper's kind of reference: position waypoints with a constant heading rate.

    Between consecutive waypoints [m, map] the position follows a minimum-jerk (quintic)
    profile of ``segment_s`` [s], so velocity and acceleration feed-forward are continuous;
    the last waypoint is held. The heading is psi(t) = yaw0 + yaw_rate (t - t0).
    """

    def __init__(self, waypoints, *, segment_s: float, yaw_rate: float = 0.0,
                 t0: float = 0.0, yaw0: float = 0.0) -> None:
        """Validate and store; raises ValueError on a malformed list or duration."""
        points = np.asarray(waypoints, dtype=float).reshape(-1, 3)
        if points.shape[0] < 1 or not np.all(np.isfinite(points)):
            raise ValueError('waypoints must be finite (x, y, z) triples')
        if not (math.isfinite(segment_s) and segment_s > 0.0) or not math.isfinite(yaw_rate):
            raise ValueError('segment_s must be > 0 and yaw_rate finite')
        self.points = points
        self.segment_s = float(segment_s)
        self.yaw_rate = float(yaw_rate)
        self.t0 = float(t0)
        self.yaw0 = float(yaw0)

    def __call__(self, t: float) -> Setpoint:
        """The setpoint at sim time t [s]."""
        tau = max(0.0, t - self.t0)
        yaw = wrap_angle(self.yaw0 + self.yaw_rate * tau)
        index = int(tau // self.segment_s)
        if index >= self.points.shape[0] - 1:
            return Setpoint(t=t, position=self.points[-1].copy(), yaw=yaw,
                            yaw_rate=self.yaw_rate)
        s = (tau - index * self.segment_s) / self.segment_s
        start, end = self.points[index], self.points[index + 1]
        delta = end - start
        shape = 10 * s**3 - 15 * s**4 + 6 * s**5
        d_shape = (30 * s**2 - 60 * s**3 + 30 * s**4) / self.segment_s
        dd_shape = (60 * s - 180 * s**2 + 120 * s**3) / self.segment_s**2
        return Setpoint(t=t, position=start + shape * delta, velocity=d_shape * delta,
                        acceleration=dd_shape * delta, yaw=yaw, yaw_rate=self.yaw_rate)
