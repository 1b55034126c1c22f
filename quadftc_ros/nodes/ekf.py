"""ekf node: the project's estimator (core/ekf.py) on the simulator's sensor topics.

Computes odom(k) from imu(k) + position(k) + velocity(k) + motor_speeds(k), all stamped
with step k (docs/architecture.md pipelining), and publishes /ekf/odom stamped k. The step
is triggered by motor_speeds(k), the last of the four the sim publishes.

Size: a little over ~150 lines: the parameter table and the lockstep/realtime input wiring;
the estimation itself is core/ekf.py.
"""

from __future__ import annotations

import dataclasses
import sys
from typing import Any

from geometry_msgs.msg import PointStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, JointState

from quadftc_ros import wire
from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.ekf import EkfConfig, Estimator
from quadftc_ros.nodes.common import ParamSpec, run_node
from quadftc_ros.nodes.step_node import StepInput, StepNode

__all__ = ['EkfNode', 'main']

_DEFAULTS = EkfConfig()
P = ParamSpec
#: ``limit``: the safe range (core/live_limits.py): R within 1/3..3 x the sensor model's
#: sigma, Q between the NEES-tuned value / 3 and what the airframe can produce.
PARAMETERS = (
    P('airframe_file', '', "airframe YAML ('' = the package's), nominal section used",
      read_only=True),
    # Numbers the steps of the stamps (lockstep): fixed for the node's life, like the
    # controllers' ts; the filter itself uses the stamp differences.
    P('period', 0.01, 'nominal sensor step Ts [s]', 1e-4, 1.0, read_only=True),
    P('max_dt', _DEFAULTS.max_dt, 'longer sample gaps are counted stale [s]', 1e-3, 10.0),
    P('gyro_std', _DEFAULTS.gyro_std, 'R: gyro noise sigma [rad/s]', 1e-6, 1.0, limit='ekf_gyro'),
    P('attitude_std', _DEFAULTS.attitude_std, 'R: AHRS roll/pitch sigma [rad]', 1e-6, 1.0,
      limit='ekf_attitude'),
    P('yaw_std', _DEFAULTS.yaw_std, 'R: AHRS yaw sigma [rad]', 1e-6, 1.0, limit='ekf_attitude'),
    P('altimeter_std', _DEFAULTS.altimeter_std, 'R: altimeter sigma [m]', 1e-6, 10.0,
      limit='ekf_altimeter'),
    P('position_std', _DEFAULTS.position_std, 'R: GNSS x, y sigma [m]', 1e-6, 100.0,
      limit='ekf_position'),
    P('velocity_std', _DEFAULTS.velocity_std, 'R: GNSS vx, vy sigma [m/s]', 1e-6, 10.0,
      limit='ekf_velocity'),
    P('vertical_velocity_std', _DEFAULTS.vertical_velocity_std, 'R: GNSS vz sigma [m/s]',
      1e-6, 10.0, limit='ekf_velocity'),
    P('angular_accel_std', _DEFAULTS.angular_accel_std,
      'Q: white angular acceleration [rad/s^2]', 1e-6, 100.0,
      limit='ekf_q:angular_accel_std'),
    P('disturbance_walk_std', _DEFAULTS.disturbance_walk_std,
      'Q: random walk of d_p, d_q, d_r [rad/s^2/sqrt(s)]', 1e-6, 100.0,
      limit='ekf_q:disturbance_walk_std'),
    P('vertical_accel_std', _DEFAULTS.vertical_accel_std, 'Q: white z accel [m/s^2]',
      1e-6, 100.0, limit='ekf_q:vertical_accel_std'),
    P('vertical_disturbance_walk_std', _DEFAULTS.vertical_disturbance_walk_std,
      'Q: random walk of d_z [m/s^2/sqrt(s)]', 1e-6, 100.0,
      limit='ekf_q:vertical_disturbance_walk_std'),
    P('horizontal_accel_std', _DEFAULTS.horizontal_accel_std,
      'Q: white horizontal accel [m/s^2]', 1e-6, 100.0,
      limit='ekf_q:horizontal_accel_std'),
    P('horizontal_bias_walk_std', _DEFAULTS.horizontal_bias_walk_std,
      'Q: random walk of bx, by [m/s^2/sqrt(s)]', 1e-6, 100.0,
      limit='ekf_q:horizontal_bias_walk_std'),
    P('onset_gate_sigma', _DEFAULTS.onset_gate_sigma, 'torque-onset gate [sigmas]', 1.0,
      100.0),
    P('onset_accel_std', _DEFAULTS.onset_accel_std, 'onset variance added [rad/s^2]', 1e-3,
      1e4),
    P('initial_angle_std', _DEFAULTS.initial_angle_std, 'P0 angles [rad]', 1e-6, 10.0),
    P('initial_rate_std', _DEFAULTS.initial_rate_std, 'P0 rates [rad/s]', 1e-6, 10.0),
    P('initial_position_std', _DEFAULTS.initial_position_std, 'P0 position [m]', 1e-6, 1e3),
    P('initial_velocity_std', _DEFAULTS.initial_velocity_std, 'P0 velocity [m/s]', 1e-6,
      1e3),
    P('initial_disturbance_std', _DEFAULTS.initial_disturbance_std,
      'P0 disturbances [rad/s^2]', 1e-6, 1e3),
    P('max_blind_steps', _DEFAULTS.max_blind_steps, 'steps without gyro -> invalid [-]', 1,
      10000),
)
_CONFIG_KEYS = {item.name for item in dataclasses.fields(EkfConfig)}


