"""Every row of the supervisor's transition table, driven through ``Supervisor.update``.

One test per row (``test_transition_<event>_...``): it brings the supervisor into the
row's mode, makes the event happen and asserts the next mode and the reason, which must
match the row's template (``TRANSITIONS``). The closed loop is test_supervisor.py's
(perfect tracking, flat-world camera).
"""

from __future__ import annotations

import re
import string
import sys
from dataclasses import replace

import numpy as np
import pytest
from test_supervisor import (
    AIRFRAME,
    CAMERA,
    CONFIG,
    GROUND,
    OBSTACLE,
    PERSON,
    SEARCH,
    STOP,
    TS,
    fault_at,
    fly,
    healthy,
    render,
)

from quadftc_ros.core.supervisor import (
    EMERGENCY_LANDING,
    FAILSAFE,
    FAULT_DETECTED,
    LANDED,
    LAST_RESORT,
    NOMINAL,
    RECONFIGURED,
    TRANSITIONS,
    Event,
    HealthReport,
    Mode,
    Phase,
    Supervisor,
)
from quadftc_ros.core.supervisor_modes import transition
from quadftc_ros.core.types import EstimatedState


def template_regex(event: Event, mode: Mode) -> re.Pattern:
    """The reason template of ``event`` in ``mode`` as a regex: each field is any text."""
    pattern = ''
    for literal, field, _, _ in string.Formatter().parse(
            transition(mode, event).reason):
        pattern += re.escape(literal) + ('.*?' if field is not None else '')
    return re.compile(pattern)


def first(sup, mode):
    """The first transition into ``mode``: (t, mode, reason)."""
    return next(tr for tr in sup.transitions if tr[1] == mode)


def fired(sup, event: Event, source: Mode, target: Mode):
    """The first transition from ``source`` to ``target`` whose reason fits ``event``."""
    regex = template_regex(event, source)
    previous = None
    for tr in sup.transitions:
        if previous == source and tr[1] == target and regex.fullmatch(tr[2]):
            return tr
        previous = tr[1]
    raise AssertionError(f'no {source} -> {target} by {event.name} in {sup.transitions}')


def test_every_row_of_the_table_has_its_test_here():
    names = [name for name in dir(sys.modules[__name__]) if name.startswith('test_transition_')]
    for row in TRANSITIONS:
        assert any(n.startswith(f'test_transition_{row.event.name.lower()}_') for n in names), (
            row.event.name)


def test_transition_start_nominal_names_the_waypoints_and_the_phase():
    sup = Supervisor(CONFIG, AIRFRAME)
    fly(sup, TS)
    assert sup.transitions == [(0.0, NOMINAL, 'mission: 2 waypoints, cruise')]
    ground = Supervisor(CONFIG, AIRFRAME)
    fly(ground, TS, start=(0.0, 0.0, 0.0))
    assert ground.mode_text == 'NOMINAL: mission: 2 waypoints, takeoff'


def test_transition_fault_nominal_to_fault_detected_with_the_decision():
    sup = Supervisor(CONFIG, AIRFRAME)
    fly(sup, 5.5, fdi=fault_at(5.0, {2: 0.4}))
    t, _, reason = fired(sup, Event.FAULT, NOMINAL, FAULT_DETECTED)
    assert t == pytest.approx(5.0)
    assert re.fullmatch(r'motor 2 loss 40 %: reconfigure, then land at the best site '
                        r'\(\d\.\d m/s\)', reason), reason


def test_transition_fault_on_ground_to_landed_inhibits_the_take_off():
    # decide() says stay_down only in phase ground, which a started supervisor leaves in
    # its first step (take-off): the row is reached here with the phase set back to ground.
    sup = Supervisor(CONFIG, AIRFRAME)
    fly(sup, TS, start=(0.0, 0.0, 0.0))
    sup.phase = Phase.GROUND
    position = np.zeros(3)
    sp = sup.update(EstimatedState(TS, position, np.zeros(3), np.zeros(3), np.zeros(3),
                                   np.zeros(3)), fault_at(0.0, {3: 0.2})(TS))
    _, mode, reason = sup.transitions[-1]
    assert mode == LANDED and sup.transitions[-2][1] == NOMINAL
    assert reason == 'motor 3 loss 20 % on the ground: take-off inhibited'
    assert not sp.motors_armed


