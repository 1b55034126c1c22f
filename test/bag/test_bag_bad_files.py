"""Files that are not bags are errors (one line, exit 2); a partly readable bag warns.

Reader-level and in-process command tests (`quadftc analyze`, the bag tool); the same
commands as subprocesses, and the replay node, are in test/integration/test_bad_bag_files.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from quadftc_ros.analysis import main as analyze
from quadftc_ros.bag import BagReader, BagReadError, BagWriter
from quadftc_ros.bag.__main__ import main as bag_tool
from quadftc_ros.bag.mcap_file import MAGIC
from quadftc_ros.bag.replay import load_plan

STORE = get_typestore(Stores.ROS2_JAZZY)
STEP_NS = 10_000_000

#: name -> (file bytes or None for "make a directory"/"missing", words the error must hold)
BAD_FILES = {
    'empty': (b'', 'is empty'),
    'text': (b'time,x,y\n0.0,1.0,2.0\n' * 20, 'not an MCAP bag'),
    'ten_bytes': (b'0123456789', 'not an MCAP bag'),
    'magic_and_ten_bytes': (MAGIC + b'\x01\x02', 'too short'),
    'magic_and_garbage': (MAGIC + np.random.default_rng(1).bytes(500), 'no readable chunk'),
    'header_only': (None, 'no readable chunk'),  # a recorder killed before its first chunk
    'directory': (None, 'no .mcap file'),
    'missing': (None, 'does not exist'),
}


def _string(k: int) -> bytes:
    msg = STORE.types['std_msgs/msg/String'](data=f'message {k} ' + 'x' * 100)
    return bytes(STORE.serialize_cdr(msg, 'std_msgs/msg/String'))


def _good_bag(path: Path, count: int = 2000, chunk: int = 4096) -> Path:
    with BagWriter(path, chunk_size=chunk) as writer:
        channel = writer.add_topic('/t', 'std_msgs/msg/String')
        for k in range(count):
            writer.write(channel, k * STEP_NS, _string(k))
    return path


def make_bad(tmp_path: Path, name: str) -> Path:
    """The bad input ``name`` of BAD_FILES under tmp_path."""
    path = tmp_path / f'{name}.mcap'
    data, _ = BAD_FILES[name]
    if name == 'directory':
        path = tmp_path / 'not_a_bag_dir'
        path.mkdir()
        (path / 'notes.txt').write_text('no bag here')
    elif name == 'header_only':
        good = _good_bag(tmp_path / 'good.mcap').read_bytes()
        path.write_bytes(good[:40])  # magic + header record, no chunk
    elif data is not None:
        path.write_bytes(data)
    return path


@pytest.mark.parametrize('name', list(BAD_FILES))
def test_reader_refuses_a_file_that_is_no_bag_with_a_one_line_reason(tmp_path, name):
    path = make_bad(tmp_path, name)
    with pytest.raises(BagReadError) as caught:
        BagReader(path).scan()
    text = str(caught.value)
    assert BAD_FILES[name][1] in text and '\n' not in text
    assert str(path) in text or path.name in text


@pytest.mark.parametrize('name', list(BAD_FILES))
def test_analyze_and_the_bag_tool_exit_2_with_one_line(tmp_path, name, capsys):
    path = make_bad(tmp_path, name)
    assert analyze([str(path)]) == 2
    out = capsys.readouterr()
    assert out.out == '' and len(out.err.strip().splitlines()) == 1
    assert BAD_FILES[name][1] in out.err
    for command in (['info', str(path)], ['recover', str(path), str(tmp_path / 'r.mcap')],
                    ['filter', str(path), str(tmp_path / 'f.mcap')],
                    ['dir', str(path), str(tmp_path / 'view')]):
        assert bag_tool(command) == 2, command
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and BAD_FILES[name][1] in err, command
    assert not (tmp_path / 'r.mcap').exists()  # no empty "recovered" bag left behind


@pytest.mark.parametrize('name', ['magic_and_garbage', 'empty', 'header_only'])
def test_replay_planning_refuses_a_file_that_is_no_bag(tmp_path, name):
    with pytest.raises(BagReadError, match=BAD_FILES[name][1]):
        load_plan(make_bad(tmp_path, name))


def test_a_bag_cut_mid_chunk_is_read_with_a_warning_naming_what_was_lost(tmp_path):
    full = _good_bag(tmp_path / 'full.mcap').read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(full[:len(full) // 2 + 777])  # inside a chunk
    reader = BagReader(cut).scan()
    read = sum(t.count for t in reader.topics.values())
    assert 0 < read < 2000 and not reader.complete
    loss = reader.loss
    assert loss.startswith(f'read {read} of ~') and 'truncated after chunk' in loss
    # What is lost is the chunk the cut went through: the estimate adds about one chunk's
    # worth of messages (by the bytes per message of the part read) to what was read.
    estimate = int(loss.split('~')[1].split()[0])
    per_chunk = read / reader.chunk_count
    assert read < estimate <= read + 1.5 * per_chunk
    assert BagReader(tmp_path / 'full.mcap').scan().loss == ''


def test_a_corrupt_chunk_mid_file_stops_there_and_is_named_corrupt(tmp_path):
    data = bytearray(_good_bag(tmp_path / 'full.mcap').read_bytes())
    middle = len(data) // 2
    data[middle:middle + 64] = bytes(64)  # zeros over a compressed chunk's payload
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(bytes(data))
    reader = BagReader(bad).scan()
    read = sum(t.count for t in reader.topics.values())
    assert 0 < read < 2000
    assert f'read {read} of ~' in reader.loss and 'corrupt' in reader.loss


def test_partly_readable_bag_warns_in_analyze_and_the_bag_tool(tmp_path, capsys):
    full = _good_bag(tmp_path / 'full.mcap').read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(full[:len(full) // 2 + 777])
    assert analyze([str(cut)]) == 0
    out = capsys.readouterr()
    assert 'warning:' in out.err and 'truncated after chunk' in out.err
    assert bag_tool(['info', str(cut)]) == 0
    assert 'truncated after chunk' in capsys.readouterr().err
    assert bag_tool(['recover', str(cut), str(tmp_path / 'fixed.mcap')]) == 0
    assert 'truncated after chunk' in capsys.readouterr().out
    assert BagReader(tmp_path / 'fixed.mcap').scan().complete


def test_replay_planning_of_a_truncated_bag_carries_the_loss_for_the_node_to_warn(tmp_path):
    full = _good_bag(tmp_path / 'full.mcap').read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(full[:len(full) // 2 + 777])
    plan = load_plan(cut, order='log')
    assert 'truncated after chunk' in plan.loss
    assert plan.loss.startswith(f'read {plan.message_count} of ~')
    assert load_plan(tmp_path / 'full.mcap', order='log').loss == ''
