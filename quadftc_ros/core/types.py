"""Value types shared by the core modules and the node shells (frames, units, order stated).

All arrays are numpy float arrays. Frames: `map` is ENU (z up), `base_link` is FLU.
Quaternions are [w, x, y, z], body -> map. Times are sim time in seconds; in lockstep the
step index k = round(t / Ts) is what identifies a sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ['axis_vector', 'is_positive', 'is_non_negative', 'VehicleState', 'SensorSample',
           'EstimatedState', 'Wrench', 'FaultEstimate', 'Setpoint', 'AttitudeSetpoint',
           'RateSetpoint', 'MotorCommand', 'TouchdownReport']


def axis_vector(values, what: str = '(roll, pitch, yaw)') -> np.ndarray:
    """A per-axis config value as 3 finite floats; a scalar applies to all three axes.

    Raises:
        ValueError: naming ``what`` the three entries are, on a wrong size or a NaN/inf.

    """
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.size == 1:
        arr = np.full(3, float(arr[0]))
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f'expected 3 finite values {what}, got {values}')
    return arr


def is_positive(value) -> bool:
    """True for a finite number > 0 (NaN fails every comparison, so test finiteness first)."""
    return math.isfinite(value) and value > 0.0


def is_non_negative(value) -> bool:
    """True for a finite number >= 0."""
    return math.isfinite(value) and value >= 0.0


def _vec(n: int):
    return field(default_factory=lambda: np.zeros(n))


@dataclass
class VehicleState:
    """True rigid-body and rotor state of the simulated vehicle.

    Attributes:
        position: [m, map ENU].
        velocity: [m/s, map ENU].
        quaternion: [w, x, y, z], body FLU -> map.
        angular_velocity: body rates [p, q, r] [rad/s, base_link FLU].
        rotor_speeds: Omega_1..4 [rad/s] (always >= 0; direction from rotors.SPIN_DIRECTIONS).

    """

    position: np.ndarray = _vec(3)
    velocity: np.ndarray = _vec(3)
    quaternion: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    angular_velocity: np.ndarray = _vec(3)
    rotor_speeds: np.ndarray = _vec(4)

    def copy(self) -> VehicleState:
        """Deep copy."""
        return VehicleState(self.position.copy(), self.velocity.copy(), self.quaternion.copy(),
                            self.angular_velocity.copy(), self.rotor_speeds.copy())


@dataclass
class SensorSample:
    """One output step's noisy measurements (what /sim/imu, /sim/position, /sim/velocity carry).

    Attributes:
        t: sim time of the sample [s].
        gyro: body rates [rad/s, FLU].
        accel: specific force [m/s^2, FLU] (reads +g on z at rest, level).
        attitude: AHRS-like attitude measurement, quaternion [w, x, y, z] body -> map.
        position: x, y from GNSS, z from the altimeter [m, map].
        velocity: GNSS velocity [m/s, map].
        rotor_speeds: measured rotor speeds [rad/s] (ESC telemetry).

    """

    t: float
    gyro: np.ndarray
    accel: np.ndarray
    attitude: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    rotor_speeds: np.ndarray


@dataclass
class EstimatedState:
    """The EKF's output (what /ekf/odom carries).

    Attributes:
        t: sim time [s].
        position: [m, map]; velocity: [m/s, map].
        euler: (roll phi, pitch theta, yaw psi) [rad], ZYX.
        euler_rates: (phi_dot, theta_dot, psi_dot) [rad/s].
        body_rates: [p, q, r] [rad/s, FLU] (derived from the Euler rates).
        pose_covariance, twist_covariance: 6x6 blocks for nav_msgs/Odometry (the filters'
            full covariances are Estimator.attitude_covariance / horizontal_covariance,
            docs/estimation.md).
        valid: False when the estimate is unusable (NaN input that could not be rejected).

    """

    t: float
    position: np.ndarray
    velocity: np.ndarray
    euler: np.ndarray
    euler_rates: np.ndarray
    body_rates: np.ndarray
    pose_covariance: np.ndarray = field(default_factory=lambda: np.eye(6) * 1e-4)
    twist_covariance: np.ndarray = field(default_factory=lambda: np.eye(6) * 1e-4)
    valid: bool = True


@dataclass
class Wrench:
    """Generalised inputs of Eq 7: collective thrust and body torques.

    Attributes:
        t: sim time of the step it was computed for [s].
        thrust: u_z [N] along body +z.
        torque: [u_phi, u_theta, u_psi] [N m, FLU].

    """

    t: float
    thrust: float
    torque: np.ndarray


@dataclass
class FaultEstimate:
    """FDI output (what /fdi/status carries).

    Attributes:
        t: sim time [s].
        effectiveness: per motor 1 - estimated loss, in [0, 1].
        detected: per motor, True once a fault on it has been detected (latched).
        detected_at: per motor, sim time of detection [s] or NaN.

    """

    t: float
    effectiveness: np.ndarray = field(default_factory=lambda: np.ones(4))
    detected: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype=bool))
    detected_at: np.ndarray = field(default_factory=lambda: np.full(4, np.nan))

    @property
    def any_detected(self) -> bool:
        """True when any motor has a detected fault."""
        return bool(np.any(self.detected))


@dataclass
class Setpoint:
    """A trajectory point for the position loop (what /aela/setpoint carries).

    Attributes:
        t: sim time [s].
        position: [m, map]; velocity: [m/s, map]; acceleration: [m/s^2, map].
        yaw: heading [rad]; yaw_rate: [rad/s].
        motors_armed: False commands the motors stopped (after touchdown).
        yaw_enabled: False when yaw control is given up (large faults).

    """

    t: float
    position: np.ndarray
    velocity: np.ndarray = _vec(3)
    acceleration: np.ndarray = _vec(3)
    yaw: float = 0.0
    yaw_rate: float = 0.0
    motors_armed: bool = True
    yaw_enabled: bool = True


@dataclass
class AttitudeSetpoint:
    """Position loop -> attitude loop.

    Attributes:
        t: sim time [s]; euler: (phi, theta, psi) [rad]; euler_rates_ff: [rad/s];
        thrust: u_z [N]; yaw_enabled: False when yaw is given up.
        thrust_direction: the wanted body z direction [map, unit], or None (then it is
            R(euler) e_z). The position loop sets it: its roll/pitch are decomposed on the
            predicted actual heading, not on euler[2], so only it knows the direction.

    """

    t: float
    euler: np.ndarray
    thrust: float
    euler_rates_ff: np.ndarray = _vec(3)
    yaw_enabled: bool = True
    thrust_direction: np.ndarray | None = None


@dataclass
class RateSetpoint:
    """Attitude loop -> rate loop.

    Attributes:
        t: sim time [s]; body_rates: [p, q, r] [rad/s, FLU]; thrust: u_z [N];
        yaw_enabled: False when yaw is given up.
        thrust_direction: the wanted body z direction [map, unit] behind the command (the
            attitude setpoint's), or None; the three-rotor law steers by it.

    """

    t: float
    body_rates: np.ndarray
    thrust: float
    yaw_enabled: bool = True
    thrust_direction: np.ndarray | None = None


@dataclass
class MotorCommand:
    """Rate loop -> simulator: commanded rotor speeds [rad/s] for the step at time t [s]."""

    t: float
    speeds: np.ndarray


@dataclass
class TouchdownReport:
    """What the ground contact model reports at the first contact after flight.

    Attributes:
        t: sim time of contact [s]; position: [m, map]; vertical_speed: [m/s] (<= 0);
        tilt: angle between body z and world z [rad].

    """

    t: float
    position: np.ndarray
    vertical_speed: float
    tilt: float
