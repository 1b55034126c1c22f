"""The `sim` executable as a real process over DDS: contract topics, lockstep, faults, reset."""

import math
import os
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, Imu, JointState
from std_msgs.msg import UInt32
from std_srvs.srv import Trigger

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.nodes.common import LATCHED_QOS
from quadftc_ros.nodes.msgs import (
    image_from_msg,
    key_values_from_msg,
    motor_speeds_to_msg,
    nanoseconds_from_msg,
)

AIRFRAME = load_airframe()
HOVER = [AIRFRAME.hover_speed] * 4
TS_NS = 10_000_000
# Long timeout: in these tests the sim must never step on its own.
HOVER_PARAMS = {'initial_position': [0.0, 0.0, 5.0], 'step_timeout': 3600.0,
                'noise_enabled': False, 'republish_period': 0.05, 'camera_period': 0.0}


def _set_parameters(ros_graph, values: dict) -> list[tuple[bool, str]]:
    """`ros2 param set` through the standard service, spun on the fixture's executor."""
    request = SetParameters.Request(parameters=[
        Parameter(name, value=value).to_parameter_msg() if not isinstance(value, str)
        else Parameter(name, Parameter.Type.STRING, value).to_parameter_msg()
        for name, value in values.items()])
    response = ros_graph.call(SetParameters, '/sim/set_parameters', request)
    return [(r.successful, r.reason) for r in response.results]


def _get_parameter(ros_graph, name: str):
    response = ros_graph.call(GetParameters, '/sim/get_parameters',
                              GetParameters.Request(names=[name]))
    return response.values[0]


def _start_sim(ros_graph, **params):
    process = ros_graph.start('sim', {**HOVER_PARAMS, **params})
    ros_graph.wait_for_nodes(['sim'])
    return process


def _step_ns(msg) -> int:
    return nanoseconds_from_msg(msg.header.stamp)


def _command(ros_graph, publisher, stamp_ns: int, truth: list) -> None:
    """Answer the step stamped stamp_ns and wait for the next step's ground truth."""
    publisher.publish(motor_speeds_to_msg(stamp_ns * 1e-9, HOVER))
    ros_graph.spin_until(lambda: truth and _step_ns(truth[-1]) > stamp_ns, 10.0,
                         f'ground truth after {stamp_ns} ns')


def test_the_sim_executable_is_installed_where_ros2_run_looks():
    prefix = Path(os.environ.get('AMENT_PREFIX_PATH', '.venv').split(os.pathsep)[0])
    path = Path(__file__).resolve().parents[2] / '.venv' / 'lib' / 'quadftc_ros' / 'sim'
    assert path.is_file() and os.access(path, os.X_OK), path
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'quadftc_ros'
    assert marker.exists() or (path.parents[2] / marker.relative_to(prefix)).exists()


def test_every_contract_topic_is_published_with_the_contract_type(ros_graph):
    expected = {
        '/clock': (Clock, 'rosgraph_msgs/msg/Clock'),
        '/sim/ground_truth': (Odometry, 'nav_msgs/msg/Odometry'),
        '/sim/imu': (Imu, 'sensor_msgs/msg/Imu'),
        '/sim/motor_speeds': (JointState, 'sensor_msgs/msg/JointState'),
        '/sim/position': (PointStamped, 'geometry_msgs/msg/PointStamped'),
        '/sim/velocity': (Vector3Stamped, 'geometry_msgs/msg/Vector3Stamped'),
        '/sim/status': (DiagnosticArray, 'diagnostic_msgs/msg/DiagnosticArray'),
    }
    received = {topic: ros_graph.collect(topic, msg_type)
                for topic, (msg_type, _) in expected.items()}
    episode = ros_graph.collect('/sim/episode', UInt32, LATCHED_QOS)
    process = _start_sim(ros_graph)
    # A separate process running exactly what `ros2 run quadftc_ros sim` runs.
    assert Path(process.command[0]).parts[-3:] == ('lib', 'quadftc_ros', 'sim')
    assert process.popen.pid != os.getpid() and process.popen.poll() is None
    ros_graph.spin_until(lambda: all(received.values()) and episode, 15.0,
                         'every topic, missing: ' + ', '.join(
                             t for t, v in received.items() if not v))
    types = dict(ros_graph.node.get_topic_names_and_types())
    for topic, (_, type_name) in expected.items():
        assert types[topic] == [type_name], topic
    assert types['/sim/episode'] == ['std_msgs/msg/UInt32']
    subscribers = ros_graph.node.get_subscriptions_info_by_topic('/control/motor_command')
    assert any(info.node_name == 'sim' and info.topic_type == 'sensor_msgs/msg/JointState'
               for info in subscribers)
    services = dict(ros_graph.node.get_service_names_and_types())
    assert services['/sim/reset'] == ['std_srvs/srv/Trigger']
    truth = received['/sim/ground_truth'][-1]
    assert (truth.header.frame_id, truth.child_frame_id) == ('map', 'base_link')
    assert truth.pose.pose.position.z == pytest.approx(5.0)
    speeds = received['/sim/motor_speeds'][-1]
    assert list(speeds.name) == ['motor_1', 'motor_2', 'motor_3', 'motor_4']
    assert list(speeds.velocity) == pytest.approx(HOVER)
    imu = received['/sim/imu'][-1]
    assert imu.header.frame_id == 'base_link'
    assert imu.linear_acceleration.z == pytest.approx(AIRFRAME.gravity, rel=1e-9)
    assert episode[-1].data == 0


