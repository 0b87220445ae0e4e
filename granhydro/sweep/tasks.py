"""One case of a sweep: the task, its folder, its markers and its execution.

Folder layout of a case (``OUT/<name>/``)::

    case.toml      the resolved case (base file with this combination's overrides)
    STARTED.json   written before the runner starts (host, pid, time)
    ...            whatever the runner writes
    DONE.json      written atomically LAST: summary, case hash, runner, file manifest
    FAILED.json    instead of DONE.json when the runner raised: error and traceback

A case is *complete* iff ``DONE.json`` parses, its hash matches the case text and the
runner, and every file of its manifest is present with the recorded size (and, with
``verify=True``, the recorded sha256).  Anything else in an existing folder (a failure,
a run cut short, a case whose text changed) is *redone*: the folder is emptied first.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import socket
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..output import atomic_write_text

__all__ = [
    "Task",
    "Outcome",
    "DONE",
    "FAILED",
    "STARTED",
    "CASE_FILE",
    "case_hash",
    "case_status",
    "execute_task",
    "read_done",
    "clean_case_dir",
]

DONE = "DONE.json"
FAILED = "FAILED.json"
STARTED = "STARTED.json"
CASE_FILE = "case.toml"
_MARKERS = (DONE, FAILED, STARTED, CASE_FILE)

Runner = Callable[[str, Path], Mapping[str, float]]


def case_hash(case_text: str, runner_id: str) -> str:
    """sha256 of the runner's id and the resolved case text (what decides a case's result)."""
    h = hashlib.sha256()
    h.update(runner_id.encode())
    h.update(b"\0")
    h.update(case_text.encode())
    return h.hexdigest()


@dataclass(frozen=True)
class Task:
    """One combination: the resolved case text and where its outputs go."""

    name: str
    params: dict[str, Any]
    case_text: str
    outdir: str
    runner_id: str

    @property
    def hash(self) -> str:
        return case_hash(self.case_text, self.runner_id)

    @property
    def path(self) -> Path:
        return Path(self.outdir)


@dataclass(frozen=True)
class Outcome:
    """What became of a task.

    status: ``done`` (ran now), ``skipped`` (complete from an earlier run), ``failed``
    (the runner raised or its worker died; ``error`` and ``traceback`` say why) or
    ``cancelled`` (interrupted before it finished).
    """

    name: str
    status: str
    summary: dict[str, float] = field(default_factory=dict)
    error: str = ""
    traceback: str = ""
    elapsed_s: float = math.nan
    host: str = ""


def _manifest(outdir: Path) -> dict[str, int]:
    out = {}
    for p in sorted(outdir.rglob("*")):
        rel = p.relative_to(outdir).as_posix()
        if p.is_file() and rel != DONE and not p.name.startswith("."):
            out[rel] = p.stat().st_size
    return out


def _sha256(p: Path) -> str:
    h = hashlib.sha256()
    with open(p, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_done(outdir: str | os.PathLike) -> dict | None:
    """The parsed ``DONE.json`` of a case folder, or None if absent or unreadable."""
    p = Path(outdir) / DONE
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def case_status(task: Task, verify: bool = False) -> str:
    """``complete``, ``failed``, ``stale`` (done for another case text or runner), ``partial`` or ``new``."""
    d = task.path
    if not d.exists():
        return "new"
    done = read_done(d)
    if done is not None:
        if done.get("case_sha256") != task.hash:
            return "stale"
        files = done.get("files", {})
        for rel, size in files.items():
            p = d / rel
            if not p.is_file() or p.stat().st_size != size:
                return "partial"
        if verify:
            for rel, digest in done.get("sha256", {}).items():
                if _sha256(d / rel) != digest:
                    return "partial"
        return "complete"
    if (d / FAILED).exists():
        return "failed"
    return "partial"


def clean_case_dir(outdir: Path) -> None:
    """Empty a case folder before a (re)run; refuse one that granhydro did not make."""
    if not outdir.exists():
        return
    if not outdir.is_dir():
        raise FileExistsError(f"case folder {outdir} exists and is not a folder")
    entries = list(outdir.iterdir())
    if entries and not any((outdir / m).exists() for m in _MARKERS):
        raise FileExistsError(
            f"case folder {outdir} exists, is not empty and has none of the sweep markers "
            f"({', '.join(_MARKERS)}): move it away or choose another --out"
        )
    shutil.rmtree(outdir)


def _json_float(x: Any) -> float:
    v = float(x)
    return v


def execute_task(task: Task, runner: Runner | str, verify: bool = False) -> Outcome:
    """Run one case in its own folder (on a worker or in-process) and write its markers.

    The runner's exceptions are caught and recorded in ``FAILED.json``; KeyboardInterrupt
    and SystemExit pass through (the folder then has no DONE.json and is redone next time).
    """
    os.environ.setdefault("FIPY_SOLVERS", "scipy")  # before any FiPy import on a worker
    d = task.path
    if case_status(task, verify=verify) == "complete":
        done = read_done(d)
        return Outcome(task.name, "skipped", dict(done.get("summary", {})), elapsed_s=done.get("elapsed_s", math.nan))
    host = socket.gethostname()
    clean_case_dir(d)
    d.mkdir(parents=True)
    atomic_write_text(d / CASE_FILE, task.case_text)
    started = time.time()
    atomic_write_text(
        d / STARTED,
        json.dumps({"name": task.name, "host": host, "pid": os.getpid(), "started": started, "runner": task.runner_id}),
    )
    t0 = time.perf_counter()
    try:
        if isinstance(runner, str):
            from .runners import get_runner

            runner = get_runner(runner)
        raw = runner(task.case_text, d)
        if not isinstance(raw, Mapping):
            raise TypeError(f"runner returned {type(raw).__name__}, expected a dict of summary quantities")
        summary = {str(k): _json_float(v) for k, v in raw.items()}
    except Exception as exc:  # noqa: BLE001 - recorded, reported, and the sweep goes on
        elapsed = time.perf_counter() - t0
        tb = traceback.format_exc()
        err = f"{type(exc).__name__}: {exc}"
        atomic_write_text(
            d / FAILED,
            json.dumps({"name": task.name, "error": err, "traceback": tb, "host": host, "elapsed_s": elapsed}, indent=1),
        )
        return Outcome(task.name, "failed", error=err, traceback=tb, elapsed_s=elapsed, host=host)
    elapsed = time.perf_counter() - t0
    record = {
        "name": task.name,
        "params": task.params,
        "summary": summary,
        "case_sha256": task.hash,
        "runner": task.runner_id,
        "host": host,
        "started": started,
        "elapsed_s": elapsed,
        "files": _manifest(d),
    }
    record["sha256"] = {rel: _sha256(d / rel) for rel in record["files"]}
    atomic_write_text(d / DONE, json.dumps(record, indent=1))  # LAST: marks the case complete
    return Outcome(task.name, "done", summary, elapsed_s=elapsed, host=host)


def record_failure(task: Task, error: str, tb: str = "") -> Outcome:
    """Record a failure seen by the client (e.g. the worker process died) in ``FAILED.json``."""
    d = task.path
    d.mkdir(parents=True, exist_ok=True)
    atomic_write_text(d / FAILED, json.dumps({"name": task.name, "error": error, "traceback": tb, "host": ""}, indent=1))
    return Outcome(task.name, "failed", error=error, traceback=tb)
