"""ROS 2 parameter files (``--params-file`` YAML) read as rcl reads them, with one-line errors.

rcl turns a syntax error, a missing file, a list mixing types (``[0.2, 0, 0, 0]``) or a
section that is not a mapping into an ``RCLError`` traceback, and silently ignores a section
no node matches, a misspelt key, or a file that is not a mapping at all. This module checks
a file first, so that a node (``nodes/common.run_nodes``) or a headless tool
(``load_node_parameters`` below) refuses it with one line naming the file and why.

A file maps node names (``/sim``, ``sim``, ``/uav1/sim``, wildcards ``/**``, ``/*``,
``/**/sim``; namespaces may also nest as mappings) to ``ros__parameters:`` mappings, whose
nested mappings are dotted names (``mission: {end: land}`` is ``mission.end``).
"""

from __future__ import annotations

import difflib
from collections.abc import Collection, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from quadftc_ros.core.airframe import default_config_dir

__all__ = ['ParamsFileError', 'read_params_file', 'load_node_parameters', 'params_file_arguments',
           'section_applies', 'is_specific', 'parameters_for', 'check_params_files',
           'did_you_mean']

PARAMS_KEY = 'ros__parameters'


class ParamsFileError(ValueError):
    """A parameter file that cannot be read, is malformed, or names what nothing declares."""


def _one_line(error: yaml.YAMLError) -> str:
    mark = getattr(error, 'problem_mark', None)
    problem = getattr(error, 'problem', None) or str(error).replace('\n', ' ')
    where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark is not None else ''
    return f'{problem}{where}'


def read_params_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """The sections of a parameter file: {node key with a leading '/': {name: value}}.

    Raises:
        ParamsFileError: a missing or unreadable file, a YAML syntax error, an empty file,
            a file or section that is not a mapping, a key beside ``ros__parameters``, a
            value rcl cannot take (a list mixing types, a nested list, no value).

    """
    try:
        text = Path(path).read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as error:
        reason = getattr(error, 'strerror', None) or str(error)
        raise ParamsFileError(f'cannot read parameter file {path}: {reason}') from None
    try:
        documents = [d for d in yaml.safe_load_all(text) if d is not None]
    except yaml.YAMLError as error:
        raise ParamsFileError(f'parameter file {path} is not valid YAML: '
                              f'{_one_line(error)}') from None
    if not documents:
        raise ParamsFileError(f'parameter file {path} is empty (expected /<node>: '
                              f'{PARAMS_KEY}: ...)')
    sections: dict[str, dict[str, Any]] = {}
    for document in documents:  # rcl reads every document of the stream, in order
        if not isinstance(document, dict):
            raise ParamsFileError(f'parameter file {path} must map node names to '
                                  f'{PARAMS_KEY}, got a {type(document).__name__}')
        _collect(path, document, '', sections)
    return sections


def _collect(path: str | Path, mapping: Mapping, prefix: str,
             sections: dict[str, dict[str, Any]]) -> None:
    """Walk nested node names down to their ``ros__parameters`` mappings."""
    for key, value in mapping.items():
        name = f'{prefix}/{str(key).strip("/")}'
        if not isinstance(value, dict):
            raise ParamsFileError(f'{path}: {name} must be a mapping with {PARAMS_KEY}, got '
                                  f'{value!r}')
        if PARAMS_KEY not in value:
            _collect(path, value, name, sections)  # a namespace level
            continue
        stray = sorted(str(k) for k in value if k != PARAMS_KEY)
        if stray:
            raise ParamsFileError(f'{path}: {name} has keys beside {PARAMS_KEY}: {stray}')
        params = value[PARAMS_KEY]
        if params is None:  # rcl: "Cannot have a value before ros__parameters"
            raise ParamsFileError(f'{path}: {name}.{PARAMS_KEY} has no parameters (write '
                                  f'{{}} for none)')
        if not isinstance(params, dict):
            raise ParamsFileError(f'{path}: {name}.{PARAMS_KEY} must be a mapping of '
                                  f'parameters, got {params!r}')
        flat = sections.setdefault(name, {})
        _flatten(path, name, params, '', flat)


def _flatten(path: str | Path, node: str, params: Mapping, prefix: str,
             out: dict[str, Any]) -> None:
    for key, value in params.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            _flatten(path, node, value, f'{name}.', out)  # nested = dotted names, as rcl
            continue
        reason = _value_problem(value)
        if reason is not None:
            raise ParamsFileError(f'{path}: {node} {name}: {reason}')
        out[name] = value


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, int):
        return 'integer'
    if isinstance(value, float):
        return 'double'
    return 'string'


def _value_problem(value: Any) -> str | None:
    """Why rcl would refuse ``value`` as a parameter value, or None."""
    if value is None:
        return 'no value'
    if not isinstance(value, list):
        return None
    if any(isinstance(item, (list, dict)) or item is None for item in value):
        return f'a list holds only plain values (no lists, mappings or nulls), got {value!r}'
    kinds = sorted({_kind(item) for item in value})
    if len(kinds) > 1:
        hint = ' (write 0.0, not 0, in a list of doubles)' if kinds == ['double',
                                                                        'integer'] else ''
        return f'a list mixes {" and ".join(kinds)} values{hint}, got {value!r}'
    return None


