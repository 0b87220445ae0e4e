"""Writers on a schedule (HOOMD style): they only READ the state, never change it.

How a run loop drives them (granhydro/run/loop.py does exactly this for every integrator)::

    writers = Writers([VTKSeriesWriter(outdir, Schedule(every_scaled_time=1.0)),
                       DiagnosticsWriter(outdir / "diagnostics.csv", Schedule(every_steps=10), meta=meta),
                       CheckpointWriter(outdir, Schedule(every_steps=1000), state=sim.checkpoint_state)])
    if restarting:
        writers.resume(meta)               # the checkpoint's meta, after the state was loaded from it
    else:
        writers.update(sim.clock(), sim.snapshot, sim.diagnostics)   # step 0: every writer fires (at_start)
    try:
        while not done:
            sim.step()                                             # 1. advance the state
            writers.update(sim.clock(), sim.snapshot, sim.diagnostics)  # 2. writers that are due read it
    except (KeyboardInterrupt, SolverError) as exc:                # 3. clean stop: last good state
        writers.stop(sim.clock(), sim.snapshot, sim.diagnostics, reason="interrupt" / "error")
        raise
    else:
        writers.stop(sim.clock(), sim.snapshot, sim.diagnostics, reason="end")

``clock`` is anything with ``step, time, scaled_time, collisions_per_particle``
attributes (a :class:`Clock`, or a :class:`Snapshot`).  ``snapshot`` and
``diagnostics`` are a value or a zero-argument callable; callables are called at
most once per ``update`` and only when some writer is due (building a Snapshot
costs a copy of the fields).

``Schedule(every_steps=, every_time=, every_scaled_time=, every_collisions=, at_start=True)``
fires when any of the given clocks crosses a new multiple of its interval since
the last call (and at the first call when ``at_start``).  Its state is a
function of the last clock seen, so ``resume(clock)`` after a restart makes the
schedule fire exactly where the uninterrupted run would have.

``stop(...)`` makes each writer write the final state once (a VTK snapshot and a
diagnostics row unless already written at that step, and always a checkpoint
with the ``reason``), so a run stopped by Ctrl-C or by a solver error keeps its
last good state.
"""
from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .atomic import atomic_write_text
from .checkpoint import checkpoint_path, list_checkpoints, save_checkpoint
from .snapshot import Snapshot
from .vtk import PVDSeries, write_particles, write_snapshot

__all__ = [
    "Clock",
    "Schedule",
    "Writer",
    "Writers",
    "VTKSeriesWriter",
    "DiagnosticsWriter",
    "CheckpointWriter",
    "ParticleSeriesWriter",
    "CLOCK_COLUMNS",
]

#: The first columns of every diagnostics CSV.
CLOCK_COLUMNS = ("step", "time", "scaled_time", "collisions_per_particle")

_EPS = 1e-9  # relative slack so that t = 0.3 counts as a multiple of 0.1


@dataclass(frozen=True)
class Clock:
    """Where a run is: ``step``, physical ``time`` t, HCS ``scaled_time`` s, ``collisions_per_particle``."""

    step: int
    time: float
    scaled_time: float = float("nan")
    collisions_per_particle: float = float("nan")

    def __post_init__(self):
        object.__setattr__(self, "step", int(self.step))
        for k in ("time", "scaled_time", "collisions_per_particle"):
            object.__setattr__(self, k, float(getattr(self, k)))

    @classmethod
    def of(cls, obj: Any) -> "Clock":
        if isinstance(obj, Clock):
            return obj
        return cls(int(obj.step), float(obj.time), float(getattr(obj, "scaled_time", math.nan)),
                   float(getattr(obj, "collisions_per_particle", math.nan)))


