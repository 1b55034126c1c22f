"""Headless closed loop with the node graph's realtime-mode semantics and transport faults.

The cores of core/closed_loop.py (simulator, EKF, FDI, rate/attitude/position loops, mixer,
supervisor), each wrapped as its node is in realtime mode (docs/architecture.md; the
node's core/step_sync.StepSync with ``lockstep=False``): a stage computes on the arrival of
its primary input with the secondary inputs it has (the one of the expected step if it
came, else the newest older one, else the newest; step offsets as in lockstep), and the
simulator steps every period with the newest motor command it has (highest stamp; the
command it applied last when none came). Every per-step message goes through its own
core/transport_faults.TransportChannel (one per topic and reader: transports lose, delay and
duplicate per reader), seeded from one seed.

One step k runs the stages in a fixed order of ticks (8 per step):

    0 sim publishes imu, position, velocity, motor speeds (k)
    1 ekf         imu(k)  + position, velocity, motor speeds (0)  -> odom(k)
    2 fdi         odom(k) + wrench (-1)                            -> fdi_status(k)
                  (motor speeds of every step filed on arrival: add_rotor_speeds)
    3 rate        odom(k) + rate_setpoint (0) + fdi_status (-1)    -> motor_command, wrench(k)
    4 attitude    odom(k) + attitude_setpoint (0)                  -> rate_setpoint(k+1)
    5 position    odom(k) + setpoint (0)                           -> attitude_setpoint(k+1)
    6 setpoint    odom(k) + fdi_status (0)  (supervisor or setpoint_fn) -> setpoint(k+1)
    7 sim steps with the newest motor command

A message sent at tick s with a delay of d steps is available from tick s + 8 d; a reader
takes it the next time it runs. Without faults every stage finds the input of the expected
step, so a run without supervisor equals ClosedLoop's to the bit (tested). Two realtime
differences remain by design: a supervisor computes on odom(k) before fdi_status(k) is in,
so it uses fdi(k-1) (ClosedLoop: fdi(k)); and motors_armed travels down the setpoint chain
as in the graph (ClosedLoop reads it from the setpoint of the step).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadftc_ros.core.closed_loop import ClosedLoop, OracleFaultDetector
from quadftc_ros.core.rate_loop import rate_loop_and_mix
from quadftc_ros.core.simulator import SimConfig
from quadftc_ros.core.step_sync import ReadyStep, StepSync
from quadftc_ros.core.transport_faults import TransportChannel, TransportFaultConfig
from quadftc_ros.core.trim import hold_setpoint, trim_attitude_setpoint, trim_rate_setpoint
from quadftc_ros.core.types import (
    EstimatedState,
    FaultEstimate,
    SensorSample,
    Setpoint,
    Wrench,
)

__all__ = ['RealtimeLoop', 'LINKS', 'TICKS_PER_STEP']

#: Ticks of one step: the stages run in this order inside a step (module docstring).
TICKS_PER_STEP = 8
_SIM_OUT, _EKF, _FDI, _RATE, _ATTITUDE, _POSITION, _SETPOINT, _SIM_STEP = range(TICKS_PER_STEP)

#: Every link (topic, reader), in the order their channels are seeded.
LINKS = (
    ('imu', 'ekf'), ('position', 'ekf'), ('velocity', 'ekf'), ('motor_speeds', 'ekf'),
    ('odom', 'fdi'), ('odom', 'rate'), ('odom', 'attitude'), ('odom', 'position'),
    ('odom', 'setpoint'), ('wrench', 'fdi'), ('fdi_status', 'rate'),
    ('fdi_status', 'setpoint'), ('rate_setpoint', 'rate'),
    ('attitude_setpoint', 'attitude'), ('setpoint', 'position'), ('motor_command', 'sim'),
    # Appended last: SeedSequence.spawn gives child i the same seed whatever the count, so
    # the links above keep their faults.
    ('motor_speeds', 'fdi'),
)


@dataclass
class _Command:
    """A motor command with what the rate stage computed it from (for the log)."""

    speeds: np.ndarray
    est: EstimatedState
    wrench: Wrench
    achieved: np.ndarray
    fault: FaultEstimate


@dataclass
class _Stage:
    """One node: its tick in the step, its inputs and its alignment."""

    name: str
    tick: int
    primary: str
    offsets: dict[str, int]
    compute: Callable[[ReadyStep, int], None]
    sync: StepSync | None = None
    #: Inputs taken on arrival, outside StepSync (a plain subscription in the node):
    #: topic -> handler(step, value).
    direct: dict[str, Callable[[int, Any], None]] | None = None


class RealtimeLoop(ClosedLoop):
    """ClosedLoop's cores in realtime-mode stages with seeded transport faults.

    Args:
        sim_config: simulator configuration.
        transport: fault probabilities of every link (default: none).
        transport_seed: seed of the links' generators (one child seed per link, LINKS
            order); the faults repeat for a seed, episode after episode.
        fdi_stamps: pass the step indices of odom and wrench to the FDI (its continuity
            check); False calls it as before (continuity from dt only), for comparison.
        fdi_speeds: with ``fdi_stamps``, hand every /sim/motor_speeds message that reaches
            the FDI to ``FaultDetector.add_rotor_speeds`` on arrival, as the realtime fdi
            node does (its own link, with its own faults); False: the FDI has none.
        primary_first: of the messages that reach a stage in the same tick (the four
            sensor messages of a step), take the primary first, so the stage computes
            before the secondaries of its step are in (an executor that serves the primary's
            subscription first); default: the secondaries first.
        **kwargs: as ClosedLoop; ``estimator`` is required (the graph always has one).

    Raises:
        ValueError: without an estimator.

    """

    def __init__(self, sim_config: SimConfig, *, transport: TransportFaultConfig | None = None,
                 transport_seed: int = 0, fdi_stamps: bool = True, fdi_speeds: bool = True,
                 primary_first: bool = False, **kwargs: Any) -> None:
        if kwargs.get('estimator') is None:
            raise ValueError('RealtimeLoop needs an estimator (the graph always has the ekf)')
        self.transport = transport or TransportFaultConfig()
        self.transport_seed = int(transport_seed)
        self.fdi_stamps = bool(fdi_stamps)
        self.fdi_speeds = bool(fdi_speeds)
        self.primary_first = bool(primary_first)
        super().__init__(sim_config, **kwargs)

    # --- set-up ---------------------------------------------------------------------------
    def _reset_pipeline(self) -> None:
        super()._reset_pipeline()
        seeds = np.random.SeedSequence(self.transport_seed).spawn(len(LINKS))
        self.links = {link: TransportChannel(self.transport, np.random.default_rng(seed),
                                             ticks_per_step=TICKS_PER_STEP)
                      for link, seed in zip(LINKS, seeds, strict=True)}
        stages = [_Stage('ekf', _EKF, 'imu', {'position': 0, 'velocity': 0,
                                              'motor_speeds': 0}, self._ekf)]
        if self.fault_detector is not None:
            direct = None
            if self.fdi_stamps and self.fdi_speeds \
                    and hasattr(self.fault_detector, 'add_rotor_speeds'):
                direct = {'motor_speeds': self._fdi_speeds}
            stages.append(_Stage('fdi', _FDI, 'odom', {'wrench': -1}, self._fdi,
                                 direct=direct))
        stages += [
            _Stage('rate', _RATE, 'odom', {'rate_setpoint': 0, 'fdi_status': -1}, self._rate),
            _Stage('attitude', _ATTITUDE, 'odom', {'attitude_setpoint': 0}, self._attitude),
            _Stage('position', _POSITION, 'odom', {'setpoint': 0}, self._position),
            _Stage('setpoint', _SETPOINT, 'odom',
                   {'fdi_status': 0} if self.supervisor is not None else {},
                   self._setpoint_stage),
        ]
        for stage in stages:
            stage.sync = StepSync(stage.offsets, lockstep=False)
        self.stages = stages
        readers = {stage.name: {stage.primary, *stage.offsets, *(stage.direct or {})}
                   for stage in stages}
        readers['sim'] = {'motor_command'}
        self._active = [(topic, channel) for (topic, reader), channel in self.links.items()
                        if topic in readers.get(reader, ())]
        self._inputs = {stage.name: [(order, topic, channel) for order, ((topic, reader),
                                     channel) in enumerate(self.links.items())
                                     if reader == stage.name and topic in readers[stage.name]]
                        for stage in stages}
        self.rejected_samples = 0      #: sensor samples the EKF refused (ValueError)
        self.invalid_estimates = 0     #: odom samples a stage skipped as invalid
        self.last_fault: FaultEstimate | None = None  #: the FDI's newest output
        self._command: tuple[int, _Command] | None = None
        self._held: Setpoint | None = None  # the setpoint held without supervisor/setpoint_fn
        self._last_est: EstimatedState | None = None

    def _send(self, topic: str, tick: int, step: int, value: Any) -> None:
        for name, channel in self._active:
            if name == topic:
                channel.send(tick, (step, value))

    def _run(self, stage: _Stage, tick: int) -> None:
        """Deliver what reached ``stage`` by ``tick`` (arrival order); compute on each.

        Arrival order: due tick, send tick, then (same tick) secondaries before the primary
        unless ``primary_first``, then link order and send order.
        """
        arrivals = []
        for order, topic, channel in self._inputs[stage.name]:
            first = (topic == stage.primary) != self.primary_first
            arrivals += [(d.due, d.sent, first, order, d.index, topic, d.message)
                         for d in channel.receive(tick)]
        arrivals.sort(key=lambda item: item[:5])
        for *_, topic, (step, value) in arrivals:
            if stage.direct and topic in stage.direct:
                stage.direct[topic](step, value)
                continue
            if topic == stage.primary:
                stage.sync.push_primary(step, value, float(tick))
            else:
                stage.sync.push_secondary(topic, step, (step, value))
            for ready in stage.sync.poll(float(tick)):
                stage.compute(ready, tick)

    @staticmethod
    def _value(ready: ReadyStep, name: str):
        item = ready.secondary.get(name)
        return None if item is None else item[1]

    def _odom_ok(self, ready: ReadyStep) -> bool:
        if ready.primary.valid:
            return True
        self.invalid_estimates += 1  # the node skips an invalid estimate, so does the stage
        return False

    # --- stages ---------------------------------------------------------------------------
    def _ekf(self, ready: ReadyStep, tick: int) -> None:
        imu: SensorSample = ready.primary
        parts = [self._value(ready, name) for name in ('position', 'velocity', 'motor_speeds')]
        if any(part is None for part in parts):
            return  # a sensor stream has never arrived: nothing to fuse yet
        position, velocity, speeds = parts
        sample = SensorSample(t=imu.t, gyro=imu.gyro, accel=imu.accel, attitude=imu.attitude,
                              position=position, velocity=velocity, rotor_speeds=speeds)
        try:
            est = self.estimator.update(sample, sample.rotor_speeds)
        except ValueError:
            self.rejected_samples += 1
            return
        self._send('odom', tick, ready.step, est)

    def _fdi(self, ready: ReadyStep, tick: int) -> None:
        if not self._odom_ok(ready):
            return
        est = ready.primary
        item = ready.secondary.get('wrench')
        wrench, wrench_step = (None, None) if item is None else (item[1], item[0])
        detector = self.fault_detector
        try:
            if self.fdi_stamps and not isinstance(detector, OracleFaultDetector):
                fault = detector.update(est, wrench, step=ready.step, wrench_step=wrench_step)
            else:
                fault = detector.update(est, wrench)
        except ValueError:
            return  # the node logs it and publishes nothing for the step
        self.last_fault = fault
        self._send('fdi_status', tick, ready.step, fault)

    def _fdi_speeds(self, step: int, speeds: np.ndarray) -> None:
        try:
            self.fault_detector.add_rotor_speeds(step, speeds)
        except ValueError:
            pass  # the node logs a malformed message and drops it

    def _rate(self, ready: ReadyStep, tick: int) -> None:
        if not self._odom_ok(ready):
            return
        est = ready.primary
        t = est.t
        sp, armed = self._value(ready, 'rate_setpoint') or (
            trim_rate_setpoint(t, self.airframe_nominal), True)
        fault = self._value(ready, 'fdi_status') or FaultEstimate(t=0.0)
        armed = armed and sp.thrust > 0.0
        wrench, speeds = rate_loop_and_mix(t, sp, est.euler, est.body_rates,
                                           fault.effectiveness, armed, self.rate,
                                           self.three_rotor, self.mixer)
        achieved = self.mixer.last.achieved
        self._send('motor_command', tick, ready.step,
                   _Command(speeds, est, wrench, achieved, fault))
        # What /control/wrench carries: the inputs actually sent (after the mixer's limits).
        self._send('wrench', tick, ready.step,
                   Wrench(t=t, thrust=float(achieved[0]), torque=achieved[1:].copy()))

    def _attitude(self, ready: ReadyStep, tick: int) -> None:
        if not self._odom_ok(ready):
            return
        est = ready.primary
        hold = trim_attitude_setpoint(est.t, est, self.airframe_nominal)
        sp, armed = self._value(ready, 'attitude_setpoint') or (hold, True)
        out = self.attitude.update(est.t, est, sp)
        self._send('rate_setpoint', tick, ready.step + 1, (out, armed))

    def _trim_setpoint(self, est: EstimatedState) -> Setpoint:
        """What the position loop holds before any setpoint came (ClosedLoop's trim)."""
        if self.setpoint_fn is not None:
            return self.setpoint_fn(est.t)
        return hold_setpoint(est.t, est)

    def _position(self, ready: ReadyStep, tick: int) -> None:
        if not self._odom_ok(ready):
            return
        est = ready.primary
        sp = self._value(ready, 'setpoint') or self._trim_setpoint(est)
        self._setpoint = sp
        out = self.position.update(est.t, est, sp)
        self._send('attitude_setpoint', tick, ready.step + 1, (out, sp.motors_armed))

    def _setpoint_stage(self, ready: ReadyStep, tick: int) -> None:
        if not self._odom_ok(ready):
            return
        est = ready.primary
        if self.supervisor is not None:
            fault = self._value(ready, 'fdi_status') or FaultEstimate(t=0.0)
            out = self.supervisor.update(est, fault)
            if isinstance(out, tuple):
                sp_next, self.mode = out[0], str(out[1])
            else:
                sp_next = out
                self.mode = str(getattr(self.supervisor, 'mode', self.mode))
        elif self.setpoint_fn is not None:
            sp_next = self.setpoint_fn(est.t + self.sim.output_period)
        else:
            if self._held is None:
                self._held = self._trim_setpoint(est)
            sp_next = self._held
        self._send('setpoint', tick, ready.step + 1, sp_next)

    # --- one step -------------------------------------------------------------------------
    def step(self) -> None:
        """One output period: the stages in tick order, then the simulator steps."""
        k = self.sim.step_index
        base = k * TICKS_PER_STEP
        sample = self.sim.sensors()
        tick = base + _SIM_OUT
        self._send('imu', tick, k, sample)
        self._send('position', tick, k, sample.position)
        self._send('velocity', tick, k, sample.velocity)
        self._send('motor_speeds', tick, k, sample.rotor_speeds)
        for stage in self.stages:
            self._run(stage, base + stage.tick)
        for delivery in self.links[('motor_command', 'sim')].receive(base + _SIM_STEP):
            step, command = delivery.message
            if self._command is None or step > self._command[0]:
                self._command = (step, command)  # newest by stamp: a late one is stale
        if self._command is None:
            speeds = self.sim.motor_command  # none yet: the sim holds its trim command
            self._log_step(None, speeds)
        else:
            speeds = self._command[1].speeds
            self._log_step(self._command[1], speeds)
        self.sim.step(speeds)

    def _log_step(self, command: _Command | None, speeds: np.ndarray) -> None:
        t = self.sim.t
        if command is None:
            nan3 = np.full(3, np.nan)
            est = EstimatedState(t=t, position=nan3, velocity=nan3, euler=nan3,
                                 euler_rates=nan3, body_rates=nan3)
            wrench = Wrench(t=t, thrust=math.nan, torque=nan3)
            achieved, fault = np.full(4, np.nan), FaultEstimate(t=t)
        else:
            est, wrench, achieved, fault = (command.est, command.wrench, command.achieved,
                                            command.fault)
        if self._setpoint is None:
            self._setpoint = Setpoint(t=t, position=np.full(3, np.nan))
        self._log(t, est, wrench, achieved, speeds, fault)

    # --- counters -------------------------------------------------------------------------
    @property
    def transport_counts(self) -> dict[str, int]:
        """Messages sent, dropped, delayed and duplicated over every link so far."""
        total = {'sent': 0, 'drop': 0, 'delay': 0, 'duplicate': 0}
        for channel in self.links.values():
            for key, value in channel.counts.items():
                total[key] += value
        return total

    @property
    def stage_counts(self) -> dict[str, dict[str, int]]:
        """Per stage, StepSync's counts: primaries ignored (duplicate), stale steps.

        'duplicate': primaries that repeat or are older than a step already computed;
        'stale': steps computed with a secondary that was not of the expected step.
        """
        return {stage.name: {'duplicate': stage.sync.duplicate_count,
                             'stale': stage.sync.stale_count} for stage in self.stages}
