"""One scene DSMC replica on the shared run loop (:mod:`granhydro.run`), and its window bookkeeping.

The loop's order (granhydro/run/loop.py, docs/output.md): stop conditions; ``sim.take_step``;
clocks and stops; the updater :class:`WindowSampling` adds the step to the averaging window of
the next snapshot (an explicit step of the loop, not a writer); the writers (window collector,
diagnostics, VTK, checkpoint) read the state; a window whose snapshot was read is reset.
Ctrl-C / SIGTERM, the stop file, error checkpoints and the progress bar are the loop's.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from granhydro.output.writers import Writer
from granhydro.run import Updater

from .engine import SceneDSMC

__all__ = ["STOP_FILE", "RUNNING_FILE", "WINDOWS_DIR", "WindowCollector", "WindowSampling", "run_replica"]

STOP_FILE = "STOP"  #: OUT/STOP asks running replicas (Dask workers) to stop with a checkpoint
RUNNING_FILE = "RUNNING"  #: a replica folder's marker while its replica runs
WINDOWS_DIR = "windows"  #: replica_NNN/windows/window_<step>.npz: the window fields the combined series is built from


def _save_window(folder: Path, w: dict) -> None:
    import json

    from granhydro.output import atomic_path

    folder.mkdir(parents=True, exist_ok=True)
    arrays = {f"f_{k}": np.asarray(v) for k, v in w["fields"].items()}
    arrays.update({f"e_{k}": np.asarray(v) for k, v in (w.get("errors") or {}).items()})
    head = {k: w[k] for k in ("step", "time", "scaled_time", "collisions_per_particle", "steps")}
    arrays["__meta__"] = np.array(json.dumps(head))
    with atomic_path(folder / f"window_{int(w['step']):09d}.npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)


def _load_windows(folder: Path, keep_step: int) -> list[dict]:
    """The saved windows up to ``keep_step`` (later ones, written after the checkpoint, are removed)."""
    import json

    out = []
    if not folder.is_dir():
        return out
    for p in sorted(folder.glob("window_*.npz")):
        step = int(p.stem.split("_")[1])
        if step > keep_step:
            p.unlink(missing_ok=True)
            continue
        with np.load(p, allow_pickle=False) as z:
            w = json.loads(str(z["__meta__"][()]))
            w["fields"] = {k[2:]: z[k] for k in z.files if k.startswith("f_")}
            errs = {k[2:]: z[k] for k in z.files if k.startswith("e_")}
            w["errors"] = errs or None
        out.append(w)
    return out


class WindowCollector(Writer):
    """A writer on the snapshot schedule that keeps each window's scaled fields (a list of dicts).

    With ``folder`` it also saves them (``window_<step>.npz``): the combination over replicas
    reads them after a restart.  When its schedule fires (``update``) the run starts the next
    window after this update's writers have read it; a stop reads the partial window and leaves
    it in place (the stop checkpoint holds its sums, so a restart continues it).
    """

    def __init__(self, schedule, current, folder: Path | None = None, keep_errors: bool = True):
        super().__init__(schedule)
        self.current = current
        self.folder = folder
        self.keep_errors = keep_errors
        self.windows: list[dict] = []
        self.fired = False

    def update(self, clock, snapshot=None, diagnostics=None) -> bool:
        self.fired = super().update(clock, snapshot, diagnostics)
        return self.fired

    def write(self, clock, snapshot, diagnostics) -> None:
        f, e, k = self.current()
        w = {"step": clock.step, "time": clock.time, "scaled_time": clock.scaled_time,
             "collisions_per_particle": clock.collisions_per_particle, "steps": k, "fields": f,
             "errors": e if self.keep_errors else None}
        self.windows = [x for x in self.windows if x["step"] != clock.step] + [w]
        if self.folder is not None:
            _save_window(self.folder, w)

    def resume(self, point, previous=None) -> int:
        keep = super().resume(point, previous)
        if self.folder is not None:
            self.windows = _load_windows(self.folder, keep)
        return keep


def _window_gate(sim: SceneDSMC, schedule_interval: float, s_end: float, window: float):
    """Whether the step just taken lies in the averaging window of the next snapshot."""
    s = sim.s
    eps = 1e-9
    if window <= 0:
        return False
    if schedule_interval > 0:
        j_now = math.floor(s / schedule_interval + eps)
        j_prev = math.floor((s - sim.ds) / schedule_interval + eps)
        if j_now > j_prev:
            return True  # this step fires the snapshot: the last step of its window
        target = (j_now + 1) * schedule_interval
    else:
        target = s_end
    return target - s < window - 1e-12


def _rows_from_csv(path: Path, keys: list, types: dict) -> list[dict]:
    from granhydro.output import read_csv

    if not path.exists():
        return []
    cols, _ = read_csv(path)
    n = len(cols["step"]) if "step" in cols else 0
    return [{k: (int(cols[k][i]) if types.get(k) is int else float(cols[k][i])) for k in keys if k in cols}
            for i in range(n)]


class WindowSampling(Updater):
    """The sampling window as an explicit step of the loop (:class:`granhydro.run.Updater`).

    ``update``: the step just taken is added to the window sums when it lies in the averaging
    window of the next snapshot (:func:`_window_gate`); ``after_writers``: a window whose snapshot
    the writers just read (the collector fired) is reset.  Writers only read.
    """

    def __init__(self, sim: SceneDSMC, collector: WindowCollector, interval: float, s_end: float, window: float,
                 expected: int):
        self.sim, self.collector = sim, collector
        self.interval, self.s_end, self.window, self.expected = interval, s_end, window, expected

    def update(self, clock) -> None:
        if _window_gate(self.sim, self.interval, self.s_end, self.window):
            self.sim.sample()

    def after_writers(self, clock) -> None:
        if self.collector.fired:
            self.sim.sampler.reset(self.expected)
            self.collector.fired = False


def sampling_window(scene) -> float:
    """The scaled-time window each snapshot averages over: ``dsmc.window``, at most ``output.snapshot_interval``
    (when snapshots are scheduled)."""
    window, interval = float(scene.dsmc.window), float(scene.output.snapshot_interval)
    return min(window, interval) if interval > 0 else window


def run_replica(sim: SceneDSMC, out: Path | None, *, vtk: bool, restart_meta: dict | None = None,
                windows_dir: Path | None = None, keep_errors: bool = True, progress: bool = False,
                desc: str = "dsmc", stop_file: Path | None = None) -> dict:
    """Run one replica to the scene's stop condition on the shared run loop (:class:`granhydro.run.RunLoop`),
    writing diagnostics (and VTK, checkpoints) into ``out``.

    ``restart_meta``: the meta of the checkpoint ``sim`` was restored from; the writers then
    resume (docs/output.md, restart protocol) instead of writing the initial state.
    Stops: ``reason`` is the stop condition met, ``"interrupt"`` (Ctrl-C or SIGTERM, taken at the
    end of a step, or ``stop_file`` found) or a raised :class:`DSMCError` (after error.txt and an
    ``error`` checkpoint of the last good state).  Every stop writes a checkpoint.
    ``stop.max_steps`` and ``stop.wall_time`` count from the start of this call; the collisions
    and wall time returned are this call's.
    """
    from granhydro.output import CheckpointWriter, DiagnosticsWriter, Schedule, Writers
    from granhydro.run import RunLoop, RunOutput, Stops

    scene = sim.scene
    st, o, cfg = scene.stop, scene.output, sim.cfg
    interval = o.snapshot_interval
    sched = Schedule(every_scaled_time=interval) if interval > 0 else Schedule()
    window = sampling_window(scene)
    expected = max(1, int(round(window / sim.ds))) if window > 0 else 1
    if restart_meta is None:
        sim.sampler.reset(expected)
        if window > 0 and cfg.blocks > expected and sim.replica == 0:  # said once, not cut down silently
            import warnings

            warnings.warn(f"dsmc.blocks = {cfg.blocks} is more than the {expected} steps of a sampling window (window "
                          f"{window:g} in s, {sim.ds:.4g} a step): the single-replica errors use {expected} blocks of one "
                          f"step; valid here: " + (f"blocks <= {expected}, or " if expected >= 2 else "") + "a longer dsmc.window",
                          UserWarning, stacklevel=2)

    collector = WindowCollector(sched, sim.window, windows_dir, keep_errors)
    ws = [collector]
    diag_path = None
    if out is not None:
        meta = sim.meta()
        meta["replica"] = sim.replica
        meta["seed"] = sim.seed
        diag_path = out / "diagnostics.csv"
        ws.append(DiagnosticsWriter(diag_path, Schedule(every_steps=o.diagnostics_every), meta=meta))
        if vtk and o.vtk:
            from granhydro.output.xdmf import series_writer

            ws.append(series_writer(o.format, out, sched))
        case_text = sim.resolved_toml()

        def checkpoint_state():
            arrays, m = sim.state_arrays(), sim.state_meta()
            if collector.fired:  # this step ends a window: the continuation starts the next one empty
                arrays["sampler_sums"] = np.zeros_like(arrays["sampler_sums"])
                arrays["sampler_steps"] = np.zeros_like(arrays["sampler_steps"])
                m.update(sampler_k=0, sampler_expected=expected)
            m.update(code="dsmc", case_text=case_text)
            return arrays, m

        ws.append(CheckpointWriter(out, Schedule(every_steps=o.checkpoint_every, at_start=False) if o.checkpoint_every else None,
                                   state=checkpoint_state, every_wall=getattr(o, "checkpoint_wall", None)))
    writers = Writers(ws)
    rows: list[dict] = []
    if restart_meta is not None and diag_path is not None:
        writers.resume(restart_meta)  # drop the rows written only by the stop, then reload (the loop resumes again: idempotent)
        first = sim.diagnostics()
        rows = _rows_from_csv(diag_path, list(first), {k: type(v) for k, v in first.items()})
    output = RunOutput(sim, writers, out, restart=restart_meta is not None) if out is not None or ws else None
    sampling = WindowSampling(sim, collector, interval, st.scaled_time, window, expected)
    loop = RunLoop(sim, Stops.from_scene(scene), output=output, updaters=[sampling], rows_every=o.diagnostics_every,
                   rows=rows, progress=progress, desc=desc, stop_file=stop_file)
    collisions0, steps0 = sim.collisions, sim.step_count  # a restart counts only this run's collisions, steps, time
    res = loop.run(restart_meta)
    wall = res.wall_time_s
    return {
        "rows": res.rows,
        "windows": collector.windows,
        "reason": res.reason,
        "steps": sim.step_count,
        "steps_run": sim.step_count - steps0,
        "wall_time_s": wall,
        "collisions": sim.collisions - collisions0,
        "collisions_total": sim.collisions,
        "collisions_per_s": (sim.collisions - collisions0) / wall if wall > 0 else float("nan"),
        "candidates": sim.counters.candidates,
        "violations": sim.counters.violations,
        "scaled_time": sim.s,
        "collisions_per_particle": sim.collisions_per_particle,
        "omega_max": sim.omega_max,
    }
