"""Running many independent cases: in-process, on a local Dask cluster, or on a real one.

The FiPy solver is serial per case (its periodic grids do not run under MPI), so the
scale-out is across cases and replicas: each case is one Dask task on one worker
process with one thread.
"""
from __future__ import annotations

import contextlib
import logging
import os
import tomllib
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .spec import VarySpec, apply_overrides, combinations, dump_case, resolve_key
from .tasks import Outcome, Task, case_status, clean_case_dir, execute_task, record_failure

__all__ = ["dask_client", "make_tasks", "run_tasks", "SweepResult", "DASK_MISSING"]

DASK_MISSING = (
    "dask.distributed is not installed: pip install 'granhydro[dask]' "
    "(or run in-process with --workers 0)"
)


def _import_distributed():
    try:
        import dask.distributed as dd
    except ImportError as exc:  # pragma: no cover - depends on the environment
        from ..cliutil import UsageError

        raise UsageError(DASK_MISSING) from exc
    return dd


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[Any]:
    """A ``dask.distributed.Client``, or None for in-process (serial) execution.

    * ``scheduler``: address of a running scheduler (``tcp://host:8786``) or the path of a
      scheduler file (``--scheduler-file`` of dask-scheduler / dask-jobqueue / dask-mpi).
    * otherwise a ``LocalCluster`` of ``workers`` processes with one thread each
      (default: the number of CPUs); ``workers = 0`` means no Dask at all (yields None).

    On exit the client is closed and a local cluster shut down (its workers stop, so an
    interrupted case simply stays unfinished).
    """
    if scheduler is not None and workers is not None:
        raise ValueError("give either --scheduler (a running cluster) or --workers (a local one), not both")
    if workers is not None and (not isinstance(workers, int) or workers < 0):
        raise ValueError(f"workers = {workers!r} is outside the valid range: an integer >= 0 (0 = in-process)")
    if scheduler is None and workers == 0:
        yield None
        return
    dd = _import_distributed()
    if scheduler is not None:
        kw = {"scheduler_file": scheduler} if scheduler.endswith(".json") or os.path.isfile(scheduler) else {"address": scheduler}
        try:
            client = dd.Client(timeout="20s", **kw)
        except (OSError, TimeoutError) as exc:
            raise ValueError(f"scheduler = {scheduler!r}: cannot connect ({exc})") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers if workers is not None else (os.cpu_count() or 1)
    cluster = dd.LocalCluster(
        n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=logging.ERROR
    )
    client = dd.Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def make_tasks(
    base_text: str,
    specs: Sequence[VarySpec],
    outdir: str | os.PathLike,
    runner_id: str,
    validate: Callable[[str], Any] | None = None,
) -> list[Task]:
    """One task per combination of ``specs`` applied to the base case text.

    Every resolved case is built (and, with ``validate``, checked by the scene's loader)
    before anything runs, so a bad value fails the sweep at once with exit status 2.
    """
    try:
        base = tomllib.loads(base_text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"the case file is not valid TOML: {exc}") from None
    keys = {s.name: resolve_key(base, s.name) for s in specs}
    out = Path(outdir)
    tasks = []
    for name, params in combinations(specs):
        case = apply_overrides(base, {keys[k]: v for k, v in params.items()})
        text = dump_case(case)
        if validate is not None:
            try:
                validate(text)
            except Exception as exc:  # noqa: BLE001 - reported as bad input, naming the case
                raise ValueError(f"case {name}: {exc}") from None
        tasks.append(Task(name=name, params=dict(params), case_text=text, outdir=str(out / name), runner_id=runner_id))
    return tasks


@dataclass
class SweepResult:
    """Outcomes in task order (``outcomes[i]`` belongs to ``tasks[i]``)."""

    tasks: list[Task]
    outcomes: list[Outcome]
    interrupted: bool = False
    counts: dict[str, int] = field(default_factory=dict)

    def __post_init__(self):
        self.counts = {}
        for o in self.outcomes:
            self.counts[o.status] = self.counts.get(o.status, 0) + 1

    @property
    def failed(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.status == "failed"]


def run_tasks(
    tasks: Sequence[Task],
    runner: str | Callable,
    client: Any = None,
    *,
    verify: bool = False,
    progress: bool = True,
    on_outcome: Callable[[Outcome], None] | None = None,
) -> SweepResult:
    """Run every task not already complete; failures are recorded and the others go on.

    ``client`` None runs in-process, one case after the other.  On KeyboardInterrupt the
    pending cases are cancelled, every finished case stays as it is, and the returned
    result has ``interrupted = True`` (unfinished cases are ``cancelled``).
    """
    from tqdm.auto import tqdm

    outcomes: dict[str, Outcome] = {}
    todo: list[Task] = []
    for t in tasks:
        st = case_status(t, verify=verify)
        if st == "complete":
            from .tasks import read_done

            done = read_done(t.path)
            outcomes[t.name] = Outcome(t.name, "skipped", dict(done.get("summary", {})), elapsed_s=done.get("elapsed_s", float("nan")))
        else:
            if st != "new":
                clean_case_dir(t.path)  # failed, stale or partial: start afresh (refuses foreign folders)
            todo.append(t)
    bar = tqdm(total=len(todo), desc="sweep", unit="case", disable=not progress or not todo)
    interrupted = False

    def record(o: Outcome):
        outcomes[o.name] = o
        bar.update(1)
        if o.status == "failed":
            bar.write(f"case {o.name} FAILED: {o.error}")
        if on_outcome is not None:
            on_outcome(o)

    try:
        if client is None:
            for t in todo:
                record(execute_task(t, runner, verify=verify))
        else:
            from dask.distributed import as_completed

            futures = {}
            for t in todo:
                f = client.submit(execute_task, t, runner, verify, pure=False, key=f"granhydro-case-{t.name}-{uuid.uuid4().hex[:8]}")
                futures[f.key] = (f, t)
            try:
                for f in as_completed([f for f, _ in futures.values()]):
                    t = futures[f.key][1]
                    try:
                        o = f.result()
                    except Exception as exc:  # noqa: BLE001 - the worker died (KilledWorker) or similar
                        o = record_failure(t, f"{type(exc).__name__}: {exc}")
                    record(o)
            except BaseException:
                client.cancel([f for f, _ in futures.values() if not f.done()])
                raise
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
    result = [outcomes.get(t.name) or Outcome(t.name, "cancelled") for t in tasks]
    return SweepResult(list(tasks), result, interrupted=interrupted)
