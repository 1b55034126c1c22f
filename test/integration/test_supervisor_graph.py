"""The AELA supervisor in the full graph of real processes (lockstep, noise on, camera on).

sim -> ekf -> fdi -> rate/attitude/position controllers -> sim, with the supervisor flying a
mission over the park world: a 40 % loss on motor 2 must show the modes in order on
/aela/mode, a site away from every obstacle, and a landing with the motors stopped; killing
the ekf process mid-flight must give FAILSAFE within 0.2 s of sim time.
"""

from __future__ import annotations

import math
import os
import re
import signal
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Log
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.param_files import load_node_parameters
from quadftc_ros.core.supervisor import SupervisorConfig
from quadftc_ros.core.world import load_world
from quadftc_ros.nodes import msgs as conv
from quadftc_ros.nodes.msgs import state_from_msg, time_from_msg

DEEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                      reliability=ReliabilityPolicy.RELIABLE)
MODE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
START = [0.0, 0.0, 6.0]
MISSION = {'waypoints': [0.0, 0.0, 6.0, 10.0, 0.0, 6.0], 'cruise_speed_mps': 2.0}
WORLD = 'park'


def _start(ros_graph, sim_extra: dict | None = None, sup_extra: dict | None = None):
    ros_graph.start('sim', {'initial_position': START, 'world': WORLD, 'seed': 7,
                            'paused': True, **(sim_extra or {})})
    procs = {'ekf': ros_graph.start('ekf')}
    for name in ('fdi', 'rate_controller', 'attitude_controller', 'position_controller'):
        procs[name] = ros_graph.start(name)
    procs['supervisor'] = ros_graph.start('supervisor', {'world': WORLD, 'mission': MISSION,
                                                         **(sup_extra or {})})
    ros_graph.wait_for_nodes(['sim', 'ekf', 'fdi', 'rate_controller', 'attitude_controller',
                              'position_controller', 'supervisor'], timeout_s=60.0)
    ros_graph.release_sim()
    return procs


def _modes(messages) -> list[str]:
    seq = []
    for msg in messages:
        mode = msg.data.split(':', 1)[0]
        if not seq or seq[-1] != mode:
            seq.append(mode)
    return seq


def _wait_landed(ros_graph, modes) -> list[str]:
    """Spin until LANDED is on /aela/mode (and 1 s more); the mode texts, printed."""
    ros_graph.spin_until(lambda: any(m.data.startswith('LANDED') for m in modes),
                         timeout_s=900.0, what='LANDED on /aela/mode')
    ros_graph.spin_for(1.0)
    text = [m.data for m in modes]
    print('\n'.join(text))
    return text


def _landing_site(text: list[str]) -> np.ndarray:
    """The site (x, y) [m] named in the EMERGENCY_LANDING reason."""
    landing = next(t for t in text if t.startswith('EMERGENCY_LANDING'))
    match = re.search(r'site \((-?[\d.]+), (-?[\d.]+)\)', landing)
    assert match, landing
    return np.array([float(match.group(1)), float(match.group(2))])


def test_moderate_fault_mid_mission_lands_at_a_clear_site(ros_graph):
    modes = ros_graph.collect('/aela/mode', String, MODE_QOS)
    truth = ros_graph.collect('/sim/ground_truth', Odometry, DEEP_QOS)
    commands = ros_graph.collect('/control/motor_command', JointState, DEEP_QOS)
    markers = ros_graph.collect('/aela/markers', MarkerArray, DEEP_QOS)
    _start(ros_graph, {'fault_times': [3.0], 'fault_motors': [2], 'fault_losses': [0.4]})
    text = _wait_landed(ros_graph, modes)
    assert _modes(modes) == ['NOMINAL', 'FAULT_DETECTED', 'RECONFIGURED',
                             'EMERGENCY_LANDING', 'LANDED'], text
    assert 'motor 2' in next(t for t in text if t.startswith('FAULT_DETECTED')), text
    # The site, from the EMERGENCY_LANDING reason, is clear of every obstacle and person.
    site = _landing_site(text)
    world = load_world(WORLD)
    config = SupervisorConfig.from_dict(SupervisorConfig.own(load_node_parameters('supervisor')),
                                        load_airframe(section='nominal'))
    assert float(world.clearance(*site, 'obstacle')) >= (
        config.landing_site.required_clearance - 0.15)
    assert float(world.clearance(*site, 'person')) >= (
        config.landing_site.required_person_clearance - 0.15)
    # Landed on it (truth), and the motors were stopped afterwards.
    final = state_from_msg(truth[-1])[1]
    assert final[2] < 0.01
    print(f'site {site}, touchdown {final[:2]}, error {np.hypot(*(final[:2] - site)):.3f} m')
    assert np.hypot(*(final[:2] - site)) < 0.3
    assert np.allclose(commands[-1].velocity, 0.0)
    # The site marker shows the same site.
    shown = [m.markers[0] for m in markers if m.markers and m.markers[0].action == Marker.ADD]
    assert shown and np.hypot(shown[-1].pose.position.x - site[0],
                              shown[-1].pose.position.y - site[1]) < 0.05
    # /aela/mode is latched with depth 1: a reader that joins now (`ros2 topic echo --once`)
    # gets the current mode only, however deep its own history.
    late = ros_graph.collect('/aela/mode', String, MODE_QOS)
    ros_graph.spin_until(lambda: late, 10.0, 'the latched mode')
    ros_graph.spin_for(0.5)
    assert [m.data.split(':')[0] for m in late] == ['LANDED']


