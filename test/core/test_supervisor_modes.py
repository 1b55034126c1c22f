"""The supervisor's states and tables (core/supervisor_modes.py): enums, decide, docs table."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from quadftc_ros.core.supervisor_config import SupervisorConfig
from quadftc_ros.core.supervisor_modes import (
    FLYING,
    HANDLER_ORDER,
    MODES,
    TRANSITIONS,
    Action,
    Event,
    Mode,
    Phase,
    decide,
    transition,
    transition_table_markdown,
)
from quadftc_ros.core.types import FaultEstimate

DOC = Path(__file__).resolve().parents[2] / 'docs' / 'aela.md'
CONFIG = SupervisorConfig()


def test_enum_values_are_the_strings_published_before_the_enums():
    # /aela/mode texts, markers, bags and the runner's verdict read these strings.
    assert [m.value for m in Mode] == ['NOMINAL', 'FAULT_DETECTED', 'RECONFIGURED',
                                       'EMERGENCY_LANDING', 'LANDED', 'FAILSAFE']
    assert [p.value for p in Phase] == ['ground', 'takeoff', 'cruise', 'hold', 'landing']
    assert [a.value for a in Action] == ['none', 'continue', 'reconfigure_continue',
                                         'reconfigure_land', 'land_in_place', 'land_now',
                                         'stay_down']
    assert Mode.LANDED == 'LANDED' and f'{Mode.FAILSAFE}: x' == 'FAILSAFE: x'
    assert str(Phase.CRUISE) == 'cruise' and Action.LAND_NOW == 'land_now'


def test_actions_rank_from_the_mildest_to_the_most_severe():
    assert [a.severity for a in Action] == list(range(7))
    assert Action.LAND_NOW.severity > Action.LAND_IN_PLACE.severity > (
        Action.RECONFIGURE_LAND.severity)


def test_every_mode_has_its_place_in_the_step_order():
    assert sorted(HANDLER_ORDER) == sorted(MODES)
    assert FLYING == set(MODES) - {Mode.LANDED, Mode.FAILSAFE}


def fault(losses: dict[int, float]) -> FaultEstimate:
    """An FDI estimate with the given detected losses (motor number -> loss)."""
    est = FaultEstimate(0.0)
    for motor, loss in losses.items():
        est.effectiveness[motor - 1] = 1.0 - loss
        est.detected[motor - 1] = True
    return est


#: Each rule of docs/aela.md's decision table: (rule, losses, height, phase, config change,
#: the action, yaw kept, the reason).
RULES = [
    (1, {}, 8.0, 'cruise', {}, Action.NONE, True, 'no fault'),
    (2, {3: 0.2}, 0.0, 'ground', {}, Action.STAY_DOWN, True,
     'motor 3 loss 20 % on the ground: take-off inhibited'),
    (3, {1: 0.2, 2: 0.2}, 8.0, 'cruise', {}, Action.LAND_NOW, False,
     '2 faulty motors (motor 1, 2 loss 20 %): land at once, yaw given up'),
    (4, {4: 1.0}, 8.0, 'cruise', {}, Action.LAND_NOW, False,
     'motor 4 loss 100 % > 50 %: land at once, yaw given up'),
    (5, {1: 0.05}, 8.0, 'takeoff', {}, Action.CONTINUE, True,
     'motor 1 loss 5 % < 10 %: continue mission'),
    (6, {2: 0.3}, 0.5, 'takeoff', {}, Action.LAND_IN_PLACE, True,
     'motor 2 loss 30 % during take-off: land back in place'),
    (7, {2: 0.3}, 1.2, 'cruise', {}, Action.LAND_IN_PLACE, True,
     'motor 2 loss 30 % at 1.2 m (< 1.5 m): land in place'),
    (8, {2: 0.3}, 3.0, 'landing', {}, Action.RECONFIGURE_LAND, True,
     'motor 2 loss 30 % while landing: land, reduced limits'),
    (9, {2: 0.3}, 8.0, 'cruise', {'continue_on_moderate_fault': True},
     Action.RECONFIGURE_CONTINUE, True,
     'motor 2 loss 30 %: reconfigure, continue mission (configured), 1.5 m/s'),
    (10, {2: 0.3}, 8.0, 'hold', {}, Action.RECONFIGURE_LAND, True,
     'motor 2 loss 30 %: reconfigure, then land at the best site (1.5 m/s)'),
]


@pytest.mark.parametrize('rule,losses,height,phase,change,action,yaw,reason', RULES,
                         ids=[f'rule{r[0]}' for r in RULES])
def test_each_rule_of_the_decision_table(rule, losses, height, phase, change, action, yaw,
                                         reason):
    config = SupervisorConfig(**change)
    decision = decide(config, fault(losses), height=height, speed=1.5, phase=Phase(phase))
    assert (decision.action, decision.yaw_enabled, decision.reason) == (action, yaw, reason)
    # The phase's string value is accepted as well (callers from before the enum).
    assert decide(config, fault(losses), height=height, speed=1.5, phase=phase) == decision


def test_an_unknown_phase_is_refused_with_its_name():
    with pytest.raises(ValueError, match="'taxi'"):
        decide(CONFIG, fault({2: 0.3}), height=8.0, speed=0.0, phase='taxi')


def test_the_table_has_one_row_per_mode_and_event_and_sound_targets():
    seen = set()
    for row in TRANSITIONS:
        for mode in row.sources:
            assert (mode, row.event) not in seen
            seen.add((mode, row.event))
            assert transition(mode, row.event) is row
        assert row.target is None or row.target in MODES
    assert {row.event for row in TRANSITIONS} == set(Event)
    # Nothing leaves LANDED; FAILSAFE only lands.
    assert all(row.target is None for row in TRANSITIONS if Mode.LANDED in row.sources)
    assert {row.target for row in TRANSITIONS if Mode.FAILSAFE in row.sources} == {
        Mode.LANDED, None}


def test_the_docs_show_the_transition_table_of_the_code():
    text = DOC.read_text()
    match = re.search(r'<!-- transitions: begin.*?-->\n(.*?)<!-- transitions: end -->', text,
                      re.S)
    assert match, 'docs/aela.md has no generated transition table'
    assert match.group(1) == transition_table_markdown(), (
        'docs/aela.md is out of date: paste the output of python -c "from '
        'quadftc_ros.core.supervisor_modes import transition_table_markdown as t; '
        'print(t(), end=\'\')"')
