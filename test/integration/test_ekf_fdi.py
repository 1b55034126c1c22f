"""sim + ekf + fdi (+ the three controllers) as real processes over DDS, in lockstep.

A 40 % loss on motor 2 is injected through the sim's `motor_loss` parameter (the standard
parameter service, as `ros2 param set /sim motor_loss ...` does) while hovering; /fdi/status
must report motor_2 with effectiveness 0.60 +- 0.03 and no other motor. Then the latch is
checked: /fdi/clear un-latches and says what it cleared (the fault is still there, so it is
found again right after, at 0.60 +- 0.03), and a /sim/reset (new /sim/episode) clears
everything.
"""

import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from quadftc_ros.nodes.msgs import (
    fault_estimate_from_msg,
    nanoseconds_from_msg,
    state_from_msg,
)

DEEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                      reliability=ReliabilityPolicy.RELIABLE)
TS_NS = 10_000_000
HOVER_Z = 2.0


def _start(ros_graph) -> None:
    ros_graph.start('sim', {'initial_position': [0.0, 0.0, HOVER_Z], 'camera_period': 0.0,
                            'step_timeout': 3600.0, 'paused': True})
    ros_graph.start('ekf')
    ros_graph.start('fdi')
    for name in ('rate_controller', 'attitude_controller'):
        ros_graph.start(name, {'odom_topic': '/ekf/odom'})
    ros_graph.start('position_controller', {'odom_topic': '/ekf/odom',
                                            'setpoint_source': 'waypoints',
                                            'waypoints': [0.0, 0.0, HOVER_Z]})
    ros_graph.wait_for_nodes(['sim', 'ekf', 'fdi', 'rate_controller', 'attitude_controller',
                              'position_controller'], timeout_s=30.0)
    # As the runner does: let every reader match before step 0 goes out (a reader matched
    # later would miss it, and with a one-hour step timeout the chain would wait on it).
    ros_graph.release_sim(settle_s=2.0)


def _set(ros_graph, node: str, name: str, value):
    """One parameter through /<node>/set_parameters; returns its SetParametersResult."""
    if isinstance(value, list):
        wire = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                              double_array_value=value)
    else:
        wire = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    request = SetParameters.Request(parameters=[Parameter(name=name, value=wire)])
    return ros_graph.call(SetParameters, f'/{node}/set_parameters', request).results[0]


def _t(msg) -> float:
    return nanoseconds_from_msg(msg.header.stamp) * 1e-9


