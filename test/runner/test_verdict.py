"""runner/verdict.py: a run with a FAILSAFE, a false alarm or deadline misses is not clean."""

from quadftc_ros.runner.verdict import mode_event, run_problems

HEALTHY = '0,0,0,0'


def test_a_detected_scheduled_fault_is_a_clean_run():
    events = [mode_event(0.0, 'NOMINAL: mission', HEALTHY),
              mode_event(5.02, 'FAULT_DETECTED: motor 2 loss 39 %: reconfigure', '0,0.4,0,0'),
              mode_event(5.5, 'RECONFIGURED: recovered', '0,0.4,0,0')]
    assert run_problems(events, [(5.0, 2)]) == []


def test_a_detection_on_a_motor_without_a_fault_is_a_false_alarm():
    events = [mode_event(0.32, 'FAULT_DETECTED: motor 1 loss 16 %: land', HEALTHY)]
    problems = run_problems(events, [(5.0, 2)])
    assert problems == ['false alarm on motor 1 (reported at t=0.32 s with no fault on it)']


def test_the_status_may_lag_the_detection_by_a_step_for_a_scheduled_fault():
    # /sim/status still says healthy when the mode arrives: the schedule decides.
    events = [mode_event(5.0, 'FAULT_DETECTED: motor 2 loss 40 %: land', HEALTHY)]
    assert run_problems(events, [(5.0, 2)]) == []


def test_a_live_injected_fault_is_known_from_the_applied_loss():
    events = [mode_event(7.0, 'FAULT_DETECTED: motor 3 loss 30 %: land', '0,0,0.3,0')]
    assert run_problems(events, []) == []


def test_failsafe_and_timing_notes_are_problems_once_each():
    note = ' [timing: overloaded: 7 of the last 100 steps started more than a period late]'
    events = [mode_event(1.0, 'NOMINAL: mission' + note, HEALTHY),
              mode_event(1.2, 'FAILSAFE: no attitude_setpoint for 0.21 s' + note, HEALTHY),
              mode_event(1.3, 'FAILSAFE: no attitude_setpoint for 0.31 s' + note, HEALTHY)]
    problems = run_problems(events, [])
    assert problems[0].startswith('deadline misses (overloaded: 7 of the last 100')
    assert problems[1] == 'FAILSAFE (no attitude_setpoint for 0.21 s)'
    assert len(problems) == 2  # one entry per kind, the first occurrence


def test_two_motors_in_one_detection_are_each_checked():
    events = [mode_event(2.0, 'FAULT_DETECTED: motor 1, 3 loss 40 %: land', '0.4,0,0,0')]
    assert run_problems(events, []) == [
        'false alarm on motor 3 (reported at t=2.00 s with no fault on it)']
