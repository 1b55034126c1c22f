"""Live parameter changes that cannot break a flight, in the graph of real processes (17.3).

The lockstep hover graph (hover_graph.start_hover) is sent, through each node's standard
parameter service (what `ros2 param set` calls), the four values that broke a flight in
issue 17.3; each is refused with its reason and the parameter keeps its value. A change
inside the safe ranges is still taken live, and the vehicle hovers on. The same values in a
``--params-file`` make the node refuse to start with one line (exit 2).
"""

from __future__ import annotations

import math
import subprocess

import numpy as np
import pytest
from hover_graph import DEEP_QOS, HOVER, MODE_QOS, sim_time, start_hover
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterType
from std_msgs.msg import String

from quadftc_ros.core.frames import euler_from_quat
from quadftc_ros.runner.environment import executable_path, graph_environment, isolated_domain


def _value(ros_graph, node: str, name: str):
    [value] = ros_graph.get_parameters(node, [name])
    if value.type == ParameterType.PARAMETER_DOUBLE_ARRAY:
        return list(value.double_array_value)
    if value.type == ParameterType.PARAMETER_DOUBLE:
        return value.double_value
    return value.string_value


def _refused(ros_graph, node: str, values: dict, *words: str) -> None:
    before = {name: _value(ros_graph, node, name) for name in values}
    results = ros_graph.set_parameters(node, values)
    for (ok, reason), name in zip(results, values, strict=True):
        print(f'/{node} {name}: {reason}')
        assert not ok, f'{node} {name} accepted'
        assert all(word in reason for word in words), reason
        assert _value(ros_graph, node, name) == before[name], f'{node} {name} changed'


def test_flight_breaking_values_are_refused_live_and_a_safe_change_is_taken(ros_graph):
    modes = ros_graph.collect('/aela/mode', String, MODE_QOS)
    truth = ros_graph.collect('/sim/ground_truth', Odometry, DEEP_QOS)
    start_hover(ros_graph)
    ros_graph.spin_until(lambda: sim_time(truth) > 1.0, timeout_s=300.0, what='1 s of hover')
    # 1. The rate loop's torque bound at 1e-6 N m (drift, then 63 deg after a 20 % fault).
    _refused(ros_graph, 'rate_controller', {'torque_limit': [1e-6, 2.0, 0.4]},
             'torque_limit[0] = 1e-06 is outside its safe range', 'one-rotor loss')
    # 2. EKF noise at the top of its declared ranges (ground within 4 s at 44 deg).
    _refused(ros_graph, 'ekf', {'gyro_std': 1.0, 'attitude_std': 1.0, 'position_std': 100.0,
                                'altimeter_std': 10.0, 'angular_accel_std': 100.0,
                                'vertical_accel_std': 100.0}, 'outside its safe range')
    # 3. /sim mode=realtime on a lockstep graph (FAILSAFE, crash, EKF math domain error).
    _refused(ros_graph, 'sim', {'mode': 'realtime'}, 'read-only', 'mode')
    # 4. A mission waypoint at x = 1e9 (41 GiB at the next reset, the supervisor died).
    _refused(ros_graph, 'supervisor', {'mission.waypoints': [1e9, 0.0, 6.0]},
             "outside world 'open_field'", 'mission.waypoints[0] (x)')
    # Inside the safe ranges a change is still taken live, and applied.
    t = sim_time(truth)
    for node, name, value in (('rate_controller', 'torque_limit', [1.5, 1.5, 0.3]),
                              ('ekf', 'gyro_std', 0.004)):
        [(ok, reason)] = ros_graph.set_parameters(node, {name: value})
        assert ok, reason
        assert _value(ros_graph, node, name) == value
    ros_graph.spin_until(lambda: sim_time(truth) > t + 2.0, timeout_s=300.0,
                         what='2 s more of hover')
    # From the accepted change on (the graph's own start-up settles in the first ~1.5 s).
    tilts, heights = [], []
    for msg in truth:
        if sim_time([msg]) < t:
            continue
        q = msg.pose.pose.orientation
        roll, pitch, _ = euler_from_quat(np.array([q.w, q.x, q.y, q.z]))
        tilts.append(math.degrees(max(abs(roll), abs(pitch))))
        heights.append(msg.pose.pose.position.z)
    texts = [m.data for m in modes]
    print(f'after the change at {t:.2f} s: max tilt {max(tilts):.2f} deg, height '
          f'{min(heights):.3f}..{max(heights):.3f} m over {len(tilts)} steps; modes {texts}')
    assert len(tilts) >= 150
    assert max(tilts) < 3.0
    assert abs(min(heights) - HOVER[2]) < 0.2 and abs(max(heights) - HOVER[2]) < 0.2
    assert not any(text.startswith('FAILSAFE') for text in texts), texts


#: (node, --params-file text, what its one line says): the same rules at start-up.
STARTUP_CASES = [
    ('rate_controller', 'torque_limit: [1.0e-6, 2.0, 0.4]',
     'invalid start-up parameter: torque_limit[0] = 1e-06 is outside its safe range'),
    ('ekf', 'gyro_std: 1.0', 'invalid start-up parameter: gyro_std = 1 is outside its safe '
                             'range [0.001, 0.009] rad/s'),
    ('supervisor', 'mission: {waypoints: [1000000000.0, 0.0, 6.0]}',
     "invalid start-up parameters: mission.waypoints[0] (x) = 1e+09 m is outside world "
     "'open_field'"),
    ('position_controller', 'ki: [1.0, 1.0, 40.0]',
     'invalid start-up parameters: position gains of axis z (kp 6.75, ki 40, kd 4.5) are not '
     'stable'),
    ('sim', 'initial_position: [0.0, 0.0, 500.0]',
     'invalid start-up parameters: initial_position[2] (z) = 500 m is outside world'),
]


@pytest.mark.parametrize('node, text, message', STARTUP_CASES,
                         ids=[case[0] for case in STARTUP_CASES])
def test_a_params_file_outside_the_safe_ranges_is_refused_at_start_up(tmp_path, node, text,
                                                                       message):
    path = tmp_path / f'{node}.yaml'
    path.write_text(f'/{node}:\n  ros__parameters:\n    {text}\n')
    with isolated_domain() as domain:  # loopback discovery, a private domain
        done = subprocess.run([str(executable_path(node)), '--ros-args', '--params-file',
                               str(path)], env=graph_environment(domain), capture_output=True,
                              text=True, timeout=60)
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode == 2, done.stderr
    assert len(lines) == 1 and lines[0].startswith(f'[{node}] error: '), done.stderr
    assert message in lines[0], lines[0]
