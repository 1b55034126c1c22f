"""Scenario files (config/scenarios/NAME.yaml): what a run flies, and its node parameters.

A scenario states the initial state, the mission, the fault schedule, noise and seeds, the
world, the duration and the controller variant. A scenario may define `variants` (e.g. the
paper's 30/40/50 % runs): each variant is the base scenario with some keys replaced, run and
recorded on its own.
"""

from __future__ import annotations

import copy
import importlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from quadftc_ros.core.airframe import default_config_dir
from quadftc_ros.core.rate_control import RATE_CONTROLLERS
from quadftc_ros.core.sim_session import MODES
from quadftc_ros.core.types import is_non_negative, is_positive

__all__ = ['FaultSpec', 'Scenario', 'load_scenario', 'scenario_path', 'ScenarioError',
           'GRAPH_NODES']

#: Every node of the graph, in start order (the simulator last: it drives the clock).
GRAPH_NODES = ('recorder', 'ekf', 'fdi', 'rate_controller', 'attitude_controller',
               'position_controller', 'supervisor', 'sim')
RATE_LOOPS = tuple(RATE_CONTROLLERS)


class ScenarioError(ValueError):
    """A scenario file that is missing, malformed or out of range."""


@dataclass(frozen=True)
class FaultSpec:
    """A scheduled fault: at sim time t [s], motor (1..4) loses `loss` (0..1) of its thrust."""

    t: float
    motor: int
    loss: float


@dataclass
class Scenario:
    """One runnable scenario (a variant already applied)."""

    name: str
    description: str = ''
    duration_s: float = 30.0
    mode: str = 'lockstep'
    seed: int = 1
    world: str = 'open_field'
    initial_position: tuple[float, float, float] = (0.0, 0.0, 2.0)
    initial_yaw: float = 0.0
    noise: bool = True
    faults: list[FaultSpec] = field(default_factory=list)
    rate_loop: str = 'adaptive_ndi'
    fdi_enabled: bool = True
    mission: dict[str, Any] = field(default_factory=dict)
    end_on_landed: bool = True
    settle_after_landed_s: float = 1.0
    step_timeout_s: float = 3.0
    parameters: dict[str, dict[str, Any]] = field(default_factory=dict)
    variant: str = ''
    variants: list[dict[str, Any]] = field(default_factory=list)

    @property
    def label(self) -> str:
        """name, or name/variant."""
        return f'{self.name}/{self.variant}' if self.variant else self.name

    def without_faults(self) -> Scenario:
        """A copy with the fault schedule removed (for live injection)."""
        clone = copy.deepcopy(self)
        clone.faults = []
        return clone

    def expand(self) -> list[Scenario]:
        """The runs this scenario stands for: itself, or one per variant."""
        if not self.variants:
            return [self]
        runs = []
        for index, overrides in enumerate(self.variants):
            raw = dict(overrides)
            name = str(raw.pop('name', f'variant{index + 1}'))
            runs.append(_build(self.name, {**self._raw_base(), **raw}, variant=name))
        return runs

    def _raw_base(self) -> dict[str, Any]:
        return copy.deepcopy(self._raw) if hasattr(self, '_raw') else {}

    def nodes(self) -> tuple[str, ...]:
        """The nodes this scenario runs: all of the graph, less `fdi` when FDI is off.

        Without an fdi node the rate controller mixes for a healthy vehicle (paper Fig. 7).
        """
        return tuple(n for n in GRAPH_NODES if self.fdi_enabled or n != 'fdi')

    def node_parameters(self) -> dict[str, dict[str, Any]]:
        """Per-node parameter overrides this scenario implies (on top of config/<node>.yaml)."""
        params: dict[str, dict[str, Any]] = {node: {} for node in GRAPH_NODES}
        sim = params['sim']
        sim['mode'] = self.mode
        # The sim holds the step at the duration itself: the run ends at the same step
        # whatever the load (the runner only notices; it would always be a few steps late).
        sim['end_time'] = float(self.duration_s)
        sim['seed'] = int(self.seed)
        sim['initial_position'] = [float(v) for v in self.initial_position]
        sim['initial_yaw'] = float(self.initial_yaw)
        sim['noise_enabled'] = bool(self.noise)
        sim['world'] = self.world
        sim['fault_times'] = [float(f.t) for f in self.faults] or [-1.0]
        sim['fault_motors'] = [int(f.motor) for f in self.faults] or [0]
        sim['fault_losses'] = [float(f.loss) for f in self.faults] or [0.0]
        lockstep = self.mode == 'lockstep'
        # Lockstep waits are for dead nodes, not slow ones: on a loaded 2-core machine a
        # step can take a few hundred ms, and a wait that gives up early breaks determinism.
        # The runner notices a crashed node by its exit, long before these expire.
        sim['step_timeout'] = float(self.step_timeout_s)
        for node in ('ekf', 'fdi', 'rate_controller', 'attitude_controller',
                     'position_controller', 'supervisor'):
            params[node]['lockstep'] = lockstep
            params[node]['input_timeout'] = float(self.step_timeout_s)
        params['rate_controller']['rate_controller'] = self.rate_loop
        params['rate_controller']['use_fdi'] = bool(self.fdi_enabled)
        params['supervisor']['world'] = self.world
        params['supervisor']['use_fdi'] = bool(self.fdi_enabled)
        for key, value in self.mission.items():
            params['supervisor'][f'mission.{key}' if not key.startswith('mission') else key] \
                = value
        for node, overrides in self.parameters.items():
            if node not in params:
                raise ScenarioError(f'{self.name}: parameters for unknown node {node!r}')
            params[node].update(overrides)
        for node_params in params.values():
            node_params.setdefault('use_sim_time', True)
        params['sim']['use_sim_time'] = False
        return params


