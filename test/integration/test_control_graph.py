"""The three controller executables with the sim as real processes over DDS, in lockstep.

The graph: sim -> (odometry) -> position_controller (waypoints) -> attitude_controller ->
rate_controller -> sim. The EKF is used when its executable is importable, else the sim's
ground truth stands in (odom_topic parameter).
"""

import importlib.util
import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Log
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from quadftc_ros.core.airframe import default_config_dir, load_airframe
from quadftc_ros.core.closed_loop import ClosedLoop
from quadftc_ros.core.ekf import Estimator, load_ekf_config
from quadftc_ros.core.fdi import FaultDetector, load_fdi_config
from quadftc_ros.core.frames import euler_from_quat
from quadftc_ros.core.position_control import WaypointReference
from quadftc_ros.core.simulator import FaultEvent, SimConfig
from quadftc_ros.core.types import RateSetpoint
from quadftc_ros.nodes.msgs import (
    key_values_from_msg,
    nanoseconds_from_msg,
    rate_setpoint_to_msg,
    state_from_msg,
)

# Deep probe history so that a busy test process loses no step.
DEEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                      reliability=ReliabilityPolicy.RELIABLE)

TS_NS = 10_000_000
HOVER_Z = 2.0


def _odom_topic() -> str:
    return '/ekf/odom' if importlib.util.find_spec('quadftc_ros.nodes.ekf') else \
        '/sim/ground_truth'


def _release(ros_graph) -> None:
    """Unpause the sim once the probe's subscriptions are matched, so no step is missed."""
    ros_graph.spin_until(lambda: ros_graph.node.count_publishers('/sim/ground_truth') > 0,
                         20.0, 'the probe to discover /sim/ground_truth')
    ros_graph.release_sim()


def _start_graph(ros_graph, sim_params: dict, position_params: dict):
    odom = _odom_topic()
    ros_graph.start('sim', {'initial_position': [0.0, 0.0, HOVER_Z], 'camera_period': 0.0,
                            'step_timeout': 3600.0, 'paused': True, **sim_params})
    names = ['sim', 'rate_controller', 'attitude_controller', 'position_controller']
    if odom == '/ekf/odom':
        ros_graph.start('ekf')
        names.append('ekf')
    ros_graph.start('rate_controller', {'odom_topic': odom, 'use_fdi': False})
    ros_graph.start('attitude_controller', {'odom_topic': odom})
    ros_graph.start('position_controller', {'odom_topic': odom, **position_params})
    ros_graph.wait_for_nodes(names, timeout_s=30.0)
    _release(ros_graph)


def _run_until(ros_graph, truth: list, t_end: float, timeout_s: float) -> None:
    end_ns = round(t_end * 1e9)
    ros_graph.spin_until(lambda: truth and nanoseconds_from_msg(truth[-1].header.stamp) >= end_ns,
                         timeout_s, f'sim time {t_end} s')


