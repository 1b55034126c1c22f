"""AELA supervisor: a state machine over mission, fault decisions, landing and watchdog (§2).

The paper's Fig. 1 supervisor "monitors vehicle health and mission and, on a fault that ends
the mission, picks a landing site, plans a trajectory the damaged vehicle can fly, and lands
it"; its decisions depend on flight phase, speed, altitude, fault size, number of faulty
motors and obstacles. This module is that supervisor as plain Python: ``update`` is called
once per estimator step with the estimate and the FDI output (and, when a frame arrived,
the camera image) and returns the position-loop setpoint for the *next* step
(docs/architecture.md pipelining: odom(k) + fdi_status(k) -> setpoint(k + 1)).

Modes (core/supervisor_modes.py): NOMINAL -> FAULT_DETECTED -> RECONFIGURED ->
EMERGENCY_LANDING -> LANDED, and FAILSAFE from any flying mode (watchdog). One step: the
mission's progress, the fault decision (``decide``) and an operator's order as events, then
one handler per mode (``_handlers``, visited in ``HANDLER_ORDER``). Every mode change goes
through a row of ``TRANSITIONS`` (``_fire``); docs/aela.md has the table.
The configuration is core/supervisor_config.py, the watchdog's input
core/supervisor_health.py, the landing-site choice core/supervisor_sites.py (its search:
core/supervisor_search.py), the plan clock core/supervisor_plan.py; the names are
re-exported here.

Size: one class, the state machine: its step, one handler per mode and the planning they
share (mode, phase, plan, limits, heading); everything separable is in the modules above.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from quadftc_ros.core.airframe import Airframe
from quadftc_ros.core.frames import wrap_angle
from quadftc_ros.core.supervisor_config import SupervisorConfig
from quadftc_ros.core.supervisor_health import WATCHED, HealthReport
from quadftc_ros.core.supervisor_modes import (
    FLYING,
    FOREIGN_NOTE,
    HANDLER_ORDER,
    LAST_RESORT,
    MODES,
    TIMING_NOTE,
    TRANSITIONS,
    Action,
    Decision,
    Event,
    Mode,
    Phase,
    decide,
    transition,
)
from quadftc_ros.core.supervisor_plan import PlanClock
from quadftc_ros.core.supervisor_search import SiteSearch, search_pattern
from quadftc_ros.core.supervisor_sites import SiteSelector
from quadftc_ros.core.trajectory import (
    FlightLimits,
    TouchdownDetector,
    Trajectory,
    flight_limits,
    plan_hold,
    plan_landing,
)
from quadftc_ros.core.types import EstimatedState, FaultEstimate, Setpoint

__all__ = ['NOMINAL', 'FAULT_DETECTED', 'RECONFIGURED', 'EMERGENCY_LANDING', 'LANDED',
           'FAILSAFE', 'MODES', 'Mode', 'Phase', 'Action', 'Event', 'TRANSITIONS',
           'SupervisorConfig', 'HealthReport', 'WATCHED', 'Decision', 'decide', 'SiteSearch',
           'search_pattern', 'Supervisor', 'LAST_RESORT', 'TIMING_NOTE', 'FOREIGN_NOTE']

NOMINAL = Mode.NOMINAL
FAULT_DETECTED = Mode.FAULT_DETECTED
RECONFIGURED = Mode.RECONFIGURED
EMERGENCY_LANDING = Mode.EMERGENCY_LANDING
LANDED = Mode.LANDED
FAILSAFE = Mode.FAILSAFE
#: The modes in which the mission runs on (its legs, a landing at its end, a site choice).
_MISSION = (NOMINAL, RECONFIGURED)
#: Which event a touchdown is, by the mode it happens in.
_TOUCHDOWN_EVENT = {EMERGENCY_LANDING: Event.TOUCHDOWN, NOMINAL: Event.MISSION_LANDED,
                    RECONFIGURED: Event.MISSION_LANDED, FAILSAFE: Event.FAILSAFE_TOUCHDOWN}


class Supervisor:
    """The AELA supervisor core (no ROS).

    Args:
        config: SupervisorConfig.
        airframe: the nominal airframe (thrust margin for the reduced limits).
        world: optional; only ``world.ground_z`` is used if present. Obstacles are known
            to the supervisor only through the camera, never from the world model.

    Attributes:
        mode, mode_reason: current Mode and why; transitions: [(t, mode, reason)].
        phase: the Phase within the mode (what the plan does; an input of ``decide``).
        decision: the most severe Decision applied so far.
        sites: the landing-site perception and choice (core/supervisor_sites.py); its
            ``detector``, ``tracker``, ``last_frame`` and ``search`` are properties here.
        events: [(t, text)] other decisions (site changes, replans) for the log.
        chosen_site: the committed landing point [m, map] or None.
        trajectory: the active plan; limits: the limits it was planned with.
        plan_clock: the plan time [s] of the latest step; it runs slower than sim time
            while the vehicle is behind the plan (``plan_rate`` in [0, 1]).

    """

    def __init__(self, config: SupervisorConfig, airframe: Airframe, world=None):
        config.validate()
        ground_z = getattr(world, 'ground_z', None)
        if ground_z is not None:
            config = replace(config, ground_z=float(ground_z))
        # One ground plane for everything: the site detector projects the camera's rays
        # onto it and checks its minimum altitude above it.
        config = replace(config, landing_site=replace(config.landing_site,
                                                      ground_z=config.ground_z))
        self.config = config
        self.airframe = airframe
        self.sites = SiteSelector(config.landing_site)
        #: Mode -> what one step does in it (after the events: ``_step``).
        self._handlers: dict[Mode, Callable[[float, EstimatedState, FaultEstimate], None]] = {
            NOMINAL: self._on_mission, FAULT_DETECTED: self._on_fault_detected,
            RECONFIGURED: self._on_mission, EMERGENCY_LANDING: self._on_emergency_landing,
            FAILSAFE: self._on_failsafe, LANDED: self._on_landed}
        self.reset()

    # ----------------------------------------------------------------- state
    def reset(self) -> None:
        """Back to NOMINAL, mission from its start, every site forgotten."""
        cfg = self.config
        self.mode = NOMINAL
        self.mode_reason = 'start'
        self.transitions: list[tuple[float, Mode, str]] = []
        self.events: list[tuple[float, str]] = []
        self.timing_problem = ''
        self.foreign_problem = ''
        self.sites.reset()
        self.touchdown = TouchdownDetector(cfg.touchdown, ground_z=cfg.ground_z,
                                           rest_height=cfg.rest_height)
        self.limits: FlightLimits = flight_limits(self.airframe, np.ones(4), cfg.limits)
        self.clock = PlanClock(cfg.ts, cfg.plan_slow_error, cfg.plan_stop_error,
                               cfg.plan_wait_max, cfg.plan_rate_time)
        self.trajectory = None
        self.chosen_site: np.ndarray | None = None
        self.phase = Phase.GROUND
        self.yaw_enabled = True
        self.yaw = cfg.mission_yaw
        self.decision = Decision(Action.NONE, True, 'no fault')
        self._started = False
        self._waypoint = 0
        self._fault_time: float | None = None
        self._await_site_since: float | None = None
        self._land_requested: str | None = None
        self._last_cmd: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._last_good: EstimatedState | None = None
        self._last_t: float | None = None
        self._touch_position: np.ndarray | None = None
        self._watch_site_enabled = False
        self._yaw_t0: float | None = None

    @property
    def detector(self):
        """The landing-site detector (core/landing_site.py)."""
        return self.sites.detector

    @property
    def tracker(self):
        """The landing-site tracker (core/landing_site.py)."""
        return self.sites.tracker

    @property
    def last_frame(self):
        """The latest analysed camera frame, or None."""
        return self.sites.last_frame

    @property
    def search(self) -> SiteSearch | None:
        """The site search under way, or None."""
        return self.sites.search

    @property
    def trajectory(self) -> Trajectory | None:
        """The active plan (None before the start)."""
        return self._trajectory

    @trajectory.setter
    def trajectory(self, plan: Trajectory | None) -> None:
        self._trajectory = plan
        self.clock.restart(plan)

    @property
    def plan_clock(self) -> float | None:
        """The plan time of the latest step [s] (None without a plan)."""
        return self.clock.t

    @property
    def plan_rate(self) -> float:
        """Plan seconds per sim second [-]: below 1 while waiting for the vehicle."""
        return self.clock.rate

    def _advance_plan_clock(self, t: float, est: EstimatedState) -> None:
        """Move the plan's clock on by one step (on sim time in FAILSAFE: no estimate)."""
        if self._trajectory is None or self.clock.t is None:
            return
        if self.mode == FAILSAFE:
            self.clock.follow_sim_time(t, self._trajectory)
            return
        self.events.extend((t, text) for text in self.clock.advance(t, self._trajectory,
                                                                     est.position))

    def _fire(self, t: float, event: Event, **fields) -> str:
        """Take the transition table's row for ``event`` in the current mode; its reason."""
        row = transition(self.mode, event)
        reason = row.reason.format(**fields)
        self._set_mode(t, self.mode if row.target is None else row.target, reason)
        return reason

    def _set_mode(self, t: float, mode: Mode, reason: str) -> None:
        if self.foreign_problem and self.config.on_foreign_publisher == 'report' and \
                FOREIGN_NOTE not in reason:
            reason = f'{reason}{FOREIGN_NOTE}{self.foreign_problem}]'
        if self.timing_problem and TIMING_NOTE not in reason:
            reason = f'{reason}{TIMING_NOTE}{self.timing_problem}]'
        if mode == self.mode and reason == self.mode_reason:
            return
        self.mode, self.mode_reason = mode, reason
        self.transitions.append((t, mode, reason))

    def report_timing(self, t: float, problem: str) -> None:
        """The graph's timing health at sim time t [s]: a problem text, or '' when healthy.

        Sustained deadline misses (the simulator's /sim/status) are not a vehicle fault and
        change no decision; they are appended to the mode's reason (a transition to the
        same mode), so that every reader of /aela/mode and the run's summary sees them.
        """
        # A new mode message when the problem starts, changes kind or ends: not each time
        # its figures move ('5 of the last 100 steps', then '6 ...': a transition every
        # tenth of a second while overloaded, which buried the real ones).
        if problem.split(':')[0] == self.timing_problem.split(':')[0]:
            return
        self.timing_problem = problem
        self._fire(t, Event.TIMING_CHANGED, reason=self._base_reason())

    def _base_reason(self) -> str:
        return self.mode_reason.split(FOREIGN_NOTE)[0].split(TIMING_NOTE)[0]

    def report_foreign(self, t: float, problem: str) -> None:
        """A single-writer topic has a publisher that is not its writer (at sim time t [s]).

        ``problem``: e.g. 'on /control/motor_command: /stray' ('' once it is gone). The
        graph cannot tell that publisher's messages from the genuine ones (rclpy gives no
        publisher identity per message: docs/reliability.md); with ``on_foreign_publisher:
        failsafe`` this is a FAILSAFE (the vehicle descends in place), else it is appended
        to the mode's reason like a timing problem, so every reader of /aela/mode sees it.
        """
        if problem == self.foreign_problem:
            return
        self.foreign_problem = problem
        if problem and self.config.on_foreign_publisher == 'failsafe':
            self._failsafe(t, Event.FOREIGN_PUBLISHER, f'foreign publisher {problem}')
            return
        self._fire(t, Event.FOREIGN_REPORTED, reason=self._base_reason())

    @property
    def last_time(self) -> float | None:
        """Sim time of the latest estimate processed [s], or None."""
        return self._last_t

    @property
    def mode_text(self) -> str:
        """'MODE: reason', as published on /aela/mode."""
        return f'{self.mode}: {self.mode_reason}'

    def request_landing(self, reason: str = 'landing ordered by operator') -> tuple[bool, str]:
        """Order an emergency landing (the /aela/land service). Returns (accepted, message)."""
        if self.mode in (LANDED, FAILSAFE, EMERGENCY_LANDING):
            return False, f'already {self.mode}'
        self._land_requested = reason
        return True, 'emergency landing: selecting a site'

    # ----------------------------------------------------------------- helpers
    def _height(self, z: float) -> float:
        return z - (self.config.ground_z + self.config.rest_height)

    def _start_state(self, est: EstimatedState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Plan from the last command when near the estimate (smooth), else from the estimate."""
        if self._last_cmd is not None and np.linalg.norm(
                self._last_cmd[0] - est.position) < 1.0:
            return tuple(x.copy() for x in self._last_cmd)
        return est.position.copy(), est.velocity.copy(), np.zeros(3)

    def _plan_mission_leg(self, t: float, est: EstimatedState) -> None:
        wp = np.asarray(self.config.waypoints, dtype=float)
        target = wp[self._waypoint]
        limits = replace(self.limits, speed_xy=min(self.limits.speed_xy,
                                                   self.config.cruise_speed))
        self.trajectory = plan_hold(t, self._start_state(est), target, limits, phase='cruise')

    def _hold_yaw(self, est: EstimatedState) -> None:
        """Stop the mission's heading profile and hold the current heading."""
        self.yaw = float(est.euler[2])
        self._yaw_t0 = None

    def _plan_landing(self, t: float, est: EstimatedState, site, *, approach_min=None,
                      descent_rate=None, watch: bool = False) -> None:
        landing = self.config.landing
        if approach_min is not None:
            landing = replace(landing, approach_altitude_min=approach_min)
        limits = self.limits
        if descent_rate is not None:
            limits = replace(limits, descent_rate=min(limits.descent_rate, descent_rate))
        self.trajectory = plan_landing(t, self._start_state(est), site, limits, landing,
                                       ground_z=self.config.ground_z,
                                       rest_height=self.config.rest_height)
        end = self.trajectory.segments[-1].sample(self.trajectory.t_end, order=0)[0]
        self.chosen_site = np.array([end[0], end[1], self.config.ground_z])
        # Only a site chosen from the camera is re-checked in later frames: a landing in
        # place (no site, too low, failsafe) has no alternative to move to.
        self._watch_site_enabled = watch
        self.touchdown.reset()

    def _brake(self, t: float, est: EstimatedState) -> None:
        """Stop where the damaged vehicle can: the point it reaches braking at a_xy."""
        speed = float(np.hypot(*est.velocity[:2]))
        stop = est.position.copy()
        if speed > 1e-3:
            stop[:2] += est.velocity[:2] * speed / (2.0 * self.limits.accel_xy)
        stop[2] = max(stop[2], est.position[2])
        self.trajectory = plan_hold(t, self._start_state(est), stop, self.limits, 'brake')

    # ----------------------------------------------------------------- main entry
    def update(self, est: EstimatedState, fault: FaultEstimate, *, image=None, camera=None,
               health: HealthReport | None = None) -> Setpoint:
        """One estimator step k -> the setpoint for step k + 1.

        Args:
            est: the EKF estimate of step k.
            fault: the FDI estimate of step k.
            image: optional mono8 frame (H x W uint8) taken at about est.t.
            camera: its CameraModel (or a dict for ``CameraModel.from_k``).
            health: what the node saw of the graph (watchdog).

        Returns:
            Setpoint stamped est.t + ts.

        """
        cfg = self.config
        t = float(est.t)
        finite = all(np.all(np.isfinite(np.asarray(x, dtype=float))) for x in (
            est.position, est.velocity, est.euler, est.body_rates)) and math.isfinite(t)
        if not finite or not est.valid:
            t_bad = t if math.isfinite(t) else (self._last_t or 0.0)
            if not finite:
                return self._failsafe(t_bad, Event.ESTIMATE_NAN, 'ekf published NaN')
            return self._failsafe(t_bad, Event.ESTIMATE_INVALID, 'estimate invalid')
        self._last_t = t
        if health is not None and self.mode not in (LANDED, FAILSAFE):
            problem = health.problem(t, cfg.health_timeout, cfg.health_wall_timeout)
            if problem is not None:
                return self._failsafe(t, Event.INPUT_MISSING, problem)
        self._last_good = est
        if image is not None and camera is not None:
            rejected = self.sites.analyse(t, est.position, est.euler, image, camera)
            if rejected:
                self.events.append((t, rejected))
        if not self._started and self.mode != FAILSAFE:
            self._start(t, est)  # (a FAILSAFE before the first estimate stays one)
        else:
            self._advance_plan_clock(t, est)
        self._step(t, est, fault)
        return self._setpoint(t + cfg.ts, est)

    def tick(self, t: float, health: HealthReport) -> Setpoint | None:
        """Watchdog check without a new estimate (the node calls this on /clock).

        Returns the failsafe setpoint for t + ts once in FAILSAFE, else None (setpoints are
        then produced by ``update``).
        """
        if self.mode == LANDED or not math.isfinite(t):
            return None
        if self.mode != FAILSAFE:
            problem = health.problem(t, self.config.health_timeout,
                                     self.config.health_wall_timeout)
            if problem is None:
                return None
            return self._failsafe(t, Event.INPUT_MISSING, problem)
        self._failsafe_clock(t)
        return self._setpoint(t + self.config.ts, self._last_good)

    # ----------------------------------------------------------------- the step
    def _step(self, t: float, est: EstimatedState, fault: FaultEstimate) -> None:
        """The events of step k, then the handler of each mode the step is in (in order)."""
        if self.mode in _MISSION:
            self._advance_mission(t, est)  # first: a leg's end changes the phase decided on
        if self.mode in FLYING:
            self._on_fault_estimate(t, est, fault)
            self._on_landing_order(t, est)
        for mode in HANDLER_ORDER:
            if self.mode == mode:
                self._handlers[mode](t, est, fault)

    def _start(self, t: float, est: EstimatedState) -> None:
        self._started = True
        self.yaw = self.config.mission_yaw
        self._yaw_t0 = t
        wp = np.asarray(self.config.waypoints, dtype=float)
        if self._height(est.position[2]) < self.config.takeoff_height:
            self.phase = Phase.TAKEOFF
            above = np.array([est.position[0], est.position[1], wp[0][2]])
            self.trajectory = plan_hold(t, (est.position.copy(), np.zeros(3), np.zeros(3)),
                                        above, self.limits, 'takeoff')
            self._waypoint = 0
        else:
            self.phase = Phase.CRUISE
            self._plan_mission_leg(t, est)
        self._fire(t, Event.START, waypoints=len(wp), phase=self.phase)

    def _advance_mission(self, t: float, est: EstimatedState) -> None:
        traj = self.trajectory
        if traj is None or self.plan_clock < traj.t_end:
            return
        wp = np.asarray(self.config.waypoints, dtype=float)
        if self.phase == Phase.TAKEOFF:
            self.phase = Phase.CRUISE
            self._plan_mission_leg(t, est)
        elif self.phase == Phase.CRUISE:
            if self._waypoint + 1 < len(wp):
                self._waypoint += 1
                self._plan_mission_leg(t, est)
            elif self.config.mission_end == 'land':
                self.phase = Phase.LANDING
                self._plan_landing(t, est, wp[-1][:2], approach_min=0.0)
                self.events.append((t, 'mission complete: landing'))
            else:
                self.phase = Phase.HOLD
                self.events.append((t, 'mission complete: holding'))

    # ----------------------------------------------------------------- events
    def _on_fault_estimate(self, t: float, est: EstimatedState, fault: FaultEstimate) -> None:
        """The decision table on this step's FDI estimate; acted on only when more severe."""
        height = self._height(est.position[2])
        speed = float(np.hypot(*est.velocity[:2]))
        decision = decide(self.config, fault, height=height, speed=speed, phase=self.phase)
        escalated = decision.action.severity > self.decision.action.severity
        if self.mode == EMERGENCY_LANDING or self.phase == Phase.LANDING:
            # Already landing: the descent itself crosses low_altitude, so only a fault
            # that now forces yaw to be given up changes the plan (limits, same site).
            escalated = escalated and not decision.yaw_enabled and self.yaw_enabled
        if escalated:
            self._on_new_decision(t, est, fault, decision)

    def _on_landing_order(self, t: float, est: EstimatedState) -> None:
        """Operator order (/aela/land): stop, then land at the best site (as for a fault)."""
        if self._land_requested and self.mode in _MISSION and self._await_site_since is None:
            self._await_site_since = t
            self._hold_yaw(est)
            self._brake(t, est)
            self.phase = Phase.HOLD
            self.events.append((t, self._land_requested))

    def _on_new_decision(self, t, est, fault, decision: Decision) -> None:
        """A fault got worse (or appeared): apply the table's new action."""
        self.decision = decision
        self.yaw_enabled = decision.yaw_enabled
        if self._fault_time is None:
            self._fault_time = t
        if decision.action == Action.STAY_DOWN:
            self._fire(t, Event.FAULT_ON_GROUND, decision=decision.reason)
            self.phase = Phase.GROUND
            return
        # Limits of what is left (from the FDI's effectiveness, yaw as decided).
        self.limits = flight_limits(self.airframe, fault.effectiveness, self.config.limits,
                                    yaw_enabled=decision.yaw_enabled)
        if self.mode == EMERGENCY_LANDING:
            # Already landing: keep the site, re-plan within the new limits.
            self.events.append((t, f'fault worse while landing: {decision.reason}'))
            site = self.chosen_site if self.chosen_site is not None else est.position
            self._plan_landing(t, est, site[:2])
            return
        if self.mode in _MISSION:
            self._fire(t, Event.FAULT, decision=decision.reason)
            self._fault_time = t
        else:
            self.events.append((t, f'decision changed: {decision.reason}'))
        if decision.action in (Action.LAND_NOW, Action.LAND_IN_PLACE):
            self._hold_yaw(est)
            site = None
            if decision.action == Action.LAND_NOW:
                site = self.sites.best(est.position, self.config.immediate_radius)
            if site is None:
                if self.sites.below_is_unsafe(est.position):
                    self._await_site_since = t
                    self._brake(t, est)
                    self._fire(t, Event.GROUND_BELOW_UNSAFE, decision=decision.reason)
                    return
                site = est.position[:2]
                where = 'in place'
            else:
                where = f'at site ({site[0]:.1f}, {site[1]:.1f})'
            # No re-checking of the site here: a vehicle that gave up yaw spins, its frames
            # come from a fast-changing heading, and there is no time for a second choice.
            self._plan_landing(t, est, site[:2], watch=False)
            self.phase = Phase.LANDING
            self._fire(t, Event.LAND_AT_ONCE, decision=decision.reason, where=where)
            return
        # continue / reconfigure_*: brake within the new limits, then settle.
        if decision.action == Action.RECONFIGURE_LAND:
            self._hold_yaw(est)
            self._brake(t, est)

    # ----------------------------------------------------------------- mode handlers
    def _on_fault_detected(self, t: float, est: EstimatedState, fault: FaultEstimate) -> None:
        """FAULT_DETECTED -> RECONFIGURED once the reconfigured loop has recovered."""
        cfg = self.config
        elapsed = t - self._fault_time
        rates_ok = float(np.max(np.abs(est.body_rates[:2]))) < cfg.settle_rate
        speed = float(np.hypot(*est.velocity[:2]))
        braking = self.decision.action == Action.RECONFIGURE_LAND
        speed_ok = speed < cfg.settle_speed or not braking
        if elapsed < cfg.settle_time_min or not (
                (rates_ok and speed_ok) or elapsed >= cfg.settle_time_max):
            return
        # The FDI's magnitude estimate has had time to converge: limits from its latest.
        self.limits = lim = flight_limits(self.airframe, fault.effectiveness, cfg.limits,
                                          yaw_enabled=self.decision.yaw_enabled)
        detail = (f'limits: {lim.speed_xy:.1f} m/s, tilt {math.degrees(lim.tilt):.0f} deg, '
                  f'thrust ratio {lim.thrust_ratio:.2f}')
        if braking:
            self._fire(t, Event.RECOVERED_LAND, elapsed=elapsed, limits=detail)
            self._await_site_since = t
        else:
            self._fire(t, Event.RECOVERED_CONTINUE, elapsed=elapsed, limits=detail)
            if self.phase == Phase.CRUISE:
                self._plan_mission_leg(t, est)

    def _on_mission(self, t: float, est: EstimatedState, fault: FaultEstimate) -> None:
        """NOMINAL, RECONFIGURED: choose a site once a landing is decided; a mission landing."""
        if self._await_site_since is not None and self.phase != Phase.LANDING:
            self._select_site(t, est)
        elif self.phase == Phase.LANDING:
            self._watch_site(t, est)
            self._check_touchdown(t, est)

    def _on_emergency_landing(self, t: float, est: EstimatedState,
                              fault: FaultEstimate) -> None:
        """EMERGENCY_LANDING: re-check the site in each frame; LANDED on touchdown."""
        self._watch_site(t, est)
        self._check_touchdown(t, est)

    def _on_failsafe(self, t: float, est: EstimatedState, fault: FaultEstimate) -> None:
        """FAILSAFE: the vertical descent runs on; LANDED on touchdown."""
        self._check_touchdown(t, est)

    def _on_landed(self, t: float, est: EstimatedState, fault: FaultEstimate) -> None:
        """LANDED: nothing more (motors stopped, ``_setpoint``)."""

    # ----------------------------------------------------------------- site choice
    def _select_site(self, t: float, est: EstimatedState) -> None:
        """RECONFIGURED (landing decided) -> EMERGENCY_LANDING once a site is chosen.

        No site after ``site_wait``: search (``_search_step``); none after
        ``site_search_time`` either: the least bad site seen; none at all: land in place,
        named LAST_RESORT (docs/aela.md, "No free site").
        """
        cfg = self.config
        site = self.sites.in_view(est.position)
        waited = t - (self._await_site_since if self._await_site_since is not None else t)
        search = self.search
        required = None
        if site is not None:
            event, fields = Event.SITE_CHOSEN, self.sites.chosen_fields(t, site, est.position)
        elif waited < cfg.site_wait:
            return
        elif search is None and cfg.site_search_time > 0.0:
            self._start_search(t, est, waited)
            return
        elif search is not None and t - search.t_start < cfg.site_search_time and (
                self._search_step(t, est)):
            return
        else:
            event, site, fields, required = self.sites.after_search(t, est.position, waited)
        if event == Event.NO_LANDABLE_GROUND:
            # Logged without the operator's order, as the landing's own words.
            self.events.append((t, transition(self.mode, event).reason.format(
                order='', **fields)))
        self._plan_landing(t, est, site[:2], watch=event != Event.NO_LANDABLE_GROUND)
        self.sites.required = required
        if event == Event.NO_LANDABLE_GROUND:
            # What it comes down on may stand above the ground (a roof, a slab: a mono
            # camera cannot tell its height): touchdown is the descent stopping while the
            # setpoint goes on down, at any height.
            self.touchdown = TouchdownDetector(replace(cfg.touchdown, max_height=math.inf),
                                               ground_z=cfg.ground_z,
                                               rest_height=cfg.rest_height)
        self.phase = Phase.LANDING
        self._fire(t, event, order=self._order_prefix(), **fields)

    def _order_prefix(self) -> str:
        """'<operator's order>; ' once /aela/land was called, else ''."""
        return f'{self._land_requested}; ' if self._land_requested else ''

    def _start_search(self, t: float, est: EstimatedState, waited: float) -> None:
        """No site after site_wait: fly the spiral at a height the camera maps well."""
        cfg = self.config
        height = max(float(est.position[2]), cfg.ground_z + cfg.rest_height
                     + cfg.landing.approach_altitude_min)
        self.sites.start_search(t, est.position, waited, height, cfg.site_search_spacing,
                                cfg.site_search_radius)
        self.phase = Phase.HOLD
        self._search_step(t, est)
        self._fire(t, Event.SEARCH_STARTED, order=self._order_prefix(), waited=waited,
                   status=self.tracker.last_status, radius=cfg.site_search_radius,
                   x=est.position[0], y=est.position[1], budget=cfg.site_search_time)

    def _search_step(self, t: float, est: EstimatedState) -> bool:
        """Fly the next leg once the current one is flown; False when the spiral is done."""
        traj = self.trajectory
        if traj is not None and traj.segments and traj.segments[0].phase == 'search' and \
                self.plan_clock < traj.t_end:
            return True
        corner = self.sites.next_leg()
        if corner is None:
            return False
        limits = replace(self.limits, speed_xy=min(self.limits.speed_xy,
                                                   self.config.cruise_speed))
        self.trajectory = plan_hold(t, self._start_state(est), corner, limits, phase='search')
        return True

    def _watch_site(self, t: float, est: EstimatedState) -> None:
        """During the landing: lock the site low down; move or hold if it is seen blocked."""
        if self.chosen_site is None or self.trajectory is None or not self._watch_site_enabled:
            return
        low = self._height(est.position[2]) < self.config.landing.approach_altitude_min * 0.5
        blocked, alternative = self.sites.recheck(t, self.chosen_site, low=low,
                                                  judge=self.mode == EMERGENCY_LANDING)
        if not blocked:
            return
        if alternative is not None:
            old = self.chosen_site
            self.events.append((t, f'site ({old[0]:.2f}, {old[1]:.2f}) blocked: moving to '
                                f'({alternative[0]:.2f}, {alternative[1]:.2f})'))
            self._plan_landing(t, est, alternative[:2], watch=True)
            self.sites.required = None
            return
        # Blocked and no alternative yet: stop the descent and hold for a new site.
        self.events.append((t, 'chosen site blocked: holding for a new site'))
        self._brake(t, est)
        self.chosen_site = None
        self.phase = Phase.HOLD
        self._await_site_since = t
        self._fire(t, Event.SITE_BLOCKED)

    def _check_touchdown(self, t: float, est: EstimatedState) -> None:
        if self.trajectory is None:
            return
        z_sp = self.trajectory.sample(self.plan_clock)[0][2]
        if self.touchdown.update(t, est.position[2], est.velocity[2], z_sp):
            self._touch_position = est.position.copy()
            self.phase = Phase.GROUND
            self._fire(t, _TOUCHDOWN_EVENT[self.mode])

    def _failsafe(self, t: float, event: Event, problem: str) -> Setpoint:
        """Enter FAILSAFE (once) and descend vertically from the last good estimate."""
        if self.mode != FAILSAFE and self.mode != LANDED:
            last = self._last_good
            self._fire(t, event, problem=problem)
            self.yaw_enabled = self.yaw_enabled and self.decision.yaw_enabled
            if last is not None:
                self._hold_yaw(last)
                self._last_cmd = None  # plan from the last estimate
                self._plan_landing(t, last, None, approach_min=0.0,
                                   descent_rate=self.config.failsafe_descent_rate)
                self.phase = Phase.LANDING
        elif self.mode == FAILSAFE and problem not in self.mode_reason:
            self.events.append((t, f'failsafe: also {problem}'))
        self._failsafe_clock(t)
        return self._setpoint(t + self.config.ts, self._last_good)

    def _failsafe_clock(self, t: float) -> None:
        """In FAILSAFE the plan runs on sim time (it may be driven by /clock alone)."""
        self.clock.follow_sim_time(t, self._trajectory)

    # ----------------------------------------------------------------- output
    def _setpoint(self, t_next: float, est: EstimatedState | None) -> Setpoint:
        if self.mode == LANDED:
            where = self._touch_position if self._touch_position is not None else (
                est.position.copy() if est is not None else np.zeros(3))
            return Setpoint(t_next, where.copy(), yaw=self.yaw, motors_armed=False,
                            yaw_enabled=self.yaw_enabled)
        if self.trajectory is None:
            pos = est.position.copy() if est is not None else np.zeros(3)
            return Setpoint(t_next, pos, yaw=self.yaw, yaw_enabled=self.yaw_enabled)
        # The next step's point on the plan's clock (t_next - ts is this step's clock).
        rate = self.plan_rate
        p, v, a = self.trajectory.sample(self.plan_clock + self.config.ts * rate)
        v, a = v * rate, a * rate * rate
        self._last_cmd = (p, v, a)
        yaw, yaw_rate = self.yaw, 0.0
        if self._yaw_t0 is not None and self.config.heading_rate != 0.0:
            yaw_rate = self.config.heading_rate
            yaw = wrap_angle(self.yaw + yaw_rate * (t_next - self._yaw_t0))
        return Setpoint(t_next, p, v, a, yaw=yaw, yaw_rate=yaw_rate, motors_armed=True,
                        yaw_enabled=self.yaw_enabled)
