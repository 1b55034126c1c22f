"""Supervisor mode machine: every row of the decision table, watchdog, landing sequence.

The vehicle here tracks the setpoint perfectly (estimate = last setpoint, the ground stops
it at z = 0) so that the tests isolate the supervisor's logic; the camera is a flat-world
renderer with known obstacles.
"""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.frames import rotation_matrix_from_euler
from quadftc_ros.core.landing_site import CameraModel
from quadftc_ros.core.supervisor import (
    EMERGENCY_LANDING,
    FAILSAFE,
    FAULT_DETECTED,
    LANDED,
    LAST_RESORT,
    NOMINAL,
    RECONFIGURED,
    HealthReport,
    Supervisor,
    SupervisorConfig,
    decide,
    search_pattern,
)
from quadftc_ros.core.types import EstimatedState, FaultEstimate

AIRFRAME = load_airframe(section='nominal')
CAMERA = CameraModel(width=160, height=120, fx=100.0, fy=100.0, cx=79.5, cy=59.5)
GROUND, OBSTACLE, PERSON = 150, 60, 230
TS = 0.01
# A coarser site grid than the node's (120 instead of 240 cells a side) keeps these
# closed-loop logic tests fast; the detector itself is tested at full size.
CONFIG = SupervisorConfig(waypoints=((0.0, 0.0, 8.0), (20.0, 0.0, 8.0)),
                          landing_site=replace(SupervisorConfig().landing_site,
                                               grid_cells_max=120))


def render(shapes, position, euler, background=GROUND, ground_z=0.0):
    """Flat-world camera: discs (x, y, r, value) painted on the ground plane z = ground_z."""
    r_map_cam = rotation_matrix_from_euler(*euler) @ CAMERA.body_from_camera
    v, u = np.mgrid[0:CAMERA.height, 0:CAMERA.width].astype(float)
    rays = np.stack([(u - CAMERA.cx) / CAMERA.fx, (v - CAMERA.cy) / CAMERA.fy,
                     np.ones_like(u)], axis=-1) @ r_map_cam.T
    s = (ground_z - position[2]) / rays[..., 2]
    gx, gy = position[0] + s * rays[..., 0], position[1] + s * rays[..., 1]
    image = np.full(u.shape, background, dtype=np.uint8)
    for cx, cy, r, value in shapes:
        image[np.hypot(gx - cx, gy - cy) <= r] = value
    return image


def fault_at(t_fault, motor_losses):
    """FDI output that detects the given losses (motor index -> loss) from t_fault on."""
    def fdi(t):
        fault = FaultEstimate(t)
        if t >= t_fault:
            for motor, loss in motor_losses.items():
                fault.effectiveness[motor - 1] = 1.0 - loss
                fault.detected[motor - 1] = True
                fault.detected_at[motor - 1] = t_fault
        return fault
    return fdi


def healthy(t):
    return FaultEstimate(t)


def fly(sup, t_end, fdi=healthy, shapes=(), start=(0.0, 0.0, 8.0), background=GROUND,
        health=None, hook=None, image_every=20, ground_z=0.0, floor=None):
    """Closed loop with perfect tracking (the ground at ``ground_z`` stops it).

    ``floor``: the height [m] that stops it instead (e.g. the top of a slab it is over).
    """
    floor = ground_z if floor is None else floor
    pos = np.array(start, dtype=float)
    vel = np.zeros(3)
    out = []
    for k in range(int(round(t_end / TS))):
        t = k * TS
        est = EstimatedState(t, pos.copy(), vel.copy(), np.zeros(3), np.zeros(3), np.zeros(3))
        image = render(shapes, pos, (0, 0, 0), background, ground_z) if (
            k % image_every == 0 and pos[2] > ground_z + 1.0) else None
        if hook is not None:
            hook(sup, t)
        sp = sup.update(est, fdi(t), image=image, camera=CAMERA if image is not None else None,
                        health=health(t) if health else None)
        out.append(sp)
        new = sp.position.copy()
        new[2] = max(new[2], floor)
        vel = (new - pos) / TS
        pos = new
    return out


def modes(sup):
    seq = []
    for _, mode, _ in sup.transitions:
        if not seq or seq[-1] != mode:
            seq.append(mode)
    return seq


def test_no_fault_flies_the_mission_in_nominal():
    sup = Supervisor(CONFIG, AIRFRAME)
    sps = fly(sup, 20.0)
    assert modes(sup) == [NOMINAL]
    np.testing.assert_allclose(sps[-1].position, [20.0, 0.0, 8.0], atol=1e-6)
    assert all(sp.motors_armed for sp in sps)


