"""The base of the odom-driven nodes (three controllers, FDI, supervisor): a StepNode on /ekf/odom.

odom(k) (parameter ``odom_topic``) is the primary input, decoded straight into an
EstimatedState; a step whose estimate is flagged invalid is skipped. Everything else (the
secondary inputs, continuity counters, trim, episode reset, republish cascade) is
nodes/step_node.StepNode.
"""

from __future__ import annotations

from typing import Any

from nav_msgs.msg import Odometry

from quadftc_ros import wire
from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.params import SAMPLE_TIME
from quadftc_ros.core.types import EstimatedState
from quadftc_ros.nodes.common import ParamSpec
from quadftc_ros.nodes.step_node import StepInput, StepNode

__all__ = ['BASE_PARAMETERS', 'OdomDrivenNode', 'LockstepControllerNode']

#: Parameters every odom-driven node has (the core's gains come on top); the first three
#: fix the node's structure and are read-only.
BASE_PARAMETERS = (
    ParamSpec('airframe_file', '', "airframe YAML ('' = the package's), nominal section used",
              read_only=True),
    SAMPLE_TIME,
    ParamSpec('odom_topic', '/ekf/odom', 'state estimate input (nav_msgs/Odometry)',
              read_only=True),
    *StepNode.base_parameters(),
)


class OdomDrivenNode(StepNode):
    """A StepNode whose primary input is the state estimate odom(k)."""

    def __init__(self, name: str, **node_options: Any) -> None:
        self.nominal = None
        super().__init__(name, BASE_PARAMETERS, **node_options)

    def primary_input(self) -> StepInput:
        """odom(k) triggers step k."""
        return StepInput('', Odometry, self.params['odom_topic'], wire.odometry_to_estimated_state,
                         what='odometry')

    def make_cores(self) -> None:
        """Loads the nominal airframe once; subclasses build their cores after it."""
        if self.nominal is None:
            self.nominal = load_airframe(self.params['airframe_file'] or None, 'nominal')

    def usable(self, primary: EstimatedState) -> bool:
        """An estimate the EKF flagged invalid is not computed on."""
        return bool(primary.valid)


#: The controllers' name for the same base.
LockstepControllerNode = OdomDrivenNode
