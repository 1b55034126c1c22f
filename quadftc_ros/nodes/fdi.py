"""fdi node: the rotor-fault detector (core/fdi.py) on /ekf/odom and /control/wrench.

Computes fdi_status(k) from odom(k) and the wrench commanded at step k-1 (docs/architecture.md
pipelining) and publishes /fdi/status every step (one DiagnosticStatus per motor, GRAPH.md),
and /diagnostics once per ``diagnostics_period`` of sim time and at once on a detection.
Detections stay latched until /fdi/clear (std_srvs/Trigger, its response names what it
cleared) or a new /sim/episode. In realtime mode it also takes /sim/motor_speeds, every
message on arrival (not through the step synchroniser, which hands in one per computed
step): the detector tests on the measured rotor speeds whatever happened to the commands
(docs/fdi.md, "Measured rotor speeds").

Size: a little over ~150 lines: the /fdi/clear service and the realtime motor-speed input;
the detection itself is core/fdi.py.
"""

from __future__ import annotations

import math
import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from quadftc_ros import wire
from quadftc_ros.core.fdi import FaultDetector, FdiConfig
from quadftc_ros.core.step_sync import step_index
from quadftc_ros.core.types import EstimatedState, FaultEstimate, Wrench
from quadftc_ros.nodes.common import RELIABLE_QOS, ParamSpec, run_node
from quadftc_ros.nodes.control_common import OdomDrivenNode
from quadftc_ros.nodes.step_node import StepInput

__all__ = ['FdiNode', 'clear_message', 'main']

_DEFAULTS = FdiConfig()
_NO_WRENCH = 'no wrench before the first one'
P = ParamSpec
PARAMETERS = (
    P('p_threshold_dps', math.degrees(_DEFAULTS.p_threshold),
      'roll-rate residual threshold [deg/s per sample]', 0.01, 1000.0, limit='fdi_threshold'),
    P('q_threshold_dps', math.degrees(_DEFAULTS.q_threshold),
      'pitch-rate residual threshold [deg/s per sample]', 0.01, 1000.0,
      limit='fdi_threshold'),
    P('command_change_gain', _DEFAULTS.command_change_gain,
      'threshold widening per commanded rate change [-]', 0.0, 100.0),
    P('magnitude_samples', _DEFAULTS.magnitude_samples,
      'residual samples for Eqs 48-49 (largest kept) [-]', 1, 100),
    P('min_thrust', _DEFAULTS.min_thrust, 'floor of T_i in Eqs 48-49 [N]', 1e-3, 100.0),
    P('settle_samples', _DEFAULTS.settle_samples,
      'samples after a reset before detection is armed [-]', 0, 10000),
    P('diagnostics_period', 1.0, '/diagnostics republish period [s sim]', 0.01, 3600.0),
    P('realtime_hold_steps', 3, 'realtime mode: how many steps old the command the motors '
      'run on may be (a lost or late command) [-]; lockstep uses 0', 0, 20),
    P('speed_noise_std', _DEFAULTS.speed_noise_std, 'realtime mode: noise sigma of '
      '/sim/motor_speeds (ESC telemetry), widens the measured-speed threshold [rad/s]',
      0.0, 20.0),
)


