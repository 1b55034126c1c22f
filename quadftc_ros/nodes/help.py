"""``-h/--help`` and the argument check of every node executable, before rclpy starts.

``ros2 run quadftc_ros NAME -h`` (also ``--ros-args --help``) prints what the node is (its
module docstring's first paragraph), its parameters from its ParamSpec table (name, ROS
type, default, declared range, safe range, unit, read-only, description), the topics and
services it owns and an example, then exits 0: no rclpy context, no node, no DDS
participant. A command line that rcl would refuse or silently ignore is one line on stderr
and exit 2: an unknown ROS argument (``--ros-args --bogus``: rclpy raises
UnknownROSArgsError from ``rclpy.init``), an unparsable one (``-p seed``), or a stray
argument outside ``--ros-args`` (rclpy passes those to the program, which has none).

``nodes/common.run_nodes`` calls `preflight` first thing. The parameter tables are the
nodes' own (``PARAMETERS``/``PARAMS`` tuples); the topic lists are written here and checked
against ``topology.CHAIN_CONNECTIONS`` by test/nodes/test_help.py.
"""

from __future__ import annotations

import ast
import importlib
import os
import re
import sys
import textwrap
from collections.abc import Callable, Sequence
from typing import Any, TextIO

from quadftc_ros.entry_points import NODE_EXECUTABLES
from quadftc_ros.nodes.common import ParamSpec

__all__ = ['HELP_FLAGS', 'RCLPY_PARAMETERS', 'NODE_TOPICS', 'EXAMPLES', 'executable_of',
           'parameter_table', 'format_help', 'help_requested', 'argument_error', 'preflight']

HELP_FLAGS = ('-h', '--help')
#: rcl's ROS arguments that take the next token as their value (rcl/arguments.h): that
#: token is never read as a help flag (``--params-file -h`` names a file).
_VALUE_FLAGS = frozenset({'-p', '--param', '-r', '--remap', '--params-file', '--log-level',
                          '--log-config-file', '-e', '--enclave'})
#: rclpy declares these on every node (Jazzy).
USE_SIM_TIME = ParamSpec('use_sim_time', False, 'run on /clock (rclpy built-in; the '
                         "graph's config files set it true)")
RCLPY_PARAMETERS = (USE_SIM_TIME,
                    ParamSpec('start_type_description_service', True,
                              "serve ~/get_type_description (rclpy built-in)",
                              read_only=True))

#: executable -> (published, subscribed, services), names in the root namespace
#: (GRAPH.md). Every step-driven node also publishes its input report on /diagnostics and
#: reads /sim/episode (nodes/step_node.py).
_STEP = (('/diagnostics',), ('/sim/episode',))
NODE_TOPICS: dict[str, tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]] = {
    'sim': (('/clock', '/sim/imu', '/sim/position', '/sim/velocity', '/sim/motor_speeds',
             '/sim/ground_truth', '/sim/wind', '/sim/status', '/sim/episode',
             '/sim/camera/image',
             '/sim/camera/camera_info'),
            ('/control/motor_command',), ('/sim/reset',)),
    'ekf': (('/ekf/odom', *_STEP[0]),
            ('/sim/imu', '/sim/position', '/sim/velocity', '/sim/motor_speeds', *_STEP[1]),
            ()),
    'fdi': (('/fdi/status', *_STEP[0]),
            ('/ekf/odom', '/control/wrench', '/sim/motor_speeds', *_STEP[1]), ('/fdi/clear',)),
    'rate_controller': (('/control/motor_command', '/control/wrench', *_STEP[0]),
                        ('/ekf/odom', '/control/rate_setpoint', '/fdi/status', *_STEP[1]), ()),
    'attitude_controller': (('/control/rate_setpoint', *_STEP[0]),
                            ('/ekf/odom', '/control/attitude_setpoint', *_STEP[1]), ()),
    'position_controller': (('/control/attitude_setpoint', *_STEP[0]),
                            ('/ekf/odom', '/aela/setpoint', *_STEP[1]), ()),
    'supervisor': (('/aela/setpoint', '/aela/mode', '/aela/markers', *_STEP[0]),
                   ('/ekf/odom', '/fdi/status', '/sim/camera/image', '/sim/camera/camera_info',
                    '/clock', '/diagnostics', '/sim/status', *_STEP[1]), ('/aela/land',)),
    'recorder': (('/diagnostics (only when the recording fails)',),
                 ('every discovered topic, or the `topics` parameter\'s; /clock for the log '
                  'times',), ()),
    'replay': (('the bag\'s topics (parameters `topics`, `remap`)', '/clock'),
               ('the `pace_topic` parameter\'s, when set',), ()),
}
#: Where ``ros2 run`` finds the package's parameter files (share/quadftc_ros/config).
_CONFIG = '$(ros2 pkg prefix quadftc_ros)/share/quadftc_ros/config'


def _with_config(name: str) -> str:
    return f'ros2 run quadftc_ros {name} --ros-args --params-file {_CONFIG}/{name}.yaml'


