"""Conventional PID body-rate loop: the paper's Fig. 11 baseline (PX4-style, no inversion).

U_j = I_j [Kp e_j + Ki sum(e_j) Ts + Kd (d e_j / dt)], e = r - x, per axis, with the
derivative on the measurement (no kick on setpoint steps), a first-order derivative filter
and a clamped integrator (anti-windup: integration stops while the output saturates in the
direction of the error). Scaling by the nominal inertia makes the gains accelerations
[1/s], comparable with the NDI loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadftc_ros.core.airframe import Airframe
from quadftc_ros.core.params import SAMPLE_TIME, ParamSpec, config_from_params, param_field
from quadftc_ros.core.rate_control import TORQUE_LIMIT, YAW_DAMPING
from quadftc_ros.core.types import RateSetpoint, Wrench, axis_vector, is_positive

__all__ = ['PidRateConfig', 'PidRateController']



@dataclass
class PidRateConfig:
    """PID rate-loop gains per axis (roll, pitch, yaw).

    Attributes:
        ts: sample time [s].
        kp: proportional gain [1/s]; ki: integral gain [1/s^2]; kd: derivative gain [-].
        integrator_limit: |integral of error| bound [rad].
        derivative_cutoff_hz: derivative low-pass cutoff [Hz].
        torque_limit: |U| bound [N m].
        yaw_damping_time_constant: spin damping when yaw is given up [s].

    """

    ts: float = param_field(SAMPLE_TIME)
    kp: np.ndarray = param_field(ParamSpec('pid_kp', [12.0, 12.0, 6.0],
                                           'PID proportional gain [1/s]', 0.0, 1e3, 3))
    ki: np.ndarray = param_field(ParamSpec('pid_ki', [20.0, 20.0, 5.0],
                                           'PID integral gain [1/s^2]', 0.0, 1e4, 3))
    kd: np.ndarray = param_field(ParamSpec('pid_kd', [0.1, 0.1, 0.0],
                                           'PID derivative gain [-]', 0.0, 10.0, 3))
    integrator_limit: np.ndarray = param_field(ParamSpec(
        'pid_integrator_limit', [0.5, 0.5, 0.5], 'PID integrator bound [rad]', 1e-6, 10.0, 3))
    derivative_cutoff_hz: float = param_field(ParamSpec(
        'pid_derivative_cutoff_hz', 20.0, 'PID derivative filter cutoff [Hz]', 0.1, 1e3))
    torque_limit: np.ndarray = param_field(TORQUE_LIMIT)
    yaw_damping_time_constant: float = param_field(YAW_DAMPING)

    @classmethod
    def from_params(cls, values: dict) -> PidRateConfig:
        """From the flat rate-controller parameters (config/rate_controller.yaml), checked."""
        return config_from_params(cls, values)

    from_dict = from_params  # the older name

    def validate(self) -> None:
        """Raise ValueError on a negative gain or a non-positive limit."""
        if not (math.isfinite(self.ts) and self.ts > 0.0):
            raise ValueError('ts must be > 0')
        for name in ('kp', 'ki', 'kd'):
            if np.any(axis_vector(getattr(self, name)) < 0.0):
                raise ValueError(f'{name} must be >= 0')
        if np.any(axis_vector(self.integrator_limit) <= 0.0) or \
                np.any(axis_vector(self.torque_limit) <= 0):
            raise ValueError('limits must be > 0')
        if not (is_positive(self.derivative_cutoff_hz)
                and is_positive(self.yaw_damping_time_constant)):
            raise ValueError('derivative_cutoff_hz and yaw_damping_time_constant must be > 0')


class PidRateController:
    """PID rate loop with the same interface as AdaptiveNdiRateController."""

    def __init__(self, config: PidRateConfig | None, airframe_nominal: Airframe) -> None:
        """Build from gains and the nominal airframe (inertia scales the output)."""
        self._inertia = np.asarray(airframe_nominal.inertia, dtype=float)
        self.config = None
        self.set_config(config or PidRateConfig())
        self.reset()

    def set_config(self, config: PidRateConfig) -> None:
        """New gains from the next ``update`` on; integrator and filter state kept.

        Raises:
            ValueError: an invalid config, or another ts (nothing changed).

        """
        config.validate()
        if self.config is not None and config.ts != self.config.ts:
            raise ValueError(f'ts is fixed at {self.config.ts} s (the loop is per sample)')
        tau_d = 1.0 / (2.0 * math.pi * config.derivative_cutoff_hz)
        self._alpha_d = config.ts / (tau_d + config.ts)
        self.config = config

    def reset(self) -> None:
        """Zero the integrator and derivative filter."""
        self._integral = np.zeros(3)
        self._x_prev: np.ndarray | None = None
        self._d_filt = np.zeros(3)

    @property
    def integral(self) -> np.ndarray:
        """Integrated rate error [rad] per axis."""
        return self._integral.copy()

    def notify_applied(self, torque) -> None:
        """Accepted for interface compatibility (the clamp handles saturation)."""

    def update(self, t: float, body_rates, sp: RateSetpoint) -> Wrench:
        """One sample: rates [rad/s, FLU] and setpoint -> torque [N m] and thrust [N]."""
        x = np.asarray(body_rates, dtype=float)
        r = np.asarray(sp.body_rates, dtype=float)
        if x.shape != (3,) or r.shape != (3,) or not np.all(np.isfinite(x)) \
                or not np.all(np.isfinite(r)) or not math.isfinite(sp.thrust):
            raise ValueError(f'rate loop needs finite rates and setpoint, got {x}, {r}')
        cfg = self.config
        err = r - x
        rate_d = np.zeros(3) if self._x_prev is None else (x - self._x_prev) / cfg.ts
        d_filt = self._d_filt + self._alpha_d * (rate_d - self._d_filt)
        accel = cfg.kp * err + cfg.ki * self._integral - cfg.kd * d_filt
        torque = self._inertia * accel
        limited = np.clip(torque, -cfg.torque_limit, cfg.torque_limit)
        # Conditional integration: do not integrate further into a saturated output.
        pushing = (np.abs(limited - torque) > 1e-12) & (np.sign(err) == np.sign(torque))
        integral = np.where(pushing, self._integral, self._integral + err * cfg.ts)
        integral = np.clip(integral, -cfg.integrator_limit, cfg.integrator_limit)
        if not sp.yaw_enabled:
            limited[2] = -self._inertia[2] * x[2] / cfg.yaw_damping_time_constant
            integral[2] = 0.0
        self._integral = integral
        self._d_filt = d_filt
        self._x_prev = x.copy()
        return Wrench(t=t, thrust=float(sp.thrust), torque=limited)
