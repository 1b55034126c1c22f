"""attitude_controller node: desired-dynamics attitude loop (Fig. 6).

odom(k) + attitude_setpoint(k) -> rate_setpoint(k+1); on its first step it also publishes a
trim rate setpoint for k (zero rates, hover thrust) so that the chain can start.
"""

from __future__ import annotations

import sys
from typing import Any

from sensor_msgs.msg import JointState

from quadftc_ros import wire
from quadftc_ros.core.attitude_control import AttitudeControlConfig, AttitudeController
from quadftc_ros.core.params import config_specs
from quadftc_ros.core.trim import trim_attitude_setpoint, trim_rate_setpoint
from quadftc_ros.core.types import EstimatedState
from quadftc_ros.nodes.common import run_node
from quadftc_ros.nodes.control_common import OdomDrivenNode
from quadftc_ros.nodes.step_node import StepInput

#: The gains: written once, on the core config (core/params.py).
PARAMETERS = config_specs(AttitudeControlConfig, exclude=('ts',))


class AttitudeControllerNode(OdomDrivenNode):
    """Thin shell around core/attitude_control.AttitudeController."""

    PARAMETERS = PARAMETERS

    def __init__(self, **node_options: Any) -> None:
        super().__init__('attitude_controller', **node_options)
        self._pub = self.publisher(JointState, '/control/rate_setpoint')

    def secondary_inputs(self) -> tuple[StepInput, ...]:
        """attitude_setpoint(k)."""
        return (StepInput('attitude_setpoint', JointState, '/control/attitude_setpoint',
                          wire.attitude_setpoint_from_msg, optional=True,
                          what='attitude setpoint'),)

    def make_cores(self) -> None:
        """Build the attitude loop from the parameters."""
        super().make_cores()
        self.loop = AttitudeController(AttitudeControlConfig.from_dict(self.params),
                                       self.nominal)

    def configure_cores(self) -> None:
        """New gains, applied from the next step."""
        self.loop.set_config(AttitudeControlConfig.from_dict(self.params))

    def reset_cores(self) -> None:
        """Episode change."""
        self.loop.reset()

    def trim(self, step: int, est: EstimatedState) -> None:
        """The chain's start: a hover rate setpoint for k0 (core/trim.py)."""
        trim = trim_rate_setpoint(self.time_of(step), self.nominal)
        self.outputs.publish(self._pub, wire.rate_setpoint_to_msg(trim, True))

    def compute(self, step: int, est: EstimatedState, secondary: dict[str, Any],
                first: bool) -> None:
        """odom(k) + attitude_setpoint(k) -> rate_setpoint(k+1)."""
        t = self.time_of(step)
        hold = (trim_attitude_setpoint(t, est, self.nominal), True)
        sp, armed = secondary.get('attitude_setpoint') or hold
        out = self.loop.update(t, est, sp)
        out.t = self.time_of(step + 1)
        self.outputs.publish(self._pub, wire.rate_setpoint_to_msg(out, armed))


def main(args=None) -> int:
    """Entry point of ``ros2 run quadftc_ros attitude_controller``."""
    return run_node(AttitudeControllerNode, args)


if __name__ == '__main__':
    sys.exit(main())
