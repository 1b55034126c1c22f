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
from dataclasses import dataclass, field

import numpy as np

from quadftc_ros.core.airframe import Airframe
from quadftc_ros.core.frames import (
    body_rates_from_euler_rates,
    rotation_matrix_from_euler,
    wrap_angle,
)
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

    ts: float = 0.01
    gain: np.ndarray = field(default_factory=lambda: np.array([6.0, 6.0, 2.5]))
    rate_limit: np.ndarray = field(default_factory=lambda: np.array([3.5, 3.5, 1.5]))
    delay_steps: int = 1
    feedforward: bool = True

    @classmethod
    def from_dict(cls, raw: dict) -> AttitudeControlConfig:
        """Build from a flat dict of YAML parameter names (config/attitude_controller.yaml)."""
        cfg = cls(ts=float(raw.get('ts', 0.01)),
                  gain=axis_vector(raw.get('gain', [6.0, 6.0, 2.5])),
                  rate_limit=axis_vector(raw.get('rate_limit', [3.5, 3.5, 1.5])),
                  delay_steps=int(raw.get('delay_steps', 1)),
                  feedforward=bool(raw.get('feedforward', True)))
        cfg.validate()
        return cfg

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
        self.config = config or AttitudeControlConfig()
        self.config.validate()
        self._af = airframe_nominal
        self.reset()

    def reset(self) -> None:
        """Stateless apart from diagnostics; kept for the common controller interface."""
        self.last_error = np.zeros(3)

    def update(self, t: float, est: EstimatedState, sp: AttitudeSetpoint) -> RateSetpoint:
        """Estimated attitude and attitude setpoint -> body-rate setpoint [rad/s, FLU].

        Raises:
            ValueError: on non-finite inputs (no state change).

        """
        euler = np.asarray(est.euler, dtype=float)
        euler_rates = np.asarray(est.euler_rates, dtype=float)
        target = np.asarray(sp.euler, dtype=float)
        ff = np.asarray(sp.euler_rates_ff, dtype=float)
        for name, arr in (('euler', euler), ('euler_rates', euler_rates), ('setpoint', target),
                          ('feed-forward', ff)):
            if arr.shape != (3,) or not np.all(np.isfinite(arr)):
                raise ValueError(f'attitude loop: non-finite or malformed {name}: {arr}')
        if not math.isfinite(sp.thrust):
            raise ValueError('attitude loop: non-finite thrust')
        cfg = self.config
        delay = cfg.delay_steps * cfg.ts
        predicted = euler + delay * euler_rates
        error = target - predicted
        error[2] = wrap_angle(float(error[2]))
        command = cfg.gain * error + (ff if cfg.feedforward else 0.0)
        if not sp.yaw_enabled:
            command[2] = euler_rates[2]
            error[2] = 0.0
        rates = body_rates_from_euler_rates(float(predicted[0]), float(predicted[1]), command)
        limit = cfg.rate_limit.copy()
        if not sp.yaw_enabled:
            limit[2] = math.inf
        rates = np.clip(rates, -limit, limit)
        self.last_error = error
        # The wanted body z direction [map] rides along for the three-rotor law
        # (core/complete_loss.py), which steers the spin axis by it.
        direction = sp.thrust_direction if sp.thrust_direction is not None \
            else rotation_matrix_from_euler(*(float(a) for a in target))[:, 2]
        return RateSetpoint(t=t + delay, body_rates=rates, thrust=float(sp.thrust),
                            yaw_enabled=sp.yaw_enabled, thrust_direction=direction)
