"""The sim node's parameter table and its mapping onto the core configuration (no rclpy).

Size: a parameter table (one ParamSpec per sim parameter) and its mapping onto the core, no
node logic.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from typing import Any

from quadftc_ros.core.airframe import Airframe, load_airframe
from quadftc_ros.core.headless import camera_from_values, sim_config_from_values
from quadftc_ros.core.live_limits import check_positions
from quadftc_ros.core.simulator import validate_motor_loss
from quadftc_ros.core.world import World, load_world
from quadftc_ros.nodes.common import ParamSpec

__all__ = ['SIM_PARAMETERS', 'LIVE_PARAMETERS', 'WIND_PARAMETERS', 'sim_config_from_parameters',
           'camera_from_parameters', 'check_sim_parameters']

S = ParamSpec
#: Every parameter of `sim` (config/sim.yaml mirrors these defaults).
SIM_PARAMETERS = (
    # Read-only: every step-driven node fixes its own ``lockstep`` at start-up, so a sim
    # switched alone mid-flight flies a graph that no longer answers it (issue 17.3: set
    # live on a lockstep graph it gave FAILSAFE, a crash and an EKF math domain error).
    S('mode', 'lockstep', 'lockstep: one step per motor command stamped with the current '
      'step; realtime: steps paced by the wall clock (fixed at start-up, as every '
      "node's lockstep)", choices=('lockstep', 'realtime'), read_only=True),
    S('paused', False, 'hold the current step (no stepping) until set false'),
    S('end_time', 0.0, 'the episode ends with the step at this time [s since reset]: it is '
      'published, then held (no later step until /sim/reset or a later end_time); 0 = no '
      'end', 0.0, 1e9),
    S('initial_position', [0.0, 0.0, 0.0], 'initial position [m, map]; above ground_height '
      'the vehicle starts level, at rest, rotors at hover speed', length=3),
    S('initial_yaw', 0.0, 'initial heading [rad]', -math.pi, math.pi),
    S('motor_loss', [0.0, 0.0, 0.0, 0.0], 'applied thrust loss f_i per motor [-], 1 = rotor '
      'lost; applied at the next physics step', 0.0, 1.0, length=4),
    S('fault_times', [-1.0], 'scheduled fault times [s since reset]; entries < 0 are unused '
      'placeholders'),
    S('fault_motors', [0], 'scheduled fault motors (1..4), parallel to fault_times'),
    S('fault_losses', [0.0], 'scheduled fault losses [-] in [0, 1], parallel to fault_times',
      0.0, 1.0),
    S('seed', 1, 'seed of the sensor-noise generator', 0, 2**31 - 1),
    S('physics_rate_hz', 1000.0, 'RK4 substep rate [Hz], an integer multiple of the output '
      'rate', 500.0, 20000.0),
    # Read-only: every node's step period (ts) is fixed at start-up to match it, and the
    # step index that keeps sim time running across a reset is counted in it.
    S('output_rate_hz', 100.0, 'output and command rate [Hz] (Ts = 1/rate)', 1.0, 1000.0,
      read_only=True),
    S('step_timeout', 0.5, 'lockstep: wall time to wait for a command before stepping with '
      'the last one [s]', 0.001, 3600.0),
    S('republish_period', 0.1, 'lockstep: while waiting, republish the current step every '
      'this [wall s]', 0.001, 60.0),
    S('status_period', 0.1, 'period of /sim/status [sim s] (also sent on events)', 0.01, 60.0),
    S('airframe_file', '', 'airframe YAML (truth section used); empty = the package default'),
    S('world', 'open_field', 'world name (config/worlds/NAME.yaml) or path'),
    S('noise_enabled', True, 'sensor noise on/off (biases always apply)'),
    S('gyro_noise_std', 0.003, 'gyro white noise [rad/s]', 0.0, 10.0),
    S('gyro_bias', [0.0, 0.0, 0.0], 'gyro bias [rad/s, FLU]', length=3),
    S('accel_noise_std', 0.05, 'accelerometer white noise [m/s^2]', 0.0, 100.0),
    S('accel_bias', [0.0, 0.0, 0.0], 'accelerometer bias [m/s^2, FLU]', length=3),
    S('attitude_noise_std', 0.005, 'attitude (AHRS) noise per axis [rad]', 0.0, 1.0),
    S('position_noise_std', 0.02, 'GNSS horizontal position noise [m]', 0.0, 100.0),
    S('position_bias', [0.0, 0.0, 0.0], 'position bias [m, map]', length=3),
    S('altitude_noise_std', 0.01, 'altimeter noise [m]', 0.0, 100.0),
    S('velocity_noise_std', 0.02, 'GNSS velocity noise [m/s]', 0.0, 100.0),
    S('camera_period', 0.2, 'camera image period [sim s]; 0 disables the camera', 0.0, 60.0),
    S('camera_width', 160, 'image width [pixels]', 8, 4096),
    S('camera_height', 120, 'image height [pixels]', 8, 4096),
    S('camera_fov_deg', 90.0, 'horizontal field of view [deg]', 10.0, 170.0),
    S('camera_noise_std', 4.0, 'image noise [grey levels]', 0.0, 100.0),
    # Wind (core/wind.py, docs/simulator.md "Wind"); the first three live like motor_loss.
    S('wind_speed', 0.0, 'mean wind speed [m/s]; applied from the next step', 0.0, 50.0,
      limit='wind_speed'),
    S('wind_direction_deg', 0.0, 'where the mean wind blows from [deg clockwise from north '
      '(map +y)]; applied from the next step', -360.0, 360.0),
    S('turbulence', 'none', 'Dryden turbulence of MIL-HDBK-1797 at low altitude (W20 15 / '
      '30 / 45 kt); applied from the next step',
      choices=('none', 'light', 'moderate', 'severe')),
    S('turbulence_speed_min', 2.0, 'floor of the speed the frozen turbulence passes the '
      'vehicle at [m/s] (the mean wind speed above it)', 0.1, 50.0),
    S('rotor_inflow', 0.0, 'first-order inflow coefficient k_v of each rotor, T = b W^2 - '
      'k_v W v_axial [N/((rad/s)(m/s))]; 0 = the paper\'s T = b W^2, 5.29e-4 = the S500 '
      'estimate (docs/simulator.md)', 0.0, 0.01),
    S('gust_times', [-1.0], 'scheduled 1-cosine gust start times [s since reset]; entries '
      '< 0 are unused placeholders'),
    S('gust_amplitudes', [0.0], 'gust peak speeds [m/s], parallel to gust_times', 0.0, 50.0,
      limit='wind_speed'),
    S('gust_durations', [1.0], 'gust durations [s] (rise and fall), parallel to gust_times',
      0.01, 600.0),
    S('gust_directions_deg', [0.0], 'where each gust blows from [deg clockwise from north], '
      'parallel to gust_times', -360.0, 360.0),
    S('battery_enabled', False, 'model the 4S battery (core/battery.py): its sag lowers the '
      'reachable rotor speed'),
    S('battery_capacity_ah', 5.0, 'battery capacity [A h]', 0.01, 1000.0),
    S('battery_initial_soc', 1.0, 'battery state of charge at reset [-]', 0.0, 1.0),
)

#: Parameters applied at once; every other one takes effect at the next /sim/reset.
LIVE_PARAMETERS = ('paused', 'end_time', 'motor_loss', 'step_timeout', 'republish_period',
                   'status_period', 'wind_speed', 'wind_direction_deg', 'turbulence')
#: The live wind parameters (Simulator.set_wind).
WIND_PARAMETERS = ('wind_speed', 'wind_direction_deg', 'turbulence')


# The mapping from parameter values to the simulator's and camera's configs is the headless
# setup's (core/headless.py, pure Python): one copy, so the graph's sim and a campaign's
# run are built by the same code.
sim_config_from_parameters = sim_config_from_values
camera_from_parameters = camera_from_values


def check_sim_parameters(values: Mapping[str, Any], changed: Collection[str] | None = None,
                         world: World | None = None) -> tuple[World, Airframe | None]:
    """The sim's whole-table rule: the parameter callback's and the runner's pre-launch check.

    Each value must already have passed its own ParamSpec (type, range, length); this checks
    what only the whole table can say: the fault schedule's arrays, the rates, the camera,
    the world and airframe files, and the initial position inside the world's extent and
    below the altitude ceiling (core/live_limits.py).

    Args:
        values: the complete candidate table {name: value}.
        changed: the names being changed (None: all of them, as before a launch); the world
            and airframe files are loaded only when named, the motor loss checked only then.
        world: the world in use, when ``world`` is not among ``changed``.

    Returns:
        (the world, the truth airframe if ``airframe_file`` was checked else None).

    Raises:
        ValueError: the reason (a missing file or key included).

    """
    names = set(values) if changed is None else set(changed)
    try:
        if world is None or 'world' in names:
            world = load_world(values['world'])
        sim_config_from_parameters(values, world.ground_z)
        camera_from_parameters({**values, 'camera_period': 1.0}, world)
        if 'motor_loss' in names:
            validate_motor_loss(list(values['motor_loss']))
        reason = check_positions('initial_position', values['initial_position'], world)
        if reason is not None:
            raise ValueError(reason)
        airframe = (load_airframe(values['airframe_file'] or None, 'truth')
                    if 'airframe_file' in names else None)
    except (OSError, KeyError) as error:
        raise ValueError(str(error)) from error
    return world, airframe