def test_moderate_fault_reconfigures_then_lands_at_the_site_and_stops_motors():
    sup = Supervisor(CONFIG, AIRFRAME)
    sps = fly(sup, 60.0, fdi=fault_at(5.0, {2: 0.4}))
    assert modes(sup) == [NOMINAL, FAULT_DETECTED, RECONFIGURED, EMERGENCY_LANDING, LANDED]
    t_detect = next(t for t, m, _ in sup.transitions if m == FAULT_DETECTED)
    assert t_detect == pytest.approx(5.0)
    reasons = ' | '.join(r for _, _, r in sup.transitions)
    assert 'motor 2 loss 40 %' in reasons and 'site' in reasons
    assert not sps[-1].motors_armed
    # Free ground: the site is where the vehicle stopped, and it landed on it.
    np.testing.assert_allclose(sps[-1].position[:2], sup.chosen_site[:2], atol=0.05)
    assert sps[-1].position[2] <= 0.0


def test_site_is_chosen_away_from_an_obstacle_under_the_vehicle():
    sup = Supervisor(CONFIG, AIRFRAME)
    # The vehicle brakes near x ~ 4 m: a 2 m obstacle is right there.
    shapes = [(4.5, 0.0, 2.0, OBSTACLE)]
    fly(sup, 60.0, fdi=fault_at(4.0, {2: 0.4}), shapes=shapes)
    assert sup.mode == LANDED
    site = sup.chosen_site
    clearance = np.hypot(site[0] - 4.5, site[1]) - 2.0
    assert clearance >= CONFIG.landing_site.required_clearance - 0.1


def test_on_raised_ground_the_site_detector_projects_onto_that_ground():
    # Ground 5 m up (a plateau world): the camera's rays must be cut with z = 5, or every
    # image is read 13/8 too large and the obstacle's edge lands in the wrong place.
    ground = 5.0
    config = replace(CONFIG, waypoints=((0.0, 0.0, ground + 8.0), (20.0, 0.0, ground + 8.0)))
    sup = Supervisor(config, AIRFRAME, SimpleNamespace(ground_z=ground))
    # One frame from 8 m above that ground: a point 2.5 m off the nadir inside a 3 m disc is
    # seen as ground, one 3.5 m off as obstacle (read with z = 0, 2.5 m would map to 4.1 m).
    position = np.array([0.0, 0.0, ground + 8.0])
    frame = sup.detector.analyse(render([(0.0, 0.0, 3.0, GROUND)], position, (0, 0, 0),
                                        OBSTACLE, ground), CAMERA, position, np.zeros(3))
    assert frame.observed_class((2.5, 0.0)) == frame.observed_class((0.0, 0.0))
    assert frame.observed_class((3.5, 0.0)) != frame.observed_class((0.0, 0.0))
    # Obstacles everywhere but a 1.6 m clearing ahead of where the vehicle brakes.
    clearing = (7.0, 0.0, 1.6)
    fly(sup, 60.0, fdi=fault_at(4.0, {2: 0.4}), shapes=[(*clearing, GROUND)],
        background=OBSTACLE, start=(0.0, 0.0, ground + 8.0), ground_z=ground)
    assert sup.mode == LANDED
    site = sup.chosen_site
    assert site[2] == pytest.approx(ground)
    clearance = clearing[2] - np.hypot(site[0] - clearing[0], site[1] - clearing[1])
    assert clearance >= config.landing_site.required_clearance - 0.1


def test_minor_fault_continues_the_mission():
    sup = Supervisor(CONFIG, AIRFRAME)
    sps = fly(sup, 25.0, fdi=fault_at(3.0, {1: 0.05}))
    assert modes(sup) == [NOMINAL, FAULT_DETECTED, RECONFIGURED]
    assert 'continue' in sup.mode_reason
    np.testing.assert_allclose(sps[-1].position, [20.0, 0.0, 8.0], atol=1e-6)


def test_moderate_fault_continues_when_configured():
    sup = Supervisor(replace(CONFIG, continue_on_moderate_fault=True), AIRFRAME)
    sps = fly(sup, 30.0, fdi=fault_at(3.0, {3: 0.3}))
    assert modes(sup) == [NOMINAL, FAULT_DETECTED, RECONFIGURED]
    np.testing.assert_allclose(sps[-1].position, [20.0, 0.0, 8.0], atol=1e-6)
    assert sup.limits.speed_xy <= CONFIG.limits.nominal.speed_xy


