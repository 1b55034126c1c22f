"""Generate the parameter tables of docs/parameters.md from the nodes' own ParamSpec tables.

Usage: ``python tools/parameter_table.py`` rewrites the generated part of docs/parameters.md
(between the BEGIN/END markers); ``--check`` exits 1 when the doc is not current
(test/core/test_parameters_doc.py runs it, so the doc cannot drift from the code).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from quadftc_ros.core import live_limits  # noqa: E402
from quadftc_ros.core.param_files import load_node_parameters  # noqa: E402
from quadftc_ros.nodes.help import format_value  # noqa: E402

DOC = ROOT / 'docs' / 'parameters.md'
BEGIN = '<!-- BEGIN GENERATED: tools/parameter_table.py -->'
END = '<!-- END GENERATED -->'


def node_tables() -> dict[str, tuple]:
    """{node name: its ParamSpecs, in declaration order} for every executable's node."""
    from quadftc_ros.entry_points import NODE_EXECUTABLES
    from quadftc_ros.nodes.help import parameter_table

    return {name: parameter_table(name, with_rclpy=False) for name in NODE_EXECUTABLES}


#: Parameters bounded by a whole-table rule (in the node's own world): the rule's bound.
TABLE_BOUNDS = {('sim', 'initial_position'): 'waypoints',
                ('supervisor', 'mission.waypoints'): 'waypoints'}


def _when(node: str, spec) -> str:
    """When a change takes effect."""
    if spec.read_only:
        return 'read-only'
    if node == 'sim':
        from quadftc_ros.nodes.sim_params import LIVE_PARAMETERS

        return 'live' if spec.name in LIVE_PARAMETERS else 'next /sim/reset'
    if node == 'supervisor':
        from quadftc_ros.nodes.supervisor_params import STARTUP_ONLY

        if spec.name in STARTUP_ONLY:
            return 'refused live'
        return 'live' if spec.name in ('marker_period', 'input_timeout') else 'next episode'
    return 'live'


def _unit(description: str) -> str:
    found = re.findall(r'\[([^\[\]]*)\]', description)
    if not found:
        return ''
    unit = found[-1]
    # '[m, map]' -> 'm, map'; a range like '[lo, hi)' or '[0, 1]' is no unit.
    numeric_range = re.fullmatch(r'[-+\d.e]+, [-+\d.e]+', unit)
    return '' if unit.startswith(('lo', '"')) or numeric_range else unit


def _declared(spec) -> str:
    parts = []
    if spec.minimum is not None or spec.maximum is not None:
        low = '-inf' if spec.minimum is None else format_value(spec.minimum)
        high = 'inf' if spec.maximum is None else format_value(spec.maximum)
        parts.append(f'[{low}, {high}]')
    if spec.choices:
        parts.append(' \\| '.join(spec.choices))
    if spec.length is not None:
        parts.append(f'length {spec.length}')
    return '; '.join(parts) or '-'


def _cell(text: str) -> str:
    return text.replace('|', '\\|')


def render() -> str:
    """The generated part of docs/parameters.md (between the markers, without them)."""
    ctx = live_limits.default_context()
    lines = []
    for node, specs in node_tables().items():
        try:
            shipped = load_node_parameters(node)
        except ValueError:
            shipped = {}
        lines += [f'### `{node}`', '',
                  '| parameter | unit | value (config/) | declared range | safe range | '
                  'where the safe range comes from | change |',
                  '|---|---|---|---|---|---|---|']
        for spec in specs:
            value = shipped.get(spec.name, spec.default)
            rule = spec.limit or TABLE_BOUNDS.get((node, spec.name))
            if rule is not None:
                safe = live_limits.describe(rule, ctx)
                source = live_limits.RULES[rule].source
                if spec.limit is None:
                    safe += ' (open_field)'
                    source += ' (the world the node flies in)'
            else:
                safe, source = '-', ''
            lines.append(f'| `{spec.name}` | {_cell(_unit(spec.description))} | '
                         f'{_cell(format_value(value))} | {_declared(spec)} | {safe} | '
                         f'{_cell(source)} | {_when(node, spec)} |')
        rule = live_limits.TABLE_RULES.get(node)
        if rule is not None:
            doc = (rule.__doc__ or '').strip().splitlines()[0]
            lines += ['', f'Whole-table rule (`live_limits.TABLE_RULES[{node!r}]`): {doc}']
        lines.append('')
    return '\n'.join(lines).rstrip() + '\n'


def current(text: str) -> str:
    """``text`` (the doc) with its generated part replaced by ``render()``."""
    start, end = text.index(BEGIN) + len(BEGIN), text.index(END)
    return text[:start] + '\n' + render() + text[end:]


def main(argv: list[str] | None = None) -> int:
    """Rewrite the doc, or with --check say whether it is current (exit 1 if not)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--check', action='store_true', help='exit 1 if the doc is stale')
    args = parser.parse_args(argv)
    text = DOC.read_text(encoding='utf-8')
    new = current(text)
    if args.check:
        if new != text:
            print(f'{DOC} is not current: run python tools/parameter_table.py',
                  file=sys.stderr)
            return 1
        return 0
    DOC.write_text(new, encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
