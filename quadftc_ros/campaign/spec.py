"""Campaign files (config/campaigns/NAME.yaml): a scenario, a seed, what varies; its runs.

A campaign is the full product of its lists (in the order the keys are written) times
``count`` seeded random draws of its random keys. Run i's seed is drawn from
``np.random.SeedSequence([seed, 0, i])`` and random draw j from ``[seed, 1, j]``: the same
file gives the same runs, in the same order, on any machine and any number of workers
(docs/campaigns.md).
"""

from __future__ import annotations

import difflib
import itertools
import json
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from quadftc_ros.core.airframe import default_config_dir
from quadftc_ros.core.headless import REFERENCES, HeadlessScenario
from quadftc_ros.core.rate_control import RATE_CONTROLLERS

__all__ = ['CampaignError', 'Campaign', 'Run', 'VARY_KEYS', 'load_campaign', 'parse_campaign',
           'campaign_path', 'run_seed', 'apply_inputs']

#: What a campaign may vary: key -> what it sets (docs/campaigns.md).
VARY_KEYS = {
    'motor': 'the first fault\'s motor (1..4)',
    'loss': 'the first fault\'s thrust loss (0..1)',
    'fault_t': 'the first fault\'s time [s]',
    'world': 'the world (config/worlds/NAME.yaml or a path)',
    'initial_position': 'the initial position [m, map], 3 numbers',
    'noise_seed': 'the sensor-noise seed (default: the run\'s seed)',
    'rate_loop': f'the rate loop, one of {sorted(RATE_CONTROLLERS)}',
    'use_fdi': 'the FDI on or off (true/false)',
    'reference': "headless-only setpoint reference instead of the supervisor's mission "
                 f"(one of {sorted(REFERENCES)})",
    'after_fault_s': 'fly to the first fault + this [s] (replaces the duration)',
    'duration_s': 'the run\'s duration [s] (replaces the campaign\'s)',
    'waypoints': "the mission's waypoints [m, map], x, y, z triples (the supervisor's route)",
    'noise': 'sensor noise on or off (true/false)',
    'parameters': 'node parameter overrides {node: {name: value}} on top of the scenario\'s',
    'label': 'free text carried to the table (e.g. a bench\'s group of cases); flies nothing',
}
TOP_KEYS = ('scenario', 'seed', 'count', 'vary', 'runs', 'description', 'duration_s')
#: Largest seed the sim accepts (its ``seed`` parameter's range).
MAX_SEED = 2**31 - 1
#: Decimals kept of range values (0.15 + 17 * 0.05 is 1.0000000000000002 otherwise).
_RANGE_DECIMALS = 10


class CampaignError(ValueError):
    """A campaign file that is missing, malformed or out of range (one line)."""


@dataclass(frozen=True)
class Run:
    """One run of a campaign: its index, varied inputs {key: value} and seed."""

    index: int
    inputs: dict[str, Any]
    seed: int


@dataclass
class Campaign:
    """A parsed campaign: its base scenario and every run."""

    name: str
    scenario_name: str
    scenario: HeadlessScenario
    seed: int
    keys: tuple[str, ...]
    runs: list[Run]
    description: str = ''

    def case(self, run: Run) -> HeadlessScenario:
        """The scenario run ``run`` flies: the base with its inputs and seed applied.

        Raises:
            CampaignError: a fault key varied on a scenario without a fault to vary,
                with one of the three missing.

        """
        return apply_inputs(self.scenario, run.inputs, run.seed, f'{self.name}#{run.index}',
                            where=f'{self.name}: scenario {self.scenario_name}')


