"""The one base of every step-driven node (ekf, fdi, the three controllers, supervisor).

A step-driven node computes step k when its inputs for k are in (core/step_sync.StepSync;
docs/architecture.md, "Lockstep pipelining"). This module owns everything those nodes have
in common, written once:

* per-step inputs taken serialized (``raw=True``) and decoded straight into core types by
  ``quadftc_ros.wire`` (no rclpy message objects on the hot path: most of rclpy's cost per
  message is the conversion between Python and C message structs);
* the primary input (the one that triggers computation) and secondary inputs at fixed step
  offsets, with their first-message defaults;
* continuity of the inputs (stamp gaps, duplicates, stale secondaries, dropped malformed
  messages), counted in ``InputContinuity``;
* the republish cascade (a duplicate primary re-sends the step's outputs);
* the first step's trim outputs (``trim`` hook, called once per episode before compute);
* episode resets on /sim/episode and the wall-time poll that serves only the timeouts;
* the node's sim-time clock driven by the stamps it computes on instead of a /clock
  subscription (one delivery per node per step saved; see ``StampClock``);
* a stamp window: a message stamped far from the node's current step is dropped and
  counted, so that no single message can stall the node (``STAMP_WINDOW_S``);
* the input report on /diagnostics every ``REPORT_STEPS`` steps: per input, the stamp of
  the newest message the node accepted and what it dropped. The supervisor's watchdog
  reads it: it watches what the consumers accept, not what anybody published.

Size: the one base class of six nodes, written once on purpose (inputs, continuity,
republish, statistics) so that each node stays thin.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.time import Time
from std_msgs.msg import UInt32

from quadftc_ros.core.step_sync import StepSync, step_index
from quadftc_ros.nodes.common import (
    LATCHED_QOS,
    OUTPUT_QOS,
    RELIABLE_QOS,
    ParamSpec,
    StepOutputs,
    declare_parameters,
    step_input_qos,
)
from quadftc_ros.nodes.writer_check import CHECK_PERIOD_S, WriterCheck
from quadftc_ros.wire import MessageError, key_values_to_diagnostics, stamp_ns

__all__ = ['StepInput', 'StepNode', 'InputContinuity', 'StampClock', 'write_node_statistics',
           'STATS_DIR_VARIABLE', 'REPORT_STEPS', 'STAMP_WINDOW_S', 'input_report_name',
           'DIAGNOSTICS_TOPIC']

#: The ROS 2 diagnostics topic (absolute, as diagnostic_updater publishes it).
DIAGNOSTICS_TOPIC = '/diagnostics'
#: Steps between two input reports of a node (10 Hz at 100 Hz): the watchdog's resolution
#: is this plus one delivery, well inside its 0.2 s timeout.
REPORT_STEPS = 10
#: [s sim] A message stamped further than this from the node's current step (ahead or
#: behind) is dropped: one bad stamp (+1000 s) stopped every odom-driven node for good,
#: as the step synchroniser took it for the newest step. A second apart is 100 steps at
#: 100 Hz, far more than any realtime lag the graph survives.
STAMP_WINDOW_S = 1.0
#: Consecutive out-of-window messages of one input, each following the previous, after
#: which the node takes them as the new current time (a real jump, not one bad stamp).
REANCHOR_MESSAGES = 3


def input_report_name(node_name: str) -> str:
    """Name of a node's input-report status on /diagnostics (node's fully qualified name)."""
    return f'{node_name}: inputs'

#: Environment variable naming a folder where nodes leave <node>.stats.json at exit (the
#: runner sets it to the run's log folder; bench/graph_perf.py reads them).
STATS_DIR_VARIABLE = 'QUADFTC_STATS_DIR'


def write_node_statistics(name: str, values: dict) -> None:
    """Write ``values`` to $QUADFTC_STATS_DIR/<name>.stats.json (nothing when unset)."""
    folder = os.environ.get(STATS_DIR_VARIABLE)
    if not folder:
        return
    try:
        path = os.path.join(folder, f'{name}.stats.json')
        with open(path, 'w', encoding='utf-8') as handle:
            json.dump(values, handle, sort_keys=True)
    except OSError:
        pass  # statistics are a developer aid: never a reason to fail a shutdown

NANOSECONDS_PER_SECOND = 1_000_000_000


@dataclass(frozen=True)
class StepInput:
    """One per-step input of a step-driven node.

    Attributes:
        name: key of the value in ``compute``'s ``secondary`` dict ('' for the primary).
        msg_type: the ROS message class of the topic (for the subscription's type).
        topic: topic name.
        decode: CDR bytes -> core value (raises wire.MessageError on a malformed message).
        offset: step offset relative to the primary (secondary stamped k + offset is the
            one step k needs).
        optional: the input may have no producer in this graph (``StepNode.input_enabled``).
        before_first: value assumed for the step before the first message of this input,
            or None (then nothing is assumed).
        what: how a dropped message is named in the log.

    """

    name: str
    msg_type: type
    topic: str
    decode: Callable[[bytes], Any]
    offset: int = 0
    optional: bool = False
    before_first: Any = None
    what: str = ''


@dataclass
class InputContinuity:
    """Counters of everything that was not one clean sample per step (per node).

    Attributes:
        computed: steps computed.
        compute_s: wall time spent in ``compute`` (core calls, encoding, publishing) [s].
        gaps: computed steps that did not follow the previous one (k - k_prev > 1).
        missed_steps: steps skipped over in those gaps.
        duplicates: primary messages for a step already computed or pending.
        stale: computed steps that used a secondary not of the expected step.
        dropped: messages dropped as malformed (NaN, names, sizes), per input name.
        out_of_window: messages dropped for a stamp outside ``STAMP_WINDOW_S``.
        longest_gap_steps: the most steps skipped over in one gap, and
        longest_gap_t: the sim time of the step after it [s] (where to look in a bag).
        longest_pause_ms: the longest wall time between two computed steps [ms]: about
            the gap times the period when the inputs were lost on the way, much more than
            that when the node itself could not run (a stall of the process).

    """

    computed: int = 0
    gaps: int = 0
    missed_steps: int = 0
    duplicates: int = 0
    stale: int = 0
    dropped: dict[str, int] = field(default_factory=dict)
    out_of_window: int = 0
    compute_s: float = 0.0
    longest_gap_steps: int = 0
    longest_gap_t: float = math.nan
    longest_pause_ms: float = 0.0

    def as_dict(self) -> dict[str, float]:
        """Flat counters (for diagnostics and the runner's statistics)."""
        return {'computed': self.computed, 'gaps': self.gaps,
                'missed_steps': self.missed_steps, 'duplicates': self.duplicates,
                'stale': self.stale, 'dropped': sum(self.dropped.values()),
                'out_of_window': self.out_of_window,
                'longest_gap_steps': self.longest_gap_steps,
                'longest_gap_t': round(self.longest_gap_t, 3),
                'longest_pause_ms': round(self.longest_pause_ms, 2),
                'compute_us_per_step': round(1e6 * self.compute_s / max(self.computed, 1), 1)}


class StampClock:
    """Drives a node's sim-time clock from the stamps it computes on, not from /clock.

    With ``use_sim_time: true`` rclpy subscribes every node to /clock: one more delivery per
    node per step (about a tenth of a node's CPU at 100 Hz). A step-driven node only needs
    sim time to be the time of the step it is computing, which its input stamps say
    exactly; so the subscription is removed and the node's clock is set from those stamps.
    ``use_sim_time`` stays true (the node's clock is sim time: logs, parameter events and
    anything reading ``get_clock()`` see the graph's time); set it false to use wall time.
    """

    def __init__(self, node: Node) -> None:
        self._node = node
        source = getattr(node, '_time_source', None)
        self._source = source
        subscription = getattr(source, '_clock_sub', None)
        if subscription is not None:
            node.destroy_subscription(subscription)
            source._clock_sub = None

    @property
    def subscribed(self) -> bool:
        """Whether the node (still) has rclpy's /clock subscription."""
        return getattr(self._source, '_clock_sub', None) is not None

    def set(self, nanoseconds: int) -> None:
        """The node's clock now reads sim time ``nanoseconds`` [ns] (when sim time is on)."""
        source = self._source
        if source is None or not source.ros_time_is_active or self.subscribed:
            return
        now = Time(nanoseconds=nanoseconds)
        source._last_time_set = now
        for clock in source._associated_clocks:
            clock.set_ros_time_override(now)


class StepNode(Node):
    """Base class of the step-driven nodes.

    Subclasses set ``PARAMETERS`` (their own, on top of ``base_parameters()``), implement
    ``primary_input()``, ``secondary_inputs()``, ``make_cores()``, ``reset_cores()`` and
    ``compute()``, and optionally ``trim()``, ``usable()`` and ``input_enabled()``.
    ``period_parameter`` names the parameter that numbers the steps of the stamps.
    """

    PARAMETERS: tuple[ParamSpec, ...] = ()
    period_parameter = 'ts'

    def __init__(self, name: str, base: Sequence[ParamSpec], **node_options: Any) -> None:
        super().__init__(name, **node_options)
        self.params: dict[str, Any] = declare_parameters(self, tuple(base) + self.PARAMETERS,
                                                         self._on_change)
        self.lockstep = bool(self.params['lockstep'])
        self.period = float(self.params[self.period_parameter])
        self.make_cores()
        self.continuity = InputContinuity()
        self.outputs = StepOutputs()  # compute() publishes through it (republish cascade)
        self.started = False
        self._episode: int | None = None
        self._episode_start = 0  # first step of the current episode (/sim/episode)
        self._last_step: int | None = None
        self._primary = self.primary_input()
        self._secondary = {item.name: item for item in self.secondary_inputs()}
        self._sync = self._make_sync()
        self._seen_secondary: set[str] = set()
        self.clock = StampClock(self)
        # What the node accepted, per input label: newest stamp [s sim], drops and why.
        self._labels = {item.name: item.name or item.topic.rsplit('/', 1)[-1]
                        for item in (self._primary, *self._secondary.values())}
        self._accepted: dict[str, float] = {}
        self._last_drop: dict[str, str] = {}
        self._window_steps = max(1, round(STAMP_WINDOW_S / self.period))
        self._reference_step: int | None = None  # the node's current step (stamp window)
        self._outside: dict[str, list[int]] = {}  # out-of-window run per input
        self._report = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, OUTPUT_QOS)
        self._report_block: int | None = None  # step // REPORT_STEPS of the latest report
        self._report_name = input_report_name(self.get_fully_qualified_name())
        # First, so that when a reset and the new step's inputs are ready together the
        # executor takes the episode change first.
        self.create_subscription(UInt32, '/sim/episode', self._on_episode, LATCHED_QOS)
        # The primary: every sample in lockstep, the newest only in realtime (a node that fell
        # behind computes on the newest step). Secondaries always queue (depth 10): StepSync
        # files them by step and takes the one a step needs, so a deeper queue costs no
        # latency, while newest-only lost e.g. every wrench the FDI was too slow to take.
        self.create_subscription(self._primary.msg_type, self._primary.topic,
                                 self._on_primary, step_input_qos(self.lockstep), raw=True)
        for item in self._secondary.values():
            self.create_subscription(item.msg_type, item.topic,
                                     lambda data, item=item: self._on_secondary(item, data),
                                     RELIABLE_QOS, raw=True)
        # A steady-clock timer serves only the stale-input timeout; it never paces work.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.02, self._poll, clock=steady)
        # Who publishes the inputs (topology.SINGLE_WRITERS), looked at twice a second.
        self.writers = WriterCheck(self, [self._primary.topic] +
                                   [item.topic for item in self._secondary.values()])
        self.create_timer(CHECK_PERIOD_S, self._check_writers, clock=steady)

    # --- subclass hooks ---------------------------------------------------------------------
    def primary_input(self) -> StepInput:
        """The input that triggers step k."""
        raise NotImplementedError

    def secondary_inputs(self) -> Sequence[StepInput]:
        """Inputs step k waits for besides the primary (decided at start-up)."""
        return ()

    def make_cores(self) -> None:
        """Build the core objects from self.params (at start-up)."""
        raise NotImplementedError

    def configure_cores(self) -> None:
        """Apply self.params to the running cores, keeping their state (a live change).

        The one live-change policy (docs/architecture.md, "Live parameters"): build every
        new config first, so that a ValueError leaves the running cores untouched, then
        hand each to its core's ``set_config``, which keeps the estimator, adaptive and
        integrator state. Structural parameters are read-only and never come here.
        """
        raise NotImplementedError

    def reset_cores(self) -> None:
        """Reset the cores' internal state (episode change)."""
        raise NotImplementedError

    def usable(self, primary: Any) -> bool:
        """Whether a primary value can be computed on (e.g. a valid estimate)."""
        return True

    def trim(self, step: int, primary: Any) -> None:
        """First step of an episode: publish the trim outputs stamped k0 (before compute)."""

    def compute(self, step: int, primary: Any, secondary: dict[str, Any], first: bool) -> None:
        """Compute and publish step ``step`` (through ``self.outputs``)."""
        raise NotImplementedError

    def on_dropped(self, name: str, error: Exception) -> None:
        """A message of input ``name`` was malformed and dropped ('' = the primary)."""

    def on_accepted(self, name: str, step: int) -> None:
        """A message of input ``name`` stamped ``step`` was decoded and taken ('' = primary)."""

    def input_enabled(self, name: str) -> bool:
        """Whether optional input ``name`` has a producer in this graph (by configuration).

        By configuration, not by discovery: whether a publisher happens to be discovered at
        the first step is a race, and lockstep runs must not depend on one.
        """
        return True

    def live_change(self, changes: dict[str, Any]) -> str | None:
        """Apply a validated live parameter change; return a reason to refuse it."""
        old = dict(self.params)
        self.params.update(changes)
        try:
            self.configure_cores()
        except ValueError as error:
            self.params = old
            return str(error)
        return None

    # --- helpers for subclasses -------------------------------------------------------------
    def time_of(self, step: int) -> float:
        """Sim time of step k [s]."""
        return step * self.period

    def publisher(self, msg_type: type, topic: str, qos=OUTPUT_QOS):
        """A publisher of the node's outputs (they are published as CDR bytes)."""
        return self.create_publisher(msg_type, topic, qos)

    @staticmethod
    def base_parameters(timeout_default: float = 0.5) -> tuple[ParamSpec, ...]:
        """Parameters every step-driven node has (read-only: the node's structure)."""
        return (
            ParamSpec('lockstep', True,
                      'compute when the inputs of a step are in (else on arrival)',
                      read_only=True),
            ParamSpec('input_timeout', timeout_default,
                      'wall time before computing with stale inputs [s]', 0.01, 60.0),
        )

    # --- plumbing ---------------------------------------------------------------------------
    def _make_sync(self) -> StepSync:
        optional = tuple(name for name, item in self._secondary.items() if item.optional)
        return StepSync({name: item.offset for name, item in self._secondary.items()},
                        lockstep=self.lockstep, timeout_s=float(self.params['input_timeout']),
                        optional_before=optional, source_present=self.input_enabled)

    def _on_change(self, changes: dict[str, Any]) -> str | None:
        reason = self.live_change(changes)
        if reason is None and 'input_timeout' in changes:
            self._sync.set_timeout(float(self.params['input_timeout']))
        return reason

    def _step_of(self, data: bytes) -> int:
        return step_index(stamp_ns(data), self.period)

    def _drop(self, item: StepInput, error: Exception) -> None:
        key = self._labels[item.name]
        self.continuity.dropped[key] = self.continuity.dropped.get(key, 0) + 1
        self._last_drop[key] = str(error)
        self.get_logger().warning(f'dropping {item.what or item.topic}: {error}',
                                  throttle_duration_sec=1.0)
        self.on_dropped(item.name, error)

    def _on_episode(self, msg: UInt32) -> None:
        if self._episode is not None and msg.data != self._episode:
            self.reset_cores()
            self._sync.reset()
            self._seen_secondary.clear()
            self.outputs.clear()
            self.started = False
            self._last_step = None
            self._accepted.clear()
            self._report_block = None
            self._reference_step = None
            self._outside.clear()
        # /sim/episode carries the episode's first step: anything stamped before it is of
        # the previous episode, still in flight at the reset, and never taken for this one.
        self._episode = self._episode_start = msg.data

    def _on_primary(self, data: bytes) -> None:
        item = self._primary
        try:
            step = self._step_of(data)
        except MessageError as error:
            self._drop(item, error)
            return
        if step < self._episode_start:
            return  # sent in the previous episode, arriving after the reset
        if not self._in_window(item, step, data):
            return
        if self.outputs.pass_on_duplicate(step, self.lockstep):
            self.continuity.duplicates += 1
            return  # the sim is republishing a step: passed on
        try:
            value = item.decode(data)
        except MessageError as error:
            self._drop(item, error)
            return
        self._accept(item, step)
        before = self._sync.duplicate_count
        self._sync.push_primary(step, value, time.monotonic())
        self.continuity.duplicates += self._sync.duplicate_count - before
        self._poll()

    def _on_secondary(self, item: StepInput, data: bytes) -> None:
        try:
            step = self._step_of(data)
            if step < self._episode_start:
                return  # sent in the previous episode, arriving after the reset
            if not self._in_window(item, step):
                return
            value = item.decode(data)
        except MessageError as error:
            self._drop(item, error)
            return
        self._accept(item, step)
        if item.name not in self._seen_secondary:
            self._seen_secondary.add(item.name)
            if item.before_first is not None:
                self._sync.push_secondary(item.name, step - 1, item.before_first)
        self._sync.push_secondary(item.name, step, value)
        self._poll()

    def _poll(self) -> None:
        for ready in self._sync.poll(time.monotonic()):
            if not self.usable(ready.primary):
                self.get_logger().warning(f'step {ready.step}: unusable input, skipped',
                                          throttle_duration_sec=1.0)
                continue
            self._count(ready.step, bool(ready.stale), time.monotonic())
            self.clock.set(round(ready.step * self.period * NANOSECONDS_PER_SECOND))
            first = not self.started
            self.started = True
            self.outputs.begin(ready.step)
            began = time.perf_counter()
            try:
                if first:
                    self.trim(ready.step, ready.primary)
                self.compute(ready.step, ready.primary, ready.secondary, first)
            except ValueError as error:
                self.get_logger().error(f'step {ready.step}: {error}')
            self.continuity.compute_s += time.perf_counter() - began
            # The first step computed in each block of REPORT_STEPS: in lockstep step 10j
            # (repeatable); in realtime a node that skips steps still reports each block.
            block = ready.step // REPORT_STEPS
            if block != self._report_block:
                self._report_block = block
                self._publish_report(ready.step)

    # --- stamp window and input report ----------------------------------------------------
    def _in_window(self, item: StepInput, step: int, data: bytes | None = None) -> bool:
        """False (message dropped, counted) for a stamp far from the node's current step.

        The current step is the newest one the node accepted; before the first message of
        an episode anything from the episode's start on is taken. REANCHOR_MESSAGES
        consecutive out-of-window messages of the primary input (``data`` given), each
        well-formed and within the window of the one before, move the current step: the
        graph's time really jumped. Secondaries never move it, so that a stray publisher
        of one input cannot take a node onto its time line.
        """
        reference = self._reference_step
        if reference is None or abs(step - reference) <= self._window_steps:
            self._outside.pop(item.name, None)
            return True
        run = self._outside.setdefault(item.name, [])
        if run and abs(step - run[-1]) > self._window_steps:
            run.clear()
        if data is not None:
            try:
                item.decode(data)
                run.append(step)
            except MessageError:
                run.clear()
        if len(run) >= REANCHOR_MESSAGES:
            self.get_logger().warning(
                f'{item.what or item.topic}: stamps moved from step {reference} to {step}; '
                'following them')
            self._outside.clear()
            self._reference_step = step
            # Whatever the synchroniser holds belongs to the old time line (it may hold the
            # one bad stamp this node followed first): start afresh from here.
            self._sync.reset()
            self.outputs.clear()
            self._last_step = None
            return True
        self.continuity.out_of_window += 1
        label = self._labels[item.name]
        self.continuity.dropped[label] = self.continuity.dropped.get(label, 0) + 1
        self._last_drop[label] = (f'stamp {(step - reference) * self.period:+.2f} s from '
                                  f'the current step')
        self.get_logger().warning(f'dropping {item.what or item.topic}: '
                                  f'{self._last_drop[label]}', throttle_duration_sec=1.0)
        return False

    def _accept(self, item: StepInput, step: int) -> None:
        label = self._labels[item.name]
        t = round(step * self.period, 9)  # the stamp's time, without float noise
        if t > self._accepted.get(label, -1.0):
            self._accepted[label] = t
        if self._reference_step is None or step > self._reference_step:
            self._reference_step = step
        self.on_accepted(item.name, step)

    def input_report_values(self, step: int) -> dict[str, Any]:
        """The input report's key/values after computing ``step`` (docs/architecture.md).

        Per input label: ``<label>.accepted_t``, the stamp of the newest accepted message
        up to the one this step needed [s sim] (nan before the first: a message of a later
        step that happened to be in already is left out, so that lockstep reports repeat),
        ``<label>.dropped`` (count) and, after a drop, ``<label>.last_drop`` (why); then the
        node's continuity counters that repeat in lockstep (wall-clock events such as
        republished duplicates are in the statistics file).
        """
        counters = self.continuity
        values: dict[str, Any] = {}
        for item in (self._primary, *self._secondary.values()):
            label = self._labels[item.name]
            needed = round((step + item.offset) * self.period, 9)
            values[f'{label}.accepted_t'] = min(self._accepted.get(label, math.nan), needed)
            values[f'{label}.dropped'] = counters.dropped.get(label, 0)
            if label in self._last_drop:
                values[f'{label}.last_drop'] = self._last_drop[label]
        values.update(computed=counters.computed, gaps=counters.gaps,
                      missed_steps=counters.missed_steps, stale=counters.stale,
                      out_of_window=counters.out_of_window,
                      foreign_publishers=self.writers.text())
        return values

    def _check_writers(self) -> None:
        """A change in who publishes the inputs: logged, and reported at once."""
        if not self.writers.check():
            return
        text = self.writers.text()
        if text:
            self.get_logger().error(f'foreign publisher {text}: its messages cannot be told '
                                    'from the genuine ones')
        else:
            self.get_logger().info('every input has its own writer only again')
        self._publish_report(self._last_step if self._last_step is not None
                             else self._episode_start)

    def _publish_report(self, step: int) -> None:
        dropped = sum(self.continuity.dropped.values())
        level, message = (1, f'{dropped} input messages dropped') if dropped else (0, 'ok')
        if self.writers.foreign:
            level, message = 2, f'foreign publisher {self.writers.text()}'
        self._report.publish(key_values_to_diagnostics(
            step * self.period, self._report_name, level, message,
            self.input_report_values(step), hardware_id=self.get_fully_qualified_name()))

    def _count(self, step: int, stale: bool, wall_now: float) -> None:
        counters = self.continuity
        counters.computed += 1
        counters.stale += int(stale)
        if self._last_step is not None and step - self._last_step > 1:
            counters.gaps += 1
            missed = step - self._last_step - 1
            counters.missed_steps += missed
            if missed > counters.longest_gap_steps:
                counters.longest_gap_steps = missed
                counters.longest_gap_t = step * self.period
        if self._last_step is not None and step > self._last_step:
            pause_ms = (wall_now - self._last_count_wall) * 1e3
            counters.longest_pause_ms = max(counters.longest_pause_ms, pause_ms)
        self._last_step = step
        self._last_count_wall = wall_now

    def destroy_node(self) -> None:
        """Leave the node's input statistics for the runner (QUADFTC_STATS_DIR), then go."""
        write_node_statistics(self.get_name(), self.continuity.as_dict())
        super().destroy_node()

    @property
    def stale_count(self) -> int:
        """Steps computed with stale inputs so far."""
        return self._sync.stale_count
