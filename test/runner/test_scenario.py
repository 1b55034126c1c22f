"""Scenario files: the fixed names exist, load, validate and map onto node parameters."""

import pytest

from quadftc_ros.core.airframe import default_config_dir
from quadftc_ros.runner.scenario import ScenarioError, _build, load_scenario

FIXED_NAMES = ['fig7_motor2_no_fdi', 'fig9_motor2_40', 'fig10_motor1', 'fig11_pid_vs_adaptive',
               'emergency_landing']
#: Every scenario shipped (the fixed names and the others, e.g. complete_loss).
ALL_NAMES = sorted(p.stem for p in (default_config_dir() / 'scenarios').glob('*.yaml'))


def test_the_fixed_names_are_shipped():
    assert set(FIXED_NAMES) <= set(ALL_NAMES)
    assert 'complete_loss' in ALL_NAMES


@pytest.mark.parametrize('name', ALL_NAMES)
def test_every_scenario_loads_and_expands(name):
    runs = load_scenario(name).expand()
    assert runs and all(run.duration_s > 0 for run in runs)
    for run in runs:
        params = run.node_parameters()
        assert params['sim']['use_sim_time'] is False
        assert all(params[n]['use_sim_time'] for n in params if n != 'sim')


def test_variants_replace_the_fault_schedule():
    runs = load_scenario('fig10_motor1').expand()
    assert [r.variant for r in runs] == ['loss30', 'loss40', 'loss50']
    assert [r.faults[0].loss for r in runs] == [0.3, 0.4, 0.5]
    assert {r.faults[0].motor for r in runs} == {1}


def test_a_single_variant_can_be_selected():
    run = load_scenario('fig11_pid_vs_adaptive/pid')
    assert run.rate_loop == 'pid' and run.label == 'fig11_pid_vs_adaptive/pid'


def test_fault_schedule_maps_onto_the_sim_parallel_arrays():
    params = load_scenario('fig9_motor2_40').node_parameters()['sim']
    assert params['fault_times'] == [10.0]
    assert params['fault_motors'] == [2]
    assert params['fault_losses'] == [0.4]
    no_faults = load_scenario('fig9_motor2_40').without_faults().node_parameters()['sim']
    assert no_faults['fault_times'] == [-1.0]  # the sim's placeholder for "none"


def test_fdi_off_runs_without_the_fdi_node():
    runs = load_scenario('fig7_motor2_no_fdi').expand()
    assert all('fdi' not in run.nodes() for run in runs)
    assert 'fdi' in load_scenario('fig9_motor2_40').nodes()


@pytest.mark.parametrize('raw, message', [
    ({'faults': [{'t': 1.0, 'motor': 5, 'loss': 0.1}]}, 'motor must be 1..4'),
    ({'faults': [{'t': 1.0, 'motor': 1, 'loss': 1.5}]}, 'loss must be in'),
    ({'mode': 'fast'}, 'mode must be one of'),
    ({'rate_loop': 'lqr'}, 'rate_loop must be one of'),
    ({'duration': 3}, 'unknown keys'),
    # Wrong types and values are reasons too, never a traceback out of the CLI.
    ({'duration_s': 'abc'}, "bad: duration_s must be a number, got 'abc'"),
    ({'duration_s': float('inf')}, 'duration_s must be a finite number'),
    ({'initial_position': 5}, 'bad: '),
    ({'initial_position': [0.0, float('nan'), 2.0]}, 'must be finite'),
    ({'end': {'settle_s': float('nan')}}, 'settle_s must be a finite number'),
    ({'faults': [{'t': 'soon', 'motor': 1, 'loss': 0.1}]}, 'bad: fault t must be a number'),
    # A misspelt override would be silently ignored by rclpy.
    ({'mission': {'waypionts': [0.0, 0.0, 5.0]}}, 'unknown mission keys'),
    ({'parameters': {'sim': {'gyro_noise': 0.1}}},
     "sim has no parameter 'gyro_noise'; did you mean 'gyro_noise_std'"),
    ({'parameters': {'simulator': {'seed': 2}}}, 'unknown node'),
])
def test_bad_scenarios_are_rejected_with_a_reason(raw, message):
    with pytest.raises(ScenarioError, match=message):
        _build('bad', raw)


def test_unknown_scenario_lists_the_known_ones():
    with pytest.raises(ScenarioError, match='emergency_landing'):
        load_scenario('no_such_scenario')


