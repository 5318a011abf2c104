"""Optional numba compilation for small hot kernels.

Kernels are written in plain scalar Python/numpy that runs unchanged without numba; when
numba is importable (and ``HEXFTC_NUMBA`` is not ``0``) they are compiled with
``cache=True`` so each process pays the JIT cost once per source change, not per start.
"""

from __future__ import annotations

import os

ENABLED = os.environ.get("HEXFTC_NUMBA", "1") != "0"

try:  # pragma: no cover - exercised implicitly
    if not ENABLED:
        raise ImportError
    import numba as _numba
except ImportError:  # pragma: no cover
    _numba = None
    ENABLED = False


def njit(*args, **kwargs):
    """``numba.njit(cache=True, ...)`` when available, otherwise the identity decorator."""
    if _numba is None:
        if len(args) == 1 and callable(args[0]) and not kwargs:
            return args[0]
        return lambda f: f
    kwargs.setdefault("cache", True)
    kwargs.setdefault("fastmath", False)
    return _numba.njit(*args, **kwargs)
