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
* Input continuity (docs/fdi.md, "Timing faults"). A residual is tested only when the
  estimate is the step right after the previous one and the wrench is the one commanded the
  step before it. Anything else (a missing, late, duplicated or mispaired sample: its rate
  change does not span one step of that wrench) is skipped: no detection and no
  identification from it, counted in ``timing_skips`` with the reason in ``last_timing``.
  With stamps (``step``, ``wrench_step``) the step indices decide; without, the step gap is
  read from dt (within half a period of Ts). The residual history restarts from the skipped
  sample. With stamps the motor-lag model also runs on every wrench at its own step: the
  steps whose wrench never came are filled from their neighbours, and the speed uncertainty
  this leaves (and, with ``hold_steps``, that of a command the motors may not have received
  yet) widens the threshold until the lag has forgotten it. The step the estimator lost (a
  2-step gap that brings wrench(k-2)) is tested over both steps on the held command; a
  residual that exceeds a threshold widened so by less than the widening waits for the next
  tested sample to confirm it.
* Measured rotor speeds (``add_rotor_speeds``, the ESC telemetry of /sim/motor_speeds).
  Between two measured speeds one step apart the motor lag is exact whatever the command
  was, so the residual over the steps since the last sample needs no wrench: with stamps it
  is used whenever the speeds of those steps are in and the commands may not be what the
  motors flew (``hold_steps`` > 0, a hole, a mispairing, a gap of up to 3 steps). A loss
  scales the thrust, not the speed, so the healthy thrust model of the measured speeds
  leaves it whole in the residual. Lockstep with clean pairs stays on the commands.
* Reconfigured motors. The wrench is what the fault-aware mixer delivered with the
  effectiveness the detector published the step before it (Eq 47), so the lag model takes
  the speeds from both: after ``clear()`` a loss still present shows in full at once.

Size: over ~500 lines: one detector whose model-based jump, lag model, isolation and
latching all read the same per-step state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from quadftc_ros.core.airframe import Airframe
from quadftc_ros.core.motors import lag_mean_square
from quadftc_ros.core.param_files import load_node_parameters
from quadftc_ros.core.rotors import (
    allocation_matrix,
    thrusts_from_wrench,
    wrench_from_thrusts,
)
from quadftc_ros.core.types import EstimatedState, FaultEstimate, Wrench

__all__ = ['FdiConfig', 'FaultDetector', 'load_fdi_config', 'ISOLATION']

#: Outputs whose effectiveness is kept (the rate loop mixes with one a few steps old).
_PUBLISHED_KEPT = 16

#: Measured rotor-speed samples kept, by step (a few more than any gap that is tested).
_SPEEDS_KEPT = 32
#: Longest odom gap [steps] tested on measured rotor speeds (the transport model delays by
#: up to 3 steps; longer gaps are skipped as before).
_MEASURED_GAP_MAX = 3
#: Standard deviations of the measured-speed residual's noise added to its threshold.
_SPEED_NOISE_SIGMAS = 5.0

#: (axis index 0 = p / 1 = q, sign of the residual) that isolates motors 1..4 (FLU frame).
ISOLATION = ((1, +1.0), (0, -1.0), (1, -1.0), (0, +1.0))