class FdiNode(OdomDrivenNode):
    """Thin shell: odom(k) + wrench(k-1) -> FaultDetector.update -> /fdi/status."""

    PARAMETERS = PARAMETERS

    def __init__(self, **node_options: Any) -> None:
        self.detector: FaultDetector | None = None
        super().__init__('fdi', **node_options)
        self._pub_status = self.publisher(DiagnosticArray, '/fdi/status')
        self._pub_diag = self.publisher(DiagnosticArray, '/diagnostics')
        self.create_service(Trigger, '/fdi/clear', self._on_clear)
        self._last_diag_t = -math.inf
        self._detected_before = 0
        if not self.lockstep:
            # Every message, also of steps whose odom never comes (so not a StepSync
            # secondary); lockstep applies every command at its step and needs none.
            self.create_subscription(JointState, '/sim/motor_speeds', self._on_speeds,
                                     RELIABLE_QOS, raw=True)

    def _on_speeds(self, data: bytes) -> None:
        """/sim/motor_speeds(k) -> FaultDetector.add_rotor_speeds(k, speeds)."""
        try:
            step = step_index(wire.stamp_ns(data), self.period)
            _, speeds = wire.speeds_from_joint_state(data)
            if step >= self._episode_start:  # else of the episode before a reset
                self.detector.add_rotor_speeds(step, speeds)
        except ValueError as error:  # includes wire.MessageError
            self.get_logger().warning(f'dropping motor speeds: {error}',
                                      throttle_duration_sec=1.0)

    def secondary_inputs(self) -> tuple[StepInput, ...]:
        """wrench(k-1), the generalised inputs the rate loop sent one step earlier."""
        return (StepInput('wrench', WrenchStamped, '/control/wrench', wire.wrench_from_msg,
                          offset=-1, optional=True, before_first=_NO_WRENCH, what='wrench'),)

    def _config(self) -> FdiConfig:
        params = {k: v for k, v in self.params.items() if k != 'realtime_hold_steps'}
        # Lockstep applies every command at its own step; in realtime the sim flies on
        # with its newest command when one is late or lost (docs/fdi.md, "Timing faults").
        params['hold_steps'] = 0 if self.lockstep else int(self.params['realtime_hold_steps'])
        return FdiConfig.from_node_parameters(params)

    def make_cores(self) -> None:
        """Build the detector at start-up."""
        super().make_cores()
        self.detector = FaultDetector(self._config(), self.nominal)

    def configure_cores(self) -> None:
        """New thresholds and noise settings; history and detections kept (set_config)."""
        self.detector.set_config(self._config())

    def reset_cores(self) -> None:
        """New episode: forget history and detections."""
        self.detector.reset()
        self._last_diag_t = -math.inf
        self._detected_before = 0

    def _on_clear(self, request: Trigger.Request, response: Trigger.Response):
        cleared = self.detector.clear()
        self._detected_before = 0
        response.success, response.message = True, clear_message(cleared)
        return response

    def compute(self, step: int, est: EstimatedState, secondary: dict[str, Any],
                first: bool) -> None:
        """odom(k) + wrench(k-1) -> fdi_status(k) (+ /diagnostics when due)."""
        wrench = secondary.get('wrench')
        wrench = wrench if isinstance(wrench, Wrench) else None
        # The stamps decide whether odom(k) and wrench(k-1) are a pair (core/fdi.py): a
        # late, lost, duplicated or mispaired sample is skipped, never tested.
        wrench_step = None if wrench is None else round(wrench.t / self.period)
        fault = self.detector.update(est, wrench, step=step, wrench_step=wrench_step)
        timing = self.detector.last_timing
        if timing:
            self.get_logger().info(f'step {step}: sample skipped ({timing})',
                                   throttle_duration_sec=1.0)
        msg = wire.fault_estimate_to_diagnostics(fault, extra=(
            ('timing', timing or 'ok'), ('timing_skips', str(self.detector.timing_skips)),
            ('measured_tests', str(self.detector.measured_tests))))
        self.outputs.publish(self._pub_status, msg)
        detected = int(fault.detected.sum())
        due = fault.t - self._last_diag_t >= float(self.params['diagnostics_period']) - 1e-9
        if due or detected != self._detected_before:
            self._pub_diag.publish(msg)
            self._last_diag_t = fault.t
        if detected > self._detected_before:
            self.get_logger().warning(
                f'rotor fault detected at t={fault.t:.3f} s: effectiveness '
                f'{[round(float(e), 3) for e in fault.effectiveness]}')
        self._detected_before = detected


def clear_message(cleared: FaultEstimate | None) -> str:
    """The /fdi/clear response: what was un-latched, with its estimate and detection time.

    e.g. 'FDI detections cleared at t=2.340 s: motor_2 (effectiveness 0.600, detected at
    1.010 s)'; a fault still there is reported again with a later detected_at.
    """
    if cleared is None:
        return 'FDI detections cleared: none was latched'
    motors = ', '.join(
        f'motor_{i + 1} (effectiveness {cleared.effectiveness[i]:.3f}, detected at '
        f'{cleared.detected_at[i]:.3f} s)' for i in range(4) if cleared.detected[i])
    return f'FDI detections cleared at t={cleared.t:.3f} s: {motors}'


def main(args=None) -> int:
    """Entry point of ``ros2 run quadftc_ros fdi``."""
    return run_node(FdiNode, args)


if __name__ == '__main__':
    sys.exit(main())
