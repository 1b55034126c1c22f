"""Recorder logic without ROS: topic selection, QoS adaptation, counting, the bag itself.

The `recorder` node is a thin shell around `Recording`: it discovers topics, creates raw
(serialized) subscriptions with the QoS `subscription_qos` picks, and hands every received
message to `Recording.on_message`. Counting lives here so that "received vs written" and
the sequence-number gap check are tested without DDS.
"""

from __future__ import annotations

import json
import os
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from quadftc_ros.bag.replay import stamp_ns
from quadftc_ros.bag.tf import (
    TF_QOS,
    TF_STATIC_QOS,
    TF_STATIC_TOPIC,
    TF_TOPIC,
    TF_TYPE,
    TRANSFORM_SOURCES,
    camera_transform,
    encode_tf,
    odometry_transform,
)
from quadftc_ros.bag.writer import (
    BagStorageError,
    BagWriter,
    BagWriterError,
    QosProfileDict,
    StorageFailure,
    qos_profile,
)

__all__ = ['ALWAYS_RECORDED', 'EVENT_TOPICS', 'REPUBLISH_WINDOW', 'Recording', 'TopicSelector',
           'TopicStats', 'canonical_cdr', 'subscription_qos']

#: Recorded in "all topics" mode even though rosbag2 skips them by default: the fault
#: injections (parameter changes) and the nodes' logs are part of a run's record.
ALWAYS_RECORDED = ('/parameter_events', '/rosout')
#: Topics of events (log lines, parameter changes): two equal messages are two events, so
#: they are never taken for a republish.
EVENT_TOPICS = ALWAYS_RECORDED
#: A stamped message with the same stamp and content as one of the last this many written
#: on its topic is a republish and is recorded once. In lockstep the sim sends its current
#: step again while it waits and every node re-sends its outputs of that step (the
#: republish cascade, docs/architecture.md): the same message again. A node sends at most
#: two messages per step on a topic (the first step's trim and computed outputs).
REPUBLISH_WINDOW = 8


@dataclass(frozen=True)
class TopicSelector:
    """Which topics to record.

    Attributes:
        include: exact topic names; empty means every discovered topic.
        exclude: exact topic names never recorded (wins over include).

    """

    include: tuple[str, ...] = ()
    exclude: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        """Reject names that are not fully qualified (a typo would silently record nothing)."""
        for name in (*self.include, *self.exclude):
            if not name.startswith('/') or name.endswith('/') or ' ' in name:
                raise ValueError(f'topic {name!r} is not a fully qualified topic name')

    def wants(self, topic: str) -> bool:
        """True when `topic` should be recorded."""
        if topic in self.exclude:
            return False
        if self.include:
            return topic in self.include
        # ROS hides names with a segment starting with '_' (e.g. action internals).
        return not any(part.startswith('_') for part in topic.split('/'))


def subscription_qos(offered: list[QosProfileDict], *, depth: int) -> QosProfileDict:
    """The QoS a recorder subscribes with, compatible with every offered profile.

    Reliable only if all publishers are reliable (a reliable reader does not match a
    best-effort writer); transient-local only if all are (so latched topics such as
    /aela/mode are received even when published before the recorder started). History is
    keep-last with `depth`, which must absorb bursts while the recorder writes a chunk.

    Args:
        offered: the publishers' profiles (`qos_profile` dicts); may be empty.
        depth: reader history depth [messages], >= 1.

    """
    if depth < 1:
        raise ValueError(f'depth must be >= 1, got {depth}')
    reliable = bool(offered) and all(p.get('reliability') == 'reliable' for p in offered)
    latched = bool(offered) and all(p.get('durability') == 'transient_local' for p in offered)
    return qos_profile(depth=depth, reliability='reliable' if reliable else 'best_effort',
                       durability='transient_local' if latched else 'volatile')


@dataclass
class TopicStats:
    """Per-topic counters.

    Attributes:
        received: messages handed to the recorder; written: appended to the bag;
        republished: not written because they repeat one already written (same stamp,
        same bytes: a lockstep republish); failed: rejected by the writer, or received
        after a storage failure stopped the recording; gaps: messages
        missing between received publication sequence numbers (lost in DDS before the
        recorder saw them; only counted while the topic has a single publisher, where the
        numbers are one series).

    """

    received: int = 0
    written: int = 0
    republished: int = 0
    failed: int = 0
    gaps: int = 0
    last_sequence: int | None = None
    recent: deque = field(default_factory=lambda: deque(maxlen=REPUBLISH_WINDOW), repr=False)

    @property
    def dropped(self) -> int:
        """Messages known lost: received, neither written nor a republish; plus gaps."""
        return self.received - self.written - self.republished + self.gaps