def test_major_fault_lands_at_once_with_yaw_given_up():
    sup = Supervisor(CONFIG, AIRFRAME)
    sps = fly(sup, 60.0, fdi=fault_at(5.0, {4: 0.6}))
    assert modes(sup) == [NOMINAL, FAULT_DETECTED, EMERGENCY_LANDING, LANDED]
    t_fd = [t for t, m, _ in sup.transitions if m in (FAULT_DETECTED, EMERGENCY_LANDING)]
    assert t_fd[0] == t_fd[1] == pytest.approx(5.0)  # no waiting
    after = [sp for sp in sps if sp.t > 5.02]
    assert not any(sp.yaw_enabled for sp in after)


def test_complete_rotor_loss_lands_at_once():
    decision = decide(CONFIG, fault_at(0.0, {1: 1.0})(0.0), height=8.0, speed=2.0,
                      phase='cruise')
    assert decision.action == 'land_now' and not decision.yaw_enabled


def test_two_faulty_motors_land_at_once():
    sup = Supervisor(CONFIG, AIRFRAME)
    fly(sup, 60.0, fdi=fault_at(5.0, {1: 0.2, 2: 0.2}))
    assert modes(sup) == [NOMINAL, FAULT_DETECTED, EMERGENCY_LANDING, LANDED]
    assert '2 faulty motors' in sup.transitions[1][2]


def test_fault_at_low_altitude_lands_in_place():
    cfg = replace(CONFIG, waypoints=((0.0, 0.0, 8.0),))
    sup = Supervisor(cfg, AIRFRAME)
    sps = fly(sup, 30.0, fdi=fault_at(0.5, {2: 0.4}), start=(3.0, 1.0, 1.2))
    assert modes(sup) == [NOMINAL, FAULT_DETECTED, EMERGENCY_LANDING, LANDED]
    assert 'land in place' in sup.transitions[1][2]
    np.testing.assert_allclose(sps[-1].position[:2], [3.0, 1.0], atol=0.05)


def test_fault_during_takeoff_lands_back_in_place():
    sup = Supervisor(CONFIG, AIRFRAME)
    sps = fly(sup, 40.0, fdi=fault_at(3.0, {2: 0.3}), start=(1.0, 2.0, 0.0))
    assert modes(sup) == [NOMINAL, FAULT_DETECTED, EMERGENCY_LANDING, LANDED]
    assert 'take-off' in sup.transitions[1][2]
    np.testing.assert_allclose(sps[-1].position[:2], [1.0, 2.0], atol=0.05)


def test_fault_on_the_ground_inhibits_take_off():
    sup = Supervisor(CONFIG, AIRFRAME)
    cfg_sup = Supervisor(CONFIG, AIRFRAME)
    del cfg_sup
    # Fault present from the first step while resting on the ground: decide() says stay.
    decision = decide(CONFIG, fault_at(0.0, {3: 0.2})(0.0), height=0.0, speed=0.0,
                      phase='ground')
    assert decision.action == 'stay_down'
    sps = fly(sup, 1.0, fdi=fault_at(0.0, {3: 0.2}), start=(0.0, 0.0, 0.0))
    # The first step starts the take-off; the fault then stops it at once.
    assert sup.mode in (LANDED, EMERGENCY_LANDING)
    assert sps[-1].position[2] < 0.5


# A 10 s search budget (60 s by default) keeps the no-free-site tests short. Braking from
# the fault at 5 s, the vehicle stops at (7.76, 0) (the search's centre).
SEARCH = replace(CONFIG, site_search_time=10.0)
STOP = np.array([7.7625, 0.0])


def _landing_reason(sup) -> str:
    return next(r for _, m, r in sup.transitions if m == EMERGENCY_LANDING)


