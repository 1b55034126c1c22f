"""MCAP bag writer in the rosbag2 layout (profile ``ros2``, ``ros2msg`` schemas, ``cdr``).

What a reader of a quadftc bag can rely on (the same conventions ``ros2 bag record`` uses
with its MCAP storage plugin in Jazzy):

- MCAP header profile ``ros2``; one schema per message type, named ``pkg/msg/Type``,
  encoding ``ros2msg``, data = the full concatenated definition (`msgdefs.full_definition`);
- one channel per topic, message encoding ``cdr``, channel metadata
  ``offered_qos_profiles`` (YAML list of the publishers' QoS, rosbag2 metadata version 9
  spelling) and ``topic_type_hash`` (REP-2011 RIHS01 hash);
- messages in chunks of at most ``chunk_size`` uncompressed bytes, lz4 (or zstd) compressed,
  with message and chunk indexes and a statistics record in the summary;
- a ``rosbag2`` metadata record holding ``serialized_metadata`` (the YAML of a rosbag2
  ``metadata.yaml``) and ``ros_distro``.

Two layouts: a path ending in ``.mcap`` is written as that single file; any other path is a
rosbag2 directory ``PATH/`` holding ``PATH_0.mcap`` and ``metadata.yaml`` (what the
``rosbags`` library and ``ros2 bag`` expect of a directory).

Every complete chunk is flushed to the operating system as soon as it is written, so a
writer killed with SIGKILL leaves a file whose chunks up to the last complete one are
readable (`reader.BagReader`, `reader.recover`).

A storage failure (``OSError`` from the file: ENOSPC, EROFS, EIO, EFBIG, ...) raises
`BagStorageError` once and leaves the writer stopped: the file is cut back to its last
complete chunk, a summary and footer are written if the disk takes them (else the file
stays a truncated-but-readable bag), and `failure` says why and how much was kept.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from quadftc_ros.bag.mcap_file import McapFile
from quadftc_ros.bag.msgdefs import full_definition, normalize_type_name, type_hash

__all__ = ['BagStorageError', 'BagSummary', 'BagWriter', 'BagWriterError', 'QosProfileDict',
           'StorageFailure', 'bag_file_path', 'check_writable', 'metadata_yaml', 'qos_profile',
           'qos_profiles_yaml']

#: rosbag2 metadata format version written (Jazzy writes 9).
ROSBAG2_METADATA_VERSION = 9

QosProfileDict = dict[str, object]

_COMPRESSION = {'lz4': 'lz4', 'zstd': 'zstd', 'none': ''}


class BagWriterError(RuntimeError):
    """The bag cannot be written as asked (bad path, unknown topic, closed writer)."""


@dataclass(frozen=True)
class StorageFailure:
    """Why a bag stopped being written, and what it holds.

    Attributes:
        reason: one line, e.g. ``/x/run.mcap: no space left on device (ENOSPC)``.
        errno_name: ``ENOSPC``, ``EIO``, ... ('' when the error carried no errno).
        messages_kept: messages in the chunks that reached the file (readable).
        bytes_kept: size of the file once cut back to its last complete chunk [bytes]
            (without the summary, when one could be added).
        closed_cleanly: True when summary, index and footer were written after the cut
            (the bag is complete and indexed); False: readable up to its last chunk only.
        messages_lost: messages accepted by the writer but not in the file (the chunk
            being written when the error came).

    """

    reason: str
    errno_name: str
    messages_kept: int
    bytes_kept: int
    closed_cleanly: bool
    messages_lost: int

    def as_dict(self) -> dict[str, object]:
        """JSON-friendly form."""
        return {'reason': self.reason, 'errno': self.errno_name,
                'messages_kept': self.messages_kept, 'bytes_kept': self.bytes_kept,
                'closed_cleanly': self.closed_cleanly, 'messages_lost': self.messages_lost}


class BagStorageError(BagWriterError):
    """The file system refused a write (disk full, read-only, I/O error, size limit).

    Raised once, by the call that met the error; the writer is stopped afterwards (further
    writes raise it again) and ``failure`` describes the outcome.
    """

    def __init__(self, failure: StorageFailure) -> None:
        super().__init__(failure.reason)
        self.failure = failure


def describe_os_error(err: OSError, path: os.PathLike | str) -> tuple[str, str]:
    """(one-line reason, errno name) for an OSError met writing ``path``.

    E.g. ``('/x/run.mcap: no space left on device (ENOSPC)', 'ENOSPC')``.
    """
    name = errno.errorcode.get(err.errno, '') if err.errno is not None else ''
    text = (err.strerror or str(err) or type(err).__name__).lower()
    return (f'{path}: {text} ({name})' if name else f'{path}: {text}'), name


#: The system calls the sink uses (module names, so that a core test can make them fail
#: the way a full or dying disk does).
_os_write = os.write
_os_fsync = os.fsync


class _FileSink:
    """A write buffer over a raw file descriptor that can be dropped after a failed flush.

    Python's buffered writer keeps the bytes of a failed flush and tries them again on
    every later write and on close(), so a full disk would fail each call and the close.
    This one appends to memory and hands the bytes to ``os.write`` on `flush`; after an
    error the writer discards the rest, cuts the file back to its last complete chunk and
    closes it.
    """

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self._buffer = bytearray()

    def write(self, data: bytes) -> int:
        self._buffer += data
        return len(data)

    def flush(self) -> None:
        data, done = bytes(self._buffer), 0
        self._buffer.clear()
        try:
            while done < len(data):
                done += _os_write(self.fd, data[done:])  # a short write: the rest again
        except BaseException:
            self._buffer[:0] = data[done:]  # what did not reach the file
            raise

    def discard(self) -> None:
        self._buffer.clear()


def _duration(ns: int) -> dict[str, int]:
    return {'sec': int(ns // 1_000_000_000), 'nsec': int(ns % 1_000_000_000)}


def qos_profile(*, history: str = 'keep_last', depth: int = 10, reliability: str = 'reliable',
                durability: str = 'volatile', liveliness: str = 'automatic',
                deadline_ns: int = 0, lifespan_ns: int = 0, liveliness_lease_ns: int = 0,
                avoid_ros_namespace_conventions: bool = False) -> QosProfileDict:
    """One QoS profile in rosbag2's version-9 metadata spelling (lower-case policy names).

    Durations are in nanoseconds; 0 means the RMW default (infinite for deadline, lifespan
    and lease duration).
    """
    for name, value, allowed in (
            ('history', history, ('keep_last', 'keep_all', 'system_default', 'unknown')),
            ('reliability', reliability,
             ('reliable', 'best_effort', 'system_default', 'best_available', 'unknown')),
            ('durability', durability,
             ('volatile', 'transient_local', 'system_default', 'best_available', 'unknown')),
            ('liveliness', liveliness,
             ('automatic', 'manual_by_topic', 'system_default', 'best_available', 'unknown'))):
        if value not in allowed:
            raise ValueError(f'QoS {name} {value!r} not one of {allowed}')
    if depth < 0:
        raise ValueError(f'QoS depth must be >= 0, got {depth}')
    return {
        'history': history, 'depth': int(depth), 'reliability': reliability,
        'durability': durability, 'deadline': _duration(deadline_ns),
        'lifespan': _duration(lifespan_ns), 'liveliness': liveliness,
        'liveliness_lease_duration': _duration(liveliness_lease_ns),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }


def qos_profiles_yaml(profiles: list[QosProfileDict]) -> str:
    """The ``offered_qos_profiles`` channel-metadata string (a YAML list, as rosbag2 writes)."""
    return yaml.safe_dump(list(profiles), default_flow_style=False, sort_keys=False).strip()


def bag_file_path(path: str | os.PathLike) -> Path:
    """The .mcap file that a bag path names (itself, or ``DIR/DIR_0.mcap`` for a directory)."""
    path = Path(path)
    if path.suffix == '.mcap':
        return path
    return path / f'{path.name}_0.mcap'


def check_writable(path: str | os.PathLike) -> None:
    """Refuse, before a run, a bag path whose folder cannot take the file.

    Creates the folder if needed and writes (then removes) one 4 KiB probe file in it: a
    read-only file system, a folder without write permission or a disk already full are
    found here, with one line, rather than by the recorder mid-run.

    Raises:
        BagWriterError: one line, e.g. ``cannot write /x: read-only file system (EROFS)``.

    """
    path = Path(path)
    if path.suffix == '.mcap' and path.is_dir():
        raise BagWriterError(f'cannot write {path}: it is a directory')
    folder = bag_file_path(path).parent
    for above in (folder, *folder.parents):
        if above.exists():
            if not above.is_dir():
                raise BagWriterError(f'cannot write {path}: {above} is not a directory')
            break
    probe = None
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=folder, prefix='.quadftc-write-test-')
        try:
            os.write(fd, bytes(4096))
        finally:
            os.close(fd)
    except OSError as err:
        raise BagWriterError(f'cannot write {describe_os_error(err, folder)[0]}') from err
    finally:
        if probe is not None:
            with contextlib.suppress(OSError):
                os.unlink(probe)


@dataclass
class _Topic:
    topic: str
    type_name: str
    channel_id: int
    qos: list[QosProfileDict]
    type_hash: str
    count: int = 0


@dataclass
class BagSummary:
    """What a closed bag holds.

    Attributes:
        path: the bag path given to the writer; file: the .mcap file written.
        message_count: messages written; counts: per topic.
        start_ns, end_ns: first and last log time [ns, sim time].
        chunk_count: chunks written (approximate until closed).
        bytes_written: size of the .mcap file [bytes].

    """

    path: Path
    file: Path
    message_count: int
    counts: dict[str, int]
    start_ns: int
    end_ns: int
    bytes_written: int
    closed: bool
    topics: dict[str, str] = field(default_factory=dict)

    def as_dict(self) -> dict[str, object]:
        """JSON-friendly form."""
        return {'path': str(self.path), 'file': str(self.file),
                'message_count': self.message_count, 'counts': dict(self.counts),
                'start_ns': self.start_ns, 'end_ns': self.end_ns,
                'bytes_written': self.bytes_written, 'closed': self.closed,
                'topics': dict(self.topics)}


def metadata_yaml(topics: list[dict[str, object]], *, file_name: str, start_ns: int,
                  duration_ns: int, message_count: int, ros_distro: str,
                  document: bool) -> str:
    """rosbag2 bag metadata (version 9) as YAML.

    Args:
        topics: ``{'name', 'type', 'qos', 'type_hash', 'count'}`` per topic.
        file_name: the .mcap file's name (relative to the bag directory).
        start_ns: first log time [ns].
        duration_ns: last minus first log time [ns].
        message_count: messages in the bag.
        ros_distro: e.g. ``jazzy``.
        document: True for a ``metadata.yaml`` file (top-level key
            ``rosbag2_bagfile_information``), False for the MCAP metadata record.

    """
    info = {
        'version': ROSBAG2_METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': int(duration_ns)},
        'starting_time': {'nanoseconds_since_epoch': int(start_ns)},
        'message_count': int(message_count),
        'topics_with_message_count': [
            {'topic_metadata': {'name': t['name'], 'type': t['type'],
                                'serialization_format': 'cdr',
                                'offered_qos_profiles': t['qos'],
                                'type_description_hash': t['type_hash']},
             'message_count': int(t['count'])} for t in topics],
        # Chunk compression is MCAP-internal: rosbag2's own file/message compression is off.
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{'path': file_name,
                   'starting_time': {'nanoseconds_since_epoch': int(start_ns)},
                   'duration': {'nanoseconds': int(duration_ns)},
                   'message_count': int(message_count)}],
        'custom_data': {'writer': 'quadftc_ros'},
        'ros_distro': ros_distro,
    }
    data = {'rosbag2_bagfile_information': info} if document else info
    return yaml.safe_dump(data, default_flow_style=False, sort_keys=False)


class BagWriter:
    """Writes serialized CDR messages to an MCAP bag in the rosbag2 layout.

    Not thread-safe: call it from one thread (the recorder's executor thread).

    Args:
        path: ``*.mcap`` for a single file, anything else for a rosbag2 directory.
        compression: ``lz4`` (default: fast, installed), ``zstd`` or ``none``.
        chunk_size: uncompressed bytes after which a chunk is closed and flushed [bytes];
            it bounds what a SIGKILL can lose.
        overwrite: replace an existing bag instead of refusing.
        ros_distro: written to the ``rosbag2`` metadata record.

    Raises:
        BagWriterError: when the path exists (and not ``overwrite``) or is not writable.

    """

    def __init__(self, path: str | os.PathLike, *, compression: str = 'lz4',
                 chunk_size: int = 256 * 1024, overwrite: bool = False,
                 ros_distro: str = 'jazzy') -> None:
        if compression not in _COMPRESSION:
            raise BagWriterError(f'compression {compression!r} not one of {list(_COMPRESSION)}')
        if chunk_size < 1024:
            raise BagWriterError(f'chunk_size {chunk_size} B is below 1024 B')
        self.path = Path(path)
        self.file_path = bag_file_path(self.path)
        self._directory = self.path.suffix != '.mcap'
        if self.path.exists() and not overwrite:
            raise BagWriterError(f'{self.path} exists (pass overwrite=True to replace it)')
        try:
            self.file_path.parent.mkdir(parents=True, exist_ok=True)
            if self._directory:
                (self.path / 'metadata.yaml').unlink(missing_ok=True)
            fd = os.open(self.file_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        except OSError as err:
            raise BagWriterError(f'cannot write {describe_os_error(err, self.file_path)[0]}'
                                 ) from err
        self._file = _FileSink(fd)
        self._ros_distro = ros_distro
        self._writer = McapFile(self._file, compression=_COMPRESSION[compression],
                                chunk_size=chunk_size)
        self._writer.start(profile='ros2', library='quadftc_ros bag writer')
        try:
            # The header goes to the file at once: a full or read-only disk is refused
            # here, before the run, rather than at the first chunk.
            self._file.flush()
        except OSError as err:
            os.close(fd)
            reason, _ = describe_os_error(err, self.file_path)
            raise BagWriterError(f'cannot write {reason}') from err
        self._mark = self._writer.mark()
        self._kept = 0             # messages in chunks that reached the file
        self._kept_counts: dict[str, int] = {}
        self._failure: StorageFailure | None = None
        self._salvaging = False    # in _fail: writing the end of the kept chunks
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._by_channel: dict[int, _Topic] = {}
        self._count = 0
        self._start_ns: int | None = None
        self._end_ns = 0
        self._closed = False

    @property
    def closed(self) -> bool:
        """True once `close` has run."""
        return self._closed

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._count

    @property
    def failure(self) -> StorageFailure | None:
        """Why writing stopped (disk full, I/O error, ...); None while all is well."""
        return self._failure

    def add_topic(self, topic: str, type_name: str,
                  offered_qos: list[QosProfileDict] | None = None) -> int:
        """Register a topic (once) and return its channel id.

        Args:
            topic: fully qualified topic name (``/sim/imu``).
            type_name: ``pkg/msg/Type``.
            offered_qos: the publishers' QoS profiles (see `qos_profile`).

        Raises:
            BagWriterError: closed writer, a topic re-registered with another type, or a
                type whose definition is not installed.

        """
        self._check_open()
        if not topic.startswith('/'):
            raise BagWriterError(f'topic {topic!r} is not fully qualified')
        try:
            type_name = normalize_type_name(type_name)
            definition = full_definition(type_name)
        except LookupError as err:
            raise BagWriterError(str(err)) from err
        if topic in self._topics:
            known = self._topics[topic]
            if known.type_name != type_name:
                raise BagWriterError(f'{topic} already recorded as {known.type_name}, '
                                     f'not {type_name}')
            return known.channel_id
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.add_schema(
                type_name, 'ros2msg', definition.encode('utf-8'))
        qos = list(offered_qos or [])
        digest = type_hash(type_name)
        channel_id = self._writer.add_channel(
            topic, 'cdr', self._schemas[type_name],
            {'offered_qos_profiles': qos_profiles_yaml(qos), 'topic_type_hash': digest})
        entry = _Topic(topic, type_name, channel_id, qos, digest)
        self._topics[topic] = entry
        self._by_channel[channel_id] = entry
        return channel_id

    def write(self, channel_id: int, log_time_ns: int, data: bytes,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message.

        Args:
            channel_id: from `add_topic`.
            log_time_ns: receive time [ns, sim time when the recorder uses sim time].
            data: the CDR bytes exactly as received.
            publish_time_ns: send time [ns]; defaults to ``log_time_ns``.

        Raises:
            BagWriterError: closed writer, unknown channel, negative time or non-bytes data.

        """
        self._check_open()
        entry = self._by_channel.get(channel_id)
        if entry is None:
            raise BagWriterError(f'unknown channel id {channel_id}')
        if log_time_ns < 0:
            raise BagWriterError(f'negative log time {log_time_ns} ns')
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise BagWriterError(f'data must be bytes, got {type(data).__name__}')
        log_time_ns = int(log_time_ns)
        wrote_chunk = self._writer.add_message(
            channel_id, entry.count, log_time_ns,
            log_time_ns if publish_time_ns is None else int(publish_time_ns), data)
        entry.count += 1
        self._count += 1
        if self._start_ns is None or log_time_ns < self._start_ns:
            self._start_ns = log_time_ns
        if log_time_ns > self._end_ns:
            self._end_ns = log_time_ns
        if wrote_chunk:
            # Push the complete chunk to the OS at once: a SIGKILL then cannot leave it in
            # our user-space buffer.
            self._flush_chunk()

    def _flush_chunk(self) -> None:
        """Hand the buffered chunk to the file; on an OSError stop (BagStorageError)."""
        try:
            self._file.flush()
        except OSError as err:
            raise BagStorageError(self._fail(err)) from err
        self._mark = self._writer.mark()
        self._kept = self._count
        self._kept_counts = {t.topic: t.count for t in self._topics.values()}

    def _fail(self, err: OSError) -> StorageFailure:
        """Stop after a storage error: cut to the last complete chunk, try to close.

        The bytes after the last complete chunk are a half-written record: they are cut
        (which also gives a full disk back the space they took) and the summary, index and
        footer of the chunks before are written if the file system takes them. If it does
        not, the file is cut again and stays a truncated bag, readable to its last chunk.
        """
        reason, name = describe_os_error(err, self.file_path)
        fd, mark = self._file.fd, self._mark
        self._file.discard()
        self._writer.rewind(mark)
        self._salvaging, clean = True, False
        try:
            os.ftruncate(fd, mark.position)
            os.lseek(fd, mark.position, os.SEEK_SET)
            self._write_end(fsync=True)
            clean = True
        except OSError:
            self._file.discard()
            try:
                os.ftruncate(fd, mark.position)
            except OSError:
                pass  # a dying disk: what reached it before stays readable
        try:
            os.close(fd)
        except OSError:
            pass
        self._failure = StorageFailure(reason, name, self._kept, mark.position, clean,
                                       self._count - self._kept)
        self._closed = True
        return self._failure

    def _write_end(self, *, fsync: bool) -> None:
        """The rosbag2 metadata record, the summary and the footer, flushed (and synced).

        Counts are those of the file's chunks: after a failure, the kept ones.
        """
        self._writer.add_metadata('rosbag2', {
            'serialized_metadata': metadata_yaml(self._topic_table(), document=False,
                                                 **self._common()),
            'ros_distro': self._ros_distro})
        self._writer.finish()
        self._file.flush()
        if fsync:
            _os_fsync(self._file.fd)

    def _counts(self) -> dict[str, int]:
        """Messages per topic in the file (after a failure: in its complete chunks)."""
        if not self._cut_back:
            return {t.topic: t.count for t in self._topics.values()}
        return {t.topic: self._kept_counts.get(t.topic, 0) for t in self._topics.values()}

    @property
    def _cut_back(self) -> bool:
        # Failed (or closing after a failure): the file holds the kept chunks only.
        return self._failure is not None or self._salvaging

    def _common(self) -> dict[str, object]:
        if not self._cut_back:
            start, end, count = self._start_ns or 0, self._end_ns, self._count
        else:  # the chunks that reached the file
            start, end, count = self._mark.start or 0, self._mark.end, self._kept
        return dict(file_name=self.file_path.name, start_ns=start,
                    duration_ns=max(0, end - start), message_count=count,
                    ros_distro=self._ros_distro)

    def summary(self) -> BagSummary:
        """Counts so far (or final, once closed; after a failure: what the file holds)."""
        try:
            size = self.file_path.stat().st_size
        except OSError:
            size = 0
        common = self._common()
        return BagSummary(
            path=self.path, file=self.file_path, message_count=int(common['message_count']),
            counts=self._counts(), start_ns=int(common['start_ns']),
            end_ns=int(common['start_ns']) + int(common['duration_ns']), bytes_written=size,
            closed=self._closed, topics={t.topic: t.type_name for t in self._topics.values()})

    def _topic_table(self) -> list[dict[str, object]]:
        counts = self._counts()
        return [{'name': t.topic, 'type': t.type_name, 'qos': t.qos, 'type_hash': t.type_hash,
                 'count': counts[t.topic]} for t in self._topics.values()]

    def close(self) -> BagSummary:
        """Write the ``rosbag2`` metadata record, the summary and index, and close the file.

        Idempotent: later calls return the same summary (also after a storage failure).

        Raises:
            BagStorageError: the file system refused the closing writes; the bag is then
                cut back to its last complete chunk (see `failure`).

        """
        if self._closed:
            return self.summary()
        self._writer.close_chunk()
        try:
            self._file.flush()  # the last chunk first: it is kept even if the end fails
            self._mark, self._kept = self._writer.mark(), self._count
            self._kept_counts = {t.topic: t.count for t in self._topics.values()}
            self._write_end(fsync=True)
        except OSError as err:
            raise BagStorageError(self._fail(err)) from err
        os.close(self._file.fd)
        self._closed = True
        if self._directory:
            tmp = self.path / 'metadata.yaml.tmp'
            tmp.write_text(metadata_yaml(self._topic_table(), document=True, **self._common()),
                           encoding='utf-8')
            tmp.replace(self.path / 'metadata.yaml')
        return self.summary()

    def _check_open(self) -> None:
        if self._failure is not None:
            raise BagStorageError(self._failure)
        if self._closed:
            raise BagWriterError(f'{self.path} is closed')

    def __enter__(self) -> BagWriter:
        """Context manager: closes on exit."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close the bag (also on errors, so what was written stays readable)."""
        self.close()

