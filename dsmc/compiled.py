"""Whether the compiled DSMC engine (:mod:`dsmc.kernels`, numba) can run here.

:func:`available` says whether numba is importable (checked once per process), :func:`require`
raises a clear error naming the parameter when it is not; ``kernel = "auto"`` falls back to the
numpy reference path then.  :func:`kernel_meta` is what every DSMC output's metadata records of the
compiler (``numba``: its version).
"""
from __future__ import annotations

__all__ = ["available", "compile_note", "kernel_meta", "numba_version", "require"]

_numba = None
_import_error: str | None = None


def _try_import() -> None:
    global _numba, _import_error
    if _numba is not None or _import_error is not None:
        return
    try:
        import numba
    except Exception as exc:  # ImportError, or a numba that does not support this numpy
        _import_error = f"{type(exc).__name__}: {exc}"
    else:
        _numba = numba


def available() -> bool:
    """Whether numba can be imported (checked once per process)."""
    _try_import()
    return _numba is not None


def numba_version() -> str | None:
    """The version of the importable numba (``None`` without one)."""
    return _numba.__version__ if available() else None


def kernel_meta(kernel: str) -> dict:
    """What a run's metadata records of its kernel beyond its name: ``{"numba": version}`` for the compiled one
    (compiled results may depend on the compiler: a run says which built it), nothing for numpy."""
    return {"numba": numba_version()} if kernel == "numba" else {}


def require() -> None:
    """Raise a clear error when numba is missing."""
    if not available():
        raise ValueError(f"kernel = 'numba' needs the numba package, which is not importable here ({_import_error}); "
                         "install it with pip install 'granhydro[fast]' or use kernel 'numpy' or 'auto'")


def compile_note(kernel: str = "auto") -> str | None:
    """A line for the user when the compiled DSMC kernels (:mod:`dsmc.kernels`) are not yet in numba's disk
    cache: the first run after an install compiles them (up to about a minute), else None;
    None also for ``kernel = "numpy"`` or without numba (:mod:`granhydro.numba_cache`)."""
    if kernel == "numpy" or not available():
        return None
    from granhydro.numba_cache import first_compile_note

    from . import kernels as K

    cached = [f for f in vars(K).values() if hasattr(f, "signatures") and hasattr(getattr(f, "_cache", None), "_cache_file")]
    return first_compile_note(cached, "DSMC kernels") if cached else None
