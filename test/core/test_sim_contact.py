"""Contact with the world's shapes (core/simulator.py ``set_world``, issue 17 point 7).

A vehicle coming down onto an obstacle stands on its top like on the ground; one that
enters a shape's footprint grown by the body radius any other way (its side, the edge of
its top, a person) is stopped there and reported as a crash. Without shapes, and with
shapes it never touches, the simulator is the ground-plane model to the bit.
"""

from __future__ import annotations

import hashlib
import math
import struct

import numpy as np
import pytest

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.sensors import SensorNoiseConfig
from quadftc_ros.core.sim_session import SimSession
from quadftc_ros.core.simulator import FaultEvent, SimConfig, Simulator
from quadftc_ros.core.world import OBSTACLE, PERSON, Shape, World

AIRFRAME = load_airframe()
R = AIRFRAME.body_radius
HOVER = AIRFRAME.hover_speed
QUIET = SensorNoiseConfig(enabled=False)
SLAB = Shape('slab', OBSTACLE, 'box', (0.0, 0.0), 1.0, size=(4.0, 4.0))
BLOCK = Shape('block', OBSTACLE, 'box', (4.0, 0.0), 6.0, size=(2.0, 4.0))


def _world(*shapes: Shape) -> World:
    return World('test', (-50.0, 50.0, -50.0, 50.0), 0.0, tuple(shapes))


def _sim(position, *shapes: Shape, **kwargs) -> Simulator:
    kwargs.setdefault('noise', QUIET)
    sim = Simulator(SimConfig(initial_position=position, **kwargs), AIRFRAME)
    if shapes:
        sim.set_world(_world(*shapes), R)
    return sim


def _pitch_command(sim: Simulator, pitch_ref: float, z_ref: float) -> list[float]:
    """A PD loop on the true pitch and height: flies forward (+x) at pitch_ref [rad]."""
    st = sim.state
    qw, qx, qy, qz = st.quaternion
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (qw * qy - qz * qx))))
    d = 200.0 * (pitch_ref - pitch) - 20.0 * st.angular_velocity[1]
    base = (HOVER / math.sqrt(math.cos(pitch_ref)) + 50.0 * (z_ref - st.position[2])
            - 20.0 * st.velocity[2])
    return [base - d, base, base + d, base]  # T3 > T1: pitch up, thrust tilts to +x


def test_a_vehicle_descending_onto_a_slab_stands_on_its_top_and_lifts_off_again():
    sim = _sim((0.2, -0.1, 3.0), SLAB)
    for _ in range(600):  # 3 % below hover speed: sinks 2 m in ~2.7 s
        sim.step([0.97 * HOVER] * 4)
    assert sim.crash is None and sim.on_ground
    assert sim.touchdown_shape is SLAB
    assert sim.touchdown.position[2] == pytest.approx(1.0, abs=0.01)  # the slab's top
    assert sim.touchdown.vertical_speed < -1.0
    np.testing.assert_allclose(sim.state.position, [0.2, -0.1, 1.0], atol=0.01)
    np.testing.assert_allclose(sim.state.velocity, 0.0, atol=1e-12)
    # At rest on the top the accelerometer reads the reaction, +g along body z.
    np.testing.assert_allclose(sim.specific_force, [0.0, 0.0, AIRFRAME.gravity], atol=1e-9)
    for _ in range(100):  # still standing a second later
        sim.step([0.97 * HOVER] * 4)
    assert sim.state.position[2] == pytest.approx(1.0, abs=0.01)
    for _ in range(100):
        sim.step([1.05 * HOVER] * 4)
    assert not sim.on_ground and sim.state.position[2] > 1.3


def test_flying_into_a_side_stops_the_vehicle_at_the_grown_footprint_and_reports_a_crash():
    sim = _sim((0.0, 0.0, 3.0), BLOCK)
    for _ in range(500):
        sim.step(_pitch_command(sim, math.radians(10.0), 3.0))
        if sim.crash is not None:
            break
    crash = sim.crash
    assert crash is not None and crash.kind == 'side' and crash.shape is BLOCK
    # The block's face is at x = 3: base_link stops one body radius before it.
    assert crash.position[0] == pytest.approx(3.0 - R, abs=1e-3)
    assert crash.speed > 1.0  # it was flying at it
    stopped = sim.state.position
    np.testing.assert_allclose(stopped, crash.position, atol=1e-12)
    np.testing.assert_allclose(sim.state.velocity, 0.0, atol=1e-12)
    for _ in range(100):  # frozen until reset, whatever the rotors do
        sim.step([1.2 * HOVER] * 4)
    np.testing.assert_allclose(sim.state.position, stopped, atol=1e-12)
    assert _world(BLOCK).collision(sim.state.position, R - 1e-6) is None  # not inside
    sim.reset()
    assert sim.crash is None
    np.testing.assert_allclose(sim.state.position, [0.0, 0.0, 3.0])