def test_lockstep_time_waits_for_commands_and_advances_one_step_per_command(ros_graph):
    clock = ros_graph.collect('/clock', Clock)
    truth = ros_graph.collect('/sim/ground_truth', Odometry)
    publisher = ros_graph.publisher('/control/motor_command', JointState)
    _start_sim(ros_graph)
    # A late joiner still sees step 0 (republished while the sim waits) ...
    ros_graph.spin_until(lambda: truth, 15.0, 'step 0 republished')
    ros_graph.spin_for(1.0)
    # ... and without commands time does not move.
    assert {nanoseconds_from_msg(c.clock) for c in clock} == {0}
    assert len(clock) >= 5  # republished every 0.05 s
    ros_graph.spin_until(
        lambda: publisher.get_subscription_count() > 0, 10.0, 'sim subscribed')
    for k in range(20):
        _command(ros_graph, publisher, k * TS_NS, truth)
    stamps = sorted({_step_ns(m) for m in truth})
    assert stamps == [k * TS_NS for k in range(21)]
    # A command for another step (stale or future) does not step.
    count = len(truth)
    publisher.publish(motor_speeds_to_msg(5 * TS_NS * 1e-9, HOVER))
    publisher.publish(motor_speeds_to_msg(99 * TS_NS * 1e-9, HOVER))
    ros_graph.spin_for(0.5)
    assert max(_step_ns(m) for m in truth[count:] or truth[-1:]) == 20 * TS_NS


def test_valid_motor_loss_takes_effect_at_the_next_step_and_invalid_ones_are_rejected(
        ros_graph):
    truth = ros_graph.collect('/sim/ground_truth', Odometry)
    status = ros_graph.collect('/sim/status', DiagnosticArray)
    publisher = ros_graph.publisher('/control/motor_command', JointState)
    _start_sim(ros_graph)
    ros_graph.spin_until(lambda: truth and publisher.get_subscription_count() > 0, 15.0,
                         'sim ready')
    _command(ros_graph, publisher, 0, truth)
    for bad, why in (([0.1, 0.2], 'elements'), ([0.0, math.nan, 0.0, 0.0], 'finite'),
                     ([0.0, 1.5, 0.0, 0.0], '<= 1.0'), ([-0.2, 0.0, 0.0, 0.0], '>= 0.0')):
        ((ok, reason),) = _set_parameters(ros_graph, {'motor_loss': bad})
        assert not ok and why in reason, (bad, reason)
    ((ok, reason),) = _set_parameters(ros_graph, {'motor_loss': 'forty percent'})
    assert not ok and reason
    # The step period is the whole graph's: fixed at start-up.
    ((ok, reason),) = _set_parameters(ros_graph, {'output_rate_hz': 200.0})
    assert not ok and 'read-only' in reason, reason
    value = _get_parameter(ros_graph, 'motor_loss')
    assert list(value.double_array_value) == [0.0, 0.0, 0.0, 0.0]
    # Still healthy: the next step keeps hovering (roll rate zero).
    _command(ros_graph, publisher, TS_NS, truth)
    assert truth[-1].twist.twist.angular.x == pytest.approx(0.0, abs=1e-9)
    ((ok, reason),) = _set_parameters(ros_graph, {'motor_loss': [0.0, 0.4, 0.0, 0.0]})
    assert ok, reason
    _command(ros_graph, publisher, 2 * TS_NS, truth)
    jump = -AIRFRAME.arm_length / AIRFRAME.inertia[0] * 0.4 * AIRFRAME.weight / 4 * 0.01
    assert truth[-1].twist.twist.angular.x == pytest.approx(jump, rel=2e-3)
    ros_graph.spin_until(lambda: status and key_values_from_msg(
        status[-1], 'sim').get('motor_loss') == '0,0.4,0,0', 5.0, 'status with the loss')


