"""Sensor models: gyro, accelerometer, AHRS attitude, GNSS position/velocity, altimeter.

Each measurement is truth + constant bias + white Gaussian noise drawn from a seeded
np.random.Generator (one draw of 19 normals per sample, in a fixed order, so a seed gives
the same sequence on every machine). Noise off (``enabled=False``) returns the truth
exactly plus the biases.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from quadftc_ros.core.types import SensorSample

__all__ = ['SensorNoiseConfig', 'SensorModel']


def _zeros3() -> tuple[float, float, float]:
    return (0.0, 0.0, 0.0)


@dataclass
class SensorNoiseConfig:
    """Noise standard deviations and constant biases of every sensor (SI units).

    Defaults are those of a good small-UAV suite sampled at 100 Hz: MEMS gyro 0.003 rad/s
    (0.17 deg/s, far below the FDI's 2 deg/s threshold), accelerometer 0.05 m/s^2, AHRS
    attitude 0.005 rad (0.3 deg), RTK-grade GNSS 0.02 m and 0.02 m/s, altimeter 0.01 m.

    Attributes:
        enabled: False makes every measurement exact (biases still apply).
        gyro_std: [rad/s]; gyro_bias: [rad/s, FLU].
        accel_std: [m/s^2]; accel_bias: [m/s^2, FLU].
        attitude_std: small-angle rotation noise per body axis [rad].
        position_std: horizontal (x, y) GNSS noise [m]; position_bias: [m, map] (x, y, z).
        altitude_std: altimeter noise on z [m].
        velocity_std: GNSS velocity noise [m/s, map].
        rotor_speed_std: ESC telemetry noise [rad/s].

    """

    enabled: bool = True
    gyro_std: float = 0.003
    gyro_bias: tuple[float, float, float] = field(default_factory=_zeros3)
    accel_std: float = 0.05
    accel_bias: tuple[float, float, float] = field(default_factory=_zeros3)
    attitude_std: float = 0.005
    position_std: float = 0.02
    position_bias: tuple[float, float, float] = field(default_factory=_zeros3)
    altitude_std: float = 0.01
    velocity_std: float = 0.02
    rotor_speed_std: float = 0.0

    def validate(self) -> None:
        """Raise ValueError on a negative or non-finite value or a bias of the wrong size."""
        for name in ('gyro_std', 'accel_std', 'attitude_std', 'position_std', 'altitude_std',
                     'velocity_std', 'rotor_speed_std'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'noise {name} must be finite and >= 0, got {value}')
        for name in ('gyro_bias', 'accel_bias', 'position_bias'):
            value = tuple(getattr(self, name))
            if len(value) != 3 or not all(math.isfinite(v) for v in value):
                raise ValueError(f'noise {name} must be 3 finite numbers, got {value}')


class SensorModel:
    """Turns a true state into one :class:`SensorSample` per call."""

    def __init__(self, config: SensorNoiseConfig, rng: np.random.Generator) -> None:
        """Args: config (validated here); rng: the only source of randomness."""
        config.validate()
        self.config = config
        self.rng = rng
        c = config
        self._std = np.array([c.gyro_std] * 3 + [c.accel_std] * 3 + [c.attitude_std] * 3
                             + [c.position_std] * 2 + [c.altitude_std]
                             + [c.velocity_std] * 3 + [c.rotor_speed_std] * 4)
        self._bias = np.array(list(c.gyro_bias) + list(c.accel_bias) + [0.0] * 3
                              + list(c.position_bias) + [0.0] * 7)
        self._bias_list = self._bias.tolist()

    def measure(self, t: float, position: Sequence[float], velocity: Sequence[float],
                quaternion: Sequence[float], body_rates: Sequence[float],
                specific_force: Sequence[float], rotor_speeds: Sequence[float]
                ) -> SensorSample:
        """One sample at sim time t [s].

        Args:
            t: sim time [s].
            position: [m, map].
            velocity: [m/s, map].
            quaternion: [w, x, y, z] body -> map.
            body_rates: [rad/s, FLU].
            specific_force: non-gravitational acceleration (u_z e3 - R^T k v)/m, or the
                ground's reaction [m/s^2, FLU].
            rotor_speeds: [rad/s].

        """
        if self.config.enabled:
            e = (self._bias + self._std * self.rng.standard_normal(19)).tolist()
        else:
            e = self._bias_list
        # Attitude noise: a small body-frame rotation [ex, ey, ez], q_meas = q (x) dq.
        ax, ay, az = 0.5 * e[6], 0.5 * e[7], 0.5 * e[8]
        aw = math.sqrt(max(0.0, 1.0 - ax * ax - ay * ay - az * az))
        qw, qx, qy, qz = quaternion
        # One array for everything, sliced into views (fewer small-array allocations).
        values = np.array([
            body_rates[0] + e[0], body_rates[1] + e[1], body_rates[2] + e[2],
            specific_force[0] + e[3], specific_force[1] + e[4], specific_force[2] + e[5],
            qw * aw - qx * ax - qy * ay - qz * az,
            qw * ax + qx * aw + qy * az - qz * ay,
            qw * ay - qx * az + qy * aw + qz * ax,
            qw * az + qx * ay - qy * ax + qz * aw,
            position[0] + e[9], position[1] + e[10], position[2] + e[11],
            velocity[0] + e[12], velocity[1] + e[13], velocity[2] + e[14],
            max(0.0, rotor_speeds[0] + e[15]), max(0.0, rotor_speeds[1] + e[16]),
            max(0.0, rotor_speeds[2] + e[17]), max(0.0, rotor_speeds[3] + e[18]),
        ], dtype=float)
        return SensorSample(t=t, gyro=values[0:3], accel=values[3:6], attitude=values[6:10],
                            position=values[10:13], velocity=values[13:16],
                            rotor_speeds=values[16:20])
