"""Inner (body-rate) loop: discrete NDI (Eqs 16-17) plus the discrete adaptive law of Sec. 4.2.

Per axis j (x_j = p, q or r [rad/s]) the nominal discretised model (Eq 16) is
    x(k+1) = x(k) + Ts f(x(k)) + Ts g U(k) + dF,
with f = [(Iyy-Izz)/Ixx qr, (Izz-Ixx)/Iyy pr, (Ixx-Iyy)/Izz pq], g = diag(1/I). NDI (Eq 17)
    U(k) = (Ts g)^-1 [v(k) - x(k) - Ts f(x(k))]
leaves x(k+1) = v(k) + Delta(k), Delta the inversion error (drag, gyroscopic torque, faults,
motor lag, inertia error). The adaptive layer (Eqs 24-36, Landau & Lozano 1981) uses
    v(k) = -k_m x(k) + u_ad(k)                                            (Eq 25)
and chooses u_ad so that the tracking error e = x - x_m of the reference model
    C1(z^-1) x_m = z^-1 Gamma(z^-1) r                                       (Eq 29)
(first order, the default: C1 = 1 - a z^-1, Gamma = 1 - a; second order, an option:
C1 = (1 - a z^-1)^2, Gamma = 2 (1 - a) - (1 - a^2) z^-1, which follows a ramp in r without
lag; a = exp(-Ts / tau_m); see ``reference_model_step``)
obeys C2(z^-1) e(k+1) = Lambda(k+1) (Eqs 32, 38) with the design polynomial
C2 = 1 + c1 z^-1 + c2 z^-2 (Eq 33) and Lambda = Delta(k) - Delta_hat(k):
    u_ad(k) = x_m(k+1) - c1 e(k) - c2 e(k-1) + k_m x(k) - Delta_hat(k)      (Eq 35)
    Delta_hat(k) = (1 - lambda) Delta_hat(k-1) + lambda sat(x(k) - v_applied(k-1))
i.e. the inversion error is estimated from the last sample (what x(k) turned out to be
against what v(k-1) asked for), bounded by ``delta_limit``, low-passed with the weight
lambda = ``delta_filter`` (1 is the paper's one-sample estimate), and cancelled.
v_applied is the v that the torque actually delivered by the mixer corresponds to, so
rotor saturation does not wind the estimate up.
Stability (Eq 39): G(z^-1) = 1 / C2(z^-1) must be strictly positive real; see
``spr_margin``. Full derivation and the gain choice: docs/control.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadftc_ros.core.airframe import Airframe
from quadftc_ros.core.params import SAMPLE_TIME, ParamSpec, config_from_params, param_field
from quadftc_ros.core.types import RateSetpoint, Wrench, axis_vector, is_positive

__all__ = ['AdaptiveNdiConfig', 'AdaptiveNdiRateController', 'nominal_rate_drift',
           'spr_margin', 'reference_model_step', 'reference_settling_steps',
           'REFERENCE_MODELS', 'RATE_CONTROLLERS', 'make_rate_controller']

#: Reference-model shapes (per axis, ``AdaptiveNdiConfig.reference_model``).
REFERENCE_MODELS = ('first_order', 'second_order')

#: Parameters both rate laws have (one ParamSpec each: core/params.merge_specs).
TORQUE_LIMIT = ParamSpec('torque_limit', [2.0, 2.0, 0.4], 'torque demand bound [N m]', 1e-6,
                         100.0, 3, limit='torque_limit')
YAW_DAMPING = ParamSpec('yaw_damping_time_constant', 1.0,
                        'spin damping when yaw is given up [s]', 0.01, 100.0)


def _floats(values) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


def nominal_rate_drift(airframe: Airframe, rates: np.ndarray) -> np.ndarray:
    """f(x) of Eq 13 [rad/s^2]: Euler's rigid-body coupling only (no drag, no gyro term)."""
    ixx, iyy, izz = airframe.inertia
    p, q, r = rates
    return np.array([(iyy - izz) / ixx * q * r, (izz - ixx) / iyy * p * r,
                     (ixx - iyy) / izz * p * q])


