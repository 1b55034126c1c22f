"""Every DDS socket of a running graph is bound to 127.0.0.1 (issue 17, point 2).

Six node processes fly the lockstep loop (sim, ekf, fdi and the three controllers: every
step needs all of them, so they demonstrably talk; six processes plus the test's own
participant also exceed Fast DDS's default of four discovery peer ids). One of them, fdi,
is started with only ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and no profile variable,
as ``ros2 run quadftc_ros fdi`` in a user's shell would be: its own start-up
(nodes/dds_profile.py) must apply the loopback profile. Then the UDP and TCP sockets of each
node process and of the test process are read from /proc/<pid>/net/* (by the socket inodes
in /proc/<pid>/fd) and from `ss -uanp` / `ss -tanp`: all on 127.0.0.1, none on 0.0.0.0 or
another interface, and each node has Fast DDS shared-memory ports mapped: its user data
still goes through shared memory (the same-host fast path; a profile that listed a
default unicast locator once sent it all over UDP instead). And the same for
``quadftc run``: the runner process and the seven node processes it starts.
"""

import os
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from process_audit import processes_on_domain
from socket_audit import proc_sockets, shared_memory_ports, ss_sockets

from quadftc_ros.nodes.dds_profile import PROFILE_VARIABLES
from quadftc_ros.runner.environment import isolated_domain

CLI = 'import sys; from quadftc_ros.cli import main; sys.exit(main())'

HOVER_Z = 2.0
NODES = ('sim', 'ekf', 'fdi', 'rate_controller', 'attitude_controller', 'position_controller')


def _start_as_a_user_would(ros_graph, name: str):
    """Start ``name`` with loopback discovery but no Fast DDS profile in its environment."""
    env = {k: v for k, v in ros_graph.env.items() if k not in PROFILE_VARIABLES}
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    saved = ros_graph.group.env
    ros_graph.group.env = env
    try:
        return ros_graph.start(name)
    finally:
        ros_graph.group.env = saved


def test_every_socket_of_a_flying_graph_is_on_loopback(ros_graph):
    odom = ros_graph.collect('/ekf/odom', Odometry)
    status = ros_graph.collect('/fdi/status', DiagnosticArray)
    ros_graph.start('sim', {'initial_position': [0.0, 0.0, HOVER_Z], 'camera_period': 0.0,
                            'step_timeout': 3600.0, 'paused': True})
    ros_graph.start('ekf')
    _start_as_a_user_would(ros_graph, 'fdi')
    for name in ('rate_controller', 'attitude_controller'):
        ros_graph.start(name, {'odom_topic': '/ekf/odom'})
    ros_graph.start('position_controller', {'odom_topic': '/ekf/odom',
                                            'setpoint_source': 'waypoints',
                                            'waypoints': [0.0, 0.0, HOVER_Z]})
    ros_graph.wait_for_nodes(list(NODES), timeout_s=30.0)
    ros_graph.release_sim(settle_s=2.0)
    # 100 lockstep steps: each one went sim -> ekf -> controllers -> sim, fdi alongside.
    ros_graph.spin_until(lambda: len(odom) >= 100 and len(status) >= 10, timeout_s=60.0,
                         what='100 steps of the closed loop and fdi status')

    pids = {name: ros_graph.group.processes[name].popen.pid for name in NODES}
    pids['test process'] = os.getpid()
    listed_by_ss = {}
    for name, pid in pids.items():
        sockets = proc_sockets(pid)
        assert sockets, f'{name}: no UDP/TCP socket found (is this reading the right pid?)'
        elsewhere = [s for s in sockets if s[1] != '127.0.0.1']
        assert not elsewhere, f'{name} (pid {pid}) has sockets off loopback: {elsewhere}'
        listed = ss_sockets(pid)
        if listed is not None:
            listed_by_ss[name] = listed
            assert listed, f'{name}: ss lists no socket for pid {pid}'
            elsewhere = [s for s in listed if s[1] != '127.0.0.1']
            assert not elsewhere, f'ss: {name} (pid {pid}) has sockets off loopback: {elsewhere}'
        if name != 'test process':
            assert shared_memory_ports(pid), f'{name}: user data does not use shared memory'
    assert not listed_by_ss or set(listed_by_ss) == set(pids)  # ss saw every process


def test_the_runner_and_every_process_it_starts_stay_on_loopback(tmp_path):
    # `quadftc run` as a user types it: the runner's own node and its seven children.
    with isolated_domain() as domain:
        command = [sys.executable, '-c', CLI, 'run', 'hover_fault', '--no-bag', '--quiet',
                   '--duration', '1', '--domain-id', str(domain), '--log-dir', str(tmp_path)]
        runner = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  text=True)
        seen: dict[int, list] = {}
        try:
            deadline = time.monotonic() + 240.0
            while runner.poll() is None and time.monotonic() < deadline:
                for pid, _ in [*processes_on_domain(domain), (runner.pid, 'runner')]:
                    try:
                        sockets = proc_sockets(pid)
                    except OSError:  # ended meanwhile
                        continue
                    if sockets:
                        seen[pid] = sockets
                time.sleep(0.3)
        finally:
            if runner.poll() is None:
                runner.kill()
            output = runner.communicate()[0]
    assert runner.returncode == 0, output
    assert runner.pid in seen and len(seen) >= 8, (seen, output)  # runner + seven nodes
    elsewhere = {pid: [s for s in sockets if s[1] != '127.0.0.1'] for pid, sockets in seen.items()}
    assert not any(elsewhere.values()), elsewhere
