"""Read recorded topics back for assertions (with mcap_ros2, independent of our reader)."""

from __future__ import annotations

from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

__all__ = ['read_topics', 'diagnostic_values', 'stamp_s']


def read_topics(bag: Path, topics: list[str]) -> dict[str, list]:
    """{topic: [decoded message, ...]} in log-time order."""
    out: dict[str, list] = {topic: [] for topic in topics}
    with open(bag, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, _, decoded in reader.iter_decoded_messages(topics=topics):
            out[channel.topic].append(decoded)
    return out


def read_raw(bag: Path, topic: str) -> list[bytes]:
    """The serialized CDR payloads of one topic, in log-time order."""
    with open(bag, 'rb') as stream:
        reader = make_reader(stream)
        return [message.data for _, _, message in reader.iter_messages(topics=[topic])]


def stamp_s(header) -> float:
    """header.stamp -> seconds."""
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def diagnostic_values(status) -> dict[str, str]:
    """A DiagnosticStatus's key/value pairs as a dict."""
    return {kv.key: kv.value for kv in status.values}
