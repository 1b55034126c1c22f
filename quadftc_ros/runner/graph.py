"""Run one scenario as a graph of separate node processes, record it, and end cleanly.

The runner is itself a small rclpy node on the run's private domain: it waits until every
node is discovered and every topic of the chain is connected, releases the simulator, shows
progress on one line, watches for crashes, and stops everything in order (simulator first,
recorder last so that the bag holds the whole run).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from quadftc_ros.core.airframe import default_config_dir
from quadftc_ros.core.param_files import load_node_parameters
from quadftc_ros.nodes.step_node import STATS_DIR_VARIABLE
from quadftc_ros.runner.environment import executable_path, graph_environment, isolated_domain
from quadftc_ros.runner.processes import NodeCrashedError, ProcessGroup
from quadftc_ros.runner.scenario import Scenario
from quadftc_ros.runner.verdict import run_problems
from quadftc_ros.topology import CHAIN_CONNECTIONS

__all__ = ['RunResult', 'run_scenario', 'write_parameter_file', 'node_command',
           'COMPOSE_PRESETS', 'parse_compose', 'container_command', 'CHAIN_CONNECTIONS',
           'rt_prefix', 'check_rt_priority', 'RT_PRIORITY_OFFSET', 'NICE_OFFSET', 'nice_prefix',
           'RECORDING_INCOMPLETE', 'recording_problem']

#: Exit code of a run whose flight ended clean (it would have been 0) but whose recording
#: stopped early (disk full, I/O error, recorder died): the flight's verdict stands, and a
#: script that goes on to analyse the bag learns it is incomplete (docs/reliability.md).
RECORDING_INCOMPLETE = 5

#: Named process layouts for ``--compose`` (docs/architecture.md, "Performance").
#: ``two-process``: the step's critical chain (sim -> ekf -> rate_controller -> sim) in one
#: process, the pipelined outer loops, FDI and supervisor in the other, so the two cores
#: work in parallel and every message of the critical chain stays inside one process.
COMPOSE_PRESETS: dict[str, tuple[tuple[str, ...], ...]] = {
    'two-process': (('sim', 'ekf', 'rate_controller'),
                    ('fdi', 'attitude_controller', 'position_controller', 'supervisor')),
    'one-process': (('sim', 'ekf', 'rate_controller', 'fdi', 'attitude_controller',
                     'position_controller', 'supervisor'),),
}



#: Real-time priority (SCHED_FIFO) of each node relative to ``--rt-priority N``: the
#: simulator paces the steps, the critical chain (ekf, rate loop) answers them, the
#: pipelined outer loops, FDI and supervisor come next; the recorder and the runner stay
#: at normal priority (logging must never take time from the flight; the kernel's RT
#: throttling keeps 5 % of each second for them in any case).
RT_PRIORITY_OFFSET = {'sim': 0, 'ekf': -5, 'rate_controller': -5, 'attitude_controller': -10,
                      'position_controller': -10, 'fdi': -10, 'supervisor': -15}
RT_PRIORITY_RANGE = (16, 99)


def rt_prefix(members: tuple[str, ...], rt_priority: int | None) -> list[str]:
    """``chrt -f P`` for a process running ``members`` (nothing without an RT priority).

    Set before exec, so every thread of the process (rclpy's and Fast DDS's) inherits it.
    """
    offsets = [RT_PRIORITY_OFFSET[m] for m in members if m in RT_PRIORITY_OFFSET]
    if rt_priority is None or not offsets:
        return []
    return ['chrt', '-f', str(rt_priority + max(offsets))]


#: Niceness of each node in a realtime run without SCHED_FIFO (``nice_prefix``): the
#: loop's critical path (sim -> ekf -> rate loop -> sim) at the runner's own, what is
#: pipelined by a step (attitude and position loops, FDI) a little below, the supervisor
#: and the recorder (not in the loop at all) further down. At each /ekf/odom five readers
#: wake at once on two cores; with equal weights the rate loop was often served third or
#: fourth. Raising one's own niceness needs no privilege.
NICE_OFFSET = {'sim': 0, 'ekf': 0, 'rate_controller': 0, 'attitude_controller': 4,
               'position_controller': 4, 'fdi': 4, 'supervisor': 8, 'recorder': 8}


def nice_prefix(members: tuple[str, ...], enabled: bool) -> list[str]:
    """``nice -n N`` for a process running ``members`` in a chain-first realtime run.

    A composed process takes its most urgent member's niceness; nothing when not enabled or
    when that is the runner's own.
    """
    offsets = [NICE_OFFSET[m] for m in members if m in NICE_OFFSET]
    if not enabled or not offsets or min(offsets) == 0:
        return []
    return ['nice', '-n', str(min(offsets))]


def check_rt_priority(rt_priority: int) -> None:
    """Raise ValueError when SCHED_FIFO at ``rt_priority`` is out of range or not allowed."""
    low, high = RT_PRIORITY_RANGE
    if not low <= rt_priority <= high:
        raise ValueError(f'--rt-priority must be in [{low}, {high}], got {rt_priority}')
    probe = subprocess.run(['chrt', '-f', str(rt_priority), 'true'], capture_output=True,
                           text=True)
    if probe.returncode != 0:
        raise ValueError('SCHED_FIFO is not allowed here (needs CAP_SYS_NICE or an rtprio '
                         f'limit, see docs/architecture.md): {probe.stderr.strip()}')


@dataclass
class RunResult:
    """What a finished run reports."""

    scenario: str
    bag: Path | None
    exit_code: int
    reason: str
    sim_time_s: float
    wall_time_s: float
    modes: list[str] = field(default_factory=list)
    crashed: str | None = None
    log_dir: Path | None = None
    run_wall_s: float = 0.0  # wall time from the sim's release to the end (no start-up)
    problems: list[str] = field(default_factory=list)  # runner/verdict.run_problems
    recording_error: str | None = None  # why the bag is incomplete (None: recorded fully)

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second, start-up and shutdown included."""
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else 0.0

    @property
    def running_real_time_factor(self) -> float:
        """Simulated seconds per wall second while the sim ran (from the release)."""
        return self.sim_time_s / self.run_wall_s if self.run_wall_s > 0 else 0.0