#: executable -> an example command line.
EXAMPLES: dict[str, str] = {
    'sim': f'{_with_config("sim")} -p seed:=3',
    **{name: _with_config(name) for name in ('ekf', 'fdi', 'rate_controller',
                                             'attitude_controller', 'position_controller',
                                             'supervisor')},
    'recorder': 'ros2 run quadftc_ros recorder --ros-args -p output:=run.mcap '
                '-p use_sim_time:=true',
    'replay': 'ros2 run quadftc_ros replay --ros-args -p bag:=run.mcap -p rate:=2.0',
}


def executable_of(factory: Callable[..., Any]) -> str | None:
    """The executable (NODE_EXECUTABLES key) whose module defines ``factory``, or None."""
    module = getattr(factory, '__module__', None)
    if module == '__main__':  # ``python -m quadftc_ros.nodes.NAME``: the module's real name
        spec = getattr(sys.modules.get('__main__'), '__spec__', None)
        module = getattr(spec, 'name', None)
    for name, target in NODE_EXECUTABLES.items():
        if target.split(':')[0] == module:
            return name
    return None


def parameter_table(executable: str, with_rclpy: bool = True) -> tuple[ParamSpec, ...]:
    """Every parameter the node of ``executable`` declares, in declaration order.

    The node's own table on top of its base's (nodes/step_node.py, nodes/control_common.py),
    as its ``__init__`` declares them; rclpy's own (RCLPY_PARAMETERS) last, unless not
    ``with_rclpy``. The one map from executable to table (docs/parameters.md's generator
    reads it too).

    Raises:
        KeyError: an unknown executable.

    """
    if executable not in NODE_EXECUTABLES:
        raise KeyError(f'unknown executable {executable!r}: one of {sorted(NODE_EXECUTABLES)}')
    module = importlib.import_module(NODE_EXECUTABLES[executable].split(':')[0])
    if executable == 'sim':
        from quadftc_ros.nodes.sim_params import SIM_PARAMETERS

        specs: tuple[ParamSpec, ...] = SIM_PARAMETERS
    elif executable in ('recorder', 'replay'):
        specs = module.PARAMS
    elif executable == 'ekf':
        from quadftc_ros.nodes.step_node import StepNode

        specs = (*StepNode.base_parameters(), *module.PARAMETERS)
    else:  # the odom-driven nodes: BASE_PARAMETERS, then the node class's own
        from quadftc_ros.nodes.control_common import BASE_PARAMETERS

        own = module.SupervisorNode.PARAMETERS if executable == 'supervisor' \
            else module.PARAMETERS
        specs = (*BASE_PARAMETERS, *own)
    return (*specs, *RCLPY_PARAMETERS) if with_rclpy else tuple(specs)


def _ros_type(default: Any) -> str:
    """The parameter type as ``ros2 param describe`` names it."""
    def scalar(value: Any) -> str:
        if isinstance(value, bool):
            return 'boolean'
        if isinstance(value, int):
            return 'integer'
        if isinstance(value, float):
            return 'double'
        return 'string'
    if isinstance(default, (list, tuple)):
        return f'{scalar(default[0]) if default else "string"} array'
    return scalar(default)