def test_killing_the_ekf_gives_failsafe_within_0_2_s_of_sim_time(ros_graph):
    modes = ros_graph.collect('/aela/mode', String, MODE_QOS)
    odom = ros_graph.collect('/ekf/odom', Odometry, DEEP_QOS)
    clock = ros_graph.collect('/clock', Clock, DEEP_QOS)
    # A short lockstep wait so that the dead ekf's 0.2 s of sim time pass in 4 s of wall time.
    procs = _start(ros_graph, {'step_timeout': 0.2})
    ros_graph.spin_until(lambda: odom and time_from_msg(odom[-1].header.stamp) > 2.0,
                         timeout_s=300.0, what='2 s of flight')
    ros_graph.group.expected_exit.add('ekf')
    os.killpg(procs['ekf'].popen.pid, signal.SIGKILL)
    ros_graph.spin_until(lambda: any(m.data.startswith('FAILSAFE') for m in modes),
                         timeout_s=120.0, what='FAILSAFE on /aela/mode')
    t_noticed = time_from_msg(clock[-1].clock)
    t_last_odom = max(time_from_msg(m.header.stamp) for m in odom)
    failsafe = next(m.data for m in modes if m.data.startswith('FAILSAFE'))
    # odom stops first; the controllers downstream stop within a step of it, and when the
    # kill falls between odom(k) and motor_command(k) the command is the first to be 0.2 s
    # old. Either names the chain the dead ekf stopped.
    assert re.search(r'no (odom|attitude_setpoint|rate_setpoint|motor_command) for',
                     failsafe), failsafe
    reported = float(re.search(r'for ([\d.]+) s', failsafe).group(1))
    assert reported <= 0.2 + 1e-9
    # The probe's clock can only be ahead of the supervisor's: this bounds it from above.
    print(f'{failsafe}; last odom {t_last_odom:.2f} s, probe clock {t_noticed:.2f} s')
    assert t_noticed - t_last_odom <= 0.2 + 0.011, (t_noticed, t_last_odom)
    assert math.isfinite(t_noticed)


def test_land_service_orders_an_emergency_landing(ros_graph):
    modes = ros_graph.collect('/aela/mode', String, MODE_QOS)
    odom = ros_graph.collect('/ekf/odom', Odometry, DEEP_QOS)
    _start(ros_graph)
    ros_graph.spin_until(lambda: odom and time_from_msg(odom[-1].header.stamp) > 1.0,
                         timeout_s=300.0, what='1 s of flight')
    response = ros_graph.call(Trigger, '/aela/land')
    assert response.success, response.message
    ros_graph.spin_until(lambda: any(m.data.startswith('EMERGENCY_LANDING') for m in modes),
                         timeout_s=300.0, what='EMERGENCY_LANDING')
    assert 'operator' in next(m.data for m in modes if m.data.startswith('EMERGENCY'))


