"""State estimator: the paper's 8-state EKF (Sec 4.4, Eqs 43-46) plus a horizontal filter.

Both are driven by the thrusts of the measured rotor speeds.

Design (docs/estimation.md has the derivation and the choice of Q and R):

* Attitude/altitude filter (the EKF update of filterpy's ``ExtendedKalmanFilter``, written
  out in ``ekf_update``), 12 states::

      x_a = [phi, phi_dot, theta, theta_dot, psi, psi_dot, z, z_dot,  d_p, d_q, d_r, d_z]
             ^ the paper's 8 states (Eq 44 order)                       ^ disturbances

  d_p, d_q, d_r [rad/s^2, body FLU] are unmodelled angular accelerations and d_z [m/s^2]
  an unmodelled vertical acceleration (random walks). They absorb model error and, after
  a propeller fault, the torque the lost thrust no longer produces.
  Prediction (Eq 43 with the nonlinear model): body rates from the Euler rates, the
  rotational model of Eq 2 with the nominal airframe (omega x I omega + torques of Eq 7
  from b Omega^2 of the measured rotor speeds, averaged over the step under the motor lag),
  the Euler kinematics for the angles, and Eq 1's vertical row for z. The covariance uses
  the paper's F (blocks [[1, Ts], [0, 1]]) extended by the disturbance columns.
  Measurements: AHRS attitude (phi, theta, psi), gyro (p, q, r, through the nonlinear
  h = W^-1(phi, theta) * euler_rates and its Jacobian), altimeter z, GNSS vertical
  velocity. NaN components are dropped from the update (flagged), not fused.

* Fault-onset gate: a propeller fault is a torque step, which the random-walk model of d
  would follow only slowly. When a gyro innovation exceeds ``onset_gate_sigma`` standard
  deviations, the filter adds an angular-acceleration onset variance to that axis'
  disturbance before updating (as if process noise of that size had entered during the
  last step), so the rate estimate takes the measured jump within the same sample and d
  takes the new acceleration. Outside such events the gyro is weighted by the model and
  the estimate is far smoother than the raw gyro.

* Turbulence-adaptive disturbance walk (docs/fdi.md, "In wind"): the one-step residual of
  the estimate's own roll and pitch rates against the model, r = dw - Ts I^-1 (tau - w x Iw),
  has a running mean and a running variance V (``turbulence_samples``, 3 s). Turbulence makes
  the torque a rough random process whose increments per step are what V measures above
  the still-air noise floor: the walk variance of d_p, d_q is raised by
  max(0, V - floor^2) / Ts^3 (the walk whose one-step increment Ts q Ts^2 gives that rate
  variance), so the filter follows the disturbance instead of lagging it and snapping to
  the gyro through the onset gate (one-sample rate jumps a fault detector takes for a
  loss). In still air V stays below ``turbulence_floor_std``^2 and Q is the configured
  one, to the bit.

* Horizontal filter (filterpy's ``KalmanFilter`` update, the same ``ekf_update``), 6 states
  ``[x, vx, bx, y, vy, by]`` [m, m/s, m/s^2, map]: driven by the thrust direction (Eq 1,
  nominal, from the attitude filter), b the acceleration bias, corrected by GNSS position
  and velocity.

Size: over ~500 lines because the two filters share one update (ekf_update), one
configuration and one output covariance; splitting them would duplicate it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
from scipy.linalg import inv as scipy_inv

from quadftc_ros.core.airframe import Airframe
from quadftc_ros.core.compiled_ekf import DONE, compiled_step
from quadftc_ros.core.frames import (
    body_rates_from_euler_rates,
    euler_from_quat,
    euler_rates_from_body_rates,
    quat_from_euler,
    quat_normalize,
    rotation_matrix_from_euler,
    vector_norm,
    wrap_angle,
)
from quadftc_ros.core.param_files import load_node_parameters
from quadftc_ros.core.rotors import allocation_matrix
from quadftc_ros.core.types import EstimatedState, SensorSample

__all__ = ['EkfConfig', 'Estimator', 'load_ekf_config', 'ekf_update', 'output_covariances',
           'ATTITUDE_STATE_NAMES', 'HORIZONTAL_STATE_NAMES']

#: Order of the attitude/altitude filter state (the first eight are the paper's Eq 44).
ATTITUDE_STATE_NAMES = ('phi', 'phi_dot', 'theta', 'theta_dot', 'psi', 'psi_dot', 'z',
                        'z_dot', 'd_p', 'd_q', 'd_r', 'd_z')
#: Order of the horizontal filter state.
HORIZONTAL_STATE_NAMES = ('x', 'vx', 'bx', 'y', 'vy', 'by')

_ANGLE = (0, 2, 4)      # phi, theta, psi
_RATE = (1, 3, 5)       # their time derivatives
_DIST = (8, 9, 10)      # d_p, d_q, d_r
_Z, _VZ, _DZ = 6, 7, 11
_NA = 12
#: Pitch is kept inside +-85 deg: the Euler kinematics are singular at +-90 deg, and a
#: vehicle beyond that is tumbling (the output is then flagged by the divergence guard).
_PITCH_LIMIT = math.radians(85.0)
#: A state variance beyond this means the filter has diverged: it restarts from the sample.
_MAX_VARIANCE = 1.0e6
#: Filter steps after a (re)start whose rate residual is not taken for turbulence (the
#: filter's own transient: 0.5 s at 100 Hz), and samples of it needed before it is used.
_TURBULENCE_SETTLE_STEPS = 0
_TURBULENCE_MIN_SAMPLES = 10
#: Each sample's deviation enters V clipped to this many times the floor.
_TURBULENCE_CLIP = 2.5
#: True once the compiled step has run in this process (Estimator._load_kernel).
_KERNEL_LOADED = False


@dataclass(frozen=True)
class EkfConfig:
    """Noise model and limits of the estimator (config/ekf.yaml, docs/estimation.md).

    Attributes:
        max_dt: a gap longer than this [s] is predicted across but flagged stale.
        gyro_std: gyro noise sigma [rad/s] (R).
        attitude_std: AHRS roll/pitch noise sigma [rad] (R).
        yaw_std: AHRS yaw noise sigma [rad] (R).
        altimeter_std: altimeter noise sigma [m] (R).
        position_std: GNSS horizontal position noise sigma [m] (R).
        velocity_std: GNSS horizontal velocity noise sigma [m/s] (R).
        vertical_velocity_std: GNSS vertical velocity noise sigma [m/s] (R).
        angular_accel_std: white angular-acceleration noise on the rate rows [rad/s^2] (Q).
        disturbance_walk_std: random walk of d_p, d_q, d_r [rad/s^2 per sqrt(s)] (Q).
        vertical_accel_std: white vertical acceleration noise [m/s^2] (Q).
        vertical_disturbance_walk_std: random walk of d_z [m/s^2 per sqrt(s)] (Q).
        horizontal_accel_std: white horizontal acceleration noise [m/s^2] (Q).
        horizontal_bias_walk_std: random walk of bx, by [m/s^2 per sqrt(s)] (Q).
        onset_gate_sigma: gyro innovation [sigmas] above which a torque onset is assumed.
        onset_accel_std: angular-acceleration onset sigma added then [rad/s^2].
        initial_angle_std, initial_rate_std, initial_position_std, initial_velocity_std,
        initial_disturbance_std: initial covariance [rad, rad/s, m, m/s, rad/s^2].
        max_blind_steps: steps without any gyro sample after which the output is invalid.
        turbulence_floor_std: still-air level of the rates' one-step model residual
            [rad/s per step]; above it the disturbance walk grows (module docstring).
        turbulence_samples: time constant of its running variance [steps].

    """

    max_dt: float = 0.1
    gyro_std: float = 0.003
    attitude_std: float = 0.005
    yaw_std: float = 0.005
    altimeter_std: float = 0.01
    position_std: float = 0.02
    velocity_std: float = 0.02
    vertical_velocity_std: float = 0.02
    angular_accel_std: float = 0.005
    disturbance_walk_std: float = 0.02
    vertical_accel_std: float = 0.05
    vertical_disturbance_walk_std: float = 0.2
    horizontal_accel_std: float = 0.1
    horizontal_bias_walk_std: float = 0.1
    onset_gate_sigma: float = 4.5
    onset_accel_std: float = 100.0
    initial_angle_std: float = 0.05
    initial_rate_std: float = 0.05
    initial_position_std: float = 0.5
    initial_velocity_std: float = 0.2
    initial_disturbance_std: float = 0.5
    max_blind_steps: int = 10
    turbulence_floor_std: float = math.radians(0.4)
    turbulence_samples: int = 300

    def __post_init__(self) -> None:
        for item in fields(self):
            value = getattr(self, item.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f'EkfConfig.{item.name} must be finite and > 0, got {value!r}')

    @classmethod
    def from_dict(cls, raw: dict) -> EkfConfig:
        """Build from a mapping of field names (unknown keys raise ValueError)."""
        names = {item.name for item in fields(cls)}
        unknown = set(raw) - names
        if unknown:
            raise ValueError(f'unknown EkfConfig keys: {sorted(unknown)}')
        return cls(**{key: (int(v) if key in ('max_blind_steps', 'turbulence_samples')
                            else float(v))
                      for key, v in raw.items()})


def load_ekf_config(path: str | Path | None = None) -> EkfConfig:
    """EkfConfig from the ``/ekf: ros__parameters:`` section of config/ekf.yaml (or ``path``).

    The node's own keys (topics, timeouts) are ignored.
    """
    names = {item.name for item in fields(EkfConfig)}
    params = load_node_parameters('ekf', path)
    return EkfConfig.from_dict({k: v for k, v in params.items() if k in names})


def _wrap_residual(a: np.ndarray, b: np.ndarray, angle_rows: list[int]) -> np.ndarray:
    """Measurement residual a - b with the roll and yaw components wrapped to [-pi, pi)."""
    y = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    flat = y.reshape(-1)
    for row in angle_rows:
        flat[row] = wrap_angle(float(flat[row]))
    return y


def ekf_update(x: np.ndarray, P: np.ndarray, y: np.ndarray, H: np.ndarray, R: np.ndarray,
               identity: np.ndarray, inv) -> tuple[np.ndarray, np.ndarray]:
    """One (extended) Kalman measurement update in Joseph form; returns (x+, P+).

    Args:
        x: prior state (n, 1).
        P: prior covariance (n, n).
        y: innovation z - h(x) (m, 1), already wrapped where it is an angle.
        H: measurement Jacobian (m, n).
        R: measurement covariance (m, m).
        identity: the n x n identity.
        inv: the matrix inverse to use for S.

    The operations and their order are exactly those of filterpy's
    ``ExtendedKalmanFilter.update`` (``inv`` = scipy.linalg.inv) and
    ``KalmanFilter.update`` (``inv`` = numpy.linalg.inv), so the results are bit-identical to
    them (test_ekf checks this); what is left out is their per-call bookkeeping (callbacks,
    a deep copy of z, the likelihood caches), which cost more than the arithmetic.

    Raises:
        ValueError, numpy.linalg.LinAlgError: from ``inv`` on a non-finite or singular S.

    """
    PHT = np.dot(P, H.T)
    S = np.dot(H, PHT) + R
    K = PHT.dot(inv(S))
    x = x + np.dot(K, y)
    I_KH = identity - np.dot(K, H)
    P = np.dot(I_KH, P).dot(I_KH.T) + np.dot(K, R).dot(K.T)
    return x, P


def _euler_from_quat_normalized(qw: float, qx: float, qy: float, qz: float
                                ) -> tuple[float, float, float]:
    """euler_from_quat(quat_normalize(q)) for a valid q, without the array round trips."""
    norm = vector_norm((qw, qx, qy, qz))
    if not math.isfinite(norm) or norm < 1e-12:
        raise ValueError(f'cannot normalise quaternion {[qw, qx, qy, qz]}')
    return euler_from_quat((qw / norm, qx / norm, qy / norm, qz / norm))


class _Filter:
    """State of one Kalman filter: x (n, 1), P (n, n), the last F, and the identity."""

    def __init__(self, dim_x: int) -> None:
        self.x = np.zeros((dim_x, 1))
        self.P = np.eye(dim_x)
        self.F = np.eye(dim_x)
        self.identity = np.eye(dim_x)


class Estimator:
    """The project's estimator (paper Sec 4.4), one ``update`` per sensor step.

    Args:
        config: noise model and limits.
        airframe: the NOMINAL airframe (what the estimator believes).

    """

    def __init__(self, config: EkfConfig, airframe: Airframe) -> None:
        self._config = config
        self._airframe = airframe
        self._inertia = np.array(airframe.inertia, dtype=float)
        self._inertia_list = self._inertia.tolist()
        self._allocation = allocation_matrix(airframe)
        self._drag_xy = np.asarray(airframe.translational_drag[:2], dtype=float).tolist()
        self._att = _Filter(_NA)
        self._hor = _Filter(6)
        self._hor_H = np.zeros((4, 6))
        self._hor_H[0, 0] = self._hor_H[1, 3] = self._hor_H[2, 1] = self._hor_H[3, 4] = 1.0
        # The compiled step (core/compiled_ekf.py; None without numba or with
        # QUADFTC_JIT=0) and its constants, the same floats as above.
        self._kernel = compiled_step()
        self._kernel_model = np.array([airframe.thrust_coefficient, *self._inertia_list,
                                       airframe.mass, airframe.gravity, *self._drag_xy,
                                       _PITCH_LIMIT], dtype=float)
        self._t: float | None = None
        self._thrusts: list[float] | None = None
        self._blind_steps = 0
        self.onset_events = 0          #: number of fault-onset gate activations so far
        self.rejected_components = 0   #: NaN measurement components dropped so far
        self.stale_steps = 0           #: updates whose dt exceeded max_dt
        self.divergence_resets = 0     #: restarts after the filter diverged
        self._pending: EstimatedState | None = None
        self._set_noise_model()
        self.reset()
        if self._kernel is not None and not _KERNEL_LOADED:
            self._load_kernel()

    def _load_kernel(self) -> None:
        """Call the compiled step once on a level hover, result discarded (nothing changes).

        numba compiles, or loads from its disk cache, on the first call: here that happens
        when the first estimator of the process is built (~0.5 s from the cache) rather
        than inside the first filter step of a flight (a node's first sample).
        """
        global _KERNEL_LOADED
        dt = 0.01
        F, Q = self._attitude_model(dt)
        Fh, Qh = self._horizontal_model(dt)
        hover = np.full(4, self._airframe.hover_thrust_per_motor)
        level, zero = np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3)
        self._kernel(self._att.x, self._att.P, self._hor.x, self._hor.P, F, Q, Fh, Qh, dt,
                     hover, hover.copy(), np.array(self._lag_factors(dt)), self._allocation,
                     self._kernel_model, level, zero, zero.copy(), zero.copy(), self._att_R,
                     self._att.identity, self._hor_H, self._hor_R, self._hor.identity,
                     self._kernel_gate)
        _KERNEL_LOADED = True

    @property
    def config(self) -> EkfConfig:
        """The noise model in use."""
        return self._config

    def set_config(self, config: EkfConfig) -> None:
        """Swap the noise model (Q, R, gate) without touching the state (live tuning)."""
        self._config = config
        self._set_noise_model()

    def _set_noise_model(self) -> None:
        """R of both filters and the per-dt caches of F and Q (they depend on the config)."""
        cfg = self._config
        self._hor_R = np.diag([cfg.position_std**2] * 2 + [cfg.velocity_std**2] * 2)
        self._att_r_diag = np.array([cfg.attitude_std, cfg.attitude_std, cfg.yaw_std,
                                     cfg.gyro_std, cfg.gyro_std, cfg.gyro_std,
                                     cfg.altimeter_std, cfg.vertical_velocity_std])**2
        self._att_R = np.diag(self._att_r_diag)
        self._kernel_gate = np.array([cfg.gyro_std**2, cfg.onset_gate_sigma**2,
                                      cfg.onset_accel_std**2])
        # dt -> (F, Q) of each filter and the lag-mean factors; in lockstep dt takes only a
        # few distinct values (k Ts differences rounded), so this stays small.
        self._att_model: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._hor_model: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._lag_model: dict[float, tuple[float, float, float]] = {}

    @property
    def disturbance(self) -> np.ndarray:
        """Estimated unmodelled angular acceleration [d_p, d_q, d_r] [rad/s^2, body FLU]."""
        return self._att.x[list(_DIST), 0].copy()

    @property
    def attitude_state(self) -> np.ndarray:
        """The 12-vector x_a (order ATTITUDE_STATE_NAMES)."""
        return self._att.x[:, 0].copy()

    @property
    def attitude_covariance(self) -> np.ndarray:
        """12x12 covariance of x_a."""
        return self._att.P.copy()

    @property
    def horizontal_covariance(self) -> np.ndarray:
        """6x6 covariance of x_h."""
        return self._hor.P.copy()

    def reset(self, initial: EstimatedState | None = None) -> None:
        """Forget everything and start again.

        With ``initial`` the filter starts there (covariance from the config's initial
        sigmas); without, it starts from the first sample's measurements.
        """
        cfg = self._config
        self._t = None
        self._thrusts = None
        self._blind_steps = 0
        self._pending = initial
        angle_var, rate_var = cfg.initial_angle_std**2, cfg.initial_rate_std**2
        diag = np.zeros(_NA)
        diag[list(_ANGLE)] = angle_var
        diag[list(_RATE)] = rate_var
        diag[_Z], diag[_VZ] = cfg.initial_position_std**2, cfg.initial_velocity_std**2
        diag[list(_DIST)] = cfg.initial_disturbance_std**2
        diag[_DZ] = cfg.initial_disturbance_std**2
        self._att.x = np.zeros((_NA, 1))
        self._att.P = np.diag(diag)
        self._hor.x = np.zeros((6, 1))
        self._hor.P = np.diag([cfg.initial_position_std**2, cfg.initial_velocity_std**2,
                               cfg.initial_disturbance_std**2] * 2)
        # Turbulence statistics of the roll/pitch rate residual (module docstring).
        self._turb_rates: tuple[float, float, float] | None = None  # previous gyro [rad/s]
        self._turb_bias = (0.0, 0.0)  # running mean of the roll, pitch residual
        self._turb_var = (0.0, 0.0)   # running variance of it
        self._turb_count = 0
        self._turb_steps = 0
        self._turb_walk: np.ndarray | None = None  # extra walk variance [(rad/s^2)^2/s]

    @property
    def turbulence_walk(self) -> np.ndarray:
        """Extra walk variance of d_p, d_q now in use [(rad/s^2)^2 / s] (0: still air)."""
        return np.zeros(2) if self._turb_walk is None else self._turb_walk.copy()

    def _track_turbulence(self, dt: float, torque: np.ndarray, gyro) -> None:
        """Update the rate residual's statistics and the walk it asks for (docstring).

        Args:
            dt: the step [s].
            torque: mean roll, pitch torque of the step's measured rotor speeds [N m].
            gyro: the sample's gyro [rad/s, FLU] (the raw measurement: a statistic of the
                filter's own rates would depend on the walk it sets).

        """
        # Floats, not 2-vectors: this runs every step, and numpy's per-call cost was 30 us
        # of it; the same IEEE operations in the same order, so the same bits.
        try:
            gx, gy, gz = (float(v) for v in gyro)
        except (TypeError, ValueError):
            gx = gy = gz = math.nan
        previous = self._turb_rates
        self._turb_rates = (gx, gy, gz)
        self._turb_steps += 1
        if previous is None or not (math.isfinite(gx) and math.isfinite(gy)
                                    and math.isfinite(gz)) \
                or self._turb_steps <= _TURBULENCE_SETTLE_STEPS:
            return  # the start (or restart) transient of the filter is no turbulence
        cfg = self._config
        ixx, iyy, izz = self._inertia_list
        p, q, r = previous
        tx, ty = float(torque[0]), float(torque[1])
        res_x = gx - p - dt * (tx / ixx + (iyy - izz) * q * r / ixx)
        res_y = gy - q - dt * (ty / iyy + (izz - ixx) * p * r / iyy)
        self._turb_count += 1
        n = self._turb_count
        bias_x, bias_y = self._turb_bias
        left_x, left_y = res_x - bias_x, res_y - bias_y
        self._turb_bias = (bias_x + left_x / min(n, 3), bias_y + left_y / min(n, 3))
        # A rotor fault is one step of the torque, turbulence many moderate ones: clipped,
        # a fault's step adds little to V (its one-sample 5-25 deg/s would raise the walk
        # for a second after every fault, in still air too).
        clip = _TURBULENCE_CLIP * cfg.turbulence_floor_std
        left_x = min(max(left_x, -clip), clip)
        left_y = min(max(left_y, -clip), clip)
        span = min(n, cfg.turbulence_samples)
        var_x, var_y = self._turb_var
        var_x = var_x + (left_x * left_x - var_x) / span
        var_y = var_y + (left_y * left_y - var_y) / span
        self._turb_var = (var_x, var_y)
        # What the gyro's own noise puts in a one-step difference less a running mean:
        # 2 sigma^2 (1 + 1/3) for white noise; the rest is unmodelled torque change.
        noise = 2.0 * cfg.gyro_std**2 * (4.0 / 3.0)
        floor = cfg.turbulence_floor_std**2
        excess_x, excess_y = var_x - noise - floor, var_y - noise - floor
        if n >= _TURBULENCE_MIN_SAMPLES and max(excess_x, excess_y) > 0.0:
            self._turb_walk = np.array([max(excess_x, 0.0), max(excess_y, 0.0)]) / dt**3
        else:
            self._turb_walk = None

    def _model_for(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(F, Q) of the attitude filter with the turbulence walk added (if any)."""
        F, Q = self._attitude_model(dt)
        if self._turb_walk is None:
            return F, Q
        Q = Q.copy()
        Q[_DIST[0], _DIST[0]] += float(self._turb_walk[0]) * dt
        Q[_DIST[1], _DIST[1]] += float(self._turb_walk[1]) * dt
        return F, Q

    # --- initialisation ---------------------------------------------------------------------

    def _initialise(self, sample: SensorSample) -> None:
        """Set the state from ``reset(initial)`` or else from the first sample."""
        x = np.zeros(_NA)
        xh = np.zeros(6)
        initial = self._pending
        if initial is not None:
            euler, rates = np.asarray(initial.euler, float), np.asarray(initial.euler_rates,
                                                                          float)
            position, velocity = np.asarray(initial.position, float), np.asarray(
                initial.velocity, float)
        else:
            euler = np.array(euler_from_quat(quat_normalize(sample.attitude)))
            gyro = np.nan_to_num(np.asarray(sample.gyro, float))
            rates = euler_rates_from_body_rates(euler[0], euler[1], gyro)
            position = np.nan_to_num(np.asarray(sample.position, float))
            velocity = np.nan_to_num(np.asarray(sample.velocity, float))
        x[list(_ANGLE)] = euler
        x[list(_RATE)] = rates
        x[_Z], x[_VZ] = position[2], velocity[2]
        xh[0], xh[1], xh[3], xh[4] = position[0], velocity[0], position[1], velocity[1]
        self._att.x = x.reshape(-1, 1)
        self._hor.x = xh.reshape(-1, 1)
        self._pending = None

    # --- model ------------------------------------------------------------------------------

    def _thrusts_from_speeds(self, motor_speeds) -> list[float]:
        """B Omega^2 [N] with the nominal b; non-finite speeds keep the previous thrust."""
        speeds = motor_speeds if isinstance(motor_speeds, np.ndarray) \
            else np.asarray(motor_speeds, dtype=float)
        if speeds.shape != (4,):
            raise ValueError(f'motor_speeds must have 4 entries, got shape {speeds.shape}')
        b = self._airframe.thrust_coefficient
        thrusts = [b * (s * s) for s in speeds.tolist()]
        if not all(math.isfinite(v) for v in thrusts):
            previous = self._thrusts if self._thrusts is not None else [
                self._airframe.hover_thrust_per_motor] * 4
            thrusts = [v if math.isfinite(v) else p
                       for v, p in zip(thrusts, previous, strict=True)]
        return thrusts

    def _mean_thrusts(self, dt: float, thrusts: list[float]) -> np.ndarray:
        """Mean rotor thrusts [N] over the last step, from the speeds measured at its ends.

        Between two samples a motor follows the first-order lag of Eq 5 towards a constant
        target: Omega(s) = c + g exp(-w0 s), with g and c fixed by the two measured speeds.
        The exact mean of b Omega^2 over the step is then b (c^2 + 2 c g m1 + g^2 m2) with
        m1, m2 the means of exp(-w0 s) and exp(-2 w0 s) (motors.lag_mean_square, written
        out here per rotor with the same operations). This removes most of the model error
        a zero-order hold of the speeds would leave while the motors accelerate.
        """
        b = self._airframe.thrust_coefficient
        settle, m1, m2 = self._lag_factors(dt)
        mean = []
        for before, after in zip(self._thrusts, thrusts, strict=True):
            speed_a = math.sqrt(max(before, 0.0) / b)
            speed_b = math.sqrt(max(after, 0.0) / b)
            gap = (speed_a - speed_b) / settle
            target = speed_a - gap
            mean.append(b * (target * target + 2.0 * target * gap * m1 + gap * gap * m2))
        return np.array(mean)

    def _lag_factors(self, dt: float) -> tuple[float, float, float]:
        """(settle, m1, m2) of ``_mean_thrusts`` for a step of dt [s] (cached per dt)."""
        lag = self._lag_model.get(dt)
        if lag is None:
            bandwidth = self._airframe.motor_bandwidth
            if not dt > 0.0:
                raise ValueError(f'elapsed time must be > 0, got {dt}')
            a = bandwidth * dt
            alpha = math.exp(-a)
            lag = (1.0 - math.exp(-bandwidth * dt), (1.0 - alpha) / a,
                   (1.0 - alpha * alpha) / (2.0 * a))
            if len(self._lag_model) < 64:
                self._lag_model[dt] = lag
        return lag

    def _attitude_model(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(F, Q) of the attitude filter for a step of dt [s] (cached per dt)."""
        model = self._att_model.get(dt)
        if model is not None:
            return model
        # Covariance: the paper's F (Eq 44) plus the disturbance columns.
        F = np.eye(_NA)
        for angle, rate, dist in zip(_ANGLE, _RATE, _DIST, strict=False):
            F[angle, rate] = dt
            F[rate, dist] = dt
            F[angle, dist] = 0.5 * dt * dt
        F[_Z, _VZ] = dt
        F[_VZ, _DZ] = dt
        F[_Z, _DZ] = 0.5 * dt * dt
        cfg = self._config
        Q = np.zeros((_NA, _NA))
        for angle, rate, dist in zip(_ANGLE, _RATE, _DIST, strict=False):
            _add_white_accel(Q, angle, rate, cfg.angular_accel_std**2, dt)
            Q[dist, dist] = cfg.disturbance_walk_std**2 * dt
        _add_white_accel(Q, _Z, _VZ, cfg.vertical_accel_std**2, dt)
        Q[_DZ, _DZ] = cfg.vertical_disturbance_walk_std**2 * dt
        F.flags.writeable = Q.flags.writeable = False
        if len(self._att_model) < 64:
            self._att_model[dt] = (F, Q)
        return F, Q

    def _horizontal_model(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(F, Q) of the horizontal filter for a step of dt [s] (cached per dt)."""
        model = self._hor_model.get(dt)
        if model is not None:
            return model
        m = self._airframe.mass
        F = np.eye(6)
        cfg = self._config
        Q = np.zeros((6, 6))
        for axis, offset in enumerate((0, 3)):
            pos, vel, bias = offset, offset + 1, offset + 2
            F[pos, vel] = dt
            F[vel, vel] = 1.0 - dt * self._drag_xy[axis] / m
            F[vel, bias] = dt
            F[pos, bias] = 0.5 * dt * dt
            _add_white_accel(Q, pos, vel, cfg.horizontal_accel_std**2, dt)
            Q[bias, bias] = cfg.horizontal_bias_walk_std**2 * dt
        F.flags.writeable = Q.flags.writeable = False
        if len(self._hor_model) < 64:
            self._hor_model[dt] = (F, Q)
        return F, Q

    def _predict_attitude(self, dt: float, wrench: np.ndarray) -> None:
        """Eq 43 with the nonlinear model (Eq 1 z-row, Eq 2 nominal, Euler kinematics).

        Written out in scalars (3-vectors and quaternions in closed form) with the same
        operations, in the same order, as the vector form (frames.py), so it is equal to
        it to the bit.
        """
        x = self._att.x[:, 0]
        phi, dphi, theta, dtheta, psi, dpsi, z, vz, d_p, d_q, d_r, d_z = x.tolist()
        u_z, u_phi, u_theta, u_psi = wrench.tolist()
        # omega = W^-1(phi, theta) euler_rates (frames.body_rates_from_euler_rates).
        sr, cr = math.sin(phi), math.cos(phi)
        sp, cp = math.sin(theta), math.cos(theta)
        p = dphi - sp * dpsi
        q = cr * dtheta + sr * cp * dpsi
        r = -sr * dtheta + cr * cp * dpsi
        ixx, iyy, izz = self._inertia_list
        hp, hq, hr = ixx * p, iyy * q, izz * r
        # Eq 2 without drag and gyroscopic terms (nominal): I w_dot = tau - w x I w, plus d.
        p_next = p + dt * ((u_phi - (q * hr - r * hq)) / ixx + d_p)
        q_next = q + dt * ((u_theta - (r * hp - p * hr)) / iyy + d_q)
        r_next = r + dt * ((u_psi - (p * hq - q * hp)) / izz + d_r)
        # The angles move by the rotation of the mean body rate over the step (exact for a
        # rate that is constant in the body). Integrating the Euler rates instead, with
        # W(phi, theta) frozen at the start of the step, errs by ~r dt |d(phi, theta)/dt|
        # per step: nothing in hover, but a bias that hides the coning of a vehicle
        # spinning at 20 rad/s on three rotors (docs/estimation.md).
        half_dt = 0.5 * dt
        tx, ty, tz = half_dt * (p + p_next), half_dt * (q + q_next), half_dt * (r + r_next)
        angle = vector_norm((tx, ty, tz))
        half = 0.5 * angle
        scale = math.sin(half) / angle if angle > 1e-12 else 0.5
        dw, dx, dy, dz = math.cos(half), tx * scale, ty * scale, tz * scale
        aw, ax, ay, az = quat_from_euler(phi, theta, psi).tolist()
        # attitude = quat_from_euler(euler) (x) delta (frames.quat_multiply).
        roll, pitch, yaw = _euler_from_quat_normalized(
            aw * dw - ax * dx - ay * dy - az * dz,
            aw * dx + ax * dw + ay * dz - az * dy,
            aw * dy - ax * dz + ay * dw + az * dx,
            aw * dz + ax * dy - ay * dx + az * dw)
        pitch = min(max(pitch, -_PITCH_LIMIT), _PITCH_LIMIT)
        # Euler rates of k from omega(k) (frames.euler_rates_from_body_rates).
        sr2, cr2 = math.sin(roll), math.cos(roll)
        cp2, tp2 = math.cos(pitch), math.tan(pitch)
        # Eq 1, vertical row: z_ddot = -g + (u_z/m) cos(theta) cos(phi) (+ d_z).
        m, g = self._airframe.mass, self._airframe.gravity
        a_z = -g + u_z / m * cr * cp + d_z
        x_next = np.array([
            roll, p_next + (q_next * sr2 + r_next * cr2) * tp2,
            pitch, q_next * cr2 - r_next * sr2,
            yaw, (q_next * sr2 + r_next * cr2) / cp2,
            z + dt * vz + 0.5 * dt * dt * a_z, vz + dt * a_z,
            d_p, d_q, d_r, d_z])
        F, Q = self._model_for(dt)
        att = self._att
        att.F = F
        att.x = x_next.reshape(-1, 1)
        att.P = F @ att.P @ F.T + Q

    def _predict_horizontal(self, dt: float, wrench: np.ndarray, euler) -> None:
        """Eq 1, horizontal rows (nominal drag), with the acceleration biases."""
        roll, pitch, yaw = euler
        # Third column of R(euler) (frames.rotation_matrix_from_euler), x and y rows.
        cr, sr = math.cos(roll), math.sin(roll)
        sp = math.sin(pitch)
        cy, sy = math.cos(yaw), math.sin(yaw)
        column = (cy * sp * cr + sy * sr, sy * sp * cr - cy * sr)
        m = self._airframe.mass
        u_z = float(wrench[0])
        x = self._hor.x[:, 0].tolist()
        for axis, offset in enumerate((0, 3)):
            pos, vel, bias = offset, offset + 1, offset + 2
            accel = u_z / m * column[axis] - self._drag_xy[axis] / m * x[vel] + x[bias]
            x[pos] += dt * x[vel] + 0.5 * dt * dt * accel
            x[vel] += dt * accel
        F, Q = self._horizontal_model(dt)
        hor = self._hor
        hor.F = F
        hor.x = np.array(x).reshape(-1, 1)
        hor.P = F @ hor.P @ F.T + Q

    # --- measurement model ------------------------------------------------------------------

    def _h(self, x: np.ndarray) -> np.ndarray:
        """h(x): [phi, theta, psi, p, q, r, z, z_dot] (Eq 45 with body-rate gyro rows)."""
        phi, dphi, theta, dtheta, psi, dpsi, z, vz = x[:8].tolist()
        p, q, r = body_rates_from_euler_rates(phi, theta, (dphi, dtheta, dpsi)).tolist()
        return np.array([phi, theta, psi, p, q, r, z, vz])

    def _h_jacobian(self, x: np.ndarray) -> np.ndarray:
        """dh/dx (8 x 12): identity rows except the gyro rows (W^-1 and its angle terms)."""
        phi, theta = float(x[0]), float(x[2])
        dtheta, dpsi = float(x[3]), float(x[5])
        sphi, cphi = math.sin(phi), math.cos(phi)
        sth, cth = math.sin(theta), math.cos(theta)
        H = np.zeros((8, _NA))
        H[0, 0] = H[1, 2] = H[2, 4] = H[6, _Z] = H[7, _VZ] = 1.0
        # p = phi_dot - sin(theta) psi_dot
        H[3, 1], H[3, 5], H[3, 2] = 1.0, -sth, -cth * dpsi
        # q = cos(phi) theta_dot + sin(phi) cos(theta) psi_dot
        H[4, 3], H[4, 5] = cphi, sphi * cth
        H[4, 0], H[4, 2] = -sphi * dtheta + cphi * cth * dpsi, -sphi * sth * dpsi
        # r = -sin(phi) theta_dot + cos(phi) cos(theta) psi_dot
        H[5, 3], H[5, 5] = -sphi, cphi * cth
        H[5, 0], H[5, 2] = -cphi * dtheta - sphi * cth * dpsi, -cphi * sth * dpsi
        return H

    def _attitude_measurement(self, sample: SensorSample) -> np.ndarray:
        """The 8-vector z_a; NaN where a sensor component is missing or invalid."""
        angles = (math.nan, math.nan, math.nan)
        q = np.asarray(sample.attitude, dtype=float)
        if q.shape == (4,):
            qw, qx, qy, qz = q.tolist()
            if all(math.isfinite(v) for v in (qw, qx, qy, qz)) \
                    and vector_norm((qw, qx, qy, qz)) > 1e-6:
                angles = _euler_from_quat_normalized(qw, qx, qy, qz)
        gyro = np.asarray(sample.gyro, dtype=float)
        if gyro.shape != (3,):
            raise ValueError(f'gyro must have 3 entries, got shape {gyro.shape}')
        return np.array([*angles, *gyro.tolist(),
                         float(np.asarray(sample.position, dtype=float)[2]),
                         float(np.asarray(sample.velocity, dtype=float)[2])])

    def _onset_inflation(self, z: np.ndarray, rows: list[bool], H: np.ndarray,
                         hx: np.ndarray) -> None:
        """Torque-onset gate: inflate d on axes whose gyro innovation is too large.

        ``hx`` is h(x) of the current state (the caller's, the state is the same).
        """
        cfg = self._config
        P = self._att.P
        y = (z[3:6] - hx[3:6]).tolist()
        for axis in range(3):
            row = 3 + axis
            if not rows[row]:
                continue
            h = H[row]
            s = float(h @ P @ h) + cfg.gyro_std**2
            if y[axis] * y[axis] > cfg.onset_gate_sigma**2 * s:
                # Process noise that would have entered d during the last step, propagated
                # through F: its column maps d into angle, rate and d itself.
                gamma = self._att.F[:, _DIST[axis]]
                P += cfg.onset_accel_std**2 * np.outer(gamma, gamma)
                self.onset_events += 1
        self._att.P = P

    # --- public step ------------------------------------------------------------------------

    def update(self, sample: SensorSample, motor_speeds: np.ndarray) -> EstimatedState:
        """One filter step at t = sample.t [s]: predict, then correct (Eqs 43-46).

        The prediction from the previous sample uses the thrusts b Omega^2 of
        ``motor_speeds`` [rad/s] (measured rotor speeds).

        Raises:
            ValueError: non-finite or non-increasing sample time, or wrong input shapes
                (the filter state is unchanged).

        """
        t = float(sample.t)
        if not math.isfinite(t):
            raise ValueError(f'sample time must be finite, got {t}')
        if self._t is not None and t <= self._t:
            raise ValueError(f'stale sample: t = {t} s is not after the last update '
                             f'({self._t} s)')
        thrusts = self._thrusts_from_speeds(motor_speeds)
        if self._t is None:
            if self._pending is None:
                q = np.asarray(sample.attitude, dtype=float)
                if not (np.all(np.isfinite(q)) and np.linalg.norm(q) > 1e-6):
                    raise ValueError('cannot initialise from a sample without a valid '
                                     'attitude')
            self._initialise(sample)
            self._t = t
            self._thrusts = thrusts
            self._correct(sample)
            return self._output(t)
        dt = t - self._t
        if dt > self._config.max_dt:
            self.stale_steps += 1
        wrench = self._allocation @ self._mean_thrusts(dt, thrusts)
        if self._kernel is not None:
            estimate = self._compiled_update(t, dt, thrusts, sample)
            if estimate is not None:
                self._track_turbulence(dt, wrench[1:3], sample.gyro)
                return estimate
        before = self._att.x[:, 0]
        phi0, theta0, psi0 = float(before[0]), float(before[2]), float(before[4])
        self._predict_attitude(dt, wrench)
        after = self._att.x[:, 0]
        euler_mid = (0.5 * (phi0 + float(after[0])), 0.5 * (theta0 + float(after[2])),
                     0.5 * (psi0 + float(after[4])))
        self._predict_horizontal(dt, wrench, euler_mid)
        self._t = t
        self._thrusts = thrusts
        try:
            self._correct(sample)
            healthy = self._healthy()
        except (ValueError, np.linalg.LinAlgError):
            healthy = False  # a non-finite or singular innovation covariance
        if not healthy:
            # Diverged (e.g. a tumble through the Euler singularity): restart from this
            # sample's measurements rather than publish garbage.
            self.divergence_resets += 1
            self.reset()
            self._initialise(sample)
            self._t = t
            self._thrusts = thrusts
            self._correct(sample)
        estimate = self._output(t)
        self._track_turbulence(dt, wrench[1:3], sample.gyro)
        return estimate

    def _compiled_update(self, t: float, dt: float, thrusts: list[float],
                         sample: SensorSample) -> EstimatedState | None:
        """The step as one compiled call (core/compiled_ekf.step_kernel), or None if it declined.

        Declined (nothing changed): a measurement that is not a float array of its shape,
        a NaN component, anything the kernel leaves to the general path. Otherwise the
        state, covariances, counters and output are those the general path would give,
        to the bit.
        """
        arrays = []
        for values, size in ((sample.attitude, 4), (sample.gyro, 3), (sample.position, 3),
                             (sample.velocity, 3)):
            if not (isinstance(values, np.ndarray) and values.dtype == np.float64
                    and values.shape == (size,)):
                return None
            arrays.append(values)
        F, Q = self._model_for(dt)
        Fh, Qh = self._horizontal_model(dt)
        att, hor = self._att, self._hor
        try:
            status, x, P, xh, Ph, onsets, out = self._kernel(
                att.x, att.P, hor.x, hor.P, F, Q, Fh, Qh, dt, np.array(self._thrusts),
                np.array(thrusts), np.array(self._lag_factors(dt)), self._allocation,
                self._kernel_model, *arrays, self._att_R, att.identity, self._hor_H,
                self._hor_R, hor.identity, self._kernel_gate)
        except (ValueError, ZeroDivisionError, np.linalg.LinAlgError):
            return None   # e.g. a singular S: the general path reproduces and handles it
        if status != DONE:
            return None
        att.x, att.P, att.F = x, P, F
        hor.x, hor.P, hor.F = xh, Ph, Fh
        self._t = t
        self._thrusts = thrusts
        self._blind_steps = 0
        self.onset_events += onsets
        return _Estimate(t=t, position=out[0:3], velocity=out[3:6], euler=out[6:9],
                         euler_rates=out[9:12], body_rates=out[12:15], valid=True,
                         covariance_source=(P, Ph))

    def _healthy(self) -> bool:
        """Finite state and bounded variances in both filters."""
        for kf in (self._att, self._hor):
            if not (np.isfinite(kf.x).all() and np.isfinite(kf.P).all()):
                return False
            if float(kf.P.diagonal().max()) > _MAX_VARIANCE:
                return False
        return True

    def _correct(self, sample: SensorSample) -> None:
        """Eqs 45-46 for both filters, with NaN components dropped."""
        z = self._attitude_measurement(sample)
        finite = np.isfinite(z)
        rows = finite.tolist()
        complete = all(rows)
        if not complete:
            self.rejected_components += rows.count(False)
        if rows[3] or rows[4] or rows[5]:
            self._blind_steps = 0
        else:
            self._blind_steps += 1
        att = self._att
        if complete or any(rows):
            H = self._h_jacobian(att.x[:, 0])
            hx = self._h(att.x[:, 0])
            self._onset_inflation(z, rows, H, hx)
            if complete:
                y = _wrap_residual(z.reshape(-1, 1), hx.reshape(-1, 1), [0, 2])
                R = self._att_R
            else:
                index = np.flatnonzero(finite)
                angle_rows = [int(np.searchsorted(index, i)) for i in (0, 2) if rows[i]]
                H = H[index]
                y = _wrap_residual(z[index].reshape(-1, 1), hx[index].reshape(-1, 1),
                                   angle_rows)
                R = np.diag(self._att_r_diag[index])
            x, P = ekf_update(att.x, att.P, y, H, R, att.identity, scipy_inv)
            x[0, 0] = wrap_angle(float(x[0, 0]))
            x[2, 0] = min(max(float(x[2, 0]), -_PITCH_LIMIT), _PITCH_LIMIT)
            x[4, 0] = wrap_angle(float(x[4, 0]))
            att.x = x
            att.P = 0.5 * (P + P.T)
        position, velocity = sample.position, sample.velocity
        zh = np.array([position[0], position[1], velocity[0], velocity[1]], dtype=float)
        rows_h = np.isfinite(zh)
        hor = self._hor
        if rows_h.all():
            zh = zh.reshape(-1, 1)
            H, R = self._hor_H, self._hor_R
        elif rows_h.any():
            self.rejected_components += int(np.count_nonzero(~rows_h))
            index = np.flatnonzero(rows_h)
            zh = zh[index].reshape(-1, 1)
            H, R = self._hor_H[index], self._hor_R[np.ix_(index, index)]
        else:
            self.rejected_components += 4
            return
        hor.x, hor.P = ekf_update(hor.x, hor.P, zh - np.dot(H, hor.x), H, R, hor.identity,
                                  np.linalg.inv)

    def _output(self, t: float) -> EstimatedState:
        """EstimatedState with nav_msgs-style 6x6 covariances (pose in map, twist in body).

        The covariances are built on first access (``_Estimate``): the node's message needs
        them, the controllers and the FDI do not.
        """
        x = self._att.x[:, 0]
        phi, dphi, theta, dtheta, psi, dpsi, z, vz = x[:8].tolist()
        x_h, vx_h, _, y_h, vy_h, _ = self._hor.x[:, 0].tolist()
        finite = all(math.isfinite(v) for v in (phi, dphi, theta, dtheta, psi, dpsi, z, vz,
                                                x_h, vx_h, y_h, vy_h)) \
            and bool(np.isfinite(x[8:]).all()) and bool(np.isfinite(self._hor.x).all())
        valid = finite and self._blind_steps <= self._config.max_blind_steps
        return _Estimate(t=t, position=np.array([x_h, y_h, z]),
                         velocity=np.array([vx_h, vy_h, vz]), euler=np.array([phi, theta, psi]),
                         euler_rates=np.array([dphi, dtheta, dpsi]),
                         body_rates=body_rates_from_euler_rates(phi, theta, (dphi, dtheta, dpsi)),
                         valid=valid, covariance_source=(self._att.P, self._hor.P))


def output_covariances(P: np.ndarray, Ph: np.ndarray, euler) -> tuple[np.ndarray, np.ndarray]:
    """(pose, twist) 6x6 covariances of nav_msgs/Odometry from both filters' covariances.

    Pose [x, y, z, roll, pitch, yaw] in map; twist [v (body), body rates]. The twist's
    velocity block is R^T Cov(v_map) R and its rate block W^-1 Cov(Euler rates) W^-T
    (the gyro rows of dh/dx restricted to the Euler-rate columns).
    """
    phi, theta, psi = (float(v) for v in euler)
    pose_cov = np.zeros((6, 6))
    pose_cov[0:2, 0:2] = Ph[_POS_H_ROWS, _POS_H_COLS]
    pose_cov[2:6, 2:6] = P[_POSE_ROWS, _POSE_COLS]
    vel_cov_map = np.zeros((3, 3))
    vel_cov_map[0:2, 0:2] = Ph[_VEL_H_ROWS, _VEL_H_COLS]
    vel_cov_map[2, 2] = P[_VZ, _VZ]
    rotation = rotation_matrix_from_euler(phi, theta, psi)
    sphi, cphi = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    jac = np.array([[1.0, 0.0, -sth], [0.0, cphi, sphi * cth], [0.0, -sphi, cphi * cth]])
    twist_cov = np.zeros((6, 6))
    twist_cov[:3, :3] = rotation.T @ vel_cov_map @ rotation
    twist_cov[3:, 3:] = jac @ P[_RATE_ROWS, _RATE_COLS] @ jac.T
    return pose_cov, twist_cov


class _Estimate(EstimatedState):
    """The estimator's EstimatedState: the 6x6 covariances are computed on first access.

    Only the message to /ekf/odom carries them; the headless loop never reads them, and
    building them was a tenth of the filter's cost. The filters' P arrays it keeps are
    never modified afterwards (each step makes new ones), so the values are those of
    step k whenever they are read. Assigning a covariance stores it as given.
    """

    def __init__(self, t, position, velocity, euler, euler_rates, body_rates,
                 pose_covariance=None, twist_covariance=None, valid=True, *,
                 covariance_source=None) -> None:
        self.t, self.position, self.velocity = t, position, velocity
        self.euler, self.euler_rates, self.body_rates = euler, euler_rates, body_rates
        self.valid = valid
        self._source = covariance_source
        self._pose = pose_covariance
        self._twist = twist_covariance

    def _fill(self) -> None:
        self._pose, self._twist = output_covariances(*self._source, self.euler)
        self._source = None

    @property
    def pose_covariance(self) -> np.ndarray:
        """6x6 pose covariance [x, y, z, roll, pitch, yaw] (map)."""
        if self._pose is None:
            self._fill()
        return self._pose

    @pose_covariance.setter
    def pose_covariance(self, value) -> None:
        if self._twist is None and self._source is not None:
            self._fill()
        self._pose = value

    @property
    def twist_covariance(self) -> np.ndarray:
        """6x6 twist covariance [vx, vy, vz (body), p, q, r]."""
        if self._twist is None:
            self._fill()
        return self._twist

    @twist_covariance.setter
    def twist_covariance(self, value) -> None:
        if self._pose is None and self._source is not None:
            self._fill()
        self._twist = value


def _block_index(rows) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays that pick the square block rows x rows (what np.ix_ would build)."""
    index = np.asarray(rows)
    return index[:, None], index[None, :]


_POS_H_ROWS, _POS_H_COLS = _block_index([0, 3])
_VEL_H_ROWS, _VEL_H_COLS = _block_index([1, 4])
_POSE_ROWS, _POSE_COLS = _block_index([_Z, *_ANGLE])
_RATE_ROWS, _RATE_COLS = _block_index(list(_RATE))


def _add_white_accel(Q: np.ndarray, pos: int, vel: int, variance: float, dt: float) -> None:
    """Add a discrete white-noise acceleration block for a (position, rate) pair.

    ``variance`` is that of the acceleration [unit/s^2]^2, held over dt [s].
    """
    Q[pos, pos] += 0.25 * dt**4 * variance
    Q[pos, vel] += 0.5 * dt**3 * variance
    Q[vel, pos] += 0.5 * dt**3 * variance
    Q[vel, vel] += dt * dt * variance

