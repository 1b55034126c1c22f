"""XCDR1 little-endian primitives: a growing writer, a bounds-checked reader, fixed layouts.

Offsets here are absolute offsets into the serialized bytes, encapsulation header included;
a field of size n is aligned to n relative to byte 4 (the first byte after the header), so
the padding in front of a field at absolute offset p is ``(4 - p) % n``. Padding is written
as zeros.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Sequence
from functools import lru_cache

import numpy as np

from quadftc_ros.wire.errors import MessageError

__all__ = ['ENCAPSULATION', 'HEADER_SIZE', 'CdrReader', 'CdrWriter', 'FixedLayout',
           'padding', 'encode_string', 'decode_string', 'float64_struct']

#: CDR_LE representation identifier and zero options: what rmw_fastrtps puts first.
ENCAPSULATION = b'\x00\x01\x00\x00'
#: Size of the encapsulation header [bytes]; alignment counts from here.
HEADER_SIZE = 4
_LITTLE_ENDIAN_CDR = b'\x00\x01'
_ZEROS = tuple(bytes(n) for n in range(8))
_F64 = np.dtype('<f8')

U8 = struct.Struct('<B')
U32 = struct.Struct('<I')
I32 = struct.Struct('<i')
F64 = struct.Struct('<d')
STAMP = struct.Struct('<iI')


def padding(offset: int, alignment: int) -> int:
    """Zero bytes in front of a field of ``alignment`` bytes at absolute ``offset``."""
    return (HEADER_SIZE - offset) % alignment


@lru_cache(maxsize=256)
def float64_struct(count: int) -> struct.Struct:
    """``count`` little-endian float64 values, compiled once per count."""
    return struct.Struct(f'<{count}d')


def encode_string(text: str) -> bytes:
    """A CDR string without its leading alignment: uint32 length (with the NUL), bytes, NUL."""
    raw = text.encode()
    return U32.pack(len(raw) + 1) + raw + b'\x00'


def decode_string(raw: bytes) -> str:
    """A string's payload as rclpy shows it: cut at the first NUL, UTF-8 with replacement.

    Fast-CDR keeps the bytes up to the length field, rosidl's C strings end at the first
    NUL and rclpy decodes them with ``errors='replace'``.
    """
    end = raw.find(0)
    if end >= 0:
        raw = raw[:end]
    return raw.decode('utf-8', 'replace')


class CdrWriter:
    """Appends fields to a bytearray that starts with the encapsulation header.

    Attributes:
        buffer: the bytes written so far (header included).

    """

    __slots__ = ('buffer',)

    def __init__(self) -> None:
        """Start a message: the 4-byte CDR_LE encapsulation header."""
        self.buffer = bytearray(ENCAPSULATION)

    @property
    def offset(self) -> int:
        """Absolute offset of the next byte [bytes]."""
        return len(self.buffer)

    def align(self, alignment: int) -> None:
        """Zero padding up to the next multiple of ``alignment`` (relative to byte 4)."""
        self.buffer += _ZEROS[(HEADER_SIZE - len(self.buffer)) % alignment]

    def raw(self, data: bytes) -> None:
        """Bytes as they are (no alignment)."""
        self.buffer += data

    def octet(self, value: int) -> None:
        """uint8 / byte / char / bool."""
        self.buffer += U8.pack(value)

    def uint32(self, value: int) -> None:
        """uint32, 4-aligned."""
        self.align(4)
        self.buffer += U32.pack(value)

    def int32(self, value: int) -> None:
        """int32, 4-aligned."""
        self.align(4)
        self.buffer += I32.pack(value)

    def float64(self, value: float) -> None:
        """float64, 8-aligned."""
        self.align(8)
        self.buffer += F64.pack(value)

    def stamp(self, sec: int, nanosec: int) -> None:
        """builtin_interfaces/Time (int32 sec, uint32 nanosec)."""
        self.align(4)
        self.buffer += STAMP.pack(sec, nanosec)

    def string(self, text: str) -> None:
        """string: uint32 length including the NUL, the UTF-8 bytes, NUL."""
        self.align(4)
        self.buffer += encode_string(text)

    def float64_array(self, values: Sequence[float]) -> None:
        """float64[N] (fixed size: no count); 8-aligned when not empty."""
        if len(values):
            self.align(8)
            self.buffer += float64_struct(len(values)).pack(*values)

    def float64_sequence(self, values: Sequence[float]) -> None:
        """float64[]: uint32 count, then the values 8-aligned (no padding when empty)."""
        self.uint32(len(values))
        self.float64_array(values)

    def string_sequence(self, texts: Iterable[str]) -> None:
        """string[]: uint32 count, then each string."""
        texts = list(texts)
        self.uint32(len(texts))
        for text in texts:
            self.string(text)

    def getvalue(self) -> bytes:
        """The message so far as bytes (what ``publisher.publish`` takes)."""
        return bytes(self.buffer)


class CdrReader:
    """Reads fields from serialized bytes in order; MessageError when they run out.

    Attributes:
        data: the serialized message (header included).
        pos: absolute offset of the next byte to read.

    """

    __slots__ = ('data', 'pos')

    def __init__(self, data: bytes, pos: int = HEADER_SIZE) -> None:
        """Check the encapsulation (little-endian plain CDR) and start reading at ``pos``.

        Raises:
            MessageError: on another encapsulation or fewer than 4 bytes.

        """
        if not data.startswith(_LITTLE_ENDIAN_CDR) or len(data) < HEADER_SIZE:
            raise MessageError(f'not a little-endian CDR message: {bytes(data[:4])!r}')
        self.data = data
        self.pos = pos

    def align(self, alignment: int) -> None:
        """Skip the padding in front of a field of ``alignment`` bytes."""
        self.pos += (HEADER_SIZE - self.pos) % alignment

    def need(self, size: int) -> None:
        """MessageError unless ``size`` more bytes follow the current position."""
        if self.pos + size > len(self.data):
            raise MessageError(f'message truncated: {size} bytes needed at offset {self.pos}, '
                               f'{len(self.data)} in all')

    def octet(self) -> int:
        """uint8 / byte / char / bool."""
        self.need(1)
        value = self.data[self.pos]
        self.pos += 1
        return value

    def uint32(self) -> int:
        """uint32, 4-aligned."""
        self.align(4)
        self.need(4)
        (value,) = U32.unpack_from(self.data, self.pos)
        self.pos += 4
        return value

    def int32(self) -> int:
        """int32, 4-aligned."""
        self.align(4)
        self.need(4)
        (value,) = I32.unpack_from(self.data, self.pos)
        self.pos += 4
        return value

    def float64(self) -> float:
        """float64, 8-aligned."""
        self.align(8)
        self.need(8)
        (value,) = F64.unpack_from(self.data, self.pos)
        self.pos += 8
        return value

    def stamp(self) -> tuple[int, int]:
        """builtin_interfaces/Time as (sec, nanosec)."""
        self.align(4)
        self.need(8)
        sec, nanosec = STAMP.unpack_from(self.data, self.pos)
        self.pos += 8
        return sec, nanosec

    def string_bytes(self) -> bytes:
        """A string's payload bytes (without the length, final NUL not removed)."""
        size = self.uint32()
        self.need(size)
        start = self.pos
        self.pos += size
        return self.data[start:self.pos]

    def string(self) -> str:
        """string, decoded as rclpy decodes it (decode_string)."""
        return decode_string(self.string_bytes())

    def skip_string(self) -> None:
        """Step over a string."""
        size = self.uint32()
        self.need(size)
        self.pos += size

    def float64_values(self, count: int) -> tuple[float, ...]:
        """float64[count] as Python floats; 8-aligned when not empty."""
        if not count:
            return ()
        self.align(8)
        self.need(8 * count)
        values = float64_struct(count).unpack_from(self.data, self.pos)
        self.pos += 8 * count
        return values

    def float64_array(self, count: int) -> np.ndarray:
        """float64[count] as a new (writable) numpy array."""
        if not count:
            return np.zeros(0)
        self.align(8)
        self.need(8 * count)
        values = np.frombuffer(self.data, _F64, count, self.pos).copy()
        self.pos += 8 * count
        return values

    def sequence_count(self, min_element_size: int = 1) -> int:
        """A sequence's uint32 count, MessageError if that many elements cannot follow."""
        count = self.uint32()
        self.need(count * min_element_size)
        return count

    def float64_sequence(self) -> tuple[float, ...]:
        """float64[] as Python floats."""
        return self.float64_values(self.sequence_count(8))

    def string_sequence(self) -> list[str]:
        """string[] (each string is at least its 4-byte length)."""
        return [self.string() for _ in range(self.sequence_count(4))]


class FixedLayout:
    """A message whose variable fields sit at fixed offsets in a constant template.

    Build it once with a CdrWriter that writes placeholders for the variable fields and
    records their offsets; ``pack`` copies the template and packs the values in place.

    Attributes:
        template: the whole message with zeros in the variable fields.
        fields: (absolute offset, struct.Struct) of each variable field, in order.

    """

    __slots__ = ('template', 'fields', 'size')

    def __init__(self, template: bytes, fields: Sequence[tuple[int, struct.Struct]]) -> None:
        """Keep the template and the field table."""
        self.template = bytes(template)
        self.fields = tuple(fields)
        self.size = len(self.template)

    def pack(self, *groups: Sequence[float]) -> bytes:
        """One value group per field, in field order -> the message bytes."""
        buffer = bytearray(self.template)
        for (offset, layout), values in zip(self.fields, groups, strict=True):
            layout.pack_into(buffer, offset, *values)
        return bytes(buffer)