def test_nothing_landable_searches_then_lands_in_place_as_the_last_resort_and_says_so():
    sup = Supervisor(SEARCH, AIRFRAME)
    sps = fly(sup, 45.0, fdi=fault_at(5.0, {2: 0.4}), background=OBSTACLE)
    assert modes(sup) == [NOMINAL, FAULT_DETECTED, RECONFIGURED, EMERGENCY_LANDING, LANDED]
    t_search, _, searching = next(tr for tr in sup.transitions if 'searching' in tr[2])
    t_land = next(t for t, m, _ in sup.transitions if m == EMERGENCY_LANDING)
    t_wait = next(t for t, m, _ in sup.transitions if m == RECONFIGURED)
    assert t_search - t_wait == pytest.approx(SEARCH.site_wait, abs=0.02)
    assert 'no free site found in 4.0 s (no_free_area): searching 20 m around' in searching
    np.testing.assert_allclose(sup.search.center, STOP, atol=0.01)
    # It searched for the whole budget and flew the spiral away from where it stopped ...
    assert t_land - t_search == pytest.approx(SEARCH.site_search_time, abs=0.02)
    flown = max(float(np.max(np.abs(sp.position[:2] - STOP))) for sp in sps)
    assert flown >= SEARCH.site_search_spacing - 0.01
    # ... and only then landed in place, named as the last resort, over what it saw.
    reason = _landing_reason(sup)
    assert reason.startswith(f'{LAST_RESORT}: no landable ground seen in 14.0 s')
    assert reason.endswith('landing in place over an obstacle')
    assert any(LAST_RESORT in text for _, text in sup.events)


def test_a_last_resort_landing_on_something_raised_is_detected_and_stops_the_motors():
    # Everything below is a 1 m slab's top: the last resort comes down on it, at 1 m. The
    # normal touchdown test (height < 0.4 m) would never fire; this one does, disarmed.
    sup = Supervisor(SEARCH, AIRFRAME)
    sps = fly(sup, 45.0, fdi=fault_at(5.0, {2: 0.4}), background=OBSTACLE, floor=1.0)
    assert sup.mode == LANDED and not sps[-1].motors_armed
    assert _landing_reason(sup).startswith(LAST_RESORT)
    assert sps[-1].position[2] == pytest.approx(1.0, abs=1e-9)


def test_no_free_site_in_view_searches_and_lands_at_one_found_away_from_the_stop():
    # Obstacles everywhere but a 3 m free disc 11 m north of the stop: out of view there
    # (the view reaches 6.4 m to the side at 8 m), in view from the second search leg.
    disc = (STOP[0] + 6.0, 11.0, 3.0)
    sup = Supervisor(SEARCH, AIRFRAME)
    sps = fly(sup, 60.0, fdi=fault_at(5.0, {2: 0.4}), background=OBSTACLE,
              shapes=[(*disc, GROUND)])
    # (The site is the safe cell nearest the view's centre, on the edge of the disc's safe
    # core: closer views may see it a cell too close to the edge, "blocked", and re-select
    # it; that is the detector's, before the search existed.)
    assert modes(sup)[:4] == [NOMINAL, FAULT_DETECTED, RECONFIGURED, EMERGENCY_LANDING]
    assert sup.mode == LANDED
    reasons = [r for _, m, r in sup.transitions if m == EMERGENCY_LANDING]
    assert all('found after' in r and LAST_RESORT not in r for r in reasons)
    touchdown = sps[-1].position[:2]
    # In the disc's safe core (radius 3 - 0.85 m), give or take a grid cell.
    core = disc[2] - SEARCH.landing_site.required_clearance
    assert float(np.hypot(touchdown[0] - disc[0], touchdown[1] - disc[1])) <= core + 0.15


def test_with_only_a_tight_gap_the_least_bad_site_is_chosen_after_the_search():
    # A free disc of 0.75 m radius under the stop: too small for the 0.85 m clearance a
    # site needs, enough for the body (0.35 + 0.15 m): the least bad site, after the search.
    sup = Supervisor(SEARCH, AIRFRAME)
    sps = fly(sup, 60.0, fdi=fault_at(5.0, {2: 0.4}), background=OBSTACLE,
              shapes=[(*STOP, 0.75, GROUND)])
    assert modes(sup) == [NOMINAL, FAULT_DETECTED, RECONFIGURED, EMERGENCY_LANDING, LANDED]
    reason = _landing_reason(sup)
    assert 'least bad site' in reason and '(< 0.85 m required)' in reason
    assert LAST_RESORT not in reason
    t_search = next(t for t, _, r in sup.transitions if 'searching' in r)
    t_land = next(t for t, m, _ in sup.transitions if m == EMERGENCY_LANDING)
    assert t_land - t_search == pytest.approx(SEARCH.site_search_time, abs=0.02)
    # Watched against the body's clearance during the descent (no hold), landed on it.
    assert not any('blocked' in text for _, text in sup.events)
    np.testing.assert_allclose(sps[-1].position[:2], STOP, atol=0.15)


