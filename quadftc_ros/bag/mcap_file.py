"""A minimal MCAP (v0) file writer: chunked, indexed, compressed; lean per-message path.

Written for the recorder's hot path: appending one message is a struct pack into the open
chunk and an index append, a few microseconds in Python (mcap's general-purpose Writer
costs several times that). Record layouts follow the MCAP specification
(https://mcap.dev/spec): every record is ``opcode u8, length u64, content``.

Schema and channel records are written to the data section (outside chunks) as soon as
they are registered and flushed with the next chunk, so a file cut after any complete chunk
still defines every channel its messages use.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from typing import BinaryIO

import lz4.frame

try:  # Python >= 3.14 ships zstd; the venv has the backport
    from compression import zstd as _zstd  # type: ignore[import-not-found]
except ImportError:  # pragma: no cover - depends on the interpreter
    from backports import zstd as _zstd  # type: ignore[import-not-found,no-redef]

__all__ = ['MAGIC', 'McapFile', 'McapMark']

MAGIC = b'\x89MCAP0\r\n'
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_MESSAGE_INDEX, _OP_CHUNK_INDEX = 0x06, 0x07, 0x08
_OP_STATISTICS, _OP_METADATA, _OP_METADATA_INDEX = 0x0B, 0x0C, 0x0D
_OP_SUMMARY_OFFSET, _OP_DATA_END = 0x0E, 0x0F

# Message record head: opcode, length, channel id, sequence, log time, publish time.
_MESSAGE_HEAD = struct.Struct('<BQHIQQ')
_MESSAGE_FIXED = 2 + 4 + 8 + 8
_COMPRESSORS = {'': lambda data: data, 'lz4': lz4.frame.compress,
                'zstd': lambda data: _zstd.compress(data)}


def _string(text: str) -> bytes:
    raw = text.encode('utf-8')
    return struct.pack('<I', len(raw)) + raw


def _string_map(items: dict[str, str]) -> bytes:
    body = b''.join(_string(k) + _string(v) for k, v in items.items())
    return struct.pack('<I', len(body)) + body


def _record(opcode: int, content: bytes) -> bytes:
    return struct.pack('<BQ', opcode, len(content)) + content


@dataclass(frozen=True)
class McapMark:
    """The writer's state at a point where the file ended after a complete chunk.

    `McapFile.rewind` goes back to it after a failed write, so that the summary written
    then indexes exactly the chunks that reached the file.
    """

    position: int                 # file offset after the last complete chunk [bytes]
    chunks: int                   # chunk index entries
    metadata: int                 # metadata index entries
    counts: tuple[tuple[int, int], ...]   # (channel id, messages) in those chunks
    message_count: int
    start: int | None
    end: int


class McapFile:
    """Writes one MCAP file to an open binary stream.

    Args:
        stream: a writable binary file object (positioned at 0).
        compression: ``lz4``, ``zstd`` or ``''`` (none).
        chunk_size: close a chunk once its uncompressed records exceed this [bytes].

    Not thread-safe. Call `start` first and `finish` last.

    """

    def __init__(self, stream: BinaryIO, *, compression: str = 'lz4',
                 chunk_size: int = 256 * 1024) -> None:
        if compression not in _COMPRESSORS:
            raise ValueError(f'compression {compression!r} not one of {list(_COMPRESSORS)}')
        self._out = stream
        self._compression = compression
        self._compress = _COMPRESSORS[compression]
        self._chunk_size = chunk_size
        self._position = 0
        self._schemas: list[bytes] = []      # schema record contents, id = index + 1
        self._channels: list[bytes] = []     # channel record contents, id = index + 1
        self._metadata_index: list[bytes] = []
        self._chunk_index: list[bytes] = []
        self._counts: dict[int, int] = {}
        self._message_count = 0
        self._start = None
        self._end = 0
        self._pending = bytearray()          # data-section records written before the chunk
        self._new_chunk()

    def _write(self, data: bytes) -> None:
        self._out.write(data)
        self._position += len(data)

    def _new_chunk(self) -> None:
        self.chunk = bytearray()
        self._chunk_index_entries: dict[int, list[int]] = {}
        self._chunk_start: int | None = None
        self._chunk_end = 0

    @property
    def position(self) -> int:
        """Bytes handed to the stream so far."""
        return self._position

    def mark(self) -> McapMark:
        """The state now; call it right after `close_chunk` (nothing open or pending)."""
        return McapMark(self._position, len(self._chunk_index), len(self._metadata_index),
                        tuple(self._counts.items()), self._message_count, self._start,
                        self._end)

    def rewind(self, mark: McapMark) -> None:
        """Forget everything after ``mark``: chunks, metadata, the open chunk, counts.

        The caller truncates the stream to ``mark.position`` (the bytes after it are what
        a failed write left half done). Schemas and channels stay registered: the summary
        lists them, and a channel without messages is valid MCAP.
        """
        self._position = mark.position
        del self._chunk_index[mark.chunks:]
        del self._metadata_index[mark.metadata:]
        counts = dict(mark.counts)
        self._counts = {cid: counts.get(cid, 0) for cid in self._counts}
        self._message_count = mark.message_count
        self._start, self._end = mark.start, mark.end
        self._pending = bytearray()
        self._new_chunk()

    def start(self, profile: str, library: str) -> None:
        """Magic and header record."""
        self._write(MAGIC + _record(_OP_HEADER, _string(profile) + _string(library)))

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Register a schema; returns its id (>= 1)."""
        schema_id = len(self._schemas) + 1
        content = struct.pack('<H', schema_id) + _string(name) + _string(encoding) + \
            struct.pack('<I', len(data)) + data
        self._schemas.append(content)
        self._pending += _record(_OP_SCHEMA, content)
        return schema_id

    def add_channel(self, topic: str, message_encoding: str, schema_id: int,
                    metadata: dict[str, str]) -> int:
        """Register a channel; returns its id (>= 1)."""
        channel_id = len(self._channels) + 1
        content = struct.pack('<HH', channel_id, schema_id) + _string(topic) + \
            _string(message_encoding) + _string_map(metadata)
        self._channels.append(content)
        self._counts[channel_id] = 0
        self._pending += _record(_OP_CHANNEL, content)
        return channel_id

    def add_message(self, channel_id: int, sequence: int, log_time: int, publish_time: int,
                    data: bytes) -> bool:
        """Append a message to the open chunk; True when that closed (wrote) a chunk."""
        chunk = self.chunk
        index = self._chunk_index_entries.get(channel_id)
        if index is None:
            index = self._chunk_index_entries[channel_id] = []
        index.append(log_time)
        index.append(len(chunk))
        chunk += _MESSAGE_HEAD.pack(_OP_MESSAGE, _MESSAGE_FIXED + len(data), channel_id,
                                    sequence & 0xFFFFFFFF, log_time, publish_time)
        chunk += data
        if self._chunk_start is None or log_time < self._chunk_start:
            self._chunk_start = log_time
        if log_time > self._chunk_end:
            self._chunk_end = log_time
        self._counts[channel_id] += 1
        self._message_count += 1
        if len(chunk) >= self._chunk_size:
            self.close_chunk()
            return True
        return False

    def close_chunk(self) -> None:
        """Write the open chunk (if any) with its message indexes, and pending records."""
        if self._pending:
            self._write(bytes(self._pending))
            self._pending = bytearray()
        if not self.chunk:
            return
        raw = bytes(self.chunk)
        compressed = self._compress(raw)
        start, end = self._chunk_start or 0, self._chunk_end
        content = struct.pack('<QQQI', start, end, len(raw), zlib.crc32(raw)) + \
            _string(self._compression) + struct.pack('<Q', len(compressed)) + compressed
        chunk_offset = self._position
        self._write(_record(_OP_CHUNK, content))
        chunk_length = self._position - chunk_offset
        index_offsets = []
        index_start = self._position
        for channel_id in sorted(self._chunk_index_entries):
            flat = self._chunk_index_entries[channel_id]
            pairs = sorted(zip(flat[0::2], flat[1::2], strict=True))
            body = struct.pack(f'<{2 * len(pairs)}Q', *(v for pair in pairs for v in pair))
            index_offsets.append((channel_id, self._position))
            self._write(_record(_OP_MESSAGE_INDEX, struct.pack('<HI', channel_id, len(body))
                                + body))
        offsets = b''.join(struct.pack('<HQ', c, o) for c, o in index_offsets)
        self._chunk_index.append(
            struct.pack('<QQQQ', start, end, chunk_offset, chunk_length)
            + struct.pack('<I', len(offsets)) + offsets
            + struct.pack('<Q', self._position - index_start) + _string(self._compression)
            + struct.pack('<QQ', len(compressed), len(raw)))
        if self._start is None or start < self._start:
            self._start = start
        self._end = max(self._end, end)
        self._new_chunk()

    def add_metadata(self, name: str, values: dict[str, str]) -> None:
        """A metadata record in the data section (after the open chunk), indexed."""
        self.close_chunk()
        offset = self._position
        self._write(_record(_OP_METADATA, _string(name) + _string_map(values)))
        self._metadata_index.append(struct.pack('<QQ', offset, self._position - offset)
                                    + _string(name))

    def finish(self) -> None:
        """Close the file's content: data end, summary, summary offsets, footer, magic.

        The summary holds the schemas, channels, chunk and metadata indexes and statistics.
        """
        self.close_chunk()
        self._write(_record(_OP_DATA_END, struct.pack('<I', 0)))
        summary_start = self._position
        groups: list[tuple[int, int, int]] = []

        def group(opcode: int, contents: list[bytes]) -> None:
            if contents:
                begin = self._position
                self._write(b''.join(_record(opcode, c) for c in contents))
                groups.append((opcode, begin, self._position - begin))

        group(_OP_SCHEMA, self._schemas)
        group(_OP_CHANNEL, self._channels)
        group(_OP_CHUNK_INDEX, self._chunk_index)
        group(_OP_METADATA_INDEX, self._metadata_index)
        counts = b''.join(struct.pack('<HQ', c, n) for c, n in sorted(self._counts.items()))
        group(_OP_STATISTICS, [struct.pack(
            '<QHIIIIQQ', self._message_count, len(self._schemas), len(self._channels), 0,
            len(self._metadata_index), len(self._chunk_index), self._start or 0, self._end)
            + struct.pack('<I', len(counts)) + counts])
        offsets_start = self._position
        self._write(b''.join(_record(_OP_SUMMARY_OFFSET, struct.pack('<BQQ', *g))
                             for g in groups))
        self._write(_record(_OP_FOOTER, struct.pack('<QQI', summary_start, offsets_start, 0))
                    + MAGIC)
