"""AELA supervisor watchdog input: what the consumers accepted, and whether the shell is late."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ['WATCHED', 'HealthReport', 'HealthMonitor', 'LatenessGuard', 'LATE_S',
           'LATE_DEFER_MAX_S', 'LATE_BASELINE_CREEP']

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


class HealthMonitor:
    """The shell's record of the watched inputs, from which it builds the HealthReport.

    Attributes:
        report: the HealthReport handed to ``Supervisor.update`` / ``tick``.
        moved: input name -> wall time its accepted stamp last moved [s, monotonic].

    """

    def __init__(self) -> None:
        self.report = HealthReport()
        self.moved: dict[str, float] = {}

    def seen(self, name: str, t: float, now: float) -> None:
        """Input ``name`` was accepted with stamp t [s sim] at wall time ``now`` [s]."""
        if t > self.report.last_seen.get(name, -math.inf):
            self.report.last_seen[name] = t
            self.moved[name] = now

    def silence(self, now: float, listening_since: float = -math.inf) -> None:
        """Wall time [s] each input has been silent while the supervisor listened."""
        self.report.silent_for = {n: now - max(t, listening_since)
                                  for n, t in self.moved.items()}


#: Realtime: the supervisor is behind its own input queue when it processes a sim time more
#: than this much later (wall) than its best recent delay [s]. It then measures its own
#: lateness as everybody's silence, so it defers judging for at most LATE_DEFER_MAX_S.
LATE_S = 0.05
LATE_DEFER_MAX_S = 1.0
#: How fast the best recent delay (wall - sim) may grow [s per s wall]: it follows the
#: sim's re-anchoring after its own overruns, not the supervisor's lateness.
LATE_BASELINE_CREEP = 0.1


class LatenessGuard:
    """Realtime lateness: whether the supervisor processes sim time behind its own queue.

    A supervisor that was not scheduled for a while (it runs at the lowest priority of the
    graph) finds its queue full of old messages and every input silent for as long as it
    was itself: judging then would be a FAILSAFE of its own making (seen with both cores
    busy: 'no odom for 0.22 s' while the EKF published every step). The watchdog defers
    until it has caught up, but never longer than LATE_DEFER_MAX_S, so that a supervisor
    that stays behind still acts on a real silence. Not for lockstep (sim time is not wall).

    Args:
        report_period: the input reports' period [s wall]: after a pause, silence counts
            from one period on (what it missed meanwhile comes again within it).

    Attributes:
        listening_since: wall time silence counts from [s] (``HealthMonitor.silence``).
        deferrals: how often the watchdog waited for the supervisor to catch up.
        lateness: how late it was when the latest deferral began [s], None if not late.

    """

    def __init__(self, report_period: float) -> None:
        self.report_period = report_period
        self.listening_since = -math.inf
        self.deferrals = 0
        self.lateness: float | None = None
        self._baseline: float | None = None  # best recent wall - sim [s]
        self._baseline_wall = 0.0
        self._late_since: float | None = None
        self._last_activity: float | None = None  # wall time of the previous call

    def behind(self, t: float, now: float) -> bool:
        """True while the watchdog should not judge: sim time t [s] processed at ``now``.

        ``lateness`` is set when a deferral begins (for the shell's warning) and cleared on
        every other call.
        """
        self.lateness = None
        if self._last_activity is not None and now - self._last_activity > LATE_S:
            # It was not running (a process not scheduled, stopped, swapped): its readers
            # of depth 1 hand it only fresh messages, so no stamp shows the pause; what it
            # did not hear meanwhile is its own silence. Count from one report period on.
            self.listening_since = now + self.report_period
        self._last_activity = now
        delay = now - t
        if self._baseline is None:
            self._baseline = delay
        else:
            crept = self._baseline + LATE_BASELINE_CREEP * (now - self._baseline_wall)
            self._baseline = min(delay, crept)
        self._baseline_wall = now
        if delay - self._baseline <= LATE_S:
            if self._late_since is not None:
                # Caught up: silence counts from one report period on (what it missed
                # meanwhile, e.g. a 10 Hz input report lost from a full queue, comes again
                # within that period).
                self.listening_since = now + self.report_period
                self._late_since = None
            return False
        if self._late_since is None:
            self._late_since = now
            self.deferrals += 1
            self.lateness = delay - self._baseline
        return now - self._late_since < LATE_DEFER_MAX_S
