"""Lockstep determinism under CPU load, and no process left after any kind of ending."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bag_tools import read_raw  # noqa: E402
from process_audit import processes_on_domain  # noqa: E402

from quadftc_ros.runner.environment import isolated_domain  # noqa: E402
from quadftc_ros.runner.graph import run_scenario  # noqa: E402
from quadftc_ros.runner.scenario import load_scenario  # noqa: E402

QUADFTC = str(Path(sys.prefix) / 'bin' / 'quadftc')
BUSY_LOOP = 'import time\nend = time.monotonic() + 600\nwhile time.monotonic() < end: pass\n'


def _short_hover(duration_s: float = 8.0):
    scenario = load_scenario('hover_fault')
    scenario.duration_s = duration_s
    return scenario


def test_same_seed_gives_bit_identical_ground_truth_even_under_cpu_load(tmp_path):
    quiet_bag, loaded_bag = tmp_path / 'quiet.mcap', tmp_path / 'loaded.mcap'
    first = run_scenario(_short_hover(), bag=quiet_bag, quiet=True, log_dir=tmp_path / 'q')
    assert first.exit_code == 0, first.reason
    burner = subprocess.Popen([sys.executable, '-c', BUSY_LOOP])
    try:
        second = run_scenario(_short_hover(), bag=loaded_bag, quiet=True,
                              log_dir=tmp_path / 'l')
    finally:
        burner.kill()
        burner.wait()
    assert second.exit_code == 0, second.reason
    quiet, loaded = read_raw(quiet_bag, '/sim/ground_truth'), read_raw(loaded_bag,
                                                                      '/sim/ground_truth')
    # The sim republishes a step while it waits (same stamp, same bytes): compare the
    # sequence of distinct steps, which must match to the bit.
    def distinct(payloads: list[bytes]) -> list[bytes]:
        out: list[bytes] = []
        for data in payloads:
            if not out or out[-1] != data:
                out.append(data)
        return out
    quiet, loaded = distinct(quiet), distinct(loaded)
    steps = min(len(quiet), len(loaded))
    assert steps >= 700, f'only {steps} ground-truth steps recorded'
    assert quiet[:steps] == loaded[:steps]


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