def test_reset_restores_the_initial_state_and_increments_the_episode(ros_graph):
    truth = ros_graph.collect('/sim/ground_truth', Odometry)
    episode = ros_graph.collect('/sim/episode', UInt32, LATCHED_QOS)
    publisher = ros_graph.publisher('/control/motor_command', JointState)
    _start_sim(ros_graph, fault_times=[0.05], fault_motors=[3], fault_losses=[0.5])
    ros_graph.spin_until(lambda: truth and publisher.get_subscription_count() > 0, 15.0,
                         'sim ready')
    ((ok, _),) = _set_parameters(ros_graph, {'motor_loss': [0.2, 0.0, 0.0, 0.0]})
    assert ok
    for k in range(30):
        _command(ros_graph, publisher, k * TS_NS, truth)
    moved = truth[-1].pose.pose
    assert abs(moved.orientation.y) > 1e-3  # pitching from the faults
    response = ros_graph.call(Trigger, '/sim/reset')
    assert response.success, response.message
    # /sim/episode says where the new episode starts: its first step.
    ros_graph.spin_until(lambda: episode and episode[-1].data == 32, 5.0, 'episode at 32')
    # The new episode starts two steps on: no stamp of it is one of the old episode (whose
    # outputs are stamped 30 at most here), so nothing still in flight is taken for it.
    ros_graph.spin_until(lambda: _step_ns(truth[-1]) == 32 * TS_NS and
                         truth[-1].pose.pose.orientation.w == 1.0, 5.0, 'reset state')
    pose, twist = truth[-1].pose.pose, truth[-1].twist.twist
    assert (pose.position.x, pose.position.y, pose.position.z) == (0.0, 0.0, 5.0)
    assert (twist.linear.x, twist.linear.y, twist.linear.z) == (0.0, 0.0, 0.0)
    assert (twist.angular.x, twist.angular.y, twist.angular.z) == (0.0, 0.0, 0.0)
    value = _get_parameter(ros_graph, 'motor_loss')
    assert list(value.double_array_value) == [0.0, 0.0, 0.0, 0.0]
    # Time keeps running (no jump back), and the scheduled fault is re-armed: healthy hover
    # until 0.05 s after the reset.
    for k in range(32, 36):
        _command(ros_graph, publisher, k * TS_NS, truth)
    assert truth[-1].twist.twist.angular.y == pytest.approx(0.0, abs=1e-12)


def test_the_step_at_end_time_is_the_last_one_until_the_end_moves(ros_graph):
    truth = ros_graph.collect('/sim/ground_truth', Odometry)
    publisher = ros_graph.publisher('/control/motor_command', JointState)
    _start_sim(ros_graph, end_time=0.03, step_timeout=0.2)
    ros_graph.spin_until(lambda: truth and publisher.get_subscription_count() > 0, 15.0,
                         'sim ready')
    for k in range(3):
        _command(ros_graph, publisher, k * TS_NS, truth)
    # Step 3 is out; its command and a wait far beyond the step timeout step nothing (the
    # sim keeps republishing step 3 for late joiners).
    publisher.publish(motor_speeds_to_msg(3 * TS_NS * 1e-9, HOVER))
    count = len(truth)
    ros_graph.spin_for(1.0)
    assert len(truth) > count and {_step_ns(m) for m in truth[count:]} == {3 * TS_NS}
    ((ok, reason),) = _set_parameters(ros_graph, {'end_time': 0.05})
    assert ok, reason
    ros_graph.spin_until(lambda: _step_ns(truth[-1]) == 4 * TS_NS, 5.0, 'step 4')


