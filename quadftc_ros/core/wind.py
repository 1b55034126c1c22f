"""Wind at the vehicle: mean wind, Dryden turbulence (MIL-HDBK-1797 low altitude), 1-cosine gusts.

Frames and conventions (docs/simulator.md, "Wind"):

* The wind velocity is the velocity of the air [m/s, map ENU]; the vehicle's air velocity is
  v - w_wind.
* ``direction_deg`` is where the wind blows *from*, clockwise from north (map +y), the
  meteorological convention: 0 = from the north (the air moves towards -y), 90 = from the
  east (towards -x). The downwind unit vector is d = -(sin a, cos a, 0).
* Turbulence components u (along d, downwind), v (horizontal, 90 deg to the left of d:
  z x d) and w (map +z, up); with no mean wind the axes follow ``direction_deg`` all the same.

Dryden continuous turbulence, MIL-HDBK-1797 (1997) low-altitude form (h < 1000 ft), in feet
as the handbook writes it, h clamped to [10, 1000] ft:

    sigma_w = 0.1 W20,  sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4
    L_u = 2 L_v = h / (0.177 + 0.000823 h)^1.2,  2 L_w = h
    W20 (wind speed at 20 ft): light 15 kt, moderate 30 kt, severe 45 kt

    H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + L_u s / V)
    H_v(s) = sigma_v sqrt(2 L_v / (pi V)) (1 + 2 sqrt(3) L_v s / V) / (1 + 2 L_v s / V)^2
    H_w(s) likewise with sigma_w, L_w
    H_p(s) = sigma_w sqrt(0.8 / V) (pi / (4 b))^(1/6) / (L_w^(1/3) (1 + 4 b s / (pi V)))
    H_q(s) = (s / V) / (1 + 4 b s / (pi V)) H_w(s)

each driven by independent white noise of intensity pi (so that the outputs' variances are
sigma^2 exactly: the handbook's normalisation). V is the speed at which the frozen
turbulence field passes the vehicle: the mean wind speed, at least ``speed_min`` (a
hovering vehicle in calm air would otherwise see a frozen field). b is the rotor span (2 l).
p_g and q_g are used as the gradients of the vertical gust across the rotor disc plane
[1/s, map]: q_g along the downwind axis, p_g across it (the handbook's gust angular rates are
exactly these gradients, defined for a wing of span b), so the four rotors see different
vertical winds and the turbulence puts a roll and pitch torque on the vehicle (through the
rotor inflow model of core/dynamics.py).

Discretisation: the shaping filters are one linear state-space system (7 states) driven by
4 white noise sources, discretised exactly at the simulator's output step Ts (zero-order
hold of nothing: the exact covariance of the integrated white noise, Van Loan 1978), and the
wind is held over the step (the simulator's physics substeps see the wind of the step's
start). The state starts in its stationary distribution (no warm-up). The filter matrices
depend on the altitude through the scale lengths; they are cached per whole foot of the
clamped altitude, and the state carries over when the altitude bin changes.

Discrete gusts, the "1-cosine" shape: from t0 over a duration D,
u_g(t) = (A / 2) (1 - cos(2 pi (t - t0) / D)) along the gust's downwind direction, 0
outside [t0, t0 + D]: a gust that rises to A at t0 + D/2 and falls back.

Every random draw comes from the ``np.random.Generator`` given to :class:`WindField`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm, solve_continuous_lyapunov

__all__ = ['INTENSITIES', 'W20_KNOTS', 'KNOT', 'FOOT', 'Gust', 'WindConfig', 'WindField',
           'low_altitude_scales', 'low_altitude_sigmas', 'downwind_unit', 'gust_velocity',
           'inflow_coefficient', 'S500_ROTOR_INFLOW']

#: [m/s] per knot and [m] per foot (exact definitions).
KNOT = 1852.0 / 3600.0
FOOT = 0.3048
#: Turbulence intensities by name: W20 [kt], the wind speed at 20 ft (MIL-HDBK-1797 3.7).
W20_KNOTS = {'none': 0.0, 'light': 15.0, 'moderate': 30.0, 'severe': 45.0}
INTENSITIES = tuple(W20_KNOTS)
#: The low-altitude model's validity range [ft] (the handbook's h < 1000 ft; 10 ft floor as
#: the usual implementations of the model clamp it: at h -> 0 the scale lengths vanish).
_H_MIN_FT, _H_MAX_FT = 10.0, 1000.0
#: Intensity of the white noise driving each filter: makes the outputs' variance sigma^2.
_NOISE_INTENSITY = math.pi


@dataclass(frozen=True)
class Gust:
    """One 1-cosine gust (times [s since reset], speeds [m/s], directions [deg from, map]).

    From ``t`` over ``duration``, peak ``amplitude`` at its middle, blowing from
    ``direction_deg`` clockwise from north.
    """

    t: float
    amplitude: float
    duration: float
    direction_deg: float

    def validate(self) -> None:
        """Raise ValueError with the reason on a gust that cannot be flown."""
        if not (math.isfinite(self.t) and self.t >= 0.0):
            raise ValueError(f'gust time must be finite and >= 0, got {self.t}')
        if not (math.isfinite(self.amplitude) and 0.0 <= self.amplitude <= 50.0):
            raise ValueError(f'gust amplitude must be in [0, 50] m/s, got {self.amplitude}')
        if not (math.isfinite(self.duration) and self.duration > 0.0):
            raise ValueError(f'gust duration must be > 0 s, got {self.duration}')
        if not math.isfinite(self.direction_deg):
            raise ValueError(f'gust direction must be finite, got {self.direction_deg}')


@dataclass(frozen=True)
class WindConfig:
    """The wind of an episode (all off by default: the simulator is then the still-air one).

    Attributes:
        speed: mean wind speed [m/s], >= 0.
        direction_deg: where the mean wind blows from [deg, clockwise from north, map].
        turbulence: 'none', 'light', 'moderate' or 'severe' (MIL-HDBK-1797 W20).
        speed_min: floor of the turbulence transport speed V [m/s], > 0.
        gusts: scheduled 1-cosine gusts.
        rotor_inflow: k_v, the first-order inflow coefficient of each rotor's thrust,
            T = b Omega^2 - k_v Omega v_axial [N/((rad/s)(m/s))], >= 0 (core/dynamics.py);
            0 keeps the paper's T = b Omega^2.

    """

    speed: float = 0.0
    direction_deg: float = 0.0
    turbulence: str = 'none'
    speed_min: float = 2.0
    gusts: tuple[Gust, ...] = field(default_factory=tuple)
    rotor_inflow: float = 0.0

    @property
    def active(self) -> bool:
        """True when the air matters at all (else the still-air model runs, to the bit)."""
        return (self.speed > 0.0 or self.turbulence != 'none' or bool(self.gusts)
                or self.rotor_inflow > 0.0)

    def validate(self) -> None:
        """Raise ValueError with the reason on an invalid configuration."""
        if not (math.isfinite(self.speed) and 0.0 <= self.speed <= 50.0):
            raise ValueError(f'wind speed must be in [0, 50] m/s, got {self.speed}')
        if not math.isfinite(self.direction_deg):
            raise ValueError(f'wind direction must be finite, got {self.direction_deg}')
        if self.turbulence not in W20_KNOTS:
            raise ValueError(f'turbulence must be one of {INTENSITIES}, got '
                             f'{self.turbulence!r}')
        if not (math.isfinite(self.speed_min) and self.speed_min > 0.0):
            raise ValueError(f'turbulence speed_min must be > 0 m/s, got {self.speed_min}')
        if not (math.isfinite(self.rotor_inflow) and 0.0 <= self.rotor_inflow <= 0.01):
            raise ValueError('rotor_inflow must be in [0, 0.01] N/((rad/s)(m/s)), got '
                             f'{self.rotor_inflow}')
        for gust in self.gusts:
            gust.validate()


def inflow_coefficient(hover_thrust: float, hover_speed: float, radius: float,
                       solidity: float, lift_slope: float, air_density: float = 1.225
                       ) -> float:
    """k_v of T = b Omega^2 - k_v Omega V_c [N/((rad/s)(m/s))], BEMT linearised at hover.

    Blade element theory with uniform inflow (Leishman, Principles of Helicopter
    Aerodynamics, 2nd ed. 2006, ch. 3): T = b Omega^2 - c Omega (V_c + v_i),
    c = rho A R sigma a / 4;
    momentum theory: T = 2 rho A (V_c + v_i) v_i. Linearising both at hover (V_c = 0,
    v_i = v_h = sqrt(T / (2 rho A))) and eliminating dv_i:
    dT/dV_c = -(c Omega / 2) / (1 + c Omega / (4 rho A v_h)), and k_v = -dT/dV_c / Omega.

    Args:
        hover_thrust: T per rotor at hover [N].
        hover_speed: Omega at hover [rad/s].
        radius: rotor radius R [m].
        solidity: sigma = N c / (pi R) [-].
        lift_slope: blade section lift slope a [1/rad].
        air_density: rho [kg/m^3].

    """
    area = math.pi * radius * radius
    v_h = math.sqrt(hover_thrust / (2.0 * air_density * area))
    c_omega = air_density * area * radius * solidity * lift_slope / 4.0 * hover_speed
    slope = 0.5 * c_omega / (1.0 + c_omega / (4.0 * air_density * area * v_h))
    return slope / hover_speed


#: k_v of the S500's 11-inch two-blade propeller at hover (3.924 N, 325.3 rad/s):
#: R = 0.1397 m, chord about 20 mm (sigma = 2 c / (pi R) = 0.091), a = 5.7 /rad (thin
#: airfoil with a 3D reduction), rho = 1.225: 5.3e-4 N/((rad/s)(m/s)), i.e. a rotor climbing
#: at 1 m/s through the air loses 4.4 % of its hover thrust. Blade geometry assumed, not
#: measured (docs/simulator.md).
S500_ROTOR_INFLOW = round(inflow_coefficient(3.924, 325.3, 0.1397, 2 * 0.020 / (math.pi * 0.1397),
                                             5.7), 6)


def _clamped_feet(altitude: float) -> float:
    return min(_H_MAX_FT, max(_H_MIN_FT, altitude / FOOT))


def low_altitude_scales(altitude: float) -> tuple[float, float, float]:
    """MIL-HDBK-1797 low-altitude scale lengths (L_u, L_v, L_w) [m] at ``altitude`` [m AGL].

    L_u = 2 L_v = h / (0.177 + 0.000823 h)^1.2, L_w = h / 2, h in ft clamped to [10, 1000].
    """
    h = _clamped_feet(altitude)
    lu = h / (0.177 + 0.000823 * h) ** 1.2
    return (lu * FOOT, 0.5 * lu * FOOT, 0.5 * h * FOOT)


def low_altitude_sigmas(altitude: float, intensity: str) -> tuple[float, float, float]:
    """MIL-HDBK-1797 low-altitude intensities (sigma_u, sigma_v, sigma_w) [m/s].

    sigma_w = 0.1 W20, sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4.
    """
    if intensity not in W20_KNOTS:
        raise ValueError(f'turbulence must be one of {INTENSITIES}, got {intensity!r}')
    h = _clamped_feet(altitude)
    sigma_w = 0.1 * W20_KNOTS[intensity] * KNOT
    sigma_uv = sigma_w / (0.177 + 0.000823 * h) ** 0.4
    return (sigma_uv, sigma_uv, sigma_w)


def downwind_unit(direction_deg: float) -> tuple[float, float]:
    """Unit vector the air moves along [map x, y] for wind blowing *from* ``direction_deg``."""
    a = math.radians(direction_deg)
    return (-math.sin(a), -math.cos(a))


def gust_velocity(gusts: Sequence[Gust], t: float) -> tuple[float, float]:
    """Sum of the 1-cosine gusts at episode time ``t`` [s] (horizontal, [m/s, map x, y])."""
    gx = gy = 0.0
    for gust in gusts:
        tau = t - gust.t
        if 0.0 <= tau <= gust.duration:
            speed = 0.5 * gust.amplitude * (1.0 - math.cos(2.0 * math.pi * tau / gust.duration))
            dx, dy = downwind_unit(gust.direction_deg)
            gx += speed * dx
            gy += speed * dy
    return gx, gy


def _shaping_system(lu: float, lv: float, lw: float, speed: float, span: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit-sigma Dryden filters as one system x' = A x + G n, y = C x.

    States: [u, v1, v2, w1, w2, z_q, p]; noise n = [n_u, n_v, n_w, n_p] (intensity pi);
    outputs y = [u, v, w, q_g, p_g] for sigma_u = sigma_v = sigma_w = 1 (q_g, p_g [1/s] per
    (m/s) of sigma_w).
    """
    a = np.zeros((7, 7))
    g = np.zeros((7, 4))
    c = np.zeros((5, 7))
    # u: K / (1 + T s), K = sqrt(2 L_u / (pi V)), T = L_u / V.
    t_u = lu / speed
    a[0, 0] = -1.0 / t_u
    g[0, 0] = 1.0
    c[0, 0] = math.sqrt(2.0 * lu / (math.pi * speed)) / t_u
    # v and w: K (1 + sqrt(3) tau s) / (1 + tau s)^2, tau = 2 L / V, controllable form.
    rows = {}
    for index, (first, length, noise) in enumerate(((1, lv, 1), (3, lw, 2))):
        tau = 2.0 * length / speed
        gain = math.sqrt(2.0 * length / (math.pi * speed))
        a[first, first + 1] = 1.0
        a[first + 1, first] = -1.0 / tau**2
        a[first + 1, first + 1] = -2.0 / tau
        g[first + 1, noise] = 1.0
        rows[index] = np.zeros(7)
        rows[index][first] = gain / tau**2
        rows[index][first + 1] = gain * math.sqrt(3.0) / tau
    c[1] = rows[0]
    c[2] = rows[1]
    # q_g = (s / V) / (1 + T_q s) w = (w - z) / (V T_q), z' = (w - z) / T_q, T_q = 4 b / (pi V).
    t_q = 4.0 * span / (math.pi * speed)
    a[5, :] += rows[1] / t_q
    a[5, 5] -= 1.0 / t_q
    c[3] = rows[1] / (speed * t_q)
    c[3, 5] -= 1.0 / (speed * t_q)
    # p_g: sqrt(0.8 / V) (pi / 4 b)^(1/6) / L_w^(1/3) / (1 + T_q s).
    a[6, 6] = -1.0 / t_q
    g[6, 3] = 1.0
    c[4, 6] = (math.sqrt(0.8 / speed) * (math.pi / (4.0 * span)) ** (1.0 / 6.0)
               / lw ** (1.0 / 3.0) / t_q)
    return a, g, c


