"""Message conversions: exact stamps, frames (written and required), round trips (no DDS)."""

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time

from quadftc_ros.core.frames import quat_from_euler
from quadftc_ros.core.types import (
    AttitudeSetpoint,
    EstimatedState,
    FaultEstimate,
    RateSetpoint,
    Setpoint,
    Wrench,
)
from quadftc_ros.nodes import msgs as conv
from quadftc_ros.wire.names import FRAMES


@pytest.mark.parametrize('step', [0, 1, 7, 999, 123_456_789])
def test_stamp_round_trip_keeps_the_step_index_exact(step):
    t = step * 0.01
    stamp = conv.time_to_msg(t)
    assert conv.step_from_msg(stamp, 0.01) == step
    assert conv.nanoseconds_from_msg(stamp) == step * 10_000_000


def test_step_from_stamp_rounds_to_nearest_step():
    assert conv.step_from_msg(Time(sec=0, nanosec=14_999_999), 0.01) == 1
    assert conv.step_from_msg(Time(sec=0, nanosec=15_000_001), 0.01) == 2


def test_odometry_twist_is_in_the_body_frame():
    yaw = math.pi / 2
    q = quat_from_euler(0.0, 0.0, yaw)
    msg = conv.state_to_msg(1.0, [1, 2, 3], [1.0, 0.0, 0.0], q, [0.1, 0.2, 0.3])
    # Flying east while heading north (yaw 90 deg): body velocity is along -y (right).
    np.testing.assert_allclose([msg.twist.twist.linear.x, msg.twist.twist.linear.y],
                               [0.0, -1.0], atol=1e-12)
    t, position, velocity, quaternion, rates = conv.state_from_msg(msg)
    np.testing.assert_allclose(velocity, [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(rates, [0.1, 0.2, 0.3])
    assert t == 1.0


def test_estimated_state_round_trip():
    est = EstimatedState(t=2.5, position=np.array([1.0, -2.0, 3.0]),
                         velocity=np.array([0.5, 0.1, -0.2]),
                         euler=np.array([0.1, -0.05, 1.0]),
                         euler_rates=np.zeros(3), body_rates=np.array([0.01, 0.02, 0.03]))
    back = conv.estimated_state_from_msg(conv.estimated_state_to_msg(est))
    np.testing.assert_allclose(back.euler, est.euler, atol=1e-12)
    np.testing.assert_allclose(back.velocity, est.velocity, atol=1e-12)
    np.testing.assert_allclose(back.body_rates, est.body_rates)
    assert back.valid


def test_motor_speeds_need_all_four_names():
    msg = conv.motor_speeds_to_msg(0.5, [300.0, 310.0, 320.0, 330.0])
    t, speeds = conv.motor_speeds_from_msg(msg)
    np.testing.assert_allclose(speeds, [300, 310, 320, 330])
    msg.name = ['motor_1', 'motor_2', 'motor_3', 'motor_x']
    with pytest.raises(conv.MessageError, match='motor_4'):
        conv.motor_speeds_from_msg(msg)


def test_nan_motor_speed_is_rejected():
    msg = conv.motor_speeds_to_msg(0.5, [300.0, float('nan'), 320.0, 330.0])
    with pytest.raises(conv.MessageError, match='non-finite'):
        conv.motor_speeds_from_msg(msg)


def test_setpoint_round_trip_with_flags():
    sp = Setpoint(t=3.0, position=np.array([1.0, 2.0, 3.0]), velocity=np.array([0.1, 0, 0]),
                  acceleration=np.array([0, 0.2, 0]), yaw=0.7, yaw_rate=0.05,
                  motors_armed=False, yaw_enabled=False)
    back = conv.setpoint_from_msg(conv.setpoint_to_msg(sp))
    np.testing.assert_allclose(back.position, sp.position)
    np.testing.assert_allclose(back.acceleration, sp.acceleration)
    assert math.isclose(back.yaw, 0.7, abs_tol=1e-12)
    assert back.yaw_rate == 0.05 and not back.motors_armed and not back.yaw_enabled


def test_rate_and_attitude_setpoints_round_trip():
    rate = RateSetpoint(t=1.0, body_rates=np.array([0.1, -0.2, 0.3]), thrust=15.7,
                        yaw_enabled=False)
    back, armed = conv.rate_setpoint_from_msg(conv.rate_setpoint_to_msg(rate))
    np.testing.assert_allclose(back.body_rates, rate.body_rates)
    assert back.thrust == 15.7 and armed and not back.yaw_enabled
    att = AttitudeSetpoint(t=1.0, euler=np.array([0.1, 0.2, 0.3]), thrust=15.0,
                           euler_rates_ff=np.array([0, 0, 0.05]))
    back_att, armed = conv.attitude_setpoint_from_msg(conv.attitude_setpoint_to_msg(att, False))
    np.testing.assert_allclose(back_att.euler_rates_ff, [0, 0, 0.05])
    assert not armed


def test_setpoints_carry_the_thrust_direction_and_reject_a_bad_one():
    rate = RateSetpoint(t=1.0, body_rates=np.zeros(3), thrust=15.7,
                        thrust_direction=np.array([0.0, 0.6, 0.8]))
    msg = conv.rate_setpoint_to_msg(rate)
    back, _ = conv.rate_setpoint_from_msg(msg)
    np.testing.assert_allclose(back.thrust_direction, [0.0, 0.6, 0.8])
    plain, _ = conv.rate_setpoint_from_msg(
        conv.rate_setpoint_to_msg(RateSetpoint(t=1.0, body_rates=np.zeros(3), thrust=1.0)))
    assert plain.thrust_direction is None
    msg.position[-1] = math.nan
    with pytest.raises(conv.MessageError):
        conv.rate_setpoint_from_msg(msg)
    att = AttitudeSetpoint(t=1.0, euler=np.zeros(3), thrust=15.0,
                           euler_rates_ff=np.array([0.0, 0.0, 0.05]),
                           thrust_direction=np.array([0.6, 0.0, 0.8]))
    back_att, _ = conv.attitude_setpoint_from_msg(conv.attitude_setpoint_to_msg(att))
    np.testing.assert_allclose(back_att.thrust_direction, [0.6, 0.0, 0.8])
    np.testing.assert_allclose(back_att.euler_rates_ff, [0.0, 0.0, 0.05])


def test_fault_status_carries_the_fixed_keys():
    fault = FaultEstimate(t=10.01)
    fault.effectiveness[1] = 0.6
    fault.detected[1] = True
    fault.detected_at[1] = 10.01
    msg = conv.fault_estimate_to_msg(fault)
    assert [s.name for s in msg.status] == ['motor_1', 'motor_2', 'motor_3', 'motor_4']
    keys = {kv.key: kv.value for kv in msg.status[1].values}
    assert float(keys['effectiveness']) == pytest.approx(0.6)
    assert float(keys['detected_at']) == pytest.approx(10.01)
    assert 'detected_at' not in {kv.key for kv in msg.status[0].values}
    back = conv.fault_estimate_from_msg(msg)
    np.testing.assert_allclose(back.effectiveness, [1.0, 0.6, 1.0, 1.0])
    assert list(back.detected) == [False, True, False, False]


@pytest.mark.parametrize(('key', 'text'), [('effectiveness', 'x'), ('effectiveness', 'nan'),
                                           ('detected_at', 'soon'), ('detected_at', 'inf')])
def test_a_bad_fault_status_value_is_a_message_error_naming_it(key, text):
    # Nodes catch MessageError and drop the message; any other exception would escape the
    # subscription callback.
    fault = FaultEstimate(t=10.01)
    fault.detected[1] = True
    fault.detected_at[1] = 10.01
    msg = conv.fault_estimate_to_msg(fault)
    for kv in msg.status[1].values:
        if kv.key == key:
            kv.value = text
    with pytest.raises(conv.MessageError, match=f'{key} for motor_2'):
        conv.fault_estimate_from_msg(msg)


def test_wrench_round_trip():
    wrench = Wrench(t=0.2, thrust=15.7, torque=np.array([0.01, -0.02, 0.003]))
    back = conv.wrench_from_msg(conv.wrench_to_msg(wrench))
    assert back.thrust == 15.7
    np.testing.assert_allclose(back.torque, wrench.torque)


def test_nan_in_any_setpoint_or_wrench_is_a_message_error():
    # The nodes drop such a message with a warning instead of feeding NaN to their cores.
    nan = math.nan
    rate = conv.rate_setpoint_to_msg(RateSetpoint(t=0.0, body_rates=np.array([nan, 0, 0]),
                                                  thrust=15.7))
    attitude = conv.attitude_setpoint_to_msg(AttitudeSetpoint(
        t=0.0, euler=np.zeros(3), thrust=15.7, euler_rates_ff=np.array([0.0, nan, 0.0])))
    wrench = conv.wrench_to_msg(Wrench(t=0.0, thrust=nan, torque=np.zeros(3)))
    trajectory = conv.setpoint_to_msg(Setpoint(
        t=0.0, position=np.zeros(3), velocity=np.array([0.0, nan, 0.0])))
    for msg, convert in ((rate, conv.rate_setpoint_from_msg),
                         (attitude, conv.attitude_setpoint_from_msg),
                         (wrench, conv.wrench_from_msg),
                         (trajectory, conv.setpoint_from_msg)):
        with pytest.raises(conv.MessageError, match='non-finite'):
            convert(msg)


def test_builders_write_the_rep103_frames():
    est = EstimatedState(t=0.1, position=np.zeros(3), velocity=np.zeros(3), euler=np.zeros(3),
                         euler_rates=np.zeros(3), body_rates=np.zeros(3))
    odom = conv.estimated_state_to_msg(est)
    assert (odom.header.frame_id, odom.child_frame_id) == ('map', 'base_link')
    frames = {
        'rate setpoint': conv.rate_setpoint_to_msg(RateSetpoint(t=0.1, body_rates=np.zeros(3),
                                                                  thrust=1.0)),
        'attitude setpoint': conv.attitude_setpoint_to_msg(AttitudeSetpoint(
            t=0.1, euler=np.zeros(3), thrust=1.0)),
        'setpoint': conv.setpoint_to_msg(Setpoint(t=0.1, position=np.zeros(3))),
        'wrench': conv.wrench_to_msg(Wrench(t=0.1, thrust=1.0, torque=np.zeros(3))),
        'position': conv.position_to_msg(0.1, [0.0, 0.0, 0.0]),
        'velocity': conv.velocity_to_msg(0.1, [0.0, 0.0, 0.0]),
    }
    for kind, msg in frames.items():
        assert msg.header.frame_id == FRAMES[kind], kind
    assert [frames[k].header.frame_id for k in ('rate setpoint', 'attitude setpoint',
                                                'setpoint', 'wrench')] == [
        'base_link', 'map', 'map', 'base_link']


def test_a_spoofed_setpoint_frame_is_a_message_error_naming_both_frames():
    # Issue 17: a /aela/setpoint with frame_id 'spoof' was flown (5.4 m in mode NOMINAL).
    msg = conv.setpoint_to_msg(Setpoint(t=1.0, position=np.array([5.0, 0.0, 2.0])))
    msg.header.frame_id = 'spoof'
    with pytest.raises(conv.MessageError,
                       match="setpoint message in the wrong frame: frame_id 'spoof', "
                             "expected 'map'"):
        conv.setpoint_from_msg(msg)
    rate = conv.rate_setpoint_to_msg(RateSetpoint(t=1.0, body_rates=np.zeros(3),
                                                   thrust=15.0))
    rate.header.frame_id = 'map'  # the world frame where body rates are wanted
    with pytest.raises(conv.MessageError, match="frame_id 'map', expected 'base_link'"):
        conv.rate_setpoint_from_msg(rate)
    attitude = conv.attitude_setpoint_to_msg(AttitudeSetpoint(t=1.0, euler=np.zeros(3),
                                                                    thrust=15.0))
    attitude.header.frame_id = 'base_link'
    with pytest.raises(conv.MessageError, match="attitude setpoint.*expected 'map'"):
        conv.attitude_setpoint_from_msg(attitude)
    wrench = conv.wrench_to_msg(Wrench(t=1.0, thrust=15.0, torque=np.zeros(3)), 'map')
    with pytest.raises(conv.MessageError, match="wrench.*'map', expected 'base_link'"):
        conv.wrench_from_msg(wrench)


def test_odometry_in_another_frame_or_child_frame_is_a_message_error():
    q = quat_from_euler(0.0, 0.0, 0.3)
    good = conv.state_to_msg(1.0, [1, 2, 3], [0, 0, 0], q, [0, 0, 0])
    assert conv.state_from_msg(good)[0] == 1.0
    for frame, child, match in (('odom', 'base_link', "frame_id 'odom', expected 'map'"),
                                ('map', 'map', "child_frame_id 'map', expected 'base_link'"),
                                ('', '', "frame_id '', expected 'map'")):
        msg = conv.state_to_msg(1.0, [1, 2, 3], [0, 0, 0], q, [0, 0, 0], frame, child)
        with pytest.raises(conv.MessageError, match=match):
            conv.state_from_msg(msg)
        with pytest.raises(conv.MessageError, match=match):
            conv.estimated_state_from_msg(msg)
