"""One headless setup: a scenario flown by the graph's cores in one process, and its outcomes.

``run_headless(scenario)`` builds what the graph's nodes build from the same config files
(config/<node>.yaml, then the scenario's overrides, as ``Scenario.node_parameters`` maps
them): the simulator with its sensor noise and fault schedule, the EKF, the FDI (lockstep:
``hold_steps = 0``), the rate loop named by the scenario with the mixer and the three-rotor
law, the attitude and position loops, and the AELA supervisor with the sim node's camera
stage over the scenario's world (same frame steps, same per-frame seed rule
``[seed, 2, step]``, frame of step k-1 used at step k as the supervisor node does). It flies
the scenario's duration on core/closed_loop.ClosedLoop (the graph's step pipelining), or
until LANDED + ``end.settle_s`` after the touchdown, as the runner ends a run, and returns
one flat record of outcomes (``Outcome``).

The scenario is read duck-typed (the attributes of runner/scenario.Scenario), through
``HeadlessScenario``: that module imports rclpy (through the node parameter tables), this
one must not. The sim node's parameter -> SimConfig / camera mapping lives in
nodes/sim_params.py, also behind rclpy; ``sim_config_from_values`` and
``camera_from_values`` here are the same mapping (test/core/test_headless.py checks that
they agree with the node's), to be merged when the parameter tables leave rclpy (issue 18).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadftc_ros.core.airframe import Airframe, load_airframe
from quadftc_ros.core.battery import BatteryConfig
from quadftc_ros.core.camera import CameraConfig, DownwardCamera
from quadftc_ros.core.closed_loop import ClosedLoop, ClosedLoopLog, rms
from quadftc_ros.core.ekf import EkfConfig, Estimator
from quadftc_ros.core.fdi import FaultDetector, FdiConfig
from quadftc_ros.core.landing_site import CameraModel
from quadftc_ros.core.param_files import load_node_parameters
from quadftc_ros.core.references import REFERENCES
from quadftc_ros.core.sensors import SensorNoiseConfig
from quadftc_ros.core.simulator import FaultEvent, SimConfig, Simulator
from quadftc_ros.core.supervisor import LANDED, Supervisor, SupervisorConfig
from quadftc_ros.core.types import EstimatedState, FaultEstimate, Setpoint
from quadftc_ros.core.wind import Gust, WindConfig
from quadftc_ros.core.world import World, load_world

__all__ = ['HeadlessScenario', 'HeadlessRun', 'Outcome', 'OUTCOME_FIELDS', 'REFERENCES',
           'build_headless', 'fly_headless',
           'run_headless', 'sim_config_from_values', 'camera_from_values',
           'wind_config_from_values', 'battery_config_from_values',
           'PERSON_STANDOFF_M']

#: A touchdown closer than body radius + this to a person is a violation [m]
#: (bench/landing_campaign.py's rule).
PERSON_STANDOFF_M = 1.0
#: The sim checks the flown path against the world's shapes at 10 Hz (World.collision).
_COLLISION_CHECK_PERIOD_S = 0.1


@dataclass(frozen=True)
class HeadlessScenario:
    """What a headless run reads of a scenario (runner/scenario.Scenario's fields).

    Attributes:
        name: label. duration_s [s]. seed: sensor-noise seed (the sim's ``seed``).
        world: world name or path ('' = no world: no supervisor camera, no obstacles).
        initial_position [m, map]; initial_yaw [rad]. noise: sensor noise on/off.
        faults: ((t [s], motor 1..4, loss 0..1), ...). rate_loop: 'adaptive_ndi' or 'pid'.
        fdi_enabled: the fdi node runs and the rate loop / supervisor use it.
        mission: supervisor ``mission.*`` overrides. end_on_landed, settle_after_landed_s
        [s]: end settle_s after the touchdown once LANDED. parameters: {node: {name: value}}
        overrides on top of config/<node>.yaml. reference: '' (the supervisor flies the
        mission, as the graph) or a headless-only setpoint reference of REFERENCES (the
        benches' hover hold, circle manoeuvre, random steps): no supervisor then, and the
        case cannot be replayed through the graph (core/references.py).

    """

    name: str = 'scenario'
    duration_s: float = 30.0
    seed: int = 1
    world: str = 'open_field'
    initial_position: tuple[float, float, float] = (0.0, 0.0, 2.0)
    initial_yaw: float = 0.0
    noise: bool = True
    faults: tuple[tuple[float, int, float], ...] = ()
    rate_loop: str = 'adaptive_ndi'
    fdi_enabled: bool = True
    mission: Mapping[str, Any] = field(default_factory=dict)
    end_on_landed: bool = True
    settle_after_landed_s: float = 1.0
    parameters: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    reference: str = ''

    @classmethod
    def from_scenario(cls, scenario: Any) -> HeadlessScenario:
        """From a runner/scenario.Scenario (or any object with its attributes)."""
        return cls(
            name=str(getattr(scenario, 'label', scenario.name)),
            duration_s=float(scenario.duration_s), seed=int(scenario.seed),
            world=str(scenario.world),
            initial_position=tuple(float(v) for v in scenario.initial_position),
            initial_yaw=float(scenario.initial_yaw), noise=bool(scenario.noise),
            faults=tuple((float(f.t), int(f.motor), float(f.loss)) for f in scenario.faults),
            rate_loop=str(scenario.rate_loop), fdi_enabled=bool(scenario.fdi_enabled),
            mission=dict(scenario.mission), end_on_landed=bool(scenario.end_on_landed),
            settle_after_landed_s=float(scenario.settle_after_landed_s),
            parameters={k: dict(v) for k, v in scenario.parameters.items()})

    def replace(self, **changes: Any) -> HeadlessScenario:
        """A copy with ``changes`` applied (dataclasses.replace)."""
        return dataclasses.replace(self, **changes)

    def node_values(self, node: str) -> dict[str, Any]:
        """config/<node>.yaml's ros__parameters with this scenario's overrides on top.

        The same derivation as ``Scenario.node_parameters`` for the keys a headless run
        reads; the ``parameters`` overrides come last (they win, as in the graph).
        """
        values = copy.deepcopy(_config_values(node))
        if node == 'sim':
            values.update(
                seed=int(self.seed), initial_position=[float(v) for v in self.initial_position],
                initial_yaw=float(self.initial_yaw), noise_enabled=bool(self.noise),
                world=self.world, end_time=float(self.duration_s),
                fault_times=[float(t) for t, _, _ in self.faults] or [-1.0],
                fault_motors=[int(m) for _, m, _ in self.faults] or [0],
                fault_losses=[float(f) for _, _, f in self.faults] or [0.0])
        elif node == 'rate_controller':
            values.update(rate_controller=self.rate_loop, use_fdi=bool(self.fdi_enabled))
        elif node == 'supervisor':
            values.update(world=self.world, use_fdi=bool(self.fdi_enabled))
            for key, value in self.mission.items():
                values[key if key.startswith('mission') else f'mission.{key}'] = value
        values.update(self.parameters.get(node, {}))
        return values


@functools.cache
def _config_values(node: str) -> dict[str, Any]:
    """config/<node>.yaml's ros__parameters, read once per process.

    A campaign worker flies thousands of runs on the same files; parsing them cost 0.17 s
    a run.
    """
    return load_node_parameters(node)


def sim_config_from_values(values: Mapping[str, Any], ground_z: float = 0.0) -> SimConfig:
    """The sim node's parameter values -> validated SimConfig (the sim node uses this one too).

    Raises:
        ValueError: unequal fault arrays, a fault motor outside 1..4, an invalid config.

    """
    times, motors, losses = (list(values[k]) for k in ('fault_times', 'fault_motors',
                                                       'fault_losses'))
    if not len(times) == len(motors) == len(losses):
        raise ValueError('fault_times, fault_motors and fault_losses must have equal lengths, '
                         f'got {len(times)}, {len(motors)}, {len(losses)}')
    schedule = []
    for t, motor, loss in zip(times, motors, losses, strict=True):
        if t < 0.0:
            continue  # the node's placeholder for an empty schedule
        if int(motor) not in (1, 2, 3, 4):
            raise ValueError(f'fault_motors entries must be 1..4, got {motor}')
        schedule.append(FaultEvent(t=float(t), motor_index=int(motor) - 1, loss=float(loss)))
    noise = SensorNoiseConfig(
        enabled=bool(values['noise_enabled']),
        gyro_std=float(values['gyro_noise_std']), gyro_bias=tuple(values['gyro_bias']),
        accel_std=float(values['accel_noise_std']), accel_bias=tuple(values['accel_bias']),
        attitude_std=float(values['attitude_noise_std']),
        position_std=float(values['position_noise_std']),
        position_bias=tuple(values['position_bias']),
        altitude_std=float(values['altitude_noise_std']),
        velocity_std=float(values['velocity_noise_std']))
    config = SimConfig(
        wind=wind_config_from_values(values),
        battery=battery_config_from_values(values),
        physics_rate_hz=float(values['physics_rate_hz']),
        output_rate_hz=float(values['output_rate_hz']),
        initial_position=tuple(float(v) for v in values['initial_position']),
        initial_yaw=float(values['initial_yaw']), seed=int(values['seed']), noise=noise,
        fault_schedule=schedule, ground_height=float(ground_z))
    config.validate()
    return config


def wind_config_from_values(values: Mapping[str, Any]) -> WindConfig:
    """The sim's wind parameters -> WindConfig (absent keys: no wind, an older table).

    Raises:
        ValueError: unequal gust arrays or an invalid wind (WindConfig.validate).

    """
    times = [float(v) for v in values.get('gust_times', [-1.0])]
    arrays = [[float(v) for v in values.get(k, default)] for k, default in (
        ('gust_amplitudes', [0.0]), ('gust_durations', [1.0]), ('gust_directions_deg', [0.0]))]
    if not all(len(a) == len(times) for a in arrays):
        raise ValueError('gust_times, gust_amplitudes, gust_durations and gust_directions_deg '
                         'must have equal lengths, got '
                         f'{[len(times)] + [len(a) for a in arrays]}')
    gusts = tuple(Gust(t=t, amplitude=a, duration=d, direction_deg=g)
                  for t, a, d, g in zip(times, *arrays, strict=True) if t >= 0.0)
    wind = WindConfig(speed=float(values.get('wind_speed', 0.0)),
                      direction_deg=float(values.get('wind_direction_deg', 0.0)),
                      turbulence=str(values.get('turbulence', 'none')),
                      speed_min=float(values.get('turbulence_speed_min', 2.0)),
                      gusts=gusts, rotor_inflow=float(values.get('rotor_inflow', 0.0)))
    wind.validate()
    return wind


def battery_config_from_values(values: Mapping[str, Any]) -> BatteryConfig:
    """The sim's battery parameters -> BatteryConfig (absent keys: the battery off)."""
    battery = BatteryConfig(enabled=bool(values.get('battery_enabled', False)),
                            capacity_ah=float(values.get('battery_capacity_ah', 5.0)),
                            initial_soc=float(values.get('battery_initial_soc', 1.0)))
    battery.validate()
    return battery


def camera_from_values(values: Mapping[str, Any], world: World) -> DownwardCamera | None:
    """The sim node's camera from its parameter values (None when camera_period is 0)."""
    config = CameraConfig(width=int(values['camera_width']),
                          height=int(values['camera_height']),
                          fov_deg=float(values['camera_fov_deg']),
                          noise_std=float(values['camera_noise_std']),
                          period=float(values['camera_period']))
    config.validate()
    if config.period <= 0.0:
        return None
    return DownwardCamera(config, world, np.random.default_rng([int(values['seed']), 1]))


class _CameraSupervisor:
    """The supervisor node's step with the sim node's camera frames, for ClosedLoop.

    The sim renders a frame of the true pose on steps k with k % (period / Ts) == 0, its
    noise drawn from ``default_rng([seed, 2, k])``; the supervisor uses at step k the frame
    of step k - 1 (nodes/sim_outputs.py, nodes/supervisor.py).
    """

    def __init__(self, supervisor: Supervisor, sim: Simulator, camera: DownwardCamera | None,
                 seed: int, use_fdi: bool) -> None:
        self.core = supervisor
        self._sim = sim
        self._camera = camera
        self._seed = int(seed)
        self._use_fdi = use_fdi
        self._pending: np.ndarray | None = None
        self._model = None
        if camera is not None:
            fx, fy, cx, cy = camera.config.intrinsics
            self._model = CameraModel(camera.config.width, camera.config.height, fx, fy, cx, cy)
            self._every = max(1, round(camera.config.period / sim.output_period))

    @property
    def mode(self) -> str:
        """The supervisor's mode."""
        return self.core.mode

    def update(self, est: EstimatedState, fault: FaultEstimate) -> Setpoint:
        """odom(k) + fdi(k) (+ the frame of k - 1) -> setpoint(k + 1)."""
        image, self._pending = self._pending, None
        sim = self._sim
        if self._camera is not None and round(sim.episode_time / sim.output_period) \
                % self._every == 0:
            rng = np.random.default_rng([self._seed, 2, sim.step_index])
            state = sim.state
            self._pending = self._camera.render(state.position, state.quaternion, rng)
        if not self._use_fdi:
            fault = FaultEstimate(est.t)
        try:
            return self.core.update(est, fault, image=image,
                                    camera=self._model if image is not None else None)
        except ValueError:  # the node holds (never leaves the position loop without one)
            return Setpoint(t=est.t + sim.output_period, position=np.nan_to_num(est.position))


class _LatestDetector:
    """The FDI core, keeping its latest estimate (what /fdi/status last carried)."""

    def __init__(self, detector: FaultDetector) -> None:
        self.core = detector
        self.latest: FaultEstimate | None = None

    def reset(self) -> None:
        """New episode."""
        self.core.reset()
        self.latest = None

    def update(self, est: EstimatedState, previous_wrench) -> FaultEstimate:
        """The detector's step, recorded."""
        self.latest = self.core.update(est, previous_wrench)
        return self.latest


@dataclass
class HeadlessRun:
    """A built headless run: the loop, its parts, and the scenario it flies."""

    scenario: HeadlessScenario
    loop: ClosedLoop
    world: World | None
    supervisor: Supervisor | None  # None: a bench reference flies (HeadlessScenario.reference)
    detector: _LatestDetector | None
    truth: Airframe


def build_headless(scenario: Any) -> HeadlessRun:
    """Build the graph's cores for ``scenario`` (a Scenario or a HeadlessScenario).

    Raises:
        ValueError: a value the cores refuse (the reason from the core).

    """
    case = scenario if isinstance(scenario, HeadlessScenario) \
        else HeadlessScenario.from_scenario(scenario)
    if not (math.isfinite(case.duration_s) and case.duration_s > 0.0):
        raise ValueError(f'duration_s must be a finite number > 0, got {case.duration_s}')
    if case.reference and case.reference not in REFERENCES:
        raise ValueError(f'reference must be one of {sorted(REFERENCES)} (or empty: the '
                         f'supervisor), got {case.reference!r}')
    sim_values = case.node_values('sim')
    world = load_world(case.world) if case.world else None
    ground_z = world.ground_z if world is not None else 0.0
    truth = load_airframe(sim_values.get('airframe_file') or None, 'truth')
    sim_config = sim_config_from_values(sim_values, ground_z)
    values = {node: case.node_values(node)
              for node in ('ekf', 'fdi', 'rate_controller', 'supervisor')}
    nominal = load_airframe(values['rate_controller'].get('airframe_file') or None, 'nominal')
    ekf_keys = {item.name for item in dataclasses.fields(EkfConfig)}
    estimator = Estimator(EkfConfig.from_dict({k: v for k, v in values['ekf'].items()
                                               if k in ekf_keys}), nominal)
    detector = None
    if case.fdi_enabled:
        fdi_values = {k: v for k, v in values['fdi'].items() if k != 'realtime_hold_steps'}
        fdi_values['hold_steps'] = 0  # lockstep: every command applies at its own step
        detector = _LatestDetector(FaultDetector(FdiConfig.from_node_parameters(fdi_values),
                                                 nominal))
    loop = ClosedLoop(sim_config, airframe_truth=truth, airframe_nominal=nominal,
                      rate_controller=case.rate_loop, estimator=estimator,
                      fault_detector=detector, rate_config=values['rate_controller'],
                      attitude_config=case.node_values('attitude_controller'),
                      position_config=case.node_values('position_controller'),
                      # The sim node's generator: Simulator seeds it from SimConfig.seed.
                      rng=None)
    if case.reference:
        # A bench reference instead of the mission: no supervisor (nothing decides modes).
        loop.setpoint_fn = REFERENCES[case.reference](case)
        return HeadlessRun(case, loop, world, None, detector, truth)
    sup_values = {k: v for k, v in values['supervisor'].items() if k != 'odom_topic'}
    supervisor = Supervisor(SupervisorConfig.from_dict(SupervisorConfig.own(sup_values), nominal),
                            nominal, world)
    camera = camera_from_values(sim_values, world) if world is not None else None
    loop.supervisor = _CameraSupervisor(supervisor, loop.sim, camera, int(sim_values['seed']),
                                        case.fdi_enabled)
    return HeadlessRun(case, loop, world, supervisor, detector, truth)


#: Outcome fields in table order (name: unit / meaning, for docs/campaigns.md).
OUTCOME_FIELDS = {
    'detected': 'the FDI detected a fault on some motor (bool)',
    'detection_delay_s': 'first detection minus the first fault time [s] (NaN: none)',
    'detected_motor': 'motor detected first, 1..4 (0: none)',
    'identified_loss': "FDI's final loss estimate of the detected motor [-] (NaN: none)",
    'isolation_correct': 'detected motor = faulted motor, no other motor flagged (bool)',
    'tracking_rmse_m': '|position - setpoint| RMS while airborne [m]',
    'max_tilt_deg': 'largest tilt of body z from vertical [deg]',
    'altitude_drop_m': 'largest drop below the altitude setpoint after the fault [m]',
    'landed': 'LANDED, touchdown recorded, motors stopped (bool)',
    'landing_error_m': 'touchdown point to the chosen site, horizontal [m] (NaN: none)',
    'touchdown_speed_mps': '|vertical speed| at the first contact [m/s] (NaN: none)',
    'touchdown_tilt_deg': 'tilt at the first contact [deg] (NaN: none)',
    'violations': '10 Hz path samples inside an obstacle (+1 for a touchdown too close)',
    'final_mode': "the supervisor's last mode",
    'mode_sequence': "the supervisor's modes in order, space-separated (NOMINAL ... LANDED)",
    'sim_time_s': 'sim time flown [s]',
    'wall_time_s': 'wall time of the run [s]',
}


@dataclass
class Outcome:
    """One run's outcomes (see OUTCOME_FIELDS for units)."""

    detected: bool = False
    detection_delay_s: float = math.nan
    detected_motor: int = 0
    identified_loss: float = math.nan
    isolation_correct: bool = False
    tracking_rmse_m: float = math.nan
    max_tilt_deg: float = math.nan
    altitude_drop_m: float = math.nan
    landed: bool = False
    landing_error_m: float = math.nan
    touchdown_speed_mps: float = math.nan
    touchdown_tilt_deg: float = math.nan
    violations: int = 0
    final_mode: str = ''
    mode_sequence: str = ''
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        """Flat {field: value} in OUTCOME_FIELDS order."""
        return dataclasses.asdict(self)


def fly_headless(run: HeadlessRun) -> ClosedLoopLog:
    """Fly a built run (``build_headless``) as ``run_headless`` does; returns its log.

    For the benches that measure more than the Outcome from the log and the cores.
    """
    return _fly(run)


def _fly(run: HeadlessRun) -> ClosedLoopLog:
    """Step to the scenario's end, or settle_s after the touchdown once LANDED."""
    loop, case = run.loop, run.scenario
    ts = loop.sim.output_period
    steps = round(case.duration_s / ts)
    end_step = None
    for _ in range(steps):
        loop.step()
        if end_step is None and case.end_on_landed and run.supervisor is not None \
                and run.supervisor.mode == LANDED:
            touch = loop.sim.touchdown
            end = (touch.t if touch is not None else loop.t) + case.settle_after_landed_s
            end_step = max(round(end / ts), loop.sim.step_index)
        if end_step is not None and loop.sim.step_index >= end_step:
            break
    return loop.log()


def _tilt_deg(euler: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.cos(euler[:, 0]) * np.cos(euler[:, 1]), -1, 1)))


def _outcome(run: HeadlessRun, log: ClosedLoopLog) -> Outcome:
    out = Outcome()
    case, loop = run.scenario, run.loop
    first_fault = min(case.faults, default=None)
    fault_t = first_fault[0] if first_fault is not None else math.nan
    latest = run.detector.latest if run.detector is not None else None
    if latest is not None and np.any(np.isfinite(latest.detected_at)):
        motor = int(np.nanargmin(latest.detected_at))
        out.detected = True
        out.detected_motor = motor + 1
        # Rounded to 1 ns: a difference of two sim times on the 10 ms grid carries float
        # noise (0.009999999999999787 for one step), which would only clutter the table.
        out.detection_delay_s = round(float(latest.detected_at[motor]) - fault_t, 9)
        out.identified_loss = float(1.0 - latest.effectiveness[motor])
        out.isolation_correct = bool(first_fault is not None and motor + 1 == first_fault[1]
                                     and int(np.count_nonzero(latest.detected)) == 1)
    ground = run.world.ground_z if run.world is not None else 0.0
    airborne = log.position[:, 2] > ground + 0.05
    if log.t.size:
        error = log.position_error()[airborne]
        out.tracking_rmse_m = rms(error) if error.size else math.nan
        out.max_tilt_deg = float(np.max(_tilt_deg(log.euler)))
        after = log.window(fault_t) if math.isfinite(fault_t) else np.zeros(log.t.size, bool)
        if np.any(after):
            drop = log.sp_position[after, 2] - log.position[after, 2]
            out.altitude_drop_m = float(max(0.0, np.max(drop)))
        elif not math.isfinite(fault_t):
            out.altitude_drop_m = 0.0
    touch = loop.sim.touchdown
    supervisor = run.supervisor
    site = supervisor.chosen_site if supervisor is not None else None
    out.landed = bool(supervisor is not None and supervisor.mode == LANDED
                      and touch is not None and log.t.size
                      and np.allclose(log.motor_command[-1], 0.0))
    radius = run.truth.body_radius
    violations = 0
    if touch is not None:
        out.touchdown_speed_mps = abs(float(touch.vertical_speed))
        out.touchdown_tilt_deg = math.degrees(float(touch.tilt))
        tx, ty = float(touch.position[0]), float(touch.position[1])
        if site is not None:
            out.landing_error_m = float(np.hypot(tx - site[0], ty - site[1]))
        if run.world is not None and run.world.shapes:
            if float(run.world.clearance(tx, ty, 'obstacle')) < radius or \
                    float(run.world.clearance(tx, ty, 'person')) < radius + PERSON_STANDOFF_M:
                violations += 1
    if run.world is not None and run.world.shapes and log.t.size:
        every = max(1, round(_COLLISION_CHECK_PERIOD_S / loop.sim.output_period))
        for row in np.flatnonzero(airborne):
            if row % every == 0 and run.world.collision(log.position[row], radius) is not None:
                violations += 1
    out.violations = violations
    out.final_mode = str(supervisor.mode) if supervisor is not None else ''
    # What /aela/mode carried, one entry per change (a graph replay compares it).
    sequence: list[str] = []
    for _, mode, _ in supervisor.transitions if supervisor is not None else ():
        if not sequence or sequence[-1] != str(mode):
            sequence.append(str(mode))
    out.mode_sequence = ' '.join(sequence)
    out.sim_time_s = round(float(loop.t), 6)
    return out


def run_headless(scenario: Any) -> Outcome:
    """Fly ``scenario`` headless (see the module docstring) and return its outcomes.

    Raises:
        ValueError: a value the cores refuse.

    """
    started = time.perf_counter()
    run = build_headless(scenario)
    log = _fly(run)
    out = _outcome(run, log)
    out.wall_time_s = time.perf_counter() - started
    return out