def test_the_search_pattern_is_an_expanding_square_within_its_radius():
    corners = search_pattern((1.0, 2.0), 6.0, 20.0)
    np.testing.assert_allclose(corners[:4], [[7.0, 2.0], [7.0, 8.0], [-5.0, 8.0],
                                             [-5.0, -4.0]])
    offsets = np.array(corners) - [1.0, 2.0]
    assert np.max(np.abs(offsets)) == pytest.approx(20.0)  # the last leg cut at the edge
    assert np.all(np.max(np.abs(offsets[:-1]), axis=1) <= 18.0 + 1e-9)
    # Parallel legs on one side are one spacing apart: north legs at y = +6, +12, +18.
    north = sorted({round(y, 6) for y in offsets[:, 1] if y > 0})
    np.testing.assert_allclose(north, [6.0, 12.0, 18.0])
    with pytest.raises(ValueError, match='spacing'):
        search_pattern((0.0, 0.0), 0.0, 20.0)
    for bad in ({'site_search_time': -1.0}, {'site_search_radius': 0.0},
                {'site_search_spacing': float('nan')}):
        with pytest.raises(ValueError, match='site_search'):
            replace(CONFIG, **bad).validate()


def test_operator_landing_order():
    sup = Supervisor(CONFIG, AIRFRAME)

    def hook(s, t):
        if abs(t - 4.0) < 1e-9:
            assert s.request_landing()[0]

    sps = fly(sup, 60.0, hook=hook)
    assert modes(sup) == [NOMINAL, EMERGENCY_LANDING, LANDED]
    assert 'operator' in next(r for _, m, r in sup.transitions if m == EMERGENCY_LANDING)
    assert not sps[-1].motors_armed
    assert not sup.request_landing()[0]


def test_stale_odom_goes_to_failsafe_within_the_timeout():
    sup = Supervisor(CONFIG, AIRFRAME)
    fly(sup, 3.0)
    last_odom = 2.99
    health = HealthReport(last_seen={'odom': last_odom, 'rate_setpoint': last_odom})
    t = last_odom
    while sup.mode != FAILSAFE:
        t = round(t + TS, 9)
        health.last_seen['rate_setpoint'] = t
        sp = sup.tick(t, health)
    assert t - last_odom <= 0.2 + 1e-9
    assert 'no odom' in sup.mode_reason
    # Then it descends from where it was, vertically, at the failsafe rate.
    sps = [sup.tick(round(t + k * TS, 9), health) for k in range(1, 1500)]
    z = np.array([s.position[2] for s in sps])
    assert np.all(np.diff(z) <= 1e-9) and z[-1] < sp.position[2] - 4.0
    assert np.max(-np.array([s.velocity[2] for s in sps])) <= 0.5 + 1e-6


def test_a_consumer_without_usable_input_goes_to_failsafe_after_the_timeout():
    sup = Supervisor(CONFIG, AIRFRAME)
    seen = {}

    def health(t):
        report = HealthReport(last_seen={'odom': t, 'motor_command': min(t, 2.0)})
        seen['t'] = t
        return report

    fly(sup, 3.0, health=health)
    assert sup.mode == FAILSAFE and 'motor_command' in sup.mode_reason
    t_fs = next(t for t, m, _ in sup.transitions if m == FAILSAFE)
    assert t_fs == pytest.approx(2.2)

    # The rate loop dropping NaN setpoints from t = 0.5 s: nothing for the timeout, then
    # FAILSAFE, the drops named in the reason; never for the dropped messages themselves.
    sup = Supervisor(CONFIG, AIRFRAME)

    def dropping(t):
        usable = min(t, 0.5)
        return HealthReport(last_seen={'odom': t, 'rate_setpoint': usable},
                            dropped={'rate_setpoint': '3 dropped, last: non-finite'}
                            if t > 0.5 else {})

    fly(sup, 1.0, health=dropping)
    t_fs = next(t for t, m, _ in sup.transitions if m == FAILSAFE)
    assert t_fs == pytest.approx(0.7)
    assert 'no rate_setpoint for 0.20 s (3 dropped, last: non-finite)' in sup.mode_reason


def test_nan_estimate_goes_to_failsafe_and_keeps_a_finite_setpoint():
    sup = Supervisor(CONFIG, AIRFRAME)
    fly(sup, 1.0)
    bad = EstimatedState(1.0, np.array([0, np.nan, 8.0]), np.zeros(3), np.zeros(3),
                         np.zeros(3), np.zeros(3))
    sp = sup.update(bad, healthy(1.0))
    assert sup.mode == FAILSAFE and 'NaN' in sup.mode_reason
    assert np.all(np.isfinite(sp.position))


