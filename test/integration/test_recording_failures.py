"""Logging never costs the flight: a recorder whose disk fails stops recording, not the graph.

Real kernel errors in the real recorder process, no fakes:

- ``RLIMIT_FSIZE`` on the recorder (no root needed): its bag write fails with EFBIG once the
  file reaches the limit (the recorder ignores SIGXFSZ), mid-recording, after some chunks
  reached the file: the same path through the writer as a full disk;
- ``/dev/full`` as the bag (through a ``.mcap`` link): ENOSPC on the first write, i.e. a
  disk already full when the recorder starts;
- a tiny tmpfs (needs the mount privilege; skipped without): a real ENOSPC for a whole
  ``quadftc run``, and the same tmpfs read-only for the refusal before the flight.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

sys.path.insert(0, str(Path(__file__).resolve().parent))
from process_audit import processes_on_domain  # noqa: E402
from test_recorder import PUBLISHER  # noqa: E402

from quadftc_ros.bag import BagReader  # noqa: E402
from quadftc_ros.runner.environment import isolated_domain  # noqa: E402
from quadftc_ros.runner.graph import (  # noqa: E402
    RECORDING_INCOMPLETE,
    node_command,
    write_parameter_file,  # noqa: E402
)

pytestmark = pytest.mark.integration

QUADFTC = str(Path(sys.prefix) / 'bin' / 'quadftc')
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Sets the file-size limit [bytes] for itself, then becomes the recorder (exec).
LIMITED = ('import os, resource, sys; '
           'resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[1]), int(sys.argv[1]))); '
           'os.execv(sys.argv[2], sys.argv[2:])')


def _recorder_params(tmp_path: Path, output: Path, **extra) -> Path:
    params = {'use_sim_time': True, 'output': str(output), 'overwrite': True,
              'summary_file': str(tmp_path / 'summary.json'),
              'exclude_topics': ['/not/recorded'], **extra}
    return write_parameter_file(tmp_path / 'recorder.params.yaml', 'recorder', params)


def _errors(statuses: list) -> list:
    return [s for msg in statuses for s in msg.status
            if s.name == 'recorder: bag' and s.level == DiagnosticStatus.ERROR]


def test_a_recorder_at_its_file_size_limit_stops_recording_stays_up_and_says_why(
        ros_graph, tmp_path):
    output, limit = tmp_path / 'run.mcap', 48_000
    command = [sys.executable, '-c', LIMITED, str(limit),
               *node_command('recorder', _recorder_params(tmp_path, output, chunk_size=4096))]
    recorder = ros_graph.start_command('recorder', command)
    diagnostics = ros_graph.collect('/diagnostics', DiagnosticArray, LATCHED)
    ros_graph.wait_for_nodes(['recorder'])
    script = tmp_path / 'publisher.py'
    script.write_text(PUBLISHER)
    steps = 4000
    publisher = ros_graph.start_command('test_publisher',
                                        [sys.executable, str(script), str(steps), '1000'])
    # group.check() inside spin_until fails the test if the recorder dies.
    ros_graph.spin_until(lambda: 'published' in publisher.log_path.read_text(), 90,
                         'the publisher to finish')
    errors = ros_graph.spin_until(lambda: _errors(diagnostics), 20, 'the recorder ERROR')
    assert recorder.popen.poll() is None, recorder.log_tail()
    ros_graph.spin_for(1.0)
    assert len(_errors(diagnostics)) == 1  # once, however many messages followed
    status = errors[0]
    values = {kv.key: kv.value for kv in status.values}
    assert 'file too large (EFBIG)' in status.message and values['errno'] == 'EFBIG'
    kept = int(values['messages_kept'])
    assert kept > 0 and int(values['bytes_kept']) <= limit
    ros_graph.group.expected_exit.add('recorder')
    os.killpg(recorder.popen.pid, signal.SIGINT)
    assert recorder.popen.wait(timeout=20) == 0, recorder.log_tail()
    log = recorder.log_path.read_text()
    assert log.count('recording stopped:') == 1 and 'Traceback' not in log
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert summary['complete'] is False
    assert summary['recording_error']['messages_kept'] == kept
    assert summary['received'] > kept  # it went on receiving (and counting) after the stop
    reader = BagReader(output).scan()  # what was written stays readable
    assert sum(t.count for t in reader.topics.values()) == kept
    assert output.stat().st_size <= limit


@pytest.mark.skipif(not os.path.exists('/dev/full'), reason='needs /dev/full')
def test_a_recorder_on_a_full_disk_refuses_to_start_with_one_line(ros_graph, tmp_path):
    link = tmp_path / 'full.mcap'
    link.symlink_to('/dev/full')
    ros_graph.group.expected_exit.add('recorder')
    recorder = ros_graph.group.start(
        'recorder', node_command('recorder', _recorder_params(tmp_path, link)))
    assert recorder.popen.wait(timeout=30) == 2
    log = recorder.log_path.read_text()
    errors = [line for line in log.splitlines() if 'error' in line.lower()]
    assert len(errors) == 1, log
    assert errors[0].startswith('[recorder] error: cannot write')
    assert 'no space left on device (ENOSPC)' in errors[0] and 'Traceback' not in log


@pytest.fixture
def tiny_disk(tmp_path):
    """A 192 KiB tmpfs at tmp_path/disk (skip when this user may not mount)."""
    mount = tmp_path / 'disk'
    mount.mkdir()
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=192k,mode=0777', 'tmpfs',
                           str(mount)], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {done.stderr.strip()}')
    try:
        yield mount
    finally:
        subprocess.run(['umount', '-l', str(mount)], check=False)


def _run(tmp_path: Path, bag: Path, domain: int, duration: float) -> subprocess.CompletedProcess:
    try:
        return subprocess.run(
            [QUADFTC, 'run', 'hover_fault', '--duration', str(duration), '--bag', str(bag),
             '--domain-id', str(domain), '--quiet', '--log-dir', str(tmp_path / 'logs')],
            capture_output=True, text=True, timeout=300, check=False)
    finally:
        for pid, _ in processes_on_domain(domain):  # never leave them to later tests
            subprocess.run(['kill', '-9', str(pid)], check=False)


def test_a_run_whose_disk_fills_flies_to_its_end_and_says_the_recording_stopped(
        tmp_path, tiny_disk):
    bag = tiny_disk / 'b.mcap'
    with isolated_domain() as domain:
        done = _run(tmp_path, bag, domain, 6.0)
    output = done.stdout + done.stderr
    assert done.returncode == RECORDING_INCOMPLETE, output
    assert 'ended: completed after 6.00 s sim time' in output  # the flight's verdict
    stopped = [line for line in output.splitlines() if 'recording stopped:' in line]
    assert len(stopped) == 1 and 'no space left on device (ENOSPC)' in stopped[0], output
    [summary_file] = (tmp_path / 'logs').glob('*/recorder.summary.json')
    error = json.loads(summary_file.read_text())['recording_error']
    assert error['errno'] == 'ENOSPC' and f"kept {error['messages_kept']} messages" in \
        stopped[0]
    reader = BagReader(bag).scan()
    assert sum(t.count for t in reader.topics.values()) == error['messages_kept'] > 0


def test_a_read_only_folder_is_refused_before_the_flight_with_one_line(tmp_path, tiny_disk):
    subprocess.run(['mount', '-o', 'remount,ro', str(tiny_disk)], check=True)
    with isolated_domain() as domain:
        started = time.monotonic()
        done = _run(tmp_path, tiny_disk / 'b.mcap', domain, 3.0)
    assert done.returncode == 2, done.stdout + done.stderr
    assert done.stderr.strip().splitlines() == [
        f'quadftc run: cannot write {tiny_disk}: read-only file system (EROFS)']
    assert 'ROS_DOMAIN_ID' not in done.stdout  # no graph was started
    assert time.monotonic() - started < 30


@pytest.mark.skipif(not os.path.exists('/dev/full'), reason='needs /dev/full')
def test_a_run_whose_bag_is_on_a_full_disk_is_refused_with_one_line(tmp_path):
    link = tmp_path / 'full.mcap'  # the folder is fine, the file itself cannot be written
    link.symlink_to('/dev/full')
    with isolated_domain() as domain:
        done = _run(tmp_path, link, domain, 3.0)
    assert done.returncode == 2, done.stdout + done.stderr
    assert done.stderr.strip().splitlines() == [
        f'quadftc run: cannot record: cannot write {link}: no space left on device (ENOSPC)']
    assert 'ended: recording refused' in done.stdout


def test_a_recorder_killed_mid_flight_costs_the_recording_not_the_flight(tmp_path):
    bag = tmp_path / 'b.mcap'
    with isolated_domain() as domain:
        run = subprocess.Popen(
            [QUADFTC, 'run', 'hover_fault', '--duration', '8', '--bag', str(bag),
             '--domain-id', str(domain), '--quiet', '--log-dir', str(tmp_path / 'logs')],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            deadline, recorder = time.monotonic() + 120, None
            while recorder is None and time.monotonic() < deadline:
                sims = [p for p, cmd in processes_on_domain(domain)
                        if 'lib/quadftc_ros/sim ' in cmd + ' ']
                found = [p for p, cmd in processes_on_domain(domain)
                         if 'lib/quadftc_ros/recorder ' in cmd + ' ']
                if sims and found and bag.exists() and bag.stat().st_size > 100_000:
                    recorder = found[0]  # flying: a first chunk is in the bag
                time.sleep(0.1)
            assert recorder is not None, 'the run did not start recording'
            subprocess.run(['kill', '-9', str(recorder)], check=True)
            output, _ = run.communicate(timeout=240)
        finally:
            if run.poll() is None:
                run.kill()
            for pid, _ in processes_on_domain(domain):
                subprocess.run(['kill', '-9', str(pid)], check=False)
    assert run.returncode == RECORDING_INCOMPLETE, output
    assert 'ended: completed after 8.00 s sim time' in output
    assert 'recording stopped: recorder exited with code -9' in output
    assert BagReader(bag).scan().chunk_count > 0  # readable to its last complete chunk
