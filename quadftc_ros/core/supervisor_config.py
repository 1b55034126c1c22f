"""AELA supervisor configuration: SupervisorConfig and its reading from a flat parameter table.

The core's parameters only: the node's plumbing (``use_sim_time``, ``lockstep``, ``world``,
``marker_period``, ...) is stripped by the node (nodes/supervisor_params.py
``core_values``) before it gets here, and an unknown name is an error.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np

from quadftc_ros.core.airframe import Airframe
from quadftc_ros.core.landing_site import LandingSiteConfig
from quadftc_ros.core.trajectory import LandingPlanConfig, LimitsConfig, TouchdownConfig

__all__ = ['SupervisorConfig']

#: Flat names read straight into a SupervisorConfig field of the same name.
_TOP = frozenset({
    'ts', 'minor_loss', 'minor_loss_margin', 'major_loss', 'continue_on_moderate_fault',
    'max_faulty_motors', 'settle_rate', 'settle_speed', 'settle_time_min', 'settle_time_max',
    'low_altitude', 'immediate_radius', 'site_wait', 'site_search_time', 'site_search_radius',
    'site_search_spacing', 'health_timeout', 'health_wall_timeout', 'on_foreign_publisher',
    'failsafe_descent_rate', 'plan_slow_error', 'plan_stop_error', 'plan_wait_max',
    'plan_rate_time', 'mission_yaw', 'mission_end', 'cruise_speed', 'heading_rate',
    'takeoff_height', 'ground_z', 'rest_height'})
#: Nominal flight limits (LimitsConfig.nominal) and the limits' own settings (LimitsConfig).
_LIMIT_KEYS = frozenset({'speed_xy', 'climb_rate', 'descent_rate', 'accel_xy', 'accel_up',
                         'accel_down'})
_LIMITS_CFG = frozenset({'attitude_reserve', 'accel_tilt_fraction', 'stop_distance',
                         'stop_height'})
#: The landing manoeuvre (LandingPlanConfig).
_LANDING_KEYS = frozenset({'approach_altitude_min', 'flare_height', 'final_descent_rate',
                           'sink_depth'})
#: Flat name -> TouchdownConfig field.
_TOUCHDOWN_KEYS = {'touchdown_max_height': 'max_height', 'touchdown_speed': 'speed_threshold',
                   'touchdown_lag': 'lag_threshold', 'touchdown_confirm_time': 'confirm_time'}
#: Flat name -> LandingSiteConfig field.
_SITE_KEYS = {'vehicle_radius': 'vehicle_radius', 'site_margin': 'margin',
              'person_margin': 'person_margin', 'free_band': 'free_band',
              'person_band': 'person_band', 'median_size': 'median_size',
              'site_min_hits': 'min_hits', 'site_switch_margin': 'switch_margin',
              'site_associate_radius': 'associate_radius', 'site_min_altitude': 'min_altitude',
              'site_fallback_margin': 'fallback_margin'}
#: The scenario runner's mission keys (config/scenarios/*.yaml `mission:`) -> fields.
_MISSION_KEYS = {'mission.waypoints': 'waypoints', 'mission.cruise_speed_mps': 'cruise_speed',
                 'mission.heading_rate_radps': 'heading_rate', 'mission.yaw': 'mission_yaw',
                 'mission.end': 'mission_end', 'mission.on_fault': 'on_fault'}


def _flat(raw: Mapping[str, Any]) -> dict[str, Any]:
    """A YAML ``mission:`` block (nested mapping) -> dotted ROS names; a copy."""
    flat: dict[str, Any] = {}
    for key, value in raw.items():
        if isinstance(value, Mapping):
            flat.update({f'{key}.{k}': v for k, v in value.items()})
        else:
            flat[key] = value
    return flat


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
    waypoints: tuple[tuple[float, float, float], ...] = (
        (0.0, 0.0, 6.0), (20.0, 0.0, 6.0), (20.0, 20.0, 6.0))  # = the node default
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

    #: The scenario runner's mission keys (config/scenarios/*.yaml `mission:`) -> fields.
    MISSION_KEYS: ClassVar[dict[str, str]] = _MISSION_KEYS
    #: Every flat name ``from_dict`` reads (the dotted mission names and their field names).
    KEYS: ClassVar[frozenset[str]] = (
        _TOP | _LIMIT_KEYS | _LIMITS_CFG | _LANDING_KEYS | set(_TOUCHDOWN_KEYS)
        | set(_SITE_KEYS) | set(_MISSION_KEYS) | {'waypoints', 'tilt_max_deg', 'on_fault'})

    @classmethod
    def own(cls, values: Mapping[str, Any]) -> dict[str, Any]:
        """The entries of ``values`` that are this config's (``KEYS``), flat.

        For a table that also holds other components' keys (a node's whole parameter
        file, a scenario's supervisor section): those are left to their owners, whose
        declarations check their names.
        """
        return {k: v for k, v in _flat(values).items() if k in cls.KEYS}

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], airframe: Airframe | None = None
                  ) -> SupervisorConfig:
        """From the flat ``ros__parameters`` of the supervisor's core (docs/aela.md).

        Only the core's own names (``KEYS``): the node's shell keys (``use_sim_time``,
        ``lockstep``, ``world``, ...) are the shell's to strip (nodes/supervisor_params.py
        ``core_values``; a table holding other components' keys too: ``own``). A
        ``mission:`` block may be nested or dotted. ``vehicle_radius`` <= 0 takes the
        airframe's body_radius.

        Raises:
            ValueError: an unknown key (a typo in a YAML must not silently fall back to a
                default), a malformed value or an inconsistent configuration.

        """
        raw = _flat(raw)
        unknown = sorted(set(raw) - cls.KEYS)
        if unknown:
            raise ValueError(f'unknown supervisor parameters: {unknown}')
        for key, name in cls.MISSION_KEYS.items():
            if key in raw:
                raw[name] = raw.pop(key)
        if 'on_fault' in raw:
            on_fault = raw.pop('on_fault')
            if on_fault not in ('land', 'continue'):
                raise ValueError(f"mission.on_fault must be 'land' or 'continue', got "
                                 f'{on_fault!r}')
            raw['continue_on_moderate_fault'] = on_fault == 'continue'
        base = cls()
        kwargs = {k: raw[k] for k in _TOP if k in raw}
        for key in ('max_faulty_motors',):
            if key in kwargs:
                kwargs[key] = int(kwargs[key])
        if 'waypoints' in raw:
            flat = [float(v) for v in raw['waypoints']]
            if not flat or len(flat) % 3:
                raise ValueError('waypoints must be a flat list of x, y, z triples')
            kwargs['waypoints'] = tuple(tuple(flat[i:i + 3]) for i in range(0, len(flat), 3))
        nominal = base.limits.nominal
        nominal = replace(nominal, **{k: float(raw[k]) for k in _LIMIT_KEYS if k in raw})
        if 'tilt_max_deg' in raw:
            nominal = replace(nominal, tilt=math.radians(float(raw['tilt_max_deg'])))
        kwargs['limits'] = replace(base.limits, nominal=nominal,
                                   **{k: float(raw[k]) for k in _LIMITS_CFG if k in raw})
        kwargs['landing'] = replace(base.landing, **{k: float(raw[k]) for k in _LANDING_KEYS
                                                     if k in raw})
        kwargs['touchdown'] = replace(base.touchdown, **{
            v: float(raw[k]) for k, v in _TOUCHDOWN_KEYS.items() if k in raw})
        site = {}
        for key, name in _SITE_KEYS.items():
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
