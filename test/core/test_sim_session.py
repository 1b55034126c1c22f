"""Unit tests of core/sim_session.py: lockstep and realtime stepping policy, pause, counters."""

import math

import pytest

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.sensors import SensorNoiseConfig
from quadftc_ros.core.sim_session import SimSession
from quadftc_ros.core.simulator import FaultEvent, SimConfig, Simulator

AIRFRAME = load_airframe()
HOVER = [AIRFRAME.hover_speed] * 4


def _session(**kwargs) -> SimSession:
    sim = Simulator(SimConfig(initial_position=(0.0, 0.0, 5.0),
                              noise=SensorNoiseConfig(enabled=False)), AIRFRAME)
    return SimSession(sim, **kwargs)


def test_lockstep_steps_exactly_once_per_command_for_the_current_step():
    session = _session()
    assert session.on_command(0, HOVER)
    assert session.step_index == 1
    assert not session.on_command(0, HOVER)   # stale duplicate
    assert not session.on_command(5, HOVER)   # future
    assert session.step_index == 1
    assert session.ignored_commands == 2
    assert session.on_command(1, HOVER)
    assert session.step_index == 2


def test_lockstep_does_not_advance_without_commands_until_the_timeout():
    session = _session(step_timeout=0.5)
    session.outputs_published(100.0)
    assert not session.poll(100.3)
    assert session.step_index == 0
    assert session.poll(100.6)
    assert (session.step_index, session.timeouts) == (1, 1)
    # The wait restarts only when the node publishes the new outputs.
    assert not session.poll(100.7)


def test_malformed_commands_are_ignored_and_counted():
    session = _session()
    assert not session.on_command(0, [1.0, 2.0])
    assert not session.on_command(0, [float('nan')] * 4)
    assert session.ignored_commands == 2 and 'malformed' in session.last_error
    assert session.step_index == 0


def test_pause_holds_the_step_and_release_steps_with_the_held_command():
    session = _session(paused=True)
    session.outputs_published(0.0)
    assert not session.on_command(0, HOVER)
    assert not session.poll(1e6)
    assert session.step_index == 0
    assert session.release()
    assert session.step_index == 1


def test_realtime_paces_by_the_wall_clock_and_counts_overruns():
    session = _session(mode='realtime')
    session.on_command(123, [300.0] * 4)      # any stamp: the latest command is used
    assert session.command == [300.0] * 4
    assert not session.poll(10.0)              # anchors the schedule
    assert not session.poll(10.005)
    assert session.poll(10.0101)
    assert session.poll(10.0201)
    assert session.step_index == 2 and session.overruns == 0
    assert session.poll(10.2)                  # far behind: one step, one overrun
    assert session.step_index == 3 and session.overruns == 1
    assert not session.poll(10.205)


def test_invalid_mode_and_timeout_are_rejected():
    with pytest.raises(ValueError):
        _session(mode='fast')
    with pytest.raises(ValueError):
        _session(step_timeout=0.0)


def test_reset_with_a_start_step_keeps_time_running_and_rearms_the_schedule():
    sim = Simulator(SimConfig(initial_position=(0.0, 0.0, 5.0),
                              fault_schedule=[FaultEvent(0.02, 0, 0.3)],
                              noise=SensorNoiseConfig(enabled=False)), AIRFRAME)
    for _ in range(5):
        sim.step(HOVER)
    assert sim.motor_loss[0] == 0.3
    sim.reset(start_step=5)
    assert sim.step_index == 5 and sim.t == pytest.approx(0.05)
    assert sim.episode_time == 0.0 and sim.motor_loss[0] == 0.0
    sim.step(HOVER)
    sim.step(HOVER)
    assert sim.motor_loss[0] == 0.0
    sim.step(HOVER)   # episode time 0.02 reached at the start of this step
    assert sim.motor_loss[0] == 0.3


def test_status_values_report_counters_loss_and_touchdown():
    session = _session(step_timeout=0.1)
    session.simulator.set_motor_loss([0.0, 0.4, 0.0, 0.0])
    session.outputs_published(0.0)
    session.poll(1.0)
    values = session.status_values()
    assert values['step'] == 1 and values['timeouts'] == 1 and session.degraded
    assert values['motor_loss'] == '0,0.4,0,0'
    assert values['touchdown'] is False and values['on_ground'] is False


def test_realtime_latency_is_publish_to_command_of_the_same_step():
    """p50/p99 are measured from the publish of step k to the first command stamped k."""
    session = _session(mode='realtime')
    assert math.isnan(session.latency_percentiles_ms()[0])
    wall = 100.0
    assert not session.poll(wall - 0.01)  # anchors the schedule: first step due at `wall`
    for k in range(100):
        session.outputs_published(wall)
        # 1 ms round trip, 5 ms on one step in a hundred; a duplicate adds no sample.
        delay = 0.005 if k == 50 else 0.001
        session.on_command(session.step_index, HOVER, wall + delay)
        session.on_command(session.step_index, HOVER, wall + 0.009)
        wall += 0.01
        assert session.poll(wall - 0.01 + 1e-6)
    p50, p99 = session.latency_percentiles_ms()
    assert session.latency_count == 100
    assert p50 == pytest.approx(1.0, abs=1e-6)
    assert 1.0 < p99 <= 5.0
    assert session.status_values()['latency_samples'] == 100