def apply_inputs(base: HeadlessScenario, inputs: dict[str, Any], seed: int, name: str,
                 where: str = 'campaign') -> HeadlessScenario:
    """``base`` with a run's varied inputs and seed applied (VARY_KEYS, docs/campaigns.md).

    Raises:
        CampaignError: a fault key on a base without a fault, with one of the three missing.

    """
    changes: dict[str, Any] = {'seed': int(inputs.get('noise_seed', seed)), 'name': name}
    fault_keys = ('fault_t', 'motor', 'loss')
    if any(k in inputs for k in fault_keys):
        first = base.faults[0] if base.faults else None
        if first is None and not all(k in inputs for k in fault_keys):
            raise CampaignError(f'{where} has no fault: vary fault_t, motor and loss together')
        t, motor, loss = first if first is not None else (None, None, None)
        fault = (float(inputs.get('fault_t', t)), int(inputs.get('motor', motor)),
                 float(inputs.get('loss', loss)))
        changes['faults'] = (fault, *base.faults[1:])
    if 'world' in inputs:
        changes['world'] = str(inputs['world'])
    if 'initial_position' in inputs:
        changes['initial_position'] = tuple(float(v) for v in inputs['initial_position'])
    if 'rate_loop' in inputs:
        changes['rate_loop'] = str(inputs['rate_loop'])
    if 'use_fdi' in inputs:
        changes['fdi_enabled'] = bool(inputs['use_fdi'])
    if 'waypoints' in inputs:
        route = [float(v) for v in inputs['waypoints']]
        changes['mission'] = {**base.mission, 'waypoints': route}
    if 'noise' in inputs:
        changes['noise'] = bool(inputs['noise'])
    if 'parameters' in inputs:
        merged = {node: dict(values) for node, values in base.parameters.items()}
        for node, values in _parameters(inputs['parameters']).items():
            merged.setdefault(node, {}).update(values)
        changes['parameters'] = merged
    if 'reference' in inputs:
        changes['reference'] = str(inputs['reference'])
    if 'duration_s' in inputs:
        changes['duration_s'] = float(inputs['duration_s'])
    if 'after_fault_s' in inputs:
        faults = changes.get('faults', base.faults)
        if not faults:
            raise CampaignError(f'{where}: after_fault_s needs a fault (fault_t, motor, loss)')
        # The sum as the benches form it: round((t + after) / Ts) steps are flown.
        changes['duration_s'] = float(faults[0][0]) + float(inputs['after_fault_s'])
    return base.replace(**changes)


def _parameters(value: Any) -> dict[str, dict[str, Any]]:
    """A ``parameters`` input: the mapping, or its JSON text as a table column holds it."""
    return json.loads(value) if isinstance(value, str) else value


def run_seed(campaign_seed: int, index: int) -> int:
    """Run ``index``'s seed in [0, 2^31 - 1], from (campaign seed, index) only."""
    state = np.random.SeedSequence([int(campaign_seed), 0, int(index)]).generate_state(1)
    return int(state[0]) & MAX_SEED


def campaign_path(name_or_path: str) -> Path:
    """A campaign name (config/campaigns/NAME.yaml) or a path to a YAML file."""
    candidate = Path(name_or_path)
    if candidate.suffix in ('.yaml', '.yml') and candidate.is_file():
        return candidate
    path = default_config_dir() / 'campaigns' / f'{name_or_path}.yaml'
    if not path.is_file():
        known = sorted(p.stem for p in (default_config_dir() / 'campaigns').glob('*.yaml'))
        raise CampaignError(f'no campaign file {name_or_path!r}; known: {", ".join(known)}')
    return path


def _fail(message: str) -> None:
    raise CampaignError(message)


