"""attitude_controller node: desired-dynamics attitude loop (Fig. 6).

odom(k) + attitude_setpoint(k) -> rate_setpoint(k+1); on its first step it also publishes a
trim rate setpoint for k (zero rates, hover thrust) so that the chain can start.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from sensor_msgs.msg import JointState

from quadftc_ros.core.attitude_control import AttitudeControlConfig, AttitudeController
from quadftc_ros.core.types import AttitudeSetpoint, EstimatedState, RateSetpoint
from quadftc_ros.nodes import conversions as conv
from quadftc_ros.nodes.common import RELIABLE_QOS, ParamSpec, run_node
from quadftc_ros.nodes.control_common import LockstepControllerNode

PARAMETERS = (
    ParamSpec('gain', [6.0, 6.0, 2.5], 'desired-dynamics gain per Euler angle [1/s]', 1e-3,
              49.0, 3),
    ParamSpec('rate_limit', [3.5, 3.5, 1.5], 'body-rate command bound [rad/s]', 1e-3, 50.0, 3),
    ParamSpec('delay_steps', 1, 'transport delay compensated by prediction [steps]', 0, 10),
    ParamSpec('feedforward', True, 'add the setpoint Euler-rate feed-forward'),
)


class AttitudeControllerNode(LockstepControllerNode):
    """Thin shell around core/attitude_control.AttitudeController."""

    PARAMETERS = PARAMETERS
    SECONDARY = {'attitude_setpoint': 0}
    OPTIONAL = ('attitude_setpoint',)
    SECONDARY_TOPICS = {'attitude_setpoint': '/control/attitude_setpoint'}

    def __init__(self) -> None:
        super().__init__('attitude_controller')
        self._pub = self.create_publisher(JointState, '/control/rate_setpoint', RELIABLE_QOS)
        self.create_subscription(JointState, '/control/attitude_setpoint', self._on_sp,
                                 self.input_qos)

    def make_cores(self) -> None:
        """Build the attitude loop from the parameters."""
        self.loop = AttitudeController(AttitudeControlConfig.from_dict(self.params),
                                       self.nominal)

    def reset_cores(self) -> None:
        """Episode change."""
        self.loop.reset()

    def _on_sp(self, msg: JointState) -> None:
        self.push_message('attitude_setpoint', msg, conv.attitude_setpoint_from_msg,
                          'attitude setpoint')

    def compute(self, step: int, est: EstimatedState, secondary: dict[str, Any],
                first: bool) -> None:
        """odom(k) + attitude_setpoint(k) -> rate_setpoint(k+1) (and trim for k at start)."""
        t = self.time_of(step)
        hover = self.nominal.weight
        if first:
            trim = RateSetpoint(t=t, body_rates=np.zeros(3), thrust=hover)
            self.outputs.publish(self._pub, conv.rate_setpoint_to_msg(trim))
        hold = AttitudeSetpoint(t=t, euler=np.array([0.0, 0.0, est.euler[2]]), thrust=hover)
        sp, armed = secondary.get('attitude_setpoint') or (hold, True)
        out = self.loop.update(t, est, sp)
        out.t = self.time_of(step + 1)
        self.outputs.publish(self._pub, conv.rate_setpoint_to_msg(out, armed=armed))


def main(args=None) -> int:
    """Entry point of ``ros2 run quadftc_ros attitude_controller``."""
    return run_node(AttitudeControllerNode, args)