def test_transition_land_at_once_fault_detected_to_emergency_landing_in_place():
    # No tracked site (a single frame, at the start): in place.
    sup = Supervisor(CONFIG, AIRFRAME)
    fly(sup, 5.5, fdi=fault_at(5.0, {4: 0.6}), image_every=10**9)
    t, _, reason = fired(sup, Event.LAND_AT_ONCE, FAULT_DETECTED, EMERGENCY_LANDING)
    assert t == pytest.approx(5.0)
    assert reason == ('motor 4 loss 60 % > 50 %: land at once, yaw given up: '
                      'landing in place')
    # Free ground in view: the tracked site, within immediate_radius.
    sup = Supervisor(CONFIG, AIRFRAME)
    fly(sup, 5.5, fdi=fault_at(5.0, {4: 0.6}))
    _, _, reason = fired(sup, Event.LAND_AT_ONCE, FAULT_DETECTED, EMERGENCY_LANDING)
    assert re.fullmatch(r'motor 4 loss 60 % > 50 %: land at once, yaw given up: landing at '
                        r'site \(-?\d+\.\d, -?\d+\.\d\)', reason), reason


def test_transition_ground_below_unsafe_fault_detected_to_reconfigured_waits_for_a_site():
    sup = Supervisor(CONFIG, AIRFRAME)
    fly(sup, 5.5, fdi=fault_at(5.0, {4: 0.6}), background=OBSTACLE)
    t, _, reason = fired(sup, Event.GROUND_BELOW_UNSAFE, FAULT_DETECTED, RECONFIGURED)
    assert t == pytest.approx(5.0)
    assert reason == ('motor 4 loss 60 % > 50 %: land at once, yaw given up; ground below '
                      'not clear: waiting for a site')


def test_transition_recovered_land_fault_detected_to_reconfigured_selecting_a_site():
    sup = Supervisor(CONFIG, AIRFRAME)
    fly(sup, 10.0, fdi=fault_at(5.0, {2: 0.4}))
    t, _, reason = fired(sup, Event.RECOVERED_LAND, FAULT_DETECTED, RECONFIGURED)
    assert 5.0 + CONFIG.settle_time_min - 1e-9 <= t <= 5.0 + CONFIG.settle_time_max + 1e-9
    assert re.fullmatch(r'recovered after \d\.\d\d s, limits: \d\.\d m/s, tilt \d+ deg, '
                        r'thrust ratio \d\.\d\d; selecting a landing site', reason), reason


def test_transition_recovered_continue_fault_detected_to_reconfigured_continues():
    sup = Supervisor(CONFIG, AIRFRAME)
    fly(sup, 6.0, fdi=fault_at(3.0, {1: 0.05}))
    _, _, reason = fired(sup, Event.RECOVERED_CONTINUE, FAULT_DETECTED, RECONFIGURED)
    assert reason.startswith('recovered after 0.50 s, limits: ')
    assert reason.endswith('; continue mission')


def test_transition_search_started_reconfigured_stays_and_says_where():
    sup = Supervisor(SEARCH, AIRFRAME)
    fly(sup, 12.0, fdi=fault_at(5.0, {2: 0.4}), background=OBSTACLE)
    same = [tr for tr in sup.transitions if tr[1] == RECONFIGURED
            and template_regex(Event.SEARCH_STARTED, RECONFIGURED).fullmatch(tr[2])]
    assert len(same) == 1 and sup.mode == RECONFIGURED
    assert same[0][2] == ('no free site found in 4.0 s (no_free_area): searching 20 m around '
                          f'({STOP[0]:.1f}, {STOP[1]:.1f}) for up to 10 s')


def test_transition_site_chosen_reconfigured_to_emergency_landing_names_the_site():
    sup = Supervisor(CONFIG, AIRFRAME)
    fly(sup, 12.0, fdi=fault_at(5.0, {2: 0.4}))
    _, _, reason = fired(sup, Event.SITE_CHOSEN, RECONFIGURED, EMERGENCY_LANDING)
    assert re.fullmatch(r'site \(-?\d+\.\d\d, -?\d+\.\d\d\) clearance \d+\.\d m, '
                        r'\d+\.\d m away', reason), reason
    site = [float(v) for v in re.findall(r'-?\d+\.\d\d', reason)[:2]]
    np.testing.assert_allclose(site, sup.chosen_site[:2], atol=0.005)


