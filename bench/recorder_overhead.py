"""Cost of recording: lockstep real-time factor of sim + echo, without and with the recorder.

The sim (lockstep, airborne at hover) is answered by a minimal command-echo process; the
recorder records every topic. The sim starts paused and is released once the recorder
subscribes its topics (as `quadftc run` does), so every step is in the bag.

Usage: ``python bench/recorder_overhead.py [STEPS] [PAIRS] [--bare]`` (defaults 1500 steps,
3 pairs; ``--bare``: the echo reads only /sim/motor_speeds, so without the recorder most sim
topics have no reader at all and the recorder also pays for their delivery).
Runs alternate without/with so that load from other processes hits both alike; ``overhead``
is 1 - the median over pairs of rtf_with / rtf_without. The last line printed is one JSON
object:
``{"rtf_without", "rtf_with", "overhead", "dropped", "received", "written", ...}``.
``python bench/recorder_overhead.py echo STEPS consume|bare`` is the echo (a subprocess).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

WARMUP_STEPS = 50
STEP_S = 0.01  # sim output period Ts [s]


def _echo(steps: int, consume: bool) -> None:
    """Answer each new /sim/motor_speeds stamp with a hover command carrying that stamp.

    With ``consume`` it also subscribes what the graph's nodes read from the sim (the EKF's
    sensors, everyone's /clock), so that the sim's publishing cost is that of the real graph
    with or without the recorder, and the comparison isolates the recorder.
    """
    import rclpy
    from geometry_msgs.msg import PointStamped, Vector3Stamped
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu, JointState

    from quadftc_ros.core.airframe import load_airframe
    from quadftc_ros.nodes.common import RELIABLE_QOS
    from quadftc_ros.nodes.msgs import nanoseconds_from_msg

    rclpy.init()
    node = Node('overhead_echo')
    publisher = node.create_publisher(JointState, '/control/motor_command', RELIABLE_QOS)
    command = JointState(name=['motor_1', 'motor_2', 'motor_3', 'motor_4'],
                         velocity=[load_airframe().hover_speed] * 4)
    state = {'last': -1, 'first': -1, 'answered': 0, 't0': 0.0}

    def on_speeds(msg: JointState) -> None:
        stamp = nanoseconds_from_msg(msg.header.stamp)
        if stamp <= state['last']:
            return  # the sim republished a step already answered
        state['last'] = stamp
        if state['first'] < 0:
            state['first'] = stamp
        command.header.stamp = msg.header.stamp
        publisher.publish(command)
        state['answered'] += 1
        if state['answered'] == WARMUP_STEPS:
            state['t0'] = time.monotonic()

    node.create_subscription(JointState, '/sim/motor_speeds', on_speeds, RELIABLE_QOS)
    if consume:
        for msg_type, topic in ((Imu, '/sim/imu'), (PointStamped, '/sim/position'),
                                (Vector3Stamped, '/sim/velocity'), (Clock, '/clock')):
            node.create_subscription(msg_type, topic, lambda _msg: None, RELIABLE_QOS)
    deadline = time.monotonic() + 600.0
    while state['answered'] < WARMUP_STEPS + steps and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    elapsed = time.monotonic() - state['t0']
    print(json.dumps({'steps': steps, 'wall_s': elapsed, 'rtf': steps * STEP_S / elapsed,
                      'first_stamp_ns': state['first'], 'last_stamp_ns': state['last']}),
          flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def _run(steps: int, work: Path, record: bool, consume: bool) -> dict:
    """One lockstep run (sim airborne at hover + echo), optionally with the recorder."""
    from quadftc_ros.bag import BagReader
    from quadftc_ros.bag.replay import stamp_ns
    from quadftc_ros.runner.environment import graph_environment, isolated_domain
    from quadftc_ros.runner.graph import node_command, write_parameter_file
    from quadftc_ros.runner.processes import ProcessGroup

    work.mkdir(parents=True, exist_ok=True)
    sim_params = write_parameter_file(work / 'sim.params.yaml', 'sim', {
        'initial_position': [0.0, 0.0, 10.0], 'seed': 5, 'paused': True})
    bag, summary = work / 'run.mcap', work / 'summary.json'
    with isolated_domain() as domain:
        env = graph_environment(domain)
        with ProcessGroup(env, work / 'logs') as group:
            probe = _Probe(domain)
            try:
                if record:
                    rec_params = write_parameter_file(
                        work / 'recorder.params.yaml', 'recorder', {
                            'output': str(bag), 'summary_file': str(summary),
                            'use_sim_time': True,
                            **json.loads(os.environ.get('RECORDER_PARAMS', '{}'))})
                    group.start('recorder', node_command('recorder', rec_params))
                group.start('sim', node_command('sim', sim_params))
                if record:  # before the echo answers step 0 (the sim republishes it till then)
                    probe.wait_subscribed('recorder', _Probe.TOPICS, group, settle_s=2.0)
                echo = subprocess.Popen(
                    [sys.executable, __file__, 'echo', str(steps),
                     'consume' if consume else 'bare'],
                    env=env, stdout=subprocess.PIPE, text=True)
                try:
                    probe.wait_subscribed('overhead_echo', _Probe.TOPICS[:1], group)
                    probe.release_sim()
                    out, _ = echo.communicate(timeout=900)
                finally:
                    if echo.poll() is None:
                        echo.kill()
            finally:
                probe.close()
            result = json.loads(out.strip().splitlines()[-1])
            result['sim_cpu_s'] = _cpu_seconds(group.processes['sim'].popen.pid)
            group.stop('sim')
            if record:
                time.sleep(1.0)  # let the recorder drain its queues
                result['recorder_cpu_s'] = _cpu_seconds(group.processes['recorder'].popen.pid)
                group.stop('recorder', timeout_s=20.0)
    if record:
        report = json.loads(summary.read_text())
        reader = BagReader(bag)
        stamps = {stamp_ns(m.type_name, m.data) for m in reader.messages()
                  if m.topic == '/sim/motor_speeds'}
        # Independent of the recorder's own counts: every step the sim published (all that
        # the echo answered) must be in the bag.
        expected = set(range(result['first_stamp_ns'], result['last_stamp_ns'] + 1,
                             int(STEP_S * 1e9)))
        result['missing_steps'] = len(expected - stamps)
        result.update(dropped=report['dropped'], received=report['received'],
                      written=report['written'], in_bag=sum(
                          t.count for t in reader.topics.values()),
                      bag_complete=reader.complete, bag_bytes=bag.stat().st_size,
                      motor_speeds=reader.topics['/sim/motor_speeds'].count)
    return result


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time a process has used so far [s] (Linux /proc)."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


class _Probe:
    """An rclpy node on the bench's domain: waits for subscriptions, releases the sim."""

    TOPICS = ('/sim/motor_speeds', '/sim/imu', '/sim/ground_truth', '/clock')

    def __init__(self, domain: int) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.node import Node

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = Node('overhead_bench', context=self.context)

    def wait_subscribed(self, node_name: str, topics: tuple[str, ...], group,
                        settle_s: float = 0.5) -> None:
        """Block until ``node_name`` subscribes every topic, then let matching settle."""
        deadline = time.monotonic() + 60.0
        while not all(node_name in {i.node_name for i in
                                    self.node.get_subscriptions_info_by_topic(t)}
                      for t in topics):
            group.check()
            if time.monotonic() > deadline:
                raise TimeoutError(f'{node_name} did not subscribe {topics}')
            time.sleep(0.05)
        # Seeing a subscription here does not mean the sim has matched it yet (each pair of
        # participants runs its own endpoint discovery): give matching time.
        time.sleep(settle_s)

    def release_sim(self) -> None:
        """Set the sim's ``paused`` parameter to false (standard parameter service)."""
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters
        from rclpy.executors import SingleThreadedExecutor

        client = self.node.create_client(SetParameters, '/sim/set_parameters')
        if not client.wait_for_service(timeout_sec=10.0):
            raise TimeoutError('no /sim/set_parameters')
        future = client.call_async(SetParameters.Request(parameters=[Parameter(
            name='paused', value=ParameterValue(type=ParameterType.PARAMETER_BOOL,
                                                bool_value=False))]))
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(self.node)
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        executor.shutdown()
        if not future.done() or not future.result().results[0].successful:
            raise RuntimeError('cannot release the sim')

    def close(self) -> None:
        """Destroy the node and its context."""
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


