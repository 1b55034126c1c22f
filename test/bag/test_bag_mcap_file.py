"""The lean MCAP writer against mcap's own reader: records, indexes, statistics, summary."""

from __future__ import annotations

import io

import pytest
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader

from quadftc_ros.bag.mcap_file import MAGIC, McapFile


@pytest.mark.parametrize('compression', ['lz4', 'zstd', ''])
def test_file_reads_back_with_mcap_including_indexes_and_statistics(compression):
    out = io.BytesIO()
    writer = McapFile(out, compression=compression, chunk_size=2048)
    writer.start('ros2', 'test')
    schema = writer.add_schema('std_msgs/msg/String', 'ros2msg', b'string data\n')
    a = writer.add_channel('/a', 'cdr', schema, {'k': 'v'})
    b = writer.add_channel('/b', 'cdr', schema, {})
    for i in range(500):
        writer.add_message(a if i % 3 else b, i, 1000 + i, 5000 + i, b'x' * (i % 17))
    writer.add_metadata('rosbag2', {'serialized_metadata': 'yaml', 'ros_distro': 'jazzy'})
    writer.finish()
    data = out.getvalue()
    assert data.startswith(MAGIC) and data.endswith(MAGIC)
    if compression == 'zstd':  # mcap's reader needs the zstandard module for these chunks
        chunks = [r for r in StreamReader(io.BytesIO(data), emit_chunks=True).records
                  if isinstance(r, Chunk)]
        assert {c.compression for c in chunks} == {'zstd'}
        return
    reader = make_reader(io.BytesIO(data))
    summary = reader.get_summary()
    assert summary.statistics.message_count == 500
    assert summary.statistics.channel_message_counts == {a: 333, b: 167}
    assert (summary.statistics.message_start_time, summary.statistics.message_end_time) == (
        1000, 1499)
    assert len(summary.chunk_indexes) > 5
    assert {c.compression for c in summary.chunk_indexes} == {compression}
    assert summary.channels[a].metadata == {'k': 'v'}
    messages = list(reader.iter_messages())
    assert [m.sequence for _, _, m in messages] == list(range(500))
    assert all(m.publish_time == m.log_time + 4000 for _, _, m in messages)
    assert [len(m.data) for _, _, m in messages] == [i % 17 for i in range(500)]
    only_b = list(reader.iter_messages(topics=['/b']))  # uses the message indexes
    assert len(only_b) == 167
    assert {m.name: m.metadata for m in reader.iter_metadata()}['rosbag2']['ros_distro'] == \
        'jazzy'


def test_unknown_compression_is_refused():
    with pytest.raises(ValueError):
        McapFile(io.BytesIO(), compression='bz2')
