"""A message in another frame, from outside the graph, in the full graph of real processes.

Issue 17 (point 1): a stray `/aela/setpoint` with frame_id `spoof`, stamped for the steps the
graph was about to take, moved the hovering vehicle 5.4 m in mode NOMINAL: no reader checked
frame_id. Now every decoder requires the frame of wire/names.py FRAMES (`map` for the
setpoint, `base_link` for the IMU) and the readers drop the spoofed messages as malformed
ones, counted and named in their input reports, while the genuine ones keep the hover:
- setpoints: the position controller;
- IMU samples: the EKF, on arrival (it keeps its sensors' bytes until the step; unchecked,
  a spoofed copy arriving after the sim's own took its place, a secondary input's newest
  copy being the one used, and the step's fusion was then rejected, counted nowhere).
Each test pauses the sim, so that the graph holds at a known step k whatever this process
lags behind it, sends spoofed messages stamped for the coming steps, then releases it.
The spoof for k+1 in the setpoint test arrives after the supervisor's own setpoint k+1
(already in the reader's buffer): unchecked, it would replace it and be flown at step k+1
(core/step_sync keeps a secondary input's newest copy).
"""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from hover_graph import (
    DEEP_QOS,
    HOVER,
    MODE_QOS,
    TS,
    latest_report,
    sim_time,
    start_hover,
)
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quadftc_ros.core.frames import quat_from_euler
from quadftc_ros.core.types import SensorSample, Setpoint
from quadftc_ros.nodes.msgs import (
    imu_to_msg,
    key_values_from_msg,
    setpoint_to_msg,
    state_from_msg,
    time_from_msg,
)

SPOOFED = 8  # spoofed messages for the steps k+1.. (fewer than the reader's depth, 10)


class _Hover:
    """The lockstep graph in a hover with what the checks read, paused at a known step."""

    def __init__(self, ros_graph) -> None:
        self.graph = ros_graph
        self.modes = ros_graph.collect('/aela/mode', String, MODE_QOS)
        self.truth = ros_graph.collect('/sim/ground_truth', Odometry, DEEP_QOS)
        self.reports = ros_graph.collect('/diagnostics', DiagnosticArray, DEEP_QOS)
        self.status = ros_graph.collect('/sim/status', DiagnosticArray, DEEP_QOS)

    def fly_and_pause(self) -> int:
        """Start the graph, hover 2 s, pause: the step k the graph holds at."""
        graph = self.graph
        # The stray publisher is a foreign one (issue 17.1, single writers): noted, not a
        # FAILSAFE, so that what is checked here is what its readers do with its messages.
        start_hover(graph, on_foreign='report')
        graph.spin_until(lambda: sim_time(self.truth) > 2.0, timeout_s=300.0,
                         what='2 s of hover')
        graph.spin_for(1.0)  # the stray publisher matched by its readers
        [(ok, reason)] = graph.set_parameters('sim', {'paused': True})
        assert ok, reason
        graph.spin_for(1.0)
        return round(sim_time(self.truth) / TS)

    def resume_for(self, k: int, seconds: float) -> None:
        """Let the spoofed messages reach their idle readers, release, fly ``seconds`` more."""
        graph = self.graph
        graph.spin_for(1.0)
        [(ok, reason)] = graph.set_parameters('sim', {'paused': False})
        assert ok, reason
        graph.spin_until(lambda: sim_time(self.truth) > k * TS + seconds, timeout_s=300.0,
                         what=f'{seconds} s more of hover')
        graph.spin_for(0.5)

    def assert_hover_held(self, k: int, topic: str) -> None:
        after = [state_from_msg(m)[1] for m in self.truth
                 if time_from_msg(m.header.stamp) > k * TS]
        drift = max(float(np.linalg.norm(p - np.array(HOVER))) for p in after)
        print(f'largest distance from the hover after the spoof: {drift:.3f} m')
        assert drift < 0.3  # hover noise: nothing spoofed was flown
        texts = [m.data for m in self.modes]
        print('\n'.join(texts))
        assert texts and texts[-1].startswith('NOMINAL')
        assert not any(text.startswith('FAILSAFE') for text in texts)
        assert any(f'foreign publisher: on {topic}: /test_probe' in text for text in texts)

    def report(self, node: str) -> dict[str, str]:
        report = latest_report(self.reports, node)
        print(node, report)
        return report


def test_a_setpoint_in_a_spoofed_frame_is_dropped_and_the_hover_holds(ros_graph):
    hover = _Hover(ros_graph)
    stray = ros_graph.publisher('/aela/setpoint', MultiDOFJointTrajectory)
    k = hover.fly_and_pause()
    for step in range(k + 1, k + 1 + SPOOFED):  # k+1: after the supervisor's own (above)
        msg = setpoint_to_msg(Setpoint(t=step * TS, position=np.array([5.0, 0.0, 5.0])))
        msg.header.frame_id = 'spoof'
        stray.publish(msg)
    hover.resume_for(k, 2.0)
    report = hover.report('position_controller')
    assert int(report['setpoint.dropped']) == SPOOFED, report
    assert report['setpoint.last_drop'] == (
        "setpoint message in the wrong frame: frame_id 'spoof', expected 'map'"), report
    assert int(report['out_of_window']) == 0, report
    assert float(report['setpoint.accepted_t']) >= k * TS + 1.9, report  # the supervisor's
    hover.assert_hover_held(k, '/aela/setpoint')


def test_imu_samples_in_a_spoofed_frame_are_dropped_on_arrival_and_no_step_is_lost(ros_graph):
    hover = _Hover(ros_graph)
    stray = ros_graph.publisher('/sim/imu', Imu)
    k = hover.fly_and_pause()
    timeouts = int(key_values_from_msg(hover.status[-1], 'sim')['timeouts'])
    for step in range(k + 1, k + 1 + SPOOFED):  # the sim's own come after the release
        # 60 degrees of roll and a 3 rad/s roll rate: fused, a crash.
        sample = SensorSample(step * TS, np.array([3.0, 0.0, 0.0]), np.array([0.0, 8.5, 4.9]),
                              quat_from_euler(1.05, 0.0, 0.0), np.zeros(3), np.zeros(3),
                              np.zeros(4))
        stray.publish(imu_to_msg(sample, 1e-5, 1e-3, 1e-4, frame_id='spoof'))
    hover.resume_for(k, 2.0)
    report = hover.report('ekf')
    assert int(report['imu.dropped']) == SPOOFED, report
    assert report['imu.last_drop'] == (
        "imu message in the wrong frame: frame_id 'spoof', expected 'base_link'"), report
    assert int(report['gaps']) == 0 and int(report['missed_steps']) == 0, report
    sim = key_values_from_msg(hover.status[-1], 'sim')
    assert int(sim['timeouts']) == timeouts, sim  # no step waited for a missing odometry
    hover.assert_hover_held(k, '/sim/imu')