def test_complete_loss_mid_mission_lands_on_three_rotors_at_the_site(ros_graph):
    """Motor 2 lost completely: the supervisor still lands at its site.

    The rate controller flies on three rotors (spinning, yaw given up), roll/pitch under 30 deg.
    """
    modes = ros_graph.collect('/aela/mode', String, MODE_QOS)
    truth = ros_graph.collect('/sim/ground_truth', Odometry, DEEP_QOS)
    commands = ros_graph.collect('/control/motor_command', JointState, DEEP_QOS)
    logs = ros_graph.collect('/rosout', Log, DEEP_QOS)
    # At 9 m, 2 m above tree_1 (7 m, 4 m beside the track): at 6 m the spinning vehicle
    # drifts 2 m into that tree's footprint within 2 s of the loss (docs/aela.md,
    # Limitations); since the sim has contact with shapes that is a crash (t = 4.94 s,
    # 4.77 m up), where it used to fly through the tree.
    _start(ros_graph, {'fault_times': [3.0], 'fault_motors': [2], 'fault_losses': [1.0],
                       'initial_position': [0.0, 0.0, 9.0]},
           {'mission': {'waypoints': [0.0, 0.0, 9.0, 10.0, 0.0, 9.0],
                        'cruise_speed_mps': 2.0}})
    text = _wait_landed(ros_graph, modes)
    sequence = _modes(modes)
    assert sequence[:2] == ['NOMINAL', 'FAULT_DETECTED'] and sequence[-2:] == [
        'EMERGENCY_LANDING', 'LANDED'], text
    site = _landing_site(text)
    states = [state_from_msg(m) for m in truth]
    t = np.array([s[0] for s in states])
    z = np.array([s[1][2] for s in states])
    tilt = np.array([math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (q[1]**2 + q[2]**2)))))
                     for q in (s[3] for s in states)])
    airborne = (t > 3.0) & (z > 0.05)
    spin = max(abs(float(s[4][2])) for s in states)
    final = states[-1][1]
    error = float(np.hypot(*(final[:2] - site)))
    print(f'complete loss: max tilt {tilt[airborne].max():.1f} deg, max spin {spin:.1f} '
          f'rad/s, touchdown {final[:2]}, site {site}, error {error:.3f} m')
    assert tilt[airborne].max() < 30.0 and spin > 10.0
    assert final[2] < 0.01 and error < 0.3
    assert np.allclose(commands[-1].velocity, 0.0)
    # The drifting vehicle was waited for (plan clock), and the node said so on /rosout.
    said = [m.msg for m in logs if m.name == 'supervisor']
    assert any('plan waits' in text for text in said), said[-5:]
    assert any('plan resumes' in text for text in said), said[-5:]


def test_no_free_site_in_view_searches_and_lands_on_the_ground_not_on_the_slab(ros_graph):
    """Issue 17.7: over a 1 m slab with no free site in view the supervisor searches.

    It used to land in place after site_wait, through the slab (the sim had no contact
    with shapes), unreported. In `slab_yard` the vehicle starts and flies over the slab
    (never seeing free ground), the fault stops it there; the search's second leg brings
    the free ground north of the slab into view; it lands there, on the ground, and the
    sim (with contact now) reports no collision.
    """
    modes = ros_graph.collect('/aela/mode', String, MODE_QOS)
    truth = ros_graph.collect('/sim/ground_truth', Odometry, DEEP_QOS)
    status = ros_graph.collect('/sim/status', DiagnosticArray, DEEP_QOS)
    # By path: a checkout's world (the installed share folder may predate it).
    world = str(Path(__file__).resolve().parents[2] / 'config' / 'worlds' / 'slab_yard.yaml')
    ros_graph.start('sim', {'initial_position': [0.0, 0.0, 6.0], 'world': world, 'seed': 7,
                            'paused': True, 'fault_times': [4.5], 'fault_motors': [2],
                            'fault_losses': [0.4]})
    for name in ('ekf', 'fdi', 'rate_controller', 'attitude_controller',
                 'position_controller'):
        ros_graph.start(name)
    ros_graph.start('supervisor', {'world': world, 'mission': {
        'waypoints': [0.0, 0.0, 6.0, 16.0, 0.0, 6.0], 'cruise_speed_mps': 2.0}})
    ros_graph.wait_for_nodes(['sim', 'ekf', 'fdi', 'rate_controller', 'attitude_controller',
                              'position_controller', 'supervisor'], timeout_s=60.0)
    ros_graph.release_sim()
    text = _wait_landed(ros_graph, modes)
    sequence = _modes(modes)
    assert sequence[:3] == ['NOMINAL', 'FAULT_DETECTED', 'RECONFIGURED'], text
    assert sequence[-2:] == ['EMERGENCY_LANDING', 'LANDED'], text
    searching = [t for t in text if 'searching' in t]
    assert searching and searching[0].startswith(
        'RECONFIGURED: no free site found in 4.0 s (no_free_area): searching'), text
    landing = next(t for t in text if t.startswith('EMERGENCY_LANDING'))
    assert 'found after' in landing and 'LAST RESORT' not in landing, text
    site = _landing_site(text)
    slab = load_world(world).shapes[0]
    final = state_from_msg(truth[-1])[1]
    clearance = float(slab.distance(final[0], final[1]))
    print(f'site {site}, touchdown {final}, {clearance:.2f} m from the slab')
    # On the ground beside the slab (not on its top at 1 m), clear of it, at the site.
    assert final[2] < 0.01 and clearance >= load_airframe().body_radius
    assert np.hypot(*(final[:2] - site)) < 0.3
    values = [conv.key_values_from_msg(m, 'sim') for m in status]
    values = [v for v in values if 'collision' in v]
    assert values and all(v['collision'] == '' and v['crashed'] == 'False' for v in values)
