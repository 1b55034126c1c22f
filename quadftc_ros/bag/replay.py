"""Replay planning without ROS: topic selection and remapping, step frames, pacing.

A replay publishes a bag's messages back in *frames*: all messages of one sim-time instant.
The instant of a message is its own stamp when its type starts with a ``std_msgs/Header``
or a ``builtin_interfaces/Time`` (Header, Clock, ParameterEvent, ...), read straight from the
CDR bytes, else its log time. Ordering by stamp restores a lockstep run's step structure
exactly, whatever order the recorder happened to receive the topics in.
"""

from __future__ import annotations

import bisect
import os
import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import lru_cache

from quadftc_ros.bag.msgdefs import full_definition
from quadftc_ros.bag.reader import BagReader

__all__ = ['Frame', 'Pacer', 'ReplayMessage', 'ReplayPlan', 'ReplayScheduler', 'load_plan',
           'parse_remaps', 'stamp_ns']

_STAMP_FIRST = ('std_msgs/Header', 'builtin_interfaces/Time')


@lru_cache(maxsize=256)
def _starts_with_stamp(type_name: str) -> bool:
    """True when the type's first field is a Header or a Time (so bytes 4..12 are a stamp)."""
    try:
        text = full_definition(type_name).split('\n=', 1)[0]
    except LookupError:
        return False
    for raw in text.splitlines():
        line = raw.split('#', 1)[0].strip()
        if not line:
            continue
        field_type = line.split()[0]
        if '=' in line.split(maxsplit=1)[-1].split()[0]:
            continue  # a constant declaration, not a field
        return field_type in _STAMP_FIRST or field_type in ('Header', 'std_msgs/msg/Header')
    return False


def stamp_ns(type_name: str, data: bytes) -> int | None:
    """The stamp [ns] a message carries first (header.stamp, clock, ...), or None.

    Reads the CDR bytes directly: 4-byte encapsulation header, then int32 sec and uint32
    nanosec in the encapsulation's byte order.
    """
    if len(data) < 12 or not _starts_with_stamp(type_name):
        return None
    little = data[1] & 1 == 1
    sec, nanosec = struct.unpack('<iI' if little else '>iI', data[4:12])
    if nanosec >= 1_000_000_000:
        return None
    return sec * 1_000_000_000 + nanosec


def parse_remaps(remaps: Iterable[str]) -> dict[str, str]:
    """``['/a:=/b', ...]`` -> ``{'/a': '/b'}``.

    Raises:
        ValueError: on an entry that is not ``/from:=/to`` with qualified names.

    """
    out: dict[str, str] = {}
    for entry in remaps:
        if not entry:
            continue
        source, sep, target = entry.partition(':=')
        if not sep or not source.startswith('/') or not target.startswith('/'):
            raise ValueError(f'remap {entry!r} is not "/from:=/to"')
        out[source] = target
    return out


@dataclass(frozen=True)
class ReplayMessage:
    """One message to publish: output topic, type, instant [ns], log time [ns], CDR bytes."""

    topic: str
    type_name: str
    time_ns: int
    log_time_ns: int
    data: bytes


@dataclass
class Frame:
    """The messages of one sim-time instant [ns], in recorded order."""

    time_ns: int
    messages: list[ReplayMessage] = field(default_factory=list)


@dataclass
class ReplayPlan:
    """What a replay will publish.

    Attributes:
        frames: in time order.
        topics: output topic -> (type name, offered QoS profiles of the recording).
        has_clock: True when the selection includes a recorded /clock.

    """

    frames: list[Frame]
    topics: dict[str, tuple[str, list[dict]]]
    has_clock: bool
    loss: str = ''  # what a partly readable bag lost (BagReader.loss); '' when whole

    @property
    def message_count(self) -> int:
        """Messages in the plan."""
        return sum(len(f.messages) for f in self.frames)


