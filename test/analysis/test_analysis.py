"""Analysis on a synthetic bag with known answers: metrics, table/JSON, figures."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from quadftc_ros.analysis import compute_metrics, load_run, main
from quadftc_ros.analysis.plots import FIGURES
from quadftc_ros.bag import BagWriter, qos_profile

STORE = get_typestore(Stores.ROS2_JAZZY)
T = STORE.types
TS = 0.01
N = 300                 # 3 s at 100 Hz
K_FAULT = 150           # fault acts during the step from t = 1.50 s to 1.51 s
JUMP = math.radians(10.0)  # one-sample roll-rate jump at the fault [rad/s]


def _ser(msg, name: str) -> bytes:
    return bytes(STORE.serialize_cdr(msg, name))


def _header(t: float, frame: str = 'map'):
    sec, nsec = divmod(round(t * 1e9), 10**9)
    return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
        sec=sec, nanosec=nsec), frame_id=frame)


def _vec(x=0.0, y=0.0, z=0.0):
    return T['geometry_msgs/msg/Vector3'](x=x, y=y, z=z)


def _quat(w=1.0, x=0.0, y=0.0, z=0.0):
    return T['geometry_msgs/msg/Quaternion'](x=x, y=y, z=z, w=w)


def _odom(t: float, pos, roll: float, p: float) -> bytes:
    pose = T['geometry_msgs/msg/Pose'](
        position=T['geometry_msgs/msg/Point'](x=pos[0], y=pos[1], z=pos[2]),
        orientation=_quat(math.cos(roll / 2), math.sin(roll / 2)))
    twist = T['geometry_msgs/msg/Twist'](linear=_vec(), angular=_vec(p))
    msg = T['nav_msgs/msg/Odometry'](
        header=_header(t), child_frame_id='base_link',
        pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=pose, covariance=np.zeros(36)),
        twist=T['geometry_msgs/msg/TwistWithCovariance'](twist=twist,
                                                          covariance=np.zeros(36)))
    return _ser(msg, 'nav_msgs/msg/Odometry')


def _setpoint(t: float, pos) -> bytes:
    tf = T['geometry_msgs/msg/Transform'](translation=_vec(*pos), rotation=_quat())
    twist = T['geometry_msgs/msg/Twist'](linear=_vec(), angular=_vec())
    point = T['trajectory_msgs/msg/MultiDOFJointTrajectoryPoint'](
        transforms=[tf], velocities=[twist], accelerations=[twist],
        time_from_start=T['builtin_interfaces/msg/Duration'](sec=0, nanosec=0))
    msg = T['trajectory_msgs/msg/MultiDOFJointTrajectory'](
        header=_header(t), joint_names=['base_link'], points=[point])
    return _ser(msg, 'trajectory_msgs/msg/MultiDOFJointTrajectory')


def _diag(t: float, statuses) -> bytes:
    status_type, kv = T['diagnostic_msgs/msg/DiagnosticStatus'], T['diagnostic_msgs/msg/KeyValue']
    items = [status_type(level=level, name=name, message='',
                         hardware_id='', values=[kv(key=k, value=v) for k, v in values.items()])
             for name, level, values in statuses]
    return _ser(T['diagnostic_msgs/msg/DiagnosticArray'](header=_header(t), status=items),
                'diagnostic_msgs/msg/DiagnosticArray')


def _string(text: str) -> bytes:
    return _ser(T['std_msgs/msg/String'](data=text), 'std_msgs/msg/String')


def _write_run(path, offset_after: float = 0.2) -> None:
    """A run with known answers.

    Truth is 0.1 m beside the setpoint before the fault and `offset_after` m after it; the
    roll rate jumps at the fault; FDI detects motor 2 one step later; touchdown at the end.
    """
    q = [qos_profile()]
    with BagWriter(path) as bag:
        gt = bag.add_topic('/sim/ground_truth', 'nav_msgs/msg/Odometry', q)
        sp = bag.add_topic('/aela/setpoint', 'trajectory_msgs/msg/MultiDOFJointTrajectory', q)
        fdi = bag.add_topic('/fdi/status', 'diagnostic_msgs/msg/DiagnosticArray', q)
        sim = bag.add_topic('/sim/status', 'diagnostic_msgs/msg/DiagnosticArray', q)
        mode = bag.add_topic('/aela/mode', 'std_msgs/msg/String', q)
        bag.write(mode, 0, _string('NOMINAL: mission'))
        for k in range(N):
            t = k * TS
            ns = round(t * 1e9)
            after = k > K_FAULT
            p = JUMP if after else 0.0       # rate after the jump (constant: no slope)
            roll = (k - K_FAULT) * TS * JUMP if after else 0.0
            z = 3.0 - (0.05 if after else 0.0)
            offset = offset_after if after else 0.1
            bag.write(gt, ns, _odom(t, (offset, 0.0, z), roll, p))
            bag.write(sp, ns, _setpoint(t, (0.0, 0.0, z)))
            detected = k >= K_FAULT + 1
            statuses = [(f'motor_{i}', 0, {'effectiveness': '1.0', 'estimated_loss': '0.0'})
                        for i in range(1, 5)]
            if detected:
                statuses[1] = ('motor_2', 2, {'effectiveness': '0.61', 'estimated_loss': '0.39',
                                              'detected_at': f'{(K_FAULT + 1) * TS:.2f}'})
            bag.write(fdi, ns, _diag(t, statuses))
            if k % 10 == 0 or k == N - 1:
                loss = '0,0.4,0,0' if k > K_FAULT else '0,0,0,0'
                down = k == N - 1
                values = {'step': str(k), 't': repr(t), 'timeouts': '2', 'motor_loss': loss,
                          'touchdown': str(down), 'touchdown_t': repr(t) if down else 'nan',
                          'touchdown_speed': '-0.3' if down else 'nan',
                          'touchdown_tilt': '0.05' if down else 'nan'}
                bag.write(sim, ns, _diag(t, [('sim', 0, values)]))
            if k == K_FAULT + 2:
                bag.write(mode, ns, _string('FAULT_DETECTED: motor 2'))


@pytest.fixture(scope='module')
def run_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('analysis') / 'run.mcap'
    _write_run(path)
    return path


def test_metrics_match_the_constructed_run(run_bag):
    m = compute_metrics(load_run(run_bag), window_s=1.0)
    np.testing.assert_allclose(m['fault_t_s'], 1.50, atol=1e-9)  # refined inside (1.5, 1.6]
    assert (m['fault_motor'], m['fault_loss']) == (2, 0.4)
    np.testing.assert_allclose(m['rmse_before_m'], 0.1, atol=1e-9)
    # after-window [1.50, 2.50): one sample at 0.1 m (t = 1.50), 100 at 0.2 m
    np.testing.assert_allclose(m['rmse_after_m'], math.sqrt((0.01 + 99 * 0.04) / 100), atol=1e-9)
    np.testing.assert_allclose(m['rate_jump_dps'], [10.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(m['attitude_excursion_deg'], 99 * TS * 10.0, atol=1e-6)
    np.testing.assert_allclose(m['altitude_loss_m'], 0.05, atol=1e-9)
    # From the fault to the touchdown at the last sample: the roll ramp's end, no spin, the
    # truth on the setpoint's height and 0.2 m beside it.
    np.testing.assert_allclose(m['max_tilt_after_fault_deg'], (N - 2 - K_FAULT) * TS * 10.0,
                               atol=1e-6)
    np.testing.assert_allclose(m['max_spin_rate_radps'], 0.0, atol=1e-12)
    np.testing.assert_allclose(m['max_sink_below_setpoint_m'], 0.0, atol=1e-9)
    np.testing.assert_allclose(m['max_horizontal_error_m'], 0.2, atol=1e-9)
    assert m['identified_motor'] == 2 and m['identified_correctly']
    np.testing.assert_allclose(m['identified_loss'], 0.39, atol=1e-12)
    np.testing.assert_allclose(m['detection_delay_s'], 0.01, atol=1e-9)
    assert m['detection_delay_steps'] == 1
    np.testing.assert_allclose(m['touchdown_speed_mps'], 0.3, atol=1e-12)
    np.testing.assert_allclose(m['landing_error_m'], 0.2, atol=1e-9)
    assert m['lockstep_timeouts'] == 2
    assert [mode for _, mode in m['modes']] == ['NOMINAL', 'FAULT_DETECTED']


def test_analyze_prints_table_and_json_and_writes_every_figure(run_bag, tmp_path, capsys):
    assert main([str(run_bag), '--plots', str(tmp_path / 'plots')]) == 0
    table = capsys.readouterr().out
    assert 'detection delay [steps]' in table and 'identified motor' in table
    for name in FIGURES:
        assert (tmp_path / 'plots' / name).stat().st_size > 10_000
    other = tmp_path / 'other.mcap'
    _write_run(other, offset_after=0.3)
    assert main([str(run_bag), str(other), '--json', '--window', '1']) == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc['runs']) == 2
    assert doc['runs'][1]['rmse_after_m'] > doc['runs'][0]['rmse_after_m']
    assert doc['runs'][0]['touchdown_tilt_deg'] == pytest.approx(math.degrees(0.05))


def test_analyze_rejects_a_missing_bag(tmp_path, capsys):
    assert main([str(tmp_path / 'missing.mcap')]) == 2
    assert 'cannot read' in capsys.readouterr().err


def test_a_wall_clock_recorder_is_mapped_onto_sim_time_through_clock(tmp_path):
    # A recorder started by hand without use_sim_time logs in system time (as rosbag2
    # does), and the sim stamps its parameter events with the system clock too: the
    # unstamped mode and the injection must still come out in sim time.
    wall = 1.8e9                      # [s] system time at sim time 0
    rate = 0.8                        # the graph runs at 0.8x real time
    path = tmp_path / 'wall.mcap'
    q = [qos_profile()]
    with BagWriter(path) as bag:
        clock = bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock', q)
        mode = bag.add_topic('/aela/mode', 'std_msgs/msg/String', q)
        events = bag.add_topic('/parameter_events', 'rcl_interfaces/msg/ParameterEvent', q)
        for k in range(300):
            t = k * TS
            sec, nsec = divmod(round(t * 1e9), 10**9)
            msg = T['rosgraph_msgs/msg/Clock'](clock=T['builtin_interfaces/msg/Time'](
                sec=sec, nanosec=nsec))
            bag.write(clock, round((wall + t / rate) * 1e9),
                      _ser(msg, 'rosgraph_msgs/msg/Clock'))
        bag.write(mode, round((wall + 1.0 / rate) * 1e9), _string('FAULT_DETECTED: motor 2'))
        value = T['rcl_interfaces/msg/ParameterValue'](
            type=8, bool_value=False, integer_value=0, double_value=0.0, string_value='',
            byte_array_value=np.array([], dtype=np.uint8),
            bool_array_value=np.array([], dtype=bool),
            integer_array_value=np.array([], dtype=np.int64),
            double_array_value=np.array([0.0, 0.4, 0.0, 0.0]), string_array_value=[])
        event = T['rcl_interfaces/msg/ParameterEvent'](
            stamp=T['builtin_interfaces/msg/Time'](sec=int(wall), nanosec=0), node='/sim',
            new_parameters=[], changed_parameters=[T['rcl_interfaces/msg/Parameter'](
                name='motor_loss', value=value)], deleted_parameters=[])
        bag.write(events, round((wall + 0.99 / rate) * 1e9),
                  _ser(event, 'rcl_interfaces/msg/ParameterEvent'))
    run = load_run(path)
    assert run.modes[0][0] == pytest.approx(1.0, abs=1e-6)
    assert run.fault_parameters[0][0] == pytest.approx(0.99, abs=1e-6)
    truth = compute_metrics(run)
    assert truth['fault_t_s'] == pytest.approx(0.99, abs=1e-6)
    assert (truth['fault_motor'], truth['fault_loss']) == (2, 0.4)