def spr_margin(c2: np.ndarray, samples: int = 2049) -> float:
    """Min over the unit circle of Re C2(e^{jw}) [-] (> 0  <=>  1/C2 is SPR, Eq 39).

    For a stable C2, Re(1/C2) = Re(C2)/|C2|^2, so 1/C2 is strictly positive real exactly when
    Re C2(e^{jw}) > 0 for all w in [0, pi].
    """
    w = np.linspace(0.0, math.pi, samples)
    coeffs = np.concatenate(([1.0], np.asarray(c2, dtype=float)))
    z_inv = np.exp(-1j * np.outer(w, np.arange(coeffs.size)))
    return float(np.min(np.real(z_inv @ coeffs)))


def reference_model_step(model: str, a, x_m, x_m_prev, r, r_prev):
    """x_m(k+1) of the reference model C1(z^-1) x_m = z^-1 Gamma(z^-1) r [rad/s].

    ``a`` = exp(-Ts / tau_m) is the (double, for the second order) pole; unit DC gain.
    x_m = x_m(k), x_m_prev = x_m(k-1), r = r(k), r_prev = r(k-1): floats or arrays
    (elementwise, one entry per axis).

    - ``first_order``: x_m(k+1) = a x_m(k) + (1 - a) r(k), i.e. 1 / (1 + tau_m s): a ramp
      in r is followed tau_m late.
    - ``second_order``: C1 = (1 - a z^-1)^2 and Gamma = 2 (1 - a) - (1 - a^2) z^-1, the
      discrete counterpart of (1 + 2 tau_m s) / (1 + tau_m s)^2. Gamma is the one first-order
      numerator that makes 1 - z^-1 Gamma / C1 vanish twice at z = 1: a ramp is followed
      with no steady lag (a "type 2" response, like a PI-controlled rate loop's), the
      sample of the z^-1 included, at the price of an overshoot on a step (15 % at tau_m =
      0.08 s and Ts = 0.01 s, tending to the continuous model's e^-2 = 13.5 % as Ts / tau_m
      -> 0).
    """
    if model == 'first_order':
        return a * x_m + (1.0 - a) * r
    if model != 'second_order':
        raise ValueError(f'reference model must be one of {REFERENCE_MODELS}, got {model!r}')
    return 2.0 * a * x_m - a * a * x_m_prev + 2.0 * (1.0 - a) * r - (1.0 - a * a) * r_prev


def reference_settling_steps(model: str, a: float, band: float = 0.02,
                             max_steps: int = 10_000) -> int:
    """Samples until the reference model's unit-step response stays within ``band`` of 1."""
    x_m = x_m_prev = 0.0
    r_prev = 0.0
    response = []
    for _ in range(max_steps):
        x_m, x_m_prev = reference_model_step(model, a, x_m, x_m_prev, 1.0, r_prev), x_m
        r_prev = 1.0
        response.append(x_m)
    outside = np.nonzero(np.abs(np.asarray(response) - 1.0) > band)[0]
    if outside.size and outside[-1] == max_steps - 1:
        raise ValueError(f'the {model} reference model does not settle within {max_steps} steps')
    return int(outside[-1]) + 2 if outside.size else 1


