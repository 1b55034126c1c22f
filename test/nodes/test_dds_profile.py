"""nodes/dds_profile.py: when the loopback Fast DDS profile applies, and the security policy.

What the profile says, refusals, Enforce, enclaves. Pure environment logic: no DDS here (the
sockets and the refusing nodes are checked with real processes in test/integration).
"""

import os
import xml.etree.ElementTree as ET

import pytest

from quadftc_ros.nodes import dds_profile
from quadftc_ros.nodes.dds_profile import (
    PROFILE_VARIABLE,
    RUNNER_ENCLAVE,
    SECURITY_REFUSED_EXIT_CODE,
    apply_loopback_profile,
    loopback_profile_path,
    prepare_process,
    security_failure,
    security_refusal,
)
from quadftc_ros.runner.environment import graph_environment

NS = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def test_loopback_discovery_gets_the_profile_and_hands_the_range_to_it():
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    assert apply_loopback_profile(env) is True
    assert env[PROFILE_VARIABLE] == str(loopback_profile_path())
    # rmw_fastrtps' own LOCALHOST branch would add a 0.0.0.0 locator on top of the profile.
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    again = dict(env)
    assert apply_loopback_profile(again) is False and again == env  # idempotent


def test_the_deprecated_localhost_only_switch_counts_as_loopback_and_is_dropped():
    env = {'ROS_LOCALHOST_ONLY': '1'}
    assert apply_loopback_profile(env) is True
    assert 'ROS_LOCALHOST_ONLY' not in env  # rcl would force LOCALHOST back


