"""Replay of a reference bag into fresh `ekf` + `fdi` nodes: the live identification again.

Same motor, magnitude within 0.02, same detection step as the live run recorded in the bag.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray

from quadftc_ros.analysis import compute_metrics, load_run
from quadftc_ros.nodes.msgs import fault_estimate_from_msg

pytestmark = pytest.mark.integration

BAGS = Path(__file__).resolve().parents[2] / 'bags'
TS = 0.01
# What the EKF and FDI read: the sim's sensors, the rate loop's wrench, the clock, episode.
INPUTS = ['/clock', '/sim/imu', '/sim/position', '/sim/velocity', '/sim/motor_speeds',
          '/control/wrench', '/sim/episode']


@pytest.mark.parametrize('bag_name', ['ref_fig9_motor2_40.mcap', 'ref_fig10_motor1_40.mcap'])
def test_replay_into_fresh_ekf_and_fdi_reproduces_the_identification(ros_graph, bag_name):
    bag = BAGS / bag_name
    if not bag.exists():
        pytest.skip(f'{bag} not generated yet (docs/recording.md: reference bags)')
    live = compute_metrics(load_run(bag))
    assert live['identified_motor'] == live['fault_motor']  # the reference run itself

    statuses = ros_graph.collect('/fdi/status', DiagnosticArray)
    ros_graph.start('ekf')
    ros_graph.start('fdi')
    ros_graph.wait_for_nodes(['ekf', 'fdi'])
    replay = ros_graph.start('replay', {
        'bag': str(bag), 'topics': INPUTS, 'rate': 0.0, 'pace_topic': '/fdi/status',
        'pace_inputs': ['/sim/imu'], 'pace_timeout': 2.0, 'use_sim_time': False,
        'wait_for_topics': ['/sim/imu', '/control/wrench', '/ekf/odom']})
    ros_graph.group.expected_exit.add('replay')
    ros_graph.spin_until(lambda: replay.popen.poll() is not None, 240, 'the replay to end')
    assert replay.popen.returncode == 0, replay.log_tail()
    ros_graph.spin_for(0.5)

    assert statuses, 'no /fdi/status from the re-run'
    final = fault_estimate_from_msg(statuses[-1])
    motor = int(np.nanargmin(np.where(final.detected, final.detected_at, np.inf))) + 1
    assert final.detected.any()
    assert motor == live['identified_motor']
    loss = 1.0 - final.effectiveness[motor - 1]
    assert abs(loss - live['identified_loss']) <= 0.02, (loss, live['identified_loss'])
    step = round(final.detected_at[motor - 1] / TS)
    assert step == round(live['detected_at_s'] / TS), (step, live['detected_at_s'])
    print(f'{bag_name}: live motor {live["identified_motor"]} loss '
          f'{live["identified_loss"]:.4f} step {round(live["detected_at_s"] / TS)}; replay '
          f'motor {motor} loss {loss:.4f} step {step}')
    assert math.isfinite(final.detected_at[motor - 1])
    assert 'pace_timeouts' in replay.log_path.read_text()