def _discretise(a: np.ndarray, g: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation (Van Loan): x(k+1) = F x(k) + L n_k, n_k ~ N(0, I)."""
    n = a.shape[0]
    q = _NOISE_INTENSITY * g @ g.T
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n] = -a
    m[:n, n:] = q
    m[n:, n:] = a.T
    e = expm(m * ts)
    f = e[n:, n:].T
    qd = f @ e[:n, n:]
    qd = 0.5 * (qd + qd.T)
    # Cholesky of a PSD matrix that may be singular to rounding: eigen-decomposition.
    values, vectors = np.linalg.eigh(qd)
    return f, vectors * np.sqrt(np.clip(values, 0.0, None))


class WindField:
    """The wind an episode's vehicle meets, sampled once per output step.

    Attributes:
        config: the WindConfig.
        wind: the latest sample (wx, wy, wz [m/s, map], gx, gy [1/s, map]: the gradient of
            the vertical wind across the rotor plane).

    """

    def __init__(self, config: WindConfig, span: float, ts: float,
                 rng: np.random.Generator) -> None:
        """Args: config; rotor span b [m] (2 l); output step Ts [s]; the seeded generator."""
        config.validate()
        if not (math.isfinite(span) and span > 0.0 and math.isfinite(ts) and ts > 0.0):
            raise ValueError(f'span and ts must be > 0, got {span}, {ts}')
        self._span = float(span)
        self._ts = float(ts)
        self._rng = rng
        self._cache: dict[tuple[float, float], tuple[np.ndarray, ...]] = {}
        self._x = np.zeros(7)
        self._fresh = True
        self.config = WindConfig(speed_min=config.speed_min, gusts=config.gusts,
                                 rotor_inflow=config.rotor_inflow)
        self.set_mean(config.speed, config.direction_deg, config.turbulence)
        self.wind = (0.0, 0.0, 0.0, 0.0, 0.0)

    def set_mean(self, speed: float, direction_deg: float, turbulence: str) -> None:
        """Change the mean wind and the turbulence intensity from the next sample.

        Raises:
            ValueError: with the reason; nothing changes then.

        """
        candidate = WindConfig(speed=float(speed), direction_deg=float(direction_deg),
                               turbulence=str(turbulence), speed_min=self.config.speed_min,
                               gusts=self.config.gusts, rotor_inflow=self.config.rotor_inflow)
        candidate.validate()
        if self.config.turbulence == 'none' or self._fresh:
            # Turbulence switched on: its state is drawn stationary at the next sample.
            self._fresh = candidate.turbulence != 'none'
        self.config = candidate
        self._transport = max(candidate.speed, candidate.speed_min)
        self._down = downwind_unit(candidate.direction_deg)

    def _model(self, altitude: float) -> tuple[np.ndarray, ...]:
        key = (round(_clamped_feet(altitude)), self._transport)
        model = self._cache.get(key)
        if model is None:
            lu, lv, lw = low_altitude_scales(key[0] * FOOT)
            a, g, c = _shaping_system(lu, lv, lw, self._transport, self._span)
            f, lower = _discretise(a, g, self._ts)
            model = (f, lower, c, a, g)
            self._cache[key] = model
        return model

    def _start_stationary(self, altitude: float) -> None:
        """Draw the filter state from its stationary distribution at ``altitude``."""
        _, _, _, a, g = self._model(altitude)
        p = solve_continuous_lyapunov(a, -_NOISE_INTENSITY * g @ g.T)
        values, vectors = np.linalg.eigh(0.5 * (p + p.T))
        self._x = (vectors * np.sqrt(np.clip(values, 0.0, None))) @ self._rng.standard_normal(7)

    def evaluate(self, t: float, altitude: float) -> tuple[float, float, float, float, float]:
        """The wind at episode time ``t`` [s], ``altitude`` [m AGL], from the current state.

        Returns (wx, wy, wz [m/s, map], gx, gy [1/s, map]) and keeps it in ``wind``. Draws
        nothing except the stationary start of the turbulence at its first evaluation.
        """
        cfg = self.config
        dx, dy = self._down
        wx, wy = cfg.speed * dx, cfg.speed * dy
        wz = gx = gy = 0.0
        if cfg.turbulence != 'none':
            if self._fresh:
                self._start_stationary(altitude)
                self._fresh = False
            c = self._model(altitude)[2]
            su, sv, sw = low_altitude_sigmas(altitude, cfg.turbulence)
            u, v, w, grad_along, grad_across = (float(value) for value in c @ self._x)
            u, v, w = su * u, sv * v, sw * w
            grad_along, grad_across = sw * grad_along, sw * grad_across
            # Lateral axis: z x d = (-dy, dx).
            wx += u * dx - v * dy
            wy += u * dy + v * dx
            wz = w
            gx = grad_along * dx - grad_across * dy
            gy = grad_along * dy + grad_across * dx
        if cfg.gusts:
            ux, uy = gust_velocity(cfg.gusts, t)
            wx += ux
            wy += uy
        self.wind = (wx, wy, wz, gx, gy)
        return self.wind

    def advance(self, altitude: float) -> None:
        """One output step of the turbulence filters; nothing is drawn without turbulence.

        One draw of 7 normals: the exact step covariance has full rank.
        """
        if self.config.turbulence == 'none' or self._fresh:
            return
        f, lower = self._model(altitude)[0:2]
        self._x = f @ self._x + lower @ self._rng.standard_normal(7)

    def sample(self, t: float, altitude: float) -> tuple[float, float, float, float, float]:
        """:meth:`evaluate` then :meth:`advance` (a stand-alone wind time series)."""
        wind = self.evaluate(t, altitude)
        self.advance(altitude)
        return wind
