"""Bag writer and recording on a failing disk: ENOSPC, EIO, EROFS stop the bag, never the caller.

The disk is modelled by replacing the writer's ``os.write`` / ``os.fsync`` (module names
``bag.writer._os_write`` / ``_os_fsync``) with ones that fail like a real file system: a
full disk takes a short write, then raises ENOSPC; a dying disk raises EIO from then on.
The file itself is real (tmp_path), and `/dev/full` gives a real kernel ENOSPC.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_typestore

from quadftc_ros.bag import BagReader, BagWriter, BagWriterError
from quadftc_ros.bag import writer as writer_module
from quadftc_ros.bag.recording import Recording
from quadftc_ros.bag.writer import BagStorageError

STEP_NS = 10_000_000
CHUNK = 4096
STORE = get_typestore(Stores.ROS2_JAZZY)


def _payload(rng: np.random.Generator, k: int) -> bytes:
    # Random text: compresses a little, so chunks have a realistic, varying size.
    text = ''.join(rng.choice(list('abcdefgh0123'), size=200)) + f' {k}'
    msg = STORE.types['std_msgs/msg/String'](data=text)
    return bytes(STORE.serialize_cdr(msg, 'std_msgs/msg/String'))


class Disk:
    """A file system for the bag's descriptor: ``capacity`` bytes, then ``error``.

    ``sticky``: once failed, every later write fails too (a dying disk), whatever the size.
    """

    def __init__(self, capacity: int, error: int = errno.ENOSPC, sticky: bool = False,
                 fail_fsync: bool = False) -> None:
        self.capacity, self.error, self.sticky, self.fail_fsync = (capacity, error, sticky,
                                                                    fail_fsync)
        self.failed = 0
        self.fsyncs = 0

    def write(self, fd: int, data) -> int:
        room = self.capacity - os.lseek(fd, 0, os.SEEK_CUR)
        if room <= 0 or (self.sticky and self.failed):
            self.failed += 1
            raise OSError(self.error, os.strerror(self.error))
        return os.write(fd, bytes(data[:room]))  # a short write when the disk fills

    def fsync(self, fd: int) -> None:
        self.fsyncs += 1
        if self.fail_fsync:
            self.failed += 1
            raise OSError(errno.EIO, os.strerror(errno.EIO))
        os.fsync(fd)


@pytest.fixture
def disk(monkeypatch):
    """Install a Disk (set its fields in the test); unlimited until told otherwise."""
    model = Disk(capacity=1 << 40)
    monkeypatch.setattr(writer_module, '_os_write', model.write)
    monkeypatch.setattr(writer_module, '_os_fsync', model.fsync)
    return model


def _fill(writer: BagWriter, channel: int, rng: np.random.Generator, limit: int = 5000):
    """Write until the writer raises BagStorageError; returns (messages accepted, error)."""
    for k in range(limit):
        try:
            writer.write(channel, k * STEP_NS, _payload(rng, k))
        except BagStorageError as err:
            return k, err
    raise AssertionError('the disk never filled')


def _read_back(path: Path) -> tuple[int, BagReader]:
    reader = BagReader(path)
    return sum(1 for _ in reader.messages()), reader


def test_disk_full_mid_recording_keeps_the_complete_chunks_and_closes_the_bag(tmp_path, disk):
    path = tmp_path / 'run.mcap'
    writer = BagWriter(path, chunk_size=CHUNK)
    channel = writer.add_topic('/t', 'std_msgs/msg/String')
    # ~40 kB: several chunks fit, the one being written when the disk fills does not, and
    # cutting it off frees more than the summary needs.
    disk.capacity = 40_000
    accepted, err = _fill(writer, channel, np.random.default_rng(3))
    failure = err.failure
    assert failure.errno_name == 'ENOSPC'
    assert 'no space left on device (ENOSPC)' in str(err) and str(path) in str(err)
    assert failure.closed_cleanly
    assert 0 < failure.messages_kept < accepted + 1
    assert failure.messages_kept + failure.messages_lost == accepted + 1
    count, reader = _read_back(path)
    assert count == failure.messages_kept
    assert reader.complete  # summary, index and footer written after the cut
    with open(path, 'rb') as handle:  # an indexed reader (needs the summary) agrees
        summary = make_reader(handle).get_summary()
    assert summary.statistics.message_count == failure.messages_kept
    assert failure.bytes_kept <= path.stat().st_size <= disk.capacity
    assert writer.closed and writer.summary().message_count == failure.messages_kept


def test_a_dying_disk_eio_leaves_the_bag_readable_to_its_last_complete_chunk(tmp_path, disk):
    path = tmp_path / 'run.mcap'
    writer = BagWriter(path, chunk_size=CHUNK)
    channel = writer.add_topic('/t', 'std_msgs/msg/String')
    disk.capacity, disk.error, disk.sticky = 30_000, errno.EIO, True
    _, err = _fill(writer, channel, np.random.default_rng(4))
    failure = err.failure
    assert failure.errno_name == 'EIO' and 'input/output error (EIO)' in failure.reason
    assert not failure.closed_cleanly  # nothing could be written after the error
    assert path.stat().st_size == failure.bytes_kept  # cut back to the last chunk
    count, reader = _read_back(path)
    assert count == failure.messages_kept > 0
    assert not reader.complete
    assert reader.loss == (f'read {count} messages: the file ends after chunk '
                           f'{reader.chunk_count} without its summary (not closed; no data '
                           'lost in it)')


def test_after_a_storage_error_the_writer_raises_the_same_error_and_changes_nothing(
        tmp_path, disk):
    path = tmp_path / 'run.mcap'
    writer = BagWriter(path, chunk_size=CHUNK)
    channel = writer.add_topic('/t', 'std_msgs/msg/String')
    disk.capacity, disk.error = 20_000, errno.EROFS  # remounted read-only after errors
    _, err = _fill(writer, channel, np.random.default_rng(5))
    size = path.stat().st_size
    with pytest.raises(BagStorageError, match='read-only file system'):
        writer.write(channel, 0, b'x')
    with pytest.raises(BagStorageError):
        writer.add_topic('/u', 'std_msgs/msg/String')
    assert writer.close().message_count == err.failure.messages_kept  # idempotent, no raise
    assert path.stat().st_size == size


def test_fsync_eio_at_close_raises_once_and_keeps_every_flushed_message(tmp_path, disk):
    path = tmp_path / 'run.mcap'
    writer = BagWriter(path, chunk_size=CHUNK)
    channel = writer.add_topic('/t', 'std_msgs/msg/String')
    rng = np.random.default_rng(6)
    for k in range(300):
        writer.write(channel, k * STEP_NS, _payload(rng, k))
    disk.fail_fsync = True
    with pytest.raises(BagStorageError, match='EIO') as caught:
        writer.close()
    failure = caught.value.failure
    assert failure.messages_kept == 300 and failure.messages_lost == 0
    count, _ = _read_back(path)
    assert count == 300


def test_recording_stops_once_on_a_full_disk_and_reports_what_was_kept(tmp_path, disk):
    summary_file = tmp_path / 'summary.json'
    calls = []
    recording = Recording(BagWriter(tmp_path / 'run.mcap', chunk_size=CHUNK), summary_file,
                          on_failure=calls.append)
    recording.add_topic('/t', 'std_msgs/msg/String', [])
    disk.capacity = 30_000
    rng = np.random.default_rng(7)
    results = [recording.on_message('/t', k * STEP_NS, _payload(rng, k)) for k in range(2000)]
    assert len(calls) == 1  # reported once, however many messages follow
    failure = recording.failure
    assert failure is calls[0] and failure.errno_name == 'ENOSPC'
    stopped = results.index(False)
    assert not any(results[stopped:])  # nothing written after the stop
    assert recording.failed_at_ns == stopped * STEP_NS
    report = recording.close()  # does not raise
    assert report['complete'] is False
    assert report['recording_error']['messages_kept'] == failure.messages_kept
    assert report['message_count'] == failure.messages_kept
    assert report['received'] == 2000
    assert report['dropped'] == 2000 - failure.messages_kept
    assert summary_file.exists()
    count, _ = _read_back(tmp_path / 'run.mcap')
    assert count == failure.messages_kept


def test_a_healthy_recording_reports_complete_without_error(tmp_path):
    recording = Recording(BagWriter(tmp_path / 'run.mcap', chunk_size=CHUNK))
    recording.add_topic('/t', 'std_msgs/msg/String', [])
    rng = np.random.default_rng(8)
    assert all(recording.on_message('/t', k * STEP_NS, _payload(rng, k)) for k in range(50))
    report = recording.close()
    assert report['complete'] is True and report['recording_error'] is None


def test_a_full_disk_at_start_is_refused_with_one_line(tmp_path, disk):
    disk.capacity = 0
    with pytest.raises(BagWriterError) as caught:
        BagWriter(tmp_path / 'run.mcap')
    text = str(caught.value)
    assert '\n' not in text and 'cannot write' in text and 'ENOSPC' in text


@pytest.mark.skipif(not os.path.exists('/dev/full'), reason='needs /dev/full')
def test_dev_full_gives_a_real_enospc_refused_at_start(tmp_path):
    link = tmp_path / 'full.mcap'
    link.symlink_to('/dev/full')
    with pytest.raises(BagWriterError, match=r'no space left on device \(ENOSPC\)'):
        BagWriter(link, overwrite=True)


def test_a_folder_that_cannot_hold_files_is_refused_at_start(tmp_path):
    blocker = tmp_path / 'not_a_dir'
    blocker.write_text('x')
    with pytest.raises(BagWriterError, match='cannot write'):
        BagWriter(blocker / 'run.mcap')


def test_summary_mid_recording_counts_every_message_so_far(tmp_path):
    writer = BagWriter(tmp_path / 'run.mcap', chunk_size=CHUNK)
    channel = writer.add_topic('/t', 'std_msgs/msg/String')
    rng = np.random.default_rng(9)
    for k in range(10):  # all still in the open chunk
        writer.write(channel, k * STEP_NS, _payload(rng, k))
    summary = writer.summary()
    assert summary.message_count == 10 and summary.counts == {'/t': 10}
    assert summary.end_ns == 9 * STEP_NS
    assert writer.close().message_count == 10
