"""Bad files through the real commands: `quadftc analyze`, the bag tool, the replay node.

Each is a subprocess (as a user runs it): a file that is not an MCAP bag gives exit 2 and
one line on stderr, no traceback; a truncated bag is read with a warning naming the loss.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadftc_ros.bag.mcap_file import MAGIC

pytestmark = pytest.mark.integration

QUADFTC = str(Path(sys.prefix) / 'bin' / 'quadftc')
REFERENCE = Path(__file__).resolve().parents[2] / 'bags' / 'ref_fig9_motor2_40.mcap'

#: name -> (bytes; None: a directory or nothing), what the one line must say
CASES = {
    'empty': (b'', 'is empty'),
    'text': (b'this is a note, not a bag\n' * 4, 'not an MCAP bag'),
    'ten_bytes': (b'\x00\x01\x02\x03\x04\x05\x06\x07\x08\x09', 'not an MCAP bag'),
    'magic_and_garbage': (MAGIC + np.random.default_rng(2).bytes(300), 'no readable chunk'),
    'directory': (None, 'no .mcap file'),
    'missing': (None, 'does not exist'),
}


def _bad(tmp_path: Path, name: str) -> Path:
    data, _ = CASES[name]
    path = tmp_path / f'{name}.mcap'
    if name == 'directory':
        path = tmp_path / 'folder'
        path.mkdir()
    elif data is not None:
        path.write_bytes(data)
    return path


def _one_error_line(done: subprocess.CompletedProcess, words: str) -> None:
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2, done.stdout + done.stderr
    assert len(lines) == 1 and words in lines[0], done.stderr
    assert 'Traceback' not in done.stdout + done.stderr


@pytest.mark.parametrize('name', list(CASES))
def test_analyze_and_the_bag_tool_exit_2_with_one_line(tmp_path, name):
    path = _bad(tmp_path, name)
    _one_error_line(subprocess.run([QUADFTC, 'analyze', str(path)], capture_output=True,
                                   text=True, timeout=120, check=False), CASES[name][1])
    _one_error_line(subprocess.run([sys.executable, '-m', 'quadftc_ros.bag', 'info', str(path)],
                                   capture_output=True, text=True, timeout=120, check=False),
                    CASES[name][1])


@pytest.mark.parametrize('name', ['empty', 'ten_bytes', 'magic_and_garbage', 'missing'])
def test_the_replay_node_refuses_a_bad_file_with_one_line_and_exit_2(ros_graph, tmp_path, name):
    path = _bad(tmp_path, name)
    ros_graph.group.expected_exit.add('replay')
    replay = ros_graph.start('replay', {'bag': str(path)})
    assert replay.popen.wait(timeout=60) == 2
    log = replay.log_path.read_text()
    errors = [line for line in log.splitlines() if 'error' in line.lower()]
    assert errors == [line for line in errors if line.startswith('[replay] error: cannot replay')]
    assert len(errors) == 1 and CASES[name][1] in errors[0] and 'Traceback' not in log, log


def test_a_truncated_bag_is_analysed_with_a_warning_naming_the_loss(tmp_path):
    cut = tmp_path / 'cut.mcap'
    data = REFERENCE.read_bytes()
    cut.write_bytes(data[:len(data) * 2 // 3])
    done = subprocess.run([QUADFTC, 'analyze', str(cut)], capture_output=True, text=True,
                          timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    [warning] = [line for line in done.stderr.splitlines() if line.startswith('warning:')]
    assert 'messages: file truncated after chunk' in warning and ' of ~' in warning
    assert 'fault time [s]' in done.stdout  # the table of what was read
