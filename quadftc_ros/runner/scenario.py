"""Scenario files (config/scenarios/NAME.yaml): what a run flies, and its node parameters.

A scenario states the initial state, the mission, the fault schedule, noise and seeds, the
world, the duration and the controller variant. A scenario may define `variants` (e.g. the
paper's 30/40/50 % runs): each variant is the base scenario with some keys replaced, run and
recorded on its own.
"""

from __future__ import annotations

import copy
import difflib
import importlib
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from quadftc_ros.core.airframe import default_config_dir
from quadftc_ros.core.param_files import load_node_parameters
from quadftc_ros.core.params import ParamSpec
from quadftc_ros.core.rate_control import RATE_CONTROLLERS
from quadftc_ros.core.sim_session import MODES
from quadftc_ros.core.types import is_non_negative, is_positive

__all__ = ['FaultSpec', 'Scenario', 'load_scenario', 'scenario_path', 'ScenarioError',
           'scenario_from_case', 'GRAPH_NODES', 'parameter_specs', 'declared_parameters',
           'check_node_parameters']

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
        # Which scenario key each derived value comes from, for the error message.
        sources = {('sim', name): key for name, key in _SIM_SOURCES.items()}
        sources.update({(node, 'input_timeout'): 'step_timeout_s' for node in params})
        for node, overrides in self.parameters.items():
            if node not in params:
                raise ScenarioError(f'{self.name}: parameters for unknown node {node!r}')
            params[node].update(overrides)
            for name in overrides:
                sources.pop((node, name), None)
        for node_params in params.values():
            node_params.setdefault('use_sim_time', True)
        params['sim']['use_sim_time'] = False
        # Checked here, before any process starts, by the rules the nodes apply: a bad
        # value is one line now instead of an rcl traceback or a node exiting mid-start.
        return check_node_parameters(params, label=self.label, sources=sources)


#: sim parameter -> the scenario key it is derived from.
_SIM_SOURCES = {'end_time': 'duration_s', 'seed': 'seed', 'initial_position': 'initial_position',
                'initial_yaw': 'initial_yaw', 'world': 'world',
                'step_timeout': 'step_timeout_s', 'mode': 'mode'}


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


#: rclpy declares it on every node (bool; sim time on or off).
_USE_SIM_TIME = ParamSpec('use_sim_time', False, 'run on /clock (rclpy built-in)')


def parameter_specs(node: str) -> dict[str, ParamSpec]:
    """{name: ParamSpec} of every parameter a graph node declares (its name, type, range)."""
    module, attribute = _PARAMETER_TABLES[node]
    specs = list(getattr(importlib.import_module(module), attribute))
    if node in _CONTROLLER_BASE:
        from quadftc_ros.nodes.control_common import BASE_PARAMETERS

        specs += BASE_PARAMETERS
    elif node == 'ekf':
        from quadftc_ros.nodes.step_node import StepNode

        specs += StepNode.base_parameters()
    return {spec.name: spec for spec in (*specs, _USE_SIM_TIME)}


def declared_parameters(node: str) -> frozenset[str]:
    """The parameter names a graph node declares (rclpy ignores any other override)."""
    return frozenset(parameter_specs(node))


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _typed_value(spec: ParamSpec, value: Any) -> Any:
    """``value`` in the ROS type of ``spec`` (its default's), else ValueError with the reason.

    rclpy refuses a value of another type than the declared one, and rcl a list that mixes
    types (``[0.2, 0, 0, 0]``): an integer where a double belongs is widened here (no
    information lost), anything else (3.7 for an integer, a string for a number) refused.
    """
    default = spec.default
    if isinstance(default, (list, tuple)):
        if not isinstance(value, (list, tuple)):
            raise ValueError(f'must be a list, got {value!r}')
        kind = type(default[0]) if default else None
        return [_typed_scalar(kind, item, f'[{i}] ') for i, item in enumerate(value)]
    return _typed_scalar(type(default), value, '')


def _typed_scalar(kind: type | None, value: Any, where: str) -> Any:
    if kind is None:  # an empty default list: any one ROS type
        return value
    if kind is bool:
        ok = isinstance(value, bool)
        name = 'true or false'
    elif kind is int:
        ok = _is_number(value) and isinstance(value, int)
        name = 'an integer'
    elif kind is float:
        ok = _is_number(value)
        name = 'a number'
        value = float(value) if ok else value
    else:
        ok = isinstance(value, str)
        name = 'a string'
    if not ok:
        raise ValueError(f'{where}must be {name}, got {value!r}')
    return value


