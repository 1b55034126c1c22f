"""The chain's start-up outputs (trim): what every stage assumes before its input exists.

On the first step k0 of an episode each pipelined stage publishes, besides its output for
k0 + 1, a trim output stamped k0 so that the stage below it can compute k0
(docs/architecture.md, "Lockstep pipelining"): the position loop gets "hold where you
are", the attitude loop "level at hover thrust", the rate loop "zero rates at hover
thrust". Written once here for the nodes and the headless loop (core/closed_loop.py).
"""

from __future__ import annotations

import numpy as np

from quadftc_ros.core.airframe import Airframe
from quadftc_ros.core.types import AttitudeSetpoint, EstimatedState, RateSetpoint, Setpoint

__all__ = ['hold_setpoint', 'trim_attitude_setpoint', 'trim_rate_setpoint']


def hold_setpoint(t: float, est: EstimatedState) -> Setpoint:
    """Hold the estimated position [m, map] and heading [rad] at sim time t [s]."""
    return Setpoint(t=t, position=np.array(est.position, dtype=float),
                    yaw=float(est.euler[2]))


def trim_attitude_setpoint(t: float, est: EstimatedState, nominal: Airframe
                           ) -> AttitudeSetpoint:
    """Level at the estimated heading, thrust = nominal weight [N], at t [s]."""
    return AttitudeSetpoint(t=t, euler=np.array([0.0, 0.0, est.euler[2]]),
                            thrust=nominal.weight)


def trim_rate_setpoint(t: float, nominal: Airframe) -> RateSetpoint:
    """Zero body rates [rad/s], thrust = nominal weight [N], at t [s]."""
    return RateSetpoint(t=t, body_rates=np.zeros(3), thrust=nominal.weight)