def _is_republish(type_name: str, stamp: int, data: bytes, recent: deque) -> bool:
    """Whether ``data`` repeats one of the ``recent`` (stamp, bytes) of its topic.

    Equal bytes, or, at the same stamp, equal content: a typed publisher leaves CDR's
    alignment padding (and some trailing slack) uninitialised, so the same message sent
    twice can differ in those bytes. Only then is the content compared (deserialised and
    serialised again with zero padding), which keeps the usual case a byte comparison.
    """
    same_step = [old for old_stamp, old in recent if old_stamp == stamp]
    if not same_step:
        return False
    if data in same_step:
        return True
    content = canonical_cdr(type_name, data)
    return content is not None and any(canonical_cdr(type_name, old) == content
                                       for old in same_step)


_TYPESTORE: list = []


def canonical_cdr(type_name: str, data: bytes) -> bytes | None:
    """``data`` serialised again with zero padding and no slack, or None if not decodable.

    Two messages with equal content give equal canonical bytes whatever their publisher
    left in the padding. Uses the rosbags type store of ROS 2 Jazzy (loaded once).
    """
    try:
        if not _TYPESTORE:
            from rosbags.typesys import Stores, get_typestore

            _TYPESTORE.append(get_typestore(Stores.ROS2_JAZZY))
        store = _TYPESTORE[0]
        return bytes(store.serialize_cdr(store.deserialize_cdr(data, type_name), type_name))
    except Exception:  # noqa: BLE001 (unknown type, malformed bytes, no rosbags)
        return None


