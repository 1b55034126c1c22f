"""docs/parameters.md's tables are generated from the code (tools/parameter_table.py)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

TOOL = Path(__file__).resolve().parents[2] / 'tools' / 'parameter_table.py'


def _tool():
    spec = importlib.util.spec_from_file_location('parameter_table', TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_parameter_doc_is_current_with_the_code():
    tool = _tool()
    text = tool.DOC.read_text(encoding='utf-8')
    assert tool.current(text) == text, 'run python tools/parameter_table.py'


def test_the_table_lists_every_parameter_of_every_node_with_its_safe_range():
    tool = _tool()
    rendered = tool.render()
    for node, specs in tool.node_tables().items():
        assert f'### `{node}`' in rendered
        for spec in specs:
            assert f'| `{spec.name}` |' in rendered, (node, spec.name)
    # The four of issue 17.3 carry their safe range.
    for row in ('| `torque_limit` | N m | [2, 2, 0.4] | [1e-06, 100]; length 3 | [0.3814, 2.502]',
                '| `gyro_std` | rad/s | 0.003 | [1e-06, 1] | [0.001, 0.009]',
                '| `mode` |  | lockstep | lockstep \\| realtime | - |  | read-only |',
                '| `mission.waypoints` | m, map | [0, 0, 6, 20, 0, 6, 20, 20, 6] | - | '
                '[-100, 100] [-100, 100] [0, 120]'):
        assert row in rendered, row
