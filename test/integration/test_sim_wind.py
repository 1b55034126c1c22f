"""The `sim` process in wind over DDS: /sim/wind ground truth, live wind parameters, refusals."""

import pytest
from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.nodes.msgs import motor_speeds_to_msg, nanoseconds_from_msg

AIRFRAME = load_airframe()
HOVER = [AIRFRAME.hover_speed] * 4
TS_NS = 10_000_000
PARAMS = {'initial_position': [0.0, 0.0, 5.0], 'step_timeout': 3600.0,
          'noise_enabled': False, 'republish_period': 0.05, 'camera_period': 0.0}


def _set(ros_graph, values: dict) -> list[tuple[bool, str]]:
    request = SetParameters.Request(parameters=[
        Parameter(name, Parameter.Type.STRING, value).to_parameter_msg()
        if isinstance(value, str) else Parameter(name, value=value).to_parameter_msg()
        for name, value in values.items()])
    response = ros_graph.call(SetParameters, '/sim/set_parameters', request)
    return [(r.successful, r.reason) for r in response.results]


def _step(ros_graph, publisher, k: int, truth: list) -> None:
    publisher.publish(motor_speeds_to_msg(k * TS_NS * 1e-9, HOVER))
    ros_graph.spin_until(
        lambda: truth and nanoseconds_from_msg(truth[-1].header.stamp) > k * TS_NS, 10.0,
        f'ground truth after step {k}')


def test_sim_wind_is_published_in_map_while_a_wind_blows_and_changes_live(ros_graph):
    wind = ros_graph.collect('/sim/wind', Vector3Stamped)
    truth = ros_graph.collect('/sim/ground_truth', Odometry)
    publisher = ros_graph.publisher('/control/motor_command', JointState)
    ros_graph.start('sim', {**PARAMS, 'wind_speed': 4.0, 'wind_direction_deg': 90.0})
    ros_graph.wait_for_nodes(['sim'])
    ros_graph.spin_until(lambda: wind and truth and publisher.get_subscription_count() > 0,
                         15.0, '/sim/wind and the command subscription')
    msg = wind[-1]
    assert msg.header.frame_id == 'map'
    assert (msg.vector.x, msg.vector.y, msg.vector.z) == pytest.approx((-4.0, 0.0, 0.0),
                                                                      abs=1e-12)
    for k in range(5):
        _step(ros_graph, publisher, k, truth)
    # Blown downwind (towards -x) by the drag on the air velocity.
    assert truth[-1].twist.twist.linear.x < 0.0
    # Refused with the reason, nothing changes.
    ((ok, reason),) = _set(ros_graph, {'wind_speed': 40.0})
    assert not ok and 'MIL-HDBK-1797' in reason, reason
    ((ok, reason),) = _set(ros_graph, {'turbulence': 'gale'})
    assert not ok and reason
    # Live: a wind from the north applies from the next step.
    assert _set(ros_graph, {'wind_direction_deg': 0.0}) == [(True, '')]
    _step(ros_graph, publisher, 5, truth)
    ros_graph.spin_until(
        lambda: nanoseconds_from_msg(wind[-1].header.stamp) >= 6 * TS_NS, 10.0,
        '/sim/wind of step 6')
    latest = [m for m in wind if nanoseconds_from_msg(m.header.stamp) == 6 * TS_NS][-1]
    assert (latest.vector.x, latest.vector.y) == pytest.approx((0.0, -4.0), abs=1e-12)
    assert _set(ros_graph, {'turbulence': 'moderate'}) == [(True, '')]
    _step(ros_graph, publisher, 6, truth)
    _step(ros_graph, publisher, 7, truth)
    ros_graph.spin_until(
        lambda: nanoseconds_from_msg(wind[-1].header.stamp) >= 8 * TS_NS, 10.0,
        '/sim/wind of step 8')
    gusty = wind[-1].vector
    assert abs(gusty.z) > 0.0 and (gusty.x, gusty.y) != pytest.approx((0.0, -4.0))


def test_still_air_publishes_no_wind(ros_graph):
    wind = ros_graph.collect('/sim/wind', Vector3Stamped)
    truth = ros_graph.collect('/sim/ground_truth', Odometry)
    ros_graph.start('sim', PARAMS)
    ros_graph.wait_for_nodes(['sim'])
    ros_graph.spin_until(lambda: truth, 15.0, 'ground truth')
    ros_graph.spin_for(0.5)
    assert wind == []
