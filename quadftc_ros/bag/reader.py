"""Read quadftc (and any rosbag2 MCAP) bags, also truncated ones, and recover them.

`BagReader` streams the file record by record instead of trusting the summary at the end,
so the same code reads a cleanly closed bag and one whose recorder was killed (SIGKILL,
power loss): it yields every message of every complete chunk and stops at the first
incomplete record. `recover` rewrites such a file into a complete, indexed bag.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

import lz4.frame
import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader

try:  # Python >= 3.14 ships zstd; the venv has the backport
    from compression import zstd as _zstd  # type: ignore[import-not-found]
except ImportError:  # pragma: no cover - depends on the interpreter
    from backports import zstd as _zstd  # type: ignore[import-not-found,no-redef]

from quadftc_ros.bag.mcap_file import MAGIC
from quadftc_ros.bag.writer import BagSummary, BagWriter, bag_file_path, metadata_yaml

__all__ = ['BagMessage', 'BagReader', 'BagReadError', 'TopicInfo', 'copy_bag', 'recover',
           'rosbag2_directory']


class BagReadError(RuntimeError):
    """The path is not a readable MCAP bag (missing, not MCAP, no readable chunk).

    The message is one line naming the path and why (what the command-line tools print).
    """


def _check_mcap_file(path: Path) -> None:
    """Refuse a file that cannot be an MCAP bag: empty, too short, without the magic."""
    try:
        size = path.stat().st_size
        with open(path, 'rb') as handle:
            head = handle.read(len(MAGIC))
    except OSError as err:
        raise BagReadError(f'{path}: cannot read: {err.strerror or err}') from err
    if size == 0:
        raise BagReadError(f'{path} is empty (0 bytes): not an MCAP bag')
    if head != MAGIC[:len(head)]:
        kind = 'text' if all(32 <= b < 127 or b in b'\t\r\n' for b in head) else 'data'
        raise BagReadError(f'{path} is not an MCAP bag: it starts with {kind} {head[:8]!r}, '
                           'not the MCAP magic')
    if size < 2 * len(MAGIC):
        raise BagReadError(f'{path} is {size} bytes: too short for an MCAP bag')


@dataclass(frozen=True)
class TopicInfo:
    """One recorded topic.

    Attributes:
        topic: name; type_name: ``pkg/msg/Type``; definition: full ``ros2msg`` text;
        offered_qos_profiles: the YAML string from the channel metadata;
        type_hash: RIHS01 hash or ''; count: messages read so far (after a full pass:
        all readable messages).

    """

    topic: str
    type_name: str
    definition: str
    offered_qos_profiles: str
    type_hash: str
    count: int = 0

    def qos_profiles(self) -> list[dict[str, object]]:
        """The offered QoS profiles parsed from YAML (empty when absent)."""
        data = yaml.safe_load(self.offered_qos_profiles or '[]')
        return list(data or [])


@dataclass(frozen=True)
class BagMessage:
    """One message: topic, type, log/publish time [ns] and its CDR bytes."""

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


@dataclass
class _ScanState:
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    statistics: Statistics | None = None
    complete: bool = False
    error: str = ''
    chunks: int = 0
    messages: int = 0
    good_end: int = 0     # file offset after the last record read whole [bytes]
    first_data: int = 0   # file offset of the first record after the header [bytes]
    size: int = 0         # file size [bytes]
    stopped_at: int = 0   # file offset where reading stopped early [bytes]


def _decompress(chunk: Chunk) -> bytes:
    if chunk.compression == '':
        data = chunk.data
    elif chunk.compression == 'lz4':
        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == 'zstd':
        data = _zstd.decompress(chunk.data)
    else:
        raise BagReadError(f'unsupported chunk compression {chunk.compression!r}')
    if len(data) != chunk.uncompressed_size:
        raise BagReadError(f'chunk decompressed to {len(data)} B, expected '
                           f'{chunk.uncompressed_size} B')
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise BagReadError('chunk CRC mismatch')
    return data


def _chunk_records(chunk: Chunk) -> list[Schema | Channel | Message]:
    """Schema, channel and message records inside one chunk.

    The chunk is decoded all at once, so a corrupt chunk yields nothing rather than half of
    its messages.
    """
    data = _decompress(chunk)
    stream = ReadDataStream(BytesIO(data))
    records: list[Schema | Channel | Message] = []
    while stream.count < len(data):
        opcode = stream.read1()
        length = stream.read8()
        start = stream.count
        if opcode == Opcode.SCHEMA:
            records.append(Schema.read(stream))
        elif opcode == Opcode.CHANNEL:
            records.append(Channel.read(stream))
        elif opcode == Opcode.MESSAGE:
            records.append(Message.read(stream, length))
        padding = length - (stream.count - start)
        if padding > 0:
            stream.read(padding)
    return records


class BagReader:
    """Sequential reader of one MCAP bag (a ``.mcap`` file or a rosbag2 directory).

    Args:
        path: the ``.mcap`` file, or a directory holding one (``metadata.yaml`` optional).

    Raises:
        BagReadError: when the path is missing, a directory without an MCAP file, or a
            file that is not MCAP (empty, too short, no MCAP magic); `messages` raises it
            when the file has no readable chunk.

    After a full pass over `messages` (or `scan`), `topics`, `complete`, `error` and
    `metadata` describe the file: ``complete`` is False for a truncated file, ``error``
    says where reading stopped and `loss` how much was lost (one line for a warning).

    """

    def __init__(self, path: str | os.PathLike) -> None:
        path = Path(path)
        if path.is_dir():
            candidates = [bag_file_path(path)] + sorted(path.glob('*.mcap'))
            found = [p for p in candidates if p.is_file()]
            if not found:
                raise BagReadError(f'no .mcap file in {path}')
            path = found[0]
        if not path.exists():
            raise BagReadError(f'{path} does not exist')
        if not path.is_file():
            raise BagReadError(f'{path} is not a file or a bag directory')
        _check_mcap_file(path)
        self.file_path = path
        self._state = _ScanState()

    @property
    def complete(self) -> bool:
        """True when the file ended with its footer (closed cleanly)."""
        return self._state.complete

    @property
    def error(self) -> str:
        """Why reading stopped early ('' when the file was read to its footer)."""
        return self._state.error

    @property
    def metadata(self) -> dict[str, dict[str, str]]:
        """MCAP metadata records by name (``rosbag2``: serialized_metadata, ros_distro)."""
        return dict(self._state.metadata)

    @property
    def loss(self) -> str:
        """After a pass: what a partly readable file lost, as one line ('' when complete).

        E.g. ``read 15684 of ~31400 messages: file truncated after chunk 19 (1664114 of
        3328227 B unreadable)``. The total is estimated from the bytes per message of
        the part read (the lost part cannot be counted: it is gone or corrupt).
        """
        state = self._state
        if state.complete or not state.error:
            return ''
        lost = max(0, state.size - state.good_end)
        read_bytes = max(1, state.good_end - state.first_data)
        estimate = state.messages + round(state.messages * lost / read_bytes)
        if lost == 0:  # cut at a record boundary (a writer stopped by its disk, killed)
            return (f'read {state.messages} messages: the file ends after chunk '
                    f'{state.chunks} without its summary (not closed; no data lost in it)')
        # Read to the end of the file: it was cut short; stopped before: bad bytes.
        how = 'truncated' if state.stopped_at >= state.size else 'corrupt'
        return (f'read {state.messages} of ~{estimate} messages: file {how} after chunk '
                f'{state.chunks} ({lost} of {state.size} B unreadable; {state.error})')

    @property
    def chunk_count(self) -> int:
        """Complete chunks read."""
        return self._state.chunks

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topics seen so far, with the number of messages read on each."""
        out: dict[str, TopicInfo] = {}
        for cid, channel in self._state.channels.items():
            schema = self._state.schemas.get(channel.schema_id)
            out[channel.topic] = TopicInfo(
                topic=channel.topic,
                type_name=schema.name if schema else '',
                definition=schema.data.decode('utf-8') if schema else '',
                offered_qos_profiles=channel.metadata.get('offered_qos_profiles', ''),
                type_hash=channel.metadata.get('topic_type_hash', ''),
                count=self._state.counts.get(cid, 0))
        return out

    def scan(self) -> BagReader:
        """Read the whole file once (discarding messages) to fill `topics` and friends."""
        for _ in self.messages():
            pass
        return self

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Yield messages in file order (log-time order for bags written by `BagWriter`).

        Args:
            topics: only these topics (all when None).

        Stops at the first incomplete or corrupt record (see `complete`, `error`, `loss`).

        Raises:
            BagReadError: at the end, when the file held no readable chunk and no message
                (MCAP magic followed by garbage, a recorder killed before its first chunk).

        """
        wanted = set(topics) if topics is not None else None
        self._state = state = _ScanState()
        with open(self.file_path, 'rb') as handle:
            state.size = os.fstat(handle.fileno()).st_size
            reader = StreamReader(handle, emit_chunks=True)
            records = reader.records
            while True:
                try:
                    record = next(records)
                except StopIteration:
                    break
                except (McapError, EOFError, ValueError, OSError, KeyError, struct.error,
                        MemoryError, OverflowError) as err:
                    detail = f'{type(err).__name__} {err}'.strip()
                    if detail == 'EndOfFile':
                        detail = ('the file ends inside a record'
                                  if state.size > max(state.good_end, len(MAGIC)) else
                                  'the file ends without its summary and footer')
                    state.stopped_at = handle.tell()
                    state.error = f'stopped at byte {state.stopped_at}: {detail}'
                    break
                if not state.first_data:
                    state.first_data = len(MAGIC)
                if isinstance(record, Chunk):
                    try:
                        inner = _chunk_records(record)
                    except (McapError, BagReadError, RuntimeError, ValueError, struct.error,
                            EOFError) as err:
                        state.stopped_at = state.good_end
                        state.error = f'corrupt chunk: {err}'
                        break
                    state.chunks += 1
                    state.good_end = handle.tell()
                    for item in inner:
                        message = self._absorb(item, state)
                        if message is not None and (wanted is None or message.topic in wanted):
                            yield message
                    continue
                state.good_end = handle.tell()
                if isinstance(record, Metadata):
                    state.metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Statistics):
                    state.statistics = record
                elif isinstance(record, Footer):
                    state.complete = True
                message = self._absorb(record, state)
                if message is not None and (wanted is None or message.topic in wanted):
                    yield message
        if not state.complete and state.messages == 0 and state.chunks == 0:
            raise BagReadError(f'{self.file_path}: no readable chunk '
                               f'({state.error or "the file ends after its header"})')

    @staticmethod
    def _absorb(record: object, state: _ScanState) -> BagMessage | None:
        if isinstance(record, Schema):
            state.schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            state.channels.setdefault(record.id, record)
        elif isinstance(record, Message):
            channel = state.channels.get(record.channel_id)
            if channel is None:
                return None  # a message before its channel: not from a valid writer
            state.counts[record.channel_id] = state.counts.get(record.channel_id, 0) + 1
            state.messages += 1
            schema = state.schemas.get(channel.schema_id)
            return BagMessage(channel.topic, schema.name if schema else '', record.log_time,
                              record.publish_time, record.data)
        return None


def recover(src: str | os.PathLike, dst: str | os.PathLike, *,
            overwrite: bool = False) -> tuple[BagSummary, str]:
    """Rewrite a (possibly truncated) bag into a complete, indexed one.

    Every message of every complete chunk of ``src`` is copied with its topic, type, QoS
    metadata and times; the messages of the chunk that was being written when the recorder
    died are lost (at most ``chunk_size`` bytes of data).

    Args:
        src: the damaged bag (file or directory).
        dst: the new bag path (file or directory).
        overwrite: replace ``dst`` if it exists.

    Returns:
        The new bag's summary, and why reading ``src`` stopped ('' if it was complete).

    """
    return copy_bag(src, dst, overwrite=overwrite)


def copy_bag(src: str | os.PathLike, dst: str | os.PathLike, *,
             include: Iterable[str] | None = None, exclude: Iterable[str] = (),
             overwrite: bool = False) -> tuple[BagSummary, str]:
    """Copy the messages of ``src`` (its complete chunks) into a new indexed bag ``dst``.

    Topics, types, QoS metadata, log and publish times are kept. ``include`` (None: all)
    and ``exclude`` select topics. Returns the new bag's summary and why reading ``src``
    stopped ('' if it was complete).
    """
    reader = BagReader(src)
    excluded = set(exclude)
    writer = BagWriter(dst, overwrite=overwrite)
    channels: dict[str, int] = {}
    try:
        for message in reader.messages(list(include) if include else None):
            if message.topic in excluded:
                continue
            if message.topic not in channels:
                info = reader.topics[message.topic]
                channels[message.topic] = writer.add_topic(
                    message.topic, info.type_name, info.qos_profiles())
            writer.write(channels[message.topic], message.log_time_ns, message.data,
                         message.publish_time_ns)
    except BagReadError:
        writer.close()
        writer.file_path.unlink(missing_ok=True)  # no empty "copy" of a file that is no bag
        raise
    summary = writer.close()
    return summary, reader.loss or reader.error


def rosbag2_directory(mcap_file: str | os.PathLike, directory: str | os.PathLike) -> Path:
    """Make a rosbag2 directory view of a single-file bag (for readers that need one).

    The ``rosbags`` library and ``ros2 bag`` on a directory expect ``metadata.yaml`` next
    to the .mcap file. This writes ``DIR/metadata.yaml`` (counts from a full scan, so it
    is also right for a truncated file) and a symbolic link ``DIR/<name>.mcap`` to the file.

    Args:
        mcap_file: the single-file bag.
        directory: the directory to create (or refresh).

    Returns:
        The directory path.

    """
    source = Path(mcap_file).resolve()
    reader = BagReader(source)
    start, end, count = None, 0, 0
    for message in reader.messages():
        start = message.log_time_ns if start is None else min(start, message.log_time_ns)
        end = max(end, message.log_time_ns)
        count += 1
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    link = directory / source.name
    if link.is_symlink() or link.exists():
        link.unlink()
    link.symlink_to(source)
    topics = [{'name': t.topic, 'type': t.type_name, 'qos': t.qos_profiles(),
               'type_hash': t.type_hash, 'count': t.count} for t in reader.topics.values()]
    ros_distro = reader.metadata.get('rosbag2', {}).get('ros_distro', 'jazzy')
    (directory / 'metadata.yaml').write_text(metadata_yaml(
        topics, file_name=source.name, start_ns=start or 0, duration_ns=end - (start or 0),
        message_count=count, ros_distro=ros_distro, document=True), encoding='utf-8')
    return directory