def test_failsafe_with_a_live_estimate_lands():
    sup = Supervisor(CONFIG, AIRFRAME)

    def health(t):
        return HealthReport(last_seen={'odom': t, 'rate_setpoint': min(t, 1.0)})

    sps = fly(sup, 40.0, health=health)
    assert modes(sup) == [NOMINAL, FAILSAFE, LANDED]
    assert not sps[-1].motors_armed


def test_person_on_the_site_during_descent_moves_the_landing():
    sup = Supervisor(CONFIG, AIRFRAME)
    state = {}

    def hook(s, t):
        if s.mode == EMERGENCY_LANDING and 'site' not in state:
            state['site'] = s.chosen_site.copy()

    def shapes_at(t):
        site = state.get('site')
        return [] if site is None else [(site[0], site[1], 0.3, PERSON)]

    pos_holder = {}
    sps = []
    pos = np.array([0.0, 0.0, 8.0])
    vel = np.zeros(3)
    fdi = fault_at(3.0, {2: 0.4})
    for k in range(6000):
        t = k * TS
        hook(sup, t)
        est = EstimatedState(t, pos.copy(), vel.copy(), np.zeros(3), np.zeros(3), np.zeros(3))
        image = render(shapes_at(t), pos, (0, 0, 0)) if k % 20 == 0 and pos[2] > 1.0 else None
        sp = sup.update(est, fdi(t), image=image, camera=CAMERA if image is not None else None)
        sps.append(sp)
        new = sp.position.copy()
        new[2] = max(new[2], 0.0)
        vel, pos = (new - pos) / TS, new
    del pos_holder
    assert sup.mode == LANDED
    person = state['site']
    landed = sps[-1].position
    assert np.hypot(*(landed[:2] - person[:2])) >= 0.3 + (
        CONFIG.landing_site.required_person_clearance) - 0.15
    assert any('blocked' in e for _, e in sup.events)


def test_bad_config_is_rejected():
    with pytest.raises(ValueError):
        SupervisorConfig(minor_loss=0.6, major_loss=0.5).validate()
    with pytest.raises(ValueError):
        SupervisorConfig(waypoints=((0.0, 0.0, 0.5),)).validate()
    with pytest.raises(ValueError):
        SupervisorConfig(mission_end='crash').validate()


def test_config_from_the_node_yaml_and_the_scenario_mission_keys():
    from quadftc_ros.core.param_files import load_node_parameters
    from quadftc_ros.nodes.supervisor_params import core_values

    raw = core_values(load_node_parameters('supervisor'))  # the node strips its shell keys
    config = SupervisorConfig.from_dict(raw, AIRFRAME)
    assert config.landing_site.vehicle_radius == AIRFRAME.body_radius
    raw = {**raw, 'mission': {'waypoints': [0.0, 0.0, 8.0, 12.0, 0.0, 8.0],
                              'cruise_speed_mps': 1.5, 'on_fault': 'continue'}}
    config = SupervisorConfig.from_dict(raw, AIRFRAME)
    assert config.waypoints == ((0.0, 0.0, 8.0), (12.0, 0.0, 8.0))
    assert config.cruise_speed == 1.5 and config.continue_on_moderate_fault
    with pytest.raises(ValueError, match='unknown'):
        SupervisorConfig.from_dict({'minor_los': 0.1})
    with pytest.raises(ValueError):
        SupervisorConfig.from_dict({'mission.on_fault': 'panic'})


def test_a_lagging_but_alive_controller_is_not_a_failsafe():
    health = HealthReport(last_seen={'odom': 5.0, 'attitude_setpoint': 4.7},
                          silent_for={'odom': 0.0, 'attitude_setpoint': 0.01})
    assert health.problem(5.0, 0.2, 0.2) is None  # stamps old, messages still arriving
    health.silent_for['attitude_setpoint'] = 0.5
    assert 'attitude_setpoint' in health.problem(5.0, 0.2, 0.2)
    assert health.problem(5.0, 0.2, 0.0) is not None  # sim-time-only rule