def _rotate_xy(v: np.ndarray, angle: float) -> np.ndarray:
    """Rotate the 2-vector v by ``angle`` [rad] about +z."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def _lead_xy(u: np.ndarray, r_tau: float) -> np.ndarray:
    """(u_x + i u_y)(1 - i r tau): the torque to command so that a lag delivers u."""
    return np.array([u[0] + r_tau * u[1], u[1] - r_tau * u[0]])


def _unlead_xy(u: np.ndarray, r_tau: float) -> np.ndarray:
    """Inverse of _lead_xy."""
    scale = 1.0 / (1.0 + r_tau * r_tau)
    return scale * np.array([u[0] - r_tau * u[1], u[1] + r_tau * u[0]])



@dataclass
class AdaptiveNdiConfig:
    """Gains of the adaptive NDI rate loop (per axis roll, pitch, yaw).

    Attributes:
        ts: controller sample time Ts [s].
        reference_time_constant: tau_m of the reference model [s] per axis:
            a_m = exp(-Ts / tau_m) is its pole (double pole for the second order).
        reference_model: per axis, 'first_order' or 'second_order' (follows a ramping
            rate command without lag; ``reference_model_step``).
        c2_poles: the two (real) roots of C2(z^-1) [-]; C2 = (1 - p1 z^-1)(1 - p2 z^-1).
        k_m: feedback gain of Eq 25 [-] (|k_m| < 1); it cancels in the nominal law.
        delta_filter: weight [-] of the newest sample in Delta_hat (1 = the paper's
            last-sample estimate; < 1 low-passes it).
        delta_limit: bound on |Delta_hat| per step [rad/s] (projection: the paper's
            bounded-Delta assumption).
        torque_limit: |U| bound per axis [N m].
        yaw_damping_time_constant: when yaw is given up, the yaw torque demand only damps
            the spin, U_psi = -Izz r / tau [s].

    """

    ts: float = param_field(SAMPLE_TIME)
    reference_time_constant: np.ndarray = param_field(ParamSpec(
        'ndi_reference_time_constant', [0.1, 0.1, 0.15],
        'reference model tau_m [s] (its pole; double pole for second_order)', 1e-3, 10.0, 3,
        limit='reference_tau'))
    reference_model: tuple[str, str, str] = param_field(ParamSpec(
        'ndi_reference_model', ['first_order', 'first_order', 'first_order'],
        'reference model per axis (second_order follows a ramping rate command without lag)',
        length=3, choices=REFERENCE_MODELS))
    c2_poles: tuple[float, float] = param_field(ParamSpec(
        'ndi_c2_poles', [0.86, 0.3], 'roots of C2(z^-1) [-] (1/C2 must be SPR)', -0.999,
        0.999, 2), convert=_floats)
    k_m: float = param_field(ParamSpec('ndi_k_m', 0.0, 'feedback gain k_m of Eq 25 [-]',
                                       -0.999, 0.999))
    delta_filter: float = param_field(ParamSpec(
        'ndi_delta_filter', 0.3, 'weight of the newest Delta sample [-]', 1e-3, 1.0))
    delta_limit: float = param_field(ParamSpec(
        'ndi_delta_limit', 2.0, 'bound on |Delta_hat| [rad/s per step]', 1e-3, 100.0))
    torque_limit: np.ndarray = param_field(TORQUE_LIMIT)
    yaw_damping_time_constant: float = param_field(YAW_DAMPING)

    @property
    def c2(self) -> np.ndarray:
        """[c1, c2] of C2(z^-1) = 1 + c1 z^-1 + c2 z^-2."""
        p1, p2 = self.c2_poles
        return np.array([-(p1 + p2), p1 * p2])

    @classmethod
    def from_params(cls, values: dict) -> AdaptiveNdiConfig:
        """From the flat rate-controller parameters (config/rate_controller.yaml), checked."""
        return config_from_params(cls, values)

    from_dict = from_params  # the older name

    def validate(self) -> None:
        """Raise ValueError when a gain would make the loop meaningless or unstable."""
        if not (math.isfinite(self.ts) and self.ts > 0.0):
            raise ValueError('ts must be > 0')
        tau = axis_vector(self.reference_time_constant)
        if np.any(tau <= 0.0):
            raise ValueError('reference_time_constant must be > 0')
        if len(self.reference_model) != 3 \
                or any(m not in REFERENCE_MODELS for m in self.reference_model):
            raise ValueError(f'reference_model must be 3 of {REFERENCE_MODELS}, '
                             f'got {list(self.reference_model)}')
        if len(self.c2_poles) != 2 or any(not -1.0 < p < 1.0 for p in self.c2_poles):
            raise ValueError('c2_poles must be two roots inside the unit circle')
        if spr_margin(self.c2) <= 0.0:
            raise ValueError(f'1/C2 with poles {self.c2_poles} is not strictly positive real')
        if not -1.0 < self.k_m < 1.0:
            raise ValueError('k_m must be in (-1, 1)')
        if not 0.0 < self.delta_filter <= 1.0:
            raise ValueError('delta_filter must be in (0, 1]')
        if not is_positive(self.delta_limit) or np.any(axis_vector(self.torque_limit) <= 0.0):
            raise ValueError('delta_limit and torque_limit must be > 0')
        if not is_positive(self.yaw_damping_time_constant):
            raise ValueError('yaw_damping_time_constant must be > 0')


class AdaptiveNdiRateController:
    """Body-rate loop: NDI on the nominal rigid body plus the discrete adaptive law.

    Call ``update`` once per sample with the measured body rates; call ``notify_applied``
    with the torque the mixer could actually deliver (optional, for saturation).
    """

    def __init__(self, config: AdaptiveNdiConfig | None, airframe_nominal: Airframe) -> None:
        """Build from gains and the nominal airframe (inertia only: no drag or gyro terms).

        Later gain changes go through ``set_config``, which keeps the adaptive state.
        """
        self._af = airframe_nominal
        self._inertia = np.asarray(airframe_nominal.inertia, dtype=float)
        self._motor_tau = 1.0 / airframe_nominal.motor_bandwidth
        # Scalars of the hot path (the same values the vector form uses).
        ixx, iyy, izz = airframe_nominal.inertia
        self._drift = ((iyy - izz) / ixx, (izz - ixx) / iyy, (ixx - iyy) / izz)
        self._i = tuple(self._inertia.tolist())
        self.config = None
        self.set_config(config or AdaptiveNdiConfig())
        self.reset()

    def set_config(self, config: AdaptiveNdiConfig) -> None:
        """New gains from the next ``update`` on; the state is kept (docs/architecture.md).

        Delta_hat, the reference model and the error history carry over, as PX4's rate
        controller keeps its integrators through ``parameters_updated()``: a gain retuned in
        flight must not throw away what the loop has learnt of a fault. The sample time is
        the loop's structure (its difference equations are per sample) and cannot change.

        Raises:
            ValueError: an invalid config, or another ts (nothing changed).

        """
        config.validate()
        if self.config is not None and config.ts != self.config.ts:
            raise ValueError(f'ts is fixed at {self.config.ts} s (the loop is per sample)')
        tau = axis_vector(config.reference_time_constant)
        self._a_m = np.exp(-config.ts / tau)
        self._second_order = np.array([m == 'second_order' for m in config.reference_model])
        self._a = tuple(self._a_m.tolist())
        self._orders = tuple(bool(v) for v in self._second_order)
        self._c = tuple(float(v) for v in config.c2)
        self._torque_limit = tuple(axis_vector(config.torque_limit).tolist())
        self.config = config

    def reset(self) -> None:
        """Forget all internal state (reference model, error history, Delta estimate)."""
        # 3-tuples of floats [rad/s], one entry per axis.
        self._x_m: tuple[float, float, float] | None = None
        # x_m(k-1) and r(k-1) (second-order models); set from the first measured rates.
        self._x_m_prev = (0.0, 0.0, 0.0)
        self._r_prev = (0.0, 0.0, 0.0)
        self._e_prev = (0.0, 0.0, 0.0)
        self._x_prev: tuple[float, float, float] | None = None
        self._v_prev: tuple[float, float, float] | None = None
        self._delta_hat = (0.0, 0.0, 0.0)
        self._last_torque = np.zeros(3)
        self._lead = 0.0

    @property
    def delta_hat(self) -> np.ndarray:
        """Current estimate of the inversion error Delta [rad/s per step]."""
        return np.array(self._delta_hat)

    @property
    def reference(self) -> np.ndarray:
        """Reference-model state x_m(k) [rad/s]."""
        return np.zeros(3) if self._x_m is None else np.array(self._x_m)

    def _v_from_torque(self, x, torque) -> tuple[float, float, float]:
        """Invert Eq 17: the v(k) that torque U(k) corresponds to [rad/s].

        x + Ts f(x) + Ts U / I per axis (nominal_rate_drift written out).
        """
        ts = self.config.ts
        p, q, r = x
        fx, fy, fz = self._drift
        ixx, iyy, izz = self._i
        return (p + ts * (fx * q * r) + ts * torque[0] / ixx,
                q + ts * (fy * p * r) + ts * torque[1] / iyy,
                r + ts * (fz * p * q) + ts * torque[2] / izz)

    def notify_applied(self, torque) -> None:
        """Tell the loop the torque [N m] the mixer delivered for the last update."""
        torque = np.asarray(torque, dtype=float)
        if torque.shape != (3,):
            raise ValueError(f'applied torque must be 3 finite values, got {torque}')
        tx, ty, tz = torque.tolist()
        if not (math.isfinite(tx) and math.isfinite(ty) and math.isfinite(tz)):
            raise ValueError(f'applied torque must be 3 finite values, got {torque}')
        if self._x_prev is not None:
            # The delivered torque without the spinning-frame lead is what the inversion
            # predicted the rates from.
            self._last_torque = torque.copy()
            lead = self._lead
            scale = 1.0 / (1.0 + lead * lead)
            self._v_prev = self._v_from_torque(self._x_prev, (
                scale * (tx - lead * ty), scale * (ty + lead * tx), tz))

    def update(self, t: float, body_rates, sp: RateSetpoint) -> Wrench:
        """One sample: measured rates x(k) [rad/s, FLU] and r(k) -> U(k) (Eqs 17, 25, 35).

        Per axis in scalars, with the operations of the vector form in the same order
        (bit-identical to it).

        Raises:
            ValueError: on non-finite rates or setpoint (no state is changed).

        """
        x_arr = np.asarray(body_rates, dtype=float)
        r_arr = np.asarray(sp.body_rates, dtype=float)
        if x_arr.shape != (3,) or r_arr.shape != (3,):
            raise ValueError(f'rate loop needs finite rates and setpoint, got {x_arr}, {r_arr}')
        x = tuple(x_arr.tolist())
        r = tuple(r_arr.tolist())
        if not (all(math.isfinite(v) for v in x) and all(math.isfinite(v) for v in r)
                and math.isfinite(sp.thrust)):
            raise ValueError(f'rate loop needs finite rates and setpoint, got {x_arr}, {r_arr}')
        cfg = self.config
        c1, c2 = self._c
        ts, k_m = cfg.ts, cfg.k_m
        if self._x_m is None:
            # First sample: start the reference model at rest at the measured state.
            self._x_m = self._x_m_prev = self._r_prev = x
            self._e_prev = (0.0, 0.0, 0.0)
        if self._v_prev is not None:
            # Eq 35's Delta: what x(k) turned out to be against what v(k-1) asked for.
            limit, weight = cfg.delta_limit, cfg.delta_filter
            self._delta_hat = tuple(
                (1.0 - weight) * d + weight * min(max(xi - vi, -limit), limit)
                for d, xi, vi in zip(self._delta_hat, x, self._v_prev, strict=True))
        x_m, x_m_prev, r_prev = self._x_m, self._x_m_prev, self._r_prev
        e = [xi - mi for xi, mi in zip(x, x_m, strict=True)]
        e_prev = list(self._e_prev)
        x_m_next = [
            reference_model_step('second_order' if order else 'first_order', a, m, mp, ri, rp)
            for order, a, m, mp, ri, rp in zip(self._orders, self._a, x_m, x_m_prev, r,
                                               r_prev, strict=True)]             # Eq 29
        x_m_now, r_now = list(x_m), list(r)
        yaw_enabled = sp.yaw_enabled
        if not yaw_enabled:
            # Spinning with yaw given up: run the roll/pitch reference model and error
            # history in a non-rotating frame, i.e. carry body(k) vectors into body(k+1)
            # (rotated by -r Ts about z). A body-frame first-order model would lag a tilt
            # command that is fixed in the world by atan(r tau_m): 56 deg at 15 rad/s.
            turn = -x[2] * ts
            c, s = math.cos(turn), math.sin(turn)
            for v in (x_m_next, x_m_now, r_now, e, e_prev):
                v[0], v[1] = c * v[0] - s * v[1], s * v[0] + c * v[1]
        fx, fy, fz = self._drift
        drift = (fx * x[1] * x[2], fy * x[0] * x[2], fz * x[0] * x[1])
        torque = []
        for axis in range(3):
            u_ad = x_m_next[axis] - c1 * e[axis] - c2 * e_prev[axis] + k_m * x[axis] \
                - self._delta_hat[axis]
            v = -k_m * x[axis] + u_ad                                      # Eq 25
            torque.append(self._i[axis] * (v - x[axis] - ts * drift[axis]) / ts)
        if not yaw_enabled:
            # Yaw given up: only damp the spin; the mixer serves this last.
            torque[2] = -self._i[2] * x[2] / cfg.yaw_damping_time_constant
            x_m_now[2] = r_now[2] = x[2]
            x_m_next[2] = x[2]
            e[2] = 0.0
        limits = self._torque_limit
        torque = [min(max(u, -lim), lim) for u, lim in zip(torque, limits, strict=True)]
        self._x_prev = x
        self._v_prev = self._v_from_torque(x, torque)
        self._lead = 0.0
        if not yaw_enabled:
            # Motor-lag lead in the spinning frame: a roll/pitch torque that is fixed in the
            # world turns at -r in the body, and the first-order rotor lag 1/(1 + s tau)
            # would deliver it late by atan(r tau); command U (1 - i r tau) instead.
            lead = self._lead = x[2] * self._motor_tau
            torque[0], torque[1] = torque[0] + lead * torque[1], torque[1] - lead * torque[0]
            torque = [min(max(u, -lim), lim) for u, lim in zip(torque, limits, strict=True)]
        self._e_prev = tuple(e)
        # x_m(k) and r(k) become the model's history, in body(k+1) axes when spinning.
        self._x_m_prev, self._r_prev = tuple(x_m_now), tuple(r_now)
        self._x_m = tuple(x_m_next)
        torque_arr = np.array(torque)
        self._last_torque = torque_arr.copy()
        return Wrench(t=t, thrust=float(sp.thrust), torque=torque_arr)


def make_rate_controller(name: str, raw_config: dict, airframe_nominal: Airframe):
    """Rate controller by name: 'adaptive_ndi' or 'pid' (Fig. 11 baseline)."""
    if name not in RATE_CONTROLLERS:
        raise ValueError(f'rate_controller must be one of {sorted(RATE_CONTROLLERS)}, '
                         f'got {name!r}')
    cls, cfg_cls = RATE_CONTROLLERS[name]()
    return cls(cfg_cls.from_dict(raw_config), airframe_nominal)


def _adaptive():
    return AdaptiveNdiRateController, AdaptiveNdiConfig


def _pid():
    from quadftc_ros.core.pid_rate_control import PidRateConfig, PidRateController

    return PidRateController, PidRateConfig


#: name -> factory returning (controller class, config class).
RATE_CONTROLLERS = {'adaptive_ndi': _adaptive, 'pid': _pid}