def params_file_arguments(argv: Sequence[str]) -> list[str]:
    """The ``--params-file`` paths among the ``--ros-args`` of a command line."""
    paths, inside = [], False
    tokens = list(argv)
    for index, token in enumerate(tokens):
        if token == '--ros-args':
            inside = True
        elif token == '--':
            inside = False
        elif inside and token == '--params-file' and index + 1 < len(tokens):
            paths.append(tokens[index + 1])
    return paths


def _tokens(name: str) -> list[str]:
    return [t for t in name.strip('/').split('/') if t]


def _match(pattern: list[str], name: list[str]) -> bool:
    """Match rcl's node-name wildcards: ``*`` is one token, ``**`` any number of them."""
    if not pattern:
        return not name
    head, rest = pattern[0], pattern[1:]
    if head == '**':
        return any(_match(rest, name[i:]) for i in range(len(name) + 1))
    return bool(name) and head in ('*', name[0]) and _match(rest, name[1:])


def section_applies(key: str, node_fqn: str) -> bool:
    """Whether the section ``key`` of a file applies to the node ``node_fqn`` (``/ns/name``)."""
    return _match(_tokens(key), _tokens(node_fqn))


def is_specific(key: str) -> bool:
    """A section naming one node (``/sim``, ``/**/sim``), not a wildcard for all (``/**``)."""
    tokens = _tokens(key)
    return bool(tokens) and '*' not in tokens[-1]


def parameters_for(sections: Mapping[str, Mapping[str, Any]], node_fqn: str
                   ) -> dict[str, Any]:
    """The values that apply to ``node_fqn``: wildcard sections first, its own ones on top."""
    values: dict[str, Any] = {}
    matching = [k for k in sections if section_applies(k, node_fqn)]
    for key in sorted(matching, key=is_specific):  # stable: file order within each kind
        values.update(sections[key])
    return values


def check_params_files(files: Mapping[str, Mapping[str, Mapping[str, Any]]],
                       declared: Mapping[str, Collection[str]]) -> None:
    """Every file applies to a node here, and names only parameters its nodes declare.

    Args:
        files: {path: read_params_file(path)}.
        declared: {node fully qualified name: the parameter names it declares}, for every
            node of the process.

    Raises:
        ParamsFileError: a file none of whose sections matches a node (e.g. ``/sym``), or a
            key in a section naming a node (not a wildcard) that the node does not declare,
            with the closest name and the node's names.

    """
    for path, sections in files.items():
        if not any(section_applies(k, fqn) for k in sections for fqn in declared):
            raise ParamsFileError(
                f'{path}: no section for {", ".join(sorted(declared))} (sections: '
                f'{", ".join(sections) or "none"}; /**/NAME matches NAME in any namespace)')
        for key, values in sections.items():
            if not is_specific(key):
                continue  # a wildcard speaks to many nodes: each takes what it declares
            for fqn, names in declared.items():
                if not section_applies(key, fqn):
                    continue
                unknown = [n for n in values if n not in names]
                if unknown:
                    raise ParamsFileError(
                        f'{path}: {fqn} has no parameter {unknown[0]!r}'
                        f'{did_you_mean(unknown[0], names)}; its parameters: '
                        f'{", ".join(sorted(names))}')


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """' (did you mean 'x'?)' for the closest of ``known``, or ''."""
    close = difflib.get_close_matches(name, list(known), n=1)
    return f' (did you mean {close[0]!r}?)' if close else ''


def load_node_parameters(node: str, path: str | Path | None = None,
                         known: Collection[str] | None = None) -> dict:
    """The ``ros__parameters`` of ``/<node>`` in config/<node>.yaml (or ``path``), flat dict.

    The same file the node loads with ``--params-file``, read by the same rules
    (core/param_files.py): so a headless run and the graph read one set of values, and a
    file the node would refuse is refused here too. Sections apply as in rcl: ``/**``
    first, then ``/<node>`` (or ``<node>``, ``/**/<node>``) on top; nested mappings are
    dotted names.

    Args:
        node: the node's name (root namespace).
        path: the file; default config/<node>.yaml.
        known: the parameter names the node declares; when given, a key of the node's own
            section outside them is an error naming it (rclpy would silently ignore it).

    Raises:
        ParamsFileError (a ValueError): the file cannot be read or parsed, is not a mapping,
            has no section for ``/<node>``, or (with ``known``) names an undeclared key.

    """
    path = Path(path) if path else default_config_dir() / f'{node}.yaml'
    sections = read_params_file(path)
    fqn = f'/{node}'
    if not any(section_applies(key, fqn) for key in sections):
        raise ParamsFileError(f'{path} has no /{node}: ros__parameters section (sections: '
                              f'{", ".join(sections)})')
    if known is not None:
        check_params_files({str(path): sections}, {fqn: set(known)})
    return parameters_for(sections, fqn)
