"""`quadftc`: the command for people. Subcommands: run, campaign, analyze, fault, list, ...

Also calibrate-fdi.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

__all__ = ['main']


def _duration(text: str) -> float:
    """--duration: a finite number of seconds > 0 (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f'must be a number of seconds > 0, got {text!r}')
    return value


def _cmd_list(args: argparse.Namespace) -> int:
    from quadftc_ros.core.airframe import default_config_dir
    from quadftc_ros.runner.scenario import load_scenario

    for path in sorted((default_config_dir() / 'scenarios').glob('*.yaml')):
        scenario = load_scenario(str(path))
        print(f'{path.stem:<26} {scenario.description}')
    return 0


def _bag_for(run_label: str, requested: str | None, several: bool) -> Path:
    if requested is None:
        return Path('out') / (run_label.replace('/', '_') + '.mcap')
    path = Path(requested)
    if several:
        variant = run_label.split('/', 1)[1] if '/' in run_label else run_label
        path = path.with_name(f'{path.stem}_{variant}{path.suffix or ".mcap"}')
    return path


def _print_summary(bag: Path) -> None:
    try:
        from quadftc_ros.analysis import main as analyze_main
    except ImportError:
        print(f'(analysis not available; bag at {bag})')
        return
    analyze_main([str(bag)])


def _cmd_run(args: argparse.Namespace) -> int:
    from quadftc_ros.runner.graph import check_rt_priority, parse_compose, run_scenario
    from quadftc_ros.runner.scenario import ScenarioError, load_scenario

    replay_row = None
    try:
        if args.from_campaign is not None:
            if args.scenario is not None or args.row is None:
                raise ScenarioError('--from-campaign TABLE takes --row N and no scenario name')
            from quadftc_ros.campaign.replay import scenario_for_row

            try:
                scenario, replay_row = scenario_for_row(args.from_campaign, args.row,
                                                        mode=args.mode or 'lockstep')
            except (KeyError, OSError) as error:
                message = error.args[0] if isinstance(error, KeyError) and error.args \
                    else error
                raise ScenarioError(f'--from-campaign: {message}') from None
        elif args.scenario is None or args.row is not None:
            raise ScenarioError('name a scenario, or --from-campaign TABLE --row N')
        else:
            scenario = load_scenario(args.scenario)
        compose = parse_compose(args.compose) if args.compose else None
        if args.rt_priority is not None:
            check_rt_priority(args.rt_priority)
        runs = scenario.expand()
        if args.no_faults:
            runs = [run.without_faults() for run in runs]
        if args.mode:
            for run in runs:
                run.mode = args.mode
        if args.duration is not None:
            for run in runs:
                run.duration_s = args.duration
        for run in runs:
            # Every run's node parameters, with the options applied, are checked by the
            # nodes' rules before the first process starts (one line, exit 2).
            run.node_parameters()
    except (ScenarioError, ValueError) as error:
        print(f'quadftc run: {error}', file=sys.stderr)
        return 2
    from quadftc_ros.nodes.dds_profile import (
        RUNNER_ENCLAVE,
        SECURITY_REFUSED_EXIT_CODE,
        prepare_command,
    )

    # Loopback DDS for the runner's own node and (graph_environment) every node; with
    # ROS_SECURITY_ENABLE=true, refused here in one line before any node is started.
    refusal = prepare_command(RUNNER_ENCLAVE)
    if refusal is not None:
        print(f'quadftc run: refused to start: {refusal}', file=sys.stderr)
        return SECURITY_REFUSED_EXIT_CODE
    if not args.no_bag:
        from quadftc_ros.bag.writer import BagWriterError, check_writable

        for run in runs:  # before any flight: a bag that cannot be written is refused
            try:
                check_writable(_bag_for(run.label, args.bag, len(runs) > 1))
            except BagWriterError as error:
                print(f'quadftc run: {error}', file=sys.stderr)
                return 2
    exit_code = 0
    for run in runs:
        bag = None if args.no_bag else _bag_for(run.label, args.bag, len(runs) > 1)
        faults = ', '.join(f'{100 * f.loss:.0f} % on motor {f.motor} at {f.t:g} s'
                           for f in run.faults) or 'none scheduled'
        print(f'== {run.label}: {run.description}\n   mode {run.mode}, {run.duration_s:g} s, '
              f'rate loop {run.rate_loop}, faults: {faults}', flush=True)
        result = run_scenario(run, bag=bag, domain=args.domain_id, quiet=args.quiet,
                              log_dir=Path(args.log_dir) / run.label.replace('/', '_')
                              if args.log_dir else None, compose=compose,
                              rt_priority=args.rt_priority,
                              chain_first=False if args.equal_nice else None)
        print(f'   ended: {result.reason} after {result.sim_time_s:.2f} s sim time in '
              f'{result.wall_time_s:.1f} s wall ({result.real_time_factor:.1f}x real time); '
              f'logs in {result.log_dir}', flush=True)
        if result.modes:
            print('   modes: ' + ' -> '.join(m.split(':')[0] for m in result.modes))
        if result.recording_error:
            # The flight's verdict above stands; the bag is incomplete (exit code 5).
            print(f'   recording stopped: {result.recording_error}', flush=True)
        recorded = bag is not None and (bag.is_dir() or (bag.is_file() and bag.stat().st_size))
        if recorded:
            print(f'   bag: {bag} ({bag.stat().st_size / 1e6:.1f} MB)')
            _print_summary(bag)
        if replay_row is not None:
            agrees = _print_replay(bag if recorded else None, result.modes, replay_row)
            if not agrees and result.exit_code == 0:
                exit_code = 6
        if result.exit_code != 0 and exit_code == 0:
            exit_code = result.exit_code
        if result.exit_code == 130:
            break
    return exit_code


