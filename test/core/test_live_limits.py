"""core/live_limits.py: safe ranges from the airframe, sensors and world (issue 17.3).

The bounds are checked against hand-computed values of Table 1, every shipped default is
inside them, each reproduced flight-breaking value is refused with its reason, and a few
closed-loop runs show what the bounds stand for: inside them a 20 % rotor loss at hover is
flown level, the refused values crash (those runs take ~0.3-0.7 s each).
"""

from __future__ import annotations

import array
import dataclasses
import math

import numpy as np
import pytest

from quadftc_ros.core import live_limits as limits
from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.closed_loop import ClosedLoop
from quadftc_ros.core.ekf import EkfConfig, Estimator
from quadftc_ros.core.param_files import load_node_parameters
from quadftc_ros.core.sensors import SensorNoiseConfig
from quadftc_ros.core.simulator import FaultEvent, SimConfig
from quadftc_ros.nodes.common import validate_value
from quadftc_ros.nodes.sim_params import check_sim_parameters
from quadftc_ros.nodes.supervisor_params import check_supervisor_parameters
from quadftc_ros.runner.scenario import parameter_specs

NOMINAL = load_airframe(None, 'nominal')
TRUTH = load_airframe(None, 'truth')
CTX = limits.default_context()
NODES = ('sim', 'ekf', 'fdi', 'rate_controller', 'attitude_controller',
         'position_controller', 'supervisor')
EKF_R = ('gyro_std', 'attitude_std', 'yaw_std', 'altimeter_std', 'position_std',
         'velocity_std', 'vertical_velocity_std')
EKF_Q = ('angular_accel_std', 'disturbance_walk_std', 'vertical_accel_std',
         'vertical_disturbance_walk_std', 'horizontal_accel_std', 'horizontal_bias_walk_std')


def _spec(node: str, name: str):
    return parameter_specs(node)[name]


def _table(node: str, **changes) -> dict:
    table = {name: spec.default for name, spec in parameter_specs(node).items()}
    table.update(load_node_parameters(node))
    table.update(changes)
    return table


def test_the_envelope_and_the_loss_torque_are_those_of_table_1():
    # T_max = 4.068e-7 N/rpm^2 * 4500^2 rpm^2 = 8.2377 N; l = 0.243 m; k = d/b = 0.020723 m.
    t_max = 4.068e-7 * 4500.0**2
    k = 8.43e-9 / 4.068e-7
    np.testing.assert_allclose(limits.torque_envelope(NOMINAL), [0.243 * t_max, 0.243 * t_max,
                                                            2 * k * t_max], rtol=1e-9)
    lost = 0.2 * 1.6 * 9.81 / 4.0
    np.testing.assert_allclose(limits.loss_torque(NOMINAL), [0.243 * lost, 0.243 * lost,
                                                        k * lost], rtol=1e-9)
    assert limits.max_thrust_ratio(NOMINAL) == pytest.approx(4 * t_max / (1.6 * 9.81), rel=1e-9)
    assert limits.motor_pole(NOMINAL, 0.01) == pytest.approx(math.exp(-0.3), rel=1e-12)
    assert limits.max_vertical_accel(NOMINAL) == pytest.approx((4 * t_max - 15.696) / 1.6,
                                                          rel=1e-9)


@pytest.mark.parametrize('node', NODES)
def test_every_shipped_value_is_inside_its_safe_range(node):
    table = _table(node)
    for name, spec in parameter_specs(node).items():
        assert validate_value(spec, table[name], CTX) is None, name
    assert limits.check_table(node, table, CTX) is None


def test_a_torque_limit_of_1e_6_is_refused_naming_the_axis_and_the_bound():
    reason = validate_value(_spec('rate_controller', 'torque_limit'), [1e-6, 2.0, 0.4], CTX)
    assert reason is not None
    assert reason.startswith('torque_limit[0] = 1e-06 is outside its safe range [0.3814, '
                             '2.502] N m')
    assert '20% one-rotor loss at hover' in reason
    # As rclpy hands a double array to the on-set callback.
    assert validate_value(_spec('rate_controller', 'torque_limit'),
                          array.array('d', [1e-6, 2.0, 0.4]), CTX) is not None
    # Above 1.25 x the envelope (2.0 N m roll, 0.34 N m yaw) is refused too.
    assert 'torque_limit[2]' in validate_value(_spec('rate_controller', 'torque_limit'),
                                               [2.0, 2.0, 0.5], CTX)
    assert validate_value(_spec('rate_controller', 'complete_loss_torque_limit'), 1e-3,
                          CTX) is not None


