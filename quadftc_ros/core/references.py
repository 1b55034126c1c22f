"""Setpoint references the benches fly headless instead of the supervisor's mission.

``HeadlessScenario.reference`` names one of REFERENCES; its builder takes the case and
returns the setpoint function ``t [s] -> Setpoint`` that core/closed_loop.ClosedLoop
calls each step. None of them is a graph feature (no node publishes them), so a case that
flies one is headless only (``quadftc run --from-campaign`` refuses it):

- ``hover``: hold the initial position [m, map] at yaw 0 (bench/fdi_campaign.py);
- ``manoeuvre``: the paper's kind of moving setpoint, a circle with a heading rate
  (core/fdi_calibration.manoeuvre_setpoint);
- ``aggressive``: the manoeuvre plus seeded 2 m setpoint steps every 4 s, seeded by the
  case's seed (the FDI bench's fault-free flights);
- ``waypoints``: minimum-jerk segments through the position controller's ``waypoints``
  (``waypoint_segment_s``, ``yaw_rate`` from config/position_controller.yaml and the
  case's overrides), from t = 0 and the initial yaw (the node, with
  ``setpoint_source: waypoints``, starts at its first estimate's yaw instead);
- ``descent``: ``waypoints`` until the first fault, then hold x, y and the heading there
  and descend at 0.5 m/s to the ground (what the supervisor does on a large loss;
  bench/control_scenarios.py);
- ``hop``: hold the initial position, with a minimum-jerk hop of 16 mm in x and -16 mm in
  y in 0.26 s at t = 3 s (+-1.4 m/s^2 within a quarter of a second: a jerky plan switch
  that excites the rate loop's lightly damped rotor-lag mode).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from quadftc_ros.core.position_control import WaypointReference
from quadftc_ros.core.types import Setpoint

__all__ = ['REFERENCES', 'HOP_START_S', 'DESCENT_RATE_MPS', 'waypoint_reference',
           'descent_after', 'short_hop']

#: When the ``hop`` reference moves [s].
HOP_START_S = 3.0
#: Sink rate of the ``descent`` reference after the fault [m/s].
DESCENT_RATE_MPS = 0.5


def waypoint_reference(values: dict[str, Any], yaw0: float = 0.0) -> WaypointReference:
    """The position controller's waypoint run from its parameter values (t0 = 0)."""
    return WaypointReference(np.reshape(np.asarray(values['waypoints'], dtype=float), (-1, 3)),
                             segment_s=float(values['waypoint_segment_s']),
                             yaw_rate=float(values['yaw_rate']), yaw0=float(yaw0))


def descent_after(reference: Callable[[float], Setpoint], t_stop: float,
                  rate: float = DESCENT_RATE_MPS) -> Callable[[float], Setpoint]:
    """``reference`` until ``t_stop`` [s]; then hold x, y, yaw and descend at ``rate`` [m/s].

    The setpoint stops at z = 0 [m, map] (the ground of the flat worlds).
    """
    at_stop = reference(t_stop)

    def setpoint(t: float) -> Setpoint:
        if t < t_stop:
            return reference(t)
        z = max(0.0, at_stop.position[2] - rate * (t - t_stop))
        moving = z > 0.0
        return Setpoint(t=t, position=np.array([*at_stop.position[:2], z]),
                        velocity=np.array([0.0, 0.0, -rate if moving else 0.0]),
                        yaw=at_stop.yaw)
    return setpoint


def short_hop(start: tuple[float, float, float] = (0.0, 0.0, 2.0), distance_m: float = 0.016,
              duration_s: float = 0.26, t_start: float = HOP_START_S
              ) -> Callable[[float], Setpoint]:
    """Hold ``start`` [m, map]; a minimum-jerk hop of ``distance_m`` in x and -y at t_start.

    With its velocity and acceleration feed-forward (exact derivatives), yaw 0.
    """
    origin = np.asarray(start, dtype=float)
    along = np.array([1.0, -1.0, 0.0])

    def setpoint(t: float) -> Setpoint:
        s = min(max((t - t_start) / duration_s, 0.0), 1.0)
        moving = 0.0 < s < 1.0
        pos = distance_m * (10 * s**3 - 15 * s**4 + 6 * s**5)
        vel = distance_m * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration_s if moving else 0.0
        acc = distance_m * (60 * s - 180 * s**2 + 120 * s**3) / duration_s**2 if moving \
            else 0.0
        return Setpoint(t=t, position=origin + pos * along, velocity=vel * along,
                        acceleration=acc * along, yaw=0.0)
    return setpoint


def _hover(case: Any) -> Callable[[float], Setpoint]:
    from quadftc_ros.core.fdi_calibration import hover_setpoint

    return hover_setpoint(case.initial_position)


def _manoeuvre(case: Any) -> Callable[[float], Setpoint]:
    from quadftc_ros.core.fdi_calibration import manoeuvre_setpoint

    return manoeuvre_setpoint


def _aggressive(case: Any) -> Callable[[float], Setpoint]:
    from quadftc_ros.core.fdi_calibration import aggressive_setpoint

    return aggressive_setpoint(case.seed)


def _waypoints(case: Any) -> Callable[[float], Setpoint]:
    return waypoint_reference(case.node_values('position_controller'), case.initial_yaw)


def _descent(case: Any) -> Callable[[float], Setpoint]:
    reference = _waypoints(case)
    if not case.faults:
        return reference
    return descent_after(reference, min(case.faults)[0])


def _hop(case: Any) -> Callable[[float], Setpoint]:
    return short_hop(tuple(case.initial_position))


#: reference name -> builder(case) of its setpoint function (module docstring).
REFERENCES: dict[str, Callable[[Any], Callable[[float], Setpoint]]] = {
    'hover': _hover, 'manoeuvre': _manoeuvre, 'aggressive': _aggressive,
    'waypoints': _waypoints, 'descent': _descent, 'hop': _hop,
}