def write_parameter_file(path: Path, node: str, params: dict[str, Any]) -> Path:
    """Write a ``/<node>: ros__parameters:`` YAML that --params-file loads."""
    path.write_text(yaml.safe_dump({f'/{node}': {'ros__parameters': params}},
                                   default_flow_style=None, sort_keys=True))
    return path


def node_command(node: str, override_file: Path | None,
                 config_dir: Path | None = None, use_config: bool = True) -> list[str]:
    """The command line of one node: its executable, config/<node>.yaml, then overrides.

    ``use_config=False`` leaves config/<node>.yaml out (the node's built-in defaults).
    """
    command = [str(executable_path(node)), '--ros-args']
    base = (config_dir or default_config_dir()) / f'{node}.yaml'
    if use_config and base.exists():
        command += ['--params-file', str(base)]
    if override_file is not None:
        command += ['--params-file', str(override_file)]
    return command


def parse_compose(text: str) -> tuple[tuple[str, ...], ...]:
    """A ``--compose`` value: a preset name or groups like ``sim+ekf,fdi+supervisor``.

    Raises:
        ValueError: an unknown node, a node in two groups, or an empty group.

    """
    from quadftc_ros.nodes.container import COMPOSABLE_NODES

    if text in COMPOSE_PRESETS:
        return COMPOSE_PRESETS[text]
    groups = tuple(tuple(name.strip() for name in group.split('+'))
                   for group in text.split(','))
    seen: set[str] = set()
    for group in groups:
        for name in group:
            if name not in COMPOSABLE_NODES:
                raise ValueError(f'--compose: unknown node {name!r} (presets: '
                                 f'{", ".join(COMPOSE_PRESETS)})')
            if name in seen:
                raise ValueError(f'--compose: {name!r} is in two groups')
            seen.add(name)
    return groups


