"""Lockstep determinism under CPU load, and no process left after any kind of ending."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from mcap.reader import make_reader
from rclpy.serialization import deserialize_message

sys.path.insert(0, str(Path(__file__).resolve().parent))

from process_audit import processes_on_domain  # noqa: E402

from quadftc_ros.bag.recording import canonical_cdr  # noqa: E402
from quadftc_ros.nodes.msgs import key_values_from_msg  # noqa: E402
from quadftc_ros.runner.environment import isolated_domain  # noqa: E402
from quadftc_ros.runner.graph import run_scenario  # noqa: E402
from quadftc_ros.runner.scenario import load_scenario  # noqa: E402

QUADFTC = str(Path(sys.prefix) / 'bin' / 'quadftc')
BUSY_LOOP = 'import time\nend = time.monotonic() + 600\nwhile time.monotonic() < end: pass\n'
#: Recorded, but not the run's data: log lines (some say how long a wait took) and the
#: nodes' parameter declarations at start-up (recorded as far as discovery had got).
EVENT_TOPICS = ('/rosout', '/parameter_events')
#: /sim/status keys that count wall-clock events (a republished command arriving late,
#: waits, overruns): they depend on the load by definition; every other key must repeat.
WALL_CLOCK_KEYS = ('ignored_commands', 'timeouts', 'overruns', 'latency_p50_ms',
                   'latency_p99_ms', 'latency_samples')
#: Topics with several publishers (every step-driven node's input report): the order in
#: which two nodes' messages of one step arrive is not defined, their contents are.
MULTI_PUBLISHER_TOPICS = ('/diagnostics',)
#: Topics the recorder writes from two recorded topics (/tf: the transforms of
#: /sim/ground_truth and /ekf/odom, bag/tf.py): the two sources arrive in no defined
#: order, so the transforms are compared as a set of messages; each is compared exactly.
MERGED_TOPICS = ('/tf',)
#: Known not to repeat yet, and why (remove the entry with the fix): only the counts are
#: compared.
KNOWN_RACES: dict[str, str] = {}  # none left (the supervisor's camera frame race is fixed)


def _short_hover(duration_s: float = 8.0):
    scenario = load_scenario('hover_fault')
    scenario.duration_s = duration_s
    return scenario


def _topics(bag: Path) -> dict[str, tuple[str, list[bytes]]]:
    """{topic: (type, [payload, ...])} of a bag, each payload with zero CDR padding."""
    out: dict[str, tuple[str, list[bytes]]] = {}
    with open(bag, 'rb') as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            payload = canonical_cdr(schema.name, message.data)
            assert payload is not None, f'{channel.topic}: undecodable message'
            out.setdefault(channel.topic, (schema.name, []))[1].append(payload)
    return out


def _without_wall_clock_keys(payloads: list[bytes]) -> list:
    out = []
    for data in payloads:
        msg = deserialize_message(data, DiagnosticArray)
        values = key_values_from_msg(msg, 'sim')
        out.append({k: v for k, v in values.items() if k not in WALL_CLOCK_KEYS})
    return out


def test_same_seed_gives_the_same_bag_topic_by_topic_even_with_both_cores_busy(tmp_path):
    # The sim ends the run at its last step itself, the runner waits for every node's
    # outputs of it, the recorder writes a republished step once and takes what is still
    # queued when it stops: every data topic holds the same messages, to the byte (up to
    # the CDR padding typed publishers leave uninitialised), however loaded the machine.
    quiet_bag, loaded_bag = tmp_path / 'quiet.mcap', tmp_path / 'loaded.mcap'
    first = run_scenario(_short_hover(), bag=quiet_bag, quiet=True, log_dir=tmp_path / 'q')
    assert first.exit_code == 0, first.reason
    burners = [subprocess.Popen([sys.executable, '-c', BUSY_LOOP]) for _ in range(2)]
    try:
        second = run_scenario(_short_hover(), bag=loaded_bag, quiet=True,
                              log_dir=tmp_path / 'l')
    finally:
        for burner in burners:
            burner.kill()
            burner.wait()
    assert second.exit_code == 0, second.reason
    quiet, loaded = _topics(quiet_bag), _topics(loaded_bag)
    print({t: (len(quiet[t][1]), len(loaded.get(t, ('', []))[1])) for t in sorted(quiet)})
    assert set(quiet) == set(loaded)
    steps = int(round(_short_hover().duration_s / 0.01)) + 1  # steps 0..N, each once
    assert len(quiet['/sim/ground_truth'][1]) == steps
    assert len(quiet['/tf_static'][1]) == 1
    assert len(quiet['/tf'][1]) == steps + len(quiet['/ekf/odom'][1])  # one per odometry
    mismatches = []
    for topic in sorted(set(quiet) - set(EVENT_TOPICS)):
        a, b = quiet[topic][1], loaded[topic][1]
        if topic == '/sim/status':
            a, b = _without_wall_clock_keys(a), _without_wall_clock_keys(b)
        if topic in MULTI_PUBLISHER_TOPICS or topic in MERGED_TOPICS:
            a, b = sorted(a), sorted(b)
        if len(a) != len(b):
            mismatches.append(f'{topic}: {len(a)} messages idle, {len(b)} loaded')
            continue
        if topic in KNOWN_RACES:
            continue
        differ = next((i for i, (x, y) in enumerate(zip(a, b, strict=True)) if x != y), None)
        if differ is not None:
            mismatches.append(f'{topic}: message {differ} of {len(a)} differs')
    assert not mismatches


def test_no_process_left_after_a_normal_end(tmp_path):
    with isolated_domain() as domain:
        result = run_scenario(_short_hover(2.0), bag=None, quiet=True, domain=domain,
                              log_dir=tmp_path)
        assert result.exit_code == 0, result.reason
        assert processes_on_domain(domain) == []


def _start_run(tmp_path: Path, domain: int) -> subprocess.Popen:
    return subprocess.Popen(
        [QUADFTC, 'run', 'hover_fault', '--duration', '300', '--bag', str(tmp_path / 'b.mcap'),
         '--domain-id', str(domain), '--quiet', '--log-dir', str(tmp_path / 'logs')],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _wait_until_flying(tmp_path: Path, domain: int, timeout_s: float = 60.0) -> list:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        nodes = [p for p in processes_on_domain(domain) if 'lib/quadftc_ros/' in p[1]]
        if len(nodes) >= 8 and (tmp_path / 'b.mcap').exists():
            time.sleep(3.0)
            return nodes
        time.sleep(0.2)
    raise AssertionError('the graph did not come up')


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGHUP], ids=['ctrl_c', 'hangup'])
def test_no_process_left_after_ctrl_c_or_the_terminal_closing(tmp_path, sig):
    # SIGHUP reaches only the runner (every node has a session of its own): it must stop
    # the graph in order as Ctrl-C does, not leave it running without a terminal.
    with isolated_domain() as domain:
        run = _start_run(tmp_path, domain)
        try:
            _wait_until_flying(tmp_path, domain)
            run.send_signal(sig)
            output, _ = run.communicate(timeout=60)
            left = processes_on_domain(domain)
        finally:
            if run.poll() is None:
                run.kill()
            for pid, _ in processes_on_domain(domain):  # never leave them to later tests
                subprocess.run(['kill', '-9', str(pid)], check=False)
        assert run.returncode == 130, output
        assert 'interrupted' in output
        assert left == []
    _assert_bag_closed(tmp_path / 'b.mcap')


def _assert_bag_closed(path: Path) -> None:
    """The recorder closed the bag properly: it has a summary and an index."""
    from quadftc_ros.bag.reader import BagReader

    reader = BagReader(path).scan()
    assert reader.complete, reader.error


def test_nodes_stop_when_their_runner_is_killed(tmp_path):
    # SIGKILL gives the runner no chance to stop anything: the nodes' parent-death signal
    # (SIGTERM) must, and the recorder still closes the bag.
    with isolated_domain() as domain:
        run = _start_run(tmp_path, domain)
        try:
            _wait_until_flying(tmp_path, domain)
            run.kill()
            run.communicate(timeout=10)
            deadline = time.monotonic() + 30.0
            while processes_on_domain(domain) and time.monotonic() < deadline:
                time.sleep(0.2)
            left = processes_on_domain(domain)
        finally:
            for pid, _ in processes_on_domain(domain):  # never leave them to later tests
                subprocess.run(['kill', '-9', str(pid)], check=False)
        assert left == []
    _assert_bag_closed(tmp_path / 'b.mcap')


@pytest.mark.parametrize('victim', ['ekf'])
def test_a_killed_node_is_reported_and_nothing_is_left(tmp_path, victim):
    with isolated_domain() as domain:
        run = _start_run(tmp_path, domain)
        try:
            nodes = _wait_until_flying(tmp_path, domain)
            pid = next(p for p, cmd in nodes if cmd.split()[1].endswith(f'/{victim}')
                       or f'lib/quadftc_ros/{victim} ' in cmd + ' ')
            subprocess.run(['kill', '-9', str(pid)], check=True)
            output, _ = run.communicate(timeout=60)
        finally:
            if run.poll() is None:
                run.kill()
        assert run.returncode == 3, output
        assert f"node {victim} crashed with exit code -9" in output
        assert processes_on_domain(domain) == []
