"""campaign/spec.py: campaign files, their expansion into runs, seeding and bad specs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from quadftc_ros.campaign.spec import CampaignError, load_campaign, parse_campaign, run_seed


def spec(**overrides) -> dict:
    raw = {'scenario': 'hover_fault', 'seed': 7,
           'vary': {'motor': [1, 2, 3, 4], 'loss': [0.2, 0.4]}}
    raw.update(overrides)
    return raw


def test_lists_expand_to_their_product_in_file_order():
    campaign = parse_campaign(spec())
    assert len(campaign.runs) == 8
    assert [r.index for r in campaign.runs] == list(range(8))
    assert [(r.inputs['motor'], r.inputs['loss']) for r in campaign.runs[:3]] == \
        [(1, 0.2), (1, 0.4), (2, 0.2)]
    case = campaign.case(campaign.runs[3])
    assert case.faults == ((5.0, 2, 0.4),)  # hover_fault's fault time kept
    assert case.seed == campaign.runs[3].seed  # the noise seed is the run's seed


def test_ranges_and_linspace_include_their_end_without_float_noise():
    campaign = parse_campaign(spec(vary={'loss': {'from': 0.15, 'to': 1.0, 'step': 0.05}}))
    losses = [r.inputs['loss'] for r in campaign.runs]
    assert len(losses) == 18 and losses[0] == 0.15 and losses[-1] == 1.0 and 0.2 in losses
    linspace = parse_campaign(spec(vary={'loss': {'linspace': [0.15, 1.0, 18]}}))
    np.testing.assert_allclose([r.inputs['loss'] for r in linspace.runs], losses, atol=1e-12)


def test_random_draws_times_lists_are_seeded_by_the_campaign_seed():
    raw = spec(count=3, vary={'motor': [1, 2], 'fault_t': {'uniform': [3, 8], 'grid': 0.01},
                              'initial_position': {'uniform': [[-1, -1, 2], [1, 1, 3]]}})
    first, again = parse_campaign(raw), parse_campaign(raw)
    assert len(first.runs) == 6
    assert [r.inputs for r in first.runs] == [r.inputs for r in again.runs]
    times = [r.inputs['fault_t'] for r in first.runs]
    assert all(3.0 <= t <= 8.0 and abs(t * 100 - round(t * 100)) < 1e-6 for t in times)
    # Draw j is the same for every list combination (motor 1 and motor 2 see the same times).
    assert times[:3] == times[3:]
    assert len(set(times[:3])) == 3
    other = parse_campaign({**raw, 'seed': 8})
    assert [r.inputs['fault_t'] for r in other.runs] != times
    x, y, z = first.runs[0].inputs['initial_position']
    assert -1 <= x <= 1 and -1 <= y <= 1 and 2 <= z <= 3


def test_run_seeds_come_from_campaign_seed_and_run_index_only():
    campaign = parse_campaign(spec())
    assert [r.seed for r in campaign.runs] == [run_seed(7, i) for i in range(8)]
    assert len({r.seed for r in campaign.runs}) == 8
    assert all(0 <= r.seed < 2**31 for r in campaign.runs)
    # Known value: the same on any machine (SeedSequence is specified bit for bit).
    assert run_seed(7, 0) == int(np.random.SeedSequence([7, 0, 0]).generate_state(1)[0]) \
        & (2**31 - 1)
    # A longer campaign keeps the seeds of the runs it shares with a shorter one.
    longer = parse_campaign(spec(vary={'motor': [1, 2, 3, 4], 'loss': [0.2, 0.4, 0.6]}))
    assert longer.runs[0].seed == campaign.runs[0].seed


def test_other_inputs_reach_the_case():
    campaign = parse_campaign(spec(vary={'rate_loop': ['pid'], 'use_fdi': [False],
                                         'world': ['park'], 'noise_seed': [11],
                                         'initial_position': [[1, 2, 3]]}))
    case = campaign.case(campaign.runs[0])
    assert (case.rate_loop, case.fdi_enabled, case.world, case.seed) == \
        ('pid', False, 'park', 11)
    assert case.initial_position == (1.0, 2.0, 3.0)


@pytest.mark.parametrize(('raw', 'message'), [
    (spec(vary={'moter': [1]}), "unknown key 'moter'; did you mean 'motor'?"),
    (spec(sead=1), "unknown key 'sead'; did you mean 'seed'?"),
    (spec(vary={'motor': []}), 'vary.motor: empty list'),
    (spec(vary={'motor': [5]}), 'motor must be an integer 1..4, got 5'),
    (spec(vary={'motor': [1.5]}), 'motor must be an integer 1..4'),
    (spec(vary={'loss': ['big']}), "loss must be a number, got 'big'"),
    (spec(vary={'loss': [1.5]}), 'loss must be in [0, 1]'),
    (spec(vary={'loss': 0.4}), 'must be a list, a range'),
    (spec(vary={'loss': {'from': 0.1, 'to': 0.5}}), "missing ['step']"),
    (spec(vary={'rate_loop': ['pdi']}), "did you mean 'pid'?"),
    (spec(vary={'world': ['atlantis']}), "world 'atlantis'"),
    (spec(vary={'use_fdi': ['yes']}), 'use_fdi must be true or false'),
    (spec(seed='seven'), 'seed must be an integer'),
    (spec(count=3), 'nothing is drawn at random'),
    (spec(scenario='no_such_scenario'), "no scenario 'no_such_scenario'"),
    (spec(scenario='fig10_motor1'), 'has variants'),
    ({'scenario': 'hover_fault'}, 'seed must be an integer'),
    ([1, 2], 'a campaign is a mapping'),
])
def test_bad_specs_are_one_clear_error(raw, message):
    with pytest.raises(CampaignError) as error:
        parse_campaign(raw)
    assert message in str(error.value)
    assert '\n' not in str(error.value)


def test_fault_keys_on_a_scenario_without_fault_need_all_three(tmp_path):
    scenario = tmp_path / 'calm.yaml'
    scenario.write_text('duration_s: 2.0\n', encoding='utf-8')
    with pytest.raises(CampaignError, match='vary fault_t, motor and loss together'):
        parse_campaign(spec(scenario=str(scenario)))
    full = parse_campaign(spec(scenario=str(scenario),
                               vary={'motor': [1], 'loss': [0.3], 'fault_t': [1.0]}))
    assert full.case(full.runs[0]).faults == ((1.0, 1, 0.3),)


def test_shipped_campaign_files_load():
    assert len(load_campaign('hover_small').runs) == 8
    assert len(load_campaign('fdi_hover').runs) == 4 * 6 * 5
    assert len(load_campaign('landing_small').runs) == 8


def test_cli_bad_spec_exits_2_with_one_line(tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(spec(vary={'moter': [1]})), encoding='utf-8')
    done = subprocess.run([sys.executable, '-m', 'quadftc_ros.cli', 'campaign', str(path)],
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "did you mean 'motor'?" in lines[0]


def test_explicit_runs_are_the_cases_in_file_order_with_their_keys(tmp_path):
    calm = tmp_path / 'calm.yaml'
    calm.write_text('duration_s: 2.0\n', encoding='utf-8')
    campaign = parse_campaign({'scenario': str(calm), 'seed': 3, 'runs': [
        {'label': 'a', 'motor': 2, 'loss': 0.4, 'fault_t': 1.25, 'after_fault_s': 0.5,
         'reference': 'hover', 'noise_seed': 17},
        {'label': 'b', 'duration_s': 3.0, 'noise': False, 'reference': 'aggressive',
         'parameters': {'rate_controller': {'ndi_reference_time_constant': [0.1, 0.1, 0.2]}}},
        {'waypoints': [0, 0, 3, 4, 0, 3]}]})
    assert [r.index for r in campaign.runs] == [0, 1, 2]
    assert campaign.keys == ('label', 'motor', 'loss', 'fault_t', 'after_fault_s', 'reference',
                             'noise_seed', 'duration_s', 'noise', 'parameters', 'waypoints')
    first, second, third = (campaign.case(r) for r in campaign.runs)
    # after_fault_s: the duration is the fault time plus it, summed as the benches sum it.
    assert first.faults == ((1.25, 2, 0.4),) and first.duration_s == 1.25 + 0.5
    assert (first.reference, first.seed) == ('hover', 17)
    assert (second.faults, second.duration_s, second.noise) == ((), 3.0, False)
    assert second.parameters['rate_controller']['ndi_reference_time_constant'] == \
        [0.1, 0.1, 0.2]
    assert second.seed == campaign.runs[1].seed  # no noise_seed: the run's own seed
    assert third.mission['waypoints'] == [0.0, 0.0, 3.0, 4.0, 0.0, 3.0]
    assert third.duration_s == 2.0 and third.reference == ''


@pytest.mark.parametrize(('runs', 'message'), [
    ([], 'runs must be a non-empty list'),
    ([{'moter': 1}], "runs[0]: unknown key 'moter'; did you mean 'motor'?"),
    ([{'reference': 'circle'}], 'reference must be one of'),
    ([{'after_fault_s': 0.5}], 'after_fault_s needs a fault'),
    ([{'after_fault_s': -1.0}], 'after_fault_s must be a number of seconds > 0'),
    ([{'waypoints': [0, 0]}], 'waypoints must be x, y, z triples'),
    ([{'noise': 'off'}], 'noise must be true or false'),
    ([{'parameters': {'sim': 3}}], 'parameters must be {node: {name: value}}'),
    ([{'label': 7}], 'label must be a string'),
    ([3], 'a case is a mapping'),
])
def test_bad_explicit_runs_are_one_clear_error(tmp_path, runs, message):
    calm = tmp_path / 'calm.yaml'
    calm.write_text('duration_s: 2.0\n', encoding='utf-8')
    with pytest.raises(CampaignError) as error:
        parse_campaign({'scenario': str(calm), 'seed': 1, 'runs': runs})
    assert message in str(error.value)
    assert '\n' not in str(error.value)


def test_vary_and_runs_together_are_refused():
    with pytest.raises(CampaignError, match='either vary .* or runs'):
        parse_campaign({**spec(), 'runs': [{'motor': 1}]})


def test_bench_campaign_files_load_with_their_case_counts():
    bench = Path(__file__).resolve().parents[2] / 'bench' / 'campaigns'
    fdi = load_campaign(str(bench / 'fdi.yaml'))
    labels = [r.inputs['label'] for r in fdi.runs]
    assert len(fdi.runs) == 358
    assert {name: labels.count(name) for name in dict.fromkeys(labels)} == {
        'hover': 120, 'maneuver': 120, 'offgrid': 48, 'small': 20, 'nominal': 50}
    assert len(load_campaign(str(bench / 'landing.yaml')).runs) == 40
    control = load_campaign(str(bench / 'control.yaml'))
    assert len({r.inputs['label'] for r in control.runs}) == len(control.runs) == 50