@pytest.mark.parametrize('env', [
    {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'},  # a real network: normal transports
    {},  # ROS's own default (SUBNET): a bare process is not changed
    {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': '10.0.0.7'},
    {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', PROFILE_VARIABLE: '/my/profile.xml'},
    {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'FASTDDS_DEFAULT_PROFILES_FILE': '/p.xml'},
    {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', PROFILE_VARIABLE: ''},
    {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'QUADFTC_DDS_PROFILE': 'off'},  # opt-out
])
def test_a_wider_range_or_the_users_own_profile_is_left_alone(env):
    before = dict(env)
    assert apply_loopback_profile(env) is False
    assert env == before


def test_the_runner_environment_carries_the_profile_unless_the_caller_says_otherwise():
    env = graph_environment(42, base={'PATH': '/usr/bin'})
    assert env[PROFILE_VARIABLE] == str(loopback_profile_path())
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    subnet = graph_environment(42, base={'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'})
    assert PROFILE_VARIABLE not in subnet and subnet['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    # The runner's own enclave is not handed on: each node takes /quadftc_ros/<node>.
    secure = graph_environment(42, base={'ROS_SECURITY_ENCLAVE_OVERRIDE': RUNNER_ENCLAVE})
    assert 'ROS_SECURITY_ENCLAVE_OVERRIDE' not in secure


def test_the_runners_own_node_gets_the_profile_with_the_range_it_is_handed(monkeypatch):
    # run_scenario copies the child environment's range (SYSTEM_DEFAULT) into os.environ for
    # its monitor node: the profile must come with it, or that would be Fast DDS's defaults.
    for name in (*dds_profile.PROFILE_VARIABLES, 'QUADFTC_DDS_PROFILE', 'ROS_LOCALHOST_ONLY'):
        monkeypatch.setenv(name, '')  # so that the undo restores what was there before
        monkeypatch.delenv(name)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env = graph_environment(42)
    assert os.environ[PROFILE_VARIABLE] == env[PROFILE_VARIABLE]
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'


def test_the_profile_allows_only_shared_memory_and_udp_on_127_0_0_1():
    root = ET.parse(loopback_profile_path()).getroot()
    transports = {d.findtext('f:transport_id', namespaces=NS): d
                  for d in root.iterfind('f:transport_descriptors/f:transport_descriptor', NS)}
    kinds = sorted(d.findtext('f:type', namespaces=NS) for d in transports.values())
    assert kinds == ['SHM', 'UDPv4']
    [udp] = [d for d in transports.values() if d.findtext('f:type', namespaces=NS) == 'UDPv4']
    allowed = [i.get('name') for i in udp.iterfind('f:interfaces/f:allowlist/f:interface', NS)]
    assert allowed == ['127.0.0.1']
    assert int(udp.findtext('f:maxInitialPeersRange', namespaces=NS)) >= 16  # a whole graph
    [participant] = root.iterfind('f:participant', NS)
    assert participant.get('is_default_profile') == 'true'
    rtps = participant.find('f:rtps', NS)
    assert rtps.findtext('f:useBuiltinTransports', namespaces=NS) == 'false'
    used = [t.text for t in rtps.iterfind('f:userTransports/f:transport_id', NS)]
    assert sorted(used) == sorted(transports)
    addresses = [a.text for a in rtps.iter(f'{{{NS["f"]}}}address')]
    assert addresses == ['127.0.0.1', '127.0.0.1']  # initial peers, metatraffic unicast
    # A default unicast list would take user data off shared memory (Fast DDS then announces
    # only the listed locators).
    assert rtps.find('f:defaultUnicastLocatorList', NS) is None


@pytest.mark.parametrize('env, expected', [
    ({'ROS_SECURITY_ENABLE': 'TRUE'}, "neither 'true' nor 'false'"),
    ({'ROS_SECURITY_ENABLE': '1'}, "neither 'true' nor 'false'"),
    ({'ROS_SECURITY_ENABLE': 'true', 'ROS_SECURITY_STRATEGY': 'Permissive',
      'ROS_SECURITY_KEYSTORE': '/ks'}, "use 'Enforce'"),
    ({'ROS_SECURITY_ENABLE': 'true'}, 'ROS_SECURITY_KEYSTORE is not set'),
])
def test_security_that_rcl_would_quietly_skip_is_refused_with_one_line(env, expected):
    before = dict(env)
    args, refusal = prepare_process(['sim'], env)
    assert expected in refusal and '\n' not in refusal
    assert args == ['sim']
    assert {k: v for k, v in env.items() if k.startswith('ROS_SECURITY')} == before


def test_requested_security_is_enforced_with_one_enclave_per_executable():
    env = {'ROS_SECURITY_ENABLE': 'true', 'ROS_SECURITY_KEYSTORE': '/ks'}
    args, refusal = prepare_process(['/venv/lib/quadftc_ros/sim', '--ros-args', '-p', 'a:=1'],
                                    env)
    assert refusal is None
    assert env['ROS_SECURITY_STRATEGY'] == 'Enforce'
    assert args[-3:] == ['--ros-args', '--enclave', '/quadftc_ros/sim']
    # An enclave the user chose stays theirs.
    chosen, _ = prepare_process(['sim', '--ros-args', '--enclave', '/mine'], dict(env))
    assert chosen == ['sim', '--ros-args', '--enclave', '/mine']
    override = {**env, 'ROS_SECURITY_ENCLAVE_OVERRIDE': '/theirs'}
    assert prepare_process(['sim'], override)[0] == ['sim']


def test_without_security_the_arguments_and_variables_are_untouched():
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_SECURITY_ENABLE': 'false'}
    assert prepare_process(None, env) == (None, None)
    assert env == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_SECURITY_ENABLE': 'false'}
    assert security_refusal({}) is None
    assert security_failure(RuntimeError('boom'), [], {}) is None  # not ours to explain


def test_an_rmw_error_becomes_one_line_naming_keystore_and_enclave():
    error = RuntimeError(
        "error creating node: This Fast DDS version doesn't have the security libraries\n"
        'Please compile Fast DDS using the -DSECURITY=ON CMake option, at '
        '/project/src/participant.cpp:364, at /project/src/rcl/node.c:252')
    env = {'ROS_SECURITY_ENABLE': 'true', 'ROS_SECURITY_KEYSTORE': '/ks'}
    line = security_failure(error, ['sim', '--ros-args', '--enclave', '/quadftc_ros/sim'], env)
    assert line == ("ROS_SECURITY_ENABLE=true but DDS security cannot be enforced: error "
                    "creating node: This Fast DDS version doesn't have the security "
                    "libraries (keystore '/ks', enclave '/quadftc_ros/sim')")
    assert SECURITY_REFUSED_EXIT_CODE == 78
    assert dds_profile.process_label(['/x/lib/quadftc_ros/rate-controller.py']) == \
        'rate_controller'