def check_node_parameters(params: dict[str, dict[str, Any]], label: str = 'scenario',
                          sources: Mapping[tuple[str, str], str] | None = None
                          ) -> dict[str, dict[str, Any]]:
    """Validate per-node overrides against each node's declared table; typed copies.

    Each override must be a parameter the node declares, of its type (integers widened to
    doubles where a double belongs), in its range (``nodes.common.validate_value``, the rule
    every node's on-set callback applies); the sim's and the supervisor's overrides on top
    of their config/<node>.yaml must also pass the node's whole-table rule
    (``sim_params.check_sim_parameters``, ``supervisor_params.check_supervisor_parameters``).

    ``sources``: {(node, parameter): the scenario key it comes from}, named in the error.

    Raises:
        ScenarioError: one line naming the node, the parameter and the reason.

    """
    from quadftc_ros.nodes.common import validate_value

    def origin(node: str, name: str) -> str:
        key = (sources or {}).get((node, name))
        return f' (from {key})' if key else ''

    checked: dict[str, dict[str, Any]] = {}
    for node, overrides in params.items():
        _require(node in _PARAMETER_TABLES,
                 f'{label}: parameters for unknown node {node!r}; nodes: '
                 f'{sorted(_PARAMETER_TABLES)}')
        _require(isinstance(overrides, dict),
                 f'{label}: parameters of {node} must be a mapping, got {overrides!r}')
        specs = parameter_specs(node)
        checked[node] = {}
        for name, value in overrides.items():
            spec = specs.get(name)
            _require(spec is not None, f'{label}: {node} has no parameter {name!r}'
                                       f'{_did_you_mean(name, specs)}')
            try:
                typed = _typed_value(spec, value)
            except ValueError as error:
                raise ScenarioError(f'{label}: {node} parameter {name} {error}'
                                    f'{origin(node, name)}') from None
            reason = validate_value(spec, typed)
            _require(reason is None, f'{label}: {node} parameter {reason}{origin(node, name)}')
            checked[node][name] = typed
    # The whole-table rules the nodes apply at start-up, on defaults + config + overrides.
    from quadftc_ros.nodes.sim_params import check_sim_parameters
    from quadftc_ros.nodes.supervisor_params import check_supervisor_parameters

    for node, rule in (('sim', check_sim_parameters),
                       ('supervisor', check_supervisor_parameters)):
        if node not in checked:
            continue
        table = {name: spec.default for name, spec in parameter_specs(node).items()}
        table.update(load_node_parameters(node))
        table.update(checked[node])
        try:
            rule(table)
        except ValueError as error:
            raise ScenarioError(f'{label}: {node} parameters: {error}') from None
    # The controllers' whole-table rules (core/live_limits.py: the C2 root against the rotor
    # pole, loop separation, Routh-Hurwitz, thrust at the tilt limit), as their nodes apply
    # them at start-up: a bad override is refused here, before anything is launched.
    from quadftc_ros.core.live_limits import TABLE_RULES, check_table

    for node in sorted(set(TABLE_RULES) & set(checked) - {'sim', 'supervisor'}):
        table = {name: spec.default for name, spec in parameter_specs(node).items()}
        table.update(load_node_parameters(node))
        table.update(checked[node])
        reason = check_table(node, table)
        if reason is not None:
            raise ScenarioError(f'{label}: {node} parameters: {reason}')
    return checked


def _did_you_mean(name: str, known: Iterable[str]) -> str:
    """'; did you mean 'x'?' for the closest known name, or ''."""
    close = difflib.get_close_matches(name, list(known), n=1)
    return f"; did you mean {close[0]!r}?" if close else ''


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


#: The keys a scenario (or a variant, with ``name``) may have.
SCENARIO_KEYS = frozenset({'description', 'duration_s', 'mode', 'seed', 'world',
                           'initial_position', 'initial_yaw', 'noise', 'faults', 'rate_loop',
                           'fdi', 'mission', 'end', 'parameters', 'variants', 'step_timeout_s'})


def _number(value: Any, what: str) -> float:
    """A YAML number (int or float, not a bool or a string) as a float [its unit]."""
    _require(_is_number(value), f'{what} must be a number, got {value!r}')
    return float(value)


def _integer(value: Any, what: str) -> int:
    """A YAML integer: 2.9 is refused, never truncated to 2 (nor true taken for 1)."""
    _require(_is_number(value) and isinstance(value, int),
             f'{what} must be an integer, got {value!r}')
    return int(value)


