"""The two runs of a cluster compare: DSMC replicas and, for each, the hydro started from its particles.

Initial noise.  The DSMC's thermal noise is the physical fluctuation of the gas (``N`` particles
in the box), so both codes start from it: hydro run ``r`` starts from the cell sums (mass,
momentum, energy) of DSMC replica ``r``'s initial particles on the output grid (the same cells:
the DSMC's output grid is the hydro grid).  The initial noise statistics then agree by
construction (Poisson density, equipartition, the scene's own imposed perturbation if it has one),
realization by realization.  From there the DSMC keeps generating its thermal noise (fluctuating
hydrodynamics) and the hydro does not: that, the transport coefficients and the collision-cell
size are what the comparison measures.  Pairing the runs also cancels the largest source of
scatter of the doubling time (the random initial amplitude of the growing modes) in the paired
difference.

Both runs go through the one run loop: the hydro via :func:`granhydro.solver.simulation.run_to_stop`
with its usual writers plus :class:`ObservablesWriter` (reads the snapshot on the snapshot schedule),
the DSMC via :func:`dsmc.ensemble.run_scene` (its window snapshots, per replica).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..output import Schedule
from ..output.writers import Writer
from .observables import mode_reference, observe

__all__ = ["hydro_initial_state", "ObservablesWriter", "run_hydro_twins", "run_dsmc_replicas", "replica_series",
           "dsmc_window_rows", "reobserve"]


def hydro_initial_state(scene, replica: int) -> np.ndarray:
    """The hydro state ``Q`` (conservative variables, granhydro cell order) of DSMC replica ``replica``'s
    initial particles: per output cell ``n``, ``n U_j`` (the carried components) and the total energy density."""
    from dsmc.engine import SceneDSMC

    from ..solver.simulation import carried_components

    p = SceneDSMC(scene, replica)
    cells = p.out_cells()
    nc = p.out_grid.ncells
    w = p.w_out
    comps = carried_components(scene)
    Q = np.empty((2 + len(comps), nc))
    Q[0] = np.bincount(cells, minlength=nc) * w
    for jj, j in enumerate(comps):
        Q[1 + jj] = np.bincount(cells, p.v[j], minlength=nc) * w
    Q[-1] = 0.5 * np.bincount(cells, np.sum(p.v * p.v, axis=0), minlength=nc) * w
    return Q


class ObservablesWriter(Writer):
    """A writer that keeps :func:`observe` of every snapshot it is scheduled for (in memory; reads only); the
    first snapshot's heat-mode amplitudes are the reference of ``H1x``."""

    def __init__(self, schedule, coarse: int, lin, keep: bool = False):
        super().__init__(schedule)
        self.coarse, self.lin, self.keep = coarse, lin, keep
        self.rows: list[dict] = []
        self.snapshots: list = []  # with ``keep``: the snapshots themselves (the fields figure)
        self.ref = None  # the heat-mode amplitudes of the first snapshot

    def write(self, clock, snapshot, diagnostics) -> None:
        snap = snapshot.get()
        if self.ref is None:
            self.ref = mode_reference(snap, self.lin)
        row = observe(snap, self.coarse, self.lin, self.ref)
        self.rows = [r for r in self.rows if r["step"] != clock.step] + [dict(step=clock.step, **row)]
        if self.keep:
            self.snapshots.append(snap)


def run_hydro_twins(scene, out: Path, replicas: int, coarse: int, progress: bool = False):
    """One hydro run per DSMC replica, each from that replica's initial particles (``out/replica_NNN``).

    Returns ``(rows per replica, summaries, the snapshots of twin 0)``."""
    from ..solver import Simulation
    from ..solver.simulation import run_to_stop
    from ..solver.writers import RunWriter

    interval = scene.output.snapshot_interval
    sched = Schedule(every_scaled_time=interval) if interval > 0 else Schedule()
    lin = scene.linear()
    rows, sums, snaps = [], [], []
    for r in range(replicas):
        sim = Simulation(scene, Q=hydro_initial_state(scene, r))
        output = RunWriter(sim, out / f"replica_{r:03d}", force=True)
        obs = ObservablesWriter(sched, coarse, lin, keep=(r == 0))
        output.writers.writers.append(obs)
        summary = run_to_stop(sim, output, progress, None, f"hydro twin {r + 1}/{replicas} ")
        if r == 0:
            summary["history"] = sim.history_columns()
        sums.append(summary)
        rows.append(obs.rows)
        snaps = snaps or obs.snapshots
    return rows, sums, snaps