def _hover_with_a_20_percent_loss(torque_limit, fault_detector=None):
    raw = load_node_parameters('rate_controller')
    raw['torque_limit'] = list(torque_limit)
    cfg = SimConfig(initial_position=(0.0, 0.0, 5.0), noise=SensorNoiseConfig(enabled=False),
                    fault_schedule=[FaultEvent(t=1.0, motor_index=1, loss=0.2)])
    log = ClosedLoop(cfg, airframe_truth=TRUTH, airframe_nominal=NOMINAL, rate_config=raw,
                     fault_detector=fault_detector).run(6.0)
    return float(np.degrees(np.max(np.abs(log.euler[:, :2])))), float(
        log.position_error().max())


def test_at_the_lower_torque_bound_a_20_percent_loss_is_flown_level_below_it_not():
    lower = limits.RECOVERY_FACTOR * limits.loss_torque(NOMINAL)
    # No FDI (healthy mixing): the rate loop alone must cancel the loss's torque.
    tilt, error = _hover_with_a_20_percent_loss(lower)
    assert tilt < 5.0 and error < 0.3, (tilt, error)
    # Just the loss's torque (below the bound): the rate loop saturates, the vehicle flips.
    tilt, _ = _hover_with_a_20_percent_loss(limits.loss_torque(NOMINAL))
    assert tilt > 45.0
    # The reproduced value, 1e-6 N m, even with the FDI (issue 17.3: 63 deg in the graph).
    tilt, _ = _hover_with_a_20_percent_loss([1e-6] * 3, 'oracle')
    assert tilt > 45.0


@pytest.mark.parametrize('name', EKF_R + EKF_Q)
def test_ekf_noise_at_the_top_of_its_declared_range_is_refused(name):
    spec = _spec('ekf', name)
    reason = validate_value(spec, spec.maximum, CTX)
    assert reason is not None and reason.startswith(f'{name} = ')
    assert validate_value(spec, spec.default, CTX) is None


def test_ekf_measurement_noise_is_bounded_by_the_sensor_model_within_a_factor_3():
    spec = _spec('ekf', 'gyro_std')  # the sim's gyro: 0.003 rad/s
    assert validate_value(spec, 0.009, CTX) is None
    assert validate_value(spec, 0.001, CTX) is None
    assert 'sensor model sigma' in validate_value(spec, 0.0091, CTX)
    assert validate_value(spec, 0.00099, CTX) is not None
    # An exact sensor model gives nothing to be consistent with: no bound.
    exact = dataclasses.replace(CTX, sensors=SensorNoiseConfig(gyro_std=0.0))
    assert validate_value(spec, 0.5, exact) is None


def _hover_with_ekf(overrides):
    keys = {f.name for f in dataclasses.fields(EkfConfig)}
    raw = {k: v for k, v in load_node_parameters('ekf').items() if k in keys}
    raw.update(overrides)
    estimator = Estimator(EkfConfig.from_dict(raw), NOMINAL)
    cfg = SimConfig(initial_position=(0.0, 0.0, 5.0), seed=3,
                    fault_schedule=[FaultEvent(t=2.0, motor_index=1, loss=0.2)])
    log = ClosedLoop(cfg, airframe_truth=TRUTH, airframe_nominal=NOMINAL, estimator=estimator,
                     fault_detector='oracle').run(6.0)
    return float(np.degrees(np.max(np.abs(log.euler[:, :2]))))


def test_the_corners_of_the_safe_noise_box_fly_a_20_percent_loss_and_the_top_does_not():
    tuned = load_node_parameters('ekf')
    corners = {'R x 3': {k: 3.0 * tuned[k] for k in EKF_R},
               'R / 3': {k: tuned[k] / 3.0 for k in EKF_R},
               'Q / 3': {k: tuned[k] / 3.0 for k in EKF_Q},
               'Q at the physical bound': {
                   k: float(limits.RULES[f'ekf_q:{k}'].bounds(CTX)[1][0]) for k in EKF_Q}}
    for label, overrides in corners.items():
        assert _hover_with_ekf(overrides) < 3.0, label
    # R at the top of its declared range (what issue 17.3 set live): 40 deg and falling.
    top = {k: _spec('ekf', k).maximum for k in EKF_R}
    assert _hover_with_ekf(top) > 20.0


