"""Security that fails closed (issue 17, point 2): refused in one line, exit code 78.

A node or the runner asked for DDS security that cannot be enforced refuses to start, with
one line on stderr and exit code 78.

Real processes: the installed ``sim`` executable (what ``ros2 run quadftc_ros sim`` runs)
and the ``quadftc run`` runner. The pip Fast DDS has no security plugins, so even a keystore
laid out for the node's enclave is refused, by the rmw itself ("doesn't have the security
libraries"); on a ROS install with the plugins that same empty keystore is refused for its
missing certificates (Enforce). Nothing here reaches the network: each process stops
before (or while) creating its DDS participant.
"""

import subprocess
import sys

import pytest

from quadftc_ros.nodes.dds_profile import SECURITY_REFUSED_EXIT_CODE, enclave_for
from quadftc_ros.runner.environment import executable_path, graph_environment, isolated_domain

CLI = 'import sys; from quadftc_ros.cli import main; sys.exit(main())'


@pytest.fixture
def secure_env():
    """A graph environment (own domain, loopback) with ROS_SECURITY_ENABLE=true."""
    with isolated_domain() as domain:
        env = graph_environment(domain)
        for name in [k for k in env if k.startswith('ROS_SECURITY_')]:
            del env[name]
        env['ROS_SECURITY_ENABLE'] = 'true'
        yield env


def _keystore(tmp_path, *enclaves: str):
    """A keystore folder with (empty) enclave folders, as `ros2 security` lays them out."""
    keystore = tmp_path / 'keystore'
    for enclave in enclaves:
        (keystore / 'enclaves' / enclave.strip('/')).mkdir(parents=True)
    return keystore


def _run(command, env):
    return subprocess.run(command, env=env, capture_output=True, text=True, timeout=60,
                          stdin=subprocess.DEVNULL)


def _one_line(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, f'expected one line on stderr, got:\n{stderr}'
    return lines[0]


def test_a_node_without_a_keystore_refuses_instead_of_running_insecure(secure_env):
    result = _run([str(executable_path('sim'))], secure_env)
    assert result.returncode == SECURITY_REFUSED_EXIT_CODE
    line = _one_line(result.stderr)
    assert line == ('[sim] error: ROS_SECURITY_ENABLE=true but ROS_SECURITY_KEYSTORE is not '
                    'set (no keystore)')


def test_a_node_refuses_when_the_middleware_cannot_enforce_security(secure_env, tmp_path):
    secure_env['ROS_SECURITY_KEYSTORE'] = str(_keystore(tmp_path, enclave_for('sim')))
    result = _run([str(executable_path('sim'))], secure_env)
    assert result.returncode == SECURITY_REFUSED_EXIT_CODE
    line = _one_line(result.stderr)
    assert line.startswith('[sim] error: ROS_SECURITY_ENABLE=true but DDS security cannot '
                           'be enforced: ')
    # This wheel: no plugins. With plugins: the empty enclave has no certificates (Enforce).
    assert ("doesn't have the security libraries" in line
            or "couldn't find all security files" in line), line
    assert f"enclave '{enclave_for('sim')}'" in line


def test_a_node_whose_enclave_is_missing_refuses(secure_env, tmp_path):
    secure_env['ROS_SECURITY_KEYSTORE'] = str(_keystore(tmp_path, enclave_for('ekf')))
    result = _run([str(executable_path('sim'))], secure_env)
    assert result.returncode == SECURITY_REFUSED_EXIT_CODE
    line = _one_line(result.stderr)
    assert 'SECURITY ERROR' in line and enclave_for('sim') in line


@pytest.mark.parametrize('variable, value, expected', [
    ('ROS_SECURITY_STRATEGY', 'Permissive', "use 'Enforce'"),
    ('ROS_SECURITY_ENABLE', 'TRUE', "neither 'true' nor 'false'"),
])
def test_a_setting_rcl_would_run_insecure_with_is_refused(secure_env, tmp_path, variable,
                                                          value, expected):
    secure_env['ROS_SECURITY_KEYSTORE'] = str(_keystore(tmp_path, enclave_for('sim')))
    secure_env[variable] = value
    result = _run([str(executable_path('sim'))], secure_env)
    assert result.returncode == SECURITY_REFUSED_EXIT_CODE
    assert expected in _one_line(result.stderr)


def test_the_runner_refuses_in_one_line_before_starting_any_node(secure_env, tmp_path):
    keystore = _keystore(tmp_path, '/quadftc_ros/runner', enclave_for('sim'))
    secure_env['ROS_SECURITY_KEYSTORE'] = str(keystore)
    log_dir = tmp_path / 'logs'
    result = _run([sys.executable, '-c', CLI, 'run', 'hover_fault', '--no-bag',
                   '--log-dir', str(log_dir)], secure_env)
    assert result.returncode == SECURITY_REFUSED_EXIT_CODE
    line = _one_line(result.stderr)
    assert line.startswith('quadftc run: refused to start: ROS_SECURITY_ENABLE=true but DDS '
                           'security cannot be enforced: ')
    assert "enclave '/quadftc_ros/runner'" in line
    assert result.stdout == ''  # no domain announced, no node started
    assert not log_dir.exists()
