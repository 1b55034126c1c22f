"""builtin_interfaces/Time <-> sim time [s], exact in integer nanoseconds."""

from __future__ import annotations

from builtin_interfaces.msg import Time

__all__ = ['NANOSECONDS_PER_SECOND', 'time_to_msg', 'time_from_msg',
           'nanoseconds_from_msg', 'step_from_msg']


NANOSECONDS_PER_SECOND = 1_000_000_000


def time_to_msg(t: float) -> Time:
    """Sim time [s] -> builtin_interfaces/Time, rounded to the nearest nanosecond."""
    total_ns = int(round(t * NANOSECONDS_PER_SECOND))
    return Time(sec=total_ns // NANOSECONDS_PER_SECOND,
                nanosec=total_ns % NANOSECONDS_PER_SECOND)


def time_from_msg(stamp: Time) -> float:
    """builtin_interfaces/Time -> sim time [s]."""
    return stamp.sec + stamp.nanosec * 1e-9


def nanoseconds_from_msg(stamp: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return stamp.sec * NANOSECONDS_PER_SECOND + stamp.nanosec


def step_from_msg(stamp: Time, period: float) -> int:
    """Header stamp -> lockstep step index, computed in integer nanoseconds (exact)."""
    period_ns = int(round(period * NANOSECONDS_PER_SECOND))
    total_ns = nanoseconds_from_msg(stamp)
    return (total_ns + period_ns // 2) // period_ns