def test_an_estimate_just_below_the_minor_threshold_lands():
    # 9 % estimated for what may be a 10 % loss: within the FDI's uncertainty -> land.
    fault = fault_at(0.0, {2: 0.09})(0.0)
    assert decide(CONFIG, fault, height=8.0, speed=1.0, phase='cruise').action == (
        'reconfigure_land')
    fault = fault_at(0.0, {2: 0.07})(0.0)
    assert decide(CONFIG, fault, height=8.0, speed=1.0, phase='cruise').action == 'continue'


def fly_drifting(sup, t_end, t_fault, drift_s=3.0, drift_speed=2.0, follow_speed=0.25):
    """A vehicle that cannot follow after a large loss (90 % on motor 4 at ``t_fault``).

    It drifts on at ``drift_speed`` [m/s] in +x for ``drift_s`` [s], then moves towards the
    setpoint at most ``follow_speed`` [m/s] horizontally; vertical tracking stays perfect.
    Returns [(t, position, setpoint position)].
    """
    pos, vel = np.array([0.0, 0.0, 8.0]), np.zeros(3)
    fdi = fault_at(t_fault, {4: 0.9})
    rows = []
    for k in range(int(round(t_end / TS))):
        t = k * TS
        est = EstimatedState(t, pos.copy(), vel.copy(), np.zeros(3), np.zeros(3), np.zeros(3))
        sp = sup.update(est, fdi(t))
        rows.append((t, pos.copy(), sp.position.copy()))
        new = sp.position.copy()
        if t >= t_fault:
            if t < t_fault + drift_s:
                new[:2] = pos[:2] + np.array([drift_speed * TS, 0.0])
            else:
                step = sp.position[:2] - pos[:2]
                dist = float(np.hypot(*step))
                new[:2] = pos[:2] + (step * min(1.0, follow_speed * TS / dist) if dist > 0
                                     else 0.0)
        new[2] = max(new[2], 0.0)
        vel = (new - pos) / TS
        pos = new
    return rows


def test_the_landing_plan_waits_for_a_vehicle_that_falls_behind():
    # Three-rotor flight after a 90 % loss: the vehicle drifts 6 m past the point where
    # the plan stops it and comes back slowly. The plan must not lead it down while it is
    # far from the site (that is how it flew low over people and into a tree crown in the
    # large-loss campaign); with the wait switched off it does.
    sup = Supervisor(CONFIG, AIRFRAME)
    rows = fly_drifting(sup, 70.0, t_fault=5.0)
    assert sup.mode == LANDED
    site = sup.chosen_site
    far = [(t, p) for t, p, _ in rows if t > 5.0 and np.hypot(*(p[:2] - site[:2])) > 2.0]
    assert far, 'the test vehicle must drift away'
    assert min(p[2] for _, p in far) >= 8.0 - 0.3   # transit height kept while far
    assert np.hypot(*(rows[-1][1][:2] - site[:2])) < 0.3
    assert any('plan waits' in e for _, e in sup.events)
    assert any('plan resumes' in e for _, e in sup.events)

    blind = Supervisor(replace(CONFIG, plan_wait_max=0.0), AIRFRAME)
    rows = fly_drifting(blind, 70.0, t_fault=5.0)
    site = blind.chosen_site
    far = [p for t, p, _ in rows if t > 5.0 and np.hypot(*(p[:2] - site[:2])) > 2.0]
    assert min(p[2] for p in far) < 4.0


def test_the_plan_stops_waiting_after_plan_wait_max_and_says_so_once():
    sup = Supervisor(replace(CONFIG, plan_wait_max=3.0), AIRFRAME)
    rows = fly_drifting(sup, 40.0, t_fault=5.0)
    said = [e for _, e in sup.events if 'wait limit' in e]
    assert said == ['plan wait limit 3 s reached: running on']
    # Once 3 s of plan time are lost the plan runs on: the vehicle is led down while still
    # far from the site, as with no waiting at all (the budget is a bound, not a fix).
    site = sup.chosen_site
    far = [p for t, p, _ in rows if t > 5.0 and np.hypot(*(p[:2] - site[:2])) > 2.0]
    assert min(p[2] for p in far) < 6.0


def test_the_plan_clock_is_sim_time_when_the_vehicle_follows():
    sup = Supervisor(CONFIG, AIRFRAME)
    fly(sup, 12.0)
    assert sup.plan_rate == 1.0
    assert sup.plan_clock == pytest.approx(12.0 - TS, abs=1e-9)
    assert not any('plan waits' in e for _, e in sup.events)


def test_plan_wait_settings_are_validated():
    for bad in (dict(plan_slow_error=1.5, plan_stop_error=1.0), dict(plan_slow_error=0.0),
                dict(plan_wait_max=-1.0), dict(plan_rate_time=0.0)):
        with pytest.raises(ValueError):
            replace(CONFIG, **bad).validate()


