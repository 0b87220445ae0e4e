"""numba's disk cache, queried: whether a first run will compile (the note the run commands print).

A run's first call of a cached kernel either loads it from numba's cache (``__pycache__/*.nbi``, ``*.nbc``
beside the source) or compiles it, which takes up to about a minute for the hydro and DSMC kernels;
:func:`first_compile_note` turns "no kernel has a cache index yet" into one line for the user; the
commands print it only to a terminal and without ``--no-progress`` (it is progress information).  It reads
a private numba attribute (the cache index path): if numba changes it, there is no note, nothing else.
"""
from __future__ import annotations

import os

__all__ = ["in_disk_cache", "first_compile_note"]


def in_disk_cache(dispatcher) -> bool:
    """Whether numba's disk cache has an index for this ``cache=True`` dispatcher."""
    return os.path.exists(dispatcher._cache._cache_file._index_path)


def first_compile_note(dispatchers, what: str) -> str | None:
    """``"compiling the <what> ..."`` if none of ``dispatchers`` has a cache index yet (the first run after an
    install), else None (also if numba's internals changed).  Not "any": a workflow may never compile some of
    them (a 2D user and the 3D kernel), and the note would then come back on every run."""
    try:
        if any(in_disk_cache(k) for k in dispatchers):
            return None
    except Exception:  # pragma: no cover - numba internals changed
        return None
    return f"compiling the {what} (numba; the first run after an install: up to about a minute, then cached on disk)"
