"""Campaign cases as tables and scenarios: explicit-run columns, the graph replay's case.

No Dask, no DDS: the table's round trip of the new input columns (``parameters`` as JSON
text), ``runner.scenario.scenario_from_case`` (a row's case as the runnable scenario the
graph replay flies) and the headless bench references (core/references.py).
"""

from __future__ import annotations

import math

import pytest

from quadftc_ros.campaign import results
from quadftc_ros.campaign.spec import load_campaign, parse_campaign
from quadftc_ros.core.headless import HeadlessScenario, run_headless
from quadftc_ros.core.references import REFERENCES, descent_after, short_hop

scenario_module = pytest.importorskip('quadftc_ros.runner.scenario')
TS = 0.01


def _row(campaign, run, **outcome):
    return {'run': run.index, 'motor': 0, 'loss': math.nan, 'fault_t': math.nan,
            **run.inputs, 'seed': run.seed, **outcome, 'error': ''}


def test_explicit_inputs_survive_the_table_and_rebuild_the_same_case(tmp_path):
    calm = tmp_path / 'calm.yaml'
    calm.write_text('duration_s: 2.0\nseed: 4\n', encoding='utf-8')
    settings = {'rate_controller': {'ndi_reference_time_constant': [0.08, 0.08, 0.15]}}
    campaign = parse_campaign({'scenario': str(calm), 'seed': 9, 'runs': [
        {'label': 'x', 'motor': 3, 'loss': 0.2, 'fault_t': 1.0, 'after_fault_s': 0.25,
         'noise': False, 'parameters': settings, 'waypoints': [0, 0, 2, 1, 1, 2],
         'reference': 'hover', 'noise_seed': 12},
        {'label': 'y'}]})
    rows = [_row(campaign, run) for run in campaign.runs]
    table = results.rows_to_table(rows, campaign.keys, results.base_fingerprint(campaign))
    path = tmp_path / results.TABLE_NAME
    results.write_table(table, path)
    again = results.read_table(path)
    assert again.column('parameters').to_pylist()[0] == \
        '{"rate_controller": {"ndi_reference_time_constant": [0.08, 0.08, 0.15]}}'
    for run in campaign.runs:
        rebuilt = results.case_from_row(again, run.index)
        assert rebuilt == campaign.case(run).replace(name=rebuilt.name)


def test_a_rows_case_becomes_the_scenario_the_graph_would_fly():
    campaign = load_campaign('landing_small')
    case = campaign.case(campaign.runs[5])
    scenario = scenario_module.scenario_from_case(case, name='landing_small_row5')
    assert scenario.label == 'landing_small_row5' and scenario.mode == 'lockstep'
    # The round trip: what the graph flies is what the headless run flew.
    assert HeadlessScenario.from_scenario(scenario) == case.replace(name='landing_small_row5')
    params = scenario.node_parameters()
    assert params['sim']['seed'] == case.seed
    assert params['sim']['fault_times'] == [case.faults[0][0]]
    assert params['supervisor']['mission.on_fault'] == 'land'


def test_a_case_with_a_bench_reference_is_refused_for_the_graph():
    case = HeadlessScenario(reference='hover', faults=((1.0, 1, 0.3),))
    with pytest.raises(scenario_module.ScenarioError, match="headless-only reference 'hover'"):
        scenario_module.scenario_from_case(case)


def test_a_bench_reference_flies_without_the_supervisor():
    case = HeadlessScenario(duration_s=1.5, seed=1001, faults=((1.0, 2, 0.4),),
                            reference='hover', end_on_landed=False)
    out = run_headless(case)
    assert out.detected and out.detected_motor == 2 and out.isolation_correct
    assert 0.5 * TS < out.detection_delay_s <= TS + 1e-9
    assert out.final_mode == '' and out.mode_sequence == '' and not out.landed
    with pytest.raises(ValueError, match='reference must be one of'):
        run_headless(case.replace(reference='circle'))


def test_the_mission_flight_records_its_mode_sequence():
    out = run_headless(HeadlessScenario(duration_s=0.5, world='open_field'))
    assert out.mode_sequence == out.final_mode == 'NOMINAL'


def test_descent_and_hop_references_follow_their_definition():
    assert set(REFERENCES) == {'hover', 'manoeuvre', 'aggressive', 'waypoints', 'descent',
                               'hop'}
    hop = short_hop((1.0, 2.0, 3.0))
    assert hop(2.9).position.tolist() == [1.0, 2.0, 3.0]
    assert hop(3.26).position.tolist() == pytest.approx([1.016, 1.984, 3.0], abs=1e-12)
    assert hop(3.13).velocity[0] == pytest.approx(0.016 * 30 * 0.0625 / 0.26, rel=1e-12)
    level = short_hop()
    down = descent_after(level, 1.0, rate=0.5)
    assert down(0.5).position.tolist() == [0.0, 0.0, 2.0]
    assert down(2.0).position[2] == pytest.approx(1.5, abs=1e-12)
    assert down(2.0).velocity[2] == -0.5
    assert down(6.0).position[2] == 0.0 and down(6.0).velocity[2] == 0.0


@pytest.mark.parametrize('label', ['hover', 'maneuver', 'offgrid', 'small'])
def test_fdi_bench_cases_fly_as_the_calibration_helpers_fly_them(label):
    """bench/campaigns/fdi.yaml through the headless setup = core/fdi_calibration.run_fault.

    The first case of each group: same detected motor, detection time to 1 ns (the table
    rounds it there), the same final effectiveness to the bit, no other motor flagged (the
    5 % case: undetected by both).
    """
    from pathlib import Path

    from quadftc_ros.core.fdi_calibration import run_fault

    campaign = load_campaign(str(Path(__file__).resolve().parents[2] / 'bench' / 'campaigns'
                                 / 'fdi.yaml'))
    run = next(r for r in campaign.runs if r.inputs['label'] == label)
    case = campaign.case(run)
    (t_fault, motor, loss), = case.faults
    out = run_headless(case)
    reference = run_fault(motor - 1, loss, t_fault, manoeuvre=label == 'maneuver',
                          seed=case.seed, after=run.inputs['after_fault_s'])
    if label == 'small':  # 5 %: below the threshold, neither detects
        assert not out.detected and reference.detected_motor == -1
        return
    assert out.detected_motor == reference.detected_motor + 1 == motor
    assert out.detection_delay_s == pytest.approx(reference.delay, abs=1e-9)
    assert out.identified_loss == 1.0 - reference.effectiveness
    assert out.isolation_correct == (reference.false_motors == 0)