def test_realtime_mode_paces_steps_by_the_wall_clock(ros_graph):
    clock = ros_graph.collect('/clock', Clock)
    _start_sim(ros_graph, mode='realtime')
    ros_graph.spin_until(lambda: clock, 15.0, 'first clock')
    first = nanoseconds_from_msg(clock[-1].clock)
    ros_graph.spin_for(1.0)
    advanced = (nanoseconds_from_msg(clock[-1].clock) - first) * 1e-9
    # Paced: neither stalled (lockstep without commands: 0) nor free-running (>> 1). The
    # lower bound is loose because a loaded machine makes the sim skip late steps.
    assert 0.3 < advanced < 1.3, advanced


def test_camera_publishes_mono8_images_and_intrinsics_at_its_period(ros_graph):
    images = ros_graph.collect('/sim/camera/image', Image)
    infos = ros_graph.collect('/sim/camera/camera_info', CameraInfo)
    truth = ros_graph.collect('/sim/ground_truth', Odometry)
    publisher = ros_graph.publisher('/control/motor_command', JointState)
    _start_sim(ros_graph, world='park', initial_position=[8.0, 6.0, 10.0],
               camera_period=0.05, camera_width=80, camera_height=60)
    ros_graph.spin_until(lambda: truth and publisher.get_subscription_count() > 0, 15.0,
                         'sim ready')
    for k in range(11):
        _command(ros_graph, publisher, k * TS_NS, truth)
    ros_graph.spin_until(lambda: len({_step_ns(m) for m in images}) >= 3 and infos, 5.0,
                         'three images')
    # Steps 0, 5 and 10 (every 0.05 s of sim time; step 0 was republished while waiting).
    assert sorted({_step_ns(m) for m in images}) == [0, 5 * TS_NS, 10 * TS_NS]
    image, info = images[0], infos[0]
    assert (image.encoding, image.width, image.height, image.step) == ('mono8', 80, 60, 80)
    assert image.header.frame_id == info.header.frame_id == 'camera'
    assert info.header.stamp == image.header.stamp
    assert list(info.k) == pytest.approx([40.0, 0.0, 39.5, 0.0, 40.0, 29.5, 0.0, 0.0, 1.0])
    pixels = image_from_msg(image)
    # Over the park: free ground, obstacles and people are all in view.
    assert (pixels < 110).any() and (pixels >= 195).any()
    assert ((pixels >= 110) & (pixels < 195)).mean() > 0.3


def test_touchdown_is_reported_on_status_and_the_vehicle_rests_on_the_ground(ros_graph):
    truth = ros_graph.collect('/sim/ground_truth', Odometry)
    status = ros_graph.collect('/sim/status', DiagnosticArray)
    publisher = ros_graph.publisher('/control/motor_command', JointState)
    # All rotors lost from the start: a free fall from 1 m.
    _start_sim(ros_graph, initial_position=[0.0, 0.0, 1.0], motor_loss=[1.0] * 4)
    ros_graph.spin_until(lambda: truth and publisher.get_subscription_count() > 0, 15.0,
                         'sim ready')
    for k in range(60):
        _command(ros_graph, publisher, k * TS_NS, truth)
    assert min(m.pose.pose.position.z for m in truth) >= 0.0
    assert truth[-1].pose.pose.position.z == 0.0
    ros_graph.spin_until(lambda: status and key_values_from_msg(
        status[-1], 'sim').get('touchdown') == 'True', 5.0, 'touchdown on status')
    values = key_values_from_msg(status[-1], 'sim')
    assert values['on_ground'] == 'True'
    assert float(values['touchdown_speed']) == pytest.approx(-math.sqrt(2 * AIRFRAME.gravity),
                                                             rel=5e-3)
    assert float(values['touchdown_tilt']) == pytest.approx(0.0, abs=1e-9)


