"""ekf node: the project's estimator (core/ekf.py) on the simulator's sensor topics.

Computes odom(k) from imu(k) + position(k) + velocity(k) + motor_speeds(k), all stamped
with step k (docs/architecture.md pipelining), and publishes /ekf/odom stamped k.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

from geometry_msgs.msg import PointStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import UInt32

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.ekf import EkfConfig, Estimator
from quadftc_ros.core.step_sync import StepSync
from quadftc_ros.nodes import conversions as conv
from quadftc_ros.nodes.common import (
    LATCHED_QOS,
    RELIABLE_QOS,
    ParamSpec,
    StepOutputs,
    declare_parameters,
    run_node,
    step_input_qos,
)

__all__ = ['EkfNode', 'main']

_DEFAULTS = EkfConfig()
P = ParamSpec
PARAMETERS = (
    P('airframe_file', '', "airframe YAML ('' = the package's), nominal section used",
      read_only=True),
    P('lockstep', True, 'compute when all sensors of a step are in (else on imu arrival)',
      read_only=True),
    P('input_timeout', 0.5, 'wall time before computing with stale inputs [s]', 0.01, 60.0,
      read_only=True),
    # Numbers the steps of the stamps (lockstep): fixed for the node's life, like the
    # controllers' ts; the filter itself uses the stamp differences.
    P('period', 0.01, 'nominal sensor step Ts [s]', 1e-4, 1.0, read_only=True),
    P('max_dt', _DEFAULTS.max_dt, 'longer sample gaps are counted stale [s]', 1e-3, 10.0),
    P('gyro_std', _DEFAULTS.gyro_std, 'R: gyro noise sigma [rad/s]', 1e-6, 1.0),
    P('attitude_std', _DEFAULTS.attitude_std, 'R: AHRS roll/pitch sigma [rad]', 1e-6, 1.0),
    P('yaw_std', _DEFAULTS.yaw_std, 'R: AHRS yaw sigma [rad]', 1e-6, 1.0),
    P('altimeter_std', _DEFAULTS.altimeter_std, 'R: altimeter sigma [m]', 1e-6, 10.0),
    P('position_std', _DEFAULTS.position_std, 'R: GNSS x, y sigma [m]', 1e-6, 100.0),
    P('velocity_std', _DEFAULTS.velocity_std, 'R: GNSS vx, vy sigma [m/s]', 1e-6, 10.0),
    P('vertical_velocity_std', _DEFAULTS.vertical_velocity_std, 'R: GNSS vz sigma [m/s]',
      1e-6, 10.0),
    P('angular_accel_std', _DEFAULTS.angular_accel_std,
      'Q: white angular acceleration [rad/s^2]', 1e-6, 100.0),
    P('disturbance_walk_std', _DEFAULTS.disturbance_walk_std,
      'Q: random walk of d_p, d_q, d_r [rad/s^2/sqrt(s)]', 1e-6, 100.0),
    P('vertical_accel_std', _DEFAULTS.vertical_accel_std, 'Q: white z accel [m/s^2]',
      1e-6, 100.0),
    P('vertical_disturbance_walk_std', _DEFAULTS.vertical_disturbance_walk_std,
      'Q: random walk of d_z [m/s^2/sqrt(s)]', 1e-6, 100.0),
    P('horizontal_accel_std', _DEFAULTS.horizontal_accel_std,
      'Q: white horizontal accel [m/s^2]', 1e-6, 100.0),
    P('horizontal_bias_walk_std', _DEFAULTS.horizontal_bias_walk_std,
      'Q: random walk of bx, by [m/s^2/sqrt(s)]', 1e-6, 100.0),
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
_SECONDARY = ('position', 'velocity', 'motor_speeds')


class EkfNode(Node):
    """Thin shell: sensor messages -> SensorSample -> Estimator.update -> /ekf/odom."""

    def __init__(self) -> None:
        super().__init__('ekf')
        self.params: dict[str, Any] = declare_parameters(self, PARAMETERS, self._on_change)
        nominal = load_airframe(self.params['airframe_file'] or None, 'nominal')
        self.estimator = Estimator(self._config(self.params), nominal)
        self._sync = StepSync({name: 0 for name in _SECONDARY},
                              lockstep=bool(self.params['lockstep']),
                              timeout_s=float(self.params['input_timeout']))
        self._episode: int | None = None
        self.rejected = 0
        self._outputs = StepOutputs()  # republish cascade (nodes/common.StepOutputs)
        self._pub = self.create_publisher(Odometry, '/ekf/odom', RELIABLE_QOS)
        sub = self.create_subscription
        # First, so that when a reset and the new step's sensors are ready together the
        # executor takes the episode change first.
        sub(UInt32, '/sim/episode', self._on_episode, LATCHED_QOS)
        qos = step_input_qos(bool(self.params['lockstep']))  # fixed at start-up
        sub(Imu, '/sim/imu', self._on_imu, qos)
        sub(PointStamped, '/sim/position', lambda m: self._on_secondary('position', m), qos)
        sub(Vector3Stamped, '/sim/velocity', lambda m: self._on_secondary('velocity', m), qos)
        sub(JointState, '/sim/motor_speeds', lambda m: self._on_secondary('motor_speeds', m),
            qos)
        # Steady-clock timer only for the stale-input timeout; never paces computation.
        self.create_timer(0.02, self._poll, clock=Clock(clock_type=ClockType.STEADY_TIME))

    @staticmethod
    def _config(params: dict[str, Any]) -> EkfConfig:
        return EkfConfig.from_dict({k: v for k, v in params.items() if k in _CONFIG_KEYS})

    def _on_change(self, changes: dict[str, Any]) -> str | None:
        try:
            config = self._config({**self.params, **changes})
        except ValueError as error:
            return str(error)
        self.params.update(changes)
        self.estimator.set_config(config)
        return None

    def _step(self, stamp) -> int:
        return conv.step_from_stamp(stamp, float(self.params['period']))

    def _on_episode(self, msg: UInt32) -> None:
        if self._episode is not None and msg.data != self._episode:
            self.estimator.reset()
            self._sync.reset()
            self._outputs.clear()
        self._episode = msg.data

    def _on_imu(self, msg: Imu) -> None:
        step = self._step(msg.header.stamp)
        if self._outputs.pass_on_duplicate(step, bool(self.params['lockstep'])):
            return  # the sim is republishing a step: passed on
        self._sync.push_primary(step, msg, time.monotonic())
        self._poll()

    def _on_secondary(self, name: str, msg) -> None:
        self._sync.push_secondary(name, self._step(msg.header.stamp), msg)
        self._poll()

    def _poll(self) -> None:
        for ready in self._sync.poll(time.monotonic()):
            position, velocity, speeds = (ready.secondary[name] for name in _SECONDARY)
            if position is None or velocity is None or speeds is None:
                continue  # a sensor stream has never arrived: nothing to fuse yet
            try:
                sample = conv.sensor_sample_from_msgs(ready.primary, position, velocity,
                                                      speeds)
                est = self.estimator.update(sample, sample.rotor_speeds)
            except ValueError as error:  # includes conv.MessageError
                self.rejected += 1
                self.get_logger().warning(f'step {ready.step}: sample rejected: {error}',
                                          throttle_duration_sec=1.0)
                continue
            self._outputs.begin(ready.step)
            self._outputs.publish(self._pub, conv.estimated_state_to_odometry(est))


def main(args=None) -> int:
    """Entry point of ``ros2 run quadftc_ros ekf``."""
    return run_node(EkfNode, args)