def scenario_path(name_or_path: str) -> Path:
    """A scenario name (config/scenarios/NAME.yaml) or a path to a YAML file."""
    candidate = Path(name_or_path)
    if candidate.suffix in ('.yaml', '.yml') and candidate.exists():
        return candidate
    path = default_config_dir() / 'scenarios' / f'{name_or_path}.yaml'
    if not path.exists():
        known = sorted(p.stem for p in (default_config_dir() / 'scenarios').glob('*.yaml'))
        raise ScenarioError(f'no scenario {name_or_path!r}; known: {", ".join(known)}')
    return path


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ScenarioError(message)


#: Where each node's parameter table lives (module, attribute): the names it declares.
_PARAMETER_TABLES = {
    'sim': ('quadftc_ros.nodes.sim_params', 'SIM_PARAMETERS'),
    'supervisor': ('quadftc_ros.nodes.supervisor_params', 'SUPERVISOR_PARAMETERS'),
    'ekf': ('quadftc_ros.nodes.ekf', 'PARAMETERS'),
    'fdi': ('quadftc_ros.nodes.fdi', 'PARAMETERS'),
    'rate_controller': ('quadftc_ros.nodes.rate_controller', 'PARAMETERS'),
    'attitude_controller': ('quadftc_ros.nodes.attitude_controller', 'PARAMETERS'),
    'position_controller': ('quadftc_ros.nodes.position_controller', 'PARAMETERS'),
    'recorder': ('quadftc_ros.nodes.recorder', 'PARAMS'),
}
_CONTROLLER_BASE = ('fdi', 'rate_controller', 'attitude_controller', 'position_controller')


def declared_parameters(node: str) -> frozenset[str]:
    """The parameter names a graph node declares (rclpy ignores any other override)."""
    module, attribute = _PARAMETER_TABLES[node]
    specs = list(getattr(importlib.import_module(module), attribute))
    if node in _CONTROLLER_BASE:
        from quadftc_ros.nodes.control_common import BASE_PARAMETERS

        specs += BASE_PARAMETERS
    elif node == 'ekf':
        from quadftc_ros.nodes.step_node import StepNode

        specs += StepNode.base_parameters()
    return frozenset({spec.name for spec in specs} | {'use_sim_time'})


def _require_seconds(value: float, what: str, allow_zero: bool = False) -> None:
    """A finite duration [s] > 0 (>= 0 with ``allow_zero``), else ScenarioError."""
    ok = is_non_negative(value) if allow_zero else is_positive(value)
    _require(ok, f'{what} must be a finite number {">=" if allow_zero else ">"} 0, '
                 f'got {value}')


def _build(name: str, raw: dict[str, Any], variant: str = '') -> Scenario:
    """Validate and convert one scenario mapping (ScenarioError with the reason)."""
    try:
        return _build_checked(name, raw, variant)
    except ScenarioError:
        raise
    except (TypeError, ValueError, AttributeError, KeyError) as error:
        # A string where a number belongs, a number where a list does, ...
        raise ScenarioError(f'{name}: {error}') from error


