"""Replica ensembles (e.g. DSMC with independent seeds) on Dask, and the shared CLI options.

* :func:`run_replicas` runs ``fn(seed)`` for each seed, in-process or on a Dask client;
* :func:`combine_replicas` turns the list of results into means and standard errors
  over replicas (``std(ddof=1) / sqrt(R)``), for dicts (nested), arrays and scalars;
* :func:`add_distributed_options` adds ``--replicas/--scheduler/--workers`` to a parser
  and :func:`client_from_args` opens the matching client.

Replica ``i`` of a run with ``--seed S`` uses seed ``S + i`` (:func:`replica_seeds`), so
any replica can be rerun alone with ``--seed S+i``.
"""
from __future__ import annotations

import argparse
import contextlib
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .engine import dask_client

__all__ = [
    "run_replicas",
    "combine_replicas",
    "ReplicaStats",
    "replica_seeds",
    "add_distributed_options",
    "client_from_args",
    "check_distributed_args",
]


def replica_seeds(seed: int, replicas: int) -> list[int]:
    """Seeds of the replicas: ``seed, seed + 1, ..., seed + replicas - 1``."""
    if not isinstance(replicas, (int, np.integer)) or replicas < 1:
        raise ValueError(f"replicas = {replicas!r} is outside the valid range: an integer >= 1")
    return [int(seed) + i for i in range(int(replicas))]


def run_replicas(fn: Callable[[int], Any], seeds: Sequence[int], client: Any = None, progress: bool = False) -> list:
    """``[fn(s) for s in seeds]``, in that order; on ``client`` (a dask Client) one task per seed.

    ``fn`` must be picklable (a module-level function or a ``functools.partial`` of one)
    to go to Dask workers.  An exception in any replica is raised here after the others
    were cancelled.
    """
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds is empty: give at least one replica")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds {seeds} repeat a seed: replicas must be independent")
    if client is None:
        if progress:
            from tqdm.auto import tqdm

            return [fn(s) for s in tqdm(seeds, desc="replicas", unit="replica")]
        return [fn(s) for s in seeds]
    futures = client.map(fn, seeds, pure=False)
    try:
        if progress:
            from dask.distributed import progress as dprogress

            dprogress(futures)
        return client.gather(futures)
    except BaseException:
        client.cancel(futures)
        raise


@dataclass(frozen=True)
class ReplicaStats:
    """Means and standard errors over replicas, with the structure of one replica's result.

    ``stderr`` is ``std(ddof=1) / sqrt(n)`` (NaN for a single replica).  Non-numeric
    leaves (strings, None) that agree across replicas are kept as they are in ``mean``
    and are None in ``stderr``.
    """

    mean: Any
    stderr: Any
    n: int


def _combine(values: list, path: str):
    first = values[0]
    if isinstance(first, Mapping):
        keys = list(first)
        for v in values[1:]:
            if not isinstance(v, Mapping) or list(v) != keys:
                raise ValueError(f"replica results differ in their keys at {path or 'top level'}: {keys} vs {list(v) if isinstance(v, Mapping) else type(v).__name__}")
        m, s = {}, {}
        for k in keys:
            m[k], s[k] = _combine([v[k] for v in values], f"{path}.{k}" if path else str(k))
        return m, s
    if isinstance(first, (str, bytes)) or first is None:
        if any(v != first for v in values):
            raise ValueError(f"replica results differ in the non-numeric value at {path}: {values[:3]}")
        return first, None
    try:
        arr = np.asarray(values, dtype=float)
    except (ValueError, TypeError):
        shapes = {np.shape(v) for v in values}
        raise ValueError(f"replica results at {path or 'top level'} cannot be stacked (shapes {sorted(shapes)})") from None
    n = arr.shape[0]
    mean = arr.mean(axis=0)
    if n > 1:
        err = arr.std(axis=0, ddof=1) / math.sqrt(n)
    else:
        err = np.full_like(mean, np.nan)
    if np.ndim(first) == 0:
        return float(mean), float(err)
    return mean, err


def combine_replicas(results: Sequence[Any]) -> ReplicaStats:
    """Means and standard errors over replicas of dicts (nested), arrays or numbers.

    Arrays must have the same shape in every replica (e.g. the same output times).
    """
    results = list(results)
    if not results:
        raise ValueError("results is empty: nothing to combine")
    mean, err = _combine(results, "")
    return ReplicaStats(mean=mean, stderr=err, n=len(results))


# --- CLI ------------------------------------------------------------------------------------
def _nonneg_int(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not an integer >= 0") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{v} is outside the valid range: an integer >= 0 (0 = in-process, no Dask)")
    return v


def _pos_int(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not an integer >= 1") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{v} is outside the valid range: an integer >= 1")
    return v


def add_distributed_options(parser: argparse.ArgumentParser, replicas: bool = True) -> argparse.ArgumentParser:
    """Add ``[--replicas R] [--scheduler ADDRESS | --workers N]`` to ``parser``.

    Without ``--scheduler`` or ``--workers``: in-process for a single replica, else a local
    Dask cluster with one worker per CPU (``client_from_args`` decides).
    """
    g = parser.add_argument_group("distributed execution (Dask)")
    if replicas:
        g.add_argument(
            "--replicas", type=_pos_int, default=1, metavar="R",
            help="independent replicas with seeds SEED, SEED+1, ..., combined into means and standard errors (default 1)",
        )
    mx = g.add_mutually_exclusive_group()
    mx.add_argument(
        "--scheduler", default=None, metavar="ADDRESS",
        help="address of a running Dask scheduler (tcp://host:8786) or a scheduler file (JSON); "
        "e.g. one started by dask-jobqueue on SLURM (docs/sweeps.md)",
    )
    mx.add_argument(
        "--workers", type=_nonneg_int, default=None, metavar="N",
        help="start a local Dask cluster of N worker processes (default: one per CPU); 0 runs in-process without Dask",
    )
    return parser


def check_distributed_args(args: argparse.Namespace) -> None:
    """Validate the options before any work (ValueError naming the option)."""
    if getattr(args, "scheduler", None) is not None and not str(args.scheduler).strip():
        raise ValueError("--scheduler '' is empty: give tcp://host:port or a scheduler file")


@contextlib.contextmanager
def client_from_args(args: argparse.Namespace, tasks: int | None = None):
    """The Dask client the options ask for, or None (in-process).

    ``tasks``: how many tasks will run; with no option given and a single task (one
    replica), no cluster is started.
    """
    check_distributed_args(args)
    scheduler, workers = getattr(args, "scheduler", None), getattr(args, "workers", None)
    if scheduler is None and workers is None and tasks is not None:
        import os

        workers = 0 if tasks <= 1 else min(tasks, os.cpu_count() or 1)
    with dask_client(scheduler, workers) as client:
        yield client
