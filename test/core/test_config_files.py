"""config/<node>.yaml against the parameters as written once in the code.

Every key of every node's YAML is a parameter that node declares, with a value inside its
declared range and its safe range (in the node's own context); where the parameter lives on
a core config (core/params.param_field), the YAML value is the core default: the file and
the code cannot drift apart silently (SupervisorConfig's waypoints once did).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from quadftc_ros.core import params as core_params
from quadftc_ros.core.attitude_control import AttitudeControlConfig
from quadftc_ros.core.complete_loss import CompleteLossConfig
from quadftc_ros.core.mixer import MixerConfig
from quadftc_ros.core.param_files import load_node_parameters
from quadftc_ros.core.pid_rate_control import PidRateConfig
from quadftc_ros.core.position_control import PositionControlConfig
from quadftc_ros.core.rate_control import AdaptiveNdiConfig

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'tools'))
from parameter_table import node_tables  # noqa: E402

TABLES = node_tables()
#: The core configs whose fields carry their parameters, by node.
CORE_CONFIGS = {
    'rate_controller': (AdaptiveNdiConfig, PidRateConfig, CompleteLossConfig, MixerConfig),
    'attitude_controller': (AttitudeControlConfig,),
    'position_controller': (PositionControlConfig,),
}


@pytest.mark.parametrize('node', sorted(TABLES))
def test_every_yaml_key_is_declared_and_inside_its_ranges(node):
    values = load_node_parameters(node)
    table = {spec.name: spec for spec in TABLES[node]}
    unknown = sorted(set(values) - set(table) - {'use_sim_time'})
    assert not unknown, f'config/{node}.yaml keys the node does not declare: {unknown}'
    context = core_params.context_or_default({**{s.name: s.default for s in table.values()},
                                              **values})
    for name, value in values.items():
        if name in table:
            reason = core_params.validate_value(table[name], value, context)
            assert reason is None, f'config/{node}.yaml: {reason}'


@pytest.mark.parametrize('node', sorted(CORE_CONFIGS))
def test_the_yaml_values_are_the_core_defaults_and_the_node_declares_them(node):
    values = load_node_parameters(node)
    table = {spec.name: spec for spec in TABLES[node]}
    for spec in core_params.config_specs(*CORE_CONFIGS[node]):
        assert table[spec.name] == spec, f'{node} declares {spec.name} other than its core'
        assert spec.name in values, f'config/{node}.yaml lacks {spec.name}'
        assert np.array_equal(np.asarray(values[spec.name]), np.asarray(spec.default)), (
            f'config/{node}.yaml {spec.name} = {values[spec.name]}, core default '
            f'{spec.default}')
    # The configs built from the YAML equal the configs built from nothing: one source.
    for cls in CORE_CONFIGS[node]:
        from_yaml, default = cls.from_params(values), cls()
        for field in default.__dataclass_fields__:
            assert np.array_equal(np.asarray(getattr(from_yaml, field)),
                                  np.asarray(getattr(default, field))), (cls.__name__, field)


def test_a_value_outside_the_declared_range_is_refused_by_the_core_reader_too():
    with pytest.raises(ValueError, match='ndi_delta_filter must be <= 1.0'):
        AdaptiveNdiConfig.from_params({'ndi_delta_filter': 1.5})
    with pytest.raises(ValueError, match='pid_kp must have 3 elements'):
        PidRateConfig.from_params({'pid_kp': [1.0, 2.0]})
    # The safe range applies with a vehicle context, not without (headless studies).
    context = core_params.context_or_default({})
    low = {'torque_limit': [0.2, 0.2, 0.05]}
    assert AdaptiveNdiConfig.from_params(low).torque_limit[0] == 0.2
    with pytest.raises(ValueError, match='safe range'):
        core_params.config_from_params(AdaptiveNdiConfig, low, context=context)


def test_a_parameter_shared_by_two_configs_is_one_spec_and_a_clash_is_an_error():
    shared = [s for s in core_params.config_specs(AdaptiveNdiConfig)
              if s.name == 'torque_limit']
    assert shared == [s for s in core_params.config_specs(PidRateConfig)
                      if s.name == 'torque_limit']
    other = core_params.ParamSpec('torque_limit', [1.0, 1.0, 1.0], 'another')
    with pytest.raises(ValueError, match='declared twice'):
        core_params.merge_specs(shared, [other])


def test_checking_parameters_loads_no_rclpy():
    import subprocess

    code = ('import sys; import quadftc_ros.core.params, quadftc_ros.core.rate_control; '
            'sys.exit(int("rclpy" in sys.modules))')
    assert subprocess.run([sys.executable, '-c', code], check=False).returncode == 0


def _differences(built, default, path: str = '') -> list[str]:
    """Field paths where two (nested) config dataclasses differ."""
    import dataclasses

    if dataclasses.is_dataclass(built):
        return [d for f in dataclasses.fields(built)
                for d in _differences(getattr(built, f.name), getattr(default, f.name),
                                      f'{path}.{f.name}')]
    if isinstance(built, (str, bool, int, float, type(None))):
        return [] if built == default else [f'{path}: {built!r} != {default!r}']
    same = np.array_equal(np.asarray(built, dtype=float), np.asarray(default, dtype=float))
    return [] if same else [f'{path}: {built!r} != {default!r}']


def test_the_supervisors_table_defaults_are_its_core_defaults():
    # Its table is still written beside the core config (issue 18.1 for the controllers
    # only so far): until it moves onto SupervisorConfig, the two must not drift (the
    # mission once defaulted to ((0, 0, 8),) in the core and three waypoints in the table).
    from quadftc_ros.core.airframe import load_airframe
    from quadftc_ros.core.supervisor import SupervisorConfig
    from quadftc_ros.nodes.supervisor_params import SUPERVISOR_PARAMETERS, core_values

    nominal = load_airframe(section='nominal')
    built = SupervisorConfig.from_dict(
        core_values({s.name: s.default for s in SUPERVISOR_PARAMETERS}), nominal)
    assert _differences(built, SupervisorConfig()) == []


def test_the_ekf_and_fdi_table_defaults_are_their_core_defaults():
    from quadftc_ros.core.ekf import EkfConfig
    from quadftc_ros.core.fdi import FdiConfig
    from quadftc_ros.nodes import ekf, fdi

    values = {s.name: s.default for s in ekf.PARAMETERS if s.name in ekf._CONFIG_KEYS}
    assert _differences(EkfConfig.from_dict(values), EkfConfig()) == []
    values = {s.name: s.default for s in fdi.PARAMETERS}
    assert _differences(FdiConfig.from_node_parameters({**values, 'hold_steps': 0}),
                        FdiConfig()) == []