def _boolean(value: Any, what: str) -> bool:
    """A YAML true/false: the string 'false' would be truthy."""
    _require(isinstance(value, bool), f'{what} must be true or false, got {value!r}')
    return value


def _string(value: Any, what: str) -> str:
    _require(isinstance(value, str), f'{what} must be a string, got {value!r}')
    return value


def _mapping(value: Any, what: str) -> dict[str, Any]:
    """A YAML mapping (absent or empty: {})."""
    if value is None:
        return {}
    _require(isinstance(value, dict), f'{what} must be a mapping, got {value!r}')
    return dict(value)


def _build_checked(name: str, raw: dict[str, Any], variant: str) -> Scenario:
    unknown = sorted(set(raw) - SCENARIO_KEYS)
    if unknown:
        raise ScenarioError(f'{name}: unknown keys {unknown}'
                            f'{_did_you_mean(unknown[0], SCENARIO_KEYS)}')
    faults = []
    fault_items = raw.get('faults') or []
    _require(isinstance(fault_items, list), f'{name}: faults must be a list of '
                                            f'{{t, motor, loss}}, got {fault_items!r}')
    for item in fault_items:
        _require(isinstance(item, dict) and {'t', 'motor', 'loss'} <= set(item),
                 f'{name}: each fault needs t, motor, loss (got {item})')
        stray = sorted(set(item) - {'t', 'motor', 'loss'})
        _require(not stray, f'{name}: a fault has only t, motor, loss (got {stray})')
        fault = FaultSpec(_number(item['t'], f'{name}: fault t'),
                          _integer(item['motor'], f'{name}: fault motor'),
                          _number(item['loss'], f'{name}: fault loss'))
        _require(fault.t >= 0.0 and math.isfinite(fault.t), f'{name}: fault time {fault.t}')
        _require(1 <= fault.motor <= 4, f'{name}: fault motor must be 1..4, got {fault.motor}')
        _require(0.0 <= fault.loss <= 1.0, f'{name}: fault loss must be in [0, 1]')
        faults.append(fault)
    end = _mapping(raw.get('end'), f'{name}: end')
    stray = sorted(set(end) - {'on_landed', 'settle_s'})
    _require(not stray, f'{name}: end has only on_landed, settle_s (got {stray})')
    position = raw.get('initial_position', [0.0, 0.0, 2.0])
    _require(isinstance(position, (list, tuple)) and len(position) == 3,
             f'{name}: initial_position needs 3 values, got {position!r}')
    parameters = _mapping(raw.get('parameters'), f'{name}: parameters')
    variants = raw.get('variants') or []
    _require(isinstance(variants, list) and all(isinstance(v, dict) for v in variants),
             f'{name}: variants must be a list of mappings')
    scenario = Scenario(
        name=name,
        description=_string(raw.get('description', ''), f'{name}: description'),
        duration_s=_number(raw.get('duration_s', 30.0), f'{name}: duration_s'),
        mode=_string(raw.get('mode', 'lockstep'), f'{name}: mode'),
        seed=_integer(raw.get('seed', 1), f'{name}: seed'),
        world=_string(raw.get('world', 'open_field'), f'{name}: world'),
        initial_position=tuple(_number(v, f'{name}: initial_position') for v in position),
        initial_yaw=_number(raw.get('initial_yaw', 0.0), f'{name}: initial_yaw'),
        noise=_boolean(raw.get('noise', True), f'{name}: noise'),
        faults=faults,
        rate_loop=_string(raw.get('rate_loop', 'adaptive_ndi'), f'{name}: rate_loop'),
        fdi_enabled=_boolean(raw.get('fdi', True), f'{name}: fdi'),
        mission=_mapping(raw.get('mission'), f'{name}: mission'),
        end_on_landed=_boolean(end.get('on_landed', True), f'{name}: end.on_landed'),
        settle_after_landed_s=_number(end.get('settle_s', 1.0), f'{name}: end.settle_s'),
        step_timeout_s=_number(raw.get('step_timeout_s', 3.0), f'{name}: step_timeout_s'),
        parameters={k: _mapping(v, f'{name}: parameters.{k}') for k, v in parameters.items()},
        variant=variant,
        variants=[] if variant else list(variants),
    )
    _require_seconds(scenario.duration_s, f'{name}: duration_s')
    _require_seconds(scenario.step_timeout_s, f'{name}: step_timeout_s')
    _require_seconds(scenario.settle_after_landed_s, f'{name}: end.settle_s', allow_zero=True)
    _require(scenario.mode in MODES, f'{name}: mode must be one of {MODES}')
    _require(scenario.rate_loop in RATE_LOOPS, f'{name}: rate_loop must be one of {RATE_LOOPS}')
    _require(all(math.isfinite(v) for v in (*scenario.initial_position, scenario.initial_yaw)),
             f'{name}: initial_position and initial_yaw must be finite')
    # A misspelt key would be an override rclpy silently ignores: refuse it here.
    supervisor = declared_parameters('supervisor')
    stray = sorted(k for k in scenario.mission
                   if (k if k.startswith('mission.') else f'mission.{k}') not in supervisor)
    _require(not stray, f'{name}: unknown mission keys {stray}')
    scenario._raw = copy.deepcopy({k: v for k, v in raw.items() if k != 'variants'})
    # Every node parameter the run implies (the `parameters` overrides included: names,
    # types, ranges) by the nodes' own rules, now: not as an rcl traceback at launch.
    scenario.node_parameters()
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
        raw = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError) as error:
        raise ScenarioError(f'{path}: cannot read: {error}') from error
    except yaml.YAMLError as error:
        raise ScenarioError(f'{path}: not valid YAML: {_one_line(error)}') from error
    # An empty file would fly the defaults: what was meant is unknown, so refuse it.
    _require(raw is not None and raw != {},
             f'{path}: empty scenario (expected a mapping with keys such as duration_s, '
             f'faults, mission)')
    _require(isinstance(raw, dict),
             f'{path}: a scenario is a mapping of keys, got {type(raw).__name__}')
    scenario = _build(path.stem, raw)
    # Every variant is built (and so checked) now: a bad third run must not start after
    # the first two have flown.
    runs = scenario.expand()
    if variant is None:
        return scenario
    for run in runs:
        if run.variant == variant:
            return run
    names = [run.variant for run in runs if run.variant]
    raise ScenarioError(f'{path.stem} has no variant {variant!r}; variants: {names}')


