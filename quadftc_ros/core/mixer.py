"""Fault-aware motor mixer: Eq 8 with rotor limits, prioritised desaturation and Eq 47.

The mixer works in *effective* thrusts E_i = e_i * b * Omega_i^2 [N], where e_i = 1 - f_i is
motor i's effectiveness (from the FDI). Eq 7 maps effective thrusts to the wrench the vehicle
actually feels, so allocating E with the plain Eq 8 inverse and then commanding
Omega_i = sqrt(E_i / (e_i b)) is exactly the paper's Eq 47 (row i of Eq 8 divided by 1 - f_i).
The rotor limits become per-motor limits e_i * [T_min, T_max] on E_i.

Saturation priority (documented in docs/control.md): roll/pitch torque first, then collective
thrust, then yaw. Writing E = u/4 * 1 + rp + w * sigma, with rp the roll/pitch part of Eq 8
and sigma = (+1, -1, +1, -1) the yaw direction of each rotor, the clockwise pair (1, 3) only
sees u + w and the counter-clockwise pair (2, 4) only u - w, so every feasibility question
reduces to two independent intervals and is solved exactly (no iteration):

1. per axis, the largest roll (pitch) scale in [0, 1] for which *some* thrust and yaw
   fit (roll uses only rotors 2, 4 and pitch only 1, 3, so the axes are independent);
2. the thrust closest to the demand given those (yaw still free);
3. the yaw closest to the demand given roll/pitch and thrust.

A motor whose effectiveness is below ``complete_loss_effectiveness`` is treated as lost
(E_i fixed at 0, commanded speed 0): nothing is ever divided by a near-zero effectiveness.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from quadftc_ros.core.airframe import Airframe
from quadftc_ros.core.params import ParamSpec, config_from_params, param_field
from quadftc_ros.core.rotors import allocation_matrix
from quadftc_ros.core.types import RateSetpoint, Wrench

__all__ = ['MixerConfig', 'MixResult', 'Mixer', 'with_yaw_policy']

#: Yaw direction of each rotor's reaction torque in Eq 7 (motors 1, 3 CW: +z).
_SIGMA = np.array([1.0, -1.0, 1.0, -1.0])
_SIGMA_LIST = tuple(_SIGMA.tolist())


@dataclass(frozen=True)
class MixerConfig:
    """Mixer settings.

    Attributes:
        complete_loss_effectiveness: below this effectiveness [-] a motor is treated as lost.
        yaw_giveup_effectiveness: if any motor's effectiveness is below this [-] (loss above
            ~50 %), yaw control is given up and the yaw torque demand is only served with
            what is left after roll, pitch and thrust (MODEL.md, Section 5.2 of the paper).
        thrust_margin: fraction [-] of each rotor's range kept free at both ends for
            roll/pitch when thrust is allocated (0 = use the full range for thrust).

    """

    complete_loss_effectiveness: float = param_field(ParamSpec(
        'complete_loss_effectiveness', 0.45,
        'below: motor treated as lost (switched off, three-rotor law) [-]', 1e-3, 0.99))
    yaw_giveup_effectiveness: float = param_field(ParamSpec(
        'yaw_giveup_effectiveness', 0.45, 'below: yaw control given up [-]', 0.0, 1.0))
    thrust_margin: float = 0.0

    @classmethod
    def from_params(cls, values: dict) -> MixerConfig:
        """From the rate controller's flat parameters (config/rate_controller.yaml), checked."""
        return config_from_params(cls, values)

    from_dict = from_params  # the older name

    def validate(self) -> None:
        """Raise ValueError on a value outside its range."""
        if not 0.0 < self.complete_loss_effectiveness < 1.0:
            raise ValueError('complete_loss_effectiveness must be in (0, 1)')
        if not 0.0 <= self.yaw_giveup_effectiveness <= 1.0:
            raise ValueError('yaw_giveup_effectiveness must be in [0, 1]')
        if not 0.0 <= self.thrust_margin < 0.5:
            raise ValueError('thrust_margin must be in [0, 0.5)')


@dataclass
class MixResult:
    """What one mix produced.

    Attributes:
        speeds: commanded rotor speeds Omega_1..4 [rad/s].
        effective_thrusts: E_i [N], what the rotors deliver if the effectiveness is right.
        achieved: the wrench [u_z N, u_phi, u_theta, u_psi N m] those thrusts produce (Eq 7).
        roll_pitch_scale: the smaller of the roll and pitch scales in [0, 1] (1 = served
            in full).
        yaw_enabled: whether yaw was controlled in this mix.
        saturated: True if any demand component was not served in full.

    """

    speeds: np.ndarray
    effective_thrusts: np.ndarray
    achieved: np.ndarray
    roll_pitch_scale: float
    yaw_enabled: bool
    saturated: bool