def container_command(nodes: tuple[str, ...], override_files: dict[str, Path],
                      config_dir: Path | None = None) -> list[str]:
    """One process holding ``nodes`` (nodes/container.py) with every node's parameter files."""
    command = [sys.executable, '-m', 'quadftc_ros.nodes.container', *nodes, '--ros-args']
    for node in nodes:
        base = (config_dir or default_config_dir()) / f'{node}.yaml'
        if base.exists():
            command += ['--params-file', str(base)]
        if node in override_files:
            command += ['--params-file', str(override_files[node])]
    return command


def _processes(nodes: tuple[str, ...], compose: tuple[tuple[str, ...], ...] | None
               ) -> list[tuple[str, ...]]:
    """The graph's processes as groups of node names, in start order (recorder first)."""
    groups: list[tuple[str, ...]] = []
    placed: set[str] = set()
    for group in compose or ():
        members = tuple(n for n in group if n in nodes)
        if members:
            groups.append(members)
            placed.update(members)
    singles = [(n,) for n in nodes if n not in placed]
    recorder = [g for g in singles if g == ('recorder',)]
    return recorder + [g for g in singles if g != ('recorder',)] + groups


def recording_problem(summary_file: Path, exit_code: int | None,
                      log_path: Path | None = None) -> str | None:
    """Why a run's recording is incomplete, from the recorder's summary and exit; or None.

    Args:
        summary_file: the recorder's JSON summary (``summary_file`` parameter).
        exit_code: the recorder process's exit code (None: not known).
        log_path: the recorder's log, whose ``[recorder] closed {...}`` line stands in for
            a summary file that could not be written (e.g. on the same full disk).

    """
    import json

    try:
        report = json.loads(Path(summary_file).read_text())
    except (OSError, ValueError):
        report = None
    if report is None and log_path is not None:
        try:
            closed = [line.split(' closed ', 1)[1] for line in
                      Path(log_path).read_text(errors='replace').splitlines()
                      if line.startswith('[recorder] closed ')]
            report = json.loads(closed[-1]) if closed else None
        except (OSError, ValueError):
            report = None
    if isinstance(report, dict) and report.get('recording_error'):
        error = report['recording_error']
        return (f"{error.get('reason')}; at {float(report.get('failed_at_s', 0.0)):.2f} s "
                f"sim time; kept {error.get('messages_kept')} messages, "
                f"{error.get('bytes_kept')} B"
                + ('' if error.get('closed_cleanly') else
                   ' (not closed: readable to its last complete chunk)'))
    if report is None or exit_code not in (0, None):
        return (f'recorder exited with code {exit_code} without closing the bag (readable to '
                'its last complete chunk; python -m quadftc_ros.bag recover makes it whole)')
    return None


def _recorder_error_line(log_path: Path, returncode: int) -> str:
    """The recorder's own one-line start-up error (``[recorder] error: ...``) from its log."""
    try:
        lines = log_path.read_text(errors='replace').splitlines()
    except OSError:
        lines = []
    found = [line.split('error:', 1)[1].strip() for line in lines
             if line.startswith('[recorder] error:')]
    return found[-1] if found else f'the recorder exited with code {returncode} at start'


def _write_json(path: Path, data: dict) -> None:
    import json

    path.write_text(json.dumps(data, indent=1, sort_keys=True))


