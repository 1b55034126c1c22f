"""/sim/reset right after a landing with a fault, in the full graph of real processes.

Every episode hovers low, gets a rotor loss injected (the sim's motor_loss parameter), is
detected, lands in place, and is reset as soon as LANDED is on /aela/mode. Each new episode
must start clean: no detection, NOMINAL, and the same flight as the first episode. Messages
of the old episode still in flight at the reset (the estimate of its last step, the FDI's
latched status, the rate loop's command) must not leak into the new one.
"""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from std_srvs.srv import Trigger

from quadftc_ros.nodes.msgs import (
    fault_estimate_from_msg,
    key_values_from_msg,
    nanoseconds_from_msg,
)

DEEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                      reliability=ReliabilityPolicy.RELIABLE)
MODE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
TS_NS = 10_000_000
RESETS = 20
STEPS = 30  # steps of each episode compared with the first one, before the fault
HOVER_Z = 0.45
# Short episodes: hover low, land in place at once (no site search: without a camera there is
# no site to find, so the last resort at once), no transit height, no settling pause, quickly.
SUPERVISOR = {'mission.waypoints': [0.0, 0.0, HOVER_Z], 'mission.cruise_speed_mps': 1.0,
              'low_altitude': 0.3, 'site_wait': 0.05, 'site_search_time': 0.0,
              'approach_altitude_min': 0.0,
              'settle_time_min': 0.0, 'flare_height': 0.1, 'final_descent_rate': 0.6,
              'touchdown_confirm_time': 0.05, 'input_timeout': 3.0}
BAD_MODES = ('FAULT_DETECTED', 'RECONFIGURED', 'EMERGENCY_LANDING', 'LANDED', 'FAILSAFE')


def _step(msg) -> int:
    return round(nanoseconds_from_msg(msg.header.stamp) / TS_NS)


def _state(msg: Odometry) -> tuple[float, ...]:
    pose, twist = msg.pose.pose, msg.twist.twist
    return (pose.position.x, pose.position.y, pose.position.z, pose.orientation.w,
            pose.orientation.x, pose.orientation.y, pose.orientation.z, twist.linear.x,
            twist.linear.y, twist.linear.z, twist.angular.x, twist.angular.y, twist.angular.z)


def _episode_start(sim_status: list, episode: int) -> int | None:
    """First step of ``episode``, from /sim/status (sent at once on the new episode)."""
    steps = [int(values['step']) for values in
             (key_values_from_msg(m, 'sim') for m in sim_status)
             if values.get('episode') == str(episode)]
    return min(steps) if steps else None


def _flight(truth: list, start: int) -> dict[int, tuple[float, ...]]:
    """True states by step of the episode (0, 1, ...), the latest copy of each.

    (A step that shares its stamp with one of the old episode is received after it.) Keyed
    by step so that a message this test's own reader missed (a test process busy between
    episodes on a loaded machine can fall 100 samples behind the sim's writer history)
    is a missing row, not a shifted one.
    """
    return {_step(m) - start: _state(m) for m in truth if start <= _step(m) < start + STEPS}


def _start(ros_graph) -> None:
    ros_graph.start('sim', {'initial_position': [0.0, 0.0, HOVER_Z], 'camera_period': 0.0,
                            'step_timeout': 3.0, 'paused': True, 'seed': 5})
    names = ['ekf', 'fdi', 'rate_controller', 'attitude_controller', 'position_controller']
    for name in names:
        ros_graph.start(name, {'input_timeout': 3.0})
    ros_graph.start('supervisor', SUPERVISOR)
    ros_graph.wait_for_nodes(['sim', *names, 'supervisor'], timeout_s=60.0)
    ros_graph.release_sim(settle_s=2.0)


def test_twenty_resets_after_a_faulty_landing_each_fly_the_first_episode_again(ros_graph):
    modes = ros_graph.collect('/aela/mode', String, MODE_QOS)
    fdi = ros_graph.collect('/fdi/status', DiagnosticArray, DEEP_QOS, keep=5000)
    truth = ros_graph.collect('/sim/ground_truth', Odometry, DEEP_QOS, keep=5000)
    sim_status = ros_graph.collect('/sim/status', DiagnosticArray, DEEP_QOS, keep=5000)
    _start(ros_graph)
    first: dict[int, tuple[float, ...]] = {}
    since = 0  # modes of the current episode start here
    for episode in range(RESETS + 1):
        ros_graph.spin_until(lambda e=episode: _episode_start(sim_status, e) is not None,
                             30.0, f'episode {episode} on /sim/status')
        start = _episode_start(sim_status, episode)
        ros_graph.spin_until(lambda k=start + STEPS: truth and _step(truth[-1]) >= k, 60.0,
                             f'episode {episode} flying')
        flown = _flight(truth, start)
        first = first or flown
        # No detection (statuses stamped after the first step: the FDI's of the new episode).
        detections = [f for f in (fault_estimate_from_msg(m) for m in fdi
                                  if _step(m) > start) if f.any_detected]
        assert not detections, (episode, detections[0])
        now = [m.data for m in modes[since:]]
        assert now and not any(m.startswith(BAD_MODES) for m in now), (episode, now)
        # Flying the mission again: the same flight as the first episode, up to the float
        # rounding of the absolute sim times the nodes take dt from (~1e-13).
        common = sorted(set(flown) & set(first))
        assert len(common) >= STEPS * 2 // 3, (episode, sorted(flown), sorted(first))
        np.testing.assert_allclose([flown[k] for k in common], [first[k] for k in common],
                                   rtol=0.0, atol=1e-9, err_msg=f'episode {episode}')
        if episode == RESETS:
            break
        # A 30 % loss on motor 2: detected, and a landing in place (low altitude).
        [(ok, reason)] = ros_graph.set_parameters('sim', {'motor_loss': [0.0, 0.3, 0.0, 0.0]})
        assert ok, reason
        faulty = len(modes)
        ros_graph.spin_until(lambda n=faulty: any(m.data.startswith('LANDED')
                                                  for m in modes[n:]),
                             60.0, f'episode {episode} landed')
        since = len(modes)
        response = ros_graph.call(Trigger, '/sim/reset')
        assert response.success, response.message
