"""Stepping policy of the sim node (lockstep or realtime), kept out of the ROS shell.

Lockstep (docs/architecture.md): step k's outputs are published, then the session waits for
the motor command stamped k; that command steps the simulator at once (the node publishes
step k+1 from the same callback: the shortest critical path). A wait longer than
``step_timeout`` wall seconds steps with the last command and is counted. Commands for
other steps are ignored and counted (stale duplicates are normal after a republish).

Realtime: steps are paced by a wall clock (the node polls with a steady-clock timer) using
the latest command whatever its stamp; a step that starts more than one period late is an
overrun: it is counted and the schedule re-anchored (no burst of catch-up steps).
The loop latency is measured there: from the wall time step k's outputs went out to the
wall time the first motor command stamped k came back (p50 / p99 over the run).

End of an episode: with ``end_time`` > 0 the step at that episode time is the last one. It
is published, its command is taken, and then the session holds (as if paused: no step on a
command, a timeout or the realtime pacer) until /sim/reset or a later ``end_time``. A run
of duration D therefore stops at the same step whatever the machine's load, and so does
every node and recorder downstream.

Wall times are passed in [s] from a monotonic clock; the session never reads a clock.
"""

from __future__ import annotations

import math
from collections import OrderedDict, deque
from collections.abc import Sequence

import numpy as np

from quadftc_ros.core.simulator import Simulator

__all__ = ['SimSession', 'MODES', 'EPISODE_GAP_STEPS']

MODES = ('lockstep', 'realtime')

# Latency samples kept (a ring): 10 min at 100 Hz, the longest benchmark run.
LATENCY_SAMPLES = 60_000
# Publish times remembered: a command for an older step counts as lost, not as latency.
PENDING_STEPS = 16
# Realtime overload: this many late step starts within the last OVERLOAD_WINDOW steps is a
# sustained deadline miss (reported on /sim/status and by the supervisor), not a hiccup.
OVERLOAD_WINDOW = 100
OVERLOAD_MIN_OVERRUNS = 5
#: A new episode starts this many steps after the current one k: every output of the old
#: episode is stamped k + 1 at most (the pipelined setpoints computed from step k), so no
#: stamp of the new episode is also one of the old (a message still in flight at the reset,
#: e.g. the command for k, can never be taken for one of the new episode).
EPISODE_GAP_STEPS = 2