def _print_replay(bag: Path | None, modes: list[str], row: dict) -> bool:
    """The campaign row's headless outcome beside the graph's; True when they agree."""
    from quadftc_ros.campaign.replay import compare, format_checks, graph_figures

    print(f'   campaign row {row["run"]} (headless, seed {row["seed"]}): '
          f'{row.get("mode_sequence") or row.get("final_mode")}')
    if bag is None:
        # Without a bag only the modes the runner saw can be compared.
        seen: list[str] = []
        for text in modes:
            mode = text.split(':')[0].strip()
            if not seen or seen[-1] != mode:
                seen.append(mode)
        graph = ' '.join(seen)
        same = row.get('mode_sequence') is None or graph == row['mode_sequence']
        print(f'   modes: graph {graph!r}, row {row.get("mode_sequence")!r}: '
              f'{"same" if same else "DIFFER"} (record a bag for the other figures)')
        return same
    checks = compare(graph_figures(bag), row)
    print(format_checks(checks))
    differ = [c.name for c in checks if not c.agrees]
    print('   graph and campaign row agree' if not differ else
          f'   graph and campaign row DIFFER in: {", ".join(differ)}')
    return not differ


def _workers(text: str) -> int:
    """--workers: an integer >= 1 (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be an integer >= 1, got {text!r}')
    return value


def _scheduler(text: str) -> str:
    """--scheduler: tcp://HOST:PORT (argparse type)."""
    host, _, port = text.removeprefix('tcp://').rpartition(':')
    if not text.startswith('tcp://') or not host or not port.isdigit():
        raise argparse.ArgumentTypeError(f'must be tcp://HOST:PORT, got {text!r}')
    return text


