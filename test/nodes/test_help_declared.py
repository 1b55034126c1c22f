"""The help's parameter tables are what the nodes really declare (real nodes, one process)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from quadftc_ros.bag import BagWriter, qos_profile
from quadftc_ros.entry_points import NODE_EXECUTABLES
from quadftc_ros.nodes import help as node_help
from quadftc_ros.runner.environment import graph_environment, isolated_domain

pytestmark = pytest.mark.integration

#: Builds every node class in one rclpy context (node-scoped -p overrides give the
#: recorder a bag to write and the replay one to read) and prints {executable: names}.
DECLARED = '''
import importlib, json, sys
import rclpy
from quadftc_ros.entry_points import NODE_EXECUTABLES
from quadftc_ros.nodes.container import COMPOSABLE_NODES
rclpy.init(args=sys.argv[:1] + ['--ros-args', '-p', f'recorder:output:={sys.argv[1]}',
                                '-p', f'replay:bag:={sys.argv[2]}'])
out = {}
for name in NODE_EXECUTABLES:
    target = COMPOSABLE_NODES.get(name, 'quadftc_ros.nodes.replay:Replay')
    module, cls = target.split(':')
    node = getattr(importlib.import_module(module), cls)()
    out[name] = sorted(node._parameters)
    node.destroy_node()
rclpy.shutdown()
print(json.dumps(out))
'''


def test_every_node_declares_exactly_the_parameters_its_help_lists(tmp_path):
    source = tmp_path / 'source.mcap'
    with BagWriter(source) as bag:
        bag.add_topic('/sim/imu', 'sensor_msgs/msg/Imu', [qos_profile()])
    with isolated_domain() as domain:
        done = subprocess.run([sys.executable, '-c', DECLARED, str(tmp_path / 'out.mcap'),
                               str(source)], env=graph_environment(domain), cwd=tmp_path,
                              capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    declared = json.loads(done.stdout.splitlines()[-1])
    assert set(declared) == set(NODE_EXECUTABLES)
    for name, names in declared.items():
        listed = sorted(spec.name for spec in node_help.parameter_table(name))
        assert names == listed, name
