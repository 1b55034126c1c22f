"""Plain-pytest integration testing: real node processes on an isolated DDS domain.

No launch_testing: a test starts the graph's executables as OS processes (each with its
config/<node>.yaml and the test's parameters on top), talks to them over DDS from an
in-test rclpy node, and everything is stopped at teardown, pass or fail. Each graph gets
its own ROS_DOMAIN_ID (domain_coordinator) and loopback-only discovery.

In your own project (a ``conftest.py``)::

    from quadftc_ros.testing import ros_graph  # noqa: F401  (the fixture)

    def test_the_sim_publishes_the_clock(ros_graph):
        clock = ros_graph.collect('/clock', Clock)
        ros_graph.start('sim', {'mode': 'lockstep', 'paused': True})
        ros_graph.wait_for_nodes(['sim'])
        ros_graph.release_sim()
        ros_graph.spin_until(lambda: clock, timeout_s=10, what='/clock')

``RosGraph.start_command`` runs a node of your own (any command line) in the same domain,
so it can be tested against the simulator and the controllers.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile

from quadftc_ros.nodes.common import RELIABLE_QOS
from quadftc_ros.nodes.dds_profile import apply_loopback_profile
from quadftc_ros.runner.environment import graph_environment, isolated_domain
from quadftc_ros.runner.graph import CHAIN_CONNECTIONS, node_command, write_parameter_file
from quadftc_ros.runner.monitor import (
    get_remote_parameters,
    missing_connections,
    set_remote_parameters,
)
from quadftc_ros.runner.processes import NodeProcess, ProcessGroup

__all__ = ['RosGraph', 'ros_graph']

# The in-test nodes (RosGraph's probe, a test's own) discover on loopback too, as the graph's
# processes do (graph_environment), unless the environment names another range; and their
# sockets are on 127.0.0.1 like the nodes' (the loopback Fast DDS profile). At import: the
# profile is read when the test process creates its first participant.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
apply_loopback_profile(os.environ)


class RosGraph:
    """Node processes plus an in-test rclpy node, all on one private domain."""

    def __init__(self, work_dir: Path) -> None:
        self.work_dir = Path(work_dir)
        self._stack = contextlib.ExitStack()
        self.domain = self._stack.enter_context(isolated_domain())
        self.env = graph_environment(self.domain)
        self.group = self._stack.enter_context(ProcessGroup(self.env, self.work_dir / 'logs'))
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain)
        self.node = Node('test_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def close(self) -> None:
        """Stop every process and the in-test node."""
        try:
            self.group.stop_all()
        finally:
            self.executor.shutdown()
            self.node.destroy_node()
            rclpy.try_shutdown(context=self.context)
            self._stack.close()

    def start(self, name: str, params: dict[str, Any] | None = None,
              use_config: bool = True) -> NodeProcess:
        """Start executable ``name`` with config/<name>.yaml and ``params`` on top.

        ``use_config=False`` starts it from its built-in defaults plus ``params`` only.
        """
        params = {'use_sim_time': name != 'sim', **(params or {})}
        override = write_parameter_file(self.work_dir / f'{name}.params.yaml', name, params)
        return self.group.start(name, node_command(name, override, use_config=use_config))

    def start_command(self, name: str, command: list[str]) -> NodeProcess:
        """Start any command line (a node of your own) as ``name`` in this graph's domain.

        It inherits the graph's environment (ROS_DOMAIN_ID, loopback discovery); its
        output goes to the graph's log directory and it is stopped at teardown.
        """
        return self.group.start(name, list(command))

    def spin_until(self, predicate: Callable[[], Any], timeout_s: float = 10.0,
                   what: str = 'condition') -> Any:
        """Spin the test node until ``predicate()`` is truthy; fail the test on timeout."""
        deadline = time.monotonic() + timeout_s
        while True:
            value = predicate()
            if value:
                return value
            self.group.check()
            if time.monotonic() > deadline:
                raise AssertionError(f'timed out after {timeout_s} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.02)

    def spin_for(self, seconds: float) -> None:
        """Spin the test node for a wall-time interval."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def wait_for_nodes(self, names: list[str], timeout_s: float = 20.0) -> None:
        """Block until every node in ``names`` is discovered."""
        self.spin_until(lambda: set(names) <= set(self.node.get_node_names()), timeout_s,
                        f'nodes {names}')

    def release_sim(self, settle_s: float = 1.5, timeout_s: float = 60.0) -> None:
        """Un-pause a sim started with ``paused: True`` once the graph is wired.

        Waits until every chain connection between the started nodes has its publishers
        and subscribers in the graph (as the runner does), lets the matching settle, then
        sets ``paused: False``: no reader can miss step 0, so the lockstep chain never
        waits on a late joiner.
        """
        started = set(self.group.processes)
        links = [link for link in CHAIN_CONNECTIONS if set(link[1] + link[2]) <= started]
        self.spin_until(lambda: not missing_connections(self.node, links), timeout_s,
                        'the chain wired')
        self.spin_for(settle_s)
        [(ok, reason)] = self.set_parameters('sim', {'paused': False})
        assert ok, f'could not release the sim: {reason}'

    def collect(self, topic: str, msg_type, qos: QoSProfile = RELIABLE_QOS,
                keep: int = 100_000) -> list:
        """Subscribe ``topic`` and return the (growing) list of received messages."""
        received: list = []

        def _on_message(msg) -> None:
            received.append(msg)
            if len(received) > keep:
                del received[0]

        self.node.create_subscription(msg_type, topic, _on_message, qos)
        return received

    def publisher(self, topic: str, msg_type, qos: QoSProfile = RELIABLE_QOS):
        """Create a publisher on the test node."""
        return self.node.create_publisher(msg_type, topic, qos)

    def set_parameters(self, target: str, values: dict[str, Any],
                       timeout_s: float = 5.0) -> list[tuple[bool, str]]:
        """The standard parameter service call (what `ros2 param set` does)."""
        return set_remote_parameters(self.node, target, values, timeout_s, self.executor)

    def get_parameters(self, target: str, names: list[str], timeout_s: float = 5.0):
        """The standard get_parameters service call."""
        return get_remote_parameters(self.node, target, names, timeout_s, self.executor)

    def call(self, srv_type, name: str, request=None, timeout_s: float = 5.0):
        """Call a service and return its response (AssertionError on timeout)."""
        client = self.node.create_client(srv_type, name)
        try:
            assert client.wait_for_service(timeout_sec=timeout_s), f'no service {name}'
            future = client.call_async(request or srv_type.Request())
            self.spin_until(future.done, timeout_s, f'response of {name}')
            return future.result()
        finally:
            self.node.destroy_client(client)


@pytest.fixture
def ros_graph(tmp_path):
    """A RosGraph whose processes are all stopped at teardown, pass or fail."""
    graph = RosGraph(tmp_path)
    try:
        yield graph
    finally:
        graph.close()
