"""Frames and the Eq 7/8 rotor maps: the conventions every other module relies on."""

import math

import numpy as np
import pytest

from quadftc_ros.core import frames
from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.rotors import allocation_matrix, thrusts_from_wrench, wrench_from_thrusts


@pytest.fixture(scope='module')
def airframe():
    return load_airframe(section='truth')


def test_hover_speed_matches_table1(airframe):
    rpm = airframe.hover_speed * 60.0 / (2.0 * math.pi)
    assert rpm == pytest.approx(3106.0, abs=1.0)


def test_max_thrust_is_about_twice_hover(airframe):
    assert airframe.max_thrust_per_motor / airframe.hover_thrust_per_motor == pytest.approx(
        2.10, abs=0.01)


def test_eq8_inverts_eq7(airframe):
    wrench = np.array([15.0, 0.2, -0.1, 0.02])
    thrusts = thrusts_from_wrench(airframe, wrench)
    np.testing.assert_allclose(wrench_from_thrusts(airframe, thrusts), wrench, atol=1e-12)
    np.testing.assert_allclose(allocation_matrix(airframe) @ np.linalg.inv(
        allocation_matrix(airframe)), np.eye(4), atol=1e-12)


def test_motor2_on_left_rolls_positive_and_motor1_front_pitches_negative(airframe):
    _, u_phi, u_theta, u_psi = wrench_from_thrusts(airframe, [0.0, 1.0, 0.0, 0.0])
    assert u_phi > 0 and u_theta == 0 and u_psi < 0
    _, u_phi, u_theta, u_psi = wrench_from_thrusts(airframe, [1.0, 0.0, 0.0, 0.0])
    assert u_theta < 0 and u_phi == 0 and u_psi > 0


@pytest.mark.parametrize('euler', [(0.1, -0.2, 0.3), (-0.5, 0.4, 3.0), (0.0, 0.0, -2.0)])
def test_quaternion_and_euler_agree(euler):
    q = frames.quat_from_euler(*euler)
    np.testing.assert_allclose(frames.rotation_matrix_from_quat(q),
                               frames.rotation_matrix_from_euler(*euler), atol=1e-12)
    np.testing.assert_allclose(frames.euler_from_quat(q), euler, atol=1e-12)


def test_euler_and_body_rate_maps_are_inverse():
    rates = np.array([0.3, -0.2, 0.5])
    euler_rates = frames.euler_rates_from_body_rates(0.2, -0.3, rates)
    np.testing.assert_allclose(frames.body_rates_from_euler_rates(0.2, -0.3, euler_rates), rates,
                               atol=1e-12)


def test_invalid_airframe_section_is_rejected():
    with pytest.raises(ValueError, match='truth'):
        load_airframe(section='other')


def test_a_missing_or_malformed_airframe_file_is_a_value_error(tmp_path):
    # Nodes take airframe_file as a parameter: a bad one must be refused with the reason.
    with pytest.raises(ValueError, match='cannot read'):
        load_airframe(tmp_path / 'missing.yaml')
    bad = tmp_path / 'bad.yaml'
    for text, reason in (('truth: [1, 2\n', 'not valid YAML'), ('- a\n', 'mapping'),
                         ('nominal: {}\n', "no 'truth' section"),
                         ('truth: {mass: 1.0}\n', 'bad or missing entry')):
        bad.write_text(text)
        with pytest.raises(ValueError, match=reason):
            load_airframe(bad)
