"""The package's executables: one table shared by setup.py and the venv layout installer."""

__all__ = ['NODE_EXECUTABLES', 'CLI_EXECUTABLES']

#: ``ros2 run quadftc_ros NAME`` executables -> ``module:function`` (GRAPH.md, Fixed).
NODE_EXECUTABLES: dict[str, str] = {
    'sim': 'quadftc_ros.nodes.sim:main',
    'ekf': 'quadftc_ros.nodes.ekf:main',
    'fdi': 'quadftc_ros.nodes.fdi:main',
    'rate_controller': 'quadftc_ros.nodes.rate_controller:main',
    'attitude_controller': 'quadftc_ros.nodes.attitude_controller:main',
    'position_controller': 'quadftc_ros.nodes.position_controller:main',
    'supervisor': 'quadftc_ros.nodes.supervisor:main',
    'recorder': 'quadftc_ros.nodes.recorder:main',
    'replay': 'quadftc_ros.nodes.replay:main',
}

#: Commands for people, installed on PATH (``<prefix>/bin``).
CLI_EXECUTABLES: dict[str, str] = {
    'quadftc': 'quadftc_ros.cli:main',
}
