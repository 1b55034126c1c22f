"""Replay planning without DDS: stamps from CDR, frame order, remapping, pacing, waiting."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from quadftc_ros.bag import BagWriter, qos_profile
from quadftc_ros.bag.replay import Pacer, ReplayScheduler, load_plan, parse_remaps, stamp_ns

STORE = get_typestore(Stores.ROS2_JAZZY)
T = STORE.types
STEP_NS = 10_000_000


def _time(ns: int):
    sec, nsec = divmod(ns, 10**9)
    return T['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec)


def _clock(ns: int) -> bytes:
    return bytes(STORE.serialize_cdr(T['rosgraph_msgs/msg/Clock'](clock=_time(ns)),
                                     'rosgraph_msgs/msg/Clock'))


def _point(ns: int, x: float) -> bytes:
    msg = T['geometry_msgs/msg/PointStamped'](
        header=T['std_msgs/msg/Header'](stamp=_time(ns), frame_id='map'),
        point=T['geometry_msgs/msg/Point'](x=x, y=0.0, z=0.0))
    return bytes(STORE.serialize_cdr(msg, 'geometry_msgs/msg/PointStamped'))


def _string(text: str) -> bytes:
    return bytes(STORE.serialize_cdr(T['std_msgs/msg/String'](data=text), 'std_msgs/msg/String'))


def test_stamp_is_read_from_the_cdr_of_stamped_types_only():
    assert stamp_ns('rosgraph_msgs/msg/Clock', _clock(12_340_000_000)) == 12_340_000_000
    assert stamp_ns('geometry_msgs/msg/PointStamped', _point(5 * STEP_NS, 1.0)) == 5 * STEP_NS
    big_endian = bytes(STORE.serialize_cdr(T['rosgraph_msgs/msg/Clock'](clock=_time(7)),
                                           'rosgraph_msgs/msg/Clock', little_endian=False))
    assert stamp_ns('rosgraph_msgs/msg/Clock', big_endian) == 7
    assert stamp_ns('std_msgs/msg/String', _string('abcdefghijkl')) is None
    assert stamp_ns('rosgraph_msgs/msg/Clock', b'\x00\x01') is None


def _bag(path):
    with BagWriter(path) as bag:
        clock = bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [qos_profile()])
        pos = bag.add_topic('/sim/position', 'geometry_msgs/msg/PointStamped', [qos_profile()])
        mode = bag.add_topic('/aela/mode', 'std_msgs/msg/String',
                             [qos_profile(depth=1, durability='transient_local')])
        wall = bag.add_topic('/wallstamped', 'geometry_msgs/msg/PointStamped', [qos_profile()])
        # Received out of order: position(k) logged after clock(k+1).
        bag.write(clock, 0, _clock(0))
        bag.write(clock, 1 * STEP_NS, _clock(1 * STEP_NS))
        bag.write(pos, 1 * STEP_NS, _point(0, 0.0))
        bag.write(pos, 1 * STEP_NS, _point(1 * STEP_NS, 1.0))
        bag.write(mode, 1 * STEP_NS + 5, _string('NOMINAL: x'))
        bag.write(wall, 1 * STEP_NS, _point(1_797_000_000 * 10**9, 9.0))  # a wall-time stamp
        bag.write(clock, 2 * STEP_NS, _clock(2 * STEP_NS))


def test_plan_orders_frames_by_stamp_and_puts_the_clock_first(tmp_path):
    _bag(tmp_path / 'b.mcap')
    plan = load_plan(tmp_path / 'b.mcap', remap=parse_remaps(['/sim/position:=/replay/pos']))
    times = [f.time_ns for f in plan.frames]
    assert times == [0, STEP_NS, STEP_NS + 5, 2 * STEP_NS]
    assert [m.topic for m in plan.frames[0].messages] == ['/clock', '/replay/pos']
    assert [m.topic for m in plan.frames[1].messages] == ['/clock', '/replay/pos',
                                                          '/wallstamped']
    assert plan.has_clock and plan.message_count == 7
    assert plan.topics['/aela/mode'][1][0]['durability'] == 'transient_local'
    by_log = load_plan(tmp_path / 'b.mcap', order='log')
    assert [m.topic for m in by_log.frames[1].messages][:2] == ['/clock', '/sim/position']


def test_plan_selects_and_excludes_topics(tmp_path):
    _bag(tmp_path / 'b.mcap')
    only = load_plan(tmp_path / 'b.mcap', include=['/sim/position', '/aela/mode'],
                     exclude=['/aela/mode'])
    assert set(only.topics) == {'/sim/position'} and not only.has_clock
    with pytest.raises(ValueError):
        load_plan(tmp_path / 'b.mcap', remap={'/aela/mode': '/clock'})
    with pytest.raises(ValueError):
        parse_remaps(['/a=/b'])


def test_pacer_maps_bag_time_to_wall_time_at_the_rate():
    pacer = Pacer(4.0)
    assert pacer.due(1_000_000_000, 100.0) == 100.0
    np.testing.assert_allclose(pacer.due(3_000_000_000, 100.2), 100.5, atol=1e-12)
    assert Pacer(0.0).due(9 * 10**9, 5.0) == 5.0
    with pytest.raises(ValueError):
        Pacer(float('nan'))


def test_scheduler_waits_for_the_answer_to_paced_frames_then_times_out(tmp_path):
    _bag(tmp_path / 'b.mcap')
    frames = load_plan(tmp_path / 'b.mcap').frames
    sched = ReplayScheduler(frames, rate=0.0, pace_inputs=['/sim/position'],
                            pace_timeout_s=0.5)
    assert [f.time_ns for f in sched.due_frames(0.0, -1)] == [0]  # then waits for stamp 0
    assert sched.due_frames(0.1, -1) == []
    assert [f.time_ns for f in sched.due_frames(0.2, 0)] == [STEP_NS]  # answered
    assert sched.due_frames(0.3, 0) == []
    assert [f.time_ns for f in sched.due_frames(0.8, 0)] == [STEP_NS + 5, 2 * STEP_NS]
    assert sched.done and sched.pace_timeouts == 1  # timed out on the STEP_NS frame
    report = sched.report(1.0)
    assert report['frames'] == 4 and report['pace_timeouts'] == 1


def test_a_bag_logged_on_wall_time_replays_on_sim_time_through_its_clock(tmp_path):
    # A recorder without use_sim_time (ros2 run ... recorder, rosbag2) logs the system clock:
    # the stamps still give the frames, the unstamped messages their mapped sim time.
    wall_ns = 1_797_000_000 * 10**9
    with BagWriter(tmp_path / 'w.mcap') as bag:
        clock = bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [qos_profile()])
        pos = bag.add_topic('/sim/position', 'geometry_msgs/msg/PointStamped', [qos_profile()])
        mode = bag.add_topic('/aela/mode', 'std_msgs/msg/String', [qos_profile()])
        for k in range(3):  # the graph at half real time: 2 wall steps per sim step
            bag.write(clock, wall_ns + 2 * k * STEP_NS, _clock(k * STEP_NS))
            bag.write(pos, wall_ns + 2 * k * STEP_NS + 3, _point(k * STEP_NS, float(k)))
        bag.write(mode, wall_ns + 3 * STEP_NS, _string('NOMINAL: x'))  # between k = 1, 2
    plan = load_plan(tmp_path / 'w.mcap')
    assert [f.time_ns for f in plan.frames] == [0, STEP_NS, 1.5 * STEP_NS, 2 * STEP_NS]
    assert [m.topic for m in plan.frames[2].messages] == ['/aela/mode']



@pytest.mark.parametrize('path', ['', '  '])
def test_an_empty_bag_path_is_refused_not_taken_for_the_current_folder(tmp_path, monkeypatch,
                                                                      path):
    # Path('') is '.': the first .mcap of the current folder would have been replayed.
    with BagWriter(tmp_path / 'there.mcap') as bag:
        bag.add_topic('/p', 'geometry_msgs/msg/PointStamped', [qos_profile()])
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match='no bag given'):
        load_plan(path)
