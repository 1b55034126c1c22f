"""rate_controller node: adaptive NDI (or PID) body-rate loop + fault-aware mixer.

Computes motor_command(k) and wrench(k) from odom(k), rate_setpoint(k) and fdi_status(k-1)
(docs/architecture.md pipelining). Motors stop when the rate setpoint says disarmed.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from quadftc_ros import wire
from quadftc_ros.core.complete_loss import (
    CompleteLossConfig,
    ThreeRotorController,
)
from quadftc_ros.core.mixer import Mixer, MixerConfig
from quadftc_ros.core.rate_control import (
    RATE_CONTROLLERS,
    REFERENCE_MODELS,
    make_rate_controller,
)
from quadftc_ros.core.rate_loop import rate_loop_and_mix
from quadftc_ros.core.types import EstimatedState, FaultEstimate, RateSetpoint
from quadftc_ros.nodes.common import ParamSpec, run_node
from quadftc_ros.nodes.control_common import OdomDrivenNode
from quadftc_ros.nodes.step_node import StepInput

P = ParamSpec
PARAMETERS = (
    P('rate_controller', 'adaptive_ndi', 'rate-loop law', choices=tuple(RATE_CONTROLLERS),
      read_only=True),  # another law is another state: the node's structure
    P('use_fdi', True, 'wait for /fdi/status every step and mix for the identified faults '
      '(false: no fdi node in the graph, healthy mixing, as in the paper Fig. 7)',
      read_only=True),  # the step's inputs: the node's structure
    P('ndi_reference_time_constant', [0.1, 0.1, 0.15], 'reference model tau_m [s] '
      '(its pole; double pole for second_order)', 1e-3, 10.0, 3, limit='reference_tau'),
    P('ndi_reference_model', ['first_order', 'first_order', 'first_order'],
      'reference model per axis (second_order follows a ramping rate command without lag)',
      length=3, choices=REFERENCE_MODELS),
    P('ndi_c2_poles', [0.86, 0.3], 'roots of C2(z^-1) [-] (1/C2 must be SPR)', -0.999,
      0.999, 2),
    P('ndi_k_m', 0.0, 'feedback gain k_m of Eq 25 [-]', -0.999, 0.999),
    P('ndi_delta_filter', 0.3, 'weight of the newest Delta sample [-]', 1e-3, 1.0),
    P('ndi_delta_limit', 2.0, 'bound on |Delta_hat| [rad/s per step]', 1e-3, 100.0),
    P('pid_kp', [12.0, 12.0, 6.0], 'PID proportional gain [1/s]', 0.0, 1e3, 3),
    P('pid_ki', [20.0, 20.0, 5.0], 'PID integral gain [1/s^2]', 0.0, 1e4, 3),
    P('pid_kd', [0.1, 0.1, 0.0], 'PID derivative gain [-]', 0.0, 10.0, 3),
    P('pid_integrator_limit', [0.5, 0.5, 0.5], 'PID integrator bound [rad]', 1e-6, 10.0, 3),
    P('pid_derivative_cutoff_hz', 20.0, 'PID derivative filter cutoff [Hz]', 0.1, 1e3),
    P('torque_limit', [2.0, 2.0, 0.4], 'torque demand bound [N m]', 1e-6, 100.0, 3,
      limit='torque_limit'),
    P('yaw_damping_time_constant', 1.0, 'spin damping when yaw is given up [s]', 0.01, 100.0),
    P('complete_loss_effectiveness', 0.45, 'below: motor treated as lost (switched off, '
      'three-rotor law) [-]', 1e-3, 0.99),
    P('complete_loss_law', True, 'fly a lost rotor with the three-rotor reduced-attitude '
      'LQR (core/complete_loss.py); false: the ordinary cascade'),
    P('complete_loss_cone_deg', 10.0, 'primary axis lean from body z [deg]', 0.0, 44.9),
    P('complete_loss_rotor_inertia', 6.8e-5, 'rotor inertia J_T the law models [kg m^2]',
      0.0, 1e-2),
    P('complete_loss_direction_weight', 400.0, 'LQR weight on the direction error [-]',
      1e-6, 1e9),
    P('complete_loss_rate_weight', 0.25, 'LQR weight on the rate error [s^2]', 0.0, 1e9),
    P('complete_loss_torque_weight', 4.0, 'LQR weight on the torque [1/(N m)^2]', 1e-6, 1e9),
    P('complete_loss_design_discount', 3.0, 'LQR design discount sigma [1/s]', 0.0, 50.0),
    P('complete_loss_torque_limit', 1.0, 'three-rotor torque bound [N m]', 1e-3, 100.0,
      limit='three_rotor_torque'),
    P('complete_loss_max_tilt_deg', 5.0, 'steering of the spin axis towards the position '
      "loop's direction [deg] (0: held vertical)", 0.0, 59.9),
    P('complete_loss_steer_spin', [14.0, 19.0], 'spin [rad/s] over which steering ramps in',
      0.0, 1e3, 2),
    P('yaw_giveup_effectiveness', 0.45, 'below: yaw control given up [-]', 0.0, 1.0),
)


class RateControllerNode(OdomDrivenNode):
    """Thin shell around AdaptiveNdiRateController/PidRateController and Mixer."""

    PARAMETERS = PARAMETERS

    def __init__(self, **node_options: Any) -> None:
        super().__init__('rate_controller', **node_options)
        self._pub_cmd = self.publisher(JointState, '/control/motor_command')
        self._pub_wrench = self.publisher(WrenchStamped, '/control/wrench')

    def secondary_inputs(self) -> tuple[StepInput, ...]:
        """rate_setpoint(k), and fdi_status(k-1) when the graph has an FDI."""
        return (StepInput('rate_setpoint', JointState, '/control/rate_setpoint',
                          wire.rate_setpoint_from_msg, what='rate setpoint'),
                StepInput('fdi', DiagnosticArray, '/fdi/status',
                          wire.diagnostics_to_fault_estimate, offset=-1, optional=True,
                          before_first=FaultEstimate(t=0.0), what='fdi status'))

    def input_enabled(self, name: str) -> bool:
        """/fdi/status is expected only with use_fdi."""
        return name != 'fdi' or bool(self.params['use_fdi'])

    def make_cores(self) -> None:
        """Build the rate law, mixer and three-rotor law from the parameters."""
        super().make_cores()
        self.law = make_rate_controller(self.params['rate_controller'], self.params,
                                        self.nominal)
        self.mixer = Mixer(self.nominal, MixerConfig.from_dict(self.params))
        self.three_rotor = ThreeRotorController(CompleteLossConfig.from_dict(self.params),
                                                self.nominal)

    def configure_cores(self) -> None:
        """New gains for all three, their state kept; all validated before any is set."""
        law = type(self.law.config).from_dict(self.params)
        mixer = MixerConfig.from_dict(self.params)
        three_rotor = CompleteLossConfig.from_dict(self.params)
        self.law.set_config(law)
        self.mixer.set_config(mixer)
        self.three_rotor.set_config(three_rotor)

    def reset_cores(self) -> None:
        """Episode change: forget the adaptive state and the rotor-speed model."""
        self.law.reset()
        self.three_rotor.reset()

    def compute(self, step: int, est: EstimatedState, secondary: dict[str, Any],
                first: bool) -> None:
        """odom(k) + rate_setpoint(k) + fdi(k-1) -> motor_command(k), wrench(k)."""
        t = self.time_of(step)
        hover = RateSetpoint(t=t, body_rates=np.zeros(3), thrust=self.nominal.weight)
        sp, armed = secondary.get('rate_setpoint') or (hover, True)
        fault = (secondary.get('fdi') if self.params['use_fdi'] else None) or FaultEstimate(t=t)
        _, speeds = rate_loop_and_mix(t, sp, est.euler, est.body_rates, fault.effectiveness,
                                      armed, self.law, self.three_rotor, self.mixer)
        achieved = self.mixer.achieved_wrench(t)
        self.outputs.publish(self._pub_cmd, wire.joint_state_from_speeds(t, speeds))
        self.outputs.publish(self._pub_wrench, wire.wrench_to_msg(achieved))


def main(args=None) -> int:
    """Entry point of ``ros2 run quadftc_ros rate_controller``."""
    return run_node(RateControllerNode, args)
