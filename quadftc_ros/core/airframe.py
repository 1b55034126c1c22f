"""Airframe parameters (paper Table 1 plus the motor model), loaded from config/airframe.yaml.

Coefficients are converted once here from the paper's rpm-based units to rad/s, so that
every other module works in SI: rotor speeds in [rad/s], thrusts in [N], torques in [N m].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import yaml

__all__ = ['Airframe', 'load_airframe', 'default_config_dir', 'read_yaml_mapping',
           'RPM_PER_RADPS']

#: 1 rad/s expressed in rpm.
RPM_PER_RADPS = 60.0 / (2.0 * math.pi)


def default_config_dir() -> Path:
    """The package's ``config/`` directory: installed share/ if found, else the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory('quadftc_ros')) / 'config'
        if share.is_dir():
            return share
    except Exception:  # noqa: BLE001 - no ament index (plain checkout): fall back below
        pass
    return Path(__file__).resolve().parents[2] / 'config'


@dataclass(frozen=True)
class Airframe:
    """One parameter set (truth or nominal), SI units, rotor speeds in rad/s.

    Attributes:
        mass: vehicle mass [kg].
        gravity: gravitational acceleration [m/s^2], acting along -z of `map` (ENU).
        thrust_coefficient: b in T = b * Omega^2 [N/(rad/s)^2].
        drag_torque_coefficient: d in Q = d * Omega^2 [N m/(rad/s)^2].
        arm_length: l, hub to rotor axis [m].
        inertia: (Ixx, Iyy, Izz) [kg m^2], body FLU.
        rotor_inertia: J_T [kg m^2] (gyroscopic term).
        translational_drag: (kx, ky, kz) [N/(m/s)], world frame, linear.
        rotational_drag: (k_phi, k_theta, k_psi) [N m/(rad/s)^2], quadratic p|p|.
        motor_bandwidth: w0 of the first-order motor lag [rad/s].
        motor_gain: K, DC gain from speed command to speed [-].
        motor_speed_max: Omega_max [rad/s].
        motor_speed_min: Omega_min [rad/s].
        body_radius: footprint radius for contact and landing clearance [m].

    """

    mass: float
    gravity: float
    thrust_coefficient: float
    drag_torque_coefficient: float
    arm_length: float
    inertia: tuple[float, float, float]
    rotor_inertia: float
    translational_drag: tuple[float, float, float]
    rotational_drag: tuple[float, float, float]
    motor_bandwidth: float
    motor_gain: float
    motor_speed_max: float
    motor_speed_min: float
    body_radius: float

    @property
    def weight(self) -> float:
        """W = m g [N]."""
        return self.mass * self.gravity

    @property
    def torque_to_thrust_ratio(self) -> float:
        """Yaw reaction torque per newton of thrust, k = d / b [m]."""
        return self.drag_torque_coefficient / self.thrust_coefficient

    @property
    def hover_thrust_per_motor(self) -> float:
        """mg/4 [N]."""
        return self.weight / 4.0

    @property
    def hover_speed(self) -> float:
        """Omega_hover = sqrt(mg / 4b) [rad/s] (about 3106 rpm for Table 1)."""
        return math.sqrt(self.hover_thrust_per_motor / self.thrust_coefficient)

    @property
    def max_thrust_per_motor(self) -> float:
        """Largest thrust of one healthy rotor, b * Omega_max^2 [N]."""
        return self.thrust_coefficient * self.motor_speed_max**2

    @classmethod
    def from_dict(cls, raw: dict) -> Airframe:
        """Build from one section of airframe.yaml (rpm-based keys converted to rad/s)."""
        rpm2_to_radps2 = RPM_PER_RADPS**2
        values = dict(
            mass=float(raw['mass_kg']),
            gravity=float(raw['gravity_mps2']),
            thrust_coefficient=float(raw['thrust_coefficient_n_per_rpm2']) * rpm2_to_radps2,
            drag_torque_coefficient=float(raw['drag_torque_coefficient_nm_per_rpm2'])
            * rpm2_to_radps2,
            arm_length=float(raw['arm_length_m']),
            inertia=tuple(float(v) for v in raw['inertia_kgm2']),
            rotor_inertia=float(raw['rotor_inertia_kgm2']),
            translational_drag=tuple(float(v) for v in raw['translational_drag_n_per_mps']),
            rotational_drag=tuple(float(v) for v in raw['rotational_drag_nm_per_rad2ps2']),
            motor_bandwidth=float(raw['motor_bandwidth_radps']),
            motor_gain=float(raw['motor_gain']),
            motor_speed_max=float(raw['motor_speed_max_rpm']) / RPM_PER_RADPS,
            motor_speed_min=float(raw['motor_speed_min_rpm']) / RPM_PER_RADPS,
            body_radius=float(raw['body_radius_m']),
        )
        airframe = cls(**values)
        airframe.validate()
        return airframe

    def validate(self) -> None:
        """Raise ValueError on a physically meaningless value."""
        positive = {
            'mass': self.mass, 'gravity': self.gravity,
            'thrust_coefficient': self.thrust_coefficient,
            'drag_torque_coefficient': self.drag_torque_coefficient,
            'arm_length': self.arm_length, 'motor_bandwidth': self.motor_bandwidth,
            'motor_gain': self.motor_gain, 'motor_speed_max': self.motor_speed_max,
        }
        for name, value in positive.items():
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'airframe {name} must be finite and > 0, got {value}')
        if any(not (math.isfinite(v) and v > 0.0) for v in self.inertia):
            raise ValueError(f'airframe inertia must be > 0, got {self.inertia}')
        if not 0.0 <= self.motor_speed_min < self.motor_speed_max:
            raise ValueError('airframe needs 0 <= motor_speed_min < motor_speed_max')


def read_yaml_mapping(path: str | Path, what: str) -> dict:
    """The top-level mapping of a YAML file; ValueError naming ``what`` and the reason.

    A missing or unreadable file, a syntax error or a file that is not a mapping all become
    ValueError, so that a node rejects it with the reason instead of crashing.
    """
    try:
        with open(path, encoding='utf-8') as stream:
            raw = yaml.safe_load(stream)
    except OSError as error:
        raise ValueError(f'cannot read {what} {path}: {error.strerror or error}') from error
    except yaml.YAMLError as error:
        raise ValueError(f'{what} {path} is not valid YAML: {error}') from error
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise ValueError(f'{what} {path} must be a mapping, got {type(raw).__name__}')
    return raw


def load_airframe(path: str | Path | None = None, section: str = 'truth') -> Airframe:
    """Load ``section`` ('truth' or 'nominal') of an airframe YAML (default: the package's).

    Raises:
        ValueError: a missing or malformed file or section, or an invalid value.

    """
    if section not in ('truth', 'nominal'):
        raise ValueError(f"airframe section must be 'truth' or 'nominal', got {section!r}")
    path = Path(path) if path else default_config_dir() / 'airframe.yaml'
    raw = read_yaml_mapping(path, 'airframe file')
    if not isinstance(raw.get(section), dict):
        raise ValueError(f'airframe file {path} has no {section!r} section')
    try:
        return Airframe.from_dict(raw[section])
    except (KeyError, TypeError) as error:
        raise ValueError(f'airframe file {path}, section {section!r}: bad or missing '
                         f'entry {error}') from error