@dataclass
class Recording:
    """One bag being recorded, with its counters.

    Args:
        writer: the open bag.
        summary_file: optional path of a JSON summary written by `close`.
        drop_republished: record a republished message once (see REPUBLISH_WINDOW); False
            writes every message received.
        on_failure: called once, with the failure, when a storage error (disk full,
            read-only, I/O error) stops the recording; messages after it are counted as
            ``failed`` and not written.
        transform_topics: which of ``/tf`` and ``/tf_static`` to derive (bag/tf.py): once a
            source topic (``TRANSFORM_SOURCES``) is registered, each of its written
            messages adds its transform on ``/tf``, and the first one the camera mount on
            ``/tf_static``; () derives nothing.

    """

    writer: BagWriter
    summary_file: Path | None = None
    drop_republished: bool = True
    on_failure: Callable[[StorageFailure], None] | None = None
    transform_topics: tuple[str, ...] = ()
    stats: dict[str, TopicStats] = field(default_factory=dict)
    #: Source messages that gave no transform (malformed, not finite, not a unit quaternion).
    transforms_skipped: int = field(default=0, init=False)
    _static_written: bool = field(default=False, init=False, repr=False)
    _channels: dict[str, int] = field(default_factory=dict)
    _types: dict[str, str] = field(default_factory=dict)
    _summary: dict[str, object] | None = None
    _failure: StorageFailure | None = None
    _failed_at_ns: int | None = None

    @property
    def closed(self) -> bool:
        """True once `close` wrote the summary."""
        return self._summary is not None

    @property
    def failure(self) -> StorageFailure | None:
        """The storage failure that stopped the recording (None while it records)."""
        return self._failure

    @property
    def failed_at_ns(self) -> int | None:
        """Log time of the message whose write met the failure [ns], if it stopped."""
        return self._failed_at_ns

    @property
    def topics(self) -> list[str]:
        """Topics registered so far."""
        return list(self._channels)

    def add_topic(self, topic: str, type_name: str, offered: list[QosProfileDict]) -> None:
        """Register a topic before its first message (idempotent).

        Raises:
            BagWriterError: the type is unknown or the topic changed type.

        """
        self._channels[topic] = self.writer.add_topic(topic, type_name, offered)
        self._types[topic] = type_name
        self.stats.setdefault(topic, TopicStats())
        if topic in TRANSFORM_SOURCES:
            for derived, qos in ((TF_TOPIC, TF_QOS), (TF_STATIC_TOPIC, TF_STATIC_QOS)):
                if derived in self.transform_topics and derived not in self._channels:
                    self.add_topic(derived, TF_TYPE, [qos])

    def on_message(self, topic: str, log_time_ns: int, data: bytes,
                   publication_sequence: int | None = None, single_publisher: bool = False,
                   publish_time_ns: int | None = None) -> bool:
        """Count and write one received message; return True when it was written.

        A stamped message (not on an EVENT_TOPICS topic) whose bytes equal one of the last
        REPUBLISH_WINDOW written on its topic is counted as ``republished`` and not written.

        Args:
            topic: a registered topic.
            log_time_ns: receive time [ns, sim time].
            data: serialized CDR bytes.
            publication_sequence: the publisher's sequence number of this sample, if known.
            single_publisher: True when the topic has exactly one publisher now.
            publish_time_ns: the publisher's send time [ns]; defaults to the message's own
                stamp (header.stamp, clock, ...) when its type starts with one, which in
                a lockstep run is the exact sim time of the step, else to the log time.

        """
        stats = self.stats.setdefault(topic, TopicStats())
        stats.received += 1
        if self._failure is not None:
            stats.failed += 1  # stopped: nothing more reaches the (full, broken) disk
            return False
        if publication_sequence is not None and publication_sequence > 0:
            last = stats.last_sequence
            if single_publisher and last is not None and publication_sequence > last + 1:
                stats.gaps += publication_sequence - last - 1
            stats.last_sequence = publication_sequence
        channel = self._channels.get(topic)
        try:
            if channel is None:
                raise BagWriterError(f'{topic} was not registered')
            stamp = stamp_ns(self._types[topic], data)
            if stamp is not None and self.drop_republished and topic not in EVENT_TOPICS:
                if _is_republish(self._types[topic], stamp, data, stats.recent):
                    stats.republished += 1
                    return False
                stats.recent.append((stamp, data))
            if publish_time_ns is None:
                publish_time_ns = stamp
            if publish_time_ns is not None and publish_time_ns < 0:
                publish_time_ns = None
            self.writer.write(channel, max(0, int(log_time_ns)), data, publish_time_ns)
        except BagStorageError as err:
            # Disk full, read-only, I/O error: the recording stops here, the caller goes on
            # (the flight must not depend on its log). The writer kept its complete chunks.
            # This message was appended; it went down with the chunk being written, which
            # the report counts as the failure's messages_lost (in dropped).
            self._failure, self._failed_at_ns = err.failure, int(log_time_ns)
            stats.written += 1
            if self.on_failure is not None:
                self.on_failure(err.failure)
            return False
        except BagWriterError:
            stats.failed += 1
            return False
        stats.written += 1
        if topic in TRANSFORM_SOURCES:
            self._derive_transforms(topic, log_time_ns, data)
        return True

    def _derive_transforms(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """The transform of a written odometry message on /tf (and the camera's, once).

        Called only for a message that was written (not for a republish), so /tf holds one
        transform per source message, at the source's log time and stamp.
        """
        transform = odometry_transform(data, TRANSFORM_SOURCES[topic])
        if transform is None:
            self.transforms_skipped += 1
            return
        if not self._static_written and TF_STATIC_TOPIC in self._channels:
            self._static_written = True
            self.on_message(TF_STATIC_TOPIC, log_time_ns,
                            encode_tf([camera_transform(transform.stamp_ns)]),
                            publish_time_ns=transform.stamp_ns)
        if TF_TOPIC in self._channels:
            self.on_message(TF_TOPIC, log_time_ns, encode_tf([transform]),
                            publish_time_ns=transform.stamp_ns)

    def totals(self) -> dict[str, int]:
        """Sums over topics: received, written, republished, failed, gaps, dropped."""
        keys = ('received', 'written', 'republished', 'failed', 'gaps')
        out = {k: sum(getattr(s, k) for s in self.stats.values()) for k in keys}
        out['dropped'] = sum(s.dropped for s in self.stats.values())
        return out

    def report(self) -> dict[str, object]:
        """The summary: bag facts, totals and per-topic counters (JSON-friendly)."""
        if self._summary is not None:
            return self._summary
        report = self.writer.summary().as_dict()
        report.update(self.totals())
        failure = self._failure or self.writer.failure
        report['complete'] = failure is None
        report['recording_error'] = failure.as_dict() if failure is not None else None
        if failure is not None:
            report['failed_at_s'] = (self._failed_at_ns or 0) * 1e-9
            # Written to the writer but in the chunk the failure cut off: lost too.
            report['dropped'] = int(report['dropped']) + failure.messages_lost
        if self.transform_topics:
            report['transforms_skipped'] = self.transforms_skipped
        report['per_topic'] = {
            topic: {'received': s.received, 'written': s.written,
                    'republished': s.republished, 'failed': s.failed, 'gaps': s.gaps,
                    'dropped': s.dropped}
            for topic, s in sorted(self.stats.items())}
        return report

    def close(self) -> dict[str, object]:
        """Close the bag (summary + index) and return the report; idempotent."""
        if self._summary is None:
            try:
                self.writer.close()
            except BagStorageError as err:  # the closing writes met the failure
                self._failure = err.failure
                if self.on_failure is not None:
                    self.on_failure(err.failure)
            report = self.report()
            if self.summary_file is not None:
                path = Path(self.summary_file)
                try:
                    path.parent.mkdir(parents=True, exist_ok=True)
                    tmp = path.with_suffix(path.suffix + '.tmp')
                    tmp.write_text(json.dumps(report, indent=2, sort_keys=True),
                                   encoding='utf-8')
                    os.replace(tmp, path)
                except OSError as err:  # e.g. on the disk that filled: the report stands
                    report['summary_file_error'] = str(err)
            self._summary = report
        return self._summary