def test_transition_least_bad_site_reconfigured_to_emergency_landing_after_the_search():
    sup = Supervisor(SEARCH, AIRFRAME)
    fly(sup, 25.0, fdi=fault_at(5.0, {2: 0.4}), background=OBSTACLE,
        shapes=[(*STOP, 0.75, GROUND)])
    _, _, reason = fired(sup, Event.LEAST_BAD_SITE, RECONFIGURED, EMERGENCY_LANDING)
    assert reason.startswith('no free site found in 14.0 s (')
    assert 'least bad site' in reason and '(< 0.85 m required)' in reason


def test_transition_no_landable_ground_reconfigured_to_emergency_landing_as_last_resort():
    sup = Supervisor(SEARCH, AIRFRAME)
    fly(sup, 25.0, fdi=fault_at(5.0, {2: 0.4}), background=OBSTACLE)
    _, _, reason = fired(sup, Event.NO_LANDABLE_GROUND, RECONFIGURED, EMERGENCY_LANDING)
    assert reason.startswith(f'{LAST_RESORT}: no landable ground seen in 14.0 s (')
    assert reason.endswith('(no_free_area): landing in place over an obstacle')
    # The log has the same words (without an operator's order there is no prefix).
    assert (first(sup, EMERGENCY_LANDING)[0], reason) in sup.events


def test_transition_site_chosen_with_an_operator_order_names_the_order_first():
    sup = Supervisor(CONFIG, AIRFRAME)

    def hook(s, t):
        if abs(t - 4.0) < 1e-9:
            s.request_landing()

    fly(sup, 12.0, hook=hook)
    _, _, reason = fired(sup, Event.SITE_CHOSEN, NOMINAL, EMERGENCY_LANDING)
    assert reason.startswith('landing ordered by operator; site (')


def test_transition_site_blocked_emergency_landing_to_reconfigured_without_alternative():
    # Obstacles everywhere but a 3 m free disc at the stop: the only site. Once landing on
    # it, a person stands on it: no alternative, so hold and select again.
    sup = Supervisor(CONFIG, AIRFRAME)
    fdi = fault_at(5.0, {2: 0.4})
    pos, vel = np.array([0.0, 0.0, 8.0]), np.zeros(3)
    disc = (*STOP, 3.0, GROUND)
    person = None
    for k in range(int(round(30.0 / TS))):
        t = k * TS
        if person is None and sup.mode == EMERGENCY_LANDING:
            person = (sup.chosen_site[0], sup.chosen_site[1], 0.3, PERSON)
        shapes = [disc] + ([person] if person is not None else [])
        est = EstimatedState(t, pos.copy(), vel.copy(), np.zeros(3), np.zeros(3), np.zeros(3))
        image = render(shapes, pos, (0, 0, 0), OBSTACLE) if k % 20 == 0 and pos[2] > 1.0 \
            else None
        sp = sup.update(est, fdi(t), image=image, camera=None if image is None else CAMERA)
        new = sp.position.copy()
        new[2] = max(new[2], 0.0)
        vel, pos = (new - pos) / TS, new
        if sup.mode == RECONFIGURED and person is not None:
            break
    t, _, reason = fired(sup, Event.SITE_BLOCKED, EMERGENCY_LANDING, RECONFIGURED)
    assert reason == 'chosen site blocked: selecting a new site'
    assert sup.chosen_site is None and sup.phase == Phase.HOLD
    assert (t, 'chosen site blocked: holding for a new site') in sup.events


def test_transition_touchdown_emergency_landing_to_landed_stops_the_motors():
    sup = Supervisor(CONFIG, AIRFRAME)
    sps = fly(sup, 60.0, fdi=fault_at(5.0, {2: 0.4}))
    _, _, reason = fired(sup, Event.TOUCHDOWN, EMERGENCY_LANDING, LANDED)
    assert reason == 'touchdown, motors stopped' and not sps[-1].motors_armed


def test_transition_mission_landed_nominal_to_landed_at_the_mission_end():
    sup = Supervisor(replace(CONFIG, mission_end='land'), AIRFRAME)
    sps = fly(sup, 40.0)
    _, _, reason = fired(sup, Event.MISSION_LANDED, NOMINAL, LANDED)
    assert reason == 'mission landed, motors stopped'
    assert [m for _, m, _ in sup.transitions] == [NOMINAL, LANDED]
    np.testing.assert_allclose(sps[-1].position[:2], [20.0, 0.0], atol=0.05)


