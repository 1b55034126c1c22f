"""The runner's own rclpy node: discovery checks, releasing the simulator, progress, end."""

from __future__ import annotations

import math
import struct
import sys
import time
from collections.abc import Callable, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quadftc_ros.bag.replay import stamp_ns
from quadftc_ros.nodes.common import RELIABLE_QOS
from quadftc_ros.nodes.writer_check import CHECK_PERIOD_S, WriterCheck
from quadftc_ros.runner.processes import NodeCrashedError, ProcessGroup
from quadftc_ros.runner.scenario import Scenario
from quadftc_ros.runner.verdict import ModeEvent, parse_loss
from quadftc_ros.topology import SINGLE_WRITERS

__all__ = ['GraphMonitor', 'missing_connections', 'set_remote_parameters', 'get_remote_parameters',
           'LAST_STEP_OUTPUTS']

RECORDED_PROBE_TOPICS = ('/sim/ground_truth', '/ekf/odom', '/control/motor_command')

#: What each node publishes once it has computed the sim's last step N: (topic, type, node,
#: stamp in steps after N). The outer loops are pipelined one step ahead (docs/architecture.md).
LAST_STEP_OUTPUTS = (
    ('/ekf/odom', Odometry, 'ekf', 0),
    ('/control/motor_command', JointState, 'rate_controller', 0),
    ('/control/wrench', WrenchStamped, 'rate_controller', 0),
    ('/fdi/status', DiagnosticArray, 'fdi', 0),
    ('/control/rate_setpoint', JointState, 'attitude_controller', 1),
    ('/control/attitude_setpoint', JointState, 'position_controller', 1),
    ('/aela/setpoint', MultiDOFJointTrajectory, 'supervisor', 1),
)


def _parameter_value(value) -> ParameterValue:
    if isinstance(value, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
    if isinstance(value, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
    if isinstance(value, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    if isinstance(value, str):
        return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    if isinstance(value, (list, tuple)) and all(isinstance(v, (int, float)) for v in value):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                              double_array_value=[float(v) for v in value])
    if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
        return ParameterValue(type=ParameterType.PARAMETER_STRING_ARRAY,
                              string_array_value=list(value))
    raise TypeError(f'unsupported parameter value {value!r}')


def set_remote_parameters(node: Node, target: str, values: dict, timeout_s: float = 5.0,
                          executor=None) -> list[tuple[bool, str]]:
    """Call ``/<target>/set_parameters`` (the standard parameter service, as `ros2 param set`).

    Returns one (successful, reason) per parameter; raises TimeoutError if nobody answers.
    """
    client = node.create_client(SetParameters, f'/{target}/set_parameters')
    try:
        if not client.wait_for_service(timeout_sec=timeout_s):
            raise TimeoutError(f'no parameter service /{target}/set_parameters')
        request = SetParameters.Request(parameters=[
            Parameter(name=name, value=_parameter_value(value)) for name, value in values.items()])
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, executor=executor,
                                         timeout_sec=timeout_s)
        if not future.done() or future.result() is None:
            raise TimeoutError(f'/{target}/set_parameters did not answer')
        return [(r.successful, r.reason) for r in future.result().results]
    finally:
        node.destroy_client(client)


def get_remote_parameters(node: Node, target: str, names: list[str],
                          timeout_s: float = 5.0, executor=None) -> list[ParameterValue]:
    """Call ``/<target>/get_parameters``."""
    client = node.create_client(GetParameters, f'/{target}/get_parameters')
    try:
        if not client.wait_for_service(timeout_sec=timeout_s):
            raise TimeoutError(f'no parameter service /{target}/get_parameters')
        future = client.call_async(GetParameters.Request(names=names))
        rclpy.spin_until_future_complete(node, future, executor=executor,
                                         timeout_sec=timeout_s)
        if not future.done() or future.result() is None:
            raise TimeoutError(f'/{target}/get_parameters did not answer')
        return list(future.result().values)
    finally:
        node.destroy_client(client)


def missing_connections(node: Node, connections) -> list[str]:
    """The (topic, publisher nodes, subscriber nodes) links not yet in ``node``'s graph view.

    Matched by node name, so a probe's own publisher or subscriber on a topic does not count.
    Returns e.g. ``['ekf -> /ekf/odom', '/ekf/odom -> rate_controller']``.
    """
    gaps = []
    for topic, publishers, subscribers in connections:
        pubs = {i.node_name for i in node.get_publishers_info_by_topic(topic)}
        subs = {i.node_name for i in node.get_subscriptions_info_by_topic(topic)}
        gaps += [f'{n} -> {topic}' for n in publishers if n not in pubs]
        gaps += [f'{topic} -> {n}' for n in subscribers if n not in subs]
    return gaps


#: /aela/mode as the runner reads it: transient local (the current mode on joining), deep
#: enough that no transition of a step is overwritten before it is taken.
MODE_READER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)


