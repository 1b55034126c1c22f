"""-h/--help and the argument check of every node executable (nodes/help.py), before rclpy."""

from __future__ import annotations

import importlib.util
import io
import subprocess
import sys
from pathlib import Path

import pytest

from quadftc_ros.entry_points import NODE_EXECUTABLES
from quadftc_ros.nodes import help as node_help
from quadftc_ros.runner.environment import executable_path
from quadftc_ros.topology import CHAIN_CONNECTIONS, SINGLE_WRITERS

ROOT = Path(__file__).resolve().parents[2]
#: Runs an executable's main as its launcher does, with rclpy's initialisation and the
#: context (which every Node needs before it can create its DDS participant) replaced by
#: exit code 99: a help that started rclpy or built a node cannot pass.
GUARDED_MAIN = '''
import sys
import rclpy
import rclpy.context

def refuse(*args, **kwargs):
    print('rclpy was initialised', file=sys.stderr)
    raise SystemExit(99)

rclpy.init = refuse
rclpy.context.Context.init = refuse
module, function = sys.argv[1].split(':')
main = getattr(__import__(module, fromlist=[function]), function)
sys.argv = sys.argv[2:]
sys.exit(main())
'''


def _guarded(name: str, *args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-c', GUARDED_MAIN, NODE_EXECUTABLES[name], name,
                           *args], capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize('name', sorted(NODE_EXECUTABLES))
def test_help_lists_every_parameter_and_exits_0_without_starting_rclpy(name):
    done = _guarded(name, '-h')
    assert done.returncode == 0, done.stderr
    text = done.stdout
    for spec in node_help.parameter_table(name):
        assert f'\n  {spec.name} (' in text, spec.name
    assert 'example:\n  ros2 run quadftc_ros ' + name in text
    module = importlib.import_module(NODE_EXECUTABLES[name].split(':')[0])
    assert text.startswith(module.__doc__.strip().split()[0])
    assert 'rclpy was initialised' not in done.stderr


def test_ros2_run_launcher_answers_help_after_ros_args_too():
    # The launcher that `ros2 run quadftc_ros sim` executes (lib/quadftc_ros/sim).
    for args in (['-h'], ['--ros-args', '-p', 'seed:=3', '--help']):
        done = subprocess.run([str(executable_path('sim')), *args], capture_output=True,
                              text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        assert '  motor_loss (double array; default [0, 0, 0, 0]; range [0, 1]; length 4' \
            in done.stdout
        assert '  mode (string; default lockstep; one of lockstep|realtime; read-only)' \
            in done.stdout


@pytest.mark.parametrize('args, says', [
    (['--ros-args', '--bogus'], 'unknown ROS argument --bogus:'),
    (['stray'], "unexpected argument 'stray': node options go after --ros-args"),
    (['--ros-args', '-p', 'seed'], "Couldn't parse parameter override rule"),
    (['--ros-args', '--params-file'], "Couldn't parse trailing --params-file flag"),
], ids=['unknown', 'stray', 'unparsable', 'truncated'])
def test_a_bad_command_line_is_one_line_and_exit_2_before_rclpy(args, says):
    out, err = io.StringIO(), io.StringIO()
    from quadftc_ros.nodes.ekf import EkfNode

    assert node_help.preflight(['ekf', *args], [EkfNode], out=out, err=err) == 2
    lines = err.getvalue().splitlines()
    assert len(lines) == 1 and lines[0].startswith('[ekf] error: ') and says in lines[0], lines
    assert out.getvalue() == ''


def test_the_launcher_refuses_an_unknown_ros_argument_in_one_line():
    done = subprocess.run([str(executable_path('recorder')), '--ros-args', '--bogus'],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.splitlines() == [
        '[recorder] error: unknown ROS argument --bogus: ROS arguments are -p NAME:=VALUE, '
        '--params-file FILE, -r FROM:=TO, --log-level LEVEL, ... (recorder -h lists the '
        'parameters)']


def test_a_good_command_line_goes_on_to_rclpy():
    from quadftc_ros.nodes.ekf import EkfNode

    argv = ['ekf', '--ros-args', '-p', 'period:=0.01', '-r', '__ns:=/uav1', '--log-level',
            'warn']
    assert node_help.preflight(argv, [EkfNode], out=io.StringIO(), err=io.StringIO()) is None


@pytest.mark.parametrize('argv, wanted', [
    (['sim', '-h'], True), (['sim', '--ros-args', '--help'], True),
    (['sim', '--ros-args', '--params-file', '-h'], False),  # a file named -h
    (['sim', '--ros-args', '-p', 'world:=-h'], False), (['sim'], False),
])
def test_help_flags_are_not_taken_from_an_argument_value(argv, wanted):
    assert node_help.help_requested(argv) is wanted


def _tool_tables() -> dict:
    spec = importlib.util.spec_from_file_location('parameter_table',
                                                  ROOT / 'tools' / 'parameter_table.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.node_tables()


def test_the_help_table_is_the_one_docs_parameters_md_is_generated_from():
    tables = _tool_tables()
    assert set(tables) == set(NODE_EXECUTABLES)
    for name, specs in tables.items():
        assert node_help.parameter_table(name) == (*specs, *node_help.RCLPY_PARAMETERS), name


def test_the_topic_lists_hold_every_chain_connection_and_single_writer():
    for topic, publishers, subscribers in CHAIN_CONNECTIONS:
        for node in publishers:
            assert topic in node_help.NODE_TOPICS[node][0], (node, topic)
        for node in subscribers:
            assert topic in node_help.NODE_TOPICS[node][1], (node, topic)
    for topic, writers in SINGLE_WRITERS.items():
        assert topic in node_help.NODE_TOPICS[writers[0]][0], (writers[0], topic)
    assert set(node_help.NODE_TOPICS) == set(node_help.EXAMPLES) == set(NODE_EXECUTABLES)


def test_python_dash_m_gives_the_same_help():
    # One run through ``python -m`` (the module is __main__ there); the others must have the
    # same two lines that make it work (a run each would cost a second apiece).
    done = subprocess.run([sys.executable, '-m', 'quadftc_ros.nodes.attitude_controller',
                           '-h'], capture_output=True, text=True, timeout=60.0)
    assert done.returncode == 0, done.stderr
    assert 'example:\n  ros2 run quadftc_ros attitude_controller' in done.stdout
    for name, target in NODE_EXECUTABLES.items():
        module = importlib.import_module(target.split(':')[0])
        assert "if __name__ == '__main__':" in Path(module.__file__).read_text(), name
