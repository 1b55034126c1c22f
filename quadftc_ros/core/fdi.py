"""Fault detection and identification of a rotor thrust loss (paper Sec 4.5, Eqs 48-49).

The paper's detector compares the one-sample jumps of the EKF's roll and pitch rates,
dp = p(k) - p(k-1) and dq likewise, against the change of the controller's own commands
one step earlier: a rate jump the controller did not command is a fault, and its sign
says which motor (isolation), its size how much thrust was lost (Eqs 48-49).

This module keeps that structure and makes it hold beyond hover:

* Model-based residual. Instead of requiring the command change to be small, the detector
  predicts the rate change the commands explain and tests the difference::

      r(k) = [omega(k) - omega(k-1)] - Ts I^-1 [tau_act(k-1..k) - omega x I omega]

  where tau_act is the torque (Eq 7) of the commanded wrench (``previous_wrench``,
  wrench(k-1)) mixed by Eq 8 into rotor speeds and seen through the first-order motor lag
  of Eq 5 (nominal w0), averaged exactly over the step. Manoeuvres, setpoint steps and
  yaw-rate tracking change omega as commanded and leave r near zero; a propeller fault
  leaves r = -Ts l dT_i / I on the faulty motor's axis. A command-change term widens the
  threshold in proportion to how much the lag model is relied on (``command_change_gain``).
* Isolation (project FLU convention, core/rotors.py): r_q > +q_thr -> motor 1 (front),
  r_p < -p_thr -> motor 2 (left), r_q < -q_thr -> motor 3 (rear), r_p > +p_thr -> motor 4
  (right). The paper's Table 2 signs are the opposite (its body axes differ).
* Magnitude (Eqs 48-49 with the actual thrust): f = I |r| / (l T_i Ts), T_i the faulty
  motor's thrust (lagged Eq 8 of the commanded wrench, W/4 at hover), the largest over the
  first ``magnitude_samples`` samples after detection (before any reconfiguration that the
  published estimate triggers can show in the rates; the largest because a fault starting
  inside a step shows only part of its jump in the first sample), then latched.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from quadftc_ros.core.airframe import Airframe, load_node_parameters
from quadftc_ros.core.motors import lag_mean_square
from quadftc_ros.core.rotors import thrusts_from_wrench, wrench_from_thrusts
from quadftc_ros.core.types import EstimatedState, FaultEstimate, Wrench

__all__ = ['FdiConfig', 'FaultDetector', 'load_fdi_config', 'ISOLATION']

#: (axis index 0 = p / 1 = q, sign of the residual) that isolates motors 1..4 (FLU frame).
ISOLATION = ((1, +1.0), (0, -1.0), (1, -1.0), (0, +1.0))


@dataclass(frozen=True)
class FdiConfig:
    """Thresholds and identification settings (config/fdi.yaml, docs/fdi.md).

    Attributes:
        period: nominal step Ts [s]; a sample whose dt differs by more than 50 % from it
            restarts the residual (no detection across a gap).
        p_threshold: roll-rate residual threshold [rad/s per sample] (paper: 2 deg/s).
        q_threshold: pitch-rate residual threshold [rad/s per sample] (paper: 2 deg/s).
        command_change_gain: threshold widening per unit of commanded rate change
            |Ts I^-1 (tau_cmd(k-1) - tau_cmd(k-2))| [-] (the paper's "du small" guard, made
            proportional instead of a hard gate).
        magnitude_samples: residual samples after detection whose largest loss estimate is
            kept (>= 1).
        min_thrust: smallest motor thrust used in Eqs 48-49 [N] (avoids dividing by ~0).
        settle_samples: residual samples after a reset before detection is armed (the EKF
            and the controllers restart after a sim reset, and their transients are not
            faults).

    """

    period: float = 0.01
    p_threshold: float = math.radians(2.0)
    q_threshold: float = math.radians(2.0)
    command_change_gain: float = 0.1
    magnitude_samples: int = 2
    min_thrust: float = 0.5
    settle_samples: int = 20

    def __post_init__(self) -> None:
        for item in fields(self):
            value = getattr(self, item.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f'FdiConfig.{item.name} must be a finite number, got {value!r}')
        if self.period <= 0 or self.p_threshold <= 0 or self.q_threshold <= 0:
            raise ValueError('FdiConfig period and thresholds must be > 0')
        if self.command_change_gain < 0 or self.min_thrust <= 0:
            raise ValueError('FdiConfig command_change_gain must be >= 0, min_thrust > 0')
        if int(self.magnitude_samples) != self.magnitude_samples or self.magnitude_samples < 1:
            raise ValueError('FdiConfig magnitude_samples must be an integer >= 1')
        if int(self.settle_samples) != self.settle_samples or self.settle_samples < 0:
            raise ValueError('FdiConfig settle_samples must be an integer >= 0')

    @classmethod
    def from_node_parameters(cls, params: dict) -> FdiConfig:
        """From the fdi node's parameters (config/fdi.yaml).

        ``ts`` is the period, the thresholds are in deg/s, and the node's own keys (topics,
        timeouts) are ignored.
        """
        names = {item.name for item in fields(cls)}
        values = {k: v for k, v in params.items()
                  if k in names or k.endswith('_threshold_dps')}
        if 'ts' in params:
            values['period'] = params['ts']
        return cls.from_dict(values)

    @classmethod
    def from_dict(cls, raw: dict) -> FdiConfig:
        """Build from a mapping; thresholds may be given in deg/s as ``*_threshold_dps``."""
        values = {}
        names = {item.name for item in fields(cls)}
        for key, value in raw.items():
            if key.endswith('_threshold_dps'):
                values[key.replace('_dps', '')] = math.radians(float(value))
            elif key in names:
                integer = key in ('magnitude_samples', 'settle_samples')
                values[key] = int(value) if integer else float(value)
            else:
                raise ValueError(f'unknown FdiConfig key {key!r}')
        return cls(**values)


def load_fdi_config(path: str | Path | None = None) -> FdiConfig:
    """FdiConfig from the ``/fdi: ros__parameters:`` section of config/fdi.yaml (or ``path``)."""
    return FdiConfig.from_node_parameters(load_node_parameters('fdi', path))


class FaultDetector:
    """One-sample rate-jump detector with a model-based residual (paper Sec 4.5).

    Call :meth:`update` once per step with the EKF's estimate of step k and the wrench the
    rate controller commanded at step k-1 (docs/architecture.md pipelining).

    Args:
        config: thresholds and identification settings.
        airframe: the NOMINAL airframe (inertia, arm length, motor bandwidth).

    """

    def __init__(self, config: FdiConfig, airframe: Airframe) -> None:
        self._config = config
        self._airframe = airframe
        self._inertia = np.array(airframe.inertia, dtype=float)
        self.reset()

    @property
    def config(self) -> FdiConfig:
        """Settings in use."""
        return self._config

    def set_config(self, config: FdiConfig) -> None:
        """Swap thresholds and settings without forgetting history or detections."""
        self._config = config

    @property
    def last_residual(self) -> np.ndarray:
        """Residual r(k) of the last update [rad/s per sample, body FLU] (NaN if none)."""
        return self._residual.copy()

    def reset(self) -> None:
        """New episode: forget the history and every detection."""
        self._prev_t: float | None = None
        self._prev_rates: np.ndarray | None = None
        self._prev_cmd_torque: np.ndarray | None = None
        self._speed_act: np.ndarray | None = None
        self._residual = np.full(3, np.nan)
        self._threshold = np.array([self._config.p_threshold, self._config.q_threshold])
        self._tested = 0  # residual samples since reset
        self.clear()

    def clear(self) -> None:
        """Un-latch every detection (the residual history is kept)."""
        self._effectiveness = np.ones(4)
        self._detected = np.zeros(4, dtype=bool)
        self._detected_at = np.full(4, np.nan)
        self._samples: list[list[float]] = [[] for _ in range(4)]

    def _estimate(self, t: float) -> FaultEstimate:
        return FaultEstimate(t=t, effectiveness=self._effectiveness.copy(),
                             detected=self._detected.copy(),
                             detected_at=self._detected_at.copy())

    def _command_speeds(self, wrench: Wrench) -> np.ndarray:
        """Eq 8 of the commanded wrench as rotor speeds [rad/s], inside the motor limits."""
        af = self._airframe
        thrusts = thrusts_from_wrench(af, [wrench.thrust, *wrench.torque])
        speeds = np.sqrt(np.maximum(thrusts, 0.0) / af.thrust_coefficient)
        return np.clip(speeds, af.motor_speed_min, af.motor_speed_max)

    def _lagged_thrusts(self, wrench: Wrench, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Motor thrusts over the last step from wrench(k-1) through the lag (Eqs 5-6, 8).

        Each rotor speed follows Omega(s) = c + (Omega_0 - c) exp(-w0 s) towards the speed c
        that Eq 8 asks for; the exact mean of b Omega^2 over the step is returned with the
        speeds at its end: (mean thrusts [N], speeds at k [rad/s]).
        """
        target = self._command_speeds(wrench)
        if self._speed_act is None:
            self._speed_act = target.copy()
        bandwidth = self._airframe.motor_bandwidth
        gap = self._speed_act - target
        mean = self._airframe.thrust_coefficient * lag_mean_square(target, gap, dt, bandwidth)
        return mean, target + gap * math.exp(-bandwidth * dt)

    def update(self, est: EstimatedState, previous_wrench: Wrench | None) -> FaultEstimate:
        """One detection step at est.t [s].

        Args:
            est: the EKF's estimate of step k (body rates [rad/s, FLU]).
            previous_wrench: the wrench commanded at step k-1, or None if none yet.

        Returns:
            The (latched) fault estimate at est.t.

        Raises:
            ValueError: non-finite or non-increasing time (state unchanged).

        """
        t = float(est.t)
        if not math.isfinite(t):
            raise ValueError(f'estimate time must be finite, got {t}')
        if self._prev_t is not None and t <= self._prev_t:
            raise ValueError(f'stale estimate: t = {t} s is not after {self._prev_t} s')
        rates = np.asarray(est.body_rates, dtype=float)
        usable = est.valid and rates.shape == (3,) and bool(np.all(np.isfinite(rates)))
        wrench_ok = previous_wrench is not None and math.isfinite(previous_wrench.thrust) \
            and bool(np.all(np.isfinite(previous_wrench.torque)))
        dt = t - self._prev_t if self._prev_t is not None else math.nan
        in_step = math.isfinite(dt) and abs(dt - self._config.period) <= 0.5 * self._config.period
        self._residual = np.full(3, np.nan)
        if usable and wrench_ok and in_step and self._prev_rates is not None:
            self._detect(t, dt, rates, previous_wrench)
        elif wrench_ok:
            self._advance_lag(previous_wrench, dt)
        self._prev_t = t
        self._prev_rates = rates.copy() if usable else None
        return self._estimate(t)

    def _advance_lag(self, wrench: Wrench, dt: float) -> None:
        """Keep the motor-lag state current on a sample that cannot be tested."""
        if math.isfinite(dt) and dt > 0.0:
            _, end = self._lagged_thrusts(wrench, dt)
        else:  # first wrench ever: take the motors as settled on it
            end = self._command_speeds(wrench)
        self._speed_act = end
        self._prev_cmd_torque = np.asarray(wrench.torque, dtype=float).copy()

    def _detect(self, t: float, dt: float, rates: np.ndarray, wrench: Wrench) -> None:
        """Residual, isolation and magnitude for one sample."""
        cfg = self._config
        inertia = self._inertia
        mean_thrusts, end_speeds = self._lagged_thrusts(wrench, dt)
        torque = wrench_from_thrusts(self._airframe, mean_thrusts)[1:]
        omega = self._prev_rates
        predicted = dt * (torque - np.cross(omega, inertia * omega)) / inertia
        residual = (rates - omega) - predicted
        self._residual = residual
        cmd_torque = np.asarray(wrench.torque, dtype=float)
        change = np.zeros(3) if self._prev_cmd_torque is None else \
            np.abs(dt * (cmd_torque - self._prev_cmd_torque) / inertia)
        threshold = np.array([cfg.p_threshold, cfg.q_threshold]) + \
            cfg.command_change_gain * change[:2]
        self._threshold = threshold
        self._speed_act = end_speeds
        self._prev_cmd_torque = cmd_torque.copy()
        # Refine magnitudes of fresh detections (the first magnitude_samples samples).
        for motor in range(4):
            samples = self._samples[motor]
            if self._detected[motor] and len(samples) < cfg.magnitude_samples:
                samples.append(self._loss_from_residual(motor, residual, mean_thrusts))
                # The largest, not the mean: a fault that starts inside a step shows only
                # part of its jump in the first sample, the next one carries all of it.
                self._effectiveness[motor] = 1.0 - float(np.clip(max(samples), 0.0, 1.0))
        self._tested += 1
        if np.any(self._detected) or self._tested <= cfg.settle_samples:
            return  # latched (one faulty motor at a time, until clear()) or still settling
        # Isolation: the residual component beyond its threshold, largest first.
        scores = np.zeros(4)
        for motor, (axis, sign) in enumerate(ISOLATION):
            scores[motor] = sign * residual[axis] / threshold[axis]
        motor = int(np.argmax(scores))
        if scores[motor] > 1.0:
            self._detected[motor] = True
            self._detected_at[motor] = t
            loss = self._loss_from_residual(motor, residual, mean_thrusts)
            self._samples[motor] = [loss]
            self._effectiveness[motor] = 1.0 - float(np.clip(loss, 0.0, 1.0))

    def _loss_from_residual(self, motor: int, residual: np.ndarray,
                            thrusts: np.ndarray) -> float:
        """Eqs 48-49 with the motor's actual thrust: f = I |r| / (l T_i Ts) [-]."""
        axis, sign = ISOLATION[motor]
        thrust = max(float(thrusts[motor]), self._config.min_thrust)
        lever = self._airframe.arm_length
        return float(self._inertia[axis] * max(sign * residual[axis], 0.0)
                     / (lever * thrust * self._config.period))
