"""A bare DDS relay chain of minimal node processes: the speed limit of N hops in series.

`python bench/relay_chain.py driver|relay ...` is used as a subprocess by graph_perf.py. The
driver publishes a stamped message on /relay/hop0, N relay processes forward it hop by hop,
and the last hop returns to the driver, which then publishes the next step: exactly the
lockstep pattern of the real graph, without any computation. Messages are
sensor_msgs/JointState with four values, the size of a motor command.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import JointState

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quadftc_ros.nodes.common import RELIABLE_QOS  # noqa: E402
from quadftc_ros.runner.environment import graph_environment, isolated_domain  # noqa: E402
from quadftc_ros.runner.processes import ProcessGroup  # noqa: E402


def _relay(index: int) -> None:
    rclpy.init()
    node = Node(f'relay_{index}')
    publisher = node.create_publisher(JointState, f'/relay/hop{index + 1}', RELIABLE_QOS)
    node.create_subscription(JointState, f'/relay/hop{index}', publisher.publish, RELIABLE_QOS)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _driver(hops: int, steps: int, period_s: float) -> None:
    rclpy.init()
    node = Node('relay_driver')
    publisher = node.create_publisher(JointState, '/relay/hop0', RELIABLE_QOS)
    state = {'step': 0, 'done': False, 't0': 0.0, 'last_sent': 0.0}

    def send() -> None:
        msg = JointState()
        msg.header.stamp.sec = state['step']
        msg.name = ['motor_1', 'motor_2', 'motor_3', 'motor_4']
        msg.velocity = [float(state['step'])] * 4
        state['last_sent'] = time.monotonic()
        publisher.publish(msg)

    def on_return(msg: JointState) -> None:
        if msg.header.stamp.sec != state['step']:
            return
        state['step'] += 1
        if state['step'] == 50:  # warm-up done
            state['t0'] = time.monotonic()
        if state['step'] >= steps + 50:
            state['done'] = True
            return
        send()

    node.create_subscription(JointState, f'/relay/hop{hops - 1}', on_return, RELIABLE_QOS)
    # Wait for the chain to connect, then go (resend until the first step returns).
    while state['step'] == 0:
        send()
        rclpy.spin_once(node, timeout_sec=0.2)
    while not state['done']:
        rclpy.spin_once(node, timeout_sec=0.5)
        if time.monotonic() - state['last_sent'] > 1.0:
            send()  # a lost message would stall the chain; reliable QoS makes this rare
    elapsed = time.monotonic() - state['t0']
    print(json.dumps({'hops': hops, 'steps': steps, 'wall_s': elapsed,
                      'rtf': steps * period_s / elapsed, 'ms_per_step': 1e3 * elapsed / steps}))
    node.destroy_node()
    rclpy.try_shutdown()


def measure_relay_chain(hops: int, steps: int = 1000, period_s: float = 0.01,
                        log_dir: Path | None = None) -> dict:
    """Run a driver and ``hops - 1`` relays: ``hops`` messages in series per step.

    Returns {'hops', 'steps', 'wall_s', 'rtf', 'ms_per_step'}.
    """
    if hops < 1:
        raise ValueError('hops must be >= 1')
    log_dir = Path(log_dir or '/tmp/quadftc-relay')
    with isolated_domain() as domain:
        env = graph_environment(domain)
        with ProcessGroup(env, log_dir) as group:
            for index in range(hops - 1):
                group.start(f'relay_{index}', [sys.executable, __file__, 'relay', str(index)])
            driver = subprocess.run(
                [sys.executable, __file__, 'driver', str(hops), str(steps), str(period_s)],
                env=env, capture_output=True, text=True, timeout=600, check=True)
    return json.loads(driver.stdout.strip().splitlines()[-1])


if __name__ == '__main__':
    if len(sys.argv) > 2 and sys.argv[1] == 'relay':
        _relay(int(sys.argv[2]))
    elif len(sys.argv) > 4 and sys.argv[1] == 'driver':
        _driver(int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]))
    else:
        for hop_count in (2, 3, 4, 5):
            print(json.dumps(measure_relay_chain(hop_count, steps=500)))
