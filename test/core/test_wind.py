"""core/wind.py: Dryden turbulence (MIL-HDBK-1797 low altitude), gusts, mean wind; sim in wind."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import solve_discrete_lyapunov

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.dynamics import (
    derivative,
    derivative_air,
    params_from_airframe,
    rk4_step,
    rk4_step_air,
    rotor_inputs,
)
from quadftc_ros.core.simulator import SimConfig, Simulator
from quadftc_ros.core.wind import (
    FOOT,
    KNOT,
    S500_ROTOR_INFLOW,
    Gust,
    WindConfig,
    WindField,
    _discretise,
    _shaping_system,
    downwind_unit,
    gust_velocity,
    low_altitude_scales,
    low_altitude_sigmas,
)

AF = load_airframe()
PARAMS = params_from_airframe(AF)
HOVER = AF.hover_speed
LEVEL = (0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def test_scale_lengths_and_intensities_follow_the_handbook_formulas():
    # At 1000 ft the low-altitude model meets the medium/high altitude one: L_u = 2 L_v =
    # 2 L_w = 1000 ft and sigma_u = sigma_v = sigma_w.
    lu, lv, lw = low_altitude_scales(1000.0 * FOOT)
    np.testing.assert_allclose([lu, lv, lw], np.array([1000.0, 500.0, 500.0]) * FOOT,
                               rtol=1e-12)
    su, sv, sw = low_altitude_sigmas(1000.0 * FOOT, 'moderate')
    np.testing.assert_allclose([su, sv, sw], [0.1 * 30.0 * KNOT] * 3, rtol=1e-12)
    # At 100 ft: L_u = 100 / (0.177 + 0.0823)^1.2 ft, sigma_u = sigma_w / 0.2593^0.4.
    lu, _, lw = low_altitude_scales(100.0 * FOOT)
    assert lu == pytest.approx(100.0 / 0.2593**1.2 * FOOT, rel=1e-12)
    assert lw == pytest.approx(50.0 * FOOT, rel=1e-12)
    su, _, sw = low_altitude_sigmas(100.0 * FOOT, 'severe')
    assert sw == pytest.approx(4.5 * KNOT, rel=1e-12)
    assert su == pytest.approx(sw / 0.2593**0.4, rel=1e-12)
    # Below 10 ft the model is clamped (the scale lengths would vanish at the ground).
    assert low_altitude_scales(0.0) == low_altitude_scales(10.0 * FOOT)
    assert low_altitude_sigmas(2.0, 'none') == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match='turbulence'):
        low_altitude_sigmas(2.0, 'gale')


@pytest.mark.parametrize('speed', [2.0, 8.0])
def test_discretised_filters_have_unit_stationary_variance_and_the_dryden_time_constant(speed):
    lu, lv, lw = low_altitude_scales(2.0)
    a, g, c = _shaping_system(lu, lv, lw, speed, 0.486)
    f, lower = _discretise(a, g, 0.01)
    p = solve_discrete_lyapunov(f, lower @ lower.T)
    variance = np.diag(c @ p @ c.T)
    # u, v, w normalised to sigma = 1 (the handbook's white-noise normalisation).
    np.testing.assert_allclose(variance[:3], 1.0, rtol=1e-6)
    # u is first order: its one-step correlation is exp(-Ts V / L_u).
    assert f[0, 0] == pytest.approx(math.exp(-0.01 * speed / lu), rel=1e-12)


def test_turbulence_samples_match_the_handbook_sigmas_and_are_seeded():
    config = WindConfig(turbulence='moderate', speed_min=20.0)  # short correlation times
    field = WindField(config, 0.486, 0.01, np.random.default_rng(5))
    series = np.array([field.sample(0.01 * k, 2.0) for k in range(40_000)])
    su, sv, sw = low_altitude_sigmas(2.0, 'moderate')
    # Rotated into the map: the horizontal variance is su^2 + sv^2 whatever the direction.
    horizontal = math.sqrt(np.var(series[:, 0]) + np.var(series[:, 1]))
    assert horizontal == pytest.approx(math.hypot(su, sv), rel=0.12)
    assert np.std(series[:, 2]) == pytest.approx(sw, rel=0.08)
    again = WindField(config, 0.486, 0.01, np.random.default_rng(5))
    np.testing.assert_array_equal(series[:100], [again.sample(0.01 * k, 2.0)
                                                 for k in range(100)])
    other = WindField(config, 0.486, 0.01, np.random.default_rng(6))
    assert other.sample(0.0, 2.0) != tuple(series[0])


def test_mean_wind_direction_is_where_it_blows_from_clockwise_from_north():
    np.testing.assert_allclose(downwind_unit(0.0), (0.0, -1.0), atol=1e-15)   # from north
    np.testing.assert_allclose(downwind_unit(90.0), (-1.0, 0.0), atol=1e-15)  # from east
    field = WindField(WindConfig(speed=4.0, direction_deg=90.0), 0.486, 0.01,
                      np.random.default_rng(0))
    np.testing.assert_allclose(field.sample(0.0, 2.0), (-4.0, 0.0, 0.0, 0.0, 0.0),
                               atol=1e-14)


def test_a_one_cosine_gust_rises_to_its_amplitude_at_mid_duration_and_falls_back():
    gust = Gust(t=1.0, amplitude=3.0, duration=2.0, direction_deg=180.0)  # from the south
    assert gust_velocity([gust], 0.99) == (0.0, 0.0)
    np.testing.assert_allclose(gust_velocity([gust], 2.0), (0.0, 3.0), atol=1e-12)
    np.testing.assert_allclose(gust_velocity([gust], 1.5), (0.0, 1.5), atol=1e-12)
    np.testing.assert_allclose(gust_velocity([gust], 3.0), (0.0, 0.0), atol=1e-12)
    assert gust_velocity([gust], 3.01) == (0.0, 0.0)


@pytest.mark.parametrize('bad, match', [
    (dict(speed=-1.0), 'wind speed'), (dict(turbulence='gale'), 'turbulence'),
    (dict(direction_deg=math.nan), 'direction'), (dict(speed_min=0.0), 'speed_min'),
    (dict(rotor_inflow=-1e-4), 'rotor_inflow'),
    (dict(gusts=(Gust(1.0, 2.0, 0.0, 0.0),)), 'duration'),
    (dict(gusts=(Gust(-1.0, 2.0, 1.0, 0.0),)), 'gust time'),
])
def test_invalid_wind_is_refused_with_the_reason(bad, match):
    with pytest.raises(ValueError, match=match):
        WindConfig(**bad).validate()


def test_calm_air_model_equals_the_still_air_dynamics_to_rounding():
    speeds = (HOVER + 3.0, HOVER - 2.0, HOVER + 1.0, HOVER)
    eff = (1.0, 0.7, 1.0, 1.0)
    x = (0.1, -0.2, 2.0, 0.5, -0.3, 0.2, 0.99, 0.05, -0.08, 0.1, 0.3, -0.2, 0.1)
    x = tuple(v / np.linalg.norm(x[6:10]) if 6 <= i < 10 else v for i, v in enumerate(x))
    calm = (0.0,) * 6
    np.testing.assert_allclose(derivative_air(PARAMS, calm, x, speeds, eff),
                               derivative(PARAMS, x, rotor_inputs(PARAMS, speeds, eff)),
                               rtol=1e-12, atol=1e-12)
    w = rotor_inputs(PARAMS, speeds, eff)
    np.testing.assert_allclose(rk4_step_air(PARAMS, calm, x, 1e-3, speeds, speeds, speeds, eff),
                               rk4_step(PARAMS, x, 1e-3, w, w, w), rtol=1e-12, atol=1e-12)


def test_drag_acts_on_the_air_velocity_and_an_updraft_adds_inflow_thrust():
    speeds = (HOVER,) * 4
    kv = S500_ROTOR_INFLOW
    # A 5 m/s wind from the east on a level vehicle at rest: drag -kx (0 - (-5)) / m on x.
    xdot = derivative_air(PARAMS, (-5.0, 0.0, 0.0, 0.0, 0.0, kv), LEVEL, speeds, (1.0,) * 4)
    assert xdot[3] == pytest.approx(-PARAMS.drag_x * 5.0, rel=1e-12)
    assert abs(xdot[5]) < 1e-12  # no axial component: hover thrust unchanged
    # An updraft of 1 m/s: each rotor's axial air speed is -1 m/s, thrust + k_v Omega.
    xdot = derivative_air(PARAMS, (0.0, 0.0, 1.0, 0.0, 0.0, kv), LEVEL, speeds, (1.0,) * 4)
    expected = (4.0 * kv * HOVER + AF.translational_drag[2]) / AF.mass
    assert xdot[5] == pytest.approx(expected, rel=1e-9)
    assert 4.0 * kv * HOVER / AF.weight == pytest.approx(0.0439, abs=5e-4)  # 4.4 % per m/s


def test_a_vertical_gust_gradient_pitches_and_rolling_is_damped_by_the_inflow():
    speeds = (HOVER,) * 4
    kv = S500_ROTOR_INFLOW
    arm = AF.arm_length
    # Upward wind growing towards map +x (the front at yaw 0): rotor 1 gains thrust, rotor 3
    # loses it, u_theta = l (T3 - T1) = -2 l^2 k_v Omega g_x (nose up is -pitch in FLU).
    xdot = derivative_air(PARAMS, (0.0, 0.0, 0.0, 0.5, 0.0, kv), LEVEL, speeds, (1.0,) * 4)
    assert xdot[11] == pytest.approx(-2.0 * arm**2 * kv * HOVER * 0.5 * PARAMS.inv_iyy,
                                     rel=1e-9)
    assert abs(xdot[10]) < 1e-12
    # Rolling at +1 rad/s: the left rotor climbs through the air, the right one descends:
    # a torque against the roll.
    rolling = LEVEL[:10] + (1.0, 0.0, 0.0)
    xdot_air = derivative_air(PARAMS, (0.0,) * 5 + (kv,), rolling, speeds, (1.0,) * 4)
    xdot_calm = derivative_air(PARAMS, (0.0,) * 6, rolling, speeds, (1.0,) * 4)
    damping = xdot_air[10] - xdot_calm[10]
    assert damping == pytest.approx(-2.0 * arm**2 * kv * HOVER * PARAMS.inv_ixx, rel=1e-9)


def _sim(**wind) -> Simulator:
    config = SimConfig(initial_position=(0.0, 0.0, 2.0), seed=4, wind=WindConfig(**wind))
    return Simulator(config, AF)


def test_a_hovering_vehicle_drifts_downwind_as_the_linear_drag_says():
    sim = _sim(speed=5.0, direction_deg=90.0)
    for _ in range(100):
        sim.step([HOVER] * 4)
    # v_x(t) = -5 (1 - exp(-kx t / m)), still level (no torque from a uniform wind).
    expected = -5.0 * (1.0 - math.exp(-PARAMS.drag_x * 1.0))
    assert sim.state.velocity[0] == pytest.approx(expected, rel=1e-6)
    np.testing.assert_allclose(sim.wind, (-5.0, 0.0, 0.0), atol=1e-12)
    np.testing.assert_allclose(sim.state.angular_velocity, 0.0, atol=1e-12)


def test_turbulence_is_deterministic_and_leaves_the_sensor_noise_stream_alone():
    def fly(sim):
        out = []
        for _ in range(200):
            sim.step([HOVER] * 4)
            s = sim.sensors()
            out.append(np.concatenate([s.gyro - sim.state.angular_velocity, sim.wind,
                                       sim.state.angular_velocity]))
        return np.array(out)

    a = fly(_sim(turbulence='moderate', rotor_inflow=S500_ROTOR_INFLOW))
    b = fly(_sim(turbulence='moderate', rotor_inflow=S500_ROTOR_INFLOW))
    calm = fly(_sim())
    np.testing.assert_array_equal(a, b)
    # The gyro noise draws are the calm run's (the wind has its own generator, [seed, 3]).
    np.testing.assert_allclose(a[:, 0:3], calm[:, 0:3], atol=1e-12)
    assert np.max(np.abs(a[:, 3:6])) > 0.5           # it is windy
    assert np.max(np.abs(a[:, 6:8])) > 1e-3          # and the gradient rolls/pitches it
    np.testing.assert_array_equal(calm[:, 3:6], 0.0)
    # Reset replays the same wind.
    sim = _sim(turbulence='moderate')
    first = [sim.step([HOVER] * 4) or tuple(sim.wind) for _ in range(20)]
    sim.reset()
    assert [sim.step([HOVER] * 4) or tuple(sim.wind) for _ in range(20)] == first


def test_set_wind_applies_from_the_next_step_and_a_bad_value_changes_nothing():
    sim = _sim()
    assert not sim.wind_active
    sim.step([HOVER] * 4)
    sim.set_wind(3.0, 0.0, 'none')
    assert sim.wind_active
    np.testing.assert_allclose(sim.wind, (0.0, -3.0, 0.0), atol=1e-12)
    sim.step([HOVER] * 4)
    assert sim.state.velocity[1] < 0.0
    with pytest.raises(ValueError, match='turbulence'):
        sim.set_wind(4.0, 10.0, 'hurricane')
    np.testing.assert_allclose(sim.wind, (0.0, -3.0, 0.0), atol=1e-12)
    sim.set_wind(3.0, 0.0, 'light')
    sim.step([HOVER] * 4)
    assert np.linalg.norm(sim.wind - np.array([0.0, -3.0, 0.0])) > 0.0


def test_the_accelerometer_sees_the_air_velocity_drag():
    sim = _sim(speed=10.0, direction_deg=270.0)   # from the west: the air moves towards +x
    np.testing.assert_allclose(sim.specific_force[0], PARAMS.drag_x * 10.0, rtol=1e-9)
