"""What a finished run's mode history says about it: FAILSAFE, false alarms, timing trouble.

A run that reached its end is only "completed" when nothing went wrong on the way. This
module reads the supervisor's transitions as the runner saw them (sim time, ``MODE: reason``,
and the simulator's applied ``motor_loss`` at that moment) against the scenario's scheduled
faults, and names each problem. Pure Python: tested without a graph.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ['ModeEvent', 'parse_loss', 'run_problems']

_MOTORS = re.compile(r'motors? ([1-4](?:, [1-4])*) loss')
_TIMING = ' [timing: '
#: core/supervisor.LAST_RESORT (not imported: this module stays free of numpy).
_LAST_RESORT = 'LAST RESORT: '


@dataclass(frozen=True)
class ModeEvent:
    """One /aela/mode message as the runner received it.

    Attributes:
        t: the runner's sim time when it arrived [s] (at or after the transition).
        text: 'MODE: reason'.

    """

    t: float
    text: str


def parse_loss(text) -> tuple[float, ...] | None:
    """/sim/status ``motor_loss`` ('0,0.4,0,0') -> floats, None if absent or malformed."""
    try:
        values = tuple(float(v) for v in str(text).split(','))
    except ValueError:
        return None
    return values if len(values) == 4 else None


def run_problems(events: Sequence[ModeEvent], scheduled: Sequence[tuple[float, int]],
                 applied: Sequence[tuple[float, tuple[float, ...]]] = (),
                 ts: float = 0.01) -> list[str]:
    """The problems of a run, in order of first appearance (empty: a clean run).

    A FAULT_DETECTED naming a motor that no scheduled fault and no applied loss (as
    /sim/status reported it, live injections included) had hit by then is a false alarm;
    any FAILSAFE is a problem; a reason carrying a timing note says the graph missed its
    deadlines; a landing in place as the last resort (no landable ground seen, docs/aela.md
    "No free site") is one. Judged after the run on the whole history, so the order in which the
    runner happened to take the mode and status messages does not matter.

    Args:
        events: the mode messages of the run.
        scheduled: (t [s], motor 1..4) of every fault the scenario scheduled.
        applied: (t [s], loss per motor) of every /sim/status the runner received.
        ts: the sim step [s].

    """
    problems: list[str] = []

    def add(text: str) -> None:
        kind = text.split(' (')[0]  # one entry per kind of trouble: the first occurrence
        if not any(p.split(' (')[0] == kind for p in problems):
            problems.append(text)

    for event in events:
        mode, _, reason = event.text.partition(': ')
        if mode == 'FAILSAFE':
            add(f'FAILSAFE ({reason.split(_TIMING)[0]})')
        if _TIMING in reason:
            add('deadline misses (' + reason.split(_TIMING, 1)[1].rstrip(']') + ')')
        if mode == 'EMERGENCY_LANDING' and _LAST_RESORT in reason:
            add('last-resort landing (' + reason.split(_LAST_RESORT, 1)[1].split(_TIMING)[0]
                + ')')
        if mode != 'FAULT_DETECTED':
            continue
        found = _MOTORS.search(reason)
        motors = [int(m) for m in found.group(1).split(', ')] if found else []
        for motor in motors:
            hit = any(loss[motor - 1] > 0.0 and t <= event.t + ts for t, loss in applied)
            planned = any(m == motor and t <= event.t + ts for t, m in scheduled)
            if not (hit or planned):
                add(f'false alarm on motor {motor} (reported at t={event.t:.2f} s with no '
                    'fault on it)')
    return problems
