"""Several of the graph's nodes in one process (composition), as a ROS 2 component container.

``python -m quadftc_ros.nodes.container sim ekf rate_controller --ros-args --params-file ...``
builds each named node in one process on one events executor. Every node keeps its own name,
parameters, topics and services, exactly as when it runs alone; the parameter files are
keyed by node name (``/<node>: ros__parameters:``), so passing every file to the process
gives each node its own. Messages between nodes of one process stay inside it (Fast DDS
intra-process delivery): no shared-memory transport, no wake-up of another process, which
is what a message between processes mostly costs on a small machine. The runner's
``--compose`` option starts the graph this way (docs/architecture.md, "Performance").
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Sequence

from quadftc_ros.entry_points import NODE_EXECUTABLES

__all__ = ['COMPOSABLE_NODES', 'node_class', 'main']

#: node name -> 'module:Class' of the nodes a container can hold.
COMPOSABLE_NODES: dict[str, str] = {
    'sim': 'quadftc_ros.nodes.sim:SimNode',
    'ekf': 'quadftc_ros.nodes.ekf:EkfNode',
    'fdi': 'quadftc_ros.nodes.fdi:FdiNode',
    'rate_controller': 'quadftc_ros.nodes.rate_controller:RateControllerNode',
    'attitude_controller': 'quadftc_ros.nodes.attitude_controller:AttitudeControllerNode',
    'position_controller': 'quadftc_ros.nodes.position_controller:PositionControllerNode',
    'supervisor': 'quadftc_ros.nodes.supervisor:SupervisorNode',
    'recorder': 'quadftc_ros.nodes.recorder:Recorder',
}


def node_class(name: str) -> Callable[[], object]:
    """The node class of executable ``name`` (ValueError for one that cannot be composed)."""
    if name not in COMPOSABLE_NODES:
        known = ', '.join(sorted(COMPOSABLE_NODES))
        raise ValueError(f'cannot compose {name!r}: one of {known}')
    module, attribute = COMPOSABLE_NODES[name].split(':')
    return getattr(importlib.import_module(module), attribute)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: node names, then ``--ros-args ...`` for all of them."""
    argv = list(sys.argv[1:] if argv is None else argv)
    split = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    names, ros_args = argv[:split], argv[split:]
    if not names or any(name.startswith('-') for name in names):
        print('usage: python -m quadftc_ros.nodes.container NODE [NODE ...] '
              '[--ros-args ...]', file=sys.stderr)
        return 2
    if len(set(names)) != len(names):
        print(f'a node is named twice: {names}', file=sys.stderr)
        return 2
    try:
        classes = [node_class(name) for name in names]
    except ValueError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    from quadftc_ros.nodes.common import run_nodes

    return run_nodes(classes, ['container', *ros_args])


assert set(COMPOSABLE_NODES) <= set(NODE_EXECUTABLES)

if __name__ == '__main__':
    sys.exit(main())
