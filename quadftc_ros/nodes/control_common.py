"""Plumbing shared by the three controller nodes: odom-driven StepSync, episode reset, timeout.

Each controller node is a ``LockstepControllerNode``: /ekf/odom (parameter ``odom_topic``) is
the primary input, the subclass names its secondary inputs with their step offsets, and
``compute(step, est, secondary)`` is called once per step when the inputs for that step are
in (core/step_sync.StepSync). A steady-clock timer only serves the stale-input timeout;
computation is never paced by a timer. /sim/episode resets the cores and the alignment.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import UInt32

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.step_sync import StepSync
from quadftc_ros.core.types import EstimatedState
from quadftc_ros.nodes import conversions as conv
from quadftc_ros.nodes.common import (
    LATCHED_QOS,
    ParamSpec,
    StepOutputs,
    declare_parameters,
    step_input_qos,
)

__all__ = ['BASE_PARAMETERS', 'LockstepControllerNode']

#: Parameters every controller node has (the core's gains come on top).
BASE_PARAMETERS = (
    ParamSpec('airframe_file', '', "airframe YAML ('' = the package's), nominal section used"),
    ParamSpec('ts', 0.01, 'loop period = sim output step [s]', 1e-4, 1.0),
    ParamSpec('lockstep', True, 'compute when the inputs of a step are in (else on arrival)'),
    ParamSpec('input_timeout', 0.5, 'wall time before computing with stale inputs [s]',
              0.01, 60.0),
    ParamSpec('odom_topic', '/ekf/odom', 'state estimate input (nav_msgs/Odometry)'),
)


class LockstepControllerNode(Node):
    """Base class: subclasses define PARAMETERS, SECONDARY, make_cores(), compute()."""

    PARAMETERS: tuple[ParamSpec, ...] = ()
    #: secondary input name -> step offset relative to odom(k).
    SECONDARY: dict[str, int] = {}
    #: secondaries not waited for until their first message (a node that is not up yet).
    OPTIONAL: tuple[str, ...] = ()
    #: secondary -> its topic (documentation of the wiring).
    SECONDARY_TOPICS: dict[str, str] = {}

    def __init__(self, name: str) -> None:
        super().__init__(name)
        specs = BASE_PARAMETERS + self.PARAMETERS
        self.params: dict[str, Any] = declare_parameters(self, specs, self._on_change)
        self.nominal = load_airframe(self.params['airframe_file'] or None, 'nominal')
        self.make_cores()
        self._sync = StepSync(dict(self.SECONDARY), lockstep=bool(self.params['lockstep']),
                              timeout_s=float(self.params['input_timeout']),
                              optional_before=self.OPTIONAL,
                              source_present=self._source_present)
        self._seen_secondary: set[str] = set()
        self._episode: int | None = None
        self.started = False
        # Chosen at start-up from `lockstep` (every sample) or realtime (newest only).
        self.input_qos = step_input_qos(bool(self.params['lockstep']))
        self.outputs = StepOutputs()  # compute() publishes through it (republish cascade)
        self.create_subscription(Odometry, self.params['odom_topic'], self._on_odom,
                                 self.input_qos)
        self.create_subscription(UInt32, '/sim/episode', self._on_episode, LATCHED_QOS)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.02, self._poll, clock=self._steady)

    # --- subclass hooks ---------------------------------------------------------------------
    def make_cores(self) -> None:
        """Build the core objects from self.params (called at start and on a change)."""
        raise NotImplementedError

    def reset_cores(self) -> None:
        """Reset the cores' internal state (episode change)."""
        raise NotImplementedError

    def compute(self, step: int, est: EstimatedState, secondary: dict[str, Any],
                first: bool) -> None:
        """Compute and publish for step ``step`` (``first``: the first step of the episode)."""
        raise NotImplementedError

    # --- plumbing ---------------------------------------------------------------------------
    def _source_present(self, name: str) -> bool:
        # By configuration, not by discovery: whether a publisher happens to be discovered
        # at the first step is a race, and lockstep runs must not depend on one.
        return self.input_enabled(name)

    def input_enabled(self, name: str) -> bool:
        """Whether optional input ``name`` has a producer in this graph (subclass hook)."""
        return True

    def step_of(self, stamp) -> int:
        """Step index k of a header stamp."""
        return conv.step_from_stamp(stamp, float(self.params['ts']))

    def time_of(self, step: int) -> float:
        """Sim time of step k [s]."""
        return step * float(self.params['ts'])

    def push_message(self, name: str, msg, convert: Callable[[Any], Any], what: str,
                     before_first=None) -> None:
        """Convert ``msg`` and store it as secondary input ``name`` at its header stamp.

        A message that does not convert (conv.MessageError: NaN, wrong names or sizes) is
        dropped with a warning naming ``what``; the step then waits for a good one or times
        out as for a lost message.
        """
        try:
            value = convert(msg)
        except conv.MessageError as error:
            self.get_logger().warning(f'dropping {what}: {error}')
            return
        self.push_secondary(name, msg.header.stamp, value, before_first)

    def push_secondary(self, name: str, stamp, value: Any, before_first=None) -> None:
        """Store a secondary input stamped ``stamp``.

        ``before_first``: value to assume for the step before the first message of this
        input (what the node would use anyway), so that the first message does not make the
        previous step wait for an input that never existed.
        """
        step = self.step_of(stamp)
        if name not in self._seen_secondary:
            self._seen_secondary.add(name)
            if before_first is not None:
                self._sync.push_secondary(name, step - 1, before_first)
        self._sync.push_secondary(name, step, value)
        self._poll()

    def _on_change(self, changes: dict[str, Any]) -> str | None:
        if {'lockstep', 'odom_topic', 'airframe_file', 'ts'} & set(changes):
            return 'lockstep, odom_topic, airframe_file and ts are fixed at start-up'
        old = dict(self.params)
        self.params.update(changes)
        try:
            self.make_cores()
        except ValueError as error:
            self.params = old
            return str(error)
        return None

    def _on_episode(self, msg: UInt32) -> None:
        if self._episode is not None and msg.data != self._episode:
            self.reset_cores()
            self._sync.reset()
            self._seen_secondary.clear()
            self.outputs.clear()
            self.started = False
        self._episode = msg.data

    def _on_odom(self, msg: Odometry) -> None:
        try:
            est = conv.odometry_to_estimated_state(msg)
        except conv.MessageError as error:
            self.get_logger().warning(f'dropping odometry: {error}')
            return
        step = self.step_of(msg.header.stamp)
        if self.outputs.pass_on_duplicate(step, bool(self.params['lockstep'])):
            return  # the sim is republishing a step: passed on
        self._sync.push_primary(step, est, time.monotonic())
        self._poll()

    def _poll(self) -> None:
        for ready in self._sync.poll(time.monotonic()):
            if not ready.primary.valid:
                self.get_logger().warning(f'step {ready.step}: invalid estimate, skipped')
                continue
            first = not self.started
            self.started = True
            self.outputs.begin(ready.step)
            try:
                self.compute(ready.step, ready.primary, ready.secondary, first)
            except ValueError as error:
                self.get_logger().error(f'step {ready.step}: {error}')

    @property
    def stale_count(self) -> int:
        """Steps computed with stale inputs so far."""
        return self._sync.stale_count
