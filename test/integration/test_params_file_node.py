"""A node executable given a bad --params-file refuses to start: one line, exit 2.

Each file below was an ``RCLError`` traceback with exit 1, or silently ignored (the node
ran on its defaults), before the files were checked in ``nodes/common.run_nodes``.
"""

from __future__ import annotations

import subprocess

import pytest
import rclpy
from rclpy.context import Context

from quadftc_ros.core.param_files import ParamsFileError, read_params_file
from quadftc_ros.runner.environment import executable_path, graph_environment, isolated_domain

#: (name, file text or None for a missing file, what the one line says).
CASES = [
    ('syntax', '/sim:\n  ros__parameters:\n    seed: [1, 2\n', 'is not valid YAML'),
    ('missing', None, 'cannot read parameter file'),
    ('mixed_list', '/sim:\n  ros__parameters:\n    motor_loss: [0.2, 0, 0, 0]\n',
     'a list mixes double and integer values'),
    ('not_a_mapping', '- 1\n- 2\n', 'must map node names to ros__parameters'),
    ('scalar_file', 'hello\n', 'must map node names to ros__parameters'),
    ('unknown_key', '/sim:\n  ros__parameters:\n    sede: 3\n',
     "/sim has no parameter 'sede' (did you mean 'seed'?); its parameters: "),
    ('other_node', '/sym:\n  ros__parameters:\n    seed: 3\n', 'no section for /sim'),
    ('out_of_range', '/sim:\n  ros__parameters:\n    motor_loss: [2.0, 0.0, 0.0, 0.0]\n',
     'motor_loss must be <= 1.0, got 2.0'),
]


@pytest.mark.parametrize('name, text, message', CASES, ids=[c[0] for c in CASES])
def test_the_sim_refuses_a_bad_params_file_with_one_line(tmp_path, name, text, message):
    path = tmp_path / f'{name}.yaml'
    if text is not None:
        path.write_text(text)
    with isolated_domain() as domain:  # loopback discovery, a private domain
        done = subprocess.run([str(executable_path('sim')), '--ros-args', '--params-file',
                               str(path)], env=graph_environment(domain), capture_output=True,
                              text=True, timeout=60)
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode == 2, done.stderr
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith('[sim] error: ') and message in lines[0], lines[0]
    assert 'Traceback' not in done.stderr + done.stdout


def test_a_good_params_file_still_starts_the_node(tmp_path):
    # The shipped config passes the check: the sim starts, then stops on SIGINT with 0.
    from quadftc_ros.core.airframe import default_config_dir

    with isolated_domain() as domain:
        process = subprocess.Popen(
            [str(executable_path('sim')), '--ros-args', '--params-file',
             str(default_config_dir() / 'sim.yaml'), '-p', 'paused:=true'],
            env=graph_environment(domain), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True)
        try:
            with pytest.raises(subprocess.TimeoutExpired):
                process.wait(timeout=5.0)  # still running: it started
        finally:
            process.send_signal(2)
            output, _ = process.communicate(timeout=30)
    assert process.returncode == 0, output


#: Files rcl itself refuses: the check must refuse each too (else a traceback gets through).
RCL_REFUSES = [
    '/sim:\n  ros__parameters:\n    a: [1.0, 2]\n',
    '/sim:\n  ros__parameters:\n    a: [true, 1]\n',
    '/sim:\n  ros__parameters:\n    a:\n',
    '/sim:\n  ros__parameters:\n    a: [[1], [2]]\n',
    '/sim: 5\n',
    '/sim:\n  ros__parameters:\n',
    '/sim:\n  ros__parameters: {a: 1}\n  other: 2\n',
    '- 1\n',
    '/sim:\n  ros__parameters:\n    a: [1, 2\n',
]
#: Files rcl takes: the check must take each too.
RCL_TAKES = [
    '/sim:\n  ros__parameters:\n    a: [1.0, 2.0]\n    b: [1, 2]\n    c: ["x"]\n',
    'uav1:\n  sim:\n    ros__parameters:\n      mission:\n        end: land\n',
    '/**:\n  ros__parameters:\n    use_sim_time: true\n',
    '/sim:\n  ros__parameters: {}\n',
]


def _rcl_parses(path) -> bool:
    context = Context()
    try:
        rclpy.init(args=['--ros-args', '--params-file', str(path)], context=context)
    except Exception:  # noqa: BLE001 - rclpy's RCLError is not exported under a public name
        return False
    rclpy.shutdown(context=context)
    return True


@pytest.mark.parametrize('text', RCL_REFUSES + RCL_TAKES)
def test_the_check_agrees_with_rcl_on_what_parses(tmp_path, text):
    path = tmp_path / 'p.yaml'
    path.write_text(text)
    try:
        read_params_file(path)
        ours = True
    except ParamsFileError:
        ours = False
    assert ours == _rcl_parses(path) == (text in RCL_TAKES)