def test_coming_down_with_base_link_off_the_top_strikes_its_edge():
    # 0.2 m outside the slab's footprint: the body (radius 0.35 m) overlaps the top's edge.
    sim = _sim((2.2, 0.0, 3.0), SLAB)
    for _ in range(600):
        sim.step([0.97 * HOVER] * 4)
        if sim.crash is not None:
            break
    assert sim.crash is not None and sim.crash.kind == 'edge'
    assert sim.crash.position[2] == pytest.approx(1.0, abs=1e-3)
    assert sim.touchdown is None  # not a landing


def test_any_contact_with_a_person_is_a_crash_and_far_shapes_change_nothing():
    walker = Shape('walker', PERSON, 'cylinder', (0.0, 0.0), 1.8, radius=0.3)
    sim = _sim((0.0, 0.0, 3.0), walker)
    for _ in range(600):
        sim.step([0.97 * HOVER] * 4)
        if sim.crash is not None:
            break
    assert sim.crash is not None and sim.crash.kind == 'person'
    assert sim.crash.position[2] == pytest.approx(1.8, abs=1e-3)  # its head, not a landing
    # A vehicle already inside a shape (the world attached there) crashes at once.
    sim = _sim((4.0, 0.0, 3.0), BLOCK)
    sim.step([HOVER] * 4)
    assert sim.crash is not None and sim.crash.kind == 'inside'


def test_set_world_refuses_a_bad_radius_and_none_removes_the_shapes():
    sim = _sim((0.2, 0.0, 3.0))
    with pytest.raises(ValueError, match='body_radius'):
        sim.set_world(_world(SLAB), float('nan'))
    sim.set_world(_world(SLAB), R)
    sim.set_world(None, R)
    for _ in range(600):
        sim.step([0.97 * HOVER] * 4)
    assert sim.touchdown.position[2] == 0.0 and sim.touchdown_shape is None


def _scripted_run(sim: Simulator) -> tuple[str, np.ndarray]:
    """Flight, a fault inside a substep, touchdown, rest, lift-off: every output hashed."""
    out: list[float] = []
    for k in range(400):
        if k < 150:
            d = 1.0 * math.sin(0.07 * k)
            command = [HOVER + d, HOVER - d, HOVER - 0.5 * d, HOVER + 0.5 * d]
        elif k < 330:
            command = [0.95 * HOVER] * 4
        else:
            command = [1.08 * HOVER] * 4
        sim.step(command)
        sample = sim.sensors()
        st = sim.state
        out.extend([*st.position, *st.velocity, *st.quaternion, *st.angular_velocity,
                    *st.rotor_speeds, *sample.gyro, *sample.accel, *sample.position])
    return (hashlib.sha256(struct.pack(f'{len(out)}d', *out)).hexdigest(),
            np.array(out).reshape(400, -1))


def _reference_sim() -> Simulator:
    return Simulator(SimConfig(initial_position=(1.0, -2.0, 2.0), seed=9,
                               fault_schedule=[FaultEvent(2.0034, 1, 0.1)]), AIRFRAME)


def test_without_shapes_and_with_untouched_shapes_the_run_is_bit_identical_to_before():
    # Digest of this run recorded with the simulator before contact with shapes existed
    # (commit 54980e2, x86-64 Linux, the project's venv): IEEE float math throughout.
    before = '9bd429c30f40c14078911f5b69f99c23fd72d06e1ea94f4cf1a65f446d2132d0'
    digest, log = _scripted_run(_reference_sim())
    assert digest == before
    far = _reference_sim()
    far.set_world(_world(Shape('far', OBSTACLE, 'box', (100.0, 0.0), 5.0, size=(2.0, 2.0))),
                  R)
    assert _scripted_run(far)[0] == before
    # A wall 2 cm beyond the body's reach at the path's closest approach: the periods near
    # it are integrated substep by substep with the contact check, to the same bits.
    x_face = float(log[:, 0].min()) - R - 0.02
    wall = Shape('wall', OBSTACLE, 'box', (x_face - 1.0, 0.0), 10.0, size=(2.0, 30.0))
    near = _reference_sim()
    near.set_world(_world(wall), R)
    checked = []
    original = near._near_shapes
    near._near_shapes = lambda x: checked.append(original(x)) or checked[-1]
    assert _scripted_run(near)[0] == before
    assert near.crash is None and sum(1 for c in checked if c) >= 3


def test_a_crash_and_a_touchdown_on_a_top_are_named_on_sim_status_at_once():
    session = SimSession(_sim((0.0, 0.0, 3.0)))
    session.watch_world(_world(BLOCK), R)
    for _ in range(500):
        sim = session.simulator
        session.on_command(sim.step_index, _pitch_command(sim, math.radians(10.0), 3.0))
        if session.collision:
            break
    assert session.simulator.crash is not None
    status = session.status_values()
    assert status['crashed'] is True
    assert status['collision'].startswith('obstacle block at t=')
    assert 'struck its side at' in status['collision'] and '6.0 m tall' in status['collision']
    session.simulator.reset()
    session.restart()
    assert session.collision == '' and session.status_values()['crashed'] is False
    session = SimSession(_sim((0.2, -0.1, 3.0)))
    session.watch_world(_world(SLAB), R)
    for _ in range(600):
        session.on_command(session.step_index, [0.97 * HOVER] * 4)
    assert 'touched down on its top' in session.collision
    assert session.status_values()['crashed'] is False
