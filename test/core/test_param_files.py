"""Parameter files: read as rcl reads them, every bad file one line naming it and why."""

from pathlib import Path

import pytest

from quadftc_ros.core.airframe import default_config_dir
from quadftc_ros.core.param_files import (
    ParamsFileError,
    check_params_files,
    load_node_parameters,
    parameters_for,
    params_file_arguments,
    read_params_file,
    section_applies,
)

#: (file text, what the one-line error must say): each is an RCLError traceback (exit 1)
#: or silently nothing in rcl itself.
BAD_FILES = [
    ('/sim:\n  ros__parameters:\n    seed: [1, 2\n', 'is not valid YAML: .* at line 4'),
    ('/sim:\n  ros__parameters:\n    initial_position: [0.0, 0, 2.0]\n',
     r'initial_position: a list mixes double and integer values \(write 0.0, not 0'),
    ('/sim:\n  ros__parameters:\n    topics: ["a", 1]\n', 'a list mixes integer and string'),
    ('/sim:\n  ros__parameters:\n    a: [[1], [2]]\n', 'a list holds only plain values'),
    ('/sim:\n  ros__parameters:\n    seed:\n', '/sim seed: no value'),
    ('- 1\n- 2\n', 'must map node names to ros__parameters, got a list'),
    ('hello\n', 'must map node names to ros__parameters, got a str'),
    ('', 'is empty'),
    ('# only a comment\n', 'is empty'),
    ('/sim: 5\n', '/sim must be a mapping with ros__parameters, got 5'),
    ('/sim:\n  ros__parameters: 5\n', r'/sim.ros__parameters must be a mapping'),
    ('/sim:\n  ros__parameters:\n', 'has no parameters'),
    ('/sim:\n  ros__parameters: {seed: 1}\n  seed: 2\n', 'keys beside ros__parameters'),
]


@pytest.mark.parametrize('text, message', BAD_FILES)
def test_a_bad_parameter_file_is_one_line_naming_the_file(tmp_path, text, message):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ParamsFileError, match=message) as error:
        read_params_file(path)
    assert str(path) in str(error.value)
    assert '\n' not in str(error.value)


def test_a_missing_parameter_file_says_so(tmp_path):
    with pytest.raises(ParamsFileError, match='cannot read parameter file .*No such file'):
        read_params_file(tmp_path / 'nope.yaml')


def test_nested_namespaces_and_parameters_flatten_as_rcl_does(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('uav1:\n  supervisor:\n    ros__parameters:\n      mission:\n'
                    '        end: land\n      ts: 0.01\n')
    assert read_params_file(path) == {'/uav1/supervisor': {'mission.end': 'land',
                                                           'ts': 0.01}}


@pytest.mark.parametrize('key, root, namespaced', [
    # What rclpy itself applied to a node `sim` at / and at /uav1 (checked by hand with
    # rclpy.init + Node._parameter_overrides, Jazzy).
    ('/sim', True, False), ('sim', True, False), ('/**', True, True),
    ('/**/sim', True, True), ('/*', True, False), ('uav1/sim', False, True),
    ('/uav1/sim', False, True), ('/uav1/*', False, True), ('/ekf', False, False),
])
def test_sections_apply_to_nodes_by_rcl_wildcards(key, root, namespaced):
    assert section_applies(key, '/sim') is root
    assert section_applies(key, '/uav1/sim') is namespaced


def test_a_node_section_wins_over_a_wildcard_one():
    sections = {'/sim': {'seed': 3}, '/**': {'seed': 1, 'use_sim_time': True}}
    assert parameters_for(sections, '/sim') == {'seed': 3, 'use_sim_time': True}


def test_an_unknown_key_names_itself_the_closest_name_and_the_known_ones():
    files = {'p.yaml': {'/sim': {'sede': 3}}}
    with pytest.raises(ParamsFileError, match=r"/sim has no parameter 'sede' \(did you mean "
                                              r"'seed'\?\); its parameters: mode, seed"):
        check_params_files(files, {'/sim': {'seed', 'mode'}})


def test_a_wildcard_section_may_hold_keys_only_some_nodes_declare():
    files = {'p.yaml': {'/**': {'lockstep': True}}}
    check_params_files(files, {'/sim': {'seed'}, '/ekf': {'lockstep'}})  # no error


def test_a_file_with_no_section_for_the_node_is_refused():
    with pytest.raises(ParamsFileError, match=r'no section for /sim \(sections: /sym'):
        check_params_files({'p.yaml': {'/sym': {'seed': 3}}}, {'/sim': {'seed'}})


def test_params_file_arguments_are_found_after_ros_args_only():
    argv = ['sim', '--params-file', 'x', '--ros-args', '-p', 'a:=1', '--params-file', 'a.yaml',
            '--params-file', 'b.yaml', '--', '--params-file', 'c.yaml']
    assert params_file_arguments(argv) == ['a.yaml', 'b.yaml']


@pytest.mark.parametrize('node', ['sim', 'ekf', 'fdi', 'rate_controller', 'attitude_controller',
                                  'position_controller', 'supervisor', 'recorder', 'replay'])
def test_every_shipped_node_file_passes_and_reads_as_before(node):
    import yaml

    raw = yaml.safe_load((default_config_dir() / f'{node}.yaml').read_text())
    params = raw[f'/{node}']['ros__parameters']
    flat = {}
    for key, value in params.items():  # the nested `mission:` block as dotted names
        if isinstance(value, dict):
            flat.update({f'{key}.{k}': v for k, v in value.items()})
        else:
            flat[key] = value
    assert load_node_parameters(node) == flat


def test_load_node_parameters_refuses_an_unknown_key_when_told_the_known_ones(tmp_path):
    path = tmp_path / 'fdi.yaml'
    path.write_text('/fdi:\n  ros__parameters:\n    p_threshold: 1.0\n')
    assert load_node_parameters('fdi', path) == {'p_threshold': 1.0}
    with pytest.raises(ParamsFileError, match="no parameter 'p_threshold' .*'p_threshold_dps'"):
        load_node_parameters('fdi', path, known={'p_threshold_dps', 'use_sim_time'})


def test_load_node_parameters_refuses_a_file_for_another_node(tmp_path):
    path = Path(tmp_path / 'x.yaml')
    path.write_text('/ekf:\n  ros__parameters:\n    use_sim_time: true\n')
    with pytest.raises(ValueError, match='has no /fdi: ros__parameters section'):
        load_node_parameters('fdi', path)