def test_fdi_thresholds_below_three_sigma_of_the_gyro_residual_are_refused():
    spec = _spec('fdi', 'p_threshold_dps')
    floor = math.degrees(3.0 * math.sqrt(2.0) * 0.003)  # 0.729 deg/s
    assert validate_value(spec, floor * 1.001, CTX) is None
    assert 'false alarms' in validate_value(spec, floor * 0.999, CTX)


def test_the_plain_inversion_behind_the_rotor_lag_is_marginal_whatever_the_lag():
    # x(k+1) = x(k) + y(k), y(k+1) = alpha y(k) + (1 - alpha)(r - x(k)): z^2 - (1+alpha) z + 1.
    for alpha in (limits.motor_pole(NOMINAL, 0.01), 0.5, 0.9):
        a = np.array([[1.0, 1.0], [-(1.0 - alpha), alpha]])
        np.testing.assert_allclose(np.abs(np.linalg.eigvals(a)), 1.0, atol=1e-12)


def _triple_root(s: float) -> dict:
    """Horizontal position gains with error dynamics (s + root)^3, the vertical shipped."""
    return {'kp': [3 * s * s, 3 * s * s, 6.75], 'ki': [s**3, s**3, 3.4],
            'kd': [3 * s, 3 * s, 4.5]}


def test_gain_bounds_keep_the_discrete_loops_stable_and_the_cascade_separated():
    tau = _spec('rate_controller', 'ndi_reference_time_constant')
    # Reference pole exp(-Ts/tau_m) no faster than the rotor pole exp(-w0 Ts): tau_m >= 1/30.
    assert validate_value(tau, [1.0 / 30.0 + 1e-9, 0.1, 0.15], CTX) is None
    assert validate_value(tau, [0.03, 0.1, 0.15], CTX) is not None
    # K tau_m <= 1: tau_m s^2 + s + K has damping 1/(2 sqrt(K tau_m)) >= 0.5 at the bound.
    k, t = 6.0, 1.0 / 6.0
    roots = np.roots([t, 1.0, k])
    damping = -roots[0].real / abs(roots[0])
    assert damping == pytest.approx(0.5, abs=1e-9)
    assert validate_value(tau, [0.17, 0.1, 0.15], CTX) is not None
    gain = _spec('attitude_controller', 'gain')
    assert validate_value(gain, [10.0, 10.0, 1.0 / 0.15], CTX) is None
    assert 'cascade' in validate_value(gain, [10.5, 6.0, 2.5], CTX)
    # Position loop: Routh-Hurwitz and half the attitude gain.
    unstable = _table('position_controller', kp=[3.0, 3.0, 1.0], ki=[1.0, 1.0, 5.0])
    assert 'Routh-Hurwitz' in limits.check_table('position_controller', unstable, CTX)
    fast = _table('position_controller', **_triple_root(1.95))  # the limit is 6 / 3 = 2
    assert limits.check_table('position_controller', fast, CTX) is None
    faster = _table('position_controller', **_triple_root(2.5))
    assert 'separation' in limits.check_table('position_controller', faster, CTX)
    tilted = _table('position_controller', tilt_max_deg=60.0, thrust_max_ratio=1.9)
    assert 'cannot hold the weight' in limits.check_table('position_controller', tilted, CTX)
    # C2: the slower root no faster than the rotor pole 0.741.
    fast_c2 = _table('rate_controller', ndi_c2_poles=[0.6, 0.3])
    assert 'rotor-lag pole' in limits.check_table('rate_controller', fast_c2, CTX)


def _hover_fault_tilt(position_gains: dict) -> float:
    raw = load_node_parameters('position_controller')
    raw.update(position_gains)
    cfg = SimConfig(initial_position=(0.0, 0.0, 5.0), seed=3,
                    fault_schedule=[FaultEvent(t=1.0, motor_index=1, loss=0.2)])
    log = ClosedLoop(cfg, airframe_truth=TRUTH, airframe_nominal=NOMINAL,
                     position_config=raw).run(6.0)
    return float(np.degrees(np.max(np.abs(log.euler[:, :2]))))


