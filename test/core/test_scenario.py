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
