"""Shared node plumbing: the Jazzy main, QoS profiles, parameter declaration and validation.

Size: over the ~150-line node budget because it is not a node: the plumbing every node
shares (QoS, ParamSpec validation, the params-file check, the Jazzy main).
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future

from quadftc_ros.core import live_limits
from quadftc_ros.core.param_files import (
    ParamsFileError,
    check_params_files,
    params_file_arguments,
    read_params_file,
)
from quadftc_ros.core.params import (
    ParamSpec,
    context_or_default,
    limit_context,
    validate_value,
)
from quadftc_ros.nodes import dds_profile, gc_policy

__all__ = ['RELIABLE_QOS', 'LATEST_QOS', 'step_input_qos', 'LATCHED_QOS', 'StepOutputs',
           'ParamSpec', 'declare_parameters', 'limit_context', 'run_node', 'run_nodes',
           'validate_value']

#: Per-step data: reliable so lockstep never loses a step, depth 10 to absorb bursts;
#: volatile, so that any publisher (``ros2 topic pub``, ``ros2 bag play``, a user's node)
#: is compatible. A lockstep run therefore relies on every reader being matched before the
#: simulator is released (the runner waits for discovery and then lets matching settle).
RELIABLE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
#: Per-step outputs: reliable, volatile, and 100 samples (1 s at 100 Hz) of writer history.
#: A reliable KEEP_LAST writer overwrites a sample its slowest reader has not taken yet once
#: its history is full: with depth 10 the recorder (normal priority, its own process) lost
#: runs of steps whenever it fell 10 steps behind a lockstep graph at 4x real time on a
#: busy machine. Readers keep their own depth (10 in lockstep, 1 in realtime, 1000 for the
#: recorder); depth is no part of QoS matching, so every reader stays compatible.
OUTPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
#: Per-step inputs in realtime mode: reliable, newest sample only. A node that fell behind
#: then computes on the latest sample instead of working through a backlog, each old sample
#: of which would add one period of latency to the loop.
LATEST_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)


def step_input_qos(lockstep: bool) -> QoSProfile:
    """QoS of a per-step input: every sample in lockstep, the newest only in realtime."""
    return RELIABLE_QOS if lockstep else LATEST_QOS


class StepOutputs:
    """What a node published for the latest step it computed, kept to send it again.

    In lockstep the simulator republishes step k while it waits for the command. A node
    that receives a duplicate of the primary input it already computed re-sends these
    outputs (same stamps), so the duplicate cascades down the chain: a reader that was
    matched after step k went out catches up within one republish period instead of
    making the whole chain wait for a timeout (docs/architecture.md).
    """

    def __init__(self) -> None:
        self.step: int | None = None
        self._sent: list[tuple[Any, Any]] = []

    def begin(self, step: int) -> None:
        """Start recording the outputs of ``step``."""
        self.step = step
        self._sent = []

    def publish(self, publisher, msg) -> None:
        """Publish ``msg`` and keep it as an output of the current step."""
        publisher.publish(msg)
        self._sent.append((publisher, msg))

    def is_duplicate(self, step: int) -> bool:
        """True for the primary input of the step computed last (a republish)."""
        return self.step is not None and step == self.step

    def republish(self) -> None:
        """Send the outputs of the step computed last again."""
        for publisher, msg in self._sent:
            publisher.publish(msg)

    def pass_on_duplicate(self, step: int, lockstep: bool) -> bool:
        """In lockstep, re-send the outputs if ``step`` was computed last; True if so.

        Call with the step of each primary input; True means "a republish: do not compute".
        """
        if lockstep and self.is_duplicate(step):
            self.republish()
            return True
        return False

    def clear(self) -> None:
        """Forget (episode change)."""
        self.step = None
        self._sent = []


#: State that late joiners must see (mode, episode counter): transient local, last value.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _descriptor(spec: ParamSpec, context: live_limits.LimitContext | None = None
                ) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    constraints = []
    if spec.limit is not None:  # what `ros2 param describe` shows beside the type range
        constraints.append(f'safe {live_limits.describe(spec.limit, context)}: '
                           f'{live_limits.RULES[spec.limit].source}')
    if spec.choices:
        constraints.append('one of: ' + ', '.join(spec.choices))
    if spec.length is not None:
        constraints.append(f'length {spec.length}')
    is_scalar_number = isinstance(spec.default, (int, float)) and not isinstance(
        spec.default, bool)
    if is_scalar_number and spec.minimum is not None and spec.maximum is not None:
        if isinstance(spec.default, int):
            descriptor.integer_range = [IntegerRange(from_value=int(spec.minimum),
                                                     to_value=int(spec.maximum), step=0)]
        else:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(spec.minimum), to_value=float(spec.maximum), step=0.0)]
    elif spec.minimum is not None or spec.maximum is not None:
        constraints.append(f'range [{spec.minimum}, {spec.maximum}]')
    descriptor.additional_constraints = '; '.join(constraints)
    return descriptor


def declare_parameters(node: Node, specs: Sequence[ParamSpec],
                       on_change: Callable[[dict[str, Any]], str | None] | None = None,
                       table_rule: str | None = None) -> dict[str, Any]:
    """Declare ``specs`` on ``node`` with descriptors; validate every later change in one place.

    Values given at start-up (YAML or --ros-args) are validated too: an invalid one raises
    ValueError so the node refuses to start with a clear reason. Every check of a change
    runs before anything is applied, so a refused change leaves the node as it was:

    1. rclpy: read-only parameters (``ParamSpec.read_only``: the node's structure) and the
       descriptor's type range;
    2. each value against its ParamSpec: declared range, length, choices, and its safe
       range (``ParamSpec.limit``, core/live_limits.py);
    3. the whole candidate table against the node's table rule
       (``live_limits.TABLE_RULES``: e.g. the position loop's Routh-Hurwitz condition);
    4. ``on_change``, which applies the change as a whole or refuses it.

    Args:
        node: the node.
        specs: the parameters.
        on_change: called with {name: new value} after the checks above pass; it returns a
            reason string to reject the whole change, or None to accept it (and then
            applies it).
        table_rule: the key of the node's whole-table rule in live_limits.TABLE_RULES;
            default the node's name (a node without a rule there has none).

    Returns:
        The start-up values {name: value}.

    """
    table = {spec.name: spec for spec in specs}
    values: dict[str, Any] = {}
    # Those without a safe range first: the context (airframe, step, world) comes from
    # them, and the others' descriptors then show the safe range in the node's context.
    context: live_limits.LimitContext | None = None
    for spec in sorted(specs, key=lambda item: item.limit is not None):
        if spec.limit is not None and context is None:
            context = context_or_default(values)
        param = node.declare_parameter(spec.name, spec.default, _descriptor(spec, context))
        values[spec.name] = param.value
    if context is None:
        context = context_or_default(values)
    rule = table_rule or node.get_name()
    for spec in specs:
        reason = validate_value(spec, values[spec.name], context)
        if reason is not None:
            raise ValueError(f'invalid start-up parameter: {reason}')
    reason = live_limits.check_table(rule, values, context)
    if reason is not None:
        raise ValueError(f'invalid start-up parameters: {reason}')
    current = dict(values)  # what the node runs on: the base of every candidate table

    def _on_set(params) -> SetParametersResult:
        changes: dict[str, Any] = {}
        for param in params:
            spec = table.get(param.name)
            if spec is None:
                continue  # use_sim_time and friends
            reason = validate_value(spec, param.value, context)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
            changes[param.name] = param.value
        if not changes:
            return SetParametersResult(successful=True)
        reason = live_limits.check_table(rule, {**current, **changes}, context)
        if reason is None and on_change is not None:
            reason = on_change(changes)
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
        current.update(changes)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(_on_set)
    return values


#: Environment variable in which a runner or test names itself (its pid) to the nodes it
#: starts (runner/processes.py), for terminate_with_parent.
PARENT_PID_VARIABLE = 'QUADFTC_PARENT_PID'


def terminate_with_parent() -> None:
    """SIGTERM this process when the runner or test that started it dies (Linux).

    The starter names itself in PARENT_PID_VARIABLE (runner/processes.py); without it (a
    node started by hand or by ros2 run) nothing changes. Called once the SIGTERM handler
    is in place, so that the signal stops the spin cleanly.
    """
    parent = os.environ.get(PARENT_PID_VARIABLE, '')
    if not parent.isdigit():
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux/glibc: the orderly stop only
        return
    if os.getppid() != int(parent):  # it died before the request took effect
        os.kill(os.getpid(), signal.SIGTERM)


def _read_params_files(argv: Sequence[str]) -> dict[str, dict] | None:
    """{path: sections} of the command line's --params-file files; None (said why) if bad."""
    try:
        return {path: read_params_file(path) for path in params_file_arguments(argv)}
    except ParamsFileError as error:
        print(f'[{os.path.basename(sys.argv[0])}] error: {error}', file=sys.stderr)
        return None


def _first_line(error: Exception) -> str:
    """The rcl message without its source locations ('..., at /project/src/parse.c:782')."""
    text = str(error).splitlines()[0] if str(error) else type(error).__name__
    return text.split(', at /')[0]


def run_node(node_factory: Callable[[], Node], args: Sequence[str] | None = None,
             executor: str | Callable[[Node], str] | None = None) -> int:
    """The Jazzy ``main`` of one node: init -> spin -> destroy_node -> shutdown; exit code.

    Args:
        node_factory: builds the node (after rclpy.init).
        args: command-line arguments (``--ros-args ...``).
        executor: 'events' (rclpy's C++ events executor, several times cheaper per message
            than the Python executor, which keeps the lockstep chain fast) or
            'single_threaded', or a function of the built node returning one (a node that
            makes it a parameter); default from QUADFTC_EXECUTOR, else 'events'.

    SIGINT and SIGTERM end the spin cleanly (the events executor does not return on rclpy's
    own signal handling, so they set a flag checked every 0.2 s). A node whose work has an
    end (replay) sets the result of its ``done`` Future, the exit code; raising SystemExit
    in a callback instead would be logged by the executor as a fatal exception. A node that
    fails to construct (e.g. an invalid parameter) prints the reason and exits 2.

    ``-h``/``--help`` (also after ``--ros-args``) prints the node's help and exits 0, and an
    unknown or unparsable ROS argument, or one outside ``--ros-args``, is one line on stderr
    and exit 2, both before ``rclpy.init`` (nodes/help.py).

    Before ``rclpy.init`` the process's DDS set-up is applied (nodes/dds_profile.py): Fast
    DDS bound to 127.0.0.1 when discovery is loopback-only, and with
    ``ROS_SECURITY_ENABLE=true`` security enforced or the process refused: one line on
    stderr and exit code 78 (docs/security.md).

    """
    return run_nodes([node_factory], args, executor)


def run_nodes(node_factories: Sequence[Callable[[], Node]], args: Sequence[str] | None = None,
              executor: str | Callable[[Node], str] | None = None) -> int:
    """Several nodes in one process on one executor (composition); see ``run_node``.

    Each node keeps its own name, parameters, publishers and services, as in a ROS 2
    component container; the process ends when any node's ``done`` Future completes or on
    a signal. ``executor`` as a function is asked about the first node.
    """
    # -h/--help and a bad command line are answered before rclpy: no context, no node, no
    # DDS participant (nodes/help.py; rcl would start the node, or raise a traceback).
    from quadftc_ros.nodes import help as node_help

    argv = list(sys.argv if args is None else args)
    early = node_help.preflight(argv, node_factories, check_arguments=False)
    if early is not None:
        return early
    default = os.environ.get('QUADFTC_EXECUTOR', 'events')
    choice = executor if isinstance(executor, str) else default
    if choice not in ('events', 'single_threaded'):
        print(f'unknown executor {choice!r}: events | single_threaded', file=sys.stderr)
        return 2
    # rcl would turn a bad --params-file into a traceback, or ignore it: check it first
    # (with our messages: file, line, key), then the rest of the command line with rcl.
    params_files = _read_params_files(argv)
    if params_files is None:
        return 2
    early = node_help.preflight(argv, node_factories)
    if early is not None:
        return early
    # rclpy.init after the DDS set-up: loopback profile, and security enforced or refused.
    try:
        args, refusal, held = dds_profile.init_rclpy(args)
    except _rclpy.RCLError as error:  # what the check above did not foresee: one line still
        print(f'[{os.path.basename(sys.argv[0])}] error: {_first_line(error)}',
              file=sys.stderr)
        return 2
    if refusal is not None:
        print(f'[{dds_profile.process_label(args)}] error: {refusal}', file=sys.stderr)
        return dds_profile.SECURITY_REFUSED_EXIT_CODE
    stop: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _frame: stop.append(signum))
    terminate_with_parent()  # after the handlers: its SIGTERM then stops the spin cleanly
    nodes: list[Node] = []
    code = 0
    collector = gc_policy.GcMonitor()
    try:
        for factory in node_factories:
            nodes.append(factory())
        held.release()  # the secure start-up worked: what rcl said goes out as usual
        # Every key of a section naming one of these nodes must be a parameter it declares.
        check_params_files(params_files, {
            node.get_fully_qualified_name(): set(node.list_parameters([], 0).names)
            for node in nodes})
        if callable(executor):
            choice = executor(nodes[0])
        spinner = EventsExecutor() if choice == 'events' else SingleThreadedExecutor()
        for node in nodes:
            spinner.add_node(node)
        # The start-up heap is never traversed again: no 15-60 ms collector pause in flight.
        gc_policy.freeze_startup_heap(collector)
        futures = [getattr(node, 'done', None) for node in nodes]
        futures = [f for f in futures if isinstance(f, Future)]
        done = Future()  # runs until a signal, an external shutdown or a node's own end
        for future in futures:
            future.add_done_callback(lambda f: done.done() or done.set_result(f.result()))
        profile_dir = os.environ.get('QUADFTC_PROFILE_DIR')
        profiler = None
        if profile_dir:
            # Developer aid: where a node's CPU goes (docs/dev/TEAM.md, "Profiling").
            import cProfile

            profiler = cProfile.Profile()
            profiler.enable()
        while not stop and rclpy.ok() and not done.done():
            spinner.spin_until_future_complete(done, timeout_sec=0.2)
        if done.done():
            code = int(done.result() or 0)
        if profiler is not None:
            profiler.disable()
            os.makedirs(profile_dir, exist_ok=True)
            label = '+'.join(node.get_name() for node in nodes)
            profiler.dump_stats(os.path.join(profile_dir, f'{label}.{os.getpid()}.prof'))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as error:
        held.release()
        # A bad start-up value (ours, or rclpy's range/type check of an override).
        name = nodes[-1].get_name() if nodes else os.path.basename(sys.argv[0])
        print(f'[{name}] error: {error}', file=sys.stderr)
        code = 2
    except _rclpy.RCLError as error:
        # The first node creates the DDS participant: where the rmw refuses security.
        refusal = None if nodes else dds_profile.security_failure(error, args)
        held.release(show=refusal is None)
        if refusal is None:
            raise
        print(f'[{dds_profile.process_label(args)}] error: {refusal}', file=sys.stderr)
        code = dds_profile.SECURITY_REFUSED_EXIT_CODE
    finally:
        held.release()
        collector.close()
        if nodes:
            collector.write('+'.join(node.get_name() for node in nodes))
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
    return code