def scenario_from_case(case: Any, *, name: str | None = None, mode: str = 'lockstep',
                       description: str = '') -> Scenario:
    """A runnable Scenario from a headless case (core/headless.HeadlessScenario's fields).

    The inverse of ``HeadlessScenario.from_scenario``: every field a headless run reads
    becomes the scenario key the graph derives the same node parameters from, and the
    mapping is validated by the same rules as a scenario file (ScenarioError on a value
    the nodes would refuse). ``mode``: lockstep (the headless loop's timing, the only one
    that repeats a run step for step) or realtime. ``name``: the run's label (default the
    case's name with characters unfit for a file name replaced).

    Raises:
        ScenarioError: a value the nodes refuse, or a case flying a headless-only
            ``reference`` (core/headless.REFERENCES).

    """
    if getattr(case, 'reference', ''):
        raise ScenarioError(f'{case.name} flies the headless-only reference '
                            f'{case.reference!r}, not the supervisor\'s mission: the graph has '
                            'no such setpoint source')
    label = name if name is not None else ''.join(
        c if c.isalnum() or c in '-_.' else '_' for c in str(case.name))
    raw: dict[str, Any] = {
        'description': description or f'replay of {case.name}',
        'duration_s': float(case.duration_s), 'mode': mode, 'seed': int(case.seed),
        'world': str(case.world),
        'initial_position': [float(v) for v in case.initial_position],
        'initial_yaw': float(case.initial_yaw), 'noise': bool(case.noise),
        'faults': [{'t': float(t), 'motor': int(m), 'loss': float(f)}
                   for t, m, f in case.faults],
        'rate_loop': str(case.rate_loop), 'fdi': bool(case.fdi_enabled),
        'mission': copy.deepcopy(dict(case.mission)),
        'end': {'on_landed': bool(case.end_on_landed),
                'settle_s': float(case.settle_after_landed_s)},
        'parameters': {node: copy.deepcopy(dict(values))
                       for node, values in case.parameters.items()},
    }
    return _build(label, raw)


def _one_line(error: Exception) -> str:
    """A YAML error on one line: its problem and where (PyYAML spreads it over several)."""
    mark = getattr(error, 'problem_mark', None)
    problem = getattr(error, 'problem', None) or str(error)
    where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark is not None else ''
    return f'{problem}{where}'
