"""The shipped plain-pytest fixture (quadftc_ros.testing), used as the README shows a user."""

import sys
import textwrap

from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

# A node of "your own": it reads the sim's /clock and publishes the sim time it saw.
USER_NODE = textwrap.dedent('''
    import rclpy
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    rclpy.init()
    node = Node('user_node')
    out = node.create_publisher(Float64, '/user/sim_time', 10)
    node.create_subscription(
        Clock, '/clock',
        lambda m: out.publish(Float64(data=m.clock.sec + m.clock.nanosec * 1e-9)), 10)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
''')


def test_a_user_node_runs_against_the_sim_in_the_graphs_domain(ros_graph):
    clock = ros_graph.collect('/clock', Clock)
    seen = ros_graph.collect('/user/sim_time', Float64)
    ros_graph.start('sim', {'mode': 'realtime', 'paused': True, 'camera_period': 0.0})
    ros_graph.start_command('user_node', [sys.executable, '-c', USER_NODE])
    ros_graph.wait_for_nodes(['sim', 'user_node'], timeout_s=30.0)
    ros_graph.release_sim(settle_s=0.5)
    ros_graph.spin_until(lambda: clock and len(seen) > 10, timeout_s=20.0,
                         what='the user node to relay /clock')
    # The user's node sees the same sim time as the test (one domain, one clock).
    assert 0.0 <= seen[-1].data <= clock[-1].clock.sec + clock[-1].clock.nanosec * 1e-9 + 0.05
    assert ros_graph.domain == int(ros_graph.env['ROS_DOMAIN_ID'])



def test_a_node_started_without_its_config_file_takes_the_overrides(ros_graph):
    # The shipped config files hold the nodes' built-in defaults, so what this checks is that
    # the command line stays valid without the file and the overrides still apply.
    sim = ros_graph.start('sim', {'paused': True, 'seed': 7}, use_config=False)
    assert '/config/sim.yaml' not in ' '.join(sim.command)
    ros_graph.wait_for_nodes(['sim'], timeout_s=30.0)
    [paused, seed] = ros_graph.get_parameters('sim', ['paused', 'seed'])
    assert paused.bool_value is True and seed.integer_value == 7