def _did_you_mean(name: str, known: Iterable[str]) -> str:
    close = difflib.get_close_matches(str(name), list(known), n=1)
    return f'; did you mean {close[0]!r}?' if close else ''


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_value(where: str, key: str, value: Any) -> Any:
    """``value`` as key's type, or CampaignError saying why (checked before any run)."""
    if key == 'motor':
        if not (isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= 4):
            _fail(f'{where}: motor must be an integer 1..4, got {value!r}')
        return int(value)
    if key in ('loss', 'fault_t'):
        if not (_is_number(value) and math.isfinite(value)):
            _fail(f'{where}: {key} must be a number, got {value!r}')
        if key == 'loss' and not 0.0 <= value <= 1.0:
            _fail(f'{where}: loss must be in [0, 1], got {value!r}')
        if key == 'fault_t' and value < 0.0:
            _fail(f'{where}: fault_t must be >= 0 [s], got {value!r}')
        return float(value)
    if key == 'noise_seed':
        if not (isinstance(value, int) and not isinstance(value, bool)
                and 0 <= value <= MAX_SEED):
            _fail(f'{where}: noise_seed must be an integer 0..{MAX_SEED}, got {value!r}')
        return int(value)
    if key == 'initial_position':
        if not (isinstance(value, (list, tuple)) and len(value) == 3
                and all(_is_number(v) and math.isfinite(v) for v in value)):
            _fail(f'{where}: initial_position must be 3 finite numbers [m], got {value!r}')
        return [float(v) for v in value]
    if key == 'use_fdi':
        if not isinstance(value, bool):
            _fail(f'{where}: use_fdi must be true or false, got {value!r}')
        return value
    if key == 'rate_loop':
        if value not in RATE_CONTROLLERS:
            _fail(f'{where}: rate_loop must be one of {sorted(RATE_CONTROLLERS)}, '
                  f'got {value!r}{_did_you_mean(value, RATE_CONTROLLERS)}')
        return str(value)
    if key == 'world':
        if not isinstance(value, str) or not value:
            _fail(f'{where}: world must be a world name, got {value!r}')
        from quadftc_ros.core.world import load_world

        try:
            load_world(value)
        except ValueError as error:
            _fail(f'{where}: world {value!r}: {error}')
        return value
    if key == 'reference':
        if value not in REFERENCES:
            _fail(f'{where}: reference must be one of {sorted(REFERENCES)}, got {value!r}'
                  f'{_did_you_mean(value, REFERENCES)}')
        return str(value)
    if key == 'waypoints':
        if not (isinstance(value, (list, tuple)) and value and len(value) % 3 == 0
                and all(_is_number(v) and math.isfinite(v) for v in value)):
            _fail(f'{where}: waypoints must be x, y, z triples of finite numbers [m], '
                  f'got {value!r}')
        return [float(v) for v in value]
    if key == 'noise':
        if not isinstance(value, bool):
            _fail(f'{where}: noise must be true or false, got {value!r}')
        return value
    if key == 'parameters':
        if not (isinstance(value, dict) and all(
                isinstance(node, str) and isinstance(values, dict)
                for node, values in value.items())):
            _fail(f'{where}: parameters must be {{node: {{name: value}}}}, got {value!r}')
        return {node: dict(values) for node, values in value.items()}
    if key == 'label':
        if not isinstance(value, str):
            _fail(f'{where}: label must be a string, got {value!r}')
        return value
    if key in ('after_fault_s', 'duration_s'):
        if not (_is_number(value) and math.isfinite(value) and value > 0):
            _fail(f'{where}: {key} must be a number of seconds > 0, got {value!r}')
        return float(value)
    raise AssertionError(key)  # keys are checked before values


def _range_values(where: str, key: str, spec: dict) -> list[Any]:
    """{from, to, step} (``to`` included) or {linspace: [a, b, n]} -> the values."""
    if 'linspace' in spec:
        stray = sorted(set(spec) - {'linspace'})
        if stray:
            _fail(f'{where}: linspace takes no other keys, got {stray}')
        items = spec['linspace']
        if not (isinstance(items, list) and len(items) == 3 and _is_number(items[0])
                and _is_number(items[1]) and isinstance(items[2], int)
                and not isinstance(items[2], bool)):
            _fail(f'{where}: linspace must be [from, to, count], got {items!r}')
        if items[2] < 1:
            _fail(f'{where}: linspace count must be >= 1, got {items[2]}')
        values = np.linspace(float(items[0]), float(items[1]), items[2])
    else:
        stray = sorted(set(spec) - {'from', 'to', 'step'})
        missing = sorted({'from', 'to', 'step'} - set(spec))
        if stray or missing:
            _fail(f'{where}: a range is {{from, to, step}} or {{linspace: [a, b, n]}}'
                  f'{f"; unknown {stray}" if stray else ""}'
                  f'{f"; missing {missing}" if missing else ""}')
        start, stop, step = spec['from'], spec['to'], spec['step']
        if not all(_is_number(v) and math.isfinite(v) for v in (start, stop, step)):
            _fail(f'{where}: from, to and step must be numbers, got {spec!r}')
        if step <= 0 or stop < start:
            _fail(f'{where}: a range needs step > 0 and to >= from, got {spec!r}')
        count = math.floor((stop - start) / step + 1e-9) + 1
        values = start + step * np.arange(count)
    integer = key in ('motor', 'noise_seed')
    out = []
    for value in values:
        value = round(float(value), _RANGE_DECIMALS)
        if integer:
            if value != int(value):
                _fail(f'{where}: {key} values must be integers, got {value}')
            value = int(value)
        out.append(_check_value(where, key, value))
    return out


@dataclass(frozen=True)
class _Random:
    """A seeded random draw: uniform in [low, high] (per element), or a choice of values."""

    key: str
    kind: str
    args: tuple
    grid: float | None = None

    def draw(self, rng: np.random.Generator) -> Any:
        if self.kind == 'choice':
            return self.args[int(rng.integers(len(self.args)))]
        low, high = (np.asarray(a, dtype=float) for a in self.args)
        value = rng.uniform(low, high)
        if self.grid is not None:  # e.g. fault times on the sample grid
            value = np.round(np.round(value / self.grid) * self.grid, _RANGE_DECIMALS)
        if self.key in ('motor', 'noise_seed'):
            return int(np.floor(value))  # uniform over integers: [low, high)
        return [float(v) for v in value] if value.ndim else float(value)