def _noisy_run(ros_graph) -> list[tuple[float, float, float]]:
    """Start a noisy sim with a fault, answer 15 steps, return gyro x/y and accel z per step."""
    imu = ros_graph.collect('/sim/imu', Imu)
    truth = ros_graph.collect('/sim/ground_truth', Odometry)
    publisher = ros_graph.publisher('/control/motor_command', JointState)
    _start_sim(ros_graph, noise_enabled=True, seed=17,
               fault_times=[0.05], fault_motors=[2], fault_losses=[0.3])
    ros_graph.spin_until(lambda: truth and publisher.get_subscription_count() > 0, 15.0,
                         'sim ready')
    for k in range(15):
        _command(ros_graph, publisher, k * TS_NS, truth)
    ros_graph.spin_until(lambda: _step_ns(imu[-1]) == 15 * TS_NS, 5.0, 'imu of step 15')
    by_step = {_step_ns(m): (m.angular_velocity.x, m.angular_velocity.y,
                             m.linear_acceleration.z) for m in imu}
    ros_graph.group.stop('sim')
    ros_graph.spin_until(lambda: 'sim' not in ros_graph.node.get_node_names(), 10.0,
                         'sim gone')
    ros_graph.node.destroy_publisher(publisher)
    return [by_step[k * TS_NS] for k in range(16)]


def test_same_seed_gives_the_same_noisy_outputs_in_a_second_process(ros_graph):
    """Lockstep determinism: a restarted sim with the same seed repeats its sensor stream."""
    first, second = _noisy_run(ros_graph), _noisy_run(ros_graph)
    assert first == second
    # The noise is on, and the fault on motor 2 at 0.05 s shows in the gyro (roll rate < 0).
    assert len({r[2] for r in first}) > 10
    assert first[15][0] < -0.1


def test_started_paused_it_publishes_step_0_only_at_the_release(ros_graph):
    truth = ros_graph.collect('/sim/ground_truth', Odometry)
    publisher = ros_graph.publisher('/control/motor_command', JointState)
    _start_sim(ros_graph, paused=True)
    ros_graph.spin_until(lambda: publisher.get_subscription_count() > 0, 15.0, 'sim matched')
    ros_graph.spin_for(0.5)
    assert truth == []  # held: nobody can miss step 0 (runs repeat exactly)
    ((ok, reason),) = _set_parameters(ros_graph, {'paused': False})
    assert ok, reason
    ros_graph.spin_until(lambda: truth, 5.0, 'step 0 after the release')
    assert {_step_ns(m) for m in truth} == {0}
    _command(ros_graph, publisher, 0, truth)
    assert _step_ns(truth[-1]) == TS_NS


def test_a_scheduled_fault_is_announced_on_status_at_the_step_it_takes_effect(ros_graph):
    """/sim/status goes out at once when a scheduled loss applies (status_period 10 s)."""
    status = ros_graph.collect('/sim/status', DiagnosticArray)
    truth = ros_graph.collect('/sim/ground_truth', Odometry)
    publisher = ros_graph.publisher('/control/motor_command', JointState)
    _start_sim(ros_graph, status_period=10.0, fault_times=[0.05], fault_motors=[2],
               fault_losses=[0.4])
    ros_graph.spin_until(lambda: truth and publisher.get_subscription_count() > 0, 15.0,
                         'step 0 and the sim subscribed')
    for k in range(8):
        _command(ros_graph, publisher, k * TS_NS, truth)
    ros_graph.spin_for(0.3)
    losses = {}
    for msg in status:
        values = key_values_from_msg(msg, 'sim')
        losses.setdefault(round(float(values['t']), 3), values['motor_loss'])
    # The fault acts from t = 0.05 on, so step 0.06 is the first output it shaped: the
    # status goes out then, 10 s before the next periodic one.
    assert losses.get(0.06) == '0,0.4,0,0', losses
    assert all(loss == '0,0,0,0' for t, loss in losses.items() if t < 0.06), losses


def test_an_out_of_range_start_up_value_exits_2_with_the_reason(ros_graph):
    # rclpy's own range check of a --ros-args override, not only the node's validators.
    sim = ros_graph.start('sim', {'seed': -1})
    ros_graph.group.expected_exit.add('sim')
    assert sim.popen.wait(timeout=20) == 2
    log = sim.log_path.read_text()
    assert 'seed out of range' in log and 'Traceback' not in log, log
