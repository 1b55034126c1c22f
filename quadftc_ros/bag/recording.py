"""Recorder logic without ROS: topic selection, QoS adaptation, counting, the bag itself.

The `recorder` node is a thin shell around `Recording`: it discovers topics, creates raw
(serialized) subscriptions with the QoS `subscription_qos` picks, and hands every received
message to `Recording.on_message`. Counting lives here so that "received vs written" and
the sequence-number gap check are tested without DDS.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from quadftc_ros.bag.replay import stamp_ns
from quadftc_ros.bag.writer import BagWriter, BagWriterError, QosProfileDict, qos_profile

__all__ = ['ALWAYS_RECORDED', 'Recording', 'TopicSelector', 'TopicStats', 'subscription_qos']

#: Recorded in "all topics" mode even though rosbag2 skips them by default: the fault
#: injections (parameter changes) and the nodes' logs are part of a run's record.
ALWAYS_RECORDED = ('/parameter_events', '/rosout')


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
        failed: rejected by the writer; gaps: messages missing between received
        publication sequence numbers (lost in DDS before the recorder saw them; only
        counted while the topic has a single publisher, where the numbers are one series).

    """

    received: int = 0
    written: int = 0
    failed: int = 0
    gaps: int = 0
    last_sequence: int | None = None

    @property
    def dropped(self) -> int:
        """Messages known to be lost: received but not written, plus sequence gaps."""
        return self.received - self.written + self.gaps


@dataclass
class Recording:
    """One bag being recorded, with its counters.

    Args:
        writer: the open bag.
        summary_file: optional path of a JSON summary written by `close`.

    """

    writer: BagWriter
    summary_file: Path | None = None
    stats: dict[str, TopicStats] = field(default_factory=dict)
    _channels: dict[str, int] = field(default_factory=dict)
    _types: dict[str, str] = field(default_factory=dict)
    _summary: dict[str, object] | None = None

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

    def on_message(self, topic: str, log_time_ns: int, data: bytes,
                   publication_sequence: int | None = None, single_publisher: bool = False,
                   publish_time_ns: int | None = None) -> bool:
        """Count and write one received message; return True when it was written.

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
        if publication_sequence is not None and publication_sequence > 0:
            last = stats.last_sequence
            if single_publisher and last is not None and publication_sequence > last + 1:
                stats.gaps += publication_sequence - last - 1
            stats.last_sequence = publication_sequence
        channel = self._channels.get(topic)
        try:
            if channel is None:
                raise BagWriterError(f'{topic} was not registered')
            if publish_time_ns is None:
                publish_time_ns = stamp_ns(self._types[topic], data)
            if publish_time_ns is not None and publish_time_ns < 0:
                publish_time_ns = None
            self.writer.write(channel, max(0, int(log_time_ns)), data, publish_time_ns)
        except BagWriterError:
            stats.failed += 1
            return False
        stats.written += 1
        return True

    def totals(self) -> dict[str, int]:
        """Sums over topics: received, written, failed, gaps, dropped."""
        keys = ('received', 'written', 'failed', 'gaps')
        out = {k: sum(getattr(s, k) for s in self.stats.values()) for k in keys}
        out['dropped'] = sum(s.dropped for s in self.stats.values())
        return out

    def report(self) -> dict[str, object]:
        """The summary: bag facts, totals and per-topic counters (JSON-friendly)."""
        if self._summary is not None:
            return self._summary
        report = self.writer.summary().as_dict()
        report.update(self.totals())
        report['per_topic'] = {
            topic: {'received': s.received, 'written': s.written, 'failed': s.failed,
                    'gaps': s.gaps, 'dropped': s.dropped}
            for topic, s in sorted(self.stats.items())}
        return report

    def close(self) -> dict[str, object]:
        """Close the bag (summary + index) and return the report; idempotent."""
        if self._summary is None:
            self.writer.close()
            self._summary = None
            report = self.report()
            if self.summary_file is not None:
                path = Path(self.summary_file)
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_suffix(path.suffix + '.tmp')
                tmp.write_text(json.dumps(report, indent=2, sort_keys=True), encoding='utf-8')
                os.replace(tmp, path)
            self._summary = report
        return self._summary