def test_motor_2_loss_of_40_percent_is_reported_on_fdi_status(ros_graph):
    truth = ros_graph.collect('/sim/ground_truth', Odometry, DEEP_QOS)
    odom = ros_graph.collect('/ekf/odom', Odometry, DEEP_QOS)
    status = ros_graph.collect('/fdi/status', DiagnosticArray, DEEP_QOS)
    diagnostics = ros_graph.collect('/diagnostics', DiagnosticArray, DEEP_QOS)
    _start(ros_graph)
    ros_graph.spin_until(lambda: odom and _t(odom[-1]) >= 1.0, 150.0, 'sim time 1 s')

    # The estimate: frames, covariance, one odom per sensor step stamped with that step.
    last = odom[-1]
    assert (last.header.frame_id, last.child_frame_id) == ('map', 'base_link')
    assert np.all(np.diag(np.reshape(last.pose.covariance, (6, 6))) > 0.0)
    steps = [nanoseconds_from_msg(m.header.stamp) // TS_NS for m in odom]
    # The sim republishes a step it is still waiting on (republish_period) and each node
    # passes the copy on, so on a loaded machine a step can come more than once (seen: step
    # 0 five times); what holds is every step, in order.
    assert steps == sorted(steps)
    assert sorted(set(steps)) == list(range(steps[0], steps[-1] + 1))
    # The sim publishes ground truth after the sensors, so the probe may hold odom(k)
    # before truth(k): wait for the truth of the last estimate before comparing.
    recent = list(odom[-50:])
    last_ns = nanoseconds_from_msg(recent[-1].header.stamp)
    ros_graph.spin_until(lambda: truth and nanoseconds_from_msg(truth[-1].header.stamp)
                         >= last_ns, 10.0, 'ground truth of the last estimate')
    truth_at = {nanoseconds_from_msg(m.header.stamp): state_from_msg(m) for m in truth}
    compared = [m for m in recent if nanoseconds_from_msg(m.header.stamp) in truth_at]
    assert len(compared) >= 10, f'only {len(compared)} estimates have their ground truth'
    errors = [np.linalg.norm(state_from_msg(m)[1] - truth_at[nanoseconds_from_msg(
        m.header.stamp)][1]) for m in compared]
    assert max(errors) < 0.05
    healthy = fault_estimate_from_msg(status[-1])
    assert not healthy.any_detected

    # Invalid tuning is refused with a reason by both nodes, valid tuning is taken live.
    assert not _set(ros_graph, 'ekf', 'gyro_std', -1.0).successful
    # The step numbering of the stamps is fixed for the node's life (read-only).
    assert not _set(ros_graph, 'ekf', 'period', 0.02).successful
    assert not _set(ros_graph, 'fdi', 'p_threshold_dps', 0.0).successful
    assert _set(ros_graph, 'fdi', 'q_threshold_dps', 2.0).successful
    # The standard parameter service, as `ros2 param set /sim motor_loss ...` calls it.
    result = _set(ros_graph, 'sim', 'motor_loss', [0.0, 0.4, 0.0, 0.0])
    assert result.successful, result.reason
    t_inject = _t(odom[-1])
    # Wait past the magnitude samples too (magnitude_samples = 2: the estimate is the larger
    # of the detection sample and the next, then latched): a fault applied inside a step
    # shows only part of its jump in the first sample.
    def latched() -> bool:
        if not status:
            return False
        estimate = fault_estimate_from_msg(status[-1])
        return bool(estimate.detected[1]) and _t(status[-1]) >= max(
            t_inject + 0.1, estimate.detected_at[1] + 0.015)

    ros_graph.spin_until(latched, 60.0, 'motor_2 detected and its magnitude latched')
    fault = fault_estimate_from_msg(status[-1])
    print(f'injected at {t_inject:.2f} s, detected_at {fault.detected_at[1]:.2f} s, '
          f'effectiveness {fault.effectiveness}')
    np.testing.assert_array_equal(fault.detected, [False, True, False, False])
    np.testing.assert_allclose(fault.effectiveness[1], 0.60, atol=0.03)
    np.testing.assert_allclose(fault.effectiveness[[0, 2, 3]], 1.0)
    # Detected at the first sample whose true roll rate shows the loss (one-sample jump).
    rates = sorted((_t(m), m.twist.twist.angular.x) for m in truth if _t(m) >= t_inject)
    t_jump = next(t1 for (_, p0), (t1, p1) in zip(rates, rates[1:], strict=False)
                  if p1 - p0 < -math.radians(5.0))
    print(f'first true jump at {t_jump:.2f} s')
    assert fault.detected_at[1] == pytest.approx(t_jump, abs=1e-6)
    levels = {s.name: s.level for s in status[-1].status}
    assert levels == {'motor_1': DiagnosticStatus.OK, 'motor_2': DiagnosticStatus.WARN,
                      'motor_3': DiagnosticStatus.OK, 'motor_4': DiagnosticStatus.OK}
    # /diagnostics also carries every node's input report: the FDI's statuses are those.
    ros_graph.spin_until(lambda: any(fault_estimate_from_msg(m).detected[1]
                                     for m in diagnostics
                                     if any(s.name == 'motor_2' for s in m.status)),
                         10.0, 'detection on /diagnostics')
    # Latched: still reported, with the same detection time, a while later.
    n = len(status)
    ros_graph.spin_until(lambda: len(status) > n + 20, 30.0, 'more status')
    later = fault_estimate_from_msg(status[-1])
    assert later.detected[1] and later.detected_at[1] == fault.detected_at[1]
    assert later.effectiveness[1] == fault.effectiveness[1]

    # /fdi/clear un-latches; the loss is still there, so it is found again, at its size
    # (issue 17: it was re-identified as 15 %). What is guaranteed, whatever the load: the
    # response names what was cleared, and a later status carries a detection whose
    # detected_at is after the cleared one (an un-latched status in between is not: the
    # fault is found again at the first sample after the clear).
    response = ros_graph.call(Trigger, '/fdi/clear')
    assert response.success
    assert f'motor_2 (effectiveness {fault.effectiveness[1]:.3f}, detected at ' \
        f'{fault.detected_at[1]:.3f} s)' in response.message, response.message
    t_cleared = float(response.message.split('cleared at t=')[1].split(' s')[0])
    assert t_cleared >= later.t

    def found_again() -> bool:
        estimate = fault_estimate_from_msg(status[-1])
        return bool(estimate.detected[1]) and estimate.detected_at[1] > t_cleared \
            and _t(status[-1]) >= estimate.detected_at[1] + 0.015

    ros_graph.spin_until(found_again, 30.0, 'motor_2 found again after the clear')
    again = fault_estimate_from_msg(status[-1])
    print(f'cleared at {t_cleared:.2f} s, found again at {again.detected_at[1]:.2f} s, '
          f'effectiveness {again.effectiveness}')
    np.testing.assert_array_equal(again.detected, [False, True, False, False])
    assert again.detected_at[1] <= t_cleared + 0.05       # within a few samples
    np.testing.assert_allclose(again.effectiveness[1], 0.60, atol=0.03)
    np.testing.assert_allclose(again.effectiveness[[0, 2, 3]], 1.0)

    # A sim reset (new /sim/episode, motor_loss back to its initial value) clears the FDI.
    # The probe may be seconds of sim time behind the graph on a loaded machine, so look at
    # the statuses stamped after the reset, not at the newest one collected.
    reset = ros_graph.call(Trigger, '/sim/reset')
    assert reset.success
    # The response gives the old episode's time (%g): its last step is stamped there, the
    # new episode starts at least one step later.
    t_reset = float(reset.message.split(' at t=')[1].split(' s')[0])
    new_episode = lambda: [m for m in status if _t(m) > t_reset + 0.005]  # noqa: E731
    ros_graph.spin_until(lambda: len(new_episode()) > 30, 60.0, 'status after reset')
    assert not any(fault_estimate_from_msg(m).any_detected for m in new_episode())
    assert math.isfinite(_t(status[-1]))
