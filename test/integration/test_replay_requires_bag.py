"""`ros2 run quadftc_ros replay` without a bag: an error naming `bag`, never a file it picks."""

from __future__ import annotations

import subprocess

import pytest

from quadftc_ros.bag import BagWriter, qos_profile
from quadftc_ros.runner.environment import executable_path, graph_environment, isolated_domain

pytestmark = pytest.mark.integration


@pytest.mark.parametrize('args', [[], ['--ros-args', '-p', "bag:=''"]], ids=['default', 'empty'])
def test_replay_without_a_bag_exits_2_naming_the_parameter(tmp_path, args):
    # A bag in the current folder: before the check, `bag: ''` replayed it onto the domain.
    with BagWriter(tmp_path / 'lying_here.mcap') as bag:
        bag.add_topic('/sim/imu', 'sensor_msgs/msg/Imu', [qos_profile()])
    with isolated_domain() as domain:
        done = subprocess.run([str(executable_path('replay')), *args], cwd=tmp_path,
                              env=graph_environment(domain), capture_output=True, text=True,
                              timeout=60)
    assert done.returncode == 2, done.stderr
    errors = [line for line in done.stderr.splitlines() if 'error' in line]
    assert errors == ["[replay] error: parameter 'bag' is required (no bag given): "
                      'ros2 run quadftc_ros replay --ros-args -p bag:=RUN.mcap'], done.stderr
    assert 'replaying' not in done.stderr and 'lying_here' not in done.stderr