def test_timing_trouble_is_named_in_the_mode_reason_and_changes_no_decision():
    problem = 'overloaded: 9 of the last 100 steps started more than a period late'

    def overload(sup, t):
        sup.report_timing(t, problem if 2.0 <= t < 3.0 else '')

    plain = Supervisor(CONFIG, AIRFRAME)
    noted = Supervisor(CONFIG, AIRFRAME)
    sps_plain = fly(plain, 8.0, fdi=fault_at(5.0, {2: 0.4}))
    sps_noted = fly(noted, 8.0, fdi=fault_at(5.0, {2: 0.4}), hook=overload)
    assert modes(noted) == modes(plain)
    for a, b in zip(sps_plain, sps_noted, strict=True):
        np.testing.assert_array_equal(a.position, b.position)
    noted_reasons = [(t, m, r) for t, m, r in noted.transitions if '[timing: ' in r]
    assert noted_reasons and noted_reasons[0][0] == pytest.approx(2.0)
    assert noted_reasons[0][1] == NOMINAL and problem in noted_reasons[0][2]
    cleared = [t for t, _, r in noted.transitions if t >= 3.0 and '[timing: ' not in r]
    assert cleared and cleared[0] == pytest.approx(3.0)


def test_a_foreign_publisher_is_a_failsafe_or_only_noted():
    sup = Supervisor(CONFIG, AIRFRAME)
    fly(sup, 1.0)
    sup.report_foreign(1.0, 'on /control/motor_command: /stray')
    assert sup.mode == FAILSAFE
    assert sup.mode_reason.startswith('foreign publisher on /control/motor_command: /stray')

    noting = Supervisor(SupervisorConfig.from_dict({'on_foreign_publisher': 'report'}),
                        AIRFRAME)
    fly(noting, 1.0)
    mode = noting.mode
    noting.report_foreign(1.0, 'on /ekf/odom: /stray')
    assert noting.mode == mode and noting.mode_reason.endswith(
        '[foreign publisher: on /ekf/odom: /stray]')
    noting.report_foreign(1.5, '')  # gone again: the note goes
    assert 'foreign' not in noting.mode_reason
    with pytest.raises(ValueError, match='on_foreign_publisher'):
        SupervisorConfig.from_dict({'on_foreign_publisher': 'ignore'})


def test_a_failsafe_before_the_first_estimate_stays_one():
    sup = Supervisor(CONFIG, AIRFRAME)
    sup.report_foreign(0.0, 'on /control/wrench: /stray')
    fly(sup, 1.0)
    assert modes(sup) == [FAILSAFE]


def test_an_overload_whose_figures_move_is_one_transition_not_one_per_report():
    sup = Supervisor(CONFIG, AIRFRAME)
    fly(sup, 1.0)
    before = len(sup.transitions)
    for i, late in enumerate((5, 6, 7, 6, 5, 6)):  # the sim's 10 Hz status while overloaded
        sup.report_timing(1.0 + 0.1 * i,
                          f'overloaded: {late} of the last 100 steps started more than a '
                          'period late')
    assert len(sup.transitions) == before + 1  # the onset only
    assert '5 of the last 100' in sup.mode_reason
    sup.report_timing(1.7, '')
    assert len(sup.transitions) == before + 2 and '[timing: ' not in sup.mode_reason


def test_the_core_config_knows_no_shell_key_and_the_node_table_is_shell_or_core():
    from quadftc_ros.nodes.supervisor_params import SHELL_KEYS, SUPERVISOR_PARAMETERS, core_values

    names = {spec.name for spec in SUPERVISOR_PARAMETERS}
    assert not set(SHELL_KEYS) & SupervisorConfig.KEYS
    assert names - set(SHELL_KEYS) <= SupervisorConfig.KEYS  # every other entry: the core's
    for key in SHELL_KEYS:
        with pytest.raises(ValueError, match=f"unknown supervisor parameters: \\['{key}'\\]"):
            SupervisorConfig.from_dict({key: True})
    table = {spec.name: spec.default for spec in SUPERVISOR_PARAMETERS}
    assert SupervisorConfig.from_dict(core_values({**table, 'odom_topic': '/ekf/odom'}),
                                      AIRFRAME) == SupervisorConfig.from_dict(
        SupervisorConfig.own(table), AIRFRAME)