def _build_checked(name: str, raw: dict[str, Any], variant: str) -> Scenario:
    known = {'description', 'duration_s', 'mode', 'seed', 'world', 'initial_position',
             'initial_yaw', 'noise', 'faults', 'rate_loop', 'fdi', 'mission', 'end',
             'parameters', 'variants', 'step_timeout_s'}
    unknown = set(raw) - known
    _require(not unknown, f'{name}: unknown keys {sorted(unknown)}')
    faults = []
    for item in raw.get('faults') or []:
        _require(isinstance(item, dict) and {'t', 'motor', 'loss'} <= set(item),
                 f'{name}: each fault needs t, motor, loss (got {item})')
        fault = FaultSpec(float(item['t']), int(item['motor']), float(item['loss']))
        _require(fault.t >= 0.0 and math.isfinite(fault.t), f'{name}: fault time {fault.t}')
        _require(1 <= fault.motor <= 4, f'{name}: fault motor must be 1..4, got {fault.motor}')
        _require(0.0 <= fault.loss <= 1.0, f'{name}: fault loss must be in [0, 1]')
        faults.append(fault)
    end = raw.get('end') or {}
    scenario = Scenario(
        name=name,
        description=str(raw.get('description', '')),
        duration_s=float(raw.get('duration_s', 30.0)),
        mode=str(raw.get('mode', 'lockstep')),
        seed=int(raw.get('seed', 1)),
        world=str(raw.get('world', 'open_field')),
        initial_position=tuple(float(v) for v in raw.get('initial_position', (0, 0, 2))),
        initial_yaw=float(raw.get('initial_yaw', 0.0)),
        noise=bool(raw.get('noise', True)),
        faults=faults,
        rate_loop=str(raw.get('rate_loop', 'adaptive_ndi')),
        fdi_enabled=bool(raw.get('fdi', True)),
        mission=dict(raw.get('mission') or {}),
        end_on_landed=bool(end.get('on_landed', True)),
        settle_after_landed_s=float(end.get('settle_s', 1.0)),
        step_timeout_s=float(raw.get('step_timeout_s', 3.0)),
        parameters={k: dict(v) for k, v in (raw.get('parameters') or {}).items()},
        variant=variant,
        variants=[] if variant else list(raw.get('variants') or []),
    )
    _require_seconds(scenario.duration_s, f'{name}: duration_s')
    _require_seconds(scenario.step_timeout_s, f'{name}: step_timeout_s')
    _require_seconds(scenario.settle_after_landed_s, f'{name}: end.settle_s', allow_zero=True)
    _require(scenario.mode in MODES, f'{name}: mode must be one of {MODES}')
    _require(scenario.rate_loop in RATE_LOOPS, f'{name}: rate_loop must be one of {RATE_LOOPS}')
    _require(len(scenario.initial_position) == 3, f'{name}: initial_position needs 3 values')
    _require(all(math.isfinite(v) for v in (*scenario.initial_position, scenario.initial_yaw)),
             f'{name}: initial_position and initial_yaw must be finite')
    # A misspelt key would be an override rclpy silently ignores: refuse it here.
    supervisor = declared_parameters('supervisor')
    stray = sorted(k for k in scenario.mission
                   if (k if k.startswith('mission.') else f'mission.{k}') not in supervisor)
    _require(not stray, f'{name}: unknown mission keys {stray}')
    for node, overrides in scenario.parameters.items():
        _require(node in _PARAMETER_TABLES,
                 f'{name}: parameters for unknown node {node!r}; nodes: '
                 f'{sorted(_PARAMETER_TABLES)}')
        stray = sorted(set(overrides) - declared_parameters(node))
        _require(not stray, f'{name}: {node} has no parameters {stray}')
    scenario._raw = copy.deepcopy({k: v for k, v in raw.items() if k != 'variants'})
    return scenario


def load_scenario(name_or_path: str) -> Scenario:
    """Load and validate a scenario by name or path (variants not yet expanded).

    ``NAME/VARIANT`` selects one variant of a scenario that has several.
    """
    variant = None
    if '/' in name_or_path and not Path(name_or_path).exists():
        name_or_path, variant = name_or_path.rsplit('/', 1)
    path = scenario_path(name_or_path)
    try:
        raw = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as error:
        raise ScenarioError(f'{path}: {error}') from error
    _require(isinstance(raw, dict), f'{path}: a scenario is a mapping')
    scenario = _build(path.stem, raw)
    if variant is None:
        return scenario
    for run in scenario.expand():
        if run.variant == variant:
            return run
    names = [run.variant for run in scenario.expand() if run.variant]
    raise ScenarioError(f'{path.stem} has no variant {variant!r}; variants: {names}')