def main(argv: list[str]) -> None:
    """Alternate runs without/with the recorder and print the comparison."""
    bare = '--bare' in argv
    argv = [a for a in argv if a != '--bare']
    steps = int(argv[0]) if argv else 1500
    pairs = int(argv[1]) if len(argv) > 1 else 3
    work = Path(tempfile.mkdtemp(prefix='quadftc-recorder-overhead-'))
    without, with_rec = [], []
    for i in range(pairs):
        without.append(_run(steps, work / f'without_{i}', record=False, consume=not bare))
        with_rec.append(_run(steps, work / f'with_{i}', record=True, consume=not bare))
        print(f'pair {i}: rtf without {without[-1]["rtf"]:.2f}, with {with_rec[-1]["rtf"]:.2f}'
              f', dropped {with_rec[-1]["dropped"]}, cpu [s]: sim {without[-1]["sim_cpu_s"]:.2f}'
              f' / {with_rec[-1]["sim_cpu_s"]:.2f}, recorder {with_rec[-1]["recorder_cpu_s"]:.2f}',
              flush=True)
    rtf_without = statistics.median(r['rtf'] for r in without)
    rtf_with = statistics.median(r['rtf'] for r in with_rec)
    # Each pair runs back to back, under about the same load from the rest of the machine:
    # the median of the per-pair ratios is less sensitive to load swings between pairs.
    ratio = statistics.median(w['rtf'] / o['rtf'] for w, o in zip(with_rec, without,
                                                                   strict=True))
    print(json.dumps({
        'rtf_without': round(rtf_without, 3),
        'rtf_with': round(rtf_with, 3),
        'overhead': round(1.0 - ratio, 4),
        'overhead_of_medians': round(1.0 - rtf_with / rtf_without, 4),
        'recorder_cpu_ms_per_step': round(1e3 * statistics.median(
            r['recorder_cpu_s'] for r in with_rec) / (steps + WARMUP_STEPS), 4),
        'sim_cpu_extra_ms_per_step': round(1e3 * statistics.median(
            w['sim_cpu_s'] - o['sim_cpu_s'] for w, o in zip(with_rec, without, strict=True))
            / (steps + WARMUP_STEPS), 4),
        'dropped': sum(r['dropped'] + r['missing_steps'] for r in with_rec),
        'missing_steps': sum(r['missing_steps'] for r in with_rec),
        'received': sum(r['received'] for r in with_rec),
        'written': sum(r['written'] for r in with_rec),
        'in_bag': sum(r['in_bag'] for r in with_rec),
        'bags_complete': all(r['bag_complete'] for r in with_rec),
        'steps_per_run': steps, 'pairs': pairs,
        'echo': 'bare' if bare else 'consumes /clock + EKF sensor topics',
        'recorder_cpu_s': [round(r['recorder_cpu_s'], 3) for r in with_rec],
        'rtf_without_runs': [round(r['rtf'], 3) for r in without],
        'rtf_with_runs': [round(r['rtf'], 3) for r in with_rec],
        'work_dir': str(work),
    }))


if __name__ == '__main__':
    if len(sys.argv) > 2 and sys.argv[1] == 'echo':
        _echo(int(sys.argv[2]), consume=sys.argv[3:] == ['consume'])
    else:
        main(sys.argv[1:])