def test_transition_failsafe_touchdown_failsafe_to_landed_after_the_descent():
    sup = Supervisor(CONFIG, AIRFRAME)
    fly(sup, 40.0, health=lambda t: HealthReport(last_seen={'odom': t,
                                                            'rate_setpoint': min(t, 1.0)}))
    _, _, reason = fired(sup, Event.FAILSAFE_TOUCHDOWN, FAILSAFE, LANDED)
    assert reason == 'touchdown after failsafe descent, motors stopped'


@pytest.mark.parametrize('mode_at', [NOMINAL, FAULT_DETECTED, RECONFIGURED,
                                     EMERGENCY_LANDING])
def test_transition_estimate_nan_from_every_flying_mode_to_failsafe(mode_at):
    # (RECONFIGURED: over obstacles only, it searches for a site.)
    sup = Supervisor(SEARCH, AIRFRAME)
    t_at = {NOMINAL: 1.0, FAULT_DETECTED: 5.05, RECONFIGURED: 8.0, EMERGENCY_LANDING: 12.0}
    fly(sup, t_at[mode_at], fdi=fault_at(5.0, {2: 0.4}),
        background=OBSTACLE if mode_at == RECONFIGURED else GROUND)
    assert sup.mode == mode_at
    bad = EstimatedState(t_at[mode_at], np.array([0.0, np.nan, 8.0]), np.zeros(3),
                         np.zeros(3), np.zeros(3), np.zeros(3))
    sp = sup.update(bad, healthy(t_at[mode_at]))
    assert sup.transitions[-1][1:] == (FAILSAFE, 'ekf published NaN: descending in place')
    assert np.all(np.isfinite(sp.position))


def test_transition_estimate_invalid_nominal_to_failsafe():
    sup = Supervisor(CONFIG, AIRFRAME)
    fly(sup, 1.0)
    stale = EstimatedState(1.0, np.array([2.0, 0.0, 8.0]), np.zeros(3), np.zeros(3),
                           np.zeros(3), np.zeros(3), valid=False)
    sup.update(stale, healthy(1.0))
    assert sup.transitions[-1] == (1.0, FAILSAFE, 'estimate invalid: descending in place')


def test_transition_input_missing_nominal_to_failsafe_names_the_input():
    sup = Supervisor(CONFIG, AIRFRAME)
    fly(sup, 3.0, health=lambda t: HealthReport(last_seen={'odom': t,
                                                           'attitude_setpoint': 2.0}))
    t, _, reason = fired(sup, Event.INPUT_MISSING, NOMINAL, FAILSAFE)
    assert t == pytest.approx(2.2)
    assert reason == 'no attitude_setpoint for 0.20 s: descending in place'


def test_transition_foreign_publisher_nominal_to_failsafe_by_default():
    sup = Supervisor(CONFIG, AIRFRAME)
    fly(sup, 1.0)
    sup.report_foreign(1.0, 'on /control/wrench: /stray')
    assert sup.transitions[-1] == (
        1.0, FAILSAFE, 'foreign publisher on /control/wrench: /stray: descending in place')


def test_transition_timing_changed_any_mode_keeps_the_mode_and_notes_it():
    sup = Supervisor(CONFIG, AIRFRAME)
    fly(sup, 6.0, fdi=fault_at(5.0, {2: 0.4}))
    mode, base = sup.mode, sup.mode_reason
    sup.report_timing(6.0, 'overloaded: 9 of the last 100 steps started more than a period '
                           'late')
    assert sup.transitions[-1] == (6.0, mode, f'{base} [timing: overloaded: 9 of the last '
                                              '100 steps started more than a period late]')
    sup.report_timing(6.5, '')
    assert sup.transitions[-1] == (6.5, mode, base)


def test_transition_foreign_reported_any_mode_keeps_the_mode_and_notes_it():
    sup = Supervisor(replace(CONFIG, on_foreign_publisher='report'), AIRFRAME)
    fly(sup, 1.0)
    base = sup.mode_reason
    sup.report_foreign(1.0, 'on /ekf/odom: /stray')
    assert sup.transitions[-1] == (1.0, NOMINAL, f'{base} [foreign publisher: on /ekf/odom: '
                                                 '/stray]')


def test_a_transition_outside_the_table_is_an_error_naming_it():
    with pytest.raises(ValueError, match='no transition for FAULT in LANDED'):
        transition(LANDED, Event.FAULT)