def _clip(value: float, low: float, high: float) -> float:
    return min(max(value, low), high)


def _clip_as_numpy(value: float, low: float, high: float) -> float:
    """np.clip of one float (its comparisons, so that even the sign of a zero is the same)."""
    value = value if value > low else low
    return value if value < high else high


class Mixer:
    """Eq 8 / Eq 47 allocation with rotor limits and roll/pitch > thrust > yaw priority."""

    def __init__(self, airframe_nominal: Airframe, config: MixerConfig | None = None) -> None:
        """Build from the nominal airframe (b, d, l, Omega limits) and a MixerConfig."""
        self.set_config(config or MixerConfig())
        self._af = airframe_nominal
        self._alloc = allocation_matrix(airframe_nominal)
        self._t_min = airframe_nominal.thrust_coefficient * airframe_nominal.motor_speed_min**2
        self._t_max = airframe_nominal.max_thrust_per_motor
        self.last: MixResult | None = None

    def set_config(self, config: MixerConfig) -> None:
        """New settings from the next mix on (the mixer keeps only its last result).

        Raises:
            ValueError: an invalid config (nothing changed).

        """
        config.validate()
        self.config = config

    def yaw_allowed(self, effectiveness: np.ndarray) -> bool:
        """False when some motor has lost more than the yaw give-up threshold."""
        values = np.asarray(effectiveness, dtype=float).reshape(-1).tolist()
        # NaN compares False, as np.min would propagate it.
        return all(v == v for v in values) and min(values) >= self.config.yaw_giveup_effectiveness

    def mix(self, wrench: Wrench, effectiveness=None, yaw_enabled: bool = True) -> np.ndarray:
        """Wrench demand -> commanded rotor speeds [rad/s] (Eqs 8, 47).

        Args:
            wrench: demanded u_z [N] and torques [N m, FLU]. u_z <= 0 means motors off.
            effectiveness: per motor 1 - f_i in [0, 1] (None = all healthy).
            yaw_enabled: False gives yaw up regardless of the effectiveness.

        Returns:
            Omega_1..4 [rad/s], within [Omega_min, Omega_max] (0 for a lost motor).
            The details are kept in ``self.last`` (a MixResult).

        Raises:
            ValueError: on a non-finite demand or an effectiveness outside [0, 1].

        """
        torque = np.asarray(wrench.torque, dtype=float)
        if torque.shape != (3,):
            raise ValueError(f'mixer demand must be 4 finite numbers, got {wrench}')
        u_z = float(wrench.thrust)
        u_phi, u_theta, u_psi = torque.tolist()
        if not all(math.isfinite(v) for v in (u_z, u_phi, u_theta, u_psi)):
            raise ValueError(f'mixer demand must be 4 finite numbers, got '
                             f'{[u_z, u_phi, u_theta, u_psi]}')
        if effectiveness is None:
            eff = [1.0] * 4
        else:
            eff_arr = np.asarray(effectiveness, dtype=float)
            if eff_arr.shape != (4,):
                raise ValueError(f'effectiveness must be 4 values in [0, 1], got {eff_arr}')
            eff = eff_arr.tolist()
            if not all(math.isfinite(e) and 0.0 <= e <= 1.0 + 1e-9 for e in eff):
                raise ValueError(f'effectiveness must be 4 values in [0, 1], got {eff_arr}')
            eff = [min(e, 1.0) for e in eff]
        yaw_on = bool(yaw_enabled) and min(eff) >= self.config.yaw_giveup_effectiveness
        if u_z <= 0.0:
            # Disarmed / motors-off demand: stop the rotors (after touchdown).
            result = MixResult(np.zeros(4), np.zeros(4), np.zeros(4), 0.0, yaw_on, False)
            self.last = result
            return result.speeds.copy()

        # Scalars per rotor, the operations of the vector form in the same order.
        threshold = self.config.complete_loss_effectiveness
        lost = [e < threshold for e in eff]
        lo = [0.0 if gone else e * self._t_min for gone, e in zip(lost, eff, strict=True)]
        hi = [0.0 if gone else e * self._t_max for gone, e in zip(lost, eff, strict=True)]
        length = self._af.arm_length
        k = self._af.torque_to_thrust_ratio
        # Roll/pitch part of Eq 8 (per motor, [N]).
        two_l = 2.0 * length
        rp = [-u_theta / two_l, u_phi / two_l, u_theta / two_l, -u_phi / two_l]

        # 1) roll/pitch scales. In the '+' layout pitch lives only on the pair (1, 3) and
        #    roll only on (2, 4), and the pairs are independent (one sees u/4 + w', the
        #    other u/4 - w'), so each axis gets the largest scale its own pair allows and a
        #    saturated (or one-sided, after a rotor loss) axis costs the other nothing.
        #    Pair members a, b need a common c with lo - s rp <= c <= hi - s rp:
        #    lo_a - s rp_a <= hi_b - s rp_b  <=>  s (rp_b - rp_a) <= hi_b - lo_a.
        pair_scale = []
        for i, j in ((0, 2), (1, 3)):
            s_pair = 1.0
            for a, b in ((i, j), (j, i)):
                slope = rp[b] - rp[a]
                room = hi[b] - lo[a]
                if slope > 1e-12:
                    s_pair = min(s_pair, max(room / slope, 0.0))
                elif room < 0.0:
                    s_pair = 0.0
            pair_scale.append(_clip(s_pair, 0.0, 1.0))
        scale = min(pair_scale)
        rp = [pair_scale[i % 2] * v for i, v in enumerate(rp)]
        low = [a - b for a, b in zip(lo, rp, strict=True)]
        high = [a - b for a, b in zip(hi, rp, strict=True)]
        cw_lo, cw_hi = max(low[0], low[2]), min(high[0], high[2])    # range of u/4 + w'
        ccw_lo, ccw_hi = max(low[1], low[3]), min(high[1], high[3])  # range of u/4 - w'
        # Rounding can leave an empty interval by ~1e-15: collapse it.
        cw_hi, ccw_hi = max(cw_hi, cw_lo), max(ccw_hi, ccw_lo)

        # 2) thrust: u/4 = ((u/4 + w') + (u/4 - w'))/2, w' = u_psi / (4 k).
        margin = self.config.thrust_margin
        t_lo, t_hi = 0.5 * (cw_lo + ccw_lo), 0.5 * (cw_hi + ccw_hi)
        span = t_hi - t_lo
        quarter = _clip(u_z / 4.0, t_lo + margin * span, t_hi - margin * span)

        # 3) yaw: w' within both pair intervals given the thrust.
        w_lo = max(cw_lo - quarter, quarter - ccw_hi)
        w_hi = min(cw_hi - quarter, quarter - ccw_lo)
        w_hi = max(w_hi, w_lo)
        # Yaw is served last. When yaw is given up the rate loop sends only a spin-damping
        # demand, and it gets the same lowest-priority treatment.
        w_demand = u_psi / (4.0 * k)
        w_cmd = _clip(w_demand, w_lo, w_hi)

        effective = [_clip_as_numpy(quarter + v + w_cmd * sigma, a, b)
                     for v, sigma, a, b in zip(rp, _SIGMA_LIST, lo, hi, strict=True)]
        b_coef = self._af.thrust_coefficient
        speed_min, speed_max = self._af.motor_speed_min, self._af.motor_speed_max
        # Eq 47: divide by the effectiveness only where it is well away from zero.
        speeds = [0.0 if gone else
                  _clip_as_numpy(math.sqrt(max(e_i, 0.0) / (e * b_coef)), speed_min, speed_max)
                  for gone, e_i, e in zip(lost, effective, eff, strict=True)]
        effective_arr = np.array(effective)
        achieved = self._alloc @ effective_arr
        saturated = bool(scale < 1.0 - 1e-9 or abs(quarter - u_z / 4.0) > 1e-9
                         or (yaw_on and abs(w_cmd - w_demand) > 1e-9))
        speeds_arr = np.array(speeds)
        self.last = MixResult(speeds_arr, effective_arr, achieved, scale, yaw_on, saturated)
        return speeds_arr.copy()

    def achieved_wrench(self, t: float) -> Wrench:
        """The wrench the last mix delivers (Eq 7 of its effective thrusts)."""
        if self.last is None:
            raise RuntimeError('mix() has not been called')
        a = self.last.achieved
        return Wrench(t=t, thrust=float(a[0]), torque=a[1:].copy())


def with_yaw_policy(sp: RateSetpoint, mixer: Mixer, effectiveness) -> RateSetpoint:
    """The rate setpoint with yaw given up when the setpoint or the fault size says so.

    Above ~50 % loss on any motor (``MixerConfig.yaw_giveup_effectiveness``) the rate loop
    stops tracking yaw and only damps the spin, so that roll and pitch keep the authority.
    """
    eff = np.ones(4) if effectiveness is None else np.asarray(effectiveness, dtype=float)
    enabled = bool(sp.yaw_enabled) and mixer.yaw_allowed(eff)
    if enabled == sp.yaw_enabled:
        return sp
    return dataclasses.replace(sp, body_rates=np.asarray(sp.body_rates, dtype=float).copy(),
                               yaw_enabled=enabled)


