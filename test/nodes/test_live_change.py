"""The one live-change policy, node by node: a gain set through rclpy keeps the core's state.

Each node is a real rclpy node in this process (its own context on an isolated domain);
the change goes through ``Node.set_parameters``, i.e. the same validation callbacks a
``ros2 param set`` reaches. After it, the node still holds the same core object, with its
learnt state, and the new value in its config; a structural parameter is read-only.
"""

from __future__ import annotations

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from quadftc_ros.core.types import RateSetpoint, SensorSample, Setpoint
from quadftc_ros.nodes.attitude_controller import AttitudeControllerNode
from quadftc_ros.nodes.ekf import EkfNode
from quadftc_ros.nodes.fdi import FdiNode
from quadftc_ros.nodes.position_controller import PositionControllerNode
from quadftc_ros.nodes.rate_controller import RateControllerNode
from quadftc_ros.runner.environment import isolated_domain

TS = 0.01


@pytest.fixture(scope='module')
def context():
    with isolated_domain() as domain:
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain)
        yield ctx
        rclpy.shutdown(context=ctx)


@pytest.fixture
def make(context):
    made = []

    def _make(cls):
        node = cls(context=context)
        made.append(node)
        return node

    yield _make
    for node in made:
        node.destroy_node()


def _set(node, **values) -> tuple[bool, str]:
    result = node.set_parameters_atomically([Parameter(k, value=v) for k, v in values.items()])
    return result.successful, result.reason


def test_rate_controller_gain_keeps_the_adaptive_state_and_the_law_is_read_only(make):
    node = make(RateControllerNode)
    law = node.law
    x, sp = np.zeros(3), RateSetpoint(t=0.0, body_rates=np.zeros(3), thrust=15.0)
    for k in range(20):
        law.update(k * TS, x, sp)
        x = x + np.array([0.02, -0.03, 0.01])  # a disturbance the loop learns
    delta = law.delta_hat
    assert np.all(np.abs(delta) > 1e-3)
    assert _set(node, ndi_c2_poles=[0.8, 0.2], complete_loss_direction_weight=200.0) == (True, '')
    assert node.law is law and law.config.c2_poles == (0.8, 0.2)
    assert node.three_rotor.config.direction_weight == 200.0
    np.testing.assert_array_equal(law.delta_hat, delta)
    # Refused: an invalid design (nothing changes, in no core) and the law's structure.
    ok, reason = _set(node, ndi_c2_poles=[0.85, 0.85], complete_loss_direction_weight=100.0)
    assert not ok and 'positive real' in reason
    assert law.config.c2_poles == (0.8, 0.2)
    assert node.three_rotor.config.direction_weight == 200.0
    ok, reason = _set(node, rate_controller='pid')
    assert not ok and 'read-only' in reason, reason
    assert node.law is law


def test_position_controller_gain_keeps_the_accumulator(make):
    node = make(PositionControllerNode)
    loop = node.loop
    for k in range(20):
        loop.update(k * TS, _hover(k * TS), Setpoint(t=k * TS, position=np.array([1.0, 0, 5])))
    accumulator = loop.accumulator
    assert np.linalg.norm(accumulator) > 0.1
    assert _set(node, kp=[2.8, 2.8, 6.5]) == (True, '')
    assert node.loop is loop and loop.config.kp[0] == 2.8
    np.testing.assert_array_equal(loop.accumulator, accumulator)
    ok, _ = _set(node, setpoint_source='waypoints')
    assert not ok and node.params['setpoint_source'] == 'topic'


def test_attitude_controller_gain_is_taken_by_the_same_loop(make):
    node = make(AttitudeControllerNode)
    loop = node.loop
    assert _set(node, gain=[4.0, 4.0, 2.0]) == (True, '')
    assert node.loop is loop and loop._gain == [4.0, 4.0, 2.0]


def test_ekf_noise_change_keeps_the_filter_state(make):
    node = make(EkfNode)
    ekf = node.estimator
    hover = np.full(4, 600.0)
    for k in range(10):
        ekf.update(SensorSample(t=k * TS, gyro=np.zeros(3), accel=np.array([0.0, 0.0, 9.81]),
                                attitude=np.array([1.0, 0.0, 0.0, 0.0]),
                                position=np.array([0.0, 0.0, 5.0]), velocity=np.zeros(3),
                                rotor_speeds=hover), hover)
    state, covariance = ekf.attitude_state, ekf.attitude_covariance
    name = next(n for n in node.params if n.endswith('gyro_std'))
    assert _set(node, **{name: 2.0 * node.params[name]}) == (True, '')
    assert node.estimator is ekf
    np.testing.assert_array_equal(ekf.attitude_state, state)
    np.testing.assert_array_equal(ekf.attitude_covariance, covariance)


def test_fdi_threshold_change_keeps_the_detector(make):
    node = make(FdiNode)
    detector = node.detector
    name = next(n for n in node.params if 'threshold' in n and isinstance(node.params[n], float))
    assert _set(node, **{name: node.params[name] * 1.5}) == (True, '')
    assert node.detector is detector


def _hover(t: float):
    from quadftc_ros.core.types import EstimatedState

    zero = np.zeros(3)
    return EstimatedState(t=t, position=np.array([0.0, 0.0, 5.0]), velocity=zero.copy(),
                          euler=zero.copy(), euler_rates=zero.copy(), body_rates=zero.copy())
