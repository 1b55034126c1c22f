"""Unit tests of core/simulator.py and core/sensors.py: hover, free fall, faults, contact."""

import dataclasses
import math

import numpy as np
import pytest

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.sensors import SensorNoiseConfig
from quadftc_ros.core.simulator import FaultEvent, SimConfig, Simulator

AIRFRAME = load_airframe()
HOVER = [AIRFRAME.hover_speed] * 4
QUIET = SensorNoiseConfig(enabled=False)


def _sim(z=10.0, airframe=AIRFRAME, **kwargs) -> Simulator:
    kwargs.setdefault('noise', QUIET)
    return Simulator(SimConfig(initial_position=(1.0, -2.0, z), **kwargs), airframe)


def test_hover_holds_position_within_1e6_m_for_10_s():
    sim = _sim()
    for _ in range(1000):
        sim.step(HOVER)
    assert sim.t == pytest.approx(10.0, abs=1e-12)
    np.testing.assert_allclose(sim.state.position, [1.0, -2.0, 10.0], atol=1e-6)
    np.testing.assert_allclose(sim.state.rotor_speeds, HOVER, rtol=1e-12)
    assert AIRFRAME.hover_speed * 60 / (2 * math.pi) == pytest.approx(3106, abs=1)


def test_free_fall_without_drag_matches_minus_g_t_squared_over_2():
    # Loss 1 on all rotors removes the thrust at once (a propeller fault bypasses the lag).
    airframe = dataclasses.replace(AIRFRAME, translational_drag=(0.0, 0.0, 0.0))
    sim = _sim(z=100.0, airframe=airframe)
    sim.set_motor_loss([1.0, 1.0, 1.0, 1.0])
    for _ in range(200):
        sim.step(HOVER)
    t = sim.t
    np.testing.assert_allclose(sim.state.position,
                               [1.0, -2.0, 100.0 - 0.5 * AIRFRAME.gravity * t * t], atol=1e-6)
    np.testing.assert_allclose(sim.state.velocity, [0.0, 0.0, -AIRFRAME.gravity * t],
                               atol=1e-9)
    # An IMU in free fall reads zero specific force.
    np.testing.assert_allclose(sim.sensors().accel, [0.0, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize(('motor', 'axis', 'sign'), [(1, 1, 1.0), (2, 0, -1.0),
                                                     (3, 1, -1.0), (4, 0, 1.0)])
def test_40_percent_loss_gives_the_one_sample_rate_jump_with_the_project_sign(motor, axis,
                                                                               sign):
    sim = _sim()
    sim.step(HOVER)
    before = sim.state.angular_velocity
    loss = [0.0] * 4
    loss[motor - 1] = 0.4
    sim.set_motor_loss(loss)
    sim.step(HOVER)
    jump = sim.state.angular_velocity - before
    inertia = AIRFRAME.inertia[axis]
    expected = AIRFRAME.arm_length / inertia * 0.4 * AIRFRAME.weight / 4 * sim.output_period
    # About 10.26 deg/s on roll (Table 2: 9.87), 9.89 deg/s on pitch; drag, gyro and
    # cross-coupling change it by far less than 0.1 %.
    assert math.degrees(expected) == pytest.approx(10.26 if axis == 0 else 9.89, abs=0.01)
    assert jump[axis] == pytest.approx(sign * expected, rel=1e-3)
    assert abs(jump[1 - axis]) < 1e-3 * expected


def test_scheduled_fault_applies_at_its_exact_time_even_inside_a_substep():
    # At t = 0.0105 s (between physics substeps at 1 kHz) motor 2 loses 40 %.
    sim = _sim(fault_schedule=[FaultEvent(t=0.0105, motor_index=1, loss=0.4)])
    sim.step(HOVER)
    np.testing.assert_allclose(sim.motor_loss, [0.0, 0.0, 0.0, 0.0])
    sim.step(HOVER)
    np.testing.assert_allclose(sim.motor_loss, [0.0, 0.4, 0.0, 0.0])
    # p(t) ~ p_dot (t - t_f) for a constant torque: 0.0095 s of the 0.01 s period.
    p_dot = -AIRFRAME.arm_length / AIRFRAME.inertia[0] * 0.4 * AIRFRAME.weight / 4
    assert sim.state.angular_velocity[0] == pytest.approx(p_dot * 0.0095, rel=2e-3)
    # The schedule is re-armed by reset.
    sim.reset()
    np.testing.assert_allclose(sim.motor_loss, [0.0] * 4)
    assert sim.t == 0.0


def test_set_motor_loss_rejects_bad_values_without_changing_anything():
    sim = _sim()
    sim.set_motor_loss([0.0, 0.2, 0.0, 0.0])
    for bad in ([0.1, 0.2, 0.3], [0.0, float('nan'), 0.0, 0.0], [0.0, 1.5, 0.0, 0.0],
                [-0.1, 0.0, 0.0, 0.0], ['a', 0.0, 0.0, 0.0], 'abcd', 0.3):
        with pytest.raises(ValueError):
            sim.set_motor_loss(bad)
        np.testing.assert_allclose(sim.motor_loss, [0.0, 0.2, 0.0, 0.0])


def test_bad_motor_command_is_rejected_and_the_state_is_unchanged():
    sim = _sim()
    sim.step(HOVER)
    before = sim.state
    for bad in ([1.0, 2.0, 3.0], [300.0, float('nan'), 300.0, 300.0]):
        with pytest.raises(ValueError):
            sim.step(bad)
    assert sim.step_index == 1
    np.testing.assert_array_equal(sim.state.position, before.position)


def test_motor_speed_follows_the_lag_to_63_percent_at_one_over_w0():
    # Output period = 1/w0 exactly (30 Hz output, 600 Hz physics) from rotors at rest.
    w0 = AIRFRAME.motor_bandwidth
    sim = Simulator(SimConfig(physics_rate_hz=20 * w0, output_rate_hz=w0, noise=QUIET),
                    AIRFRAME)
    assert sim.on_ground
    np.testing.assert_allclose(sim.state.rotor_speeds, [0.0] * 4)
    sim.step([300.0] * 4)
    np.testing.assert_allclose(sim.state.rotor_speeds / 300.0, [1 - math.exp(-1)] * 4,
                               rtol=1e-12)
    assert sim.on_ground  # 0.63 of 300 rad/s is far below hover: it stays put.


def test_motor_speed_saturates_at_omega_max():
    sim = _sim(z=50.0)
    for _ in range(100):
        sim.step([1e4] * 4)
    assert np.all(sim.state.rotor_speeds <= AIRFRAME.motor_speed_max)
    np.testing.assert_allclose(sim.state.rotor_speeds, [AIRFRAME.motor_speed_max] * 4,
                               rtol=1e-10)


def test_vehicle_rests_on_the_ground_and_reports_touchdown_speed_and_tilt():
    sim = _sim(z=1.0)
    sim.set_motor_loss([1.0] * 4)
    lowest = np.inf
    for _ in range(100):
        sim.step([0.0] * 4)
        lowest = min(lowest, sim.state.position[2])
    assert lowest >= 0.0
    assert sim.on_ground
    report = sim.touchdown
    assert report is not None
    # Free fall from 1 m (tiny drag): v = -sqrt(2 g h), t = sqrt(2 h / g).
    assert report.vertical_speed == pytest.approx(-math.sqrt(2 * AIRFRAME.gravity), rel=2e-3)
    assert report.t == pytest.approx(math.sqrt(2 / AIRFRAME.gravity), rel=2e-3)
    assert report.tilt == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(sim.state.position, [1.0, -2.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(sim.state.velocity, [0.0] * 3, atol=1e-12)
    # At rest on the ground the accelerometer reads +g.
    np.testing.assert_allclose(sim.sensors().accel, [0.0, 0.0, AIRFRAME.gravity], atol=1e-12)


def test_vehicle_on_the_ground_lifts_off_with_enough_thrust():
    sim = _sim(z=0.0)
    assert sim.on_ground and sim.touchdown is None
    for _ in range(50):
        sim.step([0.9 * AIRFRAME.hover_speed] * 4)
    assert sim.on_ground
    assert sim.state.position[2] == 0.0
    for _ in range(100):
        sim.step([1.2 * AIRFRAME.hover_speed] * 4)
    assert not sim.on_ground
    assert sim.state.position[2] > 0.1


def test_tilted_touchdown_reports_the_tilt():
    sim = _sim(z=0.5)
    # A roll torque from a loss on motor 2, then cut everything: it lands tilted.
    sim.set_motor_loss([0.0, 0.3, 0.0, 0.0])
    for _ in range(20):
        sim.step(HOVER)
    roll_before = sim.state.quaternion
    sim.set_motor_loss([1.0] * 4)
    while not sim.on_ground:
        sim.step(HOVER)
    expected_tilt = math.acos(1 - 2 * (roll_before[1] ** 2 + roll_before[2] ** 2))
    assert sim.touchdown.tilt > 0.5 * expected_tilt > 0.0


def test_reset_restores_the_initial_state_and_the_noise_sequence():
    sim = Simulator(SimConfig(initial_position=(0.0, 0.0, 5.0), initial_yaw=0.5, seed=7),
                    AIRFRAME)
    first = [sim.sensors().gyro.copy()]
    sim.set_motor_loss([0.0, 0.5, 0.0, 0.0])
    for _ in range(30):
        sim.step(HOVER)
        first.append(sim.sensors().gyro.copy())
    sim.reset()
    assert sim.t == 0.0 and sim.step_index == 0
    np.testing.assert_allclose(sim.motor_loss, [0.0] * 4)
    state = sim.state
    np.testing.assert_allclose(state.position, [0.0, 0.0, 5.0])
    np.testing.assert_allclose(state.velocity, [0.0] * 3)
    np.testing.assert_allclose(state.quaternion, [math.cos(0.25), 0, 0, math.sin(0.25)])
    np.testing.assert_allclose(state.rotor_speeds, HOVER)
    np.testing.assert_array_equal(sim.sensors().gyro, first[0])


def test_same_seed_gives_the_same_measurements_and_different_seeds_differ():
    def run(seed):
        sim = Simulator(SimConfig(initial_position=(0.0, 0.0, 5.0), seed=seed), AIRFRAME)
        out = []
        for _ in range(5):
            sim.step(HOVER)
            out.append(sim.sensors().position)
        return np.array(out)

    np.testing.assert_array_equal(run(3), run(3))
    assert np.max(np.abs(run(3) - run(4))) > 1e-4


def test_sensor_noise_has_the_configured_std_and_bias():
    noise = SensorNoiseConfig(gyro_std=0.01, gyro_bias=(0.02, -0.01, 0.0), accel_std=0.1,
                              position_std=0.5, altitude_std=0.05, velocity_std=0.2,
                              attitude_std=0.01)
    sim = Simulator(SimConfig(initial_position=(0.0, 0.0, 5.0), noise=noise,
                              seed=1), AIRFRAME, rng=np.random.default_rng(11))
    samples = [sim.sensors() for _ in range(4000)]
    gyro = np.array([s.gyro for s in samples])
    position = np.array([s.position for s in samples])
    accel = np.array([s.accel for s in samples])
    # 4000 samples: the std is estimated within ~2.2 % (1 sigma), so 8 % is a safe bound.
    np.testing.assert_allclose(gyro.std(axis=0), [0.01] * 3, rtol=0.08)
    np.testing.assert_allclose(gyro.mean(axis=0), [0.02, -0.01, 0.0], atol=0.001)
    np.testing.assert_allclose(position.std(axis=0), [0.5, 0.5, 0.05], rtol=0.08)
    np.testing.assert_allclose(position.mean(axis=0), [0.0, 0.0, 5.0], atol=0.04)
    np.testing.assert_allclose(accel.mean(axis=0), [0.0, 0.0, AIRFRAME.gravity], atol=0.01)
    quats = np.array([s.attitude for s in samples])
    np.testing.assert_allclose(np.linalg.norm(quats, axis=1), 1.0, atol=1e-12)
    # Small-angle noise: 2 x the vector part is the rotation angle per axis.
    np.testing.assert_allclose((2 * quats[:, 1:]).std(axis=0), [0.01] * 3, rtol=0.08)


def test_invalid_config_is_rejected_with_a_reason():
    with pytest.raises(ValueError, match='physics_rate_hz'):
        Simulator(SimConfig(physics_rate_hz=200.0), AIRFRAME)
    with pytest.raises(ValueError, match='integer multiple'):
        Simulator(SimConfig(physics_rate_hz=1000.0, output_rate_hz=300.0), AIRFRAME)
    with pytest.raises(ValueError, match='below the ground'):
        Simulator(SimConfig(initial_position=(0.0, 0.0, -1.0)), AIRFRAME)
    with pytest.raises(ValueError, match='motor_index'):
        Simulator(SimConfig(fault_schedule=[FaultEvent(1.0, 4, 0.2)]), AIRFRAME)
    with pytest.raises(ValueError, match='gyro_std'):
        Simulator(SimConfig(noise=SensorNoiseConfig(gyro_std=-1.0)), AIRFRAME)


def _fall_to_the_ground(sim: Simulator) -> None:
    while not sim.on_ground:
        sim.step([0.0] * 4)


def _climb(sim: Simulator, height: float) -> None:
    while sim.on_ground or sim.state.position[2] < height:
        sim.step([1.4 * AIRFRAME.hover_speed] * 4)


def test_a_bounce_keeps_the_first_impact_and_a_new_flight_makes_a_new_report():
    """A hop below REFLIGHT_HEIGHT after a crash must not overwrite the crash's impact speed."""
    from quadftc_ros.core.simulator import REFLIGHT_HEIGHT

    sim = _sim(z=1.0)
    _fall_to_the_ground(sim)
    impact = sim.touchdown
    assert impact.vertical_speed == pytest.approx(-math.sqrt(2 * AIRFRAME.gravity), rel=5e-3)
    _climb(sim, 0.05)                       # a 5 cm hop (the motors kept running)
    _fall_to_the_ground(sim)
    assert sim.touchdown is impact          # still the 4.4 m/s impact, not the hop's ~1 m/s
    _climb(sim, REFLIGHT_HEIGHT + 0.3)      # a real flight: the next contact is a new landing
    _fall_to_the_ground(sim)
    assert sim.touchdown is not impact
    assert sim.touchdown.t > impact.t
    assert -sim.touchdown.vertical_speed > 1.0
