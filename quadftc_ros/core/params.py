"""Parameters written once: a ParamSpec on the core config field, everything else derived.

A core config (a dataclass of gains and settings) carries, on each field that is a ROS
parameter, its ``ParamSpec`` (name, default, description with unit, declared range,
length, choices, read-only, safe-range rule) as field metadata (``param_field``). From it:

- the node's declarations and ``ros2 param describe`` (``config_specs`` -> the node's table,
  nodes/common.declare_parameters);
- the core's default (the field default is the spec's, converted: written once);
- ``config_from_params``: one reader for every config, from the flat parameter dict of a
  node or a scenario file, through the same per-value validation the node applies
  (``validate_value``: declared range, then the safe range of core/live_limits.py) and
  then the config's own ``validate()`` (rules across fields);
- docs/parameters.md (tools/parameter_table.py) and the test that config/*.yaml agrees.

No rclpy here: checking a scenario or building a headless loop loads no ROS.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadftc_ros.core import live_limits

__all__ = ['ParamSpec', 'param_field', 'config_specs', 'config_from_params', 'merge_specs',
           'validate_value', 'limit_context', 'context_or_default', 'SAMPLE_TIME']

_SPEC_KEY = 'ros_parameter'
_CONVERT_KEY = 'ros_parameter_convert'


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: default, description with unit, optional numeric range and length.

    Attributes:
        name: parameter name. default: default value (its type is the parameter's type).
        description: what it is, with the unit in brackets. minimum/maximum: inclusive
        bounds for numbers (and for each element of numeric arrays): what the type can
        hold. length: required array length, or None. choices: allowed string values, or
        None. read_only: fixed once declared (rclpy refuses any later change: the node's
        structure, e.g. its step, topics, mode). limit: the name of a rule in
        core/live_limits.RULES, the *safe* range derived from the airframe, sensors or
        world (a value inside minimum/maximum can still break a flight), or None.

    """

    name: str
    default: Any
    description: str
    minimum: float | None = None
    maximum: float | None = None
    length: int | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = False
    limit: str | None = None


#: The loop period every step-driven controller shares (its difference equations are per
#: sample: read-only, and ``set_config`` refuses another one).
SAMPLE_TIME = ParamSpec('ts', 0.01, 'loop period = sim output step [s]', 1e-4, 1.0,
                        read_only=True)


def param_field(spec: ParamSpec, convert: Callable[[Any], Any] | None = None) -> Any:
    """A dataclass field that is the ROS parameter ``spec``; its default is spec.default.

    ``convert`` maps a parameter value to the field's value (default: arrays become float
    numpy arrays, scalars keep their type); e.g. ``math.radians`` for a field in radians
    whose parameter is in degrees, or ``tuple`` for a tuple field.
    """
    metadata = {_SPEC_KEY: spec, _CONVERT_KEY: convert}
    if isinstance(spec.default, (list, tuple)):
        return dataclasses.field(default_factory=lambda: _converted(spec, convert, spec.default),
                                 metadata=metadata)
    return dataclasses.field(default=_converted(spec, convert, spec.default), metadata=metadata)


def _converted(spec: ParamSpec, convert: Callable[[Any], Any] | None, value: Any) -> Any:
    if convert is not None:
        return convert(value)
    if isinstance(spec.default, (list, tuple)):
        if all(isinstance(item, str) for item in spec.default):
            return tuple(str(item) for item in value)
        return np.array([float(item) for item in value])
    if isinstance(spec.default, bool):
        return bool(value)
    if isinstance(spec.default, int):
        return int(value)
    if isinstance(spec.default, float):
        return float(value)
    return value


def _parameter_fields(cls: type) -> list[tuple[dataclasses.Field, ParamSpec]]:
    return [(f, f.metadata[_SPEC_KEY]) for f in dataclasses.fields(cls)
            if _SPEC_KEY in f.metadata]


def config_specs(*classes: type, exclude: Iterable[str] = ()) -> tuple[ParamSpec, ...]:
    """The parameters of one or more configs, in field order, shared names once.

    A name in ``exclude`` is left out (e.g. ``ts``: the node's base table declares it).
    """
    return merge_specs(*([spec for _, spec in _parameter_fields(cls)] for cls in classes),
                       exclude=exclude)


