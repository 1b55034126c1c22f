"""The supervisor node's parameter table (config/supervisor.yaml mirrors these defaults).

Every entry but the shell's (``SHELL_KEYS``) maps one to one onto
core/supervisor_config.SupervisorConfig.from_dict (docs/aela.md);
no rclpy here, so the table is importable by tests and tools.

Size: a parameter table, one entry per supervisor parameter, no node logic.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from quadftc_ros.core.airframe import Airframe, load_airframe
from quadftc_ros.core.live_limits import check_table
from quadftc_ros.core.params import ParamSpec
from quadftc_ros.core.supervisor import SupervisorConfig

__all__ = ['SUPERVISOR_PARAMETERS', 'STARTUP_ONLY', 'SHELL_KEYS', 'core_values',
           'check_supervisor_parameters']

S = ParamSpec
SUPERVISOR_PARAMETERS = (
    S('airframe_file', '', "airframe YAML ('' = the package's); nominal section used"),
    S('ts', 0.01, 'estimator step [s]; setpoint(k+1) is computed from odom(k)', 1e-4, 1.0),
    S('lockstep', True, 'wait for fdi_status(k) before computing step k (else on arrival)'),
    S('input_timeout', 0.5, 'wall time before computing with a stale fdi_status [s]',
      0.01, 60.0),
    S('marker_period', 0.2, 'period of /aela/markers [sim s]', 0.01, 60.0),
    # Decision table.
    S('minor_loss', 0.10, 'below this loss: continue the mission [-]', 0.0, 1.0),
    S('minor_loss_margin', 0.02, 'a fault is minor only below minor_loss minus this (FDI '
      'magnitude uncertainty; when in doubt, land) [-]', 0.0, 1.0),
    S('major_loss', 0.50, 'above this loss: land at once, yaw given up [-]', 0.0, 1.0),
    S('max_faulty_motors', 1, 'more faulty motors than this: land at once, yaw given up',
      1, 4),
    S('settle_rate', 0.35, 'roll/pitch rates below this count as recovered [rad/s]',
      1e-3, 10.0),
    S('settle_speed', 0.5, 'horizontal speed below this counts as braked [m/s]', 0.01, 20.0),
    S('settle_time_min', 0.5, 'FAULT_DETECTED lasts at least [s]', 0.0, 60.0),
    S('settle_time_max', 4.0, 'FAULT_DETECTED lasts at most [s]', 0.0, 120.0),
    S('low_altitude', 1.5, 'below this height a faulty vehicle lands in place [m]',
      0.0, 100.0),
    S('immediate_radius', 4.0, 'a land-at-once uses a known site within this [m]', 0.0, 1e3),
    S('site_wait', 4.0, 'hover this long for a landing site, then search for one [s]',
      0.01, 600.0),
    S('site_search_time', 60.0, 'then search this long at most (expanding square), then the '
      'least bad site, then land in place as the last resort [s] (0 = no search)',
      0.0, 600.0),
    S('site_search_radius', 20.0, 'the search stays within this of where it began, per axis '
      '[m]', 1.0, 500.0),
    S('site_search_spacing', 6.0, "distance between the search's legs [m] (below the "
      "camera's ground footprint, so that the views overlap)", 0.5, 100.0),
    S('health_timeout', 0.2, 'odom or a controller output missing this long -> FAILSAFE '
      '[s sim]', 0.01, 10.0),
    S('health_wall_timeout', 0.2, '... and silent this long in wall time [s] (0 = sim time '
      'only): a node lagging behind a busy machine still sends', 0.0, 60.0),
    S('on_foreign_publisher', 'failsafe', "a publisher breaking a single-writer topic's "
      "rule: 'failsafe' (descend in place) or 'report' (noted in the mode's reason)",
      choices=('failsafe', 'report')),
    S('failsafe_descent_rate', 0.5, 'vertical speed of the failsafe descent [m/s]', 0.05, 5.0),
    S('plan_slow_error', 0.5, 'the plan slows down once the vehicle is this far behind it '
      '(horizontal) [m]', 0.01, 100.0),
    S('plan_stop_error', 1.5, '... and waits for it at this distance [m]', 0.02, 100.0),
    S('plan_wait_max', 60.0, 'plan time lost waiting at most, per plan [s]', 0.0, 3600.0),
    S('plan_rate_time', 0.5, "the plan clock's rate changes by 1 in at least this [s]",
      0.01, 60.0),
    # Mission.
    S('world', 'open_field', 'world name or path (config/worlds): its ground height is used'),
    S('use_fdi', True, 'respond to /fdi/status (false: fly the mission whatever happens)'),
    S('mission.waypoints', [0.0, 0.0, 6.0, 20.0, 0.0, 6.0, 20.0, 20.0, 6.0], 'mission: flat '
      'x, y, z triples [m, map]; take-off to the first height'),
    S('mission.cruise_speed_mps', 2.0, 'mission leg speed [m/s] (capped by the limits)',
      0.1, 30.0),
    S('mission.heading_rate_radps', 0.0, 'constant heading rate during the mission [rad/s]',
      -3.0, 3.0),
    S('mission.yaw', 0.0, 'heading at the mission start [rad]', -3.1416, 3.1416),
    S('mission.end', 'hold', 'after the last waypoint', choices=('hold', 'land')),
    S('mission.on_fault', 'land', 'a 10-50 % fault: land at the best site, or continue',
      choices=('land', 'continue')),
    S('takeoff_height', 0.2, 'lower than this above the resting height: on the ground [m]',
      0.0, 10.0),
    S('ground_z', 0.0, 'ground height [m, map]', -1e3, 1e4),
    S('rest_height', 0.0, 'base_link height above the ground when landed [m]', 0.0, 5.0),
    # Nominal limits (reduced after a fault from the thrust margin).
    S('speed_xy', 3.0, 'nominal horizontal speed limit [m/s]', 0.1, 30.0),
    S('climb_rate', 1.5, 'nominal climb rate limit [m/s]', 0.1, 10.0),
    S('descent_rate', 1.5, 'nominal descent rate limit [m/s]', 0.1, 10.0),
    S('accel_xy', 2.0, 'nominal horizontal acceleration limit [m/s^2]', 0.1, 20.0),
    S('accel_up', 2.0, 'nominal upward acceleration limit [m/s^2]', 0.1, 20.0),
    S('accel_down', 2.0, 'nominal downward acceleration limit [m/s^2]', 0.1, 9.0),
    S('tilt_max_deg', 30.0, 'nominal tilt limit of the plans [deg]', 1.0, 60.0),
    S('attitude_reserve', 0.1, 'thrust kept for attitude control [-, of the weight]',
      0.0, 1.0),
    S('accel_tilt_fraction', 0.6, 'share of g tan(tilt) usable for acceleration [-]',
      0.05, 1.0),
    S('stop_distance', 3.0, 'speed limit: stop within this horizontally [m]', 0.1, 100.0),
    S('stop_height', 2.0, 'descent rate limit: stop within this [m]', 0.1, 100.0),
    # Landing manoeuvre and touchdown.
    S('approach_altitude_min', 4.0, 'transit height above the ground at least [m]',
      0.0, 100.0),
    S('flare_height', 1.0, 'final constant-rate descent starts at this height [m]',
      0.05, 20.0),
    S('final_descent_rate', 0.3, 'touchdown speed aimed at [m/s]', 0.05, 2.0),
    S('sink_depth', 0.3, 'the final setpoint may go this far below the ground [m]', 0.0, 2.0),
    S('touchdown_max_height', 0.4, 'touchdown only below this height [m]', 0.01, 5.0),
    S('touchdown_speed', 0.12, '|vertical speed| below this counts as stopped [m/s]',
      0.01, 2.0),
    S('touchdown_lag', 0.1, 'estimate above the descending setpoint by at least [m]',
      0.01, 2.0),
    S('touchdown_confirm_time', 0.2, 'touchdown conditions held this long [s]', 0.0, 5.0),
    # Landing-site detection.
    S('vehicle_radius', 0.0, "footprint radius [m]; 0 = the airframe's body_radius",
      0.0, 10.0),
    S('site_margin', 0.5, 'extra clearance to obstacles and unseen ground [m]', 0.0, 20.0),
    S('person_margin', 2.0, 'extra clearance to people [m]', 0.0, 50.0),
    S('free_band', [110, 195], 'grey levels of free ground [lo, hi)', 0, 256, length=2),
    S('person_band', [195, 256], 'grey levels of people [lo, hi); the rest is obstacle',
      0, 256, length=2),
    S('median_size', 3, 'median filter against pixel noise [px] (1 = off)', 1, 15),
    S('site_min_hits', 2, 'frames that must see a site before it is chosen', 1, 100),
    S('site_switch_margin', 1.0, 'a new site must be better by this [m]', 0.0, 100.0),
    S('site_associate_radius', 1.0, 'same site across frames within this [m]', 0.01, 20.0),
    S('site_min_altitude', 1.0, 'no site detection below this height [m]', 0.1, 100.0),
    S('site_fallback_margin', 0.15, 'a least bad site needs vehicle_radius + this of free '
      'ground around it [m]', 0.0, 10.0),
)

#: Changing these needs a restart of the node.
#: Fixed for the node's life: the wiring and the step clock (use_fdi decides whether each
#: step waits for /fdi/status, read by the input sync as well as the core).
STARTUP_ONLY = ('airframe_file', 'ts', 'lockstep', 'world', 'use_fdi')


#: The node's own keys (its wiring, clock, world and markers; the base node's odom_topic):
#: every other key of its table is the core's (SupervisorConfig.KEYS), which knows none of
#: these.
SHELL_KEYS = ('use_sim_time', 'airframe_file', 'lockstep', 'input_timeout', 'marker_period',
              'world', 'use_fdi', 'odom_topic')


def core_values(values: Mapping[str, Any]) -> dict[str, Any]:
    """The node's parameter table without its shell keys: what SupervisorConfig.from_dict reads.

    Any other key goes on to the core, which refuses one it does not know (a typo).
    """
    return {k: v for k, v in values.items() if k not in SHELL_KEYS}


def check_supervisor_parameters(values: Mapping[str, Any], nominal: Airframe | None = None
                                ) -> SupervisorConfig:
    """The supervisor's whole-table rule: its table through SupervisorConfig.from_dict.

    What the node checks at start-up and on each change (waypoints in triples, band and
    threshold orders, ..., and every waypoint inside the world's extent and below the
    altitude ceiling: core/live_limits.py), for the runner to apply to a scenario's values
    before launch.

    Args:
        values: the complete table {name: value}; names outside SUPERVISOR_PARAMETERS (the
            node's shell keys, e.g. odom_topic) are left out, as the node leaves them out.
        nominal: the nominal airframe; default: the one ``airframe_file`` names.

    Raises:
        ValueError: the reason.

    """
    names = {spec.name for spec in SUPERVISOR_PARAMETERS}
    core = {k: v for k, v in values.items() if k in names}
    try:
        airframe = nominal or load_airframe(values.get('airframe_file') or None, 'nominal')
    except (OSError, KeyError) as error:
        raise ValueError(str(error)) from error
    config = SupervisorConfig.from_dict(core_values(core), airframe)
    reason = check_table('supervisor', {**{s.name: s.default for s in SUPERVISOR_PARAMETERS},
                                        **core})
    if reason is not None:
        raise ValueError(reason)
    return config
