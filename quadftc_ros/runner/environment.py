"""Environment for a graph of node processes: loopback DDS, own domain, ament prefix."""

from __future__ import annotations

import contextlib
import os
import random
import sys
from collections.abc import Iterator
from pathlib import Path

from domain_coordinator import domain_id as reserve_domain_id

from quadftc_ros.nodes.dds_profile import (
    PROFILE_VARIABLE,
    RUNNER_ENCLAVE,
    apply_loopback_profile,
)

__all__ = ['graph_environment', 'isolated_domain', 'venv_prefix', 'executable_path']

PACKAGE_NAME = 'quadftc_ros'


def venv_prefix() -> Path:
    """The install prefix holding lib/quadftc_ros/ (the running interpreter's venv)."""
    return Path(sys.prefix)


def executable_path(name: str, prefix: Path | None = None) -> Path:
    """``<prefix>/lib/quadftc_ros/NAME``: exactly what ``ros2 run quadftc_ros NAME`` runs."""
    path = (prefix or venv_prefix()) / 'lib' / PACKAGE_NAME / name
    if not path.exists():
        raise FileNotFoundError(f'{path} not found: run `make venv` to install the package')
    return path


def graph_environment(domain: int, base: dict[str, str] | None = None) -> dict[str, str]:
    """Child environment: ROS_DOMAIN_ID, discovery, Fast DDS, this install's ament prefix.

    Discovery is LOCALHOST unless the caller's environment already names another range,
    and then Fast DDS is bound to 127.0.0.1 by the package's loopback profile unless the
    caller has a profiles file of their own (nodes/dds_profile.py; each node applies the
    same rule itself, so this only makes it visible in the child's environment). Built from
    ``os.environ`` (no ``base``), the profile and range are also set in ``os.environ``, for
    the caller's own node.
    """
    env = dict(os.environ if base is None else base)
    env['ROS_DOMAIN_ID'] = str(domain)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    if apply_loopback_profile(env) and base is None:
        # The caller's own node (the runner's monitor, a benchmark's probe) joins the graph
        # with the same transports. run_scenario copies the range into os.environ anyway,
        # and SYSTEM_DEFAULT without the profile would mean Fast DDS's defaults; it
        # restores os.environ after the run.
        for name in (PROFILE_VARIABLE, 'ROS_AUTOMATIC_DISCOVERY_RANGE'):
            os.environ[name] = env[name]
        os.environ.pop('ROS_LOCALHOST_ONLY', None)
    if env.get('ROS_SECURITY_ENCLAVE_OVERRIDE') == RUNNER_ENCLAVE:
        # The runner's own enclave (cli.py): each node takes its own (/quadftc_ros/<node>).
        del env['ROS_SECURITY_ENCLAVE_OVERRIDE']
    prefix = str(venv_prefix())
    paths = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if prefix not in paths:
        paths.insert(0, prefix)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(paths)
    env['PYTHONUNBUFFERED'] = '1'
    # Small matrices, many processes on few cores: BLAS worker threads only add contention
    # (an EKF step costs 2.15 ms of CPU with OpenBLAS threads, 0.42 ms without).
    for name in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
        env.setdefault(name, '1')
    return env


class _RandomStart:
    """Domain selector starting at a random id so parallel runs rarely collide on the first try."""

    def __init__(self) -> None:
        self._value = random.randrange(100)

    def __call__(self) -> int:
        value = (self._value % 100) + 1
        self._value += 1
        return value


@contextlib.contextmanager
def isolated_domain(requested: int | None = None) -> Iterator[int]:
    """Reserve a ROS_DOMAIN_ID (1-100) no other coordinated graph on this machine uses."""
    if requested is not None:
        if not 0 <= requested <= 232:
            raise ValueError(f'ROS_DOMAIN_ID must be in [0, 232], got {requested}')
        yield requested
        return
    with reserve_domain_id(_RandomStart()) as domain:
        yield domain