def test_graph_holds_hover_in_lockstep_and_answers_every_step(ros_graph):
    truth = ros_graph.collect('/sim/ground_truth', Odometry, DEEP_QOS)
    commands = ros_graph.collect('/control/motor_command', JointState, DEEP_QOS)
    status = ros_graph.collect('/sim/status', DiagnosticArray)
    _start_graph(ros_graph, {}, {'setpoint_source': 'waypoints',
                                 'waypoints': [0.0, 0.0, HOVER_Z]})
    _run_until(ros_graph, truth, 3.0, timeout_s=120.0)
    positions = np.array([state_from_msg(m)[1] for m in truth])
    assert np.all(np.abs(positions[:, 2] - HOVER_Z) < 0.05)
    assert np.all(np.linalg.norm(positions[:, :2], axis=1) < 0.05)
    # Lockstep: one command per step, stamped with that step, no gaps.
    steps = sorted({nanoseconds_from_msg(m.header.stamp) // TS_NS for m in commands})
    assert steps == list(range(steps[0], steps[-1] + 1))
    # ... and the sim never had to step on its own (no lockstep timeout).
    assert key_values_from_msg(status[-1], 'sim')['timeouts'] == '0'


def test_graph_recovers_a_30pct_fault_without_fdi(ros_graph):
    truth = ros_graph.collect('/sim/ground_truth', Odometry, DEEP_QOS)
    _start_graph(ros_graph, {'fault_times': [1.0], 'fault_motors': [2], 'fault_losses': [0.3]},
                 {'setpoint_source': 'waypoints', 'waypoints': [0.0, 0.0, HOVER_Z]})
    _run_until(ros_graph, truth, 4.0, timeout_s=160.0)
    states = [state_from_msg(m) for m in truth]
    t = np.array([s[0] for s in states])
    positions = np.array([s[1] for s in states])
    tilt = np.array([math.degrees(math.acos(min(1.0, 1 - 2 * (q[1]**2 + q[2]**2))))
                     for q in (s[3] for s in states)])
    after = t >= 1.0
    assert tilt[after].max() < 15.0
    assert HOVER_Z - positions[after, 2].min() < 0.3
    assert np.linalg.norm(positions[-1] - [0.0, 0.0, HOVER_Z]) < 0.1


def _full_graph_available() -> bool:
    return all(importlib.util.find_spec(f'quadftc_ros.nodes.{n}') for n in ('ekf', 'fdi'))


def _start_full_graph(ros_graph, sim_params: dict, position_params: dict,
                      rate_params: dict | None = None) -> None:
    ros_graph.start('sim', {'initial_position': [0.0, 0.0, HOVER_Z], 'camera_period': 0.0,
                            'step_timeout': 3600.0, 'paused': True, **sim_params})
    ros_graph.start('ekf')
    ros_graph.start('fdi')
    ros_graph.start('rate_controller', rate_params or {})
    ros_graph.start('attitude_controller')
    ros_graph.start('position_controller', position_params)
    ros_graph.wait_for_nodes(['sim', 'ekf', 'fdi', 'rate_controller', 'attitude_controller',
                              'position_controller'], timeout_s=40.0)
    _release(ros_graph)


WAYPOINTS = [0.0, 0.0, HOVER_Z, 1.0, 0.5, HOVER_Z + 0.5]


@pytest.mark.skipif(not _full_graph_available(), reason='ekf/fdi nodes not installed')
def test_graph_run_equals_the_headless_closed_loop(ros_graph):
    """Same seed, same scenario: the real graph and core/closed_loop.py fly the same path."""
    truth = ros_graph.collect('/sim/ground_truth', Odometry, DEEP_QOS)
    seed, t_end = 5, 4.0
    _start_full_graph(ros_graph, {'seed': seed, 'fault_times': [2.0], 'fault_motors': [2],
                                  'fault_losses': [0.3]},
                      {'setpoint_source': 'waypoints', 'waypoints': WAYPOINTS,
                       'waypoint_segment_s': 3.0, 'yaw_rate': 0.1})
    _run_until(ros_graph, truth, t_end, timeout_s=200.0)

    nominal = load_airframe(section='nominal')
    config_dir = default_config_dir()
    loop = ClosedLoop(
        SimConfig(initial_position=(0.0, 0.0, HOVER_Z), seed=seed,
                  fault_schedule=[FaultEvent(2.0, 1, 0.3)]),
        airframe_truth=load_airframe(section='truth'), airframe_nominal=nominal,
        estimator=Estimator(load_ekf_config(config_dir / 'ekf.yaml'), nominal),
        fault_detector=FaultDetector(load_fdi_config(config_dir / 'fdi.yaml'), nominal),
        setpoint_fn=WaypointReference(np.reshape(WAYPOINTS, (-1, 3)), segment_s=3.0,
                                      yaw_rate=0.1))
    log = loop.run(t_end)
    graph = {nanoseconds_from_msg(m.header.stamp) // TS_NS: state_from_msg(m)[1]
             for m in truth}
    steps = [k for k in range(len(log.t)) if k in graph]
    assert len(steps) > 0.95 * len(log.t)
    diff = np.array([np.linalg.norm(graph[k] - log.position[k]) for k in steps])
    print(f'graph vs batch: {len(steps)} steps, max |dp| = {diff.max():.2e} m')
    assert diff.max() < 1e-3


@pytest.mark.skipif(not _full_graph_available(), reason='ekf/fdi nodes not installed')
@pytest.mark.parametrize('motor, loss', [(2, 0.4), (1, 0.5)])
def test_full_graph_with_fdi_recovers_a_fault(ros_graph, motor, loss):
    truth = ros_graph.collect('/sim/ground_truth', Odometry, DEEP_QOS)
    _start_full_graph(ros_graph, {'fault_times': [2.0], 'fault_motors': [motor],
                                  'fault_losses': [loss]},
                      {'setpoint_source': 'waypoints', 'waypoints': [0.0, 0.0, HOVER_Z]})
    _run_until(ros_graph, truth, 5.5, timeout_s=240.0)
    states = [state_from_msg(m) for m in truth]
    t = np.array([s[0] for s in states])
    positions = np.array([s[1] for s in states])
    euler = np.array([euler_from_quat(s[3]) for s in states])
    after = t >= 2.0
    error = np.linalg.norm(positions - [0.0, 0.0, HOVER_Z], axis=1)
    tilt = np.degrees(np.abs(euler[after, :2]).max())
    drop = HOVER_Z - positions[after, 2].min()
    outside = t[after & (error > 0.1)]
    recovery = outside[-1] - 2.0 if outside.size else 0.0
    yaw = np.degrees(np.abs(euler[after, 2]).max())
    print(f'graph, motor {motor} {loss:.0%}: tilt {tilt:.2f} deg, drop {drop:.3f} m, '
          f'recovery {recovery:.2f} s, yaw {yaw:.2f} deg')
    assert tilt < 15.0 and drop < 0.3 and recovery < 3.0 and yaw < 10.0


@pytest.mark.skipif(not _full_graph_available(), reason='ekf/fdi nodes not installed')
def test_full_graph_flies_on_three_rotors_after_a_complete_loss(ros_graph):
    """Motor 2 lost at 2 s: roll and pitch stay under 30 deg on three rotors.

    The FDI names the motor, the rate controller switches it off and the three-rotor law
    flies the vehicle while it spins up.
    """
    truth = ros_graph.collect('/sim/ground_truth', Odometry, DEEP_QOS)
    commands = ros_graph.collect('/control/motor_command', JointState, DEEP_QOS)
    _start_full_graph(ros_graph, {'initial_position': [0.0, 0.0, 4.0], 'fault_times': [2.0],
                                  'fault_motors': [2], 'fault_losses': [1.0]},
                      {'setpoint_source': 'waypoints', 'waypoints': [0.0, 0.0, 4.0]})
    _run_until(ros_graph, truth, 5.0, timeout_s=240.0)
    states = [state_from_msg(m) for m in truth]
    t = np.array([s[0] for s in states])
    after = t >= 2.0
    euler = np.array([euler_from_quat(s[3]) for s in states])
    tilt = np.degrees(np.abs(euler[after, :2]).max())
    spin = abs(float(states[-1][4][2]))
    height = float(states[-1][1][2])
    last_command = commands[-1].velocity
    print(f'graph, motor 2 100 %: max tilt {tilt:.1f} deg, spin {spin:.1f} rad/s at 5 s, '
          f'height {height:.2f} m, motor 2 command {last_command[1]:.0f} rad/s')
    assert tilt < 30.0 and spin > 10.0 and height > 2.0 and last_command[1] == 0.0


@pytest.mark.skipif(not _full_graph_available(), reason='ekf/fdi nodes not installed')
def test_full_graph_tracks_waypoints_with_a_heading_rate(ros_graph):
    """Issue 4 nominal acceptance on the graph: position RMSE < 5 cm, heading error < 2 deg."""
    truth = ros_graph.collect('/sim/ground_truth', Odometry, DEEP_QOS)
    waypoints = [0.0, 0.0, HOVER_Z, 2.0, 0.0, 3.0, 2.0, 2.0, 3.0]
    _start_full_graph(ros_graph, {'seed': 2},
                      {'setpoint_source': 'waypoints', 'waypoints': waypoints,
                       'waypoint_segment_s': 4.0, 'yaw_rate': 0.1})
    _run_until(ros_graph, truth, 10.0, timeout_s=400.0)
    reference = WaypointReference(np.reshape(waypoints, (-1, 3)), segment_s=4.0, yaw_rate=0.1)
    rows = []
    for msg in truth:
        t, position, _, quaternion, _ = state_from_msg(msg)
        if t >= 2.0:
            sp = reference(t)
            yaw_error = math.remainder(euler_from_quat(quaternion)[2] - sp.yaw, 2 * math.pi)
            rows.append((np.linalg.norm(position - sp.position), abs(math.degrees(yaw_error))))
    rows = np.array(rows)
    rmse = float(np.sqrt(np.mean(rows[:, 0]**2)))
    print(f'graph nominal: position RMSE {rmse:.4f} m, max heading error {rows[:, 1].max():.2f} '
          f'deg over {len(rows)} steps')
    assert rmse < 0.05 and rows[:, 1].max() < 2.0


def test_controller_parameters_are_validated_through_the_parameter_service(ros_graph):
    ros_graph.start('rate_controller')
    ros_graph.start('position_controller')
    ros_graph.wait_for_nodes(['rate_controller', 'position_controller'])
    # A design polynomial whose 1/C2 is not strictly positive real (Eq 39) is refused.
    [(ok, reason)] = ros_graph.set_parameters('rate_controller', {'ndi_c2_poles': [0.85, 0.85]})
    assert not ok and 'positive real' in reason
    # The law is the node's structure (another law is another state): read-only.
    [(ok, reason)] = ros_graph.set_parameters('rate_controller', {'rate_controller': 'pid'})
    assert not ok and 'read-only' in reason, reason
    # Each element of a string array is checked against its choices.
    [(ok, reason)] = ros_graph.set_parameters(
        'rate_controller', {'ndi_reference_model': ['second_order', 'third_order', 'first_order']})
    assert not ok and "'third_order'" in reason
    [(ok, _)] = ros_graph.set_parameters(
        'rate_controller', {'ndi_reference_model': ['first_order', 'first_order', 'first_order']})
    assert ok
    # The three-rotor law's settings are checked by its core: a reversed spin band is refused.
    [(ok, reason)] = ros_graph.set_parameters('rate_controller',
                                              {'complete_loss_steer_spin': [19.0, 14.0]})
    assert not ok and 'steer_spin' in reason
    [(ok, reason)] = ros_graph.set_parameters('position_controller', {'tilt_max_deg': 95.0})
    assert not ok and 'tilt_max_deg' in reason
    [(ok, reason)] = ros_graph.set_parameters('position_controller',
                                              {'waypoints': [0.0, 1.0]})
    assert not ok and 'triples' in reason
    # A NaN setpoint is dropped with a warning naming it; the node stays up.
    logs = ros_graph.collect('/rosout', Log, DEEP_QOS)
    bad = rate_setpoint_to_msg(RateSetpoint(t=0.0, body_rates=np.array([math.nan, 0.0, 0.0]),
                                            thrust=15.7))
    publisher = ros_graph.publisher('/control/rate_setpoint', JointState)
    ros_graph.spin_until(lambda: publisher.get_subscription_count() > 0, 10.0,
                         'the rate controller to subscribe')
    publisher.publish(bad)
    ros_graph.spin_until(lambda: any('dropping rate setpoint' in m.msg for m in logs), 10.0,
                         'the rate controller to drop the NaN setpoint')
    [(ok, _)] = ros_graph.set_parameters('rate_controller', {'ndi_delta_filter': 0.4})
    assert ok


def test_controllers_started_after_the_ekf_computed_step_0_join_through_the_cascade(ros_graph):
    """Late joiners downstream of the ekf: without the republish cascade this would hang.

    The sim is released with only the ekf running (one-hour step timeout), so odom(0) goes
    out to nobody. The controllers start later; they can only get odom(0) because the ekf
    re-sends it when the sim republishes step 0. The chain must then run with 0 timeouts.
    """
    truth = ros_graph.collect('/sim/ground_truth', Odometry, DEEP_QOS)
    status = ros_graph.collect('/sim/status', DiagnosticArray)
    ros_graph.start('sim', {'initial_position': [0.0, 0.0, HOVER_Z], 'camera_period': 0.0,
                            'step_timeout': 3600.0, 'paused': True})
    ros_graph.start('ekf')
    ros_graph.wait_for_nodes(['sim', 'ekf'], timeout_s=30.0)
    ros_graph.release_sim()
    ros_graph.spin_for(1.0)  # odom(0) has gone out, to no controller
    assert truth and nanoseconds_from_msg(truth[-1].header.stamp) == 0  # waiting at step 0
    ros_graph.start('rate_controller', {'use_fdi': False})
    ros_graph.start('attitude_controller')
    ros_graph.start('position_controller', {'setpoint_source': 'waypoints',
                                            'waypoints': [0.0, 0.0, HOVER_Z]})
    _run_until(ros_graph, truth, 1.0, timeout_s=120.0)
    ros_graph.spin_until(lambda: status and float(key_values_from_msg(
        status[-1], 'sim').get('step', '0')) > 50, 10.0, 'a status after step 50')
    values = key_values_from_msg(status[-1], 'sim')
    assert float(values['timeouts']) == 0.0, values
    position = state_from_msg(truth[-1])[1]
    assert np.linalg.norm(position - [0.0, 0.0, HOVER_Z]) < 0.1