def _random_spec(where: str, key: str, spec: dict) -> _Random:
    if 'choice' in spec:
        stray = sorted(set(spec) - {'choice'})
        if stray:
            _fail(f'{where}: choice takes no other keys, got {stray}')
        items = spec['choice']
        if not isinstance(items, list) or not items:
            _fail(f'{where}: choice must be a non-empty list, got {items!r}')
        return _Random(key, 'choice', tuple(_check_value(where, key, v) for v in items))
    stray = sorted(set(spec) - {'uniform', 'grid'})
    if stray:
        _fail(f'{where}: uniform takes only grid besides, got {stray}')
    items = spec['uniform']
    if key in ('world', 'rate_loop', 'use_fdi', 'reference', 'label', 'waypoints', 'noise',
               'parameters'):
        _fail(f'{where}: {key} cannot be drawn uniformly; use {{choice: [...]}}')
    if not (isinstance(items, list) and len(items) == 2):
        _fail(f'{where}: uniform must be [low, high], got {items!r}')
    low, high = (_check_value(where, key, v) for v in items)
    if np.any(np.asarray(high, dtype=float) < np.asarray(low, dtype=float)):
        _fail(f'{where}: uniform needs high >= low, got {items!r}')
    grid = spec.get('grid')
    if grid is not None and not (_is_number(grid) and grid > 0):
        _fail(f'{where}: grid must be a number > 0, got {grid!r}')
    if key in ('motor', 'noise_seed'):
        # Integers: [low, high] inclusive as written, drawn as floor(uniform(low, high + 1)).
        high = high + 1
    return _Random(key, 'uniform', (low, high), float(grid) if grid is not None else None)


def parse_campaign(raw: Any, name: str = 'campaign', base_dir: Path | None = None
                   ) -> Campaign:
    """A campaign mapping (the parsed YAML) -> Campaign; CampaignError with one line."""
    if not isinstance(raw, dict) or not raw:
        _fail(f'{name}: a campaign is a mapping with keys {list(TOP_KEYS)}, got {raw!r}')
    for key in raw:
        if key not in TOP_KEYS:
            _fail(f'{name}: unknown key {key!r}{_did_you_mean(key, TOP_KEYS)}; '
                  f'keys: {list(TOP_KEYS)}')
    if 'scenario' not in raw or not isinstance(raw['scenario'], str):
        _fail(f'{name}: scenario must name a scenario (config/scenarios/NAME or a path), '
              f'got {raw.get("scenario")!r}')
    seed = raw.get('seed')
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        _fail(f'{name}: seed must be an integer >= 0, got {seed!r}')
    count = raw.get('count')
    if count is not None and not (isinstance(count, int) and not isinstance(count, bool)
                                  and count >= 1):
        _fail(f'{name}: count must be an integer >= 1, got {count!r}')
    duration = raw.get('duration_s')
    if duration is not None and not (_is_number(duration) and math.isfinite(duration)
                                     and duration > 0):
        _fail(f'{name}: duration_s must be a number of seconds > 0, got {duration!r}')
    description = raw.get('description', '')
    if not isinstance(description, str):
        _fail(f'{name}: description must be a string, got {description!r}')
    vary = raw.get('vary') or {}
    if not isinstance(vary, dict):
        _fail(f'{name}: vary must be a mapping of {list(VARY_KEYS)}, got {vary!r}')
    lists: dict[str, list[Any]] = {}
    randoms: list[_Random] = []
    for key, spec in vary.items():
        where = f'{name}: vary.{key}'
        if key not in VARY_KEYS:
            _fail(f'{name}: vary: unknown key {key!r}{_did_you_mean(key, VARY_KEYS)}; '
                  f'keys: {list(VARY_KEYS)}')
        if isinstance(spec, list):
            if not spec:
                _fail(f'{where}: empty list (no run would fly)')
            lists[key] = [_check_value(where, key, v) for v in spec]
        elif isinstance(spec, dict) and ('uniform' in spec or 'choice' in spec):
            randoms.append(_random_spec(where, key, spec))
        elif isinstance(spec, dict):
            lists[key] = _range_values(where, key, spec)
        else:
            _fail(f'{where}: must be a list, a range {{from, to, step}} / {{linspace: '
                  f'[a, b, n]}} or a random draw {{uniform: [low, high]}} / {{choice: '
                  f'[...]}}, got {spec!r}')
    if count is not None and not randoms:
        _fail(f'{name}: count is the number of random draws, but nothing is drawn at random')
    explicit = _explicit_runs(name, raw.get('runs'))
    if explicit is not None and vary:
        _fail(f'{name}: give either vary (a product of values) or runs (a list of cases), '
              'not both')
    draws = (count or 1) if randoms else 1
    scenario = _load_base(name, raw['scenario'], base_dir)
    if duration is not None:
        scenario = scenario.replace(duration_s=float(duration))
    keys = tuple(lists) + tuple(r.key for r in randoms)
    runs = []
    if explicit is not None:
        # Every key any case sets, in the order they first appear (the table's columns).
        keys = tuple(dict.fromkeys(k for inputs in explicit for k in inputs))
        runs = [Run(i, inputs, run_seed(seed, i)) for i, inputs in enumerate(explicit)]
    for combo in itertools.product(*lists.values()) if explicit is None else ():
        for draw in range(draws):
            rng = np.random.default_rng(np.random.SeedSequence([seed, 1, draw]))
            inputs = dict(zip(lists, combo, strict=True))
            inputs.update({r.key: r.draw(rng) for r in randoms})
            index = len(runs)
            runs.append(Run(index, inputs, run_seed(seed, index)))
    campaign = Campaign(name=name, scenario_name=raw['scenario'], scenario=scenario,
                        seed=seed, keys=keys, runs=runs, description=description)
    # A fault key on a scenario without a fault: now, not later (every explicit case: each
    # may set other keys).
    for run in runs if explicit is not None else runs[:1]:
        campaign.case(run)
    return campaign