def run_dsmc_replicas(scene, out: Path, coarse: int, progress: bool = False):
    """The DSMC replicas (:func:`dsmc.ensemble.run_scene` into ``out``) and the observables of each replica's
    windows, at the window's centre time.  Returns ``(rows per replica, summary, the snapshots of replica 0)``."""
    from dsmc.engine import SceneDSMC
    from dsmc.ensemble import run_scene
    from dsmc.observables import make_snapshot

    summary = run_scene(scene, out, force=True, progress=progress)
    rows, snaps = [], []
    for i, ws in enumerate(summary["replica_windows"]):
        rr, ss = dsmc_window_rows(scene, ws, coarse, keep=(i == 0))
        rows.append(rr)
        snaps = snaps or ss
    return rows, summary, snaps


def dsmc_window_rows(scene, windows, coarse: int, keep: bool = False):
    """The :func:`observe` rows of one DSMC replica's windows (in step order; the first window is the reference
    of ``H1x``), each at its window's centre time; with ``keep`` also the snapshots.  Returns ``(rows, snaps)``."""
    from dsmc.engine import SceneDSMC
    from dsmc.observables import make_snapshot

    meta_sim = SceneDSMC(scene, 0, particles=False)
    ds = meta_sim.ds
    lin = scene.linear()
    rr, snaps, ref = [], [], None
    for w in sorted(windows, key=lambda w: int(w["step"])):
        steps = int(w["steps"])
        snap = make_snapshot(meta_sim, w["fields"], w["errors"] or {k: np.zeros_like(np.asarray(v, float))
                                                                   for k, v in w["fields"].items()},
                             steps, 1, int(w["step"]), float(w["time"]), float(w["scaled_time"]),
                             float(w["collisions_per_particle"]))
        if ref is None:
            ref = mode_reference(snap, lin)
        row = observe(snap, coarse, lin, ref)
        if keep:
            snaps.append(snap)
        # the window averages the steps (s - steps ds, s]: its centre is the time it stands for
        row["scaled_time"] = float(w["scaled_time"]) - 0.5 * (steps - 1) * ds if int(w["step"]) else 0.0
        rr.append(dict(step=int(w["step"]), **row))
    return sorted(rr, key=lambda r: r["scaled_time"]), snaps


def reobserve(folder: Path, coarse: int):
    """The observables of a finished compare folder measured again from its stored fields (the DSMC replicas'
    ``dsmc/replica_NNN/windows/*.npz`` and the hydro twins' ``hydro/replica_NNN/fields_*.vtr``) with the current
    :func:`observe`: ``(scene, hydro rows, dsmc rows)``, what :func:`granhydro.compare_cluster.compare.analyse`
    takes.  For a folder written before ``H1x`` existed (benchmarks/heat_mode_excess.py, part B)."""
    from dsmc.replica_loop import WINDOWS_DIR, _load_windows

    from ..analysis.clusters import _read_vtr
    from ..scene import load_scene

    folder = Path(folder)
    scene = load_scene(str(folder / "dsmc" / "case.toml"))
    lin = scene.linear()
    drows = [dsmc_window_rows(scene, _load_windows(d / WINDOWS_DIR, 1 << 62), coarse)[0]
             for d in sorted((folder / "dsmc").glob("replica_*"))]
    hrows = []
    for d in sorted((folder / "hydro").glob("replica_*")):
        snaps = sorted((_read_vtr(f, ("n", "U", "T")) for f in d.glob("fields_*.vtr")), key=lambda s: s.step)
        if not snaps:
            raise FileNotFoundError(f"no fields_*.vtr in {str(d)!r}: the hydro twins' snapshots are needed")
        ref = mode_reference(snaps[0], lin)
        hrows.append([dict(step=s.step, **observe(s, coarse, lin, ref)) for s in snaps])
    if len(hrows) != len(drows):
        raise ValueError(f"{folder}: {len(hrows)} hydro twins for {len(drows)} DSMC replicas")
    return scene, hrows, drows


def replica_series(rows_per_replica, key: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per replica ``(s, values)`` of one observable (each replica on its own sample times)."""
    return [(np.array([row["scaled_time"] for row in rr]), np.array([row[key] for row in rr], dtype=float))
            for rr in rows_per_replica]
