"""Start node processes, notice crashes, and always tear everything down.

Each child runs in its own session (process group) so that a Ctrl-C on the terminal reaches
only the runner, which then stops the children in order: SIGINT (rclpy shuts down cleanly,
the recorder closes its file), then SIGTERM, then SIGKILL for anything still alive. The
children learn the starter's pid (``QUADFTC_PARENT_PID``) and the project's nodes ask Linux
for a SIGTERM when it dies without stopping them (SIGKILL, a crash; nodes/common.run_node),
so no node outlives its runner or test.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

from quadftc_ros.nodes.common import PARENT_PID_VARIABLE

__all__ = ['NodeProcess', 'ProcessGroup', 'NodeCrashedError']


class NodeCrashedError(RuntimeError):
    """A node process ended on its own while the graph was running."""

    def __init__(self, name: str, returncode: int, log_tail: str) -> None:
        super().__init__(f'node {name!r} exited with code {returncode}\n{log_tail}')
        self.name = name
        self.returncode = returncode


@dataclass
class NodeProcess:
    """One running node: its name, command, Popen handle and log file."""

    name: str
    command: list[str]
    popen: subprocess.Popen
    log_path: Path
    started: float = field(default_factory=time.monotonic)

    def log_tail(self, lines: int = 15) -> str:
        """The last lines of the node's combined stdout/stderr."""
        try:
            text = self.log_path.read_text(errors='replace')
        except OSError:
            return ''
        return '\n'.join(f'  [{self.name}] {line}' for line in text.splitlines()[-lines:])


class ProcessGroup:
    """The processes of one graph; a context manager that always stops them all."""

    def __init__(self, env: dict[str, str], log_dir: Path) -> None:
        self.env = env
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.processes: dict[str, NodeProcess] = {}
        self.expected_exit: set[str] = set()

    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(self, *exc_info) -> None:
        self.stop_all()

    def start(self, name: str, command: list[str]) -> NodeProcess:
        """Start ``command`` as node ``name`` with stdout+stderr to <log_dir>/<name>.log."""
        if name in self.processes and self.processes[name].popen.poll() is None:
            raise RuntimeError(f'node {name!r} is already running')
        log_path = self.log_dir / f'{name}.log'
        env = {**self.env, PARENT_PID_VARIABLE: str(os.getpid())}
        with open(log_path, 'wb') as log_file:  # the child keeps its own descriptor
            popen = subprocess.Popen(command, env=env, stdout=log_file,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     start_new_session=True)
        # A name restarted after an expected stop is watched for crashes again.
        self.expected_exit.discard(name)
        process = NodeProcess(name, command, popen, log_path)
        self.processes[name] = process
        return process

    def check(self) -> None:
        """Raise NodeCrashedError if any node ended that was not asked to."""
        for name, process in self.processes.items():
            code = process.popen.poll()
            if code is not None and name not in self.expected_exit:
                raise NodeCrashedError(name, code, process.log_tail())

    def cpu_seconds(self) -> dict[str, float]:
        """User + system CPU seconds used so far by each live node process (Linux /proc)."""
        ticks = os.sysconf('SC_CLK_TCK')
        usage = {}
        for name, process in self.processes.items():
            try:
                fields = Path(f'/proc/{process.popen.pid}/stat').read_text().rsplit(')', 1)[1]
                values = fields.split()
                usage[name] = (int(values[11]) + int(values[12])) / ticks
            except (OSError, IndexError, ValueError):
                continue
        return usage

    def stop(self, name: str, timeout_s: float = 5.0) -> int | None:
        """Stop one node (SIGINT, then SIGTERM, then SIGKILL); returns its exit code."""
        process = self.processes[name]
        self.expected_exit.add(name)
        return _stop([process], timeout_s)[name]

    def stop_all(self, timeout_s: float = 5.0, order: list[str] | None = None) -> dict:
        """Stop every node; ``order`` names those to stop first (the rest together after)."""
        self.expected_exit.update(self.processes)
        codes: dict[str, int | None] = {}
        first = [self.processes[n] for n in (order or []) if n in self.processes]
        rest = [p for p in self.processes.values() if p not in first]
        for process in first:
            codes.update(_stop([process], timeout_s))
        codes.update(_stop(rest, timeout_s))
        return codes


def _signal_group(process: NodeProcess, sig: int) -> None:
    try:
        os.killpg(process.popen.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _stop(processes: list[NodeProcess], timeout_s: float) -> dict[str, int | None]:
    alive = [p for p in processes if p.popen.poll() is None]
    for sig, wait_s in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 2.0),
                        (signal.SIGKILL, 2.0)):
        for process in alive:
            _signal_group(process, sig)
        deadline = time.monotonic() + wait_s
        while alive and time.monotonic() < deadline:
            alive = [p for p in alive if p.popen.poll() is None]
            if alive:
                time.sleep(0.02)
        if not alive:
            break
    for process in processes:
        # Reap any grandchildren left in the group.
        _signal_group(process, signal.SIGKILL)
    return {p.name: p.popen.poll() for p in processes}