def merge_specs(*groups: Iterable[ParamSpec], exclude: Iterable[str] = ()
                ) -> tuple[ParamSpec, ...]:
    """Concatenate tables, each name once; two different specs of one name are an error.

    A parameter shared by two configs (the rate laws' ``torque_limit``) is one ParamSpec
    object used by both fields: written once, so they can never disagree.
    """
    skip = set(exclude)
    merged: dict[str, ParamSpec] = {}
    for group in groups:
        for spec in group:
            if spec.name in skip:
                continue
            if spec.name in merged and merged[spec.name] != spec:
                raise ValueError(f'parameter {spec.name} is declared twice, differently: '
                                 f'{merged[spec.name]} and {spec}')
            merged.setdefault(spec.name, spec)
    return tuple(merged.values())


def config_from_params(cls: type, values: Mapping[str, Any], *,
                       context: live_limits.LimitContext | None = None, **fixed: Any) -> Any:
    """Build config ``cls`` from flat parameters {name: value}; a missing name keeps the default.

    Every value given is checked against its declared range, length and choices as the
    node checks it (``validate_value``), and with a ``context`` (the vehicle, step and world
    it flies in) against its safe range too; then the config's own ``validate()`` runs its
    rules across fields. Without a context the safe ranges are not applied: they belong to
    a vehicle (the package's airframe is not every caller's), and a headless study may fly
    outside them on purpose (test/core/test_live_limits.py does, to show why they exist).
    ``fixed`` sets fields by attribute name (values the caller derives, not parameters).

    Raises:
        ValueError: the first invalid value, with its reason.

    """
    kwargs: dict[str, Any] = dict(fixed)
    for item, spec in _parameter_fields(cls):
        if spec.name not in values or item.name in fixed:
            continue
        value = values[spec.name]
        if isinstance(value, np.ndarray):
            value = value.tolist()
        reason = validate_value(spec, value, context, safe=context is not None)
        if reason is not None:
            raise ValueError(reason)
        kwargs[item.name] = _converted(spec, item.metadata[_CONVERT_KEY], value)
    config = cls(**kwargs)
    validate = getattr(config, 'validate', None)
    if validate is not None:
        validate()
    return config


def validate_value(spec: ParamSpec, value: Any,
                   context: live_limits.LimitContext | None = None, *,
                   safe: bool = True) -> str | None:
    """Return the reason ``value`` is invalid for ``spec``, or None when it is valid.

    The declared range first, then (``safe``) the safe range of ``spec.limit``
    (core/live_limits.py) in ``context`` (the node's vehicle; default the package's own, as
    the runner's pre-launch check of a scenario's overrides sees it).
    """
    items: Sequence[Any]
    if isinstance(spec.default, (list, tuple)):
        if isinstance(value, str) or (not isinstance(value, (list, tuple))
                                       and not hasattr(value, '__len__')):
            return f'{spec.name} must be an array'
        items = list(value)
        if spec.length is not None and len(items) != spec.length:
            return f'{spec.name} must have {spec.length} elements, got {len(items)}'
    else:
        items = [value]
    for item in items:
        if isinstance(item, (int, float)) and not isinstance(item, bool):
            if isinstance(item, float) and not math.isfinite(item):
                return f'{spec.name} must be finite, got {item}'
            if spec.minimum is not None and item < spec.minimum:
                return f'{spec.name} must be >= {spec.minimum}, got {item}'
            if spec.maximum is not None and item > spec.maximum:
                return f'{spec.name} must be <= {spec.maximum}, got {item}'
    if spec.choices is not None:
        for item in items:     # each element of a string array, or the one value
            if item not in spec.choices:
                return f'{spec.name} must be one of {list(spec.choices)}, got {item!r}'
    if spec.limit is not None and safe:
        return live_limits.check_value(spec.limit, spec.name, value, context)
    return None


def limit_context(values: dict[str, Any]) -> live_limits.LimitContext:
    """The safe-range context of a node from its own start-up values.

    Its nominal airframe (``airframe_file``), its step (``ts`` or ``period``) and world
    (``world``, else the package's); the sensor model and the neighbouring loops' gains are
    the package's (config/), since a node cannot see another node's parameters.
    """
    airframe = values.get('airframe_file') or ''
    ts = values.get('ts', values.get('period', 0.01))
    output_rate = values.get('output_rate_hz')
    if output_rate:
        ts = 1.0 / float(output_rate)
    world = values.get('world') or ''
    return live_limits.context_for(str(airframe), float(ts), str(world))


def context_or_default(values: dict[str, Any]) -> live_limits.LimitContext:
    """The node's context; the package's when its airframe or world cannot be loaded.

    A file the node cannot load is the node's own error to report, as it did before (the
    sim's airframe file, say, needs no nominal section): not a reason to refuse it here.
    """
    try:
        return limit_context(values)
    except ValueError:
        return live_limits.default_context()