#: rosgraph_msgs/Clock on the wire: int32 sec, uint32 nanosec after the 4-byte CDR header.
_CLOCK_STAMP = struct.Struct('<iI')
#: /clock for the runner: reliable (any publisher is compatible), newest sample only.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)


def _type_name(msg_type) -> str:
    """'pkg/msg/Type' of a message class."""
    return f'{msg_type.__module__.split(".")[0]}/msg/{msg_type.__name__}'


class GraphMonitor:
    """Context manager owning rclpy and the runner node for one run."""

    def __init__(self) -> None:
        self.sim_time = 0.0
        self.clock_ns = 0  # latest /clock [ns]: the step the sim is at
        self.modes: list[str] = []
        self.mode_events: list[ModeEvent] = []  # every mode message, with its sim time
        self.applied_loss: list[tuple[float, tuple[float, ...]]] = []  # /sim/status changes
        self.sim_status: dict[str, float | str] = {}
        self._landed_at: float | None = None
        self.foreign: dict[str, set[str]] = {}  # every foreign publisher seen, per topic

    def __enter__(self) -> GraphMonitor:
        # The runner handles Ctrl-C itself (to stop the graph in order): no rclpy handler.
        rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node('quadftc_runner')
        # Serialized, newest only: the runner needs the latest sim time, and a typed reader
        # on rclpy's Python executor fell seconds behind a graph running at 4x real time.
        self.node.create_subscription(Clock, '/clock', self._on_clock, CLOCK_QOS, raw=True)
        # Latched like the writer, but with room for the transitions of one step
        # (RECONFIGURED and EMERGENCY_LANDING come together): a depth-1 reader kept only
        # the last of them when both arrived before the callback ran.
        self.node.create_subscription(String, '/aela/mode', self._on_mode, MODE_READER_QOS)
        self.node.create_subscription(DiagnosticArray, '/sim/status', self._on_sim_status,
                                      RELIABLE_QOS)
        self.writers = WriterCheck(self.node, SINGLE_WRITERS)
        self._next_writer_check = 0.0
        return self

    def check_writers(self, now: float) -> None:
        """Look for publishers breaking a single-writer rule (every CHECK_PERIOD_S)."""
        if now < self._next_writer_check:
            return
        self._next_writer_check = now + CHECK_PERIOD_S
        if self.writers.check():
            for topic, names in self.writers.foreign.items():
                self.foreign.setdefault(topic, set()).update(names)

    def foreign_problems(self) -> list[str]:
        """One problem line per topic that had a foreign publisher during the run."""
        return [f'foreign publisher on {topic} ({", ".join(sorted(names))})'
                for topic, names in sorted(self.foreign.items())]

    def _on_sim_status(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            for kv in status.values:
                try:
                    self.sim_status[kv.key] = float(kv.value)
                except ValueError:
                    self.sim_status[kv.key] = kv.value
        loss = parse_loss(self.sim_status.get('motor_loss'))
        t = self.sim_status.get('t')
        if loss is not None and isinstance(t, float) and (
                not self.applied_loss or self.applied_loss[-1][1] != loss):
            self.applied_loss.append((t, loss))

    def __exit__(self, *exc_info) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown()


    def _on_clock(self, data: bytes) -> None:
        if len(data) >= 4 + _CLOCK_STAMP.size:
            sec, nanosec = _CLOCK_STAMP.unpack_from(data, 4)  # after the CDR header
            self.sim_time = max(self.sim_time, sec + nanosec * 1e-9)
            self.clock_ns = max(self.clock_ns, sec * 1_000_000_000 + nanosec)

    def _on_mode(self, msg: String) -> None:
        if not self.modes or self.modes[-1] != msg.data:
            self.modes.append(msg.data)
            self.mode_events.append(ModeEvent(self.sim_time, msg.data))
        if msg.data.startswith('LANDED') and self._landed_at is None:
            self._landed_at = self.sim_time

    def check(self, group: ProcessGroup) -> None:
        """``group.check()``; a crash it raises carries the sim time reached (``sim_time_s``).

        That is the newest /clock the runner has taken, after taking any still queued: the
        crash report says when in the run the node died, not the 0.00 s of a result that
        was never filled in.
        """
        try:
            group.check()
        except NodeCrashedError as crash:
            try:
                rclpy.spin_once(self.node, timeout_sec=0.0)  # a /clock still queued
            except Exception:  # noqa: BLE001 - the report matters more than the last sample
                pass
            crash.sim_time_s = self.sim_time
            raise

    def _wait(self, done: Callable[[], bool], what: Callable[[], str], group: ProcessGroup,
              timeout_s: float, stop: Callable[[], bool]) -> None:
        deadline = time.monotonic() + timeout_s
        while not done():
            self.check(group)
            if stop():
                raise KeyboardInterrupt
            if time.monotonic() > deadline:
                raise TimeoutError(f'timed out after {timeout_s:.0f} s waiting for {what()}')
            rclpy.spin_once(self.node, timeout_sec=0.05)

    def wait_for_nodes(self, names: list[str], group: ProcessGroup, timeout_s: float,
                       stop: Callable[[], bool]) -> None:
        """Block until every node in ``names`` is discovered."""
        def missing() -> list[str]:
            present = set(self.node.get_node_names())
            return [n for n in names if n not in present]
        self._wait(lambda: not missing(), lambda: f'nodes {missing()}', group, timeout_s, stop)

    def wait_for_connections(self, connections, group: ProcessGroup, timeout_s: float,
                             stop: Callable[[], bool]) -> None:
        """Block until each topic has its publishers and subscribers discovered."""
        def missing() -> list[str]:
            return missing_connections(self.node, connections)
        self._wait(lambda: not missing(), lambda: f'connections {missing()}', group,
                   timeout_s, stop)

    def wait_for_recorder(self, group: ProcessGroup, timeout_s: float,
                          stop: Callable[[], bool]) -> None:
        """Block until the recorder subscribes the graph's main topics, then let matching settle.

        Discovery of a subscription precedes its match by a few milliseconds.
        """
        def missing() -> list[str]:
            return [t for t in RECORDED_PROBE_TOPICS if 'recorder' not in
                    {i.node_name for i in self.node.get_subscriptions_info_by_topic(t)}]
        self._wait(lambda: not missing(), lambda: f'recorder on {missing()}', group,
                   timeout_s, stop)

        # Then every other topic the graph publishes (the recorder subscribes as it
        # discovers them); one it leaves out by configuration must not hold the run.
        def unrecorded() -> list[str]:
            gaps = []
            for topic, _ in self.node.get_topic_names_and_types():
                publishers = {i.node_name for i in self.node.get_publishers_info_by_topic(topic)}
                if publishers - {'quadftc_runner', 'recorder'} and 'recorder' not in {
                        i.node_name for i in self.node.get_subscriptions_info_by_topic(topic)}:
                    gaps.append(topic)
            return gaps
        deadline = time.monotonic() + 5.0
        while unrecorded() and time.monotonic() < deadline:
            self.check(group)
            rclpy.spin_once(self.node, timeout_sec=0.05)
        left = unrecorded()
        if left:
            print(f'note: the recorder does not subscribe {left}', file=sys.stderr)
        # Discovery seen here precedes the match inside every other process; on a loaded
        # machine that lag reaches a few hundred ms, and a reader matched after step 0 went
        # out would start one step late (a different run).
        settle = time.monotonic() + 2.0
        while time.monotonic() < settle:
            rclpy.spin_once(self.node, timeout_sec=0.05)

    def _end_after_landing(self, settle_s: float, step_s: float) -> float:
        """Make the sim end ``settle_s`` after the touchdown; returns that time [s].

        The touchdown time is the sim's own (/sim/status, exact); LANDED, which the runner
        receives a variable while later, only triggers this. Without a touchdown report, or
        if the sim is already past that time, the end is counted from now (not repeatable).
        """
        touchdown = self.sim_status.get('touchdown_t', math.nan)
        end = touchdown + settle_s if isinstance(touchdown, float) else math.nan
        if not (math.isfinite(end) and end > self.sim_time):
            end = self.sim_time + settle_s
            print('note: the end after landing is counted from when LANDED arrived (no '
                  'touchdown report in time): this run may not repeat exactly', file=sys.stderr)
        end = round(end / step_s) * step_s  # the step the sim holds (it rounds alike)
        # A run is one episode (the runner never resets), so sim time is episode time.
        results = set_remote_parameters(self.node, 'sim', {'end_time': end})
        if not results[0][0]:
            print(f'warning: could not set the sim\'s end: {results[0][1]}', file=sys.stderr)
        return end

    def wait_for_last_step(self, nodes: Sequence[str], group: ProcessGroup,
                           step_s: float, timeout_s: float = 10.0) -> list[str]:
        """Block until every node has published its outputs of the sim's held step N.

        Then the recorder has all of the run (it is stopped after the others and takes what
        is queued). The readers are created now (no cost during the run): they get the
        outputs from the republish cascade, since the held sim republishes step N.
        Returns the outputs still missing after ``timeout_s`` (then the bag may differ).
        """
        last_ns = self.clock_ns
        step_ns = round(step_s * 1e9)
        wanted = {topic: last_ns + offset * step_ns
                  for topic, _, node, offset in LAST_STEP_OUTPUTS if node in nodes}
        newest: dict[str, int] = {}

        def reader(topic: str, type_name: str):
            def _on_data(data: bytes) -> None:
                stamp = stamp_ns(type_name, data)
                if stamp is not None and stamp > newest.get(topic, -1):
                    newest[topic] = stamp
            return _on_data

        subscriptions = [
            self.node.create_subscription(
                msg_type, topic, reader(topic, _type_name(msg_type)), RELIABLE_QOS, raw=True)
            for topic, msg_type, _, _ in LAST_STEP_OUTPUTS if topic in wanted]

        def missing() -> list[str]:
            return [t for t, stamp in wanted.items() if newest.get(t, -1) < stamp]
        deadline = time.monotonic() + timeout_s
        try:
            while missing() and time.monotonic() < deadline:
                self.check(group)
                rclpy.spin_once(self.node, timeout_sec=0.05)
        finally:
            for subscription in subscriptions:
                self.node.destroy_subscription(subscription)
        left = missing()
        if left:
            print(f'warning: no output of the last step on {left} within {timeout_s:g} s',
                  file=sys.stderr)
        return left

    def release_sim(self) -> None:
        """Un-pause the simulator (it held step 0 while the graph connected)."""
        results = set_remote_parameters(self.node, 'sim', {'paused': False})
        if not results[0][0]:
            print(f'warning: could not release the sim: {results[0][1]}', file=sys.stderr)

    def follow(self, scenario: Scenario, group: ProcessGroup, *, quiet: bool,
               stop: Callable[[], bool], stall_timeout_s: float = 30.0,
               step_s: float = 0.01) -> str:
        """Spin until the scenario ends.

        The sim ends the run itself: it holds the step at its ``end_time`` (the scenario's
        duration, given at start; on landing, set here to ``settle_s`` after the touchdown),
        so the run stops at the same step whatever the load. ``step_s``: the sim's Ts [s].
        Returns 'completed', 'landed', 'interrupted' or 'stalled'.
        """
        wall_start = time.monotonic()
        interactive = sys.stderr.isatty()
        last_print = 0.0
        last_progress = (time.monotonic(), self.sim_time)
        landed_end: float | None = None
        while True:
            rclpy.spin_once(self.node, timeout_sec=0.05)
            self.check(group)
            now = time.monotonic()
            self.check_writers(now)
            if stop():
                reason = 'interrupted'
                break
            if self.sim_time >= scenario.duration_s - 1e-9:
                reason = 'completed'
                break
            if scenario.end_on_landed and self._landed_at is not None and landed_end is None:
                landed_end = self._end_after_landing(scenario.settle_after_landed_s, step_s)
            if landed_end is not None and self.sim_time >= landed_end - 1e-9:
                reason = 'landed'
                break
            if self.sim_time > last_progress[1]:
                last_progress = (now, self.sim_time)
            elif now - last_progress[0] > stall_timeout_s:
                reason = 'stalled'
                break
            if not quiet and now - last_print > (0.25 if interactive else 5.0):
                last_print = now
                mode = self.modes[-1].split(':')[0] if self.modes else '-'
                rtf = self.sim_time / max(now - wall_start, 1e-6)
                line = (f'  t = {self.sim_time:7.2f} / {scenario.duration_s:.0f} s'
                        f'   mode {mode:<18}  {rtf:5.1f}x real time ')
                # One line rewritten in place on a terminal; plain lines in a log.
                sys.stderr.write(f'\r{line}' if interactive else f'{line}\n')
                sys.stderr.flush()
        if not quiet and interactive:
            sys.stderr.write('\n')
        return reason