def load_plan(path: str | os.PathLike, *, include: Iterable[str] = (),
              exclude: Iterable[str] = (), remap: dict[str, str] | None = None,
              order: str = 'stamp', stamp_tolerance_s: float = 5.0) -> ReplayPlan:
    """Read a bag into replay frames.

    Args:
        path: the bag (file or rosbag2 directory; truncated files are read up to their last
            complete chunk).
        include: topics to replay (empty: all).
        exclude: topics never replayed.
        remap: recorded topic -> published topic.
        order: ``stamp`` (frames by message stamp, see module doc) or ``log`` (log time).
        stamp_tolerance_s: a stamp further than this from the log time [s] (in sim time,
            through the recorded /clock) is not sim time (e.g. /rosout stamps are wall
            time): the log time is used instead.

    Raises:
        ValueError: an empty path, an unknown order, or a remap merging two types.
        quadftc_ros.bag.BagReadError: the path is not an MCAP bag or has no readable chunk.

    """
    if not str(path).strip():  # Path('') is '.', the current folder: never a default
        raise ValueError('no bag given (an empty path)')
    if order not in ('stamp', 'log'):
        raise ValueError(f'order must be "stamp" or "log", got {order!r}')
    include, exclude, remap = set(include), set(exclude), dict(remap or {})
    reader = BagReader(path)
    frames: dict[int, Frame] = {}
    topics: dict[str, tuple[str, list[dict]]] = {}
    has_clock = False
    selected = []
    clock_pairs: list[tuple[int, int]] = []  # (log time, /clock) [ns], selected or not
    for message in reader.messages():
        if message.topic == '/clock':
            sim = stamp_ns(message.type_name, message.data)
            if sim is not None:
                clock_pairs.append((message.log_time_ns, sim))
        if (include and message.topic not in include) or message.topic in exclude:
            continue
        out_topic = remap.get(message.topic, message.topic)
        if out_topic not in topics:
            topics[out_topic] = (message.type_name,
                                 reader.topics[message.topic].qos_profiles())
        elif topics[out_topic][0] != message.type_name:
            raise ValueError(f'{out_topic} would carry both {topics[out_topic][0]} and '
                             f'{message.type_name}')
        has_clock |= message.topic == '/clock'
        selected.append((out_topic, message))
    # Log times are the recorder's clock: sim time, or the system clock for a recorder
    # without use_sim_time (as rosbag2 records); the recorded /clock maps them onto sim time.
    to_sim = _LogToSimTime(clock_pairs)
    for out_topic, message in selected:
        log_sim = to_sim(message.log_time_ns)
        when = stamp_ns(message.type_name, message.data) if order == 'stamp' else None
        if when is None or abs(when - log_sim) > stamp_tolerance_s * 1e9:
            when = log_sim
        frames.setdefault(when, Frame(when)).messages.append(ReplayMessage(
            out_topic, message.type_name, when, message.log_time_ns, message.data))
    ordered = [frames[t] for t in sorted(frames)]
    for frame in ordered:
        # Within an instant the clock goes first, so that receivers' sim time is current.
        frame.messages.sort(key=lambda m: m.type_name != 'rosgraph_msgs/msg/Clock')
    return ReplayPlan(ordered, topics, has_clock, reader.loss)


class _LogToSimTime:
    """Log time [ns] -> sim time [ns], linear between (log time, /clock) pairs, held beyond.

    Identity without at least two pairs (a bag without /clock).
    """

    def __init__(self, pairs: list[tuple[int, int]]) -> None:
        pairs = sorted(pairs)
        self._log = [log for log, _ in pairs]
        self._sim = [sim for _, sim in pairs]

    def __call__(self, log_ns: int) -> int:
        if len(self._log) < 2:
            return log_ns
        i = bisect.bisect_right(self._log, log_ns)
        if i == 0:
            return self._sim[0]
        if i == len(self._log):
            return self._sim[-1]
        log0, log1, sim0, sim1 = self._log[i - 1], self._log[i], self._sim[i - 1], self._sim[i]
        if log1 == log0:
            return sim1
        return sim0 + round((sim1 - sim0) * (log_ns - log0) / (log1 - log0))


