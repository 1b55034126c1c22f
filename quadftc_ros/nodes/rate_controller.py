"""rate_controller node: adaptive NDI (or PID) body-rate loop + fault-aware mixer.

Computes motor_command(k) and wrench(k) from odom(k), rate_setpoint(k) and fdi_status(k-1)
(docs/architecture.md pipelining). Motors stop when the rate setpoint says disarmed.
"""

from __future__ import annotations

import sys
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
from quadftc_ros.core.params import config_specs
from quadftc_ros.core.pid_rate_control import PidRateConfig
from quadftc_ros.core.rate_control import (
    RATE_CONTROLLERS,
    AdaptiveNdiConfig,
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
    *config_specs(AdaptiveNdiConfig, PidRateConfig, CompleteLossConfig, MixerConfig,
                  exclude=('ts',)),  # the gains: written once, on the core configs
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


if __name__ == '__main__':
    sys.exit(main())
