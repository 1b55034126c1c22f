"""Simulator speed: headless core real-time factor, and the sim node in lockstep over DDS.

Prints progress lines, then ONE JSON object as the last line:
  core_rtf            simulated s per wall s of core/simulator.py (100 Hz output, physics at
                      physics_hz, sensors and motor lag included)
  physics_hz          the physics rate of core_rtf (the simulator's default)
  core_rtf_500hz      the same at 500 Hz physics
  core_us_per_step    wall time of one output step of the core [us]
  core_rtf_cpu        simulated s per CPU second of the core (what the code costs, whatever
                      else the shared machine runs)
  dds_rtt_ms          a bare two-process DDS round trip (bench/relay_chain.py, 2 hops)
  lockstep_echo_rtf   the `sim` executable in lockstep answered by a minimal echo process
  lockstep_ms_per_step
  lockstep_vs_limit   lockstep_ms_per_step / (dds_rtt_ms + core time per step)
  loadavg_1min        the machine's load when the run ended (best-of-N runs reduce its effect)

`python bench/sim_speed.py echo STEPS` is the echo process (used as a subprocess).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / 'bench'))

WARMUP_STEPS = 50


def core_speed(physics_hz: float, steps: int = 1000, repeats: int = 5
               ) -> tuple[float, float, float]:
    """(real-time factor, wall us per output step, CPU-time RTF) of the core, noise on.

    Best of ``repeats`` runs: the machine is shared, and the minimum measures the code rather
    than the other processes.
    """
    from quadftc_ros.core.airframe import load_airframe
    from quadftc_ros.core.simulator import SimConfig, Simulator

    airframe = load_airframe()
    sim = Simulator(SimConfig(physics_rate_hz=physics_hz, initial_position=(0.0, 0.0, 10.0),
                              seed=3), airframe)
    # A slowly varying, asymmetric command so that the motor lag and all terms are live.
    commands = [[airframe.hover_speed * (1.0 + 0.02 * ((k // 7 + i) % 3 - 1))
                 for i in range(4)] for k in range(64)]
    best, best_cpu = float('inf'), float('inf')
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        for k in range(steps):
            sim.step(commands[k % 64])
            sim.sensors()
        best = min(best, time.perf_counter() - start)
        best_cpu = min(best_cpu, time.process_time() - start_cpu)
    simulated = steps * sim.output_period
    return simulated / best, 1e6 * best / steps, simulated / best_cpu


def _echo(steps: int) -> None:
    """Answer every new /sim/motor_speeds stamp with a hover command stamped the same."""
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from quadftc_ros.core.airframe import load_airframe
    from quadftc_ros.nodes.common import RELIABLE_QOS
    from quadftc_ros.nodes.msgs import nanoseconds_from_msg

    hover = [load_airframe().hover_speed] * 4
    rclpy.init()
    node = Node('sim_speed_echo')
    publisher = node.create_publisher(JointState, '/control/motor_command', RELIABLE_QOS)
    state = {'last': -1, 'answered': 0, 't0': 0.0, 'done': False}
    command = JointState(name=['motor_1', 'motor_2', 'motor_3', 'motor_4'], velocity=hover)

    def on_speeds(msg: JointState) -> None:
        stamp = nanoseconds_from_msg(msg.header.stamp)
        if stamp <= state['last']:
            return  # a republished step already answered
        state['last'] = stamp
        command.header.stamp = msg.header.stamp
        publisher.publish(command)
        state['answered'] += 1
        if state['answered'] == WARMUP_STEPS:
            state['t0'] = time.monotonic()
        if state['answered'] >= WARMUP_STEPS + steps:
            state['done'] = True

    node.create_subscription(JointState, '/sim/motor_speeds', on_speeds, RELIABLE_QOS)
    deadline = time.monotonic() + 300.0
    while not state['done'] and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    elapsed = time.monotonic() - state['t0']
    print(json.dumps({'steps': steps, 'wall_s': elapsed, 'ms_per_step': 1e3 * elapsed / steps,
                      'rtf': steps * 0.01 / elapsed}))
    node.destroy_node()
    rclpy.try_shutdown()


def lockstep_echo(steps: int, log_dir: Path) -> dict:
    """Run the sim executable (lockstep, defaults, airborne) against the echo process."""
    from quadftc_ros.runner.environment import graph_environment, isolated_domain
    from quadftc_ros.runner.graph import node_command, write_parameter_file
    from quadftc_ros.runner.processes import ProcessGroup

    log_dir.mkdir(parents=True, exist_ok=True)
    override = write_parameter_file(log_dir / 'sim.params.yaml', 'sim',
                                    {'initial_position': [0.0, 0.0, 10.0], 'seed': 5})
    with isolated_domain() as domain:
        env = graph_environment(domain)
        with ProcessGroup(env, log_dir) as group:
            group.start('sim', node_command('sim', override))
            echo = subprocess.run([sys.executable, __file__, 'echo', str(steps)], env=env,
                                  capture_output=True, text=True, timeout=400, check=True)
    return json.loads(echo.stdout.strip().splitlines()[-1])


def main() -> None:
    """Measure everything and print the JSON summary last."""
    from relay_chain import measure_relay_chain

    from quadftc_ros.core.simulator import SimConfig

    physics_hz = SimConfig().physics_rate_hz
    core_rtf, core_us, core_cpu = core_speed(physics_hz)
    print(f'core: rtf {core_rtf:.1f} at {physics_hz:g} Hz physics ({core_us:.1f} us/step, '
          f'{core_cpu:.1f} per CPU second)')
    core_rtf_500, _, _ = core_speed(500.0)
    print(f'core: rtf {core_rtf_500:.1f} at 500 Hz physics')
    log_dir = Path('/tmp/quadftc-bench-sim-speed')
    # Alternate the two DDS measurements and keep the best of each, so that both see the
    # same machine load as far as possible.
    rtts, echoes = [], []
    for _ in range(3):
        rtts.append(measure_relay_chain(2, steps=1000, log_dir=log_dir / 'relay'))
        print(f'bare DDS round trip: {rtts[-1]["ms_per_step"]:.3f} ms')
        echoes.append(lockstep_echo(1000, log_dir / 'echo'))
        print(f'lockstep sim + echo: {echoes[-1]["ms_per_step"]:.3f} ms/step, '
              f'rtf {echoes[-1]["rtf"]:.1f}')
    rtt = min(rtts, key=lambda r: r['ms_per_step'])
    echo = min(echoes, key=lambda r: r['ms_per_step'])
    limit_ms = rtt['ms_per_step'] + core_us * 1e-3
    print(json.dumps({
        'core_rtf': round(core_rtf, 1), 'physics_hz': physics_hz,
        'core_rtf_500hz': round(core_rtf_500, 1), 'core_us_per_step': round(core_us, 1),
        'core_rtf_cpu': round(core_cpu, 1),
        'dds_rtt_ms': round(rtt['ms_per_step'], 4),
        'lockstep_echo_rtf': round(echo['rtf'], 2),
        'lockstep_ms_per_step': round(echo['ms_per_step'], 4),
        'lockstep_vs_limit': round(echo['ms_per_step'] / limit_ms, 3),
        # The machine is shared: the load during the run says how much to trust the above.
        'loadavg_1min': round(os.getloadavg()[0], 2),
    }))


if __name__ == '__main__':
    if len(sys.argv) > 2 and sys.argv[1] == 'echo':
        _echo(int(sys.argv[2]))
    else:
        main()
