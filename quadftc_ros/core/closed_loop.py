"""Headless closed loop: the node graph's cores wired in one process, same step pipelining.

Per output step k (docs/architecture.md, "Lockstep pipelining"):

    est(k)      = estimator(sensors(k))            (or the ground truth)
    fdi(k)      = fault_detector(est(k), wrench(k-1))
    cmd(k), wrench(k) = rate loop(est(k), rate_sp(k), fdi(k-1)) + mixer
    rate_sp(k+1)      = attitude loop(est(k), att_sp(k))
    att_sp(k+1)       = position loop(est(k), setpoint(k))
    setpoint(k+1)     = supervisor(est(k), fdi(k))  (or setpoint_fn(t(k+1)))
    sim.step(cmd(k))

On the first step each stage emits a trim output for k0 (level, hover thrust, zero rates,
hold the current position), as the nodes do, so a batch run equals a graph run.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from quadftc_ros.core.airframe import Airframe
from quadftc_ros.core.attitude_control import AttitudeControlConfig, AttitudeController
from quadftc_ros.core.complete_loss import (
    CompleteLossConfig,
    ThreeRotorController,
)
from quadftc_ros.core.frames import euler_from_quat, euler_rates_from_body_rates
from quadftc_ros.core.mixer import Mixer, MixerConfig
from quadftc_ros.core.param_files import load_node_parameters
from quadftc_ros.core.position_control import PositionControlConfig, PositionController
from quadftc_ros.core.rate_control import make_rate_controller
from quadftc_ros.core.rate_loop import rate_loop_and_mix
from quadftc_ros.core.simulator import SimConfig, Simulator
from quadftc_ros.core.trim import hold_setpoint, trim_attitude_setpoint, trim_rate_setpoint
from quadftc_ros.core.types import (
    AttitudeSetpoint,
    EstimatedState,
    FaultEstimate,
    RateSetpoint,
    Setpoint,
    VehicleState,
    Wrench,
)

__all__ = ['ClosedLoop', 'ClosedLoopLog', 'OracleFaultDetector', 'estimate_from_truth', 'rms']


def estimate_from_truth(t: float, state: VehicleState) -> EstimatedState:
    """The true state in EstimatedState form (ground truth instead of an estimator)."""
    roll, pitch, yaw = euler_from_quat(state.quaternion)
    rates = np.asarray(state.angular_velocity, dtype=float)
    return EstimatedState(t=t, position=state.position.copy(), velocity=state.velocity.copy(),
                          euler=np.array([roll, pitch, yaw]),
                          euler_rates=euler_rates_from_body_rates(roll, pitch, rates),
                          body_rates=rates.copy())


def rms(values: np.ndarray) -> float:
    """Root mean square over all elements (NaN if empty)."""
    values = np.asarray(values, dtype=float)
    return float(np.sqrt(np.mean(values**2))) if values.size else math.nan


class OracleFaultDetector:
    """FDI stand-in that reads the simulator's applied loss (detection at the fault step)."""

    def __init__(self, simulator: Simulator) -> None:
        """Watch ``simulator``'s applied motor loss."""
        self._sim = simulator
        self.reset()

    def reset(self) -> None:
        """Clear latched detections."""
        self._detected_at = np.full(4, np.nan)

    def update(self, est: EstimatedState, previous_wrench: Wrench | None) -> FaultEstimate:
        """Effectiveness = 1 - true loss; a motor is detected from the first faulty sample."""
        loss = self._sim.motor_loss
        newly = (loss > 0.0) & np.isnan(self._detected_at)
        self._detected_at[newly] = est.t
        return FaultEstimate(t=est.t, effectiveness=1.0 - loss,
                             detected=~np.isnan(self._detected_at),
                             detected_at=self._detected_at.copy())


