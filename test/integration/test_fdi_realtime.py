"""sim + ekf + fdi + the three controllers in realtime mode: the FDI on measured rotor speeds.

In realtime the fdi node subscribes to /sim/motor_speeds itself and files every message by
its stamp (docs/fdi.md, "Measured rotor speeds"); with ``realtime_hold_steps`` > 0 it tests
its samples on those speeds. Checked here over DDS: the statuses say samples were tested
that way (``measured_tests``), a hover with no fault raises no alarm, and a 40 % loss on
motor 2 set through the sim's ``motor_loss`` parameter is reported on motor 2 only, at
0.60 +- 0.03, within 30 ms of the first sample whose true roll rate shows it.
"""

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from quadftc_ros.nodes.msgs import fault_estimate_from_msg, nanoseconds_from_msg

DEEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                      reliability=ReliabilityPolicy.RELIABLE)
HOVER_Z = 2.0


def _t(msg) -> float:
    return nanoseconds_from_msg(msg.header.stamp) * 1e-9


def _value(status_array, key: str) -> str:
    values = {kv.key: kv.value for kv in status_array.status[0].values}
    return values[key]


def test_realtime_fdi_tests_on_measured_speeds_and_finds_a_40pct_loss(ros_graph):
    truth = ros_graph.collect('/sim/ground_truth', Odometry, DEEP_QOS)
    status = ros_graph.collect('/fdi/status', DiagnosticArray, DEEP_QOS)
    ros_graph.start('sim', {'initial_position': [0.0, 0.0, HOVER_Z], 'camera_period': 0.0,
                            'mode': 'realtime', 'paused': True})
    ros_graph.start('ekf', {'lockstep': False})
    ros_graph.start('fdi', {'lockstep': False})
    for name in ('rate_controller', 'attitude_controller'):
        ros_graph.start(name, {'odom_topic': '/ekf/odom', 'lockstep': False})
    ros_graph.start('position_controller', {'odom_topic': '/ekf/odom', 'lockstep': False,
                                            'setpoint_source': 'waypoints',
                                            'waypoints': [0.0, 0.0, HOVER_Z]})
    ros_graph.wait_for_nodes(['sim', 'ekf', 'fdi', 'rate_controller', 'attitude_controller',
                              'position_controller'], timeout_s=30.0)
    ros_graph.release_sim(settle_s=2.0)
    ros_graph.spin_until(lambda: status and _t(status[-1]) >= 2.0, 60.0, 'sim time 2 s')

    # Fault-free hover in realtime: no alarm, and most samples tested on measured speeds
    # (the first two of an episode need the speeds of k-2 .. k; samples whose speeds did
    # not all arrive fall back to the commands).
    assert not any(fault_estimate_from_msg(m).any_detected for m in status)
    last = status[-1]
    tested = int(_value(last, 'measured_tests'))
    computed = len({_t(m) for m in status})
    print(f'{tested} of {computed} samples tested on measured speeds, '
          f'{_value(last, "timing_skips")} skipped')
    assert tested >= 0.5 * computed

    request = SetParameters.Request(parameters=[Parameter(
        name='motor_loss', value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                                double_array_value=[0.0, 0.4, 0.0, 0.0]))])
    result = ros_graph.call(SetParameters, '/sim/set_parameters', request).results[0]
    assert result.successful, result.reason
    t_inject = _t(truth[-1])

    def latched() -> bool:
        estimate = fault_estimate_from_msg(status[-1])
        return bool(estimate.any_detected) and \
            _t(status[-1]) >= np.nanmin(estimate.detected_at) + 0.05

    ros_graph.spin_until(latched, 30.0, 'a detection and its magnitude latched')
    fault = fault_estimate_from_msg(status[-1])
    print(f'injected near {t_inject:.2f} s, detected_at {fault.detected_at[1]:.2f} s, '
          f'effectiveness {fault.effectiveness}')
    np.testing.assert_array_equal(fault.detected, [False, True, False, False])
    np.testing.assert_allclose(fault.effectiveness[1], 0.60, atol=0.03)
    # Within 30 ms of the first true roll-rate jump (the realtime target at 5 % faults;
    # here the only faults are what the loaded machine does to the messages). The probe may
    # miss ground-truth messages (it does not spin between its calls, and the writer keeps
    # 1 s), so the jump lies in (t0, t1] of the first pair of received samples that shows it.
    rates = sorted({_t(m): m.twist.twist.angular.x for m in truth}.items())
    t0, t1 = next((a, b) for (a, p0), (b, p1) in zip(rates, rates[1:], strict=False)
                  if p1 - p0 < -math.radians(5.0))
    near = [(round(t, 2), round(math.degrees(p), 2)) for t, p in rates
            if abs(t - fault.detected_at[1]) < 0.06]
    print(f'true roll rate near the detection [s, deg/s]: {near}; jump in ({t0:.2f}, '
          f'{t1:.2f}] s')
    assert t0 + 1e-6 < fault.detected_at[1] <= t1 + 0.030 + 1e-6