def _keep(data: bytes) -> bytes:
    return data  # decoded together with the step's other sensors (wire.sensor_sample)


class EkfNode(StepNode):
    """Thin shell: the step's four sensor messages -> Estimator.update -> /ekf/odom."""

    PARAMETERS = PARAMETERS
    period_parameter = 'period'

    def __init__(self, **node_options: Any) -> None:
        super().__init__('ekf', StepNode.base_parameters(), **node_options)
        self.rejected = 0
        self._pub = self.publisher(Odometry, '/ekf/odom')

    def primary_input(self) -> StepInput:
        """motor_speeds(k) triggers step k: the last of the four the sim publishes.

        In lockstep the step waits for all four anyway; in realtime it computes on the
        primary's arrival with the newest of the others, and with the IMU as the trigger
        (published first) nearly every step fused the previous step's position, velocity
        and rotor speeds (measured: 2974 of 3001 steps stale under a CPU burner).
        """
        return StepInput('', JointState, '/sim/motor_speeds', _keep, what='motor speeds')

    def secondary_inputs(self) -> tuple[StepInput, ...]:
        """imu(k), position(k), velocity(k), kept as bytes once their frame is checked.

        A message in another frame is dropped on arrival (counted in the input report) and
        the step uses the sim's own; kept unchecked, one arriving after the sim's own took
        its place (a secondary's newest copy is the one used), the step's sample was then
        rejected at the compute (no odom for that step) and the drop counted nowhere.
        """
        return (StepInput('imu', Imu, '/sim/imu', wire.frame_checked('imu')),
                StepInput('position', PointStamped, '/sim/position',
                          wire.frame_checked('position')),
                StepInput('velocity', Vector3Stamped, '/sim/velocity',
                          wire.frame_checked('velocity')))

    @staticmethod
    def _config(params: dict[str, Any]) -> EkfConfig:
        return EkfConfig.from_dict({k: v for k, v in params.items() if k in _CONFIG_KEYS})

    def make_cores(self) -> None:
        """The estimator at start-up."""
        nominal = load_airframe(self.params['airframe_file'] or None, 'nominal')
        self.estimator = Estimator(self._config(self.params), nominal)

    def configure_cores(self) -> None:
        """New noise settings; the state and covariance are kept (set_config)."""
        self.estimator.set_config(self._config(self.params))

    def reset_cores(self) -> None:
        """Episode change: back to the prior."""
        self.estimator.reset()

    def compute(self, step: int, primary: bytes, secondary: dict[str, Any],
                first: bool) -> None:
        """sensors(k) -> odom(k)."""
        imu, position, velocity = (secondary[name] for name in ('imu', 'position', 'velocity'))
        if imu is None or position is None or velocity is None:
            return  # a sensor stream has never arrived: nothing to fuse yet
        try:
            sample = wire.sensor_sample_from_msgs(imu, position, velocity, primary)
            est = self.estimator.update(sample, sample.rotor_speeds)
        except ValueError as error:  # includes wire.MessageError
            self.rejected += 1
            self.get_logger().warning(f'step {step}: sample rejected: {error}',
                                      throttle_duration_sec=1.0)
            return
        self.outputs.publish(self._pub, wire.estimated_state_to_odometry(est))


def main(args=None) -> int:
    """Entry point of ``ros2 run quadftc_ros ekf``."""
    return run_node(EkfNode, args)


if __name__ == '__main__':
    sys.exit(main())
