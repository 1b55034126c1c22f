"""The sim node's parameter table -> core configuration (nodes/sim_params.py), no DDS."""

import pytest

from quadftc_ros.core.world import load_world
from quadftc_ros.nodes.sim_params import (
    LIVE_PARAMETERS,
    SIM_PARAMETERS,
    camera_from_parameters,
    sim_config_from_parameters,
)

DEFAULTS = {spec.name: spec.default for spec in SIM_PARAMETERS}


def test_defaults_give_the_documented_configuration():
    config = sim_config_from_parameters(DEFAULTS)
    assert (config.physics_rate_hz, config.output_rate_hz) == (1000.0, 100.0)
    assert config.initial_position == (0.0, 0.0, 0.0)  # on the ground (GRAPH.md)
    assert config.fault_schedule == []                 # [-1.0] is a placeholder
    assert config.noise.enabled and config.noise.gyro_std == pytest.approx(0.003)
    assert set(LIVE_PARAMETERS) <= set(DEFAULTS)


def test_fault_schedule_maps_motors_1_to_4_onto_indices_and_skips_placeholders():
    values = {**DEFAULTS, 'fault_times': [-1.0, 10.0, 12.5], 'fault_motors': [0, 2, 4],
              'fault_losses': [0.0, 0.4, 1.0]}
    schedule = sim_config_from_parameters(values).fault_schedule
    assert [(e.t, e.motor_index, e.loss) for e in schedule] == [(10.0, 1, 0.4), (12.5, 3, 1.0)]


@pytest.mark.parametrize(('changes', 'reason'), [
    ({'fault_times': [1.0, 2.0], 'fault_motors': [1], 'fault_losses': [0.1, 0.2]}, 'lengths'),
    ({'fault_times': [1.0], 'fault_motors': [5], 'fault_losses': [0.1]}, '1..4'),
    ({'physics_rate_hz': 750.0, 'output_rate_hz': 100.0}, 'integer multiple'),
    ({'initial_position': [0.0, 0.0, -2.0]}, 'below the ground'),
])
def test_inconsistent_parameters_are_rejected_with_a_reason(changes, reason):
    with pytest.raises(ValueError, match=reason):
        sim_config_from_parameters({**DEFAULTS, **changes})


def test_ground_height_comes_from_the_world():
    config = sim_config_from_parameters({**DEFAULTS, 'initial_position': [0.0, 0.0, 3.0]},
                                        ground_z=2.0)
    assert config.ground_height == 2.0


def test_camera_follows_its_parameters_and_is_off_at_period_zero():
    world = load_world('open_field')
    camera = camera_from_parameters({**DEFAULTS, 'camera_width': 64, 'camera_height': 48},
                                    world)
    assert (camera.config.width, camera.config.height, camera.config.period) == (64, 48, 0.2)
    assert camera_from_parameters({**DEFAULTS, 'camera_period': 0.0}, world) is None
    with pytest.raises(ValueError):
        camera_from_parameters({**DEFAULTS, 'camera_fov_deg': 200.0}, world)
