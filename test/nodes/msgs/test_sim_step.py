"""The sim's message conversions (nodes/msgs/sim_step.py, camera.py): equal to the builders."""

import numpy as np
import pytest

from quadftc_ros.core.frames import quat_from_euler
from quadftc_ros.core.types import SensorSample
from quadftc_ros.nodes.msgs import (
    SimOutputMessages,
    camera_intrinsics_to_msg,
    image_from_msg,
    image_to_msg,
    imu_to_msg,
    key_values_from_msg,
    key_values_to_msg,
    motor_speeds_to_msg,
    nanoseconds_from_msg,
    position_to_msg,
    state_to_msg,
    velocity_to_msg,
)


def test_refilled_messages_equal_freshly_built_ones():
    t = 12.34
    q = quat_from_euler(0.2, -0.1, 0.7)
    sample = SensorSample(t, np.array([0.1, -0.2, 0.3]), np.array([0.5, 0.1, 9.7]),
                          quat_from_euler(0.21, -0.09, 0.69), np.array([1.0, 2.0, 9.9]),
                          np.array([0.4, -0.3, 0.2]), np.array([300.0, 310.0, 320.0, 330.0]))
    truth = (np.array([1.0, 2.0, 10.0]), np.array([1.0, -0.5, 0.3]), q,
             np.array([0.1, 0.2, 0.3]), np.array([301.0, 311.0, 321.0, 331.0]))
    messages = SimOutputMessages(1e-5, 2e-3, 3e-5)
    for _ in range(2):  # the second fill overwrites the first completely
        messages.fill(t, sample, *truth)
    assert messages.imu == imu_to_msg(sample, 1e-5, 2e-3, 3e-5)
    assert messages.position == position_to_msg(t, sample.position)
    assert messages.velocity == velocity_to_msg(t, sample.velocity)
    assert messages.motor_speeds == motor_speeds_to_msg(t, truth[4])
    reference = state_to_msg(t, *truth[:4])
    got = messages.ground_truth
    assert got.header == reference.header and got.pose == reference.pose
    ref_twist, twist = reference.twist.twist, got.twist.twist
    np.testing.assert_allclose([twist.linear.x, twist.linear.y, twist.linear.z],
                               [ref_twist.linear.x, ref_twist.linear.y, ref_twist.linear.z],
                               rtol=1e-14, atol=1e-15)
    assert twist.angular == ref_twist.angular
    assert nanoseconds_from_msg(messages.clock.clock) == 12_340_000_000
    # The frames the EKF's and the analysis' readers require (wire/names.py FRAMES).
    assert messages.imu.header.frame_id == 'base_link'
    assert messages.position.header.frame_id == messages.velocity.header.frame_id == 'map'
    assert (got.header.frame_id, got.child_frame_id) == ('map', 'base_link')


def test_mono8_image_round_trip_and_camera_info():
    pixels = (np.arange(60 * 80) % 256).astype(np.uint8).reshape(60, 80)
    msg = image_to_msg(0.2, pixels)
    assert (msg.encoding, msg.width, msg.height, msg.step, msg.is_bigendian) == (
        'mono8', 80, 60, 80, 0)
    assert msg.header.frame_id == 'camera'
    np.testing.assert_array_equal(image_from_msg(msg), pixels)
    info = camera_intrinsics_to_msg(0.2, 80, 60, 40.0, 40.0, 39.5, 29.5)
    assert list(info.k) == pytest.approx([40.0, 0.0, 39.5, 0.0, 40.0, 29.5, 0.0, 0.0, 1.0])
    assert info.distortion_model == 'plumb_bob' and list(info.d) == [0.0] * 5


def test_status_key_values_round_trip():
    msg = key_values_to_msg(1.5, 'sim', 1, 'running', {'step': 150, 't': 1.5,
                                                       'motor_loss': '0,0.4,0,0'})
    assert msg.status[0].level == b'\x01'
    assert key_values_from_msg(msg, 'sim') == {'step': '150', 't': '1.5',
                                               'motor_loss': '0,0.4,0,0'}
    assert key_values_from_msg(msg, 'other') == {}
