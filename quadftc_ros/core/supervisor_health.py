"""AELA supervisor watchdog input: what the graph's consumers accepted (HealthReport)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ['WATCHED', 'HealthReport']

#: Inputs the watchdog knows: the estimator and the three controller outputs.
WATCHED = ('odom', 'attitude_setpoint', 'rate_setpoint', 'motor_command')


@dataclass
class HealthReport:
    """What the node saw of the graph: for each watched input, what its consumer accepted.

    The watchdog watches what the consumers could use, never what was published: a NaN
    setpoint that the rate loop dropped is a dropped message, and only when the rate loop
    has had no usable setpoint for ``timeout`` does the graph go to FAILSAFE (the consumer
    holds its last usable input meanwhile).

    Attributes:
        last_seen: input name (``WATCHED``) -> stamp of the newest message its consumer
            accepted [s, sim] (odom: the supervisor itself; the controller outputs: the
            consumer's input report; the motor command: the sim's status); an input never
            seen yet is not watched (the graph may still be starting).
        silent_for: input name -> wall time since ``last_seen`` last moved [s]; absent =
            unknown (treated as silent). In lockstep a dead node stops both; a node that is
            alive but lagging behind a busy machine still moves on (old stamps), and is
            not a reason for FAILSAFE.
        dropped: input name -> what its consumer dropped, for the reason text (e.g. '3
            dropped, last: non-finite thrust').

    """

    last_seen: dict[str, float] = field(default_factory=dict)
    silent_for: dict[str, float] = field(default_factory=dict)
    dropped: dict[str, str] = field(default_factory=dict)

    def problem(self, t: float, timeout: float, wall_timeout: float = 0.0) -> str | None:
        """The first health problem at sim time t [s], as a reason string, or None.

        An input is missing when the newest message its consumer accepted is ``timeout`` [s
        sim] old and that has not changed for ``wall_timeout`` [s wall] (0 = sim time only).
        """
        for name in WATCHED:
            seen = self.last_seen.get(name)
            if seen is None or t - seen < timeout - 1e-9:
                continue
            if self.silent_for.get(name, math.inf) >= wall_timeout:
                why = self.dropped.get(name)
                return f'no {name} for {t - seen:.2f} s' + (f' ({why})' if why else '')
        return None
