"""AELA supervisor: mode machine, fault decision table, mission, health watchdog (paper §2).

The paper's Fig. 1 supervisor "monitors vehicle health and mission and, on a fault that ends
the mission, picks a landing site, plans a trajectory the damaged vehicle can fly, and lands
it"; its decisions depend on flight phase, speed, altitude, fault size, number of faulty
motors and obstacles. This module is that supervisor as plain Python: ``update`` is called
once per estimator step with the estimate and the FDI output (and, when a frame arrived,
the camera image) and returns the position-loop setpoint for the *next* step
(docs/architecture.md pipelining: odom(k) + fdi_status(k) -> setpoint(k + 1)).

Modes: NOMINAL -> FAULT_DETECTED -> RECONFIGURED -> EMERGENCY_LANDING -> LANDED, and
FAILSAFE from anywhere (watchdog). The decision table is ``decide``; docs/aela.md has it
in full with the reasons that are published on /aela/mode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from quadftc_ros.core.airframe import Airframe
from quadftc_ros.core.frames import wrap_angle
from quadftc_ros.core.landing_site import (
    CLASS_FREE,
    CLASS_OBSTACLE,
    CLASS_PERSON,
    CameraModel,
    LandingSiteConfig,
    LandingSiteDetector,
    SiteTracker,
)
from quadftc_ros.core.trajectory import (
    FlightLimits,
    LandingPlanConfig,
    LimitsConfig,
    TouchdownConfig,
    TouchdownDetector,
    Trajectory,
    flight_limits,
    plan_hold,
    plan_landing,
)
from quadftc_ros.core.types import EstimatedState, FaultEstimate, Setpoint

__all__ = ['NOMINAL', 'FAULT_DETECTED', 'RECONFIGURED', 'EMERGENCY_LANDING', 'LANDED',
           'FAILSAFE', 'MODES', 'SupervisorConfig', 'HealthReport', 'Decision', 'decide',
           'SiteSearch', 'search_pattern', 'Supervisor', 'LAST_RESORT']

#: How a landing in place over ground the camera showed unsafe begins its reason.
LAST_RESORT = 'LAST RESORT'


NOMINAL = 'NOMINAL'
FAULT_DETECTED = 'FAULT_DETECTED'
RECONFIGURED = 'RECONFIGURED'
EMERGENCY_LANDING = 'EMERGENCY_LANDING'
LANDED = 'LANDED'
FAILSAFE = 'FAILSAFE'
MODES = (NOMINAL, FAULT_DETECTED, RECONFIGURED, EMERGENCY_LANDING, LANDED, FAILSAFE)

#: Inputs the watchdog knows: the estimator and the three controller outputs.
WATCHED = ('odom', 'attitude_setpoint', 'rate_setpoint', 'motor_command')


@dataclass(frozen=True)
class SupervisorConfig:
    """Supervisor parameters (config/supervisor.yaml maps onto these one to one).

    Attributes:
        ts: estimator / setpoint step [s].
        minor_loss: below this loss a fault is minor: continue the mission [-].
        minor_loss_margin: the estimate must be below minor_loss by this much to count as
            minor [-]: the FDI's magnitude estimate is uncertain by about this, and the
            safe side of the continue/land boundary is landing.
        major_loss: above this (or a lost rotor) land at once with yaw given up [-].
        continue_on_moderate_fault: for minor_loss <= loss <= major_loss, continue the
            mission (reduced limits) instead of landing at the best site.
        max_faulty_motors: more faulty motors than this -> land at once, yaw given up.
        settle_rate: body rates below this count as recovered [rad/s].
        settle_speed: and horizontal speed below this [m/s] (braked to the new limits).
        settle_time_min, settle_time_max: FAULT_DETECTED lasts at least / at most [s].
        low_altitude: below this height a faulty vehicle lands where it is [m].
        immediate_radius: a "land at once" uses a known site only within this [m].
        site_wait: hover this long for a site before searching for one [s].
        site_search_time: then search this long at most [s] (an expanding square around
            where the wait began, ``site_search_spacing`` apart, within
            ``site_search_radius``); after it the least bad site seen, and only if there
            is none, landing in place as the last resort (docs/aela.md, "No free site").
        site_search_radius: the search stays within this of its centre, per axis [m].
        site_search_spacing: distance between the search's parallel legs [m] (below the
            camera's ground footprint at the search height, so that the views overlap).
        health_timeout: an input missing this long (sim time) -> FAILSAFE [s].
        health_wall_timeout: ... and silent this long in wall time [s] (0 = sim time only):
            tells a dead node from one lagging behind a busy machine.
        on_foreign_publisher: 'failsafe' (default) or 'report': what a publisher that
            breaks a single-writer topic's rule (quadftc_ros/topology.py) does. The graph
            cannot tell its messages from the genuine ones, so by default it is a FAILSAFE;
            'report' only notes it in the mode's reason (test benches that inject).
        failsafe_descent_rate: vertical speed of the failsafe descent [m/s].
        plan_slow_error, plan_stop_error: the plan's clock slows down once the vehicle is
            this far behind it horizontally [m] and stops at the second distance, so that a
            vehicle that cannot follow (three rotors, 5 deg of steering) is waited for
            instead of being led down far from where the plan assumes it is.
        plan_wait_max: at most this much plan time is lost per plan [s]; then the plan runs
            on at full rate (reported).
        plan_rate_time: the clock's rate changes by at most 1 in this time [s] (smooth
            feed-forward).
        waypoints: mission, N x 3 [m, map]; flown in order within the limits.
        cruise_speed: horizontal speed of the mission legs [m/s] (capped by the limits).
        mission_yaw: heading at the mission start [rad]; heading_rate: constant heading
            rate during the mission [rad/s] (the paper's Section 5 runs turn at a constant
            rate); after a landing decision the heading is held.
        mission_end: 'hold' (hover at the last waypoint) or 'land' (land there).
        takeoff_height: a vehicle lower than this above its resting height is on the ground [m].
        ground_z: ground height [m, map]; rest_height: base_link height when landed [m].
        limits, landing, touchdown, landing_site: the sub-cores' configurations.

    """

    ts: float = 0.01
    minor_loss: float = 0.10
    minor_loss_margin: float = 0.02
    major_loss: float = 0.50
    continue_on_moderate_fault: bool = False
    max_faulty_motors: int = 1
    settle_rate: float = 0.35
    settle_speed: float = 0.5
    settle_time_min: float = 0.5
    settle_time_max: float = 4.0
    low_altitude: float = 1.5
    immediate_radius: float = 4.0
    site_wait: float = 4.0
    site_search_time: float = 60.0
    site_search_radius: float = 20.0
    site_search_spacing: float = 6.0
    health_timeout: float = 0.2
    health_wall_timeout: float = 0.2
    on_foreign_publisher: str = 'failsafe'
    failsafe_descent_rate: float = 0.5
    plan_slow_error: float = 0.5
    plan_stop_error: float = 1.5
    plan_wait_max: float = 60.0
    plan_rate_time: float = 0.5
    waypoints: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 8.0),)
    cruise_speed: float = 2.0
    mission_yaw: float = 0.0
    heading_rate: float = 0.0
    mission_end: str = 'hold'
    takeoff_height: float = 0.2
    ground_z: float = 0.0
    rest_height: float = 0.0
    limits: LimitsConfig = LimitsConfig()
    landing: LandingPlanConfig = LandingPlanConfig()
    touchdown: TouchdownConfig = TouchdownConfig()
    landing_site: LandingSiteConfig = LandingSiteConfig()

    #: Flat keys of config/supervisor.yaml that are node plumbing, not core parameters.
    NODE_KEYS = ('use_sim_time', 'airframe_file', 'lockstep', 'input_timeout',
                 'marker_period', 'world', 'use_fdi')
    #: The scenario runner's mission keys (config/scenarios/*.yaml `mission:`) -> fields.
    MISSION_KEYS = {'mission.waypoints': 'waypoints', 'mission.cruise_speed_mps': 'cruise_speed',
                    'mission.heading_rate_radps': 'heading_rate', 'mission.yaw': 'mission_yaw',
                    'mission.end': 'mission_end', 'mission.on_fault': 'on_fault'}

    @classmethod
    def from_dict(cls, raw: dict, airframe: Airframe | None = None) -> SupervisorConfig:
        """From the flat ``ros__parameters`` of config/supervisor.yaml (docs/aela.md).

        ``vehicle_radius`` <= 0 takes the airframe's body_radius. Unknown keys raise
        ValueError (a typo in a YAML must not silently fall back to a default).
        """
        flat: dict = {}
        for key, value in raw.items():  # a YAML `mission:` block -> dotted ROS names
            if isinstance(value, dict):
                flat.update({f'{key}.{k}': v for k, v in value.items()})
            else:
                flat[key] = value
        raw = {k: v for k, v in flat.items() if k not in cls.NODE_KEYS}
        for key, name in cls.MISSION_KEYS.items():
            if key in raw:
                raw[name] = raw.pop(key)
        if 'on_fault' in raw:
            on_fault = raw.pop('on_fault')
            if on_fault not in ('land', 'continue'):
                raise ValueError(f"mission.on_fault must be 'land' or 'continue', got "
                                 f'{on_fault!r}')
            raw['continue_on_moderate_fault'] = on_fault == 'continue'
        top = {'ts', 'minor_loss', 'minor_loss_margin', 'major_loss', 'continue_on_moderate_fault',
               'max_faulty_motors', 'settle_rate', 'settle_speed', 'settle_time_min',
               'settle_time_max', 'low_altitude', 'immediate_radius', 'site_wait',
               'site_search_time', 'site_search_radius', 'site_search_spacing',
               'health_timeout', 'health_wall_timeout', 'on_foreign_publisher',
               'failsafe_descent_rate',
               'plan_slow_error', 'plan_stop_error', 'plan_wait_max', 'plan_rate_time',
               'mission_yaw', 'mission_end', 'cruise_speed', 'heading_rate',
               'takeoff_height', 'ground_z', 'rest_height'}
        limit_keys = {'speed_xy', 'climb_rate', 'descent_rate', 'accel_xy', 'accel_up',
                      'accel_down'}
        limits_cfg = {'attitude_reserve', 'accel_tilt_fraction', 'stop_distance',
                      'stop_height'}
        landing_keys = {'approach_altitude_min', 'flare_height', 'final_descent_rate',
                        'sink_depth'}
        touchdown_keys = {'touchdown_max_height': 'max_height',
                          'touchdown_speed': 'speed_threshold',
                          'touchdown_lag': 'lag_threshold',
                          'touchdown_confirm_time': 'confirm_time'}
        site_keys = {'vehicle_radius': 'vehicle_radius', 'site_margin': 'margin',
                     'person_margin': 'person_margin', 'free_band': 'free_band',
                     'person_band': 'person_band', 'median_size': 'median_size',
                     'site_min_hits': 'min_hits', 'site_switch_margin': 'switch_margin',
                     'site_associate_radius': 'associate_radius',
                     'site_min_altitude': 'min_altitude',
                     'site_fallback_margin': 'fallback_margin'}
        known = (top | limit_keys | limits_cfg | landing_keys | set(touchdown_keys)
                 | set(site_keys) | {'waypoints', 'tilt_max_deg'})
        unknown = sorted(set(raw) - known - {'waypoints'})
        if unknown:
            raise ValueError(f'unknown supervisor parameters: {unknown}')
        base = cls()
        kwargs = {k: raw[k] for k in top if k in raw}
        for key in ('max_faulty_motors',):
            if key in kwargs:
                kwargs[key] = int(kwargs[key])
        if 'waypoints' in raw:
            flat = [float(v) for v in raw['waypoints']]
            if not flat or len(flat) % 3:
                raise ValueError('waypoints must be a flat list of x, y, z triples')
            kwargs['waypoints'] = tuple(tuple(flat[i:i + 3]) for i in range(0, len(flat), 3))
        nominal = base.limits.nominal
        nominal = replace(nominal, **{k: float(raw[k]) for k in limit_keys if k in raw})
        if 'tilt_max_deg' in raw:
            nominal = replace(nominal, tilt=math.radians(float(raw['tilt_max_deg'])))
        kwargs['limits'] = replace(base.limits, nominal=nominal,
                                   **{k: float(raw[k]) for k in limits_cfg if k in raw})
        kwargs['landing'] = replace(base.landing, **{k: float(raw[k]) for k in landing_keys
                                                     if k in raw})
        kwargs['touchdown'] = replace(base.touchdown, **{
            v: float(raw[k]) for k, v in touchdown_keys.items() if k in raw})
        site = {}
        for key, name in site_keys.items():
            if key not in raw:
                continue
            value = raw[key]
            if name in ('free_band', 'person_band'):
                value = tuple(int(v) for v in value)
            elif name in ('median_size', 'min_hits'):
                value = int(value)
            else:
                value = float(value)
            site[name] = value
        if site.get('vehicle_radius', 0.0) <= 0.0:
            site['vehicle_radius'] = (airframe.body_radius if airframe is not None
                                      else base.landing_site.vehicle_radius)
        kwargs['landing_site'] = replace(base.landing_site, **site)
        config = cls(**kwargs)
        config.validate()
        return config

    def validate(self) -> None:
        """Raise ValueError on an inconsistent configuration."""
        if not self.ts > 0.0:
            raise ValueError('ts must be > 0')
        if not 0.0 <= self.minor_loss <= self.major_loss <= 1.0:
            raise ValueError('need 0 <= minor_loss <= major_loss <= 1')
        if not 0.0 <= self.minor_loss_margin <= self.minor_loss:
            raise ValueError('need 0 <= minor_loss_margin <= minor_loss')
        if self.max_faulty_motors < 1:
            raise ValueError('max_faulty_motors must be >= 1')
        if self.mission_end not in ('hold', 'land'):
            raise ValueError("mission_end must be 'hold' or 'land'")
        if self.on_foreign_publisher not in ('failsafe', 'report'):
            raise ValueError("on_foreign_publisher must be 'failsafe' or 'report'")
        wp = np.asarray(self.waypoints, dtype=float)
        if wp.ndim != 2 or wp.shape[1] != 3 or len(wp) == 0 or not np.all(np.isfinite(wp)):
            raise ValueError('waypoints must be a non-empty N x 3 array of finite numbers')
        if np.any(wp[:, 2] < self.ground_z + self.rest_height + self.low_altitude):
            raise ValueError('every waypoint must be above low_altitude')
        for name in ('health_timeout', 'failsafe_descent_rate', 'site_wait', 'settle_rate',
                     'cruise_speed', 'site_search_radius', 'site_search_spacing'):
            if not getattr(self, name) > 0.0:
                raise ValueError(f'{name} must be > 0')
        if not self.site_search_time >= 0.0:
            raise ValueError('site_search_time must be >= 0 (0 = no search)')
        for name in ('site_search_time', 'site_search_radius', 'site_search_spacing'):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f'{name} must be finite')
        if self.settle_time_max < self.settle_time_min:
            raise ValueError('settle_time_max must be >= settle_time_min')
        if not 0.0 < self.plan_slow_error < self.plan_stop_error:
            raise ValueError('need 0 < plan_slow_error < plan_stop_error')
        if not (self.plan_wait_max >= 0.0 and self.plan_rate_time > 0.0):
            raise ValueError('need plan_wait_max >= 0 and plan_rate_time > 0')
        self.landing_site.validate()


#: How a timing problem is appended to the mode's reason ('... [timing: <problem>]').
TIMING_NOTE = ' [timing: '
#: How a foreign publisher is appended to the reason when only reported.
FOREIGN_NOTE = ' [foreign publisher: '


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


@dataclass(frozen=True)
class Decision:
    """Outcome of the decision table.

    Attributes:
        action: 'none', 'continue', 'reconfigure_continue', 'reconfigure_land',
            'land_now' (nearby site or in place, no waiting), 'land_in_place', 'stay_down'.
        yaw_enabled: False when yaw control is given up.
        reason: human-readable rule that fired.

    """

    action: str
    yaw_enabled: bool
    reason: str


def decide(config: SupervisorConfig, fault: FaultEstimate, *, height: float, speed: float,
           phase: str) -> Decision:
    """The AELA decision table (docs/aela.md): fault, altitude, speed, phase -> action.

    Fault size and number of faulty motors first, then altitude and flight phase; speed
    is reported (every action brakes within the new limits); obstacles enter later through
    site availability.

    Args:
        config: thresholds.
        fault: the FDI estimate (detected motors, effectiveness).
        height: height above the ground [m].
        speed: horizontal speed [m/s] (only reported: braking is part of every action).
        phase: 'ground', 'takeoff', 'cruise', 'hold' or 'landing'.

    """
    detected = np.asarray(fault.detected, dtype=bool)
    if not detected.any():
        return Decision('none', True, 'no fault')
    losses = 1.0 - np.clip(np.asarray(fault.effectiveness, dtype=float), 0.0, 1.0)
    loss = float(np.max(np.where(detected, losses, 0.0)))
    motors = ', '.join(str(i + 1) for i in np.flatnonzero(detected))
    n_faulty = int(detected.sum())
    what = f'motor {motors} loss {100.0 * loss:.0f} %'
    if phase == 'ground':
        return Decision('stay_down', True, f'{what} on the ground: take-off inhibited')
    if n_faulty > config.max_faulty_motors:
        return Decision('land_now', False,
                        f'{n_faulty} faulty motors ({what}): land at once, yaw given up')
    if loss > config.major_loss:
        return Decision('land_now', False, f'{what} > {100 * config.major_loss:.0f} %: '
                        'land at once, yaw given up')
    if loss < config.minor_loss - config.minor_loss_margin:
        return Decision('continue', True, f'{what} < {100 * config.minor_loss:.0f} %: '
                        'continue mission')
    if phase == 'takeoff':
        return Decision('land_in_place', True, f'{what} during take-off: land back in place')
    if height < config.low_altitude:
        return Decision('land_in_place', True,
                        f'{what} at {height:.1f} m (< {config.low_altitude} m): land in place')
    if phase == 'landing':
        return Decision('reconfigure_land', True, f'{what} while landing: land, reduced limits')
    if config.continue_on_moderate_fault:
        return Decision('reconfigure_continue', True,
                        f'{what}: reconfigure, continue mission (configured), '
                        f'{speed:.1f} m/s')
    return Decision('reconfigure_land', True,
                    f'{what}: reconfigure, then land at the best site ({speed:.1f} m/s)')


def search_pattern(center, spacing: float, radius: float) -> list[np.ndarray]:
    """Corners of an expanding square spiral around ``center`` (x, y) [m, map].

    Legs of 1, 1, 2, 2, 3, 3, ... x ``spacing`` [m], turning left (east, north, west,
    south, ...), so that parallel legs are ``spacing`` apart and every point within
    ``radius`` [m] per axis of the centre is passed within spacing / 2 [m]. The spiral
    ends with the leg that would leave that square, cut at its edge.
    """
    if not (spacing > 0.0 and radius > 0.0 and math.isfinite(spacing)
            and math.isfinite(radius)):
        raise ValueError(f'need spacing > 0 and radius > 0, got {spacing}, {radius}')
    center = np.asarray(center, dtype=float)[:2]
    directions = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))
    corners = []
    point = center.copy()
    leg = 0
    while True:
        length = (leg // 2 + 1) * spacing
        step = np.array(directions[leg % 4]) * length
        target = point + step
        if np.max(np.abs(target - center)) > radius + 1e-9:
            corners.append(np.clip(target, center - radius, center + radius))
            return corners
        corners.append(target)
        point = target
        leg += 1


@dataclass
class SiteSearch:
    """The search for a landing site once ``site_wait`` gave none (one per landing).

    Attributes:
        center: where the wait began (x, y) [m, map]; t_start: when the search began [s].
        height: flight height of the search [m, map]; waypoints: the spiral's corners.
        leg: index of the corner flown to next; waited: the wait before it [s].

    """

    center: np.ndarray
    t_start: float
    height: float
    waypoints: list[np.ndarray]
    waited: float
    leg: int = 0


_SEVERITY = {'none': 0, 'continue': 1, 'reconfigure_continue': 2, 'reconfigure_land': 3,
             'land_in_place': 4, 'land_now': 5, 'stay_down': 6}


class Supervisor:
    """The AELA supervisor core (no ROS).

    Args:
        config: SupervisorConfig.
        airframe: the nominal airframe (thrust margin for the reduced limits).
        world: optional; only ``world.ground_z`` is used if present. Obstacles are known
            to the supervisor only through the camera, never from the world model.

    Attributes:
        mode, mode_reason: current mode and why; transitions: [(t, mode, reason)].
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
        self.detector = LandingSiteDetector(config.landing_site)
        self.tracker = SiteTracker(config.landing_site)
        self.reset()

    # ----------------------------------------------------------------- state
    def reset(self) -> None:
        """Back to NOMINAL, mission from its start, every site forgotten."""
        cfg = self.config
        self.mode = NOMINAL
        self.mode_reason = 'start'
        self.transitions: list[tuple[float, str, str]] = []
        self.events: list[tuple[float, str]] = []
        self.timing_problem = ''
        self.foreign_problem = ''
        self.tracker.reset()
        self.touchdown = TouchdownDetector(cfg.touchdown, ground_z=cfg.ground_z,
                                           rest_height=cfg.rest_height)
        self.limits: FlightLimits = flight_limits(self.airframe, np.ones(4), cfg.limits)
        self.plan_rate = 1.0
        self._plan_waiting_since: float | None = None
        self.trajectory = None
        self.chosen_site: np.ndarray | None = None
        self.phase = 'ground'
        self.yaw_enabled = True
        self.yaw = cfg.mission_yaw
        self.decision = Decision('none', True, 'no fault')
        self.last_frame = None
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
        self.search: SiteSearch | None = None
        # Clearances (obstacle, person) [m] the chosen site is watched against during the
        # descent: None = the detector's own; a least bad site's are lower.
        self._site_required: tuple[float, float] | None = None

    @property
    def trajectory(self) -> Trajectory | None:
        """The active plan (None before the start)."""
        return self._trajectory

    @trajectory.setter
    def trajectory(self, plan: Trajectory | None) -> None:
        # Every new plan starts at the step it was made in, with its own wait budget.
        self._trajectory = plan
        self.plan_clock = plan.t_start if plan is not None else None
        self._plan_wait_lost = 0.0

    def _advance_plan_clock(self, t: float, est: EstimatedState) -> None:
        """Move the plan's clock on by one step, slower while the vehicle lags behind.

        The rate falls linearly from 1 at ``plan_slow_error`` to 0 at ``plan_stop_error``
        of horizontal distance between the estimate and the plan's point, changing by at
        most ts / plan_rate_time per step; feed-forward velocity and acceleration are
        scaled with it (``_setpoint``). Not in FAILSAFE (the estimate may be gone).
        """
        cfg = self.config
        plan = self._trajectory
        if plan is None or self.plan_clock is None:
            return
        if self.mode == FAILSAFE:
            self._failsafe_clock(t)
            return
        target = 1.0
        may_wait = self._plan_wait_lost < cfg.plan_wait_max
        if may_wait:
            behind = float(np.hypot(*(plan.sample(self.plan_clock)[0][:2]
                                      - est.position[:2])))
            target = float(np.clip((cfg.plan_stop_error - behind)
                                   / (cfg.plan_stop_error - cfg.plan_slow_error), 0.0, 1.0))
            if target < 1.0 and self._plan_waiting_since is None:
                self._plan_waiting_since = t
                self.events.append((t, f'plan waits: vehicle {behind:.1f} m behind it'))
        step = cfg.ts / cfg.plan_rate_time
        self.plan_rate = float(np.clip(target, self.plan_rate - step, self.plan_rate + step))
        self._plan_wait_lost += cfg.ts * (1.0 - self.plan_rate)
        if self._plan_waiting_since is not None and self.plan_rate >= 1.0:
            self.events.append((t, f'plan resumes after {t - self._plan_waiting_since:.1f} s'))
            self._plan_waiting_since = None
        if may_wait and self._plan_wait_lost >= cfg.plan_wait_max:
            # Said once: from now on this plan runs on at full rate.
            self.events.append((t, f'plan wait limit {cfg.plan_wait_max:.0f} s reached: '
                                'running on'))
        self.plan_clock += cfg.ts * self.plan_rate

    def _failsafe_clock(self, t: float) -> None:
        """In FAILSAFE the plan runs on sim time (it may be driven by /clock alone)."""
        self.plan_rate = 1.0
        self._plan_waiting_since = None
        if self._trajectory is not None:
            self.plan_clock = max(t, self._trajectory.t_start)

    def _set_mode(self, t: float, mode: str, reason: str) -> None:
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
        self._set_mode(t, self.mode, self._base_reason())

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
            self._failsafe(t, f'foreign publisher {problem}')
            return
        self._set_mode(t, self.mode, self._base_reason())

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

    def _best_site(self, est: EstimatedState, radius: float | None = None):
        chosen = self.tracker.chosen
        if chosen is None:
            return None
        if radius is not None and np.hypot(*(chosen.position[:2] - est.position[:2])) > radius:
            return None
        return chosen.position

    def _below_is_unsafe(self, est: EstimatedState) -> bool:
        return self.last_frame is not None and self.last_frame.is_safe(
            est.position[:2]) is False

    # ----------------------------------------------------------------- perception
    def _process_image(self, t: float, est: EstimatedState, image, camera) -> None:
        if isinstance(camera, dict):
            camera = CameraModel.from_k(**camera)
        try:
            frame = self.detector.analyse(image, camera, est.position, est.euler, t)
        except ValueError as err:
            self.events.append((t, f'image rejected: {err}'))
            return
        self.last_frame = frame
        self.tracker.update(frame, est.position[:2])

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
            return self._failsafe(t if math.isfinite(t) else (self._last_t or 0.0),
                                  'ekf published NaN' if not finite else 'estimate invalid')
        self._last_t = t
        if health is not None and self.mode not in (LANDED, FAILSAFE):
            problem = health.problem(t, cfg.health_timeout, cfg.health_wall_timeout)
            if problem is not None:
                return self._failsafe(t, problem)
        self._last_good = est
        if image is not None and camera is not None:
            self._process_image(t, est, image, camera)
        if not self._started and self.mode != FAILSAFE:
            self._start(t, est)  # (a FAILSAFE before the first estimate stays one)
        else:
            self._advance_plan_clock(t, est)
        if self.mode == FAILSAFE:
            self._check_touchdown(t, est, 'touchdown after failsafe descent')
        elif self.mode != LANDED:
            self._step_modes(t, est, fault)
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
            return self._failsafe(t, problem)
        self._failsafe_clock(t)
        return self._setpoint(t + self.config.ts, self._last_good)

    # ----------------------------------------------------------------- mode logic
    def _start(self, t: float, est: EstimatedState) -> None:
        self._started = True
        self.yaw = self.config.mission_yaw
        self._yaw_t0 = t
        wp = np.asarray(self.config.waypoints, dtype=float)
        if self._height(est.position[2]) < self.config.takeoff_height:
            self.phase = 'takeoff'
            above = np.array([est.position[0], est.position[1], wp[0][2]])
            self.trajectory = plan_hold(t, (est.position.copy(), np.zeros(3), np.zeros(3)),
                                        above, self.limits, 'takeoff')
            self._waypoint = 0
        else:
            self.phase = 'cruise'
            self._plan_mission_leg(t, est)
        self._set_mode(t, NOMINAL, f'mission: {len(wp)} waypoints, {self.phase}')

    def _advance_mission(self, t: float, est: EstimatedState) -> None:
        traj = self.trajectory
        if traj is None or self.plan_clock < traj.t_end:
            return
        wp = np.asarray(self.config.waypoints, dtype=float)
        if self.phase == 'takeoff':
            self.phase = 'cruise'
            self._plan_mission_leg(t, est)
        elif self.phase == 'cruise':
            if self._waypoint + 1 < len(wp):
                self._waypoint += 1
                self._plan_mission_leg(t, est)
            elif self.config.mission_end == 'land':
                self.phase = 'landing'
                self._plan_landing(t, est, wp[-1][:2], approach_min=0.0)
                self.events.append((t, 'mission complete: landing'))
            else:
                self.phase = 'hold'
                self.events.append((t, 'mission complete: holding'))

    def _step_modes(self, t: float, est: EstimatedState, fault: FaultEstimate) -> None:
        cfg = self.config
        height = self._height(est.position[2])
        speed = float(np.hypot(*est.velocity[:2]))
        if self.mode in (NOMINAL, RECONFIGURED):
            self._advance_mission(t, est)
        decision = decide(cfg, fault, height=height, speed=speed, phase=self.phase)
        escalated = _SEVERITY[decision.action] > _SEVERITY[self.decision.action]
        if self.mode == EMERGENCY_LANDING or self.phase == 'landing':
            # Already landing: the descent itself crosses low_altitude, so only a fault
            # that now forces yaw to be given up changes the plan (limits, same site).
            escalated = escalated and not decision.yaw_enabled and self.yaw_enabled
        if escalated:
            self._on_new_decision(t, est, fault, decision)
        if self._land_requested and self.mode in (NOMINAL, RECONFIGURED) and (
                self._await_site_since is None):
            # Operator order: stop, then land at the best site (same path as a fault).
            self._await_site_since = t
            self._hold_yaw(est)
            self._brake(t, est)
            self.phase = 'hold'
            self.events.append((t, self._land_requested))
        if self.mode == FAULT_DETECTED:
            self._settle(t, est, fault)
        if self.mode in (NOMINAL, RECONFIGURED) and self._await_site_since is not None and (
                self.phase != 'landing'):
            self._select_site(t, est)
        if self.mode == EMERGENCY_LANDING or (self.phase == 'landing'
                                              and self.mode in (NOMINAL, RECONFIGURED)):
            self._watch_site(t, est)
            self._check_touchdown(t, est, 'touchdown' if self.mode == EMERGENCY_LANDING
                                  else 'mission landed')

    def _on_new_decision(self, t, est, fault, decision: Decision) -> None:
        """A fault got worse (or appeared): apply the table's new action."""
        self.decision = decision
        self.yaw_enabled = decision.yaw_enabled
        if self._fault_time is None:
            self._fault_time = t
        if decision.action == 'stay_down':
            self._set_mode(t, LANDED, decision.reason)
            self.phase = 'ground'
            return
        # Limits of what is left (from the FDI's effectiveness, yaw as decided).
        self.limits = flight_limits(self.airframe, fault.effectiveness, self.config.limits,
                                    yaw_enabled=decision.yaw_enabled)
        if self.mode in (EMERGENCY_LANDING,):
            # Already landing: keep the site, re-plan within the new limits.
            self.events.append((t, f'fault worse while landing: {decision.reason}'))
            site = self.chosen_site if self.chosen_site is not None else est.position
            self._plan_landing(t, est, site[:2])
            return
        if self.mode in (NOMINAL, RECONFIGURED):
            self._set_mode(t, FAULT_DETECTED, decision.reason)
            self._fault_time = t
        else:
            self.events.append((t, f'decision changed: {decision.reason}'))
        if decision.action in ('land_now', 'land_in_place'):
            self._hold_yaw(est)
            site = None
            if decision.action == 'land_now':
                site = self._best_site(est, self.config.immediate_radius)
            if site is None:
                if self._below_is_unsafe(est):
                    self._await_site_since = t
                    self._brake(t, est)
                    self._set_mode(t, RECONFIGURED, decision.reason + '; ground below '
                                   'not clear: waiting for a site')
                    return
                site = est.position[:2]
                where = 'in place'
            else:
                where = f'at site ({site[0]:.1f}, {site[1]:.1f})'
            # No re-checking of the site here: a vehicle that gave up yaw spins, its frames
            # come from a fast-changing heading, and there is no time for a second choice.
            self._plan_landing(t, est, site[:2], watch=False)
            self.phase = 'landing'
            self._set_mode(t, EMERGENCY_LANDING, f'{decision.reason}: landing {where}')
            return
        # continue / reconfigure_*: brake within the new limits, then settle.
        if decision.action == 'reconfigure_land':
            self._hold_yaw(est)
            self._brake(t, est)

    def _settle(self, t: float, est: EstimatedState, fault: FaultEstimate) -> None:
        """FAULT_DETECTED -> RECONFIGURED once the reconfigured loop has recovered."""
        cfg = self.config
        elapsed = t - self._fault_time
        rates_ok = float(np.max(np.abs(est.body_rates[:2]))) < cfg.settle_rate
        speed = float(np.hypot(*est.velocity[:2]))
        braking = self.decision.action == 'reconfigure_land'
        speed_ok = speed < cfg.settle_speed or not braking
        if elapsed < cfg.settle_time_min or not (
                (rates_ok and speed_ok) or elapsed >= cfg.settle_time_max):
            return
        # The FDI's magnitude estimate has had time to converge: limits from its latest.
        self.limits = lim = flight_limits(self.airframe, fault.effectiveness, cfg.limits,
                                          yaw_enabled=self.decision.yaw_enabled)
        detail = (f'limits: {lim.speed_xy:.1f} m/s, tilt {math.degrees(lim.tilt):.0f} deg, '
                  f'thrust ratio {lim.thrust_ratio:.2f}')
        if self.decision.action == 'reconfigure_land':
            self._set_mode(t, RECONFIGURED, f'recovered after {elapsed:.2f} s, {detail}; '
                           'selecting a landing site')
            self._await_site_since = t
        else:
            self._set_mode(t, RECONFIGURED, f'recovered after {elapsed:.2f} s, {detail}; '
                           'continue mission')
            if self.phase == 'cruise':
                self._plan_mission_leg(t, est)

    def _select_site(self, t: float, est: EstimatedState) -> None:
        """RECONFIGURED (landing decided) -> EMERGENCY_LANDING once a site is chosen.

        No site after ``site_wait``: search (``_search_step``); none after
        ``site_search_time`` either: the least bad site seen; none at all: land in place,
        named LAST_RESORT (docs/aela.md, "No free site").
        """
        cfg = self.config
        site = self._best_site(est)
        if site is not None and self.last_frame is not None and self.last_frame.is_safe(
                site[:2]) is False:
            site = None  # the tracker has not caught up with what this frame shows
        waited = t - (self._await_site_since if self._await_site_since is not None else t)
        watch, required, last_resort = site is not None, None, False
        search = self.search
        if site is not None:
            dist = float(np.hypot(*(site[:2] - est.position[:2])))
            clearance = self.tracker.chosen.clearance
            reason = (f'site ({site[0]:.2f}, {site[1]:.2f}) clearance {clearance:.1f} m, '
                      f'{dist:.1f} m away')
            if search is not None:
                reason += f' (found after {t - search.t_start:.1f} s of search)'
        elif waited < cfg.site_wait:
            return
        elif search is None and cfg.site_search_time > 0.0:
            self._start_search(t, est, waited)
            return
        elif search is not None and t - search.t_start < cfg.site_search_time and (
                self._search_step(t, est)):
            return
        else:
            looked = waited if search is None else search.waited + t - search.t_start
            where = ('' if search is None else
                     f' ({search.leg} of {len(search.waypoints)} search legs around '
                     f'({search.center[0]:.1f}, {search.center[1]:.1f}))')
            fallback = self._least_bad_site()
            if fallback is not None:
                site, required = fallback.position, self.detector.config.fallback_required
                watch = True
                dist = float(np.hypot(*(site[:2] - est.position[:2])))
                reason = (f'no free site found in {looked:.1f} s{where}: least bad site '
                          f'({site[0]:.2f}, {site[1]:.2f}) clearance {fallback.clearance:.2f} '
                          f'm (< {self.detector.config.required_clearance:.2f} m required), '
                          f'{dist:.1f} m away')
            else:
                site = est.position[:2]
                below = self._below_text(est)
                reason = (f'{LAST_RESORT}: no landable ground seen in {looked:.1f} s{where} '
                          f'({self.tracker.last_status}): landing in place{below}')
                self.events.append((t, reason))
                last_resort = True
        if self._land_requested:
            reason = f'{self._land_requested}; {reason}'
        self._plan_landing(t, est, site[:2], watch=watch)
        self._site_required = required
        if last_resort:
            # What it comes down on may stand above the ground (a roof, a slab: a mono
            # camera cannot tell its height): touchdown is the descent stopping while the
            # setpoint goes on down, at any height.
            self.touchdown = TouchdownDetector(replace(cfg.touchdown, max_height=math.inf),
                                               ground_z=cfg.ground_z,
                                               rest_height=cfg.rest_height)
        self.phase = 'landing'
        self._set_mode(t, EMERGENCY_LANDING, reason)

    def _start_search(self, t: float, est: EstimatedState, waited: float) -> None:
        """No site after site_wait: fly the spiral at a height the camera maps well."""
        cfg = self.config
        height = max(float(est.position[2]), cfg.ground_z + cfg.rest_height
                     + cfg.landing.approach_altitude_min)
        corners = search_pattern(est.position[:2], cfg.site_search_spacing,
                                 cfg.site_search_radius)
        self.search = SiteSearch(est.position[:2].copy(), t, height, corners, waited)
        self.phase = 'hold'
        self._search_step(t, est)
        reason = (f'no free site found in {waited:.1f} s ({self.tracker.last_status}): '
                  f'searching {cfg.site_search_radius:.0f} m around '
                  f'({est.position[0]:.1f}, {est.position[1]:.1f}) for up to '
                  f'{cfg.site_search_time:.0f} s')
        if self._land_requested:
            reason = f'{self._land_requested}; {reason}'
        self._set_mode(t, self.mode, reason)

    def _search_step(self, t: float, est: EstimatedState) -> bool:
        """Fly the next leg once the current one is flown; False when the spiral is done."""
        search = self.search
        traj = self.trajectory
        if traj is not None and traj.segments and traj.segments[0].phase == 'search' and \
                self.plan_clock < traj.t_end:
            return True
        if search.leg >= len(search.waypoints):
            return False
        x, y = search.waypoints[search.leg]
        search.leg += 1
        limits = replace(self.limits, speed_xy=min(self.limits.speed_xy,
                                                   self.config.cruise_speed))
        self.trajectory = plan_hold(t, self._start_state(est), (x, y, search.height), limits,
                                    phase='search')
        return True

    def _least_bad_site(self):
        """The tracker's least bad site, unless the latest frame shows it worse."""
        fallback = self.tracker.fallback
        if fallback is None:
            return None
        if self.last_frame is not None and self.last_frame.is_safe(
                fallback.position[:2], self.detector.config.fallback_required) is False:
            return None
        return fallback

    def _below_text(self, est: EstimatedState) -> str:
        """What the latest frame shows under the vehicle, for the last resort's reason."""
        frame = self.last_frame
        if frame is None:
            return ' (no camera frame)'
        cls = frame.observed_class(est.position[:2])
        return {CLASS_FREE: ' (free ground, too little of it)',
                CLASS_OBSTACLE: ' over an obstacle', CLASS_PERSON: ' over a person'}.get(
                    cls, ' (ground below not seen)')

    def _watch_site(self, t: float, est: EstimatedState) -> None:
        """During the landing: lock the site low down; move or hold if it is seen blocked."""
        if self.chosen_site is None or self.trajectory is None or not self._watch_site_enabled:
            return
        low = self._height(est.position[2]) < self.config.landing.approach_altitude_min * 0.5
        self.tracker.lock(low)
        frame = self.last_frame
        if self.mode != EMERGENCY_LANDING or frame is None or frame.t != t:
            return
        if frame.is_safe(self.chosen_site[:2], self._site_required) is not False:
            return
        blocked = self.chosen_site
        alternative = self.tracker.chosen
        if alternative is not None and np.hypot(*(alternative.position[:2] - blocked[:2])) > (
                self.config.landing_site.associate_radius) and frame.is_safe(
                    alternative.position[:2]) is not False:
            site = alternative.position
            self.events.append((t, f'site ({blocked[0]:.2f}, {blocked[1]:.2f}) blocked: '
                                f'moving to ({site[0]:.2f}, {site[1]:.2f})'))
            self._plan_landing(t, est, site[:2], watch=True)
            self._site_required = None
            return
        # Blocked and no alternative yet: stop the descent and hold for a new site.
        self.events.append((t, 'chosen site blocked: holding for a new site'))
        self._brake(t, est)
        self.chosen_site = None
        self.phase = 'hold'
        self._await_site_since = t
        self._set_mode(t, RECONFIGURED, 'chosen site blocked: selecting a new site')

    def _check_touchdown(self, t: float, est: EstimatedState, reason: str) -> None:
        if self.trajectory is None:
            return
        z_sp = self.trajectory.sample(self.plan_clock)[0][2]
        if self.touchdown.update(t, est.position[2], est.velocity[2], z_sp):
            self._touch_position = est.position.copy()
            self.phase = 'ground'
            self._set_mode(t, LANDED, f'{reason}, motors stopped')

    def _failsafe(self, t: float, problem: str) -> Setpoint:
        """Enter FAILSAFE (once) and descend vertically from the last good estimate."""
        if self.mode != FAILSAFE and self.mode != LANDED:
            last = self._last_good
            self._set_mode(t, FAILSAFE, f'{problem}: descending in place')
            self.yaw_enabled = self.yaw_enabled and self.decision.yaw_enabled
            if last is not None:
                self._hold_yaw(last)
                self._last_cmd = None  # plan from the last estimate
                self._plan_landing(t, last, None, approach_min=0.0,
                                   descent_rate=self.config.failsafe_descent_rate)
                self.phase = 'landing'
        elif self.mode == FAILSAFE and problem not in self.mode_reason:
            self.events.append((t, f'failsafe: also {problem}'))
        self._failsafe_clock(t)
        return self._setpoint(t + self.config.ts, self._last_good)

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
