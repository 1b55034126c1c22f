"""The sim node's wind and battery parameters -> WindConfig / BatteryConfig, no DDS."""

import pytest

from quadftc_ros.core.live_limits import WIND_SPEED_MAX
from quadftc_ros.core.wind import Gust
from quadftc_ros.nodes.common import validate_value
from quadftc_ros.nodes.sim_params import (
    LIVE_PARAMETERS,
    SIM_PARAMETERS,
    WIND_PARAMETERS,
    check_sim_parameters,
    sim_config_from_parameters,
)

DEFAULTS = {spec.name: spec.default for spec in SIM_PARAMETERS}
SPECS = {spec.name: spec for spec in SIM_PARAMETERS}


def test_defaults_are_still_air_and_no_battery():
    config = sim_config_from_parameters(DEFAULTS)
    assert not config.wind.active
    assert not config.battery.enabled
    assert set(WIND_PARAMETERS) <= set(LIVE_PARAMETERS)


def test_wind_parameters_map_onto_the_wind_config_and_skip_gust_placeholders():
    values = {**DEFAULTS, 'wind_speed': 5.0, 'wind_direction_deg': 270.0,
              'turbulence': 'moderate', 'rotor_inflow': 5.29e-4,
              'gust_times': [-1.0, 3.0], 'gust_amplitudes': [0.0, 2.5],
              'gust_durations': [1.0, 1.5], 'gust_directions_deg': [0.0, 45.0],
              'battery_enabled': True, 'battery_initial_soc': 0.8}
    config = sim_config_from_parameters(values)
    wind = config.wind
    assert (wind.speed, wind.direction_deg, wind.turbulence, wind.rotor_inflow) == \
        (5.0, 270.0, 'moderate', 5.29e-4)
    assert wind.gusts == (Gust(t=3.0, amplitude=2.5, duration=1.5, direction_deg=45.0),)
    assert config.battery.enabled and config.battery.initial_soc == 0.8


@pytest.mark.parametrize(('changes', 'reason'), [
    ({'gust_times': [1.0, 2.0], 'gust_amplitudes': [1.0]}, 'equal lengths'),
    ({'gust_times': [1.0], 'gust_durations': [0.0]}, 'duration'),
    ({'turbulence': 'gale'}, 'turbulence'),
])
def test_inconsistent_wind_tables_are_rejected_with_a_reason(changes, reason):
    with pytest.raises(ValueError, match=reason):
        check_sim_parameters({**DEFAULTS, **changes}, changes)


def test_wind_speeds_beyond_the_severe_w20_are_outside_the_safe_range():
    assert validate_value(SPECS['wind_speed'], 10.0) is None
    reason = validate_value(SPECS['wind_speed'], WIND_SPEED_MAX + 1.0)
    assert reason and 'MIL-HDBK-1797' in reason
    assert validate_value(SPECS['gust_amplitudes'], [1.0, 30.0])
    assert validate_value(SPECS['turbulence'], 'gale')