def test_a_position_loop_at_the_separation_bound_flies_a_loss_and_beyond_it_swings():
    # The attitude gain is 6 1/s: the bound puts the position roots at 6 / 3 = 2 1/s.
    assert _hover_fault_tilt(_triple_root(2.0)) < 5.0
    assert _hover_fault_tilt(_triple_root(2.5)) > 15.0


def test_thrust_above_what_four_rotors_give_is_refused():
    spec = _spec('position_controller', 'thrust_max_ratio')
    assert validate_value(spec, 2.09, CTX) is None
    assert '4 T_max / mg' in validate_value(spec, 2.2, CTX)


def test_waypoints_and_start_positions_stay_in_the_world_and_below_the_ceiling():
    # The reproduced value: a mission waypoint at x = 1e9 (the supervisor then allocated
    # 41 GiB at the next reset and died).
    far = _table('supervisor', **{'mission.waypoints': [1e9, 0.0, 6.0]})
    with pytest.raises(ValueError, match=r"mission.waypoints\[0\] \(x\) = 1e\+09 m is outside "
                                         r"world 'open_field': x must be in \[-100, 100\]"):
        check_supervisor_parameters(far)
    high = _table('supervisor', **{'mission.waypoints': [0.0, 0.0, 121.0]})
    with pytest.raises(ValueError, match='ceiling 120 m'):
        check_supervisor_parameters(high)
    village = _table('supervisor', world='village', **{'mission.waypoints': [35.0, 0.0, 6.0]})
    with pytest.raises(ValueError, match="world 'village'"):
        check_supervisor_parameters(village)
    spec = _spec('position_controller', 'waypoints')
    assert validate_value(spec, [0.0, 0.0, 2.0, 50.0, -50.0, 100.0], CTX) is None
    assert 'waypoints[4]' in validate_value(spec, [0.0, 0.0, 2.0, 50.0, -150.0, 10.0], CTX)
    with pytest.raises(ValueError, match='initial_position'):
        check_sim_parameters(_table('sim', initial_position=[0.0, 500.0, 2.0]))
    assert check_sim_parameters(_table('sim', initial_position=[0.0, 0.0, 2.0]))


def test_the_default_context_reads_the_package_config():
    assert CTX.sensors.gyro_std == pytest.approx(0.003)
    assert CTX.world.name == 'open_field' and CTX.ts == 0.01
    assert CTX.ekf_tuned['angular_accel_std'] == pytest.approx(0.005)
    assert CTX.rate_time_constant == (0.1, 0.1, 0.15) and CTX.attitude_gain == (6.0, 6.0, 2.5)


@pytest.mark.parametrize('override, line', [
    ('rate_controller:\n    torque_limit: [1.0e-6, 2.0, 0.4]',
     'quadftc run: override: rate_controller parameter torque_limit[0] = 1e-06 is outside '
     'its safe range [0.3814, 2.502] N m: '),
    ('ekf:\n    gyro_std: 1.0',
     'quadftc run: override: ekf parameter gyro_std = 1 is outside its safe range [0.001, '
     '0.009] rad/s: '),
    ('supervisor:\n    mission.waypoints: [1000000000.0, 0.0, 6.0]',
     "quadftc run: override: supervisor parameters: mission.waypoints[0] (x) = 1e+09 m is "
     "outside world 'open_field'"),
    ('sim:\n    initial_position: [0.0, 0.0, 500.0]',
     'quadftc run: override: sim parameters: initial_position[2] (z) = 500 m is outside '),
])
def test_run_refuses_an_unsafe_override_before_launch_with_one_line(tmp_path, capsys,
                                                                      override, line):
    from quadftc_ros import cli

    path = tmp_path / 'override.yaml'
    path.write_text(f'duration_s: 2.0\nparameters:\n  {override}\n')
    assert cli.main(['run', str(path), '--no-bag', '--log-dir', str(tmp_path / 'logs')]) == 2
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(line), lines
    assert not (tmp_path / 'logs').exists()  # nothing was started
