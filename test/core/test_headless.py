"""core/headless.py: a scenario flown by the graph's cores in one process."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadftc_ros.core.headless import (
    OUTCOME_FIELDS,
    HeadlessScenario,
    build_headless,
    camera_from_values,
    run_headless,
    sim_config_from_values,
)
from quadftc_ros.core.param_files import load_node_parameters
from quadftc_ros.core.world import load_world

TS = 0.01
#: config/scenarios/hover_fault.yaml, cut 0.5 s after its fault (the detection is at 5.01 s).
HOVER_FAULT = HeadlessScenario(
    name='hover_fault', duration_s=5.5, seed=3, world='open_field',
    initial_position=(0.0, 0.0, 2.0), faults=((5.0, 2, 0.4),),
    mission={'waypoints': [0.0, 0.0, 2.0], 'cruise_speed_mps': 1.0,
             'heading_rate_radps': 0.0, 'on_fault': 'continue'},
    end_on_landed=False)


def test_from_scenario_reads_the_shipped_hover_fault_file():
    scenario = pytest.importorskip('quadftc_ros.runner.scenario').load_scenario('hover_fault')
    case = HeadlessScenario.from_scenario(scenario)
    assert case.replace(duration_s=5.5) == HOVER_FAULT


def test_hover_fault_detects_motor_2_within_two_steps_and_identifies_40_percent():
    out = run_headless(HOVER_FAULT)
    # The graph (quadftc run hover_fault): detected at 5.010 s, identified 0.41.
    assert out.detected and out.detected_motor == 2 and out.isolation_correct
    assert 0.5 * TS < out.detection_delay_s <= 2 * TS + 1e-9
    assert out.identified_loss == pytest.approx(0.41, abs=0.02)
    assert out.final_mode in ('FAULT_DETECTED', 'RECONFIGURED')
    assert out.sim_time_s == pytest.approx(5.5, abs=1e-9)
    # Holding 2 m through the fault: small errors, no landing.
    assert out.tracking_rmse_m < 0.1 and out.altitude_drop_m < 0.1 and out.max_tilt_deg < 15
    assert not out.landed and math.isnan(out.landing_error_m) and out.violations == 0
    assert list(out.as_dict()) == list(OUTCOME_FIELDS)


def test_same_scenario_same_outcome_and_seed_changes_noise():
    short = HOVER_FAULT.replace(duration_s=1.0, faults=())
    first, again = run_headless(short).as_dict(), run_headless(short).as_dict()
    other = run_headless(short.replace(seed=4)).as_dict()
    for row in (first, again, other):
        row.pop('wall_time_s')
    assert first == again
    assert first['tracking_rmse_m'] != other['tracking_rmse_m']
    assert not first['detected'] and math.isnan(first['detection_delay_s'])
    assert first['altitude_drop_m'] == 0.0


def test_without_fdi_nothing_is_detected_and_the_rate_loop_mixes_for_a_healthy_vehicle():
    run = build_headless(HOVER_FAULT.replace(fdi_enabled=False, duration_s=0.2))
    assert run.detector is None
    log = run.loop.run(0.2)
    np.testing.assert_array_equal(log.effectiveness, 1.0)


def test_bad_values_are_refused_with_the_reason():
    with pytest.raises(ValueError, match='1..4'):
        build_headless(HOVER_FAULT.replace(faults=((5.0, 5, 0.4),)))
    with pytest.raises(ValueError, match='duration_s'):
        build_headless(HOVER_FAULT.replace(duration_s=0.0))
    with pytest.raises(ValueError):
        build_headless(HOVER_FAULT.replace(rate_loop='lqr'))
    with pytest.raises(ValueError, match='no world'):
        build_headless(HOVER_FAULT.replace(world='no_such_world'))


def test_scenario_overrides_reach_the_cores():
    run = build_headless(HOVER_FAULT.replace(
        rate_loop='pid', parameters={'fdi': {'p_threshold_dps': 3.0}}))
    assert type(run.loop.rate).__name__.lower().startswith('pid')
    assert run.detector.core.config.p_threshold == pytest.approx(math.radians(3.0))
    assert run.loop.sim.config.seed == 3
    assert run.loop.sim.config.fault_schedule[0].motor_index == 1


def test_sim_mapping_equals_the_sim_node_mapping():
    sim_params = pytest.importorskip('quadftc_ros.nodes.sim_params')
    values = HOVER_FAULT.node_values('sim')
    world = load_world('open_field')
    assert sim_config_from_values(values, world.ground_z) == \
        sim_params.sim_config_from_parameters(values, world.ground_z)
    ours, node = camera_from_values(values, world), sim_params.camera_from_parameters(values,
                                                                                      world)
    assert ours.config == node.config
    assert load_node_parameters('sim')['camera_period'] > 0.0


def test_camera_frames_of_step_k_minus_1_reach_the_supervisor_at_step_k():
    run = build_headless(HOVER_FAULT.replace(duration_s=0.5))
    seen = []
    core_update = run.supervisor.update

    def spy(est, fault, *, image=None, camera=None, **kwargs):
        seen.append((round(est.t / TS), image is not None, camera is not None))
        return core_update(est, fault, image=image, camera=camera, **kwargs)

    run.supervisor.update = spy
    run.loop.run(0.45)
    with_image = [k for k, image, camera in seen if image and camera]
    assert with_image == [1, 21, 41]  # frames at steps 0, 20, 40 (0.2 s period)


def test_the_headless_setup_and_the_campaign_worker_import_no_rclpy():
    import subprocess
    import sys

    code = ('import sys, quadftc_ros.core.headless, quadftc_ros.campaign.worker, '
            'quadftc_ros.campaign.run, quadftc_ros.campaign.results; '
            "print(sorted(m for m in sys.modules if m.startswith(('rclpy', 'rcl_'))))")
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120, check=True)
    assert done.stdout.strip() == '[]'
