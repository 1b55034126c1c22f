"""Motor model: speed-command saturation and the first-order lag of Eq 5, solved exactly.

Eq 5: Omega_i = K w0 / (s + w0) * u_ic. For a command held constant over an interval (the
controller's zero-order hold over one output period Ts) the lag has the closed form

    Omega(t) = c + (Omega(0) - c) exp(-w0 t),   c = K u_ic,

so the simulator evaluates it at the RK4 stage times instead of integrating it.

Saturation: the paper says "lag, then saturation" without limits. The limit is applied to
the lag's target c (clamped to [Omega_min, Omega_max]): that is what an ESC does (its
throttle is bounded), and a convex combination of an in-range speed and an in-range target
stays in range, so the speed itself never leaves [Omega_min, Omega_max]. Saturating the
lag's output instead would let an unbounded internal state wind up above Omega_max.
Choices (config/airframe.yaml): w0 = 30 rad/s (33 ms, a 650 kV motor on an 11-inch prop),
K = 1 (the command is a speed), Omega_max = 4500 rpm (2.1 x hover thrust, so a rotor with a
loss above ~52 % can no longer produce hover thrust, the paper's saturation claim).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ['motor_targets', 'lag_response', 'stage_decay_factors']


def motor_targets(commands: Sequence[float], gain: float, speed_min: float,
                  speed_max: float) -> list[float]:
    """Steady-state speeds c_i = clamp(K u_ic, Omega_min, Omega_max) [rad/s].

    Args:
        commands: u_ic [rad/s]; must be finite (checked by the caller).
        gain: K [-].
        speed_min: Omega_min [rad/s].
        speed_max: Omega_max [rad/s].

    """
    return [min(speed_max, max(speed_min, gain * float(u))) for u in commands]


def lag_response(initial: float, target: float, elapsed: float, bandwidth: float) -> float:
    """Exact first-order lag: Omega(t) = c + (Omega0 - c) exp(-w0 t) [rad/s].

    ``initial`` and ``target`` may also be numpy arrays (all rotors at once, element-wise).

    Args:
        initial: Omega0 [rad/s].
        target: c [rad/s].
        elapsed: t >= 0 [s].
        bandwidth: w0 [rad/s].

    """
    if elapsed < 0.0:
        raise ValueError(f'elapsed time must be >= 0, got {elapsed}')
    return target + (initial - target) * math.exp(-bandwidth * elapsed)


def lag_mean_square(target, gap, elapsed: float, bandwidth: float):
    """Exact mean of Omega(s)^2 over s in [0, elapsed] for Omega(s) = c + g exp(-w0 s).

    The mean rotor thrust over a step is b times this (Eq 6 through the lag of Eq 5):
    c^2 + 2 c g m1 + g^2 m2, with m1, m2 the means of exp(-w0 s) and exp(-2 w0 s).
    Element-wise for arrays (all rotors at once).

    Args:
        target: c, the speed the lag runs towards [rad/s].
        gap: g = Omega(0) - c [rad/s].
        elapsed: the interval, > 0 [s].
        bandwidth: w0 [rad/s].

    Returns:
        the mean of Omega^2 [rad^2/s^2].

    """
    if not elapsed > 0.0:
        raise ValueError(f'elapsed time must be > 0, got {elapsed}')
    a = bandwidth * elapsed
    alpha = math.exp(-a)
    m1 = (1.0 - alpha) / a
    m2 = (1.0 - alpha * alpha) / (2.0 * a)
    return target * target + 2.0 * target * gap * m1 + gap * gap * m2


def stage_decay_factors(bandwidth: float, substep: float, substeps: int) -> list[float]:
    """exp(-w0 m h/2) for m = 0 .. 2 N: the lag's decay at every RK4 stage time of a period.

    Index 2 j is the start of substep j, 2 j + 1 its midpoint, 2 j + 2 its end.
    """
    return [math.exp(-bandwidth * 0.5 * substep * m) for m in range(2 * substeps + 1)]
