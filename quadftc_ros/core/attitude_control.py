"""Attitude loop: the desired-dynamics block of the paper's Fig. 6 (Euler error -> body rates).

Desired first-order dynamics on each Euler angle, eta = (phi, theta, psi):
    eta_dot_c = K (eta_d - eta_pred) + eta_dot_ff,
then the Euler-rate -> body-rate conversion (inverse of Eq 4)
    [p, q, r]_c = W(phi, theta) eta_dot_c.
The loop runs one step ahead of the rate loop (pipelining: odom(k) -> rate_setpoint(k+1)),
so the attitude is predicted over that transport delay, eta_pred = eta + delay * eta_dot,
before the error is formed. When yaw is given up the yaw channel passes the measured yaw
rate through, so that the roll/pitch commands stay right in a spinning vehicle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadftc_ros.core.airframe import Airframe
from quadftc_ros.core.frames import (
    rotation_matrix_from_euler,
    wrap_angle,
)
from quadftc_ros.core.params import SAMPLE_TIME, ParamSpec, config_from_params, param_field
from quadftc_ros.core.types import AttitudeSetpoint, EstimatedState, RateSetpoint, axis_vector

__all__ = ['AttitudeControlConfig', 'AttitudeController']



@dataclass
class AttitudeControlConfig:
    """Gains of the desired-dynamics attitude loop.

    Attributes:
        ts: sample time [s].
        gain: K per Euler angle [1/s] (inverse time constant of the desired dynamics).
        rate_limit: |body-rate command| bound per axis [rad/s].
        delay_steps: transport delay to compensate by prediction [steps] (1 in the graph).
        feedforward: whether the setpoint's Euler-rate feed-forward is added.

    """

    ts: float = param_field(SAMPLE_TIME)
    gain: np.ndarray = param_field(ParamSpec(
        'gain', [6.0, 6.0, 2.5], 'desired-dynamics gain per Euler angle [1/s]', 1e-3, 49.0, 3,
        limit='attitude_gain'))
    rate_limit: np.ndarray = param_field(ParamSpec(
        'rate_limit', [3.5, 3.5, 1.5], 'body-rate command bound [rad/s]', 1e-3, 50.0, 3))
    delay_steps: int = param_field(ParamSpec(
        'delay_steps', 1, 'transport delay compensated by prediction [steps]', 0, 10))
    feedforward: bool = param_field(ParamSpec(
        'feedforward', True, 'add the setpoint Euler-rate feed-forward'))

    @classmethod
    def from_params(cls, values: dict) -> AttitudeControlConfig:
        """From the flat attitude-controller parameters (config/attitude_controller.yaml)."""
        return config_from_params(cls, values)

    from_dict = from_params  # the older name

    def validate(self) -> None:
        """Raise ValueError on a non-positive gain/limit or a negative delay."""
        if not (math.isfinite(self.ts) and self.ts > 0.0):
            raise ValueError('ts must be > 0')
        if np.any(axis_vector(self.gain) <= 0.0) or np.any(axis_vector(self.rate_limit) <= 0.0):
            raise ValueError('gain and rate_limit must be > 0')
        if not 0 <= self.delay_steps <= 10:
            raise ValueError('delay_steps must be in [0, 10]')
        # Discrete stability of the delayed first-order loop: K Ts (1 + delay) well below 1.
        if np.any(axis_vector(self.gain) * self.ts * (1 + self.delay_steps) >= 0.5):
            raise ValueError('gain too high for the sample time and delay')


class AttitudeController:
    """Euler-angle error -> body-rate setpoint (Fig. 6), with thrust passed through."""

    def __init__(self, config: AttitudeControlConfig | None, airframe_nominal: Airframe) -> None:
        """Build from gains (the airframe is not needed by this kinematic loop)."""
        self._af = airframe_nominal
        self.set_config(config or AttitudeControlConfig())
        self.reset()

    def set_config(self, config: AttitudeControlConfig) -> None:
        """New gains from the next ``update`` on (the loop keeps only diagnostics).

        Raises:
            ValueError: an invalid config (nothing changed).

        """
        config.validate()
        # Per-axis gains as floats for the hot path.
        self._gain = axis_vector(config.gain).tolist()
        self._rate_limit = axis_vector(config.rate_limit).tolist()
        self.config = config

    def reset(self) -> None:
        """Stateless apart from diagnostics; kept for the common controller interface."""
        self.last_error = np.zeros(3)

    def update(self, t: float, est: EstimatedState, sp: AttitudeSetpoint) -> RateSetpoint:
        """Estimated attitude and attitude setpoint -> body-rate setpoint [rad/s, FLU].

        Raises:
            ValueError: on non-finite inputs (no state change).

        """
        arrays = []
        for name, arr in (('euler', est.euler), ('euler_rates', est.euler_rates),
                          ('setpoint', sp.euler), ('feed-forward', sp.euler_rates_ff)):
            arr = np.asarray(arr, dtype=float)
            listed = arr.tolist() if arr.shape == (3,) else None
            if listed is None or not all(math.isfinite(v) for v in listed):
                raise ValueError(f'attitude loop: non-finite or malformed {name}: {arr}')
            arrays.append(listed)
        euler, euler_rates, target, ff = arrays
        if not math.isfinite(sp.thrust):
            raise ValueError('attitude loop: non-finite thrust')
        cfg = self.config
        delay = cfg.delay_steps * cfg.ts
        # Per axis in floats, the operations of the vector form in the same order.
        predicted = [euler[i] + delay * euler_rates[i] for i in range(3)]
        error = [target[i] - predicted[i] for i in range(3)]
        error[2] = wrap_angle(error[2])
        gain = self._gain
        if cfg.feedforward:
            command = [gain[i] * error[i] + ff[i] for i in range(3)]
        else:
            command = [gain[i] * error[i] + 0.0 for i in range(3)]
        if not sp.yaw_enabled:
            command[2] = euler_rates[2]
            error[2] = 0.0
        # frames.body_rates_from_euler_rates, written out.
        droll, dpitch, dyaw = command
        sr, cr = math.sin(predicted[0]), math.cos(predicted[0])
        sp_, cp = math.sin(predicted[1]), math.cos(predicted[1])
        rates = [droll - sp_ * dyaw, cr * dpitch + sr * cp * dyaw, -sr * dpitch + cr * cp * dyaw]
        limit = list(self._rate_limit)
        if not sp.yaw_enabled:
            limit[2] = math.inf
        rates = np.array([_clip_as_numpy(rates[i], -limit[i], limit[i]) for i in range(3)])
        self.last_error = np.array(error)
        # The wanted body z direction [map] rides along for the three-rotor law
        # (core/complete_loss.py), which steers the spin axis by it.
        direction = sp.thrust_direction if sp.thrust_direction is not None \
            else rotation_matrix_from_euler(*target)[:, 2]
        return RateSetpoint(t=t + delay, body_rates=rates, thrust=float(sp.thrust),
                            yaw_enabled=sp.yaw_enabled, thrust_direction=direction)


def _clip_as_numpy(value: float, low: float, high: float) -> float:
    """np.clip of one float (its comparisons, so that even the sign of a zero is the same)."""
    value = value if value > low else low
    return value if value < high else high
