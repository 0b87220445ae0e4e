"""Parameter sweeps and replica ensembles across processes and machines (Dask).

The solver stays serial per case; a sweep runs every combination of ``--vary``
parameters as its own case (own folder, own resolved TOML, markers written last), and a
replica ensemble runs one task per seed.  Dask (``pip install 'granhydro[dask]'``) is
imported only when a cluster is asked for; ``workers = 0`` runs in-process.

See docs/sweeps.md.
"""
from .engine import DASK_MISSING, SweepResult, dask_client, make_tasks, run_tasks
from .replicas import (
    ReplicaStats,
    add_distributed_options,
    client_from_args,
    combine_replicas,
    replica_seeds,
    run_replicas,
)
from .runners import DEFAULT_RUNNER, RUNNERS, case_parameters, get_runner, linear_theory, runner_id
from .spec import VarySpec, apply_overrides, combinations, parse_vary
from .summary import plot_summary, summary_columns, write_summary
from .tasks import CASE_FILE, DONE, FAILED, STARTED, Outcome, Task, case_status, execute_task

__all__ = [
    "DASK_MISSING", "SweepResult", "dask_client", "make_tasks", "run_tasks",
    "ReplicaStats", "add_distributed_options", "client_from_args", "combine_replicas", "replica_seeds", "run_replicas",
    "DEFAULT_RUNNER", "RUNNERS", "case_parameters", "get_runner", "linear_theory", "runner_id",
    "VarySpec", "apply_overrides", "combinations", "parse_vary",
    "plot_summary", "summary_columns", "write_summary",
    "CASE_FILE", "DONE", "FAILED", "STARTED", "Outcome", "Task", "case_status", "execute_task",
    "run_sweep",
]


def run_sweep(base_text, specs, outdir, runner=DEFAULT_RUNNER, client=None, *, verify=False, progress=True,
              validate=None, on_outcome=None, summary=True, plot=True):
    """Build the tasks, run them (``client`` None: in-process) and write the summary table.

    ``specs``: VarySpec objects or ``--vary`` strings.  Returns the :class:`SweepResult`.
    """
    from pathlib import Path

    specs = [parse_vary(s) if isinstance(s, str) else s for s in specs]
    if not specs:
        raise ValueError("no --vary given: a sweep needs at least one varied parameter")
    rid = runner_id(runner)
    if isinstance(runner, str):
        get_runner(runner)  # unknown name: fail before any work
    tasks = make_tasks(base_text, specs, outdir, rid, validate=validate)
    Path(outdir).mkdir(parents=True, exist_ok=True)
    result = run_tasks(tasks, runner, client, verify=verify, progress=progress, on_outcome=on_outcome)
    if summary:
        write_summary(result, outdir, [s.name for s in specs], base_text, rid, plot=plot)
    return result