class Pacer:
    """Maps bag time to wall time for a replay at ``rate`` times real time.

    Args:
        rate: 1.0 = real time, N = N times faster, 0 = no pacing (as fast as possible).

    """

    def __init__(self, rate: float) -> None:
        if not rate >= 0.0:  # also rejects NaN
            raise ValueError(f'rate must be >= 0, got {rate}')
        self.rate = rate
        self._origin: tuple[int, float] | None = None

    def due(self, bag_time_ns: int, wall_now_s: float) -> float:
        """Wall time [s] at which the frame at ``bag_time_ns`` is due (the first is now)."""
        if self._origin is None:
            self._origin = (bag_time_ns, wall_now_s)
        if self.rate == 0.0:
            return wall_now_s
        bag0, wall0 = self._origin
        return wall0 + (bag_time_ns - bag0) * 1e-9 / self.rate

    def shift(self, seconds: float) -> None:
        """Delay the schedule by ``seconds`` [s, wall] (time spent waiting for a subscriber)."""
        if self._origin is not None:
            self._origin = (self._origin[0], self._origin[1] + seconds)


class ReplayScheduler:
    """Which frames to publish at a wall time: rate pacing plus waiting on a subscriber.

    Args:
        frames: from `load_plan`.
        rate: see `Pacer` (0 = as fast as possible).
        pace_inputs: topics whose frames wait for an answer (empty: no waiting).
        pace_timeout_s: longest wait for an answer [s, wall]; each expiry is counted.
        max_batch: most frames returned by one call (keeps the caller's executor responsive).

    """

    def __init__(self, frames: list[Frame], *, rate: float, pace_inputs: Iterable[str] = (),
                 pace_timeout_s: float = 1.0, max_batch: int = 200) -> None:
        if not pace_timeout_s > 0.0:
            raise ValueError(f'pace_timeout_s must be > 0, got {pace_timeout_s}')
        self.frames = frames
        self._pacer = Pacer(rate)
        self._pace_inputs = frozenset(pace_inputs)
        self._timeout = pace_timeout_s
        self._max_batch = max_batch
        self._next = 0
        self._waiting: tuple[int, float, float] | None = None  # frame time, deadline, since
        self.pace_timeouts = 0
        self.started: float | None = None

    @property
    def done(self) -> bool:
        """True once every frame has been handed out and no answer is awaited."""
        return self._next >= len(self.frames) and self._waiting is None

    def due_frames(self, now_s: float, answered_ns: int) -> list[Frame]:
        """The frames to publish now, in order.

        Args:
            now_s: wall time [s] (monotonic).
            answered_ns: the newest stamp [ns] the paced subscriber has answered.

        """
        if self.started is None:
            self.started = now_s
        if self._waiting is not None:
            frame_time, deadline, since = self._waiting
            if answered_ns < frame_time and now_s < deadline:
                return []
            self.pace_timeouts += int(answered_ns < frame_time)
            self._pacer.shift(now_s - since)  # waiting delays the rate schedule
            self._waiting = None
        batch: list[Frame] = []
        while self._next < len(self.frames) and len(batch) < self._max_batch:
            frame = self.frames[self._next]
            if self._pacer.due(frame.time_ns, now_s) > now_s:
                break
            batch.append(frame)
            self._next += 1
            if self._pace_inputs and any(m.topic in self._pace_inputs for m in frame.messages):
                self._waiting = (frame.time_ns, now_s + self._timeout, now_s)
                break
        return batch

    def report(self, now_s: float) -> dict[str, object]:
        """Frames, timeouts, bag span [s], wall time [s] and achieved speed."""
        wall = now_s - (self.started if self.started is not None else now_s)
        span = ((self.frames[-1].time_ns - self.frames[0].time_ns) * 1e-9
                if self.frames else 0.0)
        return {'frames': len(self.frames), 'pace_timeouts': self.pace_timeouts,
                'bag_seconds': round(span, 3), 'wall_seconds': round(wall, 3),
                'speed': round(span / wall, 3) if wall > 0 else None}
