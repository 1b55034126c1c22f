"""Optional compilation of the hot numeric kernels with numba, plain Python as the fallback.

The kernels are written once, in plain Python float arithmetic (core/dynamics.py
``_kernels``); ``jit()`` gives the decorator that compiles them, or None when they run as
Python: numba not installed, or ``QUADFTC_JIT=0`` in the environment (to debug, or to
compare the two, test/core/test_compiled.py). Compilation is plain IEEE arithmetic (no
fast-math, Python's error model), so both forms give the same numbers to the bit; the
compiled code is cached on disk next to the source (numba ``cache=True``), so only the
first process after a change pays the compile time (a few seconds).
"""

from __future__ import annotations

import os

__all__ = ['jit', 'enabled']


def enabled() -> bool:
    """True when the kernels are compiled (numba importable and not disabled)."""
    return jit() is not None


def jit():
    """numba.njit(cache=True) when available and not disabled by QUADFTC_JIT=0, else None."""
    if os.environ.get('QUADFTC_JIT', '1').strip() == '0':
        return None
    try:
        import numba
    except ImportError:
        return None
    return numba.njit(cache=True, nogil=True)