class SimSession:
    """Decides when the simulator steps and with which command; counts anomalies.

    Attributes:
        simulator: the core simulator.
        mode: 'lockstep' or 'realtime'.
        step_timeout: lockstep wait limit [wall s].
        paused: while True nothing steps (the runner holds step 0 while the graph connects).
        end_time: episode time of the last step [s since reset]; 0 = no end.
        timeouts: lockstep steps taken on timeout.
        overruns: realtime steps that started more than one period late.
        ignored_commands: commands for another step, or malformed ones.
        last_error: reason the latest command was ignored ('' if none).
        latency_count: realtime loop-latency samples taken since the last reset.
        realtime_steps: steps taken in realtime since the last reset.
        accepted_command_step: the step of the newest usable motor command (None before one).
        foreign_publishers: '' or who else publishes motor commands (set by the node).
        own_step_answers: realtime steps whose own command (stamped with that step) came
            back before the next step began, i.e. the command that steps them answers them.

    """

    def __init__(self, simulator: Simulator, mode: str = 'lockstep',
                 step_timeout: float = 1.0, paused: bool = False,
                 end_time: float = 0.0) -> None:
        """Args: simulator, mode, lockstep timeout [wall s], pause, end [s since reset]."""
        self.simulator = simulator
        self.set_mode(mode)
        self.set_step_timeout(step_timeout)
        self.paused = paused
        self.end_time = 0.0
        self.foreign_publishers = ''  # the node's single-writer check of the commands
        self._command = list(simulator.motor_command)
        self._wait_start: float | None = None
        self._next_due: float | None = None
        self._early: tuple[int, list[float]] | None = None
        self.reset_counters()
        self.set_end_time(end_time)

    def watch_world(self, world, body_radius: float) -> None:
        """Give the simulator contact with the world's shapes and report every contact.

        ``body_radius`` [m]: the airframe's. A crash (a side, an edge, a person) or a
        touchdown on an obstacle's top is named in ``collision`` (/sim/status) at the step
        it happens (core/simulator.py's contact model).
        """
        self.simulator.set_world(world, body_radius)

    def reset_counters(self) -> None:
        """Zero the anomaly counters (on /sim/reset)."""
        self.timeouts = 0
        self.overruns = 0
        self.ignored_commands = 0
        self.last_error = ''
        self.latency_count = 0
        self.realtime_steps = 0
        self.own_step_answers = 0
        self._overrun_steps: deque[int] = deque()
        self.collision = ''  # the first contact with a shape this episode, for people
        self._answered_step: int | None = None
        self.accepted_command_step: int | None = None  # newest step a usable command had
        self._realtime_step: int | None = None  # newest step a realtime command answered
        self._latency = np.zeros(LATENCY_SAMPLES)
        self._published_at: OrderedDict[int, float] = OrderedDict()

    def set_mode(self, mode: str) -> None:
        """Switch mode (takes effect at once)."""
        if mode not in MODES:
            raise ValueError(f'mode must be one of {MODES}, got {mode!r}')
        self.mode = mode
        self._next_due = None
        self._published_at = OrderedDict()

    @property
    def ended(self) -> bool:
        """True once the step at ``end_time`` is published: nothing steps any more."""
        if self.end_time <= 0.0:
            return False
        sim = self.simulator
        return round(sim.episode_time / sim.output_period) >= \
            round(self.end_time / sim.output_period)

    def set_end_time(self, end_time: float) -> bool:
        """The episode's last step [s since reset]; 0 = no end. True when the sim stepped.

        Moving the end past a step that was held steps at once if its command already came.
        """
        if not (math.isfinite(end_time) and end_time >= 0.0):
            raise ValueError(f'end_time must be >= 0, got {end_time}')
        self.end_time = float(end_time)
        return self._resume()

    def set_step_timeout(self, step_timeout: float) -> None:
        """Lockstep wait limit [wall s], > 0."""
        if not (math.isfinite(step_timeout) and step_timeout > 0.0):
            raise ValueError(f'step_timeout must be > 0, got {step_timeout}')
        self.step_timeout = step_timeout

    @property
    def step_index(self) -> int:
        """Step index k of the outputs currently published."""
        return self.simulator.step_index

    @property
    def command(self) -> list[float]:
        """The command the next step will use if none arrives [rad/s]."""
        return list(self._command)

    def outputs_published(self, wall_now: float) -> None:
        """The node published step k's outputs at wall_now: the lockstep wait starts."""
        self._wait_start = wall_now
        if self.mode == 'realtime':
            self._published_at[self.simulator.step_index] = wall_now
            while len(self._published_at) > PENDING_STEPS:
                self._published_at.popitem(last=False)

    def latency_percentiles_ms(self) -> tuple[float, float]:
        """Realtime loop latency p50 and p99 [ms] (NaN before the first sample)."""
        n = min(self.latency_count, LATENCY_SAMPLES)
        if n == 0:
            return math.nan, math.nan
        p50, p99 = np.percentile(self._latency[:n], [50.0, 99.0])
        return 1e3 * float(p50), 1e3 * float(p99)

    def next_episode_start(self) -> int:
        """The step index a /sim/reset now starts the new episode at (time keeps running)."""
        return self.simulator.step_index + EPISODE_GAP_STEPS

    def restart(self) -> None:
        """After a simulator reset: forget waits, schedules and early commands."""
        self._command = list(self.simulator.motor_command)
        self._wait_start = None
        self._next_due = None
        self._early = None
        self.reset_counters()

    def on_command(self, step: int, speeds: Sequence[float],
                   wall_now: float | None = None) -> bool:
        """A motor command stamped with step ``step`` [rad/s]. True when the sim stepped.

        ``wall_now`` [s, monotonic] is when it arrived (realtime latency; optional).
        """
        values = [float(v) for v in speeds]
        if len(values) != 4 or not all(math.isfinite(v) for v in values):
            self.ignored_commands += 1
            self.last_error = f'malformed motor command {values}'
            return False
        if self.mode == 'realtime':
            if self._realtime_step is not None and step < self._realtime_step:
                self.ignored_commands += 1  # out of order: an older step's command
                self.last_error = f'command for step {step} after one for {self._realtime_step}'
                return False
            self._realtime_step = step
            self.accepted_command_step = step
            self._command = values
            if step == self.simulator.step_index and self._answered_step != step:
                # In time: the command for the step still current (the next one uses it).
                self._answered_step = step
                self.own_step_answers += 1
            sent = self._published_at.pop(step, None)
            if sent is not None and wall_now is not None:
                self._latency[self.latency_count % LATENCY_SAMPLES] = wall_now - sent
                self.latency_count += 1
            return False
        current = self.simulator.step_index
        if step != current:
            self.ignored_commands += 1
            self.last_error = f'command for step {step} while at step {current}'
            return False
        self._command = values
        self.accepted_command_step = step
        if self.paused or self.ended:
            # Held: remember it, step as soon as the pause is released (or the end moved).
            self._early = (step, values)
            return False
        self._advance()
        return True

    def release(self) -> bool:
        """Un-pause; steps at once if the command for the current step already came."""
        self.paused = False
        return self._resume()

    def _resume(self) -> bool:
        """Step with a held command once neither the pause nor the end holds it."""
        if self.paused or self.ended:
            return False
        early, self._early = self._early, None
        if self.mode == 'lockstep' and early is not None and \
                early[0] == self.simulator.step_index:
            self._advance()
            return True
        return False

    def poll(self, wall_now: float) -> bool:
        """Called by the node's steady timer. True when the sim stepped (publish outputs)."""
        if self.paused or self.ended:
            self._next_due = None  # realtime: re-anchored when stepping resumes
            return False
        if self.mode == 'lockstep':
            if self._wait_start is not None and wall_now - self._wait_start > self.step_timeout:
                self.timeouts += 1
                self._advance()
                return True
            return False
        period = self.simulator.output_period
        if self._next_due is None:
            self._next_due = wall_now + period
            return False
        if wall_now < self._next_due:
            return False
        if wall_now > self._next_due + period:
            self.overruns += 1
            self._overrun_steps.append(self.simulator.step_index)
            self._next_due = wall_now + period
        else:
            self._next_due += period
        self.realtime_steps += 1
        self._advance()
        return True

    def recent_overruns(self) -> int:
        """Realtime steps that started late among the last OVERLOAD_WINDOW steps."""
        oldest = self.simulator.step_index - OVERLOAD_WINDOW
        while self._overrun_steps and self._overrun_steps[0] <= oldest:
            self._overrun_steps.popleft()
        return len(self._overrun_steps)

    def timing_problem(self) -> str:
        """'' while on time; else what a sustained deadline miss looks like, for people."""
        late = self.recent_overruns()
        if late < OVERLOAD_MIN_OVERRUNS:
            return ''
        return (f'overloaded: {late} of the last {OVERLOAD_WINDOW} steps started more than '
                'a period late')

    @property
    def degraded(self) -> bool:
        """True once a lockstep timeout or a realtime overrun happened (status WARN)."""
        return bool(self.timeouts or self.overruns)

    def status_values(self) -> dict[str, object]:
        """The key/values of /sim/status (docs/simulator.md), NaN where not applicable."""
        sim = self.simulator
        down = sim.touchdown
        nan = float('nan')
        p50, p99 = self.latency_percentiles_ms()
        return {
            'step': sim.step_index, 't': sim.t, 'episode_time': sim.episode_time,
            'mode': self.mode, 'paused': self.paused, 'timeouts': self.timeouts,
            'overruns': self.overruns, 'ignored_commands': self.ignored_commands,
            'latency_p50_ms': p50, 'latency_p99_ms': p99, 'latency_samples': self.latency_count,
            'recent_overruns': self.recent_overruns(),
            # What the supervisor's watchdog watches of the motor commands: the stamp of the
            # newest one the sim could use [s sim] (malformed or other-step ones don't count).
            'command_accepted_t': (nan if self.accepted_command_step is None
                                   else self.accepted_command_step * sim.output_period),
            'timing_problem': self.timing_problem(),
            'own_step_fraction': (self.own_step_answers / self.realtime_steps
                                  if self.realtime_steps else nan),
            'motor_loss': ','.join(f'{v:g}' for v in sim.motor_loss),
            'foreign_publishers': self.foreign_publishers,
            'collision': self.collision,
            'crashed': sim.crash is not None,
            'on_ground': sim.on_ground, 'touchdown': down is not None,
            'touchdown_t': down.t if down else nan,
            'touchdown_speed': down.vertical_speed if down else nan,
            'touchdown_tilt': down.tilt if down else nan,
        }

    def _advance(self) -> None:
        self._wait_start = None
        self.simulator.step(self._command)
        if self.collision:
            return
        sim = self.simulator
        crash = sim.crash
        if crash is not None:
            shape = crash.shape
            what = {'side': 'struck its side', 'edge': 'struck the edge of its top',
                    'person': 'struck', 'inside': 'inside it'}[crash.kind]
            self.collision = (f'{shape.category} {shape.name} at t={crash.t:.2f} s: {what} '
                              f'at {crash.speed:.2f} m/s, {shape.height:.1f} m tall; '
                              'the vehicle stopped there (crash)')
        elif sim.touchdown_shape is not None and sim.touchdown is not None:
            # Not a crash, but no landing the supervisor chose: it takes tops for unsafe.
            shape = sim.touchdown_shape
            self.collision = (f'{shape.category} {shape.name} at t={sim.touchdown.t:.2f} s: '
                              f'touched down on its top at '
                              f'{abs(sim.touchdown.vertical_speed):.2f} m/s, '
                              f'{shape.height:.1f} m tall')
