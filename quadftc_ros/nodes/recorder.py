"""Node `recorder`: every (or a configured list of) topic(s) to one MCAP bag, in sim time.

Raw (serialized) subscriptions: the CDR bytes go to the bag untouched. Topics are
discovered by polling the graph on a wall-clock timer (sim time may not run yet); each is
subscribed with a QoS compatible with all its publishers (`bag.recording.subscription_qos`).
Log times are sim time: the latest /clock stamp received, read from the raw /clock messages
the recorder takes anyway (with use_sim_time, rclpy would add a second, deserialising /clock
subscription per node: the recorder switches that off). A republished message (lockstep:
same stamp, same bytes) is written once. SIGINT or SIGTERM take every message still
queued, then close the bag with its summary and index and print the received/written counts.
Every bag also gets ``/tf`` (``map -> base_link`` from /sim/ground_truth, ``map ->
base_link_estimate`` from /ekf/odom) and ``/tf_static`` (``base_link -> camera``), derived
from the recorded bytes (bag/tf.py; no tf2_msgs typesupport exists here, so not live).
A full disk, a read-only file system or an I/O error stops the recording, not the node: one
error line, one ERROR status on /diagnostics (reason, messages and bytes kept), no more
writes; the bag keeps its complete chunks (bag/writer.py).

Size: over ~150 lines for the node's own IO (topic discovery, QoS matching, signals,
storage failures); the bag format is quadftc_ros/bag/.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from importlib import import_module

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg

from quadftc_ros.bag import BagWriter, BagWriterError
from quadftc_ros.bag.qos import qos_from_profile_dict, qos_to_profile_dict
from quadftc_ros.bag.recording import ALWAYS_RECORDED, Recording, TopicSelector, subscription_qos
from quadftc_ros.bag.replay import stamp_ns
from quadftc_ros.bag.tf import TF_STATIC_TOPIC, TF_TOPIC
from quadftc_ros.bag.writer import StorageFailure
from quadftc_ros.nodes.common import ParamSpec, declare_parameters, run_node

PARAMS = (
    ParamSpec('output', '', 'bag path: *.mcap = one file, else a rosbag2 directory [path]',
              read_only=True),
    ParamSpec('topics', [''], 'topics to record; [""] or [] = every discovered topic',
              read_only=True),
    ParamSpec('exclude_topics', [''], 'topics never recorded', read_only=True),
    ParamSpec('compression', 'lz4', 'MCAP chunk compression', choices=('lz4', 'zstd', 'none'),
              read_only=True),
    ParamSpec('chunk_size', 262144, 'uncompressed chunk size; bounds a SIGKILL loss [bytes]',
              minimum=1024, maximum=64 * 2**20, read_only=True),
    ParamSpec('queue_depth', 1000, 'subscription history depth [messages]', minimum=1,
              maximum=100000, read_only=True),
    ParamSpec('discovery_period', 0.1, 'graph polling period for new topics [s, wall]',
              minimum=0.01, maximum=10.0),
    ParamSpec('executor', 'events', 'events = C++ events executor (cheapest per message); '
              'single_threaded = Python executor, adds the publisher sequence-gap check',
              choices=('events', 'single_threaded'), read_only=True),
    ParamSpec('nice', 5, 'process niceness increment: under CPU contention the lockstep '
              'chain goes first, the recorder catches up from its queues [-]', minimum=0,
              maximum=19, read_only=True),
    ParamSpec('overwrite', False, 'replace an existing bag', read_only=True),
    ParamSpec('drop_republished', True, 'write a stamped message once when it repeats one '
              'of the last ones on its topic byte for byte (the lockstep republish '
              'cascade); /rosout and /parameter_events are always written in full',
              read_only=True),
    ParamSpec('summary_file', '', 'JSON summary written on close; "" = none [path]',
              read_only=True),
)


#: The recorder's status on /diagnostics: latched (transient local) so that a monitor that
#: subscribes late still sees why the recording stopped.
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: The DiagnosticStatus name of the recorder's status.
STATUS_NAME = 'recorder: bag'


def storage_failure_status(failure: StorageFailure, path: str, at_s: float) -> DiagnosticStatus:
    """The ERROR status saying why the recording stopped and what the bag kept."""
    values = {'path': path, 'errno': failure.errno_name,
              'messages_kept': str(failure.messages_kept),
              'bytes_kept': str(failure.bytes_kept),
              'messages_lost': str(failure.messages_lost),
              'closed_cleanly': str(failure.closed_cleanly).lower(),
              'stopped_at_s': f'{at_s:.3f}'}
    return DiagnosticStatus(
        level=DiagnosticStatus.ERROR, name=STATUS_NAME, hardware_id=path,
        message=f'recording stopped: {failure.reason}; kept {failure.messages_kept} '
                f'messages, {failure.bytes_kept} B',
        values=[KeyValue(key=k, value=v) for k, v in values.items()])


def _message_class(type_name: str):
    pkg, kind, name = type_name.split('/')
    return getattr(import_module(f'{pkg}.{kind}'), name)


class Recorder(Node):
    """Subscribes topics as they appear and writes every message to the bag."""

    def __init__(self) -> None:
        super().__init__('recorder')
        # A file-size limit (RLIMIT_FSIZE) is a storage error like a full disk: take it as
        # EFBIG from write() instead of the default SIGXFSZ, which kills the process.
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        self._p = declare_parameters(self, PARAMS, self._on_change)
        if self._p['nice']:
            # This thread only: the DDS threads (started with the participant) keep their
            # priority, so acknowledgements to the sim stay prompt while callbacks wait.
            os.nice(self._p['nice'])
        output = self._p['output'] or time.strftime('quadftc_%Y%m%d_%H%M%S.mcap')
        self._selector = TopicSelector(tuple(t for t in self._p['topics'] if t),
                                       tuple(t for t in self._p['exclude_topics'] if t))
        try:
            writer = BagWriter(output, compression=self._p['compression'],
                               chunk_size=self._p['chunk_size'],
                               overwrite=self._p['overwrite'])
        except BagWriterError as err:
            raise ValueError(str(err)) from err
        # /tf and /tf_static are derived from the recorded odometry (bag/tf.py), unless
        # excluded or left out of an explicit topic list.
        self.recording = Recording(writer, self._p['summary_file'] or None,
                                   drop_republished=self._p['drop_republished'],
                                   on_failure=self._on_storage_failure,
                                   transform_topics=tuple(
                                       t for t in (TF_TOPIC, TF_STATIC_TOPIC)
                                       if self._selector.wants(t)))
        self._stopped = False
        self._subs: dict[str, object] = {}
        # (subscription, callback, takes message info) of every raw reader, for the drain.
        self._readers: list[tuple[object, object, bool]] = []
        self._publisher_counts: dict[str, int] = {}
        self._sim_time = self.get_parameter('use_sim_time').value
        self._now_ns = 0  # latest /clock stamp [ns]
        if self._sim_time:
            self.set_parameters([Parameter('use_sim_time', value=False)])
            self.get_logger().info('log times are sim time, read from /clock by the '
                                   'recorder itself (node clock: use_sim_time off)')
        if self._sim_time and not self._wants('/clock'):  # else the recorded /clock does it
            self._clock_sub = self.create_subscription(
                ClockMsg, '/clock', self._on_clock, qos_from_profile_dict(
                    {'reliability': 'best_effort'}, self._p['queue_depth']), raw=True)
            self._readers.append((self._clock_sub, self._on_clock, False))
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(self._p['discovery_period'], self._discover,
                                        clock=self._wall)
        self._discover()
        self.get_logger().info(f'recording to {writer.path}')

    def _wants(self, topic: str) -> bool:
        return self._selector.wants(topic) or (
            not self._selector.include and topic in ALWAYS_RECORDED
            and topic not in self._selector.exclude)

    def _on_clock(self, data: bytes) -> None:
        stamp = stamp_ns('rosgraph_msgs/msg/Clock', data)
        if stamp is not None and stamp > self._now_ns:
            self._now_ns = stamp

    def _log_time(self) -> int:
        return self._now_ns if self._sim_time else self.get_clock().now().nanoseconds

    def _on_change(self, changes: dict) -> str | None:
        if 'discovery_period' in changes:
            self._timer.timer_period_ns = int(changes['discovery_period'] * 1e9)
        return None

    def _on_storage_failure(self, failure: StorageFailure) -> None:
        """The recording stopped (disk full, I/O error): say so once, keep the node up."""
        if self._stopped:
            return
        self._stopped = True
        at_s = (self.recording.failed_at_ns or self._log_time()) * 1e-9
        status = storage_failure_status(failure, str(self.recording.writer.path), at_s)
        self.get_logger().error(status.message)
        msg = DiagnosticArray(status=[status])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(at_s * 1e9), 10**9)
        # Created only now, so a healthy recording has no /diagnostics channel of its own
        # in the bag; latched, so subscribers that match after the publish still get it.
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics',
                                                  DIAGNOSTICS_QOS)
        self._diagnostics.publish(msg)

    def _discover(self) -> None:
        if self._stopped:
            # No new topics after a storage failure. The readers stay (destroying them
            # while the executor dispatches to them is not safe); their messages are only
            # counted.
            self._timer.cancel()
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs:
                if self._p['executor'] != 'events':  # only the gap check needs the count
                    self._publisher_counts[topic] = self.count_publishers(topic)
                continue
            if not self._wants(topic) or len(types) != 1:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # subscribers only: nothing to record yet, and no QoS to match
            offered = [qos_to_profile_dict(i.qos_profile) for i in infos]
            try:
                self.recording.add_topic(topic, types[0], offered)
                msg_class = _message_class(types[0])
            except (BagWriterError, ImportError, AttributeError, ValueError) as err:
                self.get_logger().warning(f'not recording {topic} [{types[0]}]: {err}')
                self._subs[topic] = None
                continue
            profile = qos_from_profile_dict(
                subscription_qos(offered, depth=self._p['queue_depth']))
            self._publisher_counts[topic] = len(infos)
            callback = self._make_callback(topic)
            self._subs[topic] = self.create_subscription(msg_class, topic, callback, profile,
                                                         raw=True)
            # /clock first: a drained message is logged at the newest clock.
            reader = (self._subs[topic], callback, self._p['executor'] != 'events')
            self._readers.insert(0 if topic == '/clock' else len(self._readers), reader)
            self.get_logger().debug(f'recording {topic} [{types[0]}]')

    def _make_callback(self, topic: str):
        now, on_message = self._log_time, self.recording.on_message
        track_clock = topic == '/clock' and self._sim_time
        if self._p['executor'] == 'events':  # it cannot deliver message info
            def _on_message(data: bytes) -> None:
                if track_clock:
                    self._on_clock(data)
                on_message(topic, now(), data)
            return _on_message

        def _on_message_info(data: bytes, info: dict) -> None:
            if track_clock:
                self._on_clock(data)
            on_message(
                topic, now(), data, info.get('publication_sequence_number'),
                self._publisher_counts.get(topic) == 1)
        return _on_message_info

    def drain(self, limit_s: float = 5.0) -> int:
        """Take and record every message still queued in the readers; returns how many.

        Called once the spin has stopped (SIGINT/SIGTERM), before closing: the executor no
        longer takes messages, and a recorder that lags behind a busy graph (it runs at a
        lower priority) would otherwise lose the end of the run.
        """
        taken, deadline = 0, time.monotonic() + limit_s
        while time.monotonic() < deadline:
            before = taken
            for subscription, callback, with_info in self._readers:
                while True:
                    try:
                        with subscription.handle:
                            item = subscription.handle.take_message(subscription.msg_type,
                                                                    True)
                    except Exception:  # noqa: BLE001 (a reader already destroyed)
                        break
                    if item is None:
                        break
                    taken += 1
                    callback(*item) if with_info else callback(item[0])
            if taken == before:
                break
        return taken

    def close(self) -> dict:
        """Close the bag and log/print the summary; idempotent."""
        report = self.recording.close()
        line = {k: report[k] for k in ('path', 'message_count', 'received', 'written',
                                       'republished', 'dropped', 'bytes_written',
                                       'recording_error')}
        if 'failed_at_s' in report:  # the runner reads this line if the summary file failed
            line['failed_at_s'] = report['failed_at_s']
        print(f'[recorder] closed {json.dumps(line)}', file=sys.stderr, flush=True)
        return report

    def destroy_node(self) -> None:
        """Close the bag before the node goes (also on SIGINT/SIGTERM via run_node)."""
        if not self.recording.closed and not self._stopped:
            self.destroy_timer(self._timer)  # no new topics now
            self.drain()
        self.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """``ros2 run quadftc_ros recorder``: the Jazzy main (nodes/common.run_node).

    The executor is the node's `executor` parameter: the C++ events executor by default,
    which costs a fraction of the Python executor per message (what keeps recording from
    slowing the lockstep graph); SIGINT/SIGTERM close the bag cleanly either way.
    """
    os.environ.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    return run_node(Recorder, args, executor=lambda node: node.get_parameter('executor').value)


if __name__ == '__main__':
    sys.exit(main())