@dataclass(frozen=True)
class Schedule:
    """When a writer fires.  Intervals: steps (int), physical time, scaled time s, collisions per particle.

    Any combination may be given; the writer fires when ANY given clock crosses a
    new multiple of its interval.  ``at_start``: also fire at the first update.
    ``Schedule()`` with no interval fires only at the start (if ``at_start``) and at stop.
    """

    every_steps: int | None = None
    every_time: float | None = None
    every_scaled_time: float | None = None
    every_collisions: float | None = None
    at_start: bool = True

    def __post_init__(self):
        if self.every_steps is not None and (int(self.every_steps) != self.every_steps or self.every_steps < 1):
            raise ValueError(f"every_steps = {self.every_steps!r} must be an integer >= 1 (steps)")
        for name in ("every_time", "every_scaled_time", "every_collisions"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                unit = {"every_time": "code time units", "every_scaled_time": "scaled time s",
                        "every_collisions": "collisions per particle"}[name]
                raise ValueError(f"{name} = {v!r} must be a finite number > 0 ({unit})")

    def index(self, clock: Any) -> tuple[int, ...]:
        """The count of completed intervals per given clock (the schedule's state)."""
        c = Clock.of(clock)
        out = []
        if self.every_steps is not None:
            out.append(c.step // int(self.every_steps))
        for every, x in ((self.every_time, c.time), (self.every_scaled_time, c.scaled_time),
                         (self.every_collisions, c.collisions_per_particle)):
            if every is not None:
                out.append(math.floor(x / every + _EPS) if math.isfinite(x) else -1)
        return tuple(out)


def _monotonic() -> float:
    import time

    return time.monotonic()


def _value(src: Any) -> Any:
    return src() if callable(src) else src


class _Lazy:
    """Evaluate a value-or-callable once, on first use."""

    _unset = object()

    def __init__(self, src: Any):
        self.src = src
        self._v = self._unset

    def get(self) -> Any:
        if self._v is self._unset:
            self._v = _value(self.src)
        return self._v


def _restart_point(point: Any, previous: Any = None) -> tuple[Clock, Clock | None]:
    """``(clock, previous clock)`` from a checkpoint meta dict or a clock."""
    if isinstance(point, Mapping):
        c = Clock(point["step"], point["time"], point.get("scaled_time", math.nan),
                  point.get("collisions_per_particle", math.nan))
        prev = point.get("previous_clock") if previous is None else previous
    else:
        c, prev = Clock.of(point), previous
    if prev is not None and not isinstance(prev, Clock):
        prev = Clock(*prev) if isinstance(prev, (list, tuple)) else Clock.of(prev)
    return c, prev


class Writer:
    """Base class: a schedule, ``write`` (subclasses), ``update``, ``resume``, ``stop``."""

    def __init__(self, schedule: Schedule | None):
        self.schedule = schedule if schedule is not None else Schedule()
        self._last: tuple[int, ...] | None = None
        self._clock: Clock | None = None  # the last clock seen
        self._prev_clock: Clock | None = None  # the clock of the update before it
        self.last_written_step: int | None = None

    def _see(self, clock: Clock) -> None:
        if self._clock is None or clock.step != self._clock.step:
            self._prev_clock, self._clock = self._clock, clock

    def due(self, clock: Any) -> bool:
        """True when the schedule fires at ``clock``; advances the schedule's state."""
        clock = Clock.of(clock)
        idx = self.schedule.index(clock)
        if self._last is None:
            fire = self.schedule.at_start
        else:
            fire = any(a > b for a, b in zip(idx, self._last))
        self._last = idx
        self._see(clock)
        return fire

    def scheduled_at(self, clock: Clock, previous: Clock | None) -> bool:
        """Whether the schedule fired at ``clock`` coming from ``previous`` (``None``: the first update)."""
        if previous is None:
            return self.schedule.at_start if clock.step == 0 else True
        return any(a > b for a, b in zip(self.schedule.index(clock), self.schedule.index(previous)))

    def update(self, clock: Any, snapshot: Any = None, diagnostics: Any = None) -> bool:
        """Write if due; return whether it wrote."""
        clock = Clock.of(clock)
        if not self.due(clock):
            return False
        self._write(clock, snapshot, diagnostics)
        return True

    def _write(self, clock: Clock, snapshot: Any, diagnostics: Any) -> None:
        snap = snapshot if isinstance(snapshot, _Lazy) else _Lazy(snapshot)
        diag = diagnostics if isinstance(diagnostics, _Lazy) else _Lazy(diagnostics)
        self.write(clock, snap, diag)
        self.last_written_step = clock.step

    def write(self, clock: Clock, snapshot: _Lazy, diagnostics: _Lazy) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def resume(self, point: Any, previous: Any = None) -> int:
        """Continue after a restart: set the schedule's state; return the last step whose output to keep.

        ``point``: the checkpoint's meta dict (preferred: it holds ``previous_clock``)
        or a clock.  Output written after the restart step is dropped by the
        subclasses, and so is output AT the restart step that the schedule did not
        ask for (written by a stop), so a split run's files equal an uninterrupted run's.
        """
        clock, prev = _restart_point(point, previous)
        self._last = self.schedule.index(clock)
        self._clock, self._prev_clock = clock, prev
        keep = self.scheduled_at(clock, prev)
        self.last_written_step = clock.step if keep else None
        return clock.step if keep else clock.step - 1

    def stop(self, clock: Any, snapshot: Any = None, diagnostics: Any = None, reason: str = "end") -> None:
        """Write the final state once (unless already written at this step)."""
        clock = Clock.of(clock)
        self._see(clock)
        if self.last_written_step != clock.step:
            self._write(clock, snapshot, diagnostics)


class Writers:
    """A group of writers sharing one (lazily built) snapshot and diagnostics per update."""

    def __init__(self, writers: Iterable[Writer]):
        self.writers = list(writers)

    def update(self, clock: Any, snapshot: Any = None, diagnostics: Any = None) -> list[Writer]:
        clock = Clock.of(clock)
        snap, diag = _Lazy(snapshot), _Lazy(diagnostics)
        return [w for w in self.writers if w.update(clock, snap, diag)]

    def resume(self, point: Any, previous: Any = None) -> None:
        """After a restart: ``point`` is the checkpoint's meta dict (or a clock); see :meth:`Writer.resume`."""
        for w in self.writers:
            w.resume(point, previous)

    def stop(self, clock: Any, snapshot: Any = None, diagnostics: Any = None, reason: str = "end") -> None:
        clock = Clock.of(clock)
        snap, diag = _Lazy(snapshot), _Lazy(diagnostics)
        for w in self.writers:
            w.stop(clock, snap, diag, reason=reason)

    def __iter__(self):
        return iter(self.writers)


class _SeriesWriter(Writer):
    """A writer of one file per snapshot indexed by a ``.pvd`` (``self.series``, ``self.outdir``)."""

    def resume(self, point: Any, previous: Any = None) -> int:
        keep = super().resume(point, previous)
        self.series = PVDSeries(self.series.path)
        for e in self.series.truncate_after(keep):
            (self.outdir / e.file).unlink(missing_ok=True)
        return keep


class VTKSeriesWriter(_SeriesWriter):
    """``OUTDIR/<prefix>_<step:09d>.vtr`` per snapshot plus ``OUTDIR/<prefix>.pvd`` (and ``_scaled.pvd``)."""

    def __init__(self, outdir: str | os.PathLike, schedule: Schedule | None = None, prefix: str = "fields"):
        super().__init__(schedule)
        self.outdir = Path(outdir)
        self.prefix = prefix
        self.series = PVDSeries(self.outdir / f"{prefix}.pvd")

    def file_for(self, step: int) -> Path:
        return self.outdir / f"{self.prefix}_{int(step):09d}.vtr"

    def write(self, clock: Clock, snapshot: _Lazy, diagnostics: _Lazy) -> None:
        snap = snapshot.get()
        if not isinstance(snap, Snapshot):
            raise TypeError(f"VTKSeriesWriter needs a Snapshot, got {type(snap).__name__}")
        p = write_snapshot(self.file_for(snap.step), snap)
        self.series.add(p.name, snap.time, snap.scaled_time, step=snap.step,
                        collisions_per_particle=snap.collisions_per_particle)



def _fmt(x: Any) -> str:
    if isinstance(x, (bool, np.bool_)):
        return str(int(x))
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        return repr(float(x))
    if isinstance(x, np.ndarray) and x.ndim == 0:
        return _fmt(x.item())
    return str(x)


class DiagnosticsWriter(Writer):
    """Rows of scalar diagnostics appended to a CSV (``# key = value`` metadata header, then a header row).

    Columns: ``step, time, scaled_time, collisions_per_particle`` then the keys
    of the diagnostics dict in the order of the first row (e.g. ``mass,
    momentum_x, energy, T_mean, n_min, n_max, flow_kinetic_energy,
    mode_amplitude``).  A later row may not add keys (error); a missing key is
    written as ``nan``.  Each row is flushed; floats are written with ``repr``
    (exact round trip).  ``meta``: the metadata header (``run_metadata``); when
    omitted, the snapshot's ``field_data`` is used.  Read with ``read_csv``.
    """

    def __init__(self, path: str | os.PathLike, schedule: Schedule | None = None,
                 meta: Mapping[str, Any] | None = None):
        super().__init__(schedule)
        self.path = Path(path)
        self.meta = dict(meta) if meta is not None else None
        self.columns: list[str] | None = None

    def write(self, clock: Clock, snapshot: _Lazy, diagnostics: _Lazy) -> None:
        d = dict(diagnostics.get() or {})
        row = {"step": clock.step, "time": clock.time, "scaled_time": clock.scaled_time,
               "collisions_per_particle": clock.collisions_per_particle}
        for k, v in d.items():
            if k not in CLOCK_COLUMNS:
                row[k] = v
        if self.columns is None:
            self.columns = list(row)
            meta = self.meta
            if meta is None:
                snap = snapshot.get()
                meta = dict(snap.field_data) if isinstance(snap, Snapshot) else {}
            buf = io.StringIO()
            for k, v in meta.items():
                buf.write(f"# {k} = {v}\n")
            csv.writer(buf, lineterminator="\n").writerow(self.columns)
            atomic_write_text(self.path, buf.getvalue())
        extra = [k for k in row if k not in self.columns]
        if extra:
            raise ValueError(f"diagnostics {extra} are not among the columns of {self.path} ({self.columns})")
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow([_fmt(row.get(k, math.nan)) for k in self.columns])
        with open(self.path, "a", encoding="utf-8") as fh:
            fh.write(buf.getvalue())
            fh.flush()

    def resume(self, point: Any, previous: Any = None) -> int:
        """Keep the header and the rows up to the restart step (a torn last line is dropped)."""
        step = keep = super().resume(point, previous)
        if not self.path.exists():
            return keep
        text = self.path.read_text(encoding="utf-8")
        head, body, columns = [], [], None
        for line in text.splitlines(keepends=True):
            if columns is None:
                head.append(line)
                if not line.startswith("#"):
                    columns = next(csv.reader([line]))
                continue
            if not line.endswith("\n"):
                break  # torn last line of an interrupted run
            fields = next(csv.reader([line]), [])
            if len(fields) != len(columns):
                continue
            try:
                if int(fields[0]) > step:
                    continue
            except ValueError:
                continue
            body.append(line)
        if columns is None:
            return keep
        if any(c in RENAMED_COLUMNS for c in columns):  # a run written before a column was renamed: the new names
            columns = [RENAMED_COLUMNS.get(c, c) for c in columns]
            buf = io.StringIO()
            csv.writer(buf, lineterminator="\n").writerow(columns)
            head[-1] = buf.getvalue()
        self.columns = columns
        atomic_write_text(self.path, "".join(head + body))
        return keep


#: Diagnostics columns renamed since a run could have been written (old name -> new), so that such a run resumes:
#: the kinetic level's USF pressure tensor took the names of the hydro's and the DSMC's (session 8).
RENAMED_COLUMNS = {"Pxx_nT": "P_xx_star", "Pyy_nT": "P_yy_star", "Pzz_nT": "P_zz_star", "Pxy_nT": "P_xy_star"}


class CheckpointWriter(Writer):
    """Checkpoints ``OUTDIR/checkpoints/checkpoint_<step:09d>.npz`` on a schedule and at every stop.

    ``state``: a zero-argument callable returning ``(arrays, meta)`` for
    :func:`~granhydro.output.checkpoint.save_checkpoint` (meta must hold ``code``
    and ``case_text``; the clock fields and ``reason`` are filled in here).
    ``keep``: how many most recent checkpoints to keep (older ones are removed
    after a new one is safely written); ``None`` keeps all.  ``every_wall``: also
    write one when this many wall-clock seconds have passed since the last
    checkpoint (or the start) -- at the end of a step, never at the first update;
    ``None`` or 0: off.  Checkpoints never change the state or the other writers'
    files, so this non-deterministic schedule keeps restarts exact.
    """

    def __init__(self, outdir: str | os.PathLike, schedule: Schedule | None = None, *,
                 state: Callable[[], tuple[Mapping[str, np.ndarray], Mapping[str, Any]]], keep: int | None = 2,
                 every_wall: float | None = None):
        super().__init__(schedule if schedule is not None else Schedule(at_start=False))
        if keep is not None and keep < 1:
            raise ValueError(f"keep = {keep} must be >= 1 checkpoints (or None to keep all)")
        if every_wall is not None and not (math.isfinite(every_wall) and every_wall >= 0):
            raise ValueError(f"every_wall = {every_wall!r} must be a finite number >= 0 (wall-clock seconds; 0: off)")
        self.outdir = Path(outdir)
        self.state = state
        self.keep = keep
        self.every_wall = every_wall or None
        self._wall_last = _monotonic()
        self._seen_first = False
        self.last_path: Path | None = None

    def update(self, clock: Any, snapshot: Any = None, diagnostics: Any = None) -> bool:
        """Write if the schedule is due, or when ``every_wall`` seconds have passed; return whether it wrote."""
        clock = Clock.of(clock)
        fire = self.due(clock)
        first, self._seen_first = not self._seen_first, True
        if (not fire and not first and self.every_wall is not None and self.last_written_step != clock.step
                and _monotonic() - self._wall_last >= self.every_wall):
            fire = True
        if fire:
            self._write(clock, snapshot, diagnostics)
        return fire

    def write(self, clock: Clock, snapshot: _Lazy, diagnostics: _Lazy, reason: str = "interval") -> None:
        arrays, meta = self.state()
        meta = dict(meta)
        prev = self._prev_clock if (self._clock is not None and self._clock.step == clock.step) else self._clock
        meta.update(step=clock.step, time=clock.time, scaled_time=clock.scaled_time,
                    collisions_per_particle=clock.collisions_per_particle, reason=reason,
                    previous_clock=None if prev is None else [prev.step, prev.time, prev.scaled_time,
                                                              prev.collisions_per_particle])
        self.last_path = save_checkpoint(checkpoint_path(self.outdir, clock.step), arrays, meta)
        self._wall_last = _monotonic()
        if self.keep is not None:
            for _, p in list_checkpoints(self.outdir)[: -self.keep]:
                p.unlink(missing_ok=True)

    def resume(self, point: Any, previous: Any = None) -> int:
        """Set the schedule's state; remove checkpoints after the restart step (a later, damaged one)."""
        clock, _ = _restart_point(point, previous)
        super().resume(point, previous)
        self.last_written_step = clock.step  # the checkpoint we restart from
        self._seen_first = True
        self._wall_last = _monotonic()
        for step, p in list_checkpoints(self.outdir):
            if step > clock.step:
                p.unlink(missing_ok=True)
        return clock.step

    def stop(self, clock: Any, snapshot: Any = None, diagnostics: Any = None, reason: str = "end") -> None:
        clock = Clock.of(clock)
        self._see(clock)
        if self.last_written_step == clock.step and reason == "end":
            return
        self.write(clock, _Lazy(snapshot), _Lazy(diagnostics), reason=reason)
        self.last_written_step = clock.step


class ParticleSeriesWriter(_SeriesWriter):
    """dsmc particle snapshots ``OUTDIR/<prefix>_<step:09d>.vtu`` plus ``<prefix>.pvd`` (off unless created).

    ``particles``: zero-argument callable returning ``(positions, velocities)``
    or ``(positions, velocities, point_data)``, each ``(N, 3)`` (point_data a dict).
    The snapshot's field_data (when a snapshot is given) is copied into each file.
    """

    def __init__(self, outdir: str | os.PathLike, schedule: Schedule | None = None, *,
                 particles: Callable[[], tuple], prefix: str = "particles"):
        super().__init__(schedule)
        self.outdir = Path(outdir)
        self.prefix = prefix
        self.particles = particles
        self.series = PVDSeries(self.outdir / f"{prefix}.pvd")

    def file_for(self, step: int) -> Path:
        return self.outdir / f"{self.prefix}_{int(step):09d}.vtu"

    def write(self, clock: Clock, snapshot: _Lazy, diagnostics: _Lazy) -> None:
        got = self.particles()
        x, v = got[0], got[1]
        point_data = got[2] if len(got) > 2 else None
        snap = snapshot.get()
        fd = dict(snap.field_data) if isinstance(snap, Snapshot) else {}
        fd.update(time=clock.time, scaled_time=clock.scaled_time, step=clock.step,
                  collisions_per_particle=clock.collisions_per_particle)
        p = write_particles(self.file_for(clock.step), x, v, field_data=fd, point_data=point_data)
        self.series.add(p.name, clock.time, clock.scaled_time, step=clock.step,
                        collisions_per_particle=clock.collisions_per_particle)