@pytest.mark.parametrize('text', ['-1', '0', 'nan', 'inf', 'soon'])
def test_run_refuses_a_duration_that_is_not_a_positive_number(text, capsys):
    from quadftc_ros import cli

    with pytest.raises(SystemExit) as stop:
        cli.main(['run', 'hover_fault', '--duration', text])
    assert stop.value.code == 2
    assert 'seconds > 0' in capsys.readouterr().err


def test_every_parameter_the_runner_sets_is_declared_by_its_node():
    # An override of an undeclared name is silently ignored by rclpy: none may slip in.
    from quadftc_ros.runner.scenario import declared_parameters

    for run in load_scenario('emergency_landing').expand():
        for node, values in run.node_parameters().items():
            assert set(values) <= declared_parameters(node), (node, set(values))


@pytest.mark.parametrize('raw, message', [
    # Truncation would fly another fault or another noise sequence than the file says.
    ({'faults': [{'t': 1.0, 'motor': 2.9, 'loss': 0.1}]}, 'fault motor must be an integer, '
                                                         'got 2.9'),
    ({'seed': 3.7}, 'seed must be an integer, got 3.7'),
    ({'seed': True}, 'seed must be an integer, got True'),
    ({'noise': 'false'}, "noise must be true or false, got 'false'"),
    ({'fdi': 0}, 'fdi must be true or false'),
    ({'world': 5}, 'world must be a string'),
    ({'mission': [1, 2]}, 'mission must be a mapping'),
    ({'variants': 'loss30'}, 'variants must be a list of mappings'),
    ({'faults': [{'t': 1.0, 'motor': 1, 'loss': 0.1, 'los': 0.2}]}, 'only t, motor, loss'),
    ({'end': {'on_land': True}}, 'end has only on_landed, settle_s'),
    ({'duraton_s': 3.0}, "unknown keys \\['duraton_s'\\]; did you mean 'duration_s'"),
])
def test_scenario_values_are_taken_only_in_their_own_type(raw, message):
    with pytest.raises(ScenarioError, match=message):
        _build('bad', raw)


@pytest.mark.parametrize('text', ['', '# nothing but a comment\n', '{}\n'])
def test_an_empty_scenario_file_is_refused_naming_the_file(tmp_path, text):
    path = tmp_path / 'empty.yaml'
    path.write_text(text)
    with pytest.raises(ScenarioError, match=f'{path}: empty scenario'):
        load_scenario(str(path))


def test_a_scenario_with_a_syntax_error_is_one_line(tmp_path):
    path = tmp_path / 'broken.yaml'
    path.write_text('duration_s: [1, 2\n')
    with pytest.raises(ScenarioError, match=f'{path}: not valid YAML: .* at line 2') as error:
        load_scenario(str(path))
    assert '\n' not in str(error.value)


@pytest.mark.parametrize('overrides, message', [
    # The sim node's own rules, applied before any process starts.
    ({'sim': {'motor_loss': [2.0, 0, 0, 0]}}, 'sim parameter motor_loss must be <= 1.0, '
                                              'got 2.0'),
    ({'sim': {'motor_loss': [0.1, 0.1]}}, 'motor_loss must have 4 elements'),
    ({'sim': {'seed': 3.7}}, 'sim parameter seed must be an integer, got 3.7'),
    ({'sim': {'noise_enabled': 'yes'}}, 'noise_enabled must be true or false'),
    ({'sim': {'camera_fov_deg': 'wide'}}, "camera_fov_deg must be a number, got 'wide'"),
    ({'sim': {'physics_rate_hz': 1234.0}}, 'sim parameters: .*integer multiple'),
    ({'sim': {'fault_times': [1.0], 'fault_motors': [2, 3], 'fault_losses': [0.1]}},
     'sim parameters: fault_times, fault_motors and fault_losses must have equal lengths'),
    ({'sim': {'airframe_file': '/no/such/airframe.yaml'}}, 'sim parameters: cannot read'),
    ({'rate_controller': {'rate_controller': 'lqr'}}, "must be one of .* got 'lqr'"),
    ({'ekf': {'input_timeout': 0.0}}, 'ekf parameter input_timeout must be >= 0.01'),
    ({'supervisor': {'free_band': [110.5, 195]}}, r'free_band \[0\] must be an integer'),
    ({'sim': {'sede': 3}}, "sim has no parameter 'sede'; did you mean 'seed'"),
    # The supervisor's whole-table rule (SupervisorConfig.from_dict), as at its start-up.
    ({'supervisor': {'minor_loss': 0.6}}, 'supervisor parameters: need 0 <= minor_loss <= '
                                          'major_loss'),
    # The controllers' whole-table rules (core/live_limits.py), as at their start-up.
    ({'rate_controller': {'ndi_c2_poles': [0.3, 0.2]}},
     r'rate_controller parameters: ndi_c2_poles \[0.3, 0.2\]: the slower root must be at '
     'least the rotor-lag pole'),
])
def test_every_node_parameter_override_is_checked_by_the_node_rules(overrides, message):
    with pytest.raises(ScenarioError, match=message) as error:
        _build('bad', {'parameters': overrides})
    assert '\n' not in str(error.value)