def run_scenario(scenario: Scenario, *, bag: Path | None, domain: int | None = None,
                 log_dir: Path | None = None, quiet: bool = False,
                 discovery_timeout_s: float = 30.0, nodes: tuple[str, ...] | None = None,
                 compose: tuple[tuple[str, ...], ...] | None = None,
                 rt_priority: int | None = None,
                 chain_first: bool | None = None) -> RunResult:
    """Run ``scenario`` end to end; returns how it ended (never leaves a process behind).

    ``compose``: groups of nodes that share one process each (``parse_compose``); the
    other nodes run as processes of their own (the default deployment). ``rt_priority``:
    run the graph's nodes SCHED_FIFO, the sim at this priority and the others below it
    (``RT_PRIORITY_OFFSET``; check it first with ``check_rt_priority``). ``chain_first``:
    without SCHED_FIFO, the nodes off the loop's critical path run at a higher niceness
    (``NICE_OFFSET``); default: in realtime mode.
    """
    if chain_first is None:
        chain_first = scenario.mode == 'realtime'
    log_dir = Path(log_dir or tempfile.mkdtemp(prefix=f'quadftc-{scenario.name}-'))
    log_dir.mkdir(parents=True, exist_ok=True)
    params = scenario.node_parameters()
    nodes = tuple(nodes or scenario.nodes())
    recorder_summary = log_dir / 'recorder.summary.json'
    if bag is not None:
        # Not resolve(): a link is the user's choice of where the data goes. The recorder
        # replaces an old bag itself (overwrite) and refuses an unwritable path at start.
        bag = Path(os.path.abspath(bag))
        bag.parent.mkdir(parents=True, exist_ok=True)
        params['recorder']['output'] = str(bag)
        params['recorder']['overwrite'] = True
        if not params['recorder'].get('summary_file'):
            params['recorder']['summary_file'] = str(recorder_summary)
        recorder_summary = Path(params['recorder']['summary_file'])
        recorder_summary.unlink(missing_ok=True)
    if bag is None:
        nodes = tuple(n for n in nodes if n != 'recorder')
    params['sim']['paused'] = True  # released once the whole chain is connected

    interrupted = {'flag': False}

    def _on_sigint(signum, frame):  # noqa: ARG001
        interrupted['flag'] = True

    # Ctrl-C, kill, and the terminal closing (SIGHUP: the children run in sessions of
    # their own and would not get it) all end the run in order.
    previous = {sig: signal.signal(sig, _on_sigint)
                for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    start_wall = time.monotonic()
    saved_environment = dict(os.environ)
    result = RunResult(scenario.label, bag, 1, 'not started', 0.0, 0.0, log_dir=log_dir)
    try:
        with isolated_domain(domain) as domain_id:
            env = graph_environment(domain_id)
            env[STATS_DIR_VARIABLE] = str(log_dir)  # nodes leave <node>.stats.json there
            # Even when quiet: it is what a live injection from another shell needs.
            print(f'   ROS_DOMAIN_ID={domain_id} (inject faults with: '
                  f'ROS_DOMAIN_ID={domain_id} quadftc fault --motor N --loss F)', flush=True)
            # The runner's own node joins the same private domain.
            os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID',
                                                   'ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                   'RMW_IMPLEMENTATION',
                                                   'AMENT_PREFIX_PATH')})
            from quadftc_ros.runner.monitor import GraphMonitor

            with ProcessGroup(env, log_dir) as group, GraphMonitor() as monitor:
                overrides = {node: write_parameter_file(log_dir / f'{node}.params.yaml',
                                                        node, params[node])
                             for node in nodes}
                process_of: dict[str, str] = {}
                for members in _processes(nodes, compose):
                    prefix = (rt_prefix(members, rt_priority) if rt_priority is not None
                              else nice_prefix(members, chain_first))
                    if len(members) == 1:
                        name = members[0]
                        group.start(name, prefix + node_command(name, overrides[name]))
                    else:
                        name = '+'.join(members)
                        group.start(name, prefix + container_command(members, overrides))
                    process_of.update({member: name for member in members})
                    if members == ('recorder',):
                        # Let the recorder subscribe before anything publishes.
                        monitor.wait_for_nodes(['recorder'], group, discovery_timeout_s,
                                               lambda: interrupted['flag'])
                monitor.wait_for_nodes(list(nodes), group, discovery_timeout_s,
                                       lambda: interrupted['flag'])
                connections = [c for c in CHAIN_CONNECTIONS
                               if all(n in nodes for n in c[1] + c[2])]
                monitor.wait_for_connections(connections, group, discovery_timeout_s,
                                             lambda: interrupted['flag'])
                if 'recorder' in nodes:
                    monitor.wait_for_recorder(group, discovery_timeout_s,
                                              lambda: interrupted['flag'])
                if process_of.get('recorder') == 'recorder':
                    # From here a recorder that stops (disk full, a bug, a kill) costs the
                    # recording, not the flight: the summary says so at the end.
                    group.expected_exit.add('recorder')
                monitor.release_sim()
                released = time.monotonic()
                step_s = 1.0 / float(params['sim'].get(
                    'output_rate_hz', load_node_parameters('sim').get('output_rate_hz', 100.0)))
                reason = monitor.follow(scenario, group, quiet=quiet,
                                        stop=lambda: interrupted['flag'], step_s=step_s)
                result.run_wall_s = time.monotonic() - released
                if reason in ('completed', 'landed') and scenario.mode == 'lockstep':
                    # The sim holds its last step: let every node publish its outputs of
                    # it, so that the bag ends at the same step in every topic.
                    monitor.wait_for_last_step(nodes, group, step_s,
                                               timeout_s=max(10.0, 2 * scenario.step_timeout_s))
                problems = run_problems(monitor.mode_events,
                                        [(f.t, f.motor) for f in scenario.faults],
                                        monitor.applied_loss, step_s)
                problems += monitor.foreign_problems()
                if monitor.sim_status.get('collision'):
                    # The sim has no contact with shapes: flying into one is only reported.
                    problems.append(f"collision ({monitor.sim_status['collision']})")
                result.problems = problems
                clean = reason in ('completed', 'landed') and not problems
                result.reason = reason if not problems else f'{reason} with ' + '; '.join(
                    problems)
                result.exit_code = 0 if clean else 1
                result.sim_time_s = monitor.sim_time
                result.modes = list(monitor.modes)
                # Let the last status arrive, then keep what the run measured.
                _write_json(log_dir / 'sim_status.json', monitor.sim_status)
                _write_json(log_dir / 'cpu_seconds.json', group.cpu_seconds())
                # Simulator first (no more data), recorder last (it closes the bag).
                first = process_of.get('sim', 'sim')
                order = [first] + [p for p in dict.fromkeys(process_of.values())
                                   if p not in (first, 'recorder')]
                codes = group.stop_all(order=order)
                if 'recorder' in process_of:
                    result.recording_error = recording_problem(
                        recorder_summary, codes.get(process_of['recorder']),
                        log_dir / f"{process_of['recorder']}.log")
                if result.recording_error and result.exit_code == 0:
                    result.exit_code = RECORDING_INCOMPLETE
    except NodeCrashedError as crash:
        if crash.name == 'recorder':
            # Only possible before the release (expected to exit after): the recorder
            # refused its bag path (unwritable folder, full disk). One line, no flight.
            refusal = _recorder_error_line(log_dir / 'recorder.log', crash.returncode)
            result.exit_code = 2
            result.reason = f'recording refused: {refusal}'
            print(f'quadftc run: cannot record: {refusal}', file=sys.stderr)
        else:
            result.exit_code = 3
            result.crashed = crash.name
            result.reason = f'node {crash.name} crashed with exit code {crash.returncode}'
            # The sim time the run reached (GraphMonitor.check), which the end line reports.
            result.sim_time_s = float(getattr(crash, 'sim_time_s', result.sim_time_s))
            print(f'\n{crash}', file=sys.stderr)
    except KeyboardInterrupt:
        result.reason = 'interrupted'
        result.exit_code = 130
    except TimeoutError as error:
        result.exit_code = 4
        result.reason = str(error)
    finally:
        os.environ.clear()
        os.environ.update(saved_environment)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        result.wall_time_s = time.monotonic() - start_wall
    if interrupted['flag'] and result.reason not in ('completed', 'landed'):
        result.reason = 'interrupted (Ctrl-C)'
        result.exit_code = 130
    return result