def _cmd_campaign(args: argparse.Namespace) -> int:
    from quadftc_ros.campaign.spec import CampaignError, load_campaign

    try:
        campaign = load_campaign(args.spec)
    except CampaignError as error:
        print(f'quadftc campaign: {error}', file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path('out') / 'campaigns' / campaign.name
    from quadftc_ros.campaign.run import run_campaign

    if not args.quiet:
        where = args.scheduler or f'{args.workers or os.cpu_count()} local workers'
        print(f'== campaign {campaign.name}: {len(campaign.runs)} runs of '
              f'{campaign.scenario_name} on {where}; results in {out}', flush=True)
    try:
        result = run_campaign(campaign, out, workers=args.workers, scheduler=args.scheduler,
                              resume=args.resume, quiet=args.quiet)
    except (FileExistsError, ConnectionError, CampaignError) as error:
        print(f'quadftc campaign: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'\nquadftc campaign: interrupted; the rows done are in {out / "results.parquet"} '
              '(--resume continues)', file=sys.stderr)
        return 130
    values = result.summary
    print(f'   {values["runs"]} runs ({result.ran} run now, {result.skipped} from the table), '
          f'{values["errors"]} errors, {values["wall_time_s"]:.1f} s wall on '
          f'{result.workers} workers')
    print(f'   table {out / "results.parquet"}, summary {out / "summary.json"}, plots in {out}')
    return 1 if values['errors'] else 0


def _cmd_analyze(args: argparse.Namespace, rest: list[str]) -> int:
    from quadftc_ros.analysis import main as analyze_main

    return int(analyze_main(rest) or 0)


def _cmd_fault(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.node import Node

    from quadftc_ros.nodes.dds_profile import (
        ENCLAVE_PREFIX,
        SECURITY_REFUSED_EXIT_CODE,
        prepare_command,
    )
    from quadftc_ros.runner.monitor import get_remote_parameters, set_remote_parameters

    if args.domain_id is not None:
        os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)
    if not 1 <= args.motor <= 4:
        print('quadftc fault: --motor must be 1..4', file=sys.stderr)
        return 2
    refusal = prepare_command(f'{ENCLAVE_PREFIX}/fault')  # loopback DDS; security or refuse
    if refusal is not None:
        print(f'quadftc fault: refused to start: {refusal}', file=sys.stderr)
        return SECURITY_REFUSED_EXIT_CODE
    rclpy.init(args=[])
    node = Node('quadftc_fault')
    try:
        current = get_remote_parameters(node, args.node, ['motor_loss'], args.timeout)
        loss = list(current[0].double_array_value) if current else [0.0] * 4
        if len(loss) != 4:
            loss = [0.0] * 4
        loss[args.motor - 1] = args.loss
        ok, reason = set_remote_parameters(node, args.node, {'motor_loss': loss},
                                           args.timeout)[0]
    except TimeoutError as error:
        print(f'quadftc fault: {error} (is a graph running on ROS_DOMAIN_ID='
              f'{os.environ.get("ROS_DOMAIN_ID", "0")}?)', file=sys.stderr)
        return 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    if not ok:
        print(f'quadftc fault: rejected: {reason}', file=sys.stderr)
        return 1
    print(f'motor_loss = {loss}')
    return 0


def _cmd_calibrate(args: argparse.Namespace, rest: list[str]) -> int:
    from quadftc_ros.tools.calibrate_fdi import main as calibrate_main

    return int(calibrate_main(rest) or 0)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `quadftc` command."""
    parser = argparse.ArgumentParser(prog='quadftc', description=__doc__)
    sub = parser.add_subparsers(dest='command', required=True)
    run = sub.add_parser('run', help='run a scenario as a graph of node processes')
    run.add_argument('scenario', nargs='?',
                     help='name under config/scenarios/ or a YAML path')
    run.add_argument('--from-campaign', metavar='TABLE',
                     help="a campaign's results.parquet: run its row --row N through the "
                          'graph and compare with the row (docs/campaigns.md; exit 6 when '
                          'they differ)')
    run.add_argument('--row', type=int, metavar='N', help='the run index of --from-campaign')
    run.add_argument('--bag', help='MCAP output path (default out/<scenario>.mcap)')
    run.add_argument('--no-bag', action='store_true', help='do not record')
    run.add_argument('--mode', choices=('lockstep', 'realtime'))
    run.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID (default: a free one)')
    run.add_argument('--no-faults', action='store_true',
                     help='remove the fault schedule (inject live with `quadftc fault`)')
    run.add_argument('--duration', type=_duration, help='override the duration [s, > 0]')
    run.add_argument('--log-dir', help='where node logs go (default a temp dir)')
    run.add_argument('--quiet', action='store_true', help='no progress line')
    run.add_argument('--compose', metavar='GROUPS',
                     help="nodes sharing a process: 'two-process' (critical chain | outer "
                          "loops), 'one-process', or groups like sim+ekf,fdi+supervisor "
                          '(default: every node its own process)')
    run.add_argument('--rt-priority', type=int, metavar='N',
                     help='run the nodes SCHED_FIFO (realtime onboard use): the sim at N, '
                          'ekf and rate loop at N-5, the others at N-10/N-15, the recorder '
                          'at normal priority; N in [16, 99]')
    run.add_argument('--equal-nice', action='store_true',
                     help='realtime without --rt-priority: every node at the same niceness '
                          '(default: the nodes off the loop\'s critical path at a higher '
                          'niceness, see docs/architecture.md)')
    campaign = sub.add_parser('campaign', help='run a Monte-Carlo campaign on Dask '
                              '(docs/campaigns.md)')
    campaign.add_argument('spec', help='name under config/campaigns/ or a YAML path')
    campaign.add_argument('--out', help='results folder (default out/campaigns/<name>)')
    campaign.add_argument('--workers', type=_workers,
                          help='local worker processes (default: one per core)')
    campaign.add_argument('--scheduler', type=_scheduler, metavar='tcp://HOST:PORT',
                          help='join a running Dask scheduler instead of a local cluster')
    campaign.add_argument('--resume', action='store_true',
                          help='keep the rows already in the table, run the others')
    campaign.add_argument('--quiet', action='store_true', help='no progress line')
    sub.add_parser('list', help='list the scenarios')
    sub.add_parser('analyze', help='metrics and plots of a bag (see quadftc analyze -h)',
                   add_help=False)
    fault = sub.add_parser('fault', help='inject a fault into a running sim')
    fault.add_argument('--motor', type=int, required=True, help='motor 1..4')
    fault.add_argument('--loss', type=float, required=True, help='thrust loss 0..1')
    fault.add_argument('--domain-id', type=int, help='the running graph\'s ROS_DOMAIN_ID')
    fault.add_argument('--node', default='sim', help='simulator node name')
    fault.add_argument('--timeout', type=float, default=5.0, help='service timeout [s]')
    sub.add_parser('calibrate-fdi', help='measure the FDI table (see -h)', add_help=False)
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == 'analyze':
        return _cmd_analyze(argparse.Namespace(), argv[1:])
    if argv and argv[0] == 'calibrate-fdi':
        return _cmd_calibrate(argparse.Namespace(), argv[1:])
    args = parser.parse_args(argv)
    handlers = {'run': _cmd_run, 'campaign': _cmd_campaign, 'list': _cmd_list,
                'fault': _cmd_fault}
    return handlers[args.command](args)


if __name__ == '__main__':
    sys.exit(main())