def test_realtime_counts_the_steps_whose_own_command_came_back_in_time():
    session = _session(mode='realtime')
    session.poll(0.0)                          # anchors the schedule at step 0
    for k in range(10):
        if k % 2 == 0:                         # every other step answered while current
            assert not session.on_command(k, HOVER, 0.001 + 0.01 * k)
        assert session.poll(0.01 * (k + 1) + 1e-4)
    assert session.realtime_steps == 10 and session.own_step_answers == 5
    assert session.status_values()['own_step_fraction'] == pytest.approx(0.5)
    session.on_command(3, HOVER, 0.2)          # a late answer for an old step: not counted
    assert session.own_step_answers == 5


def test_sustained_overruns_are_a_timing_problem_and_clear_after_the_window():
    session = _session(mode='realtime')
    t = 0.0
    session.poll(t)
    for _ in range(4):                         # four late starts: a hiccup, not overload
        t += 0.05
        session.poll(t)
    assert session.recent_overruns() == 4 and session.timing_problem() == ''
    t += 0.05
    session.poll(t)
    assert session.recent_overruns() == 5
    assert 'overloaded: 5 of the last 100 steps' in session.timing_problem()
    assert session.status_values()['recent_overruns'] == 5
    for _ in range(100):                       # 100 steps on time: the window forgets them
        t += 0.01
        session.poll(t + 1e-4)
    assert session.recent_overruns() == 0 and session.timing_problem() == ''


def test_the_episode_ends_with_the_step_at_end_time_and_holds_it():
    session = _session(end_time=0.03, step_timeout=0.5)
    for k in range(3):
        assert session.on_command(k, HOVER)
    assert session.step_index == 3 and session.ended  # step 3 (t = 0.03 s) is the last
    session.outputs_published(10.0)
    assert not session.on_command(3, HOVER)   # its command is taken, nothing steps
    assert not session.poll(20.0)             # nor on a timeout
    assert (session.step_index, session.timeouts, session.ignored_commands) == (3, 0, 0)
    # A later end goes on at once with the held command.
    assert session.set_end_time(0.05)
    assert session.step_index == 4 and not session.ended


def test_realtime_stops_pacing_at_the_end():
    session = _session(mode='realtime', end_time=0.01)
    assert not session.poll(10.0)
    assert session.poll(10.0101)
    assert session.ended
    assert not session.poll(10.0201) and not session.poll(11.0)
    assert session.step_index == 1 and session.overruns == 0


def test_end_time_counts_from_the_episode_start_and_must_be_non_negative():
    session = _session(end_time=0.02)
    sim = session.simulator
    sim.reset(start_step=session.next_episode_start())
    session.restart()
    assert sim.step_index == 2 and not session.ended  # a reset starts a full episode
    assert session.on_command(2, HOVER) and session.on_command(3, HOVER)
    assert session.ended and sim.step_index == 4
    with pytest.raises(ValueError):
        session.set_end_time(-1.0)


def test_a_new_episode_starts_after_every_stamp_of_the_old_one():
    # The old episode's outputs are stamped k + 1 at most (pipelined setpoints of step k).
    session = _session()
    assert session.on_command(0, HOVER)
    assert session.next_episode_start() == session.step_index + 2


def test_realtime_keeps_the_newest_step_command_when_they_arrive_out_of_order():
    session = _session(mode='realtime')
    session.on_command(5, [400.0] * 4)
    session.on_command(4, [300.0] * 4)         # older step, arriving late: ignored
    assert session.command == [400.0] * 4 and session.ignored_commands == 1
    session.on_command(6, [410.0] * 4)
    assert session.command == [410.0] * 4


def test_a_flight_into_a_shape_is_reported_once_with_the_shape_and_cleared_on_reset():
    # The vehicle hovers at 5 m: inside a 6 m tall block's footprint (grown by the body
    # radius) once that block is added, above a 4 m one. The sim stops it there (a crash
    # "inside it": the block appeared around it) and reports it at once.
    from quadftc_ros.core.world import OBSTACLE, Shape, World

    tall = Shape('block', OBSTACLE, 'box', (0.3, 0.0), 6.0, size=(0.4, 0.4))
    low = Shape('bench', OBSTACLE, 'box', (0.0, 0.0), 4.0, size=(2.0, 2.0))
    session = _session()
    session.watch_world(World('test', (-50, 50, -50, 50), 0.0, (low,)), AIRFRAME.body_radius)
    for _ in range(20):
        session.on_command(session.step_index, session.simulator.motor_command)
    assert session.collision == '' and session.status_values()['collision'] == ''
    session.watch_world(World('test', (-50, 50, -50, 50), 0.0, (low, tall)),
                        AIRFRAME.body_radius)
    for _ in range(20):
        session.on_command(session.step_index, session.simulator.motor_command)
    assert session.collision.startswith('obstacle block at t=')
    assert '6.0 m tall' in session.status_values()['collision']
    assert 'inside it' in session.collision and session.status_values()['crashed'] is True
    session.restart()
    assert session.collision == ''


def test_world_collision_is_inside_the_grown_footprint_and_below_the_top():
    from quadftc_ros.core.world import OBSTACLE, PERSON, Shape, World

    slab = Shape('slab', OBSTACLE, 'box', (0.0, 0.0), 1.0, size=(4.0, 4.0))
    person = Shape('walker', PERSON, 'cylinder', (10.0, 0.0), 1.8, radius=0.3)
    world = World('test', (-50, 50, -50, 50), 0.0, (slab, person))
    assert world.collision((0.0, 0.0, 0.5), 0.3)[0] is slab
    assert world.collision((2.2, 0.0, 0.5), 0.3)[1] == pytest.approx(0.1)  # 0.2 m outside
    assert world.collision((2.4, 0.0, 0.5), 0.3) is None
    assert world.collision((0.0, 0.0, 1.01), 0.3) is None  # above the top
    assert world.collision((10.4, 0.0, 1.0), 0.3)[0] is person