def format_value(value: Any) -> str:
    """A parameter value as YAML and `ros2 param` write it ('' and spaced strings quoted)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return f'{value:g}'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(format_value(v) for v in value) + ']'
    if isinstance(value, str):
        return repr(value) if value == '' or ' ' in value else value
    return str(value)


def _unit(description: str) -> str:
    """The unit: the last [...] of the description, unless it is a range or a quote."""
    found = re.findall(r'\[([^\[\]]*)\]', description)
    if not found:
        return ''
    unit = found[-1]
    if re.fullmatch(r'[-+\d.e]+, [-+\d.e]+', unit) or unit.startswith(('lo', '"')):
        return ''
    return unit


def _ranges(spec: ParamSpec) -> list[str]:
    parts = []
    if spec.minimum is not None or spec.maximum is not None:
        low = '-inf' if spec.minimum is None else format_value(spec.minimum)
        high = 'inf' if spec.maximum is None else format_value(spec.maximum)
        parts.append(f'range [{low}, {high}]')
    if spec.length is not None:
        parts.append(f'length {spec.length}')
    if spec.choices:
        parts.append('one of ' + '|'.join(spec.choices))
    if spec.limit is not None:
        try:
            from quadftc_ros.core import live_limits

            parts.append(f'safe {live_limits.describe(spec.limit)}')
        except (ValueError, OSError, KeyError):  # the package's airframe is unreadable
            parts.append(f'safe range: rule {spec.limit}')
    return parts


def _first_paragraph(doc: str | None) -> str:
    text = (doc or '').strip().split('\n\n', 1)[0]
    return ' '.join(line.strip() for line in text.splitlines())


def format_help(executable: str, width: int = 99) -> str:
    """The help text of ``executable`` (no rclpy context needed)."""
    module = importlib.import_module(NODE_EXECUTABLES[executable].split(':')[0])
    def wrapped(text: str, first: str = '', rest: str = '    ') -> list[str]:
        return textwrap.wrap(text, width, initial_indent=first, subsequent_indent=rest,
                             break_on_hyphens=False, break_long_words=False)

    lines = [*wrapped(_first_paragraph(module.__doc__), rest=''), '',
             *wrapped(f'usage: ros2 run quadftc_ros {executable} [-h] [--ros-args '
                      '[-p NAME:=VALUE] [--params-file FILE] [-r FROM:=TO] '
                      '[--log-level LEVEL] ...]'), '',
             *wrapped('parameters (type; default; declared range; safe range for the '
                      "package's airframe; unit; read-only = fixed at start-up), as "
                      f'`ros2 param describe /{executable} NAME` shows them:', rest='')]
    for spec in parameter_table(executable):
        facts = [_ros_type(spec.default), f'default {format_value(spec.default)}',
                 *_ranges(spec)]
        unit = _unit(spec.description)
        if unit:
            facts.append(f'unit {unit}')
        if spec.read_only:
            facts.append('read-only')
        lines += wrapped(f'{spec.name} ({"; ".join(facts)})', first='  ', rest='      ')
        lines += wrapped(spec.description, first='      ', rest='      ')
    published, subscribed, services = NODE_TOPICS[executable]
    lines += ['', 'topics (root namespace):',
              *wrapped('publishes: ' + ', '.join(published), first='  '),
              *wrapped('subscribes: ' + ', '.join(subscribed), first='  ')]
    if services:
        lines += wrapped('services: ' + ', '.join(services), first='  ')
    lines += ['', 'example:', *wrapped(EXAMPLES[executable], first='  ', rest='      ')]
    return '\n'.join(lines) + '\n'


def help_requested(argv: Sequence[str]) -> bool:
    """Whether ``argv`` (program name first) asks for help: -h/--help anywhere but as a value."""
    previous = ''
    for token in argv[1:]:
        if token in HELP_FLAGS and previous not in _VALUE_FLAGS:
            return True
        previous = token
    return False


def _listed(text: str) -> str:
    """The unknown arguments as rclpy lists them ("['--a', '--b']") as '--a --b'."""
    try:
        items = ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text
    return ' '.join(map(str, items)) if isinstance(items, list) else text


def argument_error(argv: Sequence[str], program: str) -> str | None:
    """The one-line reason ``argv`` cannot start a node, or None (rcl's parser, no init).

    Unknown and unparsable ROS arguments (what ``rclpy.init`` would raise as a traceback),
    and arguments outside ``--ros-args`` (which rclpy would leave to a program that takes
    none, so they would be ignored).
    """
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    from rclpy.utilities import remove_ros_args

    hint = f'({program} -h lists the parameters)'
    try:
        rest = remove_ros_args(list(argv))
    except _rclpy.UnknownROSArgsError as error:
        unknown = _listed(str(error))
        return (f'unknown ROS argument {unknown}: ROS arguments are -p NAME:=VALUE, '
                f'--params-file FILE, -r FROM:=TO, --log-level LEVEL, ... {hint}')
    except _rclpy.RCLInvalidROSArgsError as error:
        text = str(error).splitlines()[0] if str(error) else type(error).__name__
        return f'{text.split(", at /")[0]} {hint}'
    stray = list(rest[1:])
    if stray:
        return (f'unexpected argument {" ".join(stray)!r}: node options go after --ros-args, '
                f'e.g. {program} --ros-args -p NAME:=VALUE {hint}')
    return None


def preflight(argv: Sequence[str], factories: Sequence[Callable[..., Any]],
              out: TextIO | None = None, err: TextIO | None = None, *,
              check_arguments: bool = True) -> int | None:
    """Help or a bad command line, before rclpy: the exit code (0, 2), or None to go on.

    Args:
        argv: the process's arguments, program name first.
        factories: the node classes the process would build (their modules name them).
        out: where the help goes (default stdout).
        err: where an error goes (default stderr).
        check_arguments: also parse the ROS arguments with rcl (False: help only; the
            caller checks its params files first, whose own messages are clearer than
            rcl's "Couldn't parse params file").

    """
    out = out or sys.stdout
    err = err or sys.stderr
    names = [executable_of(factory) for factory in factories]
    program = os.path.basename(argv[0]) if argv else 'node'
    if help_requested(argv):
        known = [name for name in names if name is not None]
        if not known:
            print(f'{program}: no help for this node', file=out)
        for index, name in enumerate(known):
            if index:
                print('', file=out)
            out.write(format_help(name))
        out.flush()
        return 0
    if not check_arguments:
        return None
    # The hint names an executable whose -h works: the node's own (a container's first).
    reason = argument_error(argv, names[0] if names and names[0] else program)
    if reason is not None:
        print(f'[{program}] error: {reason}', file=err)
        return 2
    return None
