"""The graph's own description: who publishes and who reads each per-step topic.

One place for what the runner, the test fixture and the nodes know about the graph's
wiring: the chain connections the runner waits for before it releases the sim, and the
single writer of every control, estimate and sensor topic, which every reader checks
(docs/reliability.md, "Single-writer topics"). No rclpy here: the nodes pass what the ROS
graph says (``Node.get_publishers_info_by_topic``) as plain (name, namespace) pairs.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ['CHAIN_CONNECTIONS', 'SINGLE_WRITERS', 'foreign_publishers', 'qualified_name']

#: (topic, nodes that must publish it, nodes that must subscribe to it) for the chain.
CHAIN_CONNECTIONS = (
    ('/sim/imu', ('sim',), ('ekf',)),
    ('/ekf/odom', ('ekf',), ('rate_controller', 'attitude_controller', 'position_controller',
                             'fdi', 'supervisor')),
    ('/control/motor_command', ('rate_controller',), ('sim',)),
    ('/control/rate_setpoint', ('attitude_controller',), ('rate_controller',)),
    ('/control/attitude_setpoint', ('position_controller',), ('attitude_controller',)),
    ('/aela/setpoint', ('supervisor',), ('position_controller',)),
    ('/fdi/status', ('fdi',), ('rate_controller', 'supervisor')),
    ('/control/wrench', ('rate_controller',), ('fdi',)),
)

#: Topic (relative to the graph's namespace) -> the node names allowed to write it. Exactly
#: one of them may publish at a time: ``replay`` stands in for the sim when a bag is played
#: into estimator and FDI (docs/recording.md), never next to a live sim.
_SIM = ('sim', 'replay')
SINGLE_WRITERS: dict[str, tuple[str, ...]] = {
    '/sim/imu': _SIM, '/sim/position': _SIM, '/sim/velocity': _SIM,
    '/sim/motor_speeds': _SIM, '/sim/ground_truth': _SIM, '/sim/episode': _SIM,
    '/sim/wind': _SIM,
    '/ekf/odom': ('ekf', 'replay'),
    '/fdi/status': ('fdi', 'replay'),
    '/control/wrench': ('rate_controller', 'replay'),
    '/control/motor_command': ('rate_controller',),
    '/control/rate_setpoint': ('attitude_controller',),
    '/control/attitude_setpoint': ('position_controller',),
    '/aela/setpoint': ('supervisor',),
}


def qualified_name(name: str, namespace: str) -> str:
    """'/ns/name' of a node ('/name' in the root namespace)."""
    return f'{namespace.rstrip("/")}/{name}'


def foreign_publishers(topic: str, publishers: Iterable[tuple[str, str]],
                       namespace: str = '/') -> list[str]:
    """The publishers of ``topic`` that break its single-writer rule, as '/ns/node' names.

    Args:
        topic: the topic as the graph names it (without the graph's namespace).
        publishers: (node name, node namespace) of every publisher the ROS graph lists.
        namespace: the graph's namespace (the reader's own).

    Returns:
        [] for a topic without a rule, or when at most one publisher is there and it is an
        allowed node of this namespace; else every publisher that is not the first allowed
        one (a node of another name or namespace, or a second allowed one).

    """
    allowed = SINGLE_WRITERS.get(topic)
    if allowed is None:
        return []
    names = [qualified_name(name, ns) for name, ns in publishers]
    genuine = [qualified_name(name, namespace) for name in allowed]
    keep = next((n for n in names if n in genuine), None)
    foreign = list(names)
    if keep is not None:
        foreign.remove(keep)
    return sorted(foreign)