@dataclass(frozen=True)
class FdiConfig:
    """Thresholds and identification settings (config/fdi.yaml, docs/fdi.md).

    Attributes:
        period: nominal step Ts [s]. Without step stamps, a sample whose dt differs by more
            than 50 % from it is a gap (the continuity rule of ``FaultDetector.update``
            with the step gap read from dt): skipped, and the residual restarts.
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
        hold_steps: how many steps old the command the motors run on may be [-] (>= 0): 0
            when every command is applied at its step (lockstep); in realtime mode the
            simulator flies on with its newest command when the one of a step is lost or
            late, so the motors may still run on one of the last ``hold_steps`` commands.
            The speed uncertainty this leaves in the lag model widens the threshold
            (docs/fdi.md, "Timing faults").
        speed_noise_std: noise of the measured rotor speeds (ESC telemetry,
            :meth:`FaultDetector.add_rotor_speeds`) [rad/s] (>= 0; the simulator's
            ``SensorNoiseConfig.rotor_speed_std``, 0 by default). Its effect on the
            measured-speed residual widens that residual's threshold by
            ``_SPEED_NOISE_SIGMAS`` of its standard deviation (docs/fdi.md, "Measured rotor
            speeds").
        disturbance_samples: N_d, time constant [samples] of the running mean of the
            roll/pitch residual (the slow disturbance: wind, model error) that is
            subtracted before the test once a disturbance is there (its k sigma at least
            half the base threshold; docs/fdi.md, "In wind"); 0 = off.
        disturbance_sigma_samples: N_s, time constant [samples] of the running variance
            of the compensated residual.
        disturbance_sigmas: k, the threshold is then at least k times that running
            standard deviation (in still air k sigma is far below the 2 deg/s and none of
            this engages: the detector is the still-air one to the bit).

    """

    period: float = 0.01
    p_threshold: float = math.radians(2.0)
    q_threshold: float = math.radians(2.0)
    command_change_gain: float = 0.1
    magnitude_samples: int = 2
    min_thrust: float = 0.5
    settle_samples: int = 20
    hold_steps: int = 0
    speed_noise_std: float = 0.0
    disturbance_samples: int = 3
    disturbance_sigma_samples: int = 100
    disturbance_sigmas: float = 7.0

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
        if int(self.hold_steps) != self.hold_steps or self.hold_steps < 0:
            raise ValueError('FdiConfig hold_steps must be an integer >= 0')
        if self.speed_noise_std < 0:
            raise ValueError('FdiConfig speed_noise_std must be >= 0')
        for name in ('disturbance_samples', 'disturbance_sigma_samples'):
            value = getattr(self, name)
            if int(value) != value or value < 0:
                raise ValueError(f'FdiConfig {name} must be an integer >= 0')
        if self.disturbance_sigma_samples < 1 or self.disturbance_sigmas < 0:
            raise ValueError('FdiConfig disturbance_sigma_samples must be >= 1, '
                             'disturbance_sigmas >= 0')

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
                integer = key in ('magnitude_samples', 'settle_samples', 'hold_steps',
                                  'disturbance_samples', 'disturbance_sigma_samples')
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
    rate controller commanded at step k-1 (docs/architecture.md pipelining). Pass the step
    indices of both stamps (``step``, ``wrench_step``) where they are known (the node): a
    sample that breaks the pairing is then skipped instead of tested (module docstring).

    Args:
        config: thresholds and identification settings.
        airframe: the NOMINAL airframe (inertia, arm length, motor bandwidth).

    """

    def __init__(self, config: FdiConfig, airframe: Airframe) -> None:
        self._config = config
        self._airframe = airframe
        self._inertia = np.array(airframe.inertia, dtype=float)
        self._allocation = allocation_matrix(airframe)
        self._detected = np.zeros(4, dtype=bool)
        self.reset()

    @property
    def config(self) -> FdiConfig:
        """Settings in use."""
        return self._config

    def set_config(self, config: FdiConfig) -> None:
        """Swap thresholds and settings without forgetting history or detections."""
        self._config = config

    @property
    def timing_skips(self) -> int:
        """Samples skipped since the last reset because they broke input continuity."""
        return self._timing_skips

    @property
    def held_tests(self) -> int:
        """Gap samples tested over two steps on a held command since the last reset.

        odom(k-1) and wrench(k-1) both missing, wrench(k-2) in: the step the estimator
        lost (the rate loop had nothing to compute on, so the motors held command k-2).
        """
        return self._held_tests

    @property
    def measured_tests(self) -> int:
        """Samples tested on the measured rotor speeds since the last reset.

        With stamps, when the speeds of every step of the sample's interval are in
        (:meth:`add_rotor_speeds`) and the commands cannot be trusted to be what the motors
        flew (``hold_steps`` > 0, or the sample breaks the wrench pairing or is a gap).
        """
        return self._measured_tests

    @property
    def last_timing(self) -> str:
        """Why the last sample was skipped, '' when it was usable.

        One of 'gap N steps', 'duplicate step', 'late: N steps behind', 'wrench k-N for
        odom k' (or k, k+N), 'no wrench for odom k'.
        """
        return self._last_timing

    @property
    def last_threshold(self) -> np.ndarray:
        """Roll and pitch thresholds of the last tested sample [rad/s per sample]."""
        return self._threshold.copy()

    @property
    def last_test_ratio(self) -> float:
        """Max |tested roll/pitch residual| / threshold of the last judged sample [-].

        The residual as tested (less the learnt disturbance once engaged); > 1 on a
        detection, NaN before the detector is armed.
        """
        return self._test_ratio

    @property
    def disturbance_bias(self) -> np.ndarray:
        """The learnt slow roll/pitch residual [rad/s per sample].

        Zero with ``disturbance_samples`` 0; frozen while a detection is latched; used
        only while the disturbance model is engaged (docs/fdi.md, "In wind").
        """
        return self._bias.copy()

    @property
    def last_residual(self) -> np.ndarray:
        """Residual r(k) of the last update [rad/s per sample, body FLU] (NaN if none)."""
        return self._residual.copy()

    def reset(self) -> None:
        """New episode: forget the history and every detection."""
        self._prev_t: float | None = None
        self._prev_step: int | None = None
        self._prev_rates: np.ndarray | None = None
        self._prev_cmd_torque: np.ndarray | None = None
        self._speed_act: np.ndarray | None = None
        # Stamped inputs (and hold_steps): the step the lag state is at (its start), the
        # speeds it ran towards last, and a bound on the roll and pitch torques [N m] that
        # the error of its rotor speeds can make (after a hole, or a possibly held command).
        self._lag_step: int | None = None
        self._lag_target: np.ndarray | None = None
        self._torque_unc: np.ndarray | None = None
        self._recent: list[np.ndarray] = []  # last command targets (hold_steps > 0)
        self._change: np.ndarray | None = None  # largest recent step change of them
        self._residual = np.full(3, np.nan)
        self._threshold = np.array([self._config.p_threshold, self._config.q_threshold])
        self._tested = 0  # residual samples since reset
        # The slow part of the roll/pitch residual (running mean) and the running variance
        # of what is left [rad/s, rad^2/s^2]: the disturbance model of "In wind".
        self._bias = np.zeros(2)
        self._variance = np.zeros(2)
        self._engage_variance = (0.0, 0.0)  # per axis p, q
        self._bias_samples = 0
        self._test_ratio = math.nan
        self._timing_skips = 0
        self._held_tests = 0
        self._measured_tests = 0
        # Measured rotor speeds [rad/s] by step (add_rotor_speeds), and whether the commanded
        # path may judge the sample being processed (not when it is tested on those).
        self._speeds: dict[int, np.ndarray] = {}
        self._judging = True
        self._last_timing = ''
        # The effectiveness of every output, keyed by its step (stamps) or its output count
        # (no stamps): the rate loop mixes wrench(j) with the status of step j - 1 (Eq 47),
        # so the speeds it commanded follow from the wrench and that effectiveness.
        self._published: dict[int, np.ndarray] = {}
        self._outputs = 0
        self._mix_eff: np.ndarray | None = None  # of the wrench being processed
        self.clear()

    def add_rotor_speeds(self, step: int, speeds) -> None:
        """File the measured rotor speeds of step k (ESC telemetry, /sim/motor_speeds).

        The speeds at the sample time of step ``step`` [rad/s, motors 1..4]. With those of
        every step of a sample's interval the residual needs no command at all (docs/fdi.md,
        "Measured rotor speeds"): a lost, late or held command costs no sample. Call it for
        every message, including steps whose odometry never comes; a repeat of a step
        replaces it. Only stamped updates (``update(..., step=k)``) use them.

        Raises:
            ValueError: a step that is not a whole number, or speeds that are not 4 finite
                numbers >= 0 (nothing is filed).

        """
        step = _step_index(step, 'step')
        values = np.array(speeds, dtype=float).reshape(-1)
        if values.shape != (4,) or not bool(np.all(np.isfinite(values))) \
                or bool(np.any(values < 0.0)):
            raise ValueError(f'rotor speeds must be 4 finite numbers >= 0, got {speeds!r}')
        kept = self._speeds
        kept[step] = values
        if len(kept) > _SPEEDS_KEPT:
            # Drop the one farthest from the newest odometry step (a stray stamp first).
            ref = self._prev_step if self._prev_step is not None else max(kept)
            del kept[max(kept, key=lambda k: (abs(k - ref), -k))]

    def clear(self) -> FaultEstimate | None:
        """Un-latch every detection (the residual history is kept).

        Returns:
            What was latched (at the last sample's time), or None if nothing was. A fault
            still present is found again at the next tested sample, at its size: the lag
            model knows the motors run on the reconfigured mix (docs/fdi.md).

        """
        cleared = None
        if bool(np.any(self._detected)):
            t = self._prev_t if self._prev_t is not None else math.nan
            cleared = self._estimate(t)
        self._effectiveness = np.ones(4)
        self._detected = np.zeros(4, dtype=bool)
        self._detected_at = np.full(4, np.nan)
        self._samples: list[list[float]] = [[] for _ in range(4)]
        # (motor, loss) of a residual beyond a threshold that rests on unseen-command
        # bounds, waiting for the next tested sample to confirm it (:meth:`_judge`).
        self._candidate: tuple[int, float] | None = None
        return cleared

    def _estimate(self, t: float, key: int | None = None) -> FaultEstimate:
        """The output at t; ``key`` (step or output count) records its effectiveness."""
        if key is not None and key not in self._published:
            self._published[key] = self._effectiveness.copy()
            if len(self._published) > _PUBLISHED_KEPT:
                del self._published[min(self._published)]
        return FaultEstimate(t=t, effectiveness=self._effectiveness.copy(),
                             detected=self._detected.copy(),
                             detected_at=self._detected_at.copy())

    def _command_speeds(self, wrench: Wrench) -> np.ndarray:
        """Eq 8 of the commanded wrench as rotor speeds [rad/s], inside the motor limits.

        The wrench is what the fault-aware mixer delivers, Eq 7 of the effective thrusts
        E_i = e_i b Omega_i^2 (core/mixer.py). With the effectiveness e it mixed with
        (``_mix_eff``: the status published the step before the wrench) below one, the
        speeds it commanded are sqrt(E_i / (e_i b)) (Eq 47); a motor it treats as lost has
        E_i = 0 and runs at the minimum speed. Without that the lag model would take the
        reconfigured motors for nominal ones (docs/fdi.md, "After /fdi/clear").
        """
        af = self._airframe
        thrusts = thrusts_from_wrench(af, [wrench.thrust, *wrench.torque])
        eff = self._mix_eff
        if eff is not None and bool(np.any(eff < 1.0)):
            thrusts = np.divide(thrusts, eff, out=np.zeros(4), where=eff > 0.0)
        speeds = np.sqrt(np.maximum(thrusts, 0.0) / af.thrust_coefficient)
        return np.clip(speeds, af.motor_speed_min, af.motor_speed_max)

    def _lagged_thrusts(self, wrench: Wrench, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Motor thrusts over the last step from wrench(k-1) through the lag (Eqs 5-6, 8).

        Each rotor speed follows Omega(s) = c + (Omega_0 - c) exp(-w0 s) towards the speed c
        that Eq 8 asks for; the exact mean of b Omega^2 over the step is returned with the
        speeds at its end: (mean thrusts [N], speeds at k [rad/s]).
        """
        target = self._command_speeds(wrench)
        self._lag_target = target
        if self._speed_act is None:
            self._speed_act = target.copy()
        bandwidth = self._airframe.motor_bandwidth
        gap = self._speed_act - target
        mean = self._airframe.thrust_coefficient * lag_mean_square(target, gap, dt, bandwidth)
        return mean, target + gap * math.exp(-bandwidth * dt)

    def update(self, est: EstimatedState, previous_wrench: Wrench | None, *,
               step: int | None = None, wrench_step: int | None = None) -> FaultEstimate:
        """One detection step at est.t [s].

        Continuity rule: the residual is tested only if est is the step right after the
        previous sample and previous_wrench is the wrench of the step before est. With
        ``step`` the step gap is ``step`` minus the previous sample's step; without, it is
        read from dt (|dt - Ts| <= Ts / 2). With ``wrench_step`` it must be ``step - 1``. A
        sample that breaks the rule is skipped (counted in :attr:`timing_skips`, reason in
        :attr:`last_timing`); one that is not newer than the last one (duplicate, late)
        changes nothing, any other restarts the residual history from itself.

        Args:
            est: the EKF's estimate of step k (body rates [rad/s, FLU]).
            previous_wrench: the wrench commanded at step k-1, or None if none yet.
            step: step index k of est's stamp, or None (continuity from dt).
            wrench_step: step index of previous_wrench's stamp, or None (not checked);
                requires ``step``.

        Returns:
            The (latched) fault estimate at est.t.

        Raises:
            ValueError: non-finite time; without ``step``, a time not after the last one;
                with it, a newer step whose time is not later; a non-integer step, or
                ``wrench_step`` without ``step`` (state unchanged).

        """
        t = float(est.t)
        if not math.isfinite(t):
            raise ValueError(f'estimate time must be finite, got {t}')
        if step is None:
            if wrench_step is not None:
                raise ValueError('wrench_step needs the estimate\'s step')
        else:
            step = _step_index(step, 'step')
            if wrench_step is not None:
                wrench_step = _step_index(wrench_step, 'wrench_step')
            if self._prev_step is not None and step <= self._prev_step:
                # A duplicate or an out-of-order (late) sample: the history stays on the
                # newer sample it already has.
                behind = self._prev_step - step
                self._skip('duplicate step' if behind == 0 else
                           f'late: {behind} step{"s" if behind > 1 else ""} behind')
                self._residual = np.full(3, np.nan)
                return self._estimate(t, step)
        if self._prev_t is not None and t <= self._prev_t:
            raise ValueError(f'stale estimate: t = {t} s is not after {self._prev_t} s')
        rates = np.asarray(est.body_rates, dtype=float)
        usable = est.valid and rates.shape == (3,) and bool(np.all(np.isfinite(rates)))
        wrench_ok = previous_wrench is not None and math.isfinite(previous_wrench.thrust) \
            and bool(np.all(np.isfinite(previous_wrench.torque)))
        dt = t - self._prev_t if self._prev_t is not None else math.nan
        broken = self._continuity(step, dt, previous_wrench, wrench_step)
        self._residual = np.full(3, np.nan)
        testable = usable and wrench_ok and not broken and self._prev_rates is not None
        # Tested on the measured rotor speeds instead: with stamps, when the speeds of the
        # interval are in and the commands may not be what the motors flew (a held or lost
        # command, a hole, a mispairing, a gap). Lockstep with every command applied
        # (hold_steps 0) and a clean pair stays on the commands: unchanged, to the bit.
        measured = None
        if step is not None and usable and self._prev_rates is not None \
                and (self._config.hold_steps > 0 or not testable):
            measured = self._measured_interval(step)
        self._judging = measured is None
        if step is not None:
            wrench_at = step - 1 if wrench_step is None else wrench_step
            self._mix_eff = self._mixed_with(wrench_at - 1)
            # The step the estimator lost (no odom, so no wrench either: the motors held
            # the last command) is tested over both steps (docs/fdi.md, "Timing faults").
            held = (broken == 'gap 2 steps' and usable and wrench_ok and math.isfinite(dt)
                    and self._prev_rates is not None and wrench_step == step - 2)
            if self._follow_stamped(t, dt, step, rates,
                                    previous_wrench if wrench_ok else None, wrench_at,
                                    testable, held) and measured is None:
                broken = ''
                self._held_tests += 1
            self._judging = True
            if measured is not None:
                self._detect_measured(t, rates, measured)
                broken = ''
                self._measured_tests += 1
        elif testable:
            self._mix_eff = self._mixed_with(self._outputs - 1)
            self._detect(t, dt, rates, previous_wrench)
        elif wrench_ok:
            self._mix_eff = self._mixed_with(self._outputs - 1)
            # Without stamps the wrench's step is unknown: the lag follows it over dt.
            self._advance_lag(previous_wrench, dt)
        if broken:
            self._skip(broken)
        else:
            self._last_timing = ''
        self._prev_t = t
        self._prev_step = step
        self._prev_rates = rates.copy() if usable else None
        self._outputs += 1
        return self._estimate(t, step if step is not None else self._outputs)

    def _mixed_with(self, key: int) -> np.ndarray | None:
        """Effectiveness the rate loop mixed a wrench with: the newest output up to ``key``.

        None (healthy) before any output. ``key`` is the step of the status the wrench's
        step used (stamps), or the output count two updates back (no stamps: update n gets
        the wrench of step n-1, which was mixed with the output of update n-2).
        """
        older = [k for k in self._published if k <= key]
        return self._published[max(older)] if older else None

    def _continuity(self, step: int | None, dt: float, wrench: Wrench | None,
                    wrench_step: int | None) -> str:
        """Why this sample breaks input continuity; '' if it does not.

        The first sample after a reset has no history, so nothing to break.
        """
        if self._prev_t is None:
            return ''
        if step is not None and self._prev_step is not None:
            gap = step - self._prev_step
            if gap != 1:
                return f'gap {gap} steps'
        elif not abs(dt - self._config.period) <= 0.5 * self._config.period:
            return f'gap {dt / self._config.period:.3g} steps'
        if step is None:
            return ''
        if wrench is None:
            return 'no wrench for odom k'
        if wrench_step is not None:
            offset = wrench_step - step
            if offset != -1:
                return f'wrench k{offset:+d} for odom k' if offset else 'wrench k for odom k'
        return ''

    def _skip(self, reason: str) -> None:
        self._timing_skips += 1
        self._last_timing = reason

    def _follow_stamped(self, t: float, dt: float, step: int, rates: np.ndarray,
                        wrench: Wrench | None, wrench_at: int, testable: bool,
                        held: bool = False) -> bool:
        """Motor-lag bookkeeping with stamps, then the test if the sample is testable.

        The lag model runs on the wrench of every step, each at its own stamp
        ``wrench_at``; its state is at the start of step ``_lag_step``. A wrench older than
        that adds nothing, one not before ``step`` cannot have acted yet; the steps whose
        wrench never came (lost, late, or handed in with no odom) are a hole, filled when
        the next wrench comes (:meth:`_fill_hole`). With ``held`` (a 2-step gap whose
        wrench is of step - 2) and no hole before that wrench, the two steps are tested
        together with the motors holding it (:meth:`_detect_held`). Returns whether that
        test was made.
        """
        if wrench is None or wrench_at >= step:
            return False
        if self._lag_step is not None:
            if wrench_at < self._lag_step:
                return False  # already past: the lag state is newer than this wrench
            held = held and wrench_at == self._lag_step
            self._fill_hole(wrench, wrench_at - self._lag_step)
        else:
            held = False
        held = held and self._speed_act is not None and self._lag_target is not None
        # The step of this wrench lasts dt when it is the last one before a consecutive odom.
        last = wrench_at == step - 1 and self._prev_step == step - 1 and math.isfinite(dt)
        before = self._lag_target
        decay = math.exp(-self._airframe.motor_bandwidth * self._config.period)
        if held:
            # Tested on a copy of the lag state: the state itself goes on as for a skipped
            # sample (step k-1 a hole, filled when the next wrench comes), so a wrong guess
            # about the missing step costs this test only, never the next ones.
            saved = (self._speed_act, self._lag_target, list(self._recent),
                     self._torque_unc, self._prev_cmd_torque)
            self._detect_held(t, dt, rates, wrench, before, decay)
            (self._speed_act, self._lag_target, self._recent, self._torque_unc,
             self._prev_cmd_torque) = saved
        if testable:
            self._detect(t, dt, rates, wrench)
        else:
            self._advance_lag(wrench, dt if last else self._config.period
                              if self._lag_step is not None else math.nan)
        if before is not None:  # the largest recent step change of the commanded speeds
            change = np.abs(self._lag_target - before)
            self._change = change if self._change is None \
                else np.maximum(self._change * decay, change)
        self._lag_step = wrench_at + 1
        return held

    def _fill_hole(self, wrench: Wrench, steps: int) -> None:
        """Bring the lag state over ``steps`` steps whose wrench never came.

        The motors are taken to run towards the midpoint of the speeds asked by the wrenches
        on either side of the hole. The speed error this leaves: up to half their
        difference, and for a hole of n steps (n - 1) times the largest recent step change
        of the commands (the commands inside may leave that bracket), of either sign on each
        motor; through the lag and Eq 7 it bounds a torque error that widens the threshold
        until the lag has forgotten it (:meth:`_detect`).
        """
        if steps <= 0 or self._speed_act is None:
            return
        span = steps * self._config.period
        target = self._command_speeds(wrench)
        before = self._lag_target if self._lag_target is not None else target
        middle = 0.5 * (before + target)
        decay = math.exp(-self._airframe.motor_bandwidth * span)
        spread = 0.5 * np.abs(target - before)
        if self._change is not None:
            spread = spread + (steps - 1) * self._change
        unknown = self._torque_bound(spread) * (1.0 - decay)
        self._torque_unc = unknown if self._torque_unc is None \
            else self._torque_unc * decay + unknown
        self._speed_act = middle + (self._speed_act - middle) * decay
        if self._config.hold_steps > 0:
            self._recent.append(middle)

    def _advance_lag(self, wrench: Wrench, dt: float) -> None:
        """Keep the motor-lag state current on a sample that cannot be tested."""
        if math.isfinite(dt) and dt > 0.0:
            _, end = self._lagged_thrusts(wrench, dt)
            self._grow_uncertainty(dt, self._record_target())
        else:  # first wrench ever: take the motors as settled on it
            end = self._command_speeds(wrench)
            self._lag_target = end.copy()
        self._speed_act = end
        self._prev_cmd_torque = np.asarray(wrench.torque, dtype=float).copy()

    def _torque(self, speed_change: np.ndarray) -> np.ndarray:
        """Roll and pitch torques [N m] of a small change of the rotor speeds [rad/s].

        Eq 7 of the thrust change 2 b Omega_i dOmega_i, linearised at the lag speeds.
        """
        thrust = 2.0 * self._airframe.thrust_coefficient * self._speed_act * speed_change
        return (self._allocation @ thrust)[1:3]

    def _torque_bound(self, speed_error: np.ndarray) -> np.ndarray:
        """Largest |roll|, |pitch| torque [N m] of speed errors of any sign up to these."""
        thrust = 2.0 * self._airframe.thrust_coefficient * self._speed_act * speed_error
        return (np.abs(self._allocation) @ thrust)[1:3]

    def _record_target(self) -> np.ndarray | None:
        """Note this step's command; the largest torque error [N m] of an older one.

        The lag model drives the motors towards the speeds of this step's command; with
        ``hold_steps`` > 0 they may still be on any of the last ``hold_steps`` ones, all
        four together (so a change of the collective thrust moves no roll or pitch torque).
        Returns the largest |roll|, |pitch| torque of that target error over those
        commands, or None without hold_steps or history.
        """
        steps = int(self._config.hold_steps)
        if steps <= 0:
            return None
        recent = self._recent
        recent.append(self._lag_target)
        del recent[:-steps - 1]
        if len(recent) < 2:
            return None
        return np.max([np.abs(self._torque(older - self._lag_target))
                       for older in recent[:-1]], axis=0)

    def _grow_uncertainty(self, dt: float, held: np.ndarray | None) -> None:
        """Carry the lag state's torque-error bound [N m] over a step of dt [s].

        It decays through the lag, and a possibly held command adds to it.
        """
        if self._torque_unc is None and held is None:
            return
        decay = math.exp(-self._airframe.motor_bandwidth * dt)
        unc = np.zeros(2) if self._torque_unc is None else self._torque_unc * decay
        if held is not None:
            unc = unc + held * (1.0 - decay)
        self._torque_unc = unc if float(np.max(unc)) >= 1e-6 else None  # forgotten

    def _uncertainty_widening(self, dt: float, held: np.ndarray | None) -> np.ndarray:
        """Roll/pitch residual [rad/s] that the lag model's input uncertainty can explain.

        A speed error of the lag state at the start of the step shifts the mean torque by
        its torque times m1 (the mean of exp(-w0 s) over the step), a target error over the
        step by its torque times 1 - m1; Ts I^-1 turns the torque into a rate change.
        """
        a = self._airframe.motor_bandwidth * dt
        m1 = (1.0 - math.exp(-a)) / a
        torque = np.zeros(2) if self._torque_unc is None else self._torque_unc * m1
        if held is not None:
            torque = torque + held * (1.0 - m1)
        return dt * torque / self._inertia[:2]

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
        held = self._record_target()
        widening = None
        if self._torque_unc is not None or held is not None:
            # Only after a hole in the wrench stream (stamps) or with hold_steps > 0.
            widening = self._uncertainty_widening(dt, held)
            threshold = threshold + widening
            self._grow_uncertainty(dt, held)
        self._threshold = threshold
        self._speed_act = end_speeds
        self._prev_cmd_torque = cmd_torque.copy()
        self._judge(t, residual, threshold, mean_thrusts, widening)

    def _detect_held(self, t: float, dt: float, rates: np.ndarray, wrench: Wrench,
                     before: np.ndarray, decay: float) -> None:
        """Residual over two steps whose second had no command: the motors held this one.

        odom(k-1) is missing and the wrench handed in with odom(k) is wrench(k-2): the step
        the estimator lost (a lost IMU sample), on which no node computed, so the motors
        flew command k-2 over both steps (the simulator keeps its newest command). The
        lag model runs on wrench(k-2) over both, and the residual is

            r = [omega(k) - omega(k-2)] - sum over the two steps of Ts I^-1 [tau - w x Iw]

        A fault in either step shows in full (one that started in the first shows twice).
        Should a wrench(k-1) exist after all (odom(k-1) and wrench(k-1) both lost on the
        way to this node), the motors ran towards it in the second step: its speeds are
        taken within the largest recent step change of the commands of wrench(k-2)'s, the
        bound the hole fill uses (:meth:`_fill_hole`), and its torque widens the threshold.
        The caller restores the lag state afterwards (only this test uses the guess).
        """
        cfg = self._config
        inertia = self._inertia
        period = 0.5 * dt
        omega0 = self._prev_rates
        first, end_first = self._lagged_thrusts(wrench, period)
        self._speed_act = end_first
        torque_first = wrench_from_thrusts(self._airframe, first)[1:]
        step_first = period * (torque_first - np.cross(omega0, inertia * omega0)) / inertia
        widening = np.zeros(2)
        held = self._record_target()
        if self._torque_unc is not None or held is not None:
            widening = widening + self._uncertainty_widening(period, held)
            self._grow_uncertainty(period, held)
        # Second step: the same command, unless an unseen one of that step came in.
        target = self._lag_target
        spread = np.abs(target - before)
        if self._change is not None:
            spread = np.maximum(self._change * decay, spread)
        unseen = self._torque_bound(spread)
        second, end_second = self._lagged_thrusts(wrench, period)
        self._speed_act = end_second
        omega1 = omega0 + step_first
        torque_second = wrench_from_thrusts(self._airframe, second)[1:]
        step_second = period * (torque_second - np.cross(omega1, inertia * omega1)) / inertia
        held = self._record_target()
        a = self._airframe.motor_bandwidth * period
        m1 = (1.0 - math.exp(-a)) / a
        widening = widening + self._uncertainty_widening(period, held) \
            + period * unseen * (1.0 - m1) / inertia[:2]
        residual = (rates - omega0) - (step_first + step_second)
        self._residual = residual
        cmd_torque = np.asarray(wrench.torque, dtype=float)
        change = np.zeros(3) if self._prev_cmd_torque is None else \
            np.abs(period * (cmd_torque - self._prev_cmd_torque) / inertia)
        threshold = np.array([cfg.p_threshold, cfg.q_threshold]) + \
            cfg.command_change_gain * change[:2] + widening
        self._threshold = threshold
        self._prev_cmd_torque = cmd_torque.copy()
        # Eqs 48-49 over both steps: exact for a fault present in both, half the loss for
        # one that started in the second (the next one-step sample is then the larger).
        self._judge(t, residual, threshold, first + second, widening)

    def _measured_interval(self, step: int) -> list[np.ndarray] | None:
        """The measured speeds of steps k-n-1 .. k for a sample n steps after the last one.

        None when the gap n is outside 1.._MEASURED_GAP_MAX or one of them never came. The
        step before the interval gives the command change of its first step (the threshold's
        widening); the others bound the interval's steps.
        """
        prev = self._prev_step
        if prev is None or not 1 <= step - prev <= _MEASURED_GAP_MAX:
            return None
        kept = self._speeds
        if any(k not in kept for k in range(prev - 1, step + 1)):
            return None
        return [kept[k] for k in range(prev - 1, step + 1)]

    def _measured_step(self, start: np.ndarray, end: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
        """The command the motors ran towards over one step, and their mean thrusts.

        Between two measured speeds one step apart the lag of Eq 5 is exact: Omega(s) =
        c + (Omega_0 - c) exp(-w0 s) with Omega(Ts) the second, so c = (Omega_Ts -
        d Omega_0) / (1 - d), d = exp(-w0 Ts), whatever command it was (held, lost, never
        seen). Returns (c [rad/s], mean thrusts b <Omega^2> over the step [N]).
        """
        af = self._airframe
        period = self._config.period
        decay = math.exp(-af.motor_bandwidth * period)
        target = (end - decay * start) / (1.0 - decay)
        mean = af.thrust_coefficient * lag_mean_square(target, start - target, period,
                                                       af.motor_bandwidth)
        return target, mean

    def _speed_noise_widening(self, speeds: list[np.ndarray], steps: int) -> np.ndarray | None:
        """Roll/pitch residual [rad/s] of _SPEED_NOISE_SIGMAS sigmas of the speed noise.

        The mean speed over a step between measured speeds is alpha Omega_0 + beta Omega_Ts
        with beta = (1 - m1) / (1 - d) and alpha = 1 - beta (0.48 and 0.52 at w0 Ts = 0.3),
        so over n steps the endpoints weigh alpha, 1 (inner ones, in two steps), beta.
        White noise sigma on each moves motor i's thrust sum by 2 b Omega_i sigma
        sqrt(alpha^2 + n - 1 + beta^2) (linearised at the interval's mean speed), Eq 7 turns
        those into torques and Ts I^-1 into the residual's standard deviation. None
        without noise.
        """
        sigma = self._config.speed_noise_std
        if sigma <= 0.0:
            return None
        af = self._airframe
        period = self._config.period
        a = af.motor_bandwidth * period
        decay = math.exp(-a)
        beta = (1.0 - (1.0 - decay) / a) / (1.0 - decay)
        alpha = 1.0 - beta
        weight = math.sqrt(alpha * alpha + (steps - 1) + beta * beta)
        mean_speed = np.mean(speeds[1:], axis=0)
        thrust_std = 2.0 * af.thrust_coefficient * mean_speed * sigma * weight
        torque_std = np.sqrt((self._allocation[1:3] ** 2) @ thrust_std ** 2)
        return _SPEED_NOISE_SIGMAS * period * torque_std / self._inertia[:2]

    def _detect_measured(self, t: float, rates: np.ndarray, speeds: list[np.ndarray]) -> None:
        """Residual over the sample's n steps from the measured rotor speeds, then judge it.

            r = [omega(k) - omega(k-n)] - sum over the n steps of Ts I^-1 [tau - w x Iw]

        with tau the torque (Eq 7) of the mean thrusts of each step between its two
        measured speeds (:meth:`_measured_step`), omega carried from step to step. It
        needs no command, so a lost, late, held or mispaired one changes nothing. Through
        the healthy thrust model b Omega^2 the measured speeds explain none of a thrust
        loss (in the simulator a loss, complete or not, scales the thrust and leaves the
        speed as commanded), so the loss stays whole in r on its axis. The threshold is
        the plain one widened by the change of the flown commands (the commanded path's
        command_change_gain term, on the commands c recovered from the speeds) and by the
        speed noise (:meth:`_speed_noise_widening`).
        """
        cfg = self._config
        inertia = self._inertia
        period = cfg.period
        omega0 = self._prev_rates
        omega = omega0
        total = np.zeros(3)
        thrusts = np.zeros(4)
        change = np.zeros(2)
        previous = None
        for start, end in zip(speeds[:-1], speeds[1:], strict=True):
            target, mean = self._measured_step(start, end)
            commanded = wrench_from_thrusts(self._airframe,
                                            self._airframe.thrust_coefficient * target ** 2)
            if previous is not None:  # the first step is the one before the interval
                torque = wrench_from_thrusts(self._airframe, mean)[1:]
                rate_change = period * (torque - np.cross(omega, inertia * omega)) / inertia
                omega = omega + rate_change
                total = total + rate_change
                thrusts = thrusts + mean
                change = change + np.abs(period * (commanded[1:3] - previous)
                                         / inertia[:2])
            previous = commanded[1:3]
        residual = (rates - omega0) - total
        self._residual = residual
        threshold = np.array([cfg.p_threshold, cfg.q_threshold]) + \
            cfg.command_change_gain * change
        widening = self._speed_noise_widening(speeds, len(speeds) - 2)
        if widening is not None:
            threshold = threshold + widening
        self._threshold = threshold
        self._judge(t, residual, threshold, thrusts, widening)

    def _judge(self, t: float, residual: np.ndarray, threshold: np.ndarray,
               thrusts: np.ndarray, widening: np.ndarray | None = None) -> None:
        """Magnitude samples of fresh detections, then isolation of a new one.

        A residual beyond the threshold by less than the widening again (it would not
        fire with those bounds doubled) is a candidate only, confirmed by the next tested
        sample: the bounds come from the recent commands and a command that was never
        seen can exceed them (docs/fdi.md, "Timing faults"), but its error fades through
        the motor lag while a thrust loss leaves the same residual sample after sample.

        Args:
            t: time of the sample [s].
            residual: r [rad/s, body FLU] over the sample's interval.
            threshold: roll and pitch thresholds [rad/s].
            thrusts: each motor's mean thrust over the interval times its steps [N]
                (Eqs 48-49 divide by it and by Ts).
            widening: the part of ``threshold`` that bounds what the lag model cannot
                know (holes, possibly held or unseen commands) [rad/s], or None.

        """
        if not self._judging:
            return  # this sample is judged on the measured rotor speeds (update)
        cfg = self._config
        learn = None
        engaged = False
        if cfg.disturbance_samples > 0 and np.all(np.isfinite(residual[:2])):
            raw = residual[:2]
            compensated = raw - self._bias
            learn = (raw, compensated)
            # Floats for the every-sample engagement test (numpy's per-call cost on
            # 2-vectors was most of this; the same IEEE operations, the same bits).
            ev_p, ev_q = self._engage_variance
            engage = (cfg.disturbance_sigmas * math.sqrt(ev_p) >= _ENGAGE * cfg.p_threshold
                      or cfg.disturbance_sigmas * math.sqrt(ev_q) >= _ENGAGE * cfg.q_threshold)
            if self._tested >= cfg.settle_samples and engage:
                spread = cfg.disturbance_sigmas * np.sqrt(self._variance)
                # A disturbance (armed, its spread learnt from the settling samples at
                # least): tested against the one learnt from the samples before this one.
                # In still air the spread is ~0.15 deg/s and nothing here engages: the
                # detector is the still-air one to the bit.
                engaged = True
                residual = residual.copy()
                residual[:2] = compensated
                threshold = np.maximum(threshold, spread)
                self._threshold = threshold
        if self._tested >= cfg.settle_samples and np.all(np.isfinite(residual[:2])):
            self._test_ratio = float(np.max(np.abs(residual[:2]) / threshold))
        # Refine magnitudes of fresh detections (the first magnitude_samples samples).
        for motor in range(4):
            samples = self._samples[motor]
            if self._detected[motor] and len(samples) < cfg.magnitude_samples:
                samples.append(self._loss_from_residual(motor, residual, thrusts))
                # The largest, not the mean: a fault that starts inside a step shows only
                # part of its jump in the first sample, the next one carries all of it.
                self._effectiveness[motor] = 1.0 - float(np.clip(max(samples), 0.0, 1.0))
        self._tested += 1
        if np.any(self._detected):
            return  # latched (one faulty motor at a time, until clear()): nothing learnt
        if self._tested <= cfg.settle_samples:
            if learn is not None:
                self._learn_disturbance(*learn)
            return  # still settling
        # Isolation: the residual component beyond its threshold, largest first.
        scores = np.zeros(4)
        for motor, (axis, sign) in enumerate(ISOLATION):
            scores[motor] = sign * residual[axis] / threshold[axis]
        motor = int(np.argmax(scores))
        candidate, self._candidate = self._candidate, None
        if scores[motor] > 1.0:
            loss = self._loss_from_residual(motor, residual, thrusts)
            axis, sign = ISOLATION[motor]
            marginal = widening is not None and \
                sign * residual[axis] <= threshold[axis] + widening[axis]
            if candidate is None and (marginal or engaged):
                # In a disturbance every detection waits for a second sample: a fault's step
                # stays, the EKF's one-sample snap to the gyro in turbulence does not.
                self._candidate = (motor, loss)
                return  # not learnt: if confirmed, it was the fault
            self._detected[motor] = True
            self._detected_at[motor] = t
            self._samples[motor] = [loss] if candidate is None or candidate[0] != motor \
                else [candidate[1], loss]
            self._effectiveness[motor] = 1.0 - float(np.clip(max(self._samples[motor]),
                                                             0.0, 1.0))
        elif learn is not None:
            self._learn_disturbance(*learn)

    def _learn_disturbance(self, raw: np.ndarray, compensated: np.ndarray) -> None:
        """Running mean of the residual and running variance of the compensated one.

        Frozen while a detection is latched: the samples after a fault carry the loss, not
        the disturbance, and the magnitude (and a re-identification after clear()) is the
        jump above the disturbance before it. The first N samples after a reset average
        equally (a running mean), then exponentially with the time constants of FdiConfig.
        A sample is learnt after its own test, and only if it detected nothing (nor became
        a candidate).
        """
        cfg = self._config
        self._bias_samples += 1
        n = self._bias_samples
        mean_span, sigma_span = min(n, cfg.disturbance_samples), min(
            n, cfg.disturbance_sigma_samples)
        # Per axis in floats (every learnt sample; the same operations as the vector form).
        (r_p, r_q), (c_p, c_q) = raw.tolist(), compensated.tolist()
        b_p, b_q = self._bias.tolist()
        v_p, v_q = self._variance.tolist()
        e_p, e_q = self._engage_variance
        self._bias = np.array([b_p + (r_p - b_p) / mean_span, b_q + (r_q - b_q) / mean_span])
        self._variance = np.array([v_p + (c_p * c_p - v_p) / sigma_span,
                                   v_q + (c_q * c_q - v_q) / sigma_span])
        # The engagement's variance: each sample clipped at half the engagement level, so
        # that a few large samples (the partial first jump of a fault that starts inside a
        # step and its full second one, not detected yet) cannot engage the model (it takes
        # 8 such samples in 100); a disturbance is many of them.
        lim_p, lim_q = 0.5 * _ENGAGE * cfg.p_threshold, 0.5 * _ENGAGE * cfg.q_threshold
        k_p, k_q = min(max(c_p, -lim_p), lim_p), min(max(c_q, -lim_q), lim_q)
        self._engage_variance = (e_p + (k_p * k_p - e_p) / sigma_span,
                                 e_q + (k_q * k_q - e_q) / sigma_span)

    def _loss_from_residual(self, motor: int, residual: np.ndarray,
                            thrusts: np.ndarray) -> float:
        """Eqs 48-49 with the motor's actual thrust: f = I |r| / (l T_i Ts) [-]."""
        axis, sign = ISOLATION[motor]
        thrust = max(float(thrusts[motor]), self._config.min_thrust)
        lever = self._airframe.arm_length
        return float(self._inertia[axis] * max(sign * residual[axis], 0.0)
                     / (lever * thrust * self._config.period))


#: The disturbance model engages once k sigma of the compensated residual reaches this
#: share of the base threshold (1 deg/s of 2: sigma 0.14 deg/s, 7 x the still-air noise).
_ENGAGE = 0.5


def _step_index(value, name: str) -> int:
    """A step index as an int; ValueError for anything that is not a whole number."""
    try:
        index = int(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f'{name} must be a whole number, got {value!r}') from None
    if index != value:
        raise ValueError(f'{name} must be a whole number, got {value!r}')
    return index
