"""runner/verdict.py: a run with a FAILSAFE, a false alarm or deadline misses is not clean."""

from quadftc_ros.runner.verdict import ModeEvent, parse_loss, run_problems

HEALTHY = (0.0, 0.0, 0.0, 0.0)


def test_a_detected_scheduled_fault_is_a_clean_run():
    events = [ModeEvent(0.0, 'NOMINAL: mission'),
              ModeEvent(5.02, 'FAULT_DETECTED: motor 2 loss 39 %: reconfigure'),
              ModeEvent(5.5, 'RECONFIGURED: recovered')]
    assert run_problems(events, [(5.0, 2)], [(0.0, HEALTHY), (5.0, (0, 0.4, 0, 0))]) == []


def test_a_detection_on_a_motor_without_a_fault_is_a_false_alarm():
    events = [ModeEvent(0.32, 'FAULT_DETECTED: motor 1 loss 16 %: land')]
    problems = run_problems(events, [(5.0, 2)], [(0.0, HEALTHY)])
    assert problems == ['false alarm on motor 1 (reported at t=0.32 s with no fault on it)']


def test_a_live_injection_counts_whatever_order_the_messages_were_taken_in():
    # The status announcing the injected loss may be taken after the mode message: the
    # verdict is made on the whole history at the end.
    events = [ModeEvent(10.20, 'FAULT_DETECTED: motor 2 loss 40 %: land')]
    applied = [(0.0, HEALTHY), (10.17, (0.0, 0.4, 0.0, 0.0))]
    assert run_problems(events, [], applied) == []


def test_a_loss_applied_only_after_the_detection_does_not_excuse_it():
    events = [ModeEvent(3.0, 'FAULT_DETECTED: motor 3 loss 30 %: land')]
    assert run_problems(events, [], [(0.0, HEALTHY), (7.0, (0, 0, 0.3, 0))]) == [
        'false alarm on motor 3 (reported at t=3.00 s with no fault on it)']


def test_failsafe_and_timing_notes_are_problems_once_per_kind():
    note = ' [timing: overloaded: 7 of the last 100 steps started more than a period late]'
    events = [ModeEvent(1.0, 'NOMINAL: mission' + note),
              ModeEvent(1.2, 'FAILSAFE: no attitude_setpoint for 0.21 s' + note),
              ModeEvent(1.3, 'FAILSAFE: no attitude_setpoint for 0.31 s' + note)]
    problems = run_problems(events, [])
    assert problems[0].startswith('deadline misses (overloaded: 7 of the last 100')
    assert problems[1] == 'FAILSAFE (no attitude_setpoint for 0.21 s)'
    assert len(problems) == 2


def test_two_motors_in_one_detection_are_each_checked():
    events = [ModeEvent(2.0, 'FAULT_DETECTED: motor 1, 3 loss 40 %: land')]
    assert run_problems(events, [], [(1.0, (0.4, 0, 0, 0))]) == [
        'false alarm on motor 3 (reported at t=2.00 s with no fault on it)']


def test_the_status_loss_text_parses_or_is_none():
    assert parse_loss('0,0.4,0,0') == (0.0, 0.4, 0.0, 0.0)
    assert parse_loss('') is None and parse_loss('a,b') is None and parse_loss(None) is None


def test_a_last_resort_landing_in_place_is_a_problem_named_with_its_reason():
    from quadftc_ros.core.supervisor import LAST_RESORT

    reason = (f'{LAST_RESORT}: no landable ground seen in 64.0 s (13 of 13 search legs '
              'around (6.8, 0.0)) (no_free_area): landing in place over an obstacle')
    events = [ModeEvent(5.02, 'FAULT_DETECTED: motor 2 loss 40 %: reconfigure'),
              ModeEvent(70.0, f'EMERGENCY_LANDING: {reason}'),
              ModeEvent(90.0, 'LANDED: touchdown, motors stopped')]
    assert run_problems(events, [(5.0, 2)]) == [
        'last-resort landing (no landable ground seen in 64.0 s (13 of 13 search legs around '
        '(6.8, 0.0)) (no_free_area): landing in place over an obstacle)']
    # A site found by the search, or the least bad one, is a landing, not a problem.
    found = ModeEvent(20.0, 'EMERGENCY_LANDING: site (12.88, 9.50) clearance 0.9 m, 4.6 m '
                            'away (found after 9.2 s of search)')
    assert run_problems([found], []) == []