def _explicit_runs(name: str, items: Any) -> list[dict[str, Any]] | None:
    """``runs:``: a list of cases, each a mapping of VARY_KEYS to one value (None: absent)."""
    if items is None:
        return None
    if not isinstance(items, list) or not items:
        _fail(f'{name}: runs must be a non-empty list of cases ({{motor: 1, loss: 0.3, '
              f'fault_t: 5.0, ...}}), got {items!r}')
    out = []
    for i, item in enumerate(items):
        where = f'{name}: runs[{i}]'
        if not isinstance(item, dict):
            _fail(f'{where}: a case is a mapping of {list(VARY_KEYS)}, got {item!r}')
        for key in item:
            if key not in VARY_KEYS:
                _fail(f'{where}: unknown key {key!r}{_did_you_mean(key, VARY_KEYS)}; '
                      f'keys: {list(VARY_KEYS)}')
        out.append({key: _check_value(f'{where}.{key}', key, value)
                    for key, value in item.items()})
    return out


def _load_base(name: str, scenario: str, base_dir: Path | None) -> HeadlessScenario:
    """The campaign's scenario, checked by the runner's rules (the nodes' parameter tables).

    A relative path is taken from the campaign file's folder first.
    """
    # The runner's scenario module reaches the node parameter tables (and with them rclpy):
    # imported in the command's process only; the workers receive a HeadlessScenario.
    from quadftc_ros.runner.scenario import ScenarioError, load_scenario

    target = scenario
    if base_dir is not None and scenario.endswith(('.yaml', '.yml')) \
            and (base_dir / scenario).is_file():
        target = str(base_dir / scenario)
    try:
        loaded = load_scenario(target)
    except ScenarioError as error:
        raise CampaignError(f'{name}: scenario: {error}') from None
    if loaded.variants:
        names = [run.variant for run in loaded.expand()]
        _fail(f'{name}: scenario {scenario!r} has variants {names}: name one as '
              f'{scenario}/VARIANT')
    return HeadlessScenario.from_scenario(loaded)


def load_campaign(name_or_path: str) -> Campaign:
    """Read and expand a campaign file (CampaignError with one line on a bad file)."""
    path = campaign_path(name_or_path)
    try:
        raw = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError) as error:
        raise CampaignError(f'{path}: cannot read: {error}') from None
    except yaml.YAMLError as error:
        mark = getattr(error, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark is not None else ''
        raise CampaignError(f'{path}: not valid YAML{where}') from None
    return parse_campaign(raw, path.stem, path.parent)
