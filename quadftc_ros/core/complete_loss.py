"""Flight on three rotors: reduced-attitude LQR for a spinning vehicle (complete loss).

With one rotor gone a quadrotor cannot hold yaw, and it cannot hold its body z axis
vertical either without flying on the two rotors perpendicular to the lost one at ~95 % of
their maximum (this airframe: T_max = 2.1 x hover). Mueller & D'Andrea (2014) showed the way
out: let it spin about a *primary axis* n, fixed in the body, and control only the direction
of n in the world (the "reduced attitude"). In the spinning equilibrium ("relaxed hover")
the angular velocity is parallel to n, n points along the wanted thrust direction, and the
body z axis cones about it at the angle between n and body z, so that the rotor opposite the
lost one can carry part of the weight: the torque it makes about its arm is balanced by the
gyroscopic torque of the tilted spin (docs/control.md, "Complete loss").

The controlled quantity is h = R^T d, the wanted direction d [map] seen in the body, with
the kinematics dh/dt = -omega x h (h_x' = r h_y - q h_z, h_y' = p h_z - r h_x), and the
rotational dynamics with the couplings that matter here,

    p' = alpha q + tau_x / I_xx,   alpha = (I_yy - I_zz)/I_xx r + J_T Omega / I_xx,
    q' = beta p + tau_y / I_yy,    beta  = (I_zz - I_xx)/I_yy r - J_T Omega / I_yy,

(Omega = Omega_1 - Omega_2 + Omega_3 - Omega_4) and a first-order rotor lag on the torques.
The equilibrium for the measured spin r is h = n, (p, q) = r (n_x, n_y) / n_z, and torques
that cancel alpha q and beta p there. Only the axis of the pair perpendicular to the lost
rotor is an input: the opposite rotor pushes one way only, so its axis gets the equilibrium
torque when that is feasible and zero otherwise. At r = 0 the roll axis is not
controllable (p + alpha h_x is invariant), so the LQR is designed with a discount
(A scaled by exp(-sigma Ts)): it leaves that mode alone until the spin couples the axes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from quadftc_ros.core.airframe import Airframe
from quadftc_ros.core.frames import rotation_matrix_from_euler
from quadftc_ros.core.motors import lag_response
from quadftc_ros.core.params import SAMPLE_TIME, ParamSpec, config_from_params, param_field
from quadftc_ros.core.rotors import allocation_matrix
from quadftc_ros.core.types import RateSetpoint, Wrench

__all__ = ['CompleteLossConfig', 'ThreeRotorController', 'lost_motor', 'primary_axis',
           'three_rotor_wrench']

#: Body-frame unit vectors from the centre to rotors 1..4 ('+' layout, FLU; Eq 7's signs:
#: u_phi = l (T2 - T4), u_theta = l (T3 - T1)).
ARM_DIRECTIONS = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0],
                           [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class CompleteLossConfig:
    """Settings of the three-rotor reduced-attitude law.

    Attributes:
        enabled: False keeps the ordinary attitude/rate cascade after a complete loss.
        cone_deg: angle [deg] between the primary axis n and body z, leaning towards the
            rotor opposite the lost one. It sets how much of the weight that rotor carries
            in the relaxed hover (docs/control.md); 0 = flight on the perpendicular pair.
        max_tilt_deg: the wanted direction d is tilted at most this much from vertical
            [deg]; 0 holds the spin axis vertical. Each degree costs lift the vehicle
            needs to arrest the sink after the loss (docs/control.md).
        steer_spin: (low, high) spin [rad/s] over which the allowed tilt ramps in: no
            steering while the vehicle spins up and arrests its sink.
        min_h_z: lower bound on h_z in the equilibrium rates [-].
        ts: sample time [s].
        rotor_inertia: J_T [kg m^2] of one rotor (the nominal airframe leaves the rotor
            gyroscopic term out; this law cannot).
        rate_weight, direction_weight, torque_weight: LQR weights on (p, q) [s^2/rad^2],
            (h_x, h_y) [-] and the input torque [1/(N m)^2].
        design_discount: sigma [1/s] of the discounted design.
        torque_limit: bound on each torque demand [N m].

    """

    enabled: bool = param_field(ParamSpec(
        'complete_loss_law', True, 'fly a lost rotor with the three-rotor reduced-attitude '
        'LQR (core/complete_loss.py); false: the ordinary cascade'))
    cone_deg: float = param_field(ParamSpec(
        'complete_loss_cone_deg', 10.0, 'primary axis lean from body z [deg]', 0.0, 44.9))
    max_tilt_deg: float = param_field(ParamSpec(
        'complete_loss_max_tilt_deg', 5.0, "steering of the spin axis towards the position "
        "loop's direction [deg] (0: held vertical)", 0.0, 59.9))
    steer_spin: tuple = param_field(ParamSpec(
        'complete_loss_steer_spin', [14.0, 19.0],
        'spin [rad/s] over which steering ramps in', 0.0, 1e3, 2),
        convert=lambda values: tuple(float(v) for v in values))
    min_h_z: float = 0.5
    ts: float = param_field(SAMPLE_TIME)
    rotor_inertia: float = param_field(ParamSpec(
        'complete_loss_rotor_inertia', 6.8e-5, 'rotor inertia J_T the law models [kg m^2]',
        0.0, 1e-2))
    rate_weight: float = param_field(ParamSpec(
        'complete_loss_rate_weight', 0.25, 'LQR weight on the rate error [s^2]', 0.0, 1e9))
    direction_weight: float = param_field(ParamSpec(
        'complete_loss_direction_weight', 400.0, 'LQR weight on the direction error [-]',
        1e-6, 1e9))
    torque_weight: float = param_field(ParamSpec(
        'complete_loss_torque_weight', 4.0, 'LQR weight on the torque [1/(N m)^2]', 1e-6,
        1e9))
    design_discount: float = param_field(ParamSpec(
        'complete_loss_design_discount', 3.0, 'LQR design discount sigma [1/s]', 0.0, 50.0))
    torque_limit: float = param_field(ParamSpec(
        'complete_loss_torque_limit', 1.0, 'three-rotor torque bound [N m]', 1e-3, 100.0,
        limit='three_rotor_torque'))

    @classmethod
    def from_params(cls, values: dict) -> CompleteLossConfig:
        """From the flat rate-controller parameters (config/rate_controller.yaml), checked."""
        return config_from_params(cls, values)

    from_dict = from_params  # the older name

    def validate(self) -> None:
        """Raise ValueError on a value outside its range."""
        if not 0.0 <= self.cone_deg < 45.0:
            raise ValueError('complete_loss_cone_deg must be in [0, 45)')
        if not 0.0 <= self.max_tilt_deg < 60.0:
            raise ValueError('complete_loss_max_tilt_deg must be in [0, 60)')
        if len(self.steer_spin) != 2 or not 0.0 <= self.steer_spin[0] < self.steer_spin[1]:
            raise ValueError('steer_spin must be 0 <= low < high')
        if not 0.0 < self.min_h_z <= 1.0:
            raise ValueError('min_h_z must be in (0, 1]')
        if not (math.isfinite(self.ts) and self.ts > 0.0):
            raise ValueError('ts must be > 0')
        if not (math.isfinite(self.rotor_inertia) and self.rotor_inertia >= 0.0):
            raise ValueError('complete_loss_rotor_inertia must be >= 0')
        for name in ('direction_weight', 'torque_weight', 'torque_limit'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'complete_loss_{name} must be > 0')
        if not (math.isfinite(self.rate_weight) and self.rate_weight >= 0.0):
            raise ValueError('complete_loss_rate_weight must be >= 0')
        if not (math.isfinite(self.design_discount) and self.design_discount >= 0.0):
            raise ValueError('complete_loss_design_discount must be >= 0')


def lost_motor(effectiveness, threshold: float) -> int | None:
    """Index 0..3 of the one rotor whose effectiveness is below ``threshold``, else None.

    Two or more lost rotors are not handled here (None): with two rotors gone this
    airframe cannot carry its weight.
    """
    if effectiveness is None:
        return None
    lost = [i for i, e in enumerate(np.asarray(effectiveness, dtype=float).reshape(-1).tolist())
            if e < threshold]
    return lost[0] if len(lost) == 1 else None


def primary_axis(motor: int, cone_deg: float) -> np.ndarray:
    """Primary axis n [body, unit] for a lost rotor: body z leaned towards the opposite arm."""
    if motor not in range(4):
        raise ValueError(f'motor index must be 0..3, got {motor}')
    cone = math.radians(cone_deg)
    return math.cos(cone) * np.array([0.0, 0.0, 1.0]) - math.sin(cone) * ARM_DIRECTIONS[motor]


class ThreeRotorController:
    """Reduced-attitude LQR for flight on three rotors (module docstring, docs/control.md).

    State z = [p, q, h_x, h_y, tau_x, tau_y]: body rates [rad/s], the wanted direction in
    the body (h = R^T d) and the roll/pitch torque the rotors deliver [N m] (first-order
    rotor lag). Linearised about the relaxed-hover equilibrium for the measured spin r and
    rotor speeds (gain scheduling), discretised at Ts and solved as a discrete LQR.
    The gyroscopic couplings that make this work (Euler's (I_yy - I_zz) q r and the rotors'
    J_T Omega q) are in the model: without them the roll axis, which the lost rotor leaves
    with a one-sided torque, cannot be steered through the pitch axis.
    """

    def __init__(self, config: CompleteLossConfig | None, airframe_nominal: Airframe) -> None:
        """Build from settings and the nominal airframe (inertia, arm, b, motor lag)."""
        self._af = airframe_nominal
        self._inertia = np.asarray(airframe_nominal.inertia, dtype=float)
        self._alloc = allocation_matrix(airframe_nominal)
        self._bandwidth = airframe_nominal.motor_bandwidth  # w0 of the rotor lag [rad/s]
        self.config = None
        self.set_config(config or CompleteLossConfig())
        self.reset()

    def set_config(self, config: CompleteLossConfig) -> None:
        """New settings from the next update on; the rotor-speed model is kept.

        The cached LQR gains were solved for the old weights and are dropped.

        Raises:
            ValueError: an invalid config, or another ts (nothing changed).

        """
        config.validate()
        if self.config is not None and config.ts != self.config.ts:
            raise ValueError(f'ts is fixed at {self.config.ts} s (the model is per sample)')
        self.config = config
        self._gains: dict[tuple, np.ndarray] = {}

    def reset(self) -> None:
        """Forget the rotor-speed model (speeds at hover)."""
        self._speeds = np.full(4, self._af.hover_speed)
        self._effectiveness = np.ones(4)

    def notify_commanded(self, speeds, effectiveness) -> None:
        """Advance the rotor-lag model by one sample with the commanded speeds [rad/s]."""
        self._speeds = lag_response(self._speeds, np.asarray(speeds, dtype=float),
                                    self.config.ts, self._bandwidth)
        self._effectiveness = np.asarray(effectiveness, dtype=float).copy()

    def delivered_torque(self) -> np.ndarray:
        """Roll/pitch torque [N m] the modelled rotor speeds deliver (Eq 7)."""
        thrusts = self._effectiveness * self._af.thrust_coefficient * self._speeds**2
        return (self._alloc @ thrusts)[1:3]

    def _gain(self, r: float, omega_sum: float, h_z: float, axis: int) -> np.ndarray:
        key = (round(r / 0.25), round(omega_sum / 10.0), round(h_z / 0.02), axis)
        gain = self._gains.get(key)
        if gain is None:
            gain = self._design(key[0] * 0.25, key[1] * 10.0, key[2] * 0.02, axis)
            if len(self._gains) > 4096:
                self._gains.clear()
            self._gains[key] = gain
        return gain

    def _coefficients(self, r: float, omega_sum: float) -> tuple[float, float]:
        ixx, iyy, izz = self._inertia
        j_t = self.config.rotor_inertia
        alpha = (iyy - izz) / ixx * r + j_t * omega_sum / ixx
        beta = (izz - ixx) / iyy * r - j_t * omega_sum / iyy
        return alpha, beta

    def _design(self, r: float, omega_sum: float, h_z: float, axis: int) -> np.ndarray:
        cfg = self.config
        ixx, iyy, _ = self._inertia
        alpha, beta = self._coefficients(r, omega_sum)
        lag = self._bandwidth
        a = np.zeros((6, 6))
        a[0, 1] = alpha
        a[0, 4] = 1.0 / ixx
        a[1, 0] = beta
        a[1, 5] = 1.0 / iyy
        a[2, 1], a[2, 3] = -h_z, r
        a[3, 0], a[3, 2] = h_z, -r
        a[4, 4] = a[5, 5] = -lag
        # Only the two-sided axis (the pair perpendicular to the lost rotor) is an input;
        # the one-sided axis (the opposite rotor alone) is a state driven by feed-forward.
        b = np.zeros((6, 1))
        b[4 + axis, 0] = lag
        # Zero-order-hold discretisation through the augmented-matrix exponential.
        m = np.zeros((7, 7))
        m[:6, :6], m[:6, 6:] = a, b
        e = expm(m * cfg.ts)
        # Discounted design (A scaled by exp(-sigma Ts)): at low spin the roll axis is
        # nearly uncontrollable (p + alpha h_x is invariant at r = 0) and the plain Riccati
        # equation has no solution; the discount lets the law leave that mode alone until
        # the spin couples the axes.
        q = np.diag([cfg.rate_weight, cfg.rate_weight, cfg.direction_weight,
                     cfg.direction_weight, 0.0, 0.0])
        rw = np.array([[cfg.torque_weight]])
        bd = e[:6, 6:]
        discount = cfg.design_discount
        for _ in range(4):
            ad = e[:6, :6] * math.exp(-discount * cfg.ts)
            try:
                riccati = solve_discrete_are(ad, bd, q, rw)
            except (np.linalg.LinAlgError, ValueError):
                # Numerically at the edge of stabilisability: discount more and retry.
                discount = 2.0 * discount + 1.0
                continue
            return np.linalg.solve(rw + bd.T @ riccati @ bd, bd.T @ riccati @ ad)
        return np.zeros((1, 6))

    def update(self, euler, body_rates, direction, motor: int) -> tuple[np.ndarray, float]:
        """Roll/pitch torque [N m] and n . e_z for a lost rotor ``motor`` (0..3).

        Args:
            euler: estimated (roll, pitch, yaw) [rad], ZYX.
            body_rates: estimated [p, q, r] [rad/s, FLU].
            direction: wanted thrust direction [map]; limited by ``limit_direction``.
            motor: index of the lost rotor.

        """
        cfg = self.config
        rot = rotation_matrix_from_euler(*(float(a) for a in euler))
        p, q, r = (float(v) for v in body_rates)
        h = rot.T @ self.limit_direction(direction, r)
        n = primary_axis(motor, cfg.cone_deg)
        omega_sum = float(self._speeds[0] - self._speeds[1] + self._speeds[2]
                          - self._speeds[3])
        h_z = max(float(h[2]), cfg.min_h_z)
        alpha, beta = self._coefficients(r, omega_sum)
        ixx, iyy, _ = self._inertia
        # Relaxed-hover equilibrium for this spin: h = n, coning rates, balancing torques.
        p_eq, q_eq = r * n[0] / n[2], r * n[1] / n[2]
        torque_eq = np.array([-alpha * q_eq * ixx, -beta * p_eq * iyy])
        z = np.array([p - p_eq, q - q_eq, h[0] - n[0], h[1] - n[1],
                      *(self.delivered_torque() - torque_eq)])
        two_sided = 1 if motor in (1, 3) else 0
        one_sided = 1 - two_sided
        torque = torque_eq.copy()
        torque[two_sided] -= float((self._gain(r, omega_sum, h_z, two_sided) @ z)[0])
        # The opposite rotor pushes one way only: its torque direction (l a x e_z) sign.
        arm = ARM_DIRECTIONS[(motor + 2) % 4]
        sign = np.sign(np.array([arm[1], -arm[0]])[one_sided])
        torque[one_sided] = sign * max(sign * torque[one_sided], 0.0)
        limit = cfg.torque_limit
        return np.clip(torque, -limit, limit), float(n[2])

    def limit_direction(self, direction, spin: float = math.inf) -> np.ndarray:
        """The wanted direction [map] as a unit vector, tilted at most ``max_tilt_deg``.

        Below ``steer_spin[1]`` [rad/s] of spin the allowed tilt is scaled down linearly
        (none below ``steer_spin[0]``): the spin-up after the loss needs all the authority,
        and the position loop may ask again once the spin couples the axes.
        """
        d = np.asarray(direction, dtype=float)
        norm = float(np.linalg.norm(d))
        if d.shape != (3,) or not math.isfinite(norm) or norm < 1e-9 or d[2] <= 0.0:
            return np.array([0.0, 0.0, 1.0])
        d = d / norm
        horizontal = math.hypot(d[0], d[1])
        low, high = self.config.steer_spin
        share = min(max((abs(spin) - low) / max(high - low, 1e-9), 0.0), 1.0)
        max_tilt = math.radians(self.config.max_tilt_deg) * share
        if horizontal < 1e-12:
            return d
        if math.atan2(horizontal, d[2]) > max_tilt:
            scale = math.sin(max_tilt) / horizontal
            d = np.array([d[0] * scale, d[1] * scale, math.cos(max_tilt)])
        return d


def three_rotor_wrench(t: float, sp: RateSetpoint, euler, body_rates, effectiveness,
                       controller: ThreeRotorController,
                       complete_loss_effectiveness: float) -> Wrench | None:
    """The wrench demand of the three-rotor law when exactly one rotor is lost, else None.

    Roll/pitch torques come from :class:`ThreeRotorController` steering the primary axis
    onto the setpoint's wanted thrust direction; yaw is given up (the spin is what keeps
    the vehicle up); the collective thrust is divided by n . e_z so that its component
    along the spin axis is what the position loop asked for.
    """
    motor = lost_motor(effectiveness, complete_loss_effectiveness)
    if motor is None or not controller.config.enabled:
        return None
    direction = sp.thrust_direction if sp.thrust_direction is not None \
        else np.array([0.0, 0.0, 1.0])
    torque, n_z = controller.update(euler, body_rates, direction, motor)
    return Wrench(t=t, thrust=float(sp.thrust) / n_z,
                  torque=np.array([torque[0], torque[1], 0.0]))
