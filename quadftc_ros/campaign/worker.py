"""What a Dask worker runs: one campaign run -> one table row (an error is a row too).

Only the standard library at import: the worker's environment (loopback DDS, QUADFTC_JIT
as the command has it) is set before the cores are imported, and the scenario arrives as
a plain dict so that unpickling it imports nothing.
"""

from __future__ import annotations

import os
import sys
import time
import traceback
from typing import Any

__all__ = ['run_case', 'ROW_ERROR_KEY']

ROW_ERROR_KEY = 'error'
#: QUADFTC_JIT when this process first imported the cores (None: not yet imported).
_jit_at_import: str | None = None


def _environment(jit: str | None) -> None:
    """Loopback DDS and the command's QUADFTC_JIT in this worker process.

    No run starts DDS, but a stray import must not reach the network; QUADFTC_JIT only
    counts before core/compiled.py is imported.
    """
    global _jit_at_import
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    wanted = '1' if jit is None else jit
    if 'quadftc_ros.core.compiled' in sys.modules:
        current = _jit_at_import if _jit_at_import is not None \
            else os.environ.get('QUADFTC_JIT', '1')
        if current.strip() != wanted.strip():
            raise RuntimeError(f'this worker imported the cores with QUADFTC_JIT={current}, '
                               f'the campaign runs with QUADFTC_JIT={wanted}: start the '
                               f'workers with QUADFTC_JIT={wanted}')
        return
    os.environ['QUADFTC_JIT'] = wanted
    _jit_at_import = wanted


def run_case(index: int, case: dict[str, Any], inputs: dict[str, Any], seed: int,
             jit: str | None = None) -> dict[str, Any]:
    """Fly run ``index`` (``case``: HeadlessScenario fields) and return its table row.

    The row: ``run``, the inputs, ``seed``, every outcome field, ``error`` ('' when the
    run flew; else the exception's type and message, the outcomes left at their defaults).
    """
    started = time.perf_counter()
    row: dict[str, Any] = {'run': int(index), **inputs, 'seed': int(seed)}
    try:
        _environment(jit)
        from quadftc_ros.core.headless import HeadlessScenario, run_headless

        fields = dict(case)
        fields['faults'] = tuple(tuple(f) for f in fields.get('faults', ()))
        fields['initial_position'] = tuple(fields['initial_position'])
        outcome = run_headless(HeadlessScenario(**fields))
        row.update(outcome.as_dict())
        row[ROW_ERROR_KEY] = ''
    except Exception as error:  # noqa: BLE001 - a failed run is a row, not a dead campaign
        try:
            from quadftc_ros.core.headless import Outcome

            row.update(Outcome().as_dict())
        except Exception:  # noqa: BLE001 - the cores do not import: the table fills defaults
            pass
        last = traceback.extract_tb(error.__traceback__)[-1:]
        where = f' ({last[0].filename.rsplit("/", 1)[-1]}:{last[0].lineno})' if last else ''
        row[ROW_ERROR_KEY] = f'{type(error).__name__}: {error}{where}'
        row['wall_time_s'] = time.perf_counter() - started
    return row