@dataclass
class ClosedLoopLog:
    """Arrays over the run, one row per step k (truth from the simulator, before step k).

    Attributes:
        t [s]; position, velocity [m, m/s, map]; euler [rad]; body_rates [rad/s, FLU];
        rotor_speeds [rad/s]; est_position [m]; est_euler [rad]; est_body_rates [rad/s];
        sp_position [m]; sp_yaw [rad]; wrench (commanded u_z, u_phi, u_theta, u_psi);
        achieved (what the mixer delivers if the effectiveness is right); motor_command
        [rad/s]; effectiveness (what the rate loop used); motor_loss (truth); mode (str).

    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    euler: np.ndarray
    body_rates: np.ndarray
    rotor_speeds: np.ndarray
    est_position: np.ndarray
    est_euler: np.ndarray
    est_body_rates: np.ndarray
    sp_position: np.ndarray
    sp_yaw: np.ndarray
    wrench: np.ndarray
    achieved: np.ndarray
    motor_command: np.ndarray
    effectiveness: np.ndarray
    motor_loss: np.ndarray
    mode: list[str] = field(default_factory=list)

    def window(self, t0: float, t1: float = math.inf) -> np.ndarray:
        """Boolean mask of rows with t0 <= t < t1."""
        return (self.t >= t0 - 1e-9) & (self.t < t1 - 1e-9)

    def position_error(self) -> np.ndarray:
        """|p - p_sp| per step [m]."""
        return np.linalg.norm(self.position - self.sp_position, axis=1)


_LOG_FIELDS = ('t', 'position', 'velocity', 'euler', 'body_rates', 'rotor_speeds',
               'est_position', 'est_euler', 'est_body_rates', 'sp_position', 'sp_yaw',
               'wrench', 'achieved', 'motor_command', 'effectiveness', 'motor_loss')


class ClosedLoop:
    """Simulator + estimator + FDI + position/attitude/rate loops + mixer (+ supervisor).

    Args:
        sim_config: simulator configuration (rates, initial state, noise, fault schedule).
        airframe_truth: what the simulator flies.
        airframe_nominal: what the estimator and controllers believe.
        rate_controller: 'adaptive_ndi' or 'pid'.
        estimator: an object with ``update(sample, motor_speeds) -> EstimatedState``
            (core/ekf.Estimator), or None for the ground truth.
        fault_detector: None (no FDI), 'oracle', or an object with
            ``update(est, previous_wrench) -> FaultEstimate`` (core/fdi.FaultDetector).
        supervisor: None, or an object with ``update(est, fault) -> Setpoint`` or
            ``-> (Setpoint, mode)``: the setpoint for the next step.
        setpoint_fn: t [s] -> Setpoint when there is no supervisor (default: hold the
            initial position and yaw).
        rate_config, attitude_config, position_config: flat parameter dicts (default: the
            ros__parameters of config/<node>.yaml, so batch and graph share the gains).
        mixer_config: MixerConfig (default: from config/rate_controller.yaml).
        rng: generator for the simulator's sensor noise (default: seeded from sim_config).

    """

    def __init__(self, sim_config: SimConfig, *, airframe_truth: Airframe,
                 airframe_nominal: Airframe, rate_controller: str = 'adaptive_ndi',
                 estimator=None, fault_detector=None, supervisor=None,
                 setpoint_fn: Callable[[float], Setpoint] | None = None,
                 rate_config: dict | None = None, attitude_config: dict | None = None,
                 position_config: dict | None = None, mixer_config: MixerConfig | None = None,
                 rng: np.random.Generator | None = None) -> None:
        self.sim = Simulator(sim_config, airframe_truth, rng)
        self.airframe_nominal = airframe_nominal
        rate_raw = rate_config if rate_config is not None \
            else load_node_parameters('rate_controller')
        att_raw = attitude_config if attitude_config is not None \
            else load_node_parameters('attitude_controller')
        pos_raw = position_config if position_config is not None \
            else load_node_parameters('position_controller')
        ts = self.sim.output_period
        for raw in (rate_raw, att_raw, pos_raw):
            raw.setdefault('ts', ts)
        self.rate = make_rate_controller(rate_controller, rate_raw, airframe_nominal)
        self.attitude = AttitudeController(AttitudeControlConfig.from_dict(att_raw),
                                           airframe_nominal)
        self.position = PositionController(PositionControlConfig.from_dict(pos_raw),
                                           airframe_nominal)
        self.mixer = Mixer(airframe_nominal, mixer_config or MixerConfig.from_dict(rate_raw))
        self.three_rotor = ThreeRotorController(CompleteLossConfig.from_dict(rate_raw),
                                                airframe_nominal)
        self.estimator = estimator
        if fault_detector == 'oracle':
            fault_detector = OracleFaultDetector(self.sim)
        self.fault_detector = fault_detector
        self.supervisor = supervisor
        self.setpoint_fn = setpoint_fn
        self._rows: dict[str, list] = {}
        self._reset_pipeline()

    # --- pipeline --------------------------------------------------------------------------
    def _reset_pipeline(self) -> None:
        self._rate_sp: RateSetpoint | None = None
        self._att_sp: AttitudeSetpoint | None = None
        self._setpoint: Setpoint | None = None
        self._fdi_prev = FaultEstimate(t=0.0)
        self._wrench_prev: Wrench | None = None
        self.mode = 'NOMINAL'
        self._rows = {name: [] for name in _LOG_FIELDS}
        self._modes: list[str] = []

    def reset(self) -> None:
        """Back to the initial state (sim reset, every core reset), log cleared."""
        self.sim.reset()
        for core in (self.rate, self.three_rotor, self.attitude, self.position,
                     self.estimator, self.fault_detector, self.supervisor):
            if core is not None and hasattr(core, 'reset'):
                core.reset()
        self._reset_pipeline()

    @property
    def t(self) -> float:
        """Sim time of the current step [s]."""
        return self.sim.t

    def _estimate(self) -> EstimatedState:
        t = self.sim.t
        if self.estimator is None:
            return estimate_from_truth(t, self.sim.state)
        sample = self.sim.sensors()
        return self.estimator.update(sample, sample.rotor_speeds)

    def _trim(self, est: EstimatedState) -> None:
        """First step: every stage's trim output stamped k0 (as the nodes publish)."""
        if self._setpoint is None:
            self._setpoint = self.setpoint_fn(est.t) if self.setpoint_fn is not None \
                else hold_setpoint(est.t, est)
        self._att_sp = trim_attitude_setpoint(est.t, est, self.airframe_nominal)
        self._rate_sp = trim_rate_setpoint(est.t, self.airframe_nominal)

    def step(self) -> None:
        """One output step of the whole loop (see the module docstring)."""
        t = self.sim.t
        ts = self.sim.output_period
        est = self._estimate()
        if self._rate_sp is None:
            self._trim(est)
        fdi_now = self._fdi_prev
        if self.fault_detector is not None:
            fdi_now = self.fault_detector.update(est, self._wrench_prev)
        # Rate loop with fdi(k-1), then the mixer.
        fdi_used = self._fdi_prev
        armed = self._setpoint.motors_armed and self._rate_sp.thrust > 0.0
        wrench, speeds = rate_loop_and_mix(t, self._rate_sp, est.euler, est.body_rates,
                                           fdi_used.effectiveness, armed, self.rate,
                                           self.three_rotor, self.mixer)
        achieved = self.mixer.last.achieved
        # Outer loops compute the next step's setpoints.
        rate_sp_next = self.attitude.update(t, est, self._att_sp)
        att_sp_next = self.position.update(t, est, self._setpoint)
        if self.supervisor is not None:
            out = self.supervisor.update(est, fdi_now)
            if isinstance(out, tuple):
                sp_next, self.mode = out[0], str(out[1])
            else:
                sp_next = out
                self.mode = str(getattr(self.supervisor, 'mode', self.mode))
        elif self.setpoint_fn is not None:
            sp_next = self.setpoint_fn(t + ts)
        else:
            sp_next = self._setpoint
        self._log(t, est, wrench, achieved, speeds, fdi_used)
        self.sim.step(speeds)
        self._rate_sp, self._att_sp, self._setpoint = rate_sp_next, att_sp_next, sp_next
        self._fdi_prev = fdi_now
        # The FDI compares rate jumps with the generalised inputs actually sent (after the
        # mixer's limits), which is what /control/wrench carries in the graph.
        self._wrench_prev = Wrench(t=t, thrust=float(achieved[0]), torque=achieved[1:].copy())

    def _log(self, t, est, wrench, achieved, speeds, fdi_used) -> None:
        state = self.sim.state
        roll, pitch, yaw = euler_from_quat(state.quaternion)
        rows = self._rows
        rows['t'].append(t)
        rows['position'].append(state.position)
        rows['velocity'].append(state.velocity)
        rows['euler'].append((roll, pitch, yaw))
        rows['body_rates'].append(state.angular_velocity)
        rows['rotor_speeds'].append(state.rotor_speeds)
        rows['est_position'].append(est.position)
        rows['est_euler'].append(est.euler)
        rows['est_body_rates'].append(est.body_rates)
        rows['sp_position'].append(self._setpoint.position)
        rows['sp_yaw'].append(self._setpoint.yaw)
        rows['wrench'].append((wrench.thrust, *wrench.torque))
        rows['achieved'].append(achieved)
        rows['motor_command'].append(speeds)
        rows['effectiveness'].append(fdi_used.effectiveness)
        rows['motor_loss'].append(self.sim.motor_loss)
        self._modes.append(self.mode)

    def run(self, duration_s: float) -> ClosedLoopLog:
        """Step for ``duration_s`` [s] of sim time; returns the log of the whole episode."""
        if not (math.isfinite(duration_s) and duration_s >= 0.0):
            raise ValueError(f'duration_s must be finite and >= 0, got {duration_s}')
        steps = round(duration_s / self.sim.output_period)
        for _ in range(steps):
            self.step()
        return self.log()

    def log(self) -> ClosedLoopLog:
        """The log so far as numpy arrays."""
        arrays = {name: np.array(values, dtype=float) for name, values in self._rows.items()}
        return ClosedLoopLog(**arrays, mode=list(self._modes))
