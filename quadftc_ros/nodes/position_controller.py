"""position_controller node: velocity-form PID (Eq 40) + Eq 41 attitude/thrust.

odom(k) + aela_setpoint(k) -> attitude_setpoint(k+1); on its first step it also publishes a
trim attitude setpoint for k (level, hover thrust). With ``setpoint_source: waypoints`` the
setpoint comes from the waypoint parameters instead of /aela/setpoint (until the supervisor
runs): minimum-jerk segments and a constant heading rate, starting at the first step.
"""

from __future__ import annotations

import sys
from typing import Any

from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quadftc_ros import wire
from quadftc_ros.core.params import config_specs
from quadftc_ros.core.position_control import (
    PositionControlConfig,
    PositionController,
    WaypointReference,
)
from quadftc_ros.core.trim import hold_setpoint, trim_attitude_setpoint
from quadftc_ros.core.types import EstimatedState
from quadftc_ros.nodes.common import ParamSpec, run_node
from quadftc_ros.nodes.control_common import OdomDrivenNode
from quadftc_ros.nodes.step_node import StepInput

P = ParamSpec
PARAMETERS = (
    *config_specs(PositionControlConfig, exclude=('ts',)),  # the gains, on the core config
    P('setpoint_source', 'topic', 'where setpoints come from', choices=('topic', 'waypoints'),
      read_only=True),
    P('waypoints', [0.0, 0.0, 2.0], 'flat x, y, z list [m, map] (waypoints mode)',
      limit='waypoints'),
    P('waypoint_segment_s', 5.0, 'duration of each waypoint segment [s]', 0.1, 1e4),
    P('yaw_rate', 0.0, 'constant heading rate of the waypoint run [rad/s]', -3.0, 3.0),
)


class PositionControllerNode(OdomDrivenNode):
    """Thin shell around core/position_control.PositionController."""

    PARAMETERS = PARAMETERS

    def __init__(self, **node_options: Any) -> None:
        self._reference: WaypointReference | None = None
        self._run: tuple = ()  # (waypoints, segment, yaw rate) of the run in _reference
        super().__init__('position_controller', **node_options)
        self._pub = self.publisher(JointState, '/control/attitude_setpoint')

    def secondary_inputs(self) -> tuple[StepInput, ...]:
        """/aela/setpoint(k), only when setpoints come from the topic."""
        if self.params['setpoint_source'] != 'topic':
            return ()
        return (StepInput('setpoint', MultiDOFJointTrajectory, '/aela/setpoint',
                          wire.trajectory_to_setpoint, optional=True, what='setpoint'),)

    def make_cores(self) -> None:
        """Build the loop from the parameters and check the waypoint list."""
        super().make_cores()
        self._check_waypoints()
        self.loop = PositionController(PositionControlConfig.from_dict(self.params),
                                       self.nominal)
        self._reference = None

    def configure_cores(self) -> None:
        """New gains with the PID state kept; a changed waypoint run restarts from now."""
        self._check_waypoints()
        config = PositionControlConfig.from_dict(self.params)
        self.loop.set_config(config)
        run = (tuple(self.params['waypoints']), self.params['waypoint_segment_s'],
               self.params['yaw_rate'])
        if self._reference is not None and run != self._run:
            self._reference = None  # the next step starts the new run where the vehicle is

    def _check_waypoints(self) -> None:
        if len(self.params['waypoints']) % 3 != 0 or not self.params['waypoints']:
            raise ValueError('waypoints must be a non-empty flat list of x, y, z triples')

    def reset_cores(self) -> None:
        """Episode change: zero the PID and restart the waypoint run."""
        self.loop.reset()
        self._reference = None

    def trim(self, step: int, est: EstimatedState) -> None:
        """The chain's start: a level, hover-thrust attitude setpoint for k0 (core/trim.py)."""
        trim = trim_attitude_setpoint(self.time_of(step), est, self.nominal)
        self.outputs.publish(self._pub, wire.attitude_setpoint_to_msg(trim, True))

    def compute(self, step: int, est: EstimatedState, secondary: dict[str, Any],
                first: bool) -> None:
        """odom(k) + setpoint(k) -> attitude_setpoint(k+1)."""
        t = self.time_of(step)
        if self.params['setpoint_source'] == 'waypoints':
            if self._reference is None:
                self._run = (tuple(self.params['waypoints']),
                             self.params['waypoint_segment_s'], self.params['yaw_rate'])
                self._reference = WaypointReference(self.params['waypoints'], t0=t,
                                                    segment_s=self.params['waypoint_segment_s'],
                                                    yaw_rate=self.params['yaw_rate'],
                                                    yaw0=float(est.euler[2]))
            sp = self._reference(t)
        else:
            sp = secondary.get('setpoint') or hold_setpoint(t, est)
        out = self.loop.update(t, est, sp)
        out.t = self.time_of(step + 1)
        self.outputs.publish(self._pub, wire.attitude_setpoint_to_msg(out, sp.motors_armed))


def main(args=None) -> int:
    """Entry point of ``ros2 run quadftc_ros position_controller``."""
    return run_node(PositionControllerNode, args)


if __name__ == '__main__':
    sys.exit(main())
