"""AELA supervisor's plan clock: plan time that waits for a vehicle falling behind its plan."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadftc_ros.core.trajectory import Trajectory

__all__ = ['PlanClock']


@dataclass
class PlanClock:
    """The time [s] at which the active plan is sampled, and how fast it runs.

    The rate falls linearly from 1 at ``slow_error`` to 0 at ``stop_error`` of horizontal
    distance between the estimate and the plan's point, changing by at most ts / rate_time
    per step, so that a vehicle that cannot follow (three rotors, 5 deg of steering) is
    waited for instead of being led down far from where the plan assumes it is; at most
    ``wait_max`` of plan time is lost per plan, then it runs on at full rate (said once).

    Attributes:
        ts: step [s]; slow_error, stop_error: [m]; wait_max, rate_time: [s]
            (SupervisorConfig's plan_* settings).
        t: the plan time of the latest step [s] (None without a plan).
        rate: plan seconds per sim second [-], in [0, 1].
        waiting_since: sim time the current wait began [s], or None.
        wait_lost: plan time lost waiting on the current plan [s].

    """

    ts: float
    slow_error: float
    stop_error: float
    wait_max: float
    rate_time: float
    t: float | None = None
    rate: float = 1.0
    waiting_since: float | None = None
    wait_lost: float = 0.0

    def restart(self, plan: Trajectory | None) -> None:
        """A new plan starts at the step it was made in, with its own wait budget."""
        self.t = plan.t_start if plan is not None else None
        self.wait_lost = 0.0

    def advance(self, t: float, plan: Trajectory | None, position: np.ndarray) -> list[str]:
        """Move on by one step at sim time t [s]; returns what to log (wait, resume, limit).

        Args:
            t: sim time [s].
            plan: the active plan (nothing happens without one).
            position: the estimate [m, map] (only x, y are used).

        """
        if plan is None or self.t is None:
            return []
        said = []
        target = 1.0
        may_wait = self.wait_lost < self.wait_max
        if may_wait:
            behind = float(np.hypot(*(plan.sample(self.t)[0][:2] - position[:2])))
            target = float(np.clip((self.stop_error - behind)
                                   / (self.stop_error - self.slow_error), 0.0, 1.0))
            if target < 1.0 and self.waiting_since is None:
                self.waiting_since = t
                said.append(f'plan waits: vehicle {behind:.1f} m behind it')
        step = self.ts / self.rate_time
        self.rate = float(np.clip(target, self.rate - step, self.rate + step))
        self.wait_lost += self.ts * (1.0 - self.rate)
        if self.waiting_since is not None and self.rate >= 1.0:
            said.append(f'plan resumes after {t - self.waiting_since:.1f} s')
            self.waiting_since = None
        if may_wait and self.wait_lost >= self.wait_max:
            # Said once: from now on this plan runs on at full rate.
            said.append(f'plan wait limit {self.wait_max:.0f} s reached: running on')
        self.t += self.ts * self.rate
        return said

    def follow_sim_time(self, t: float, plan: Trajectory | None) -> None:
        """Run on sim time t [s] (FAILSAFE: the estimate may be gone, /clock drives it)."""
        self.rate = 1.0
        self.waiting_since = None
        if plan is not None:
            self.t = max(t, plan.t_start)