@pytest.mark.parametrize('raw, message', [
    ({'initial_yaw': 4.0}, r'sim parameter initial_yaw must be <= 3.14\d+, got 4.0 \(from '
                           r'initial_yaw\)'),
    ({'step_timeout_s': 100.0}, r'input_timeout must be <= 60.0, got 100.0 \(from '
                                r'step_timeout_s\)'),
    ({'mission': {'cruise_speed_mps': 100}}, 'mission.cruise_speed_mps must be <= 30.0'),
])
def test_a_derived_parameter_out_of_its_node_range_names_the_scenario_key(raw, message):
    with pytest.raises(ScenarioError, match=message):
        _build('bad', raw)


def test_a_mission_the_supervisor_would_refuse_at_start_up_is_refused_before_launch():
    with pytest.raises(ScenarioError, match='bad: supervisor parameters: waypoints must be a '
                                            'flat list of x, y, z triples'):
        _build('bad', {'mission': {'waypoints': [0.0, 0.0]}})


def test_a_world_nobody_has_is_refused_before_launch():
    with pytest.raises(ScenarioError, match='bad: sim parameters: no world file'):
        _build('bad', {'world': 'atlantis'})


def test_integers_where_doubles_belong_are_written_as_doubles(tmp_path):
    # rcl refuses a list mixing 0.2 and 0 (and rclpy an integer for a double): the runner
    # writes what the scenario means, in the declared type, and rcl parses the file.
    import rclpy
    from rclpy.context import Context

    from quadftc_ros.runner.graph import write_parameter_file

    scenario = _build('ok', {'parameters': {'sim': {'motor_loss': [0.2, 0, 0, 0]}},
                             'mission': {'waypoints': [0, 0, 2], 'cruise_speed_mps': 1}})
    params = scenario.node_parameters()
    assert params['sim']['motor_loss'] == [0.2, 0.0, 0.0, 0.0]
    assert all(isinstance(v, float) for v in params['sim']['motor_loss'])
    assert params['supervisor']['mission.waypoints'] == [0.0, 0.0, 2.0]
    assert isinstance(params['supervisor']['mission.cruise_speed_mps'], float)
    path = write_parameter_file(tmp_path / 'sim.params.yaml', 'sim', params['sim'])
    context = Context()
    rclpy.init(args=['--ros-args', '--params-file', str(path)], context=context)
    rclpy.shutdown(context=context)


def test_a_bad_variant_is_refused_when_the_scenario_loads(tmp_path):
    # Not when its turn comes, after the runs before it have flown.
    path = tmp_path / 'three.yaml'
    path.write_text('duration_s: 5.0\nvariants:\n  - {name: a, seed: 1}\n'
                    '  - {name: b, seed: 2}\n  - {name: c, seed: 2.5}\n')
    with pytest.raises(ScenarioError, match='seed must be an integer, got 2.5'):
        load_scenario(str(path))


def test_run_refuses_a_bad_override_before_any_process_starts(tmp_path, capsys):
    from quadftc_ros import cli

    path = tmp_path / 'override.yaml'
    path.write_text('duration_s: 2.0\nparameters:\n  sim:\n    motor_loss: [2.0, 0, 0, 0]\n')
    assert cli.main(['run', str(path), '--no-bag', '--log-dir', str(tmp_path / 'logs')]) == 2
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert lines == ['quadftc run: override: sim parameter motor_loss must be <= 1.0, got 2.0']
    assert 'ROS_DOMAIN_ID' not in out.out  # the runner never started
    assert not (tmp_path / 'logs').exists()


def test_run_checks_its_own_options_against_the_nodes_rules(capsys):
    # --duration beyond the sim's end_time range: refused before launch, not a node exit.
    from quadftc_ros import cli

    assert cli.main(['run', 'hover_fault', '--no-bag', '--duration', '2e9']) == 2
    assert 'sim parameter end_time must be <= 1000000000.0' in capsys.readouterr().err
