"""Replicas of a scene DSMC: each on its own seed (in-process or one Dask task each), combined.

``run_scene(scene, out)`` runs ``[dsmc] replicas`` replicas and writes the combined outputs
(replica means with ``<col>_stderr = std/sqrt(R)``), docs/dsmc_scenes.md.
"""
from __future__ import annotations

import time as _time
from pathlib import Path

import numpy as np

from granhydro.scene import Scene, scene_to_toml

from .engine import SceneDSMC
from .observables import make_snapshot
from .replica_loop import RUNNING_FILE, STOP_FILE, WINDOWS_DIR, run_replica

__all__ = ["run_scene", "run_one_replica", "combine_rows", "combine_windows"]


def _replica_dir(outp: Path | None, R: int, replica: int) -> Path | None:
    if outp is None:
        return None
    return outp if R == 1 else outp / f"replica_{replica:03d}"


def run_one_replica(seed: int, *, scene: Scene, out: str | None, replicas: int, restart: bool = False,
                    progress: bool = False, raise_on_interrupt: bool = True) -> dict:
    """One replica (seed ``[dsmc] seed + i``) of ``scene``: the task :func:`run_scene` hands to
    :func:`granhydro.sweep.run_replicas` (module level, so it pickles to Dask workers).

    ``restart``: continue from the replica's latest checkpoint (several replicas: a replica
    folder without one starts afresh).  ``raise_on_interrupt``: a Ctrl-C stop raises
    ``KeyboardInterrupt`` after its checkpoint (in-process), else returns ``reason = "interrupt"``.
    """
    import shutil

    from granhydro.output import load_restart, prepare_outdir
    from granhydro.output.checkpoint import list_checkpoints

    replica = int(seed) - int(scene.dsmc.seed)
    R = int(replicas)
    outp = None if out is None else Path(out)
    rdir = _replica_dir(outp, R, replica)
    state = meta = None
    if rdir is not None:
        case_text = scene_to_toml(scene, header="resolved scene of a dsmc run (every key, defaults filled in)")
        if restart and (R == 1 or list_checkpoints(rdir)):
            arrays, meta, _ = load_restart(rdir, code="dsmc", case_text=case_text)
            state = (arrays, meta)
        elif R > 1:
            prepare_outdir(rdir, code="dsmc", case_text=case_text, force=True, extra={"replica": replica})
            shutil.rmtree(rdir / WINDOWS_DIR, ignore_errors=True)
            (rdir / "error.txt").unlink(missing_ok=True)
        (rdir / RUNNING_FILE).write_text(f"{_hostinfo()}\n", encoding="utf-8")
    try:
        sim = SceneDSMC(scene, replica, state)
        wdir = rdir / WINDOWS_DIR if (rdir is not None and R > 1 and scene.output.vtk) else None
        res = run_replica(sim, rdir, vtk=(R == 1), restart_meta=meta, windows_dir=wdir, keep_errors=(R == 1),
                          progress=progress, desc=f"dsmc replica {replica + 1}/{R}",
                          stop_file=None if outp is None else outp / STOP_FILE)
    finally:
        if rdir is not None:
            (rdir / RUNNING_FILE).unlink(missing_ok=True)
    res["replica"] = replica
    res["seed"] = int(seed)
    if res["reason"] == "interrupt" and raise_on_interrupt:
        raise KeyboardInterrupt(f"replica {replica} interrupted at step {res['steps']} (checkpoint written)")
    return res


def _hostinfo() -> str:
    import os
    import socket

    return f"host {socket.gethostname()} pid {os.getpid()}"


def _stop_workers(outp: Path, R: int, timeout: float = 60.0) -> None:
    """Ask running replicas (on Dask workers) to stop with a checkpoint; wait for them (``timeout`` s)."""
    (outp / STOP_FILE).write_text("stop requested (Ctrl-C)\n", encoding="utf-8")
    t_end = _time.perf_counter() + timeout
    try:
        while _time.perf_counter() < t_end:
            running = [r for r in range(R) if (_replica_dir(outp, R, r) / RUNNING_FILE).exists()]
            if not running:
                break
            _time.sleep(0.2)
    finally:
        (outp / STOP_FILE).unlink(missing_ok=True)


def combine_rows(all_rows: list[list[dict]]) -> dict[str, np.ndarray]:
    """Diagnostics columns: the mean over replicas and ``<col>_stderr`` (rows matched by index;
    :func:`granhydro.sweep.combine_replicas`, ``std(ddof=1)/sqrt(R)``)."""
    from granhydro.sweep import combine_replicas

    n = min(len(r) for r in all_rows)
    keys = list(all_rows[0][0])
    per = [{k: np.array([rows[i].get(k, np.nan) for i in range(n)], dtype=float) for k in keys} for rows in all_rows]
    st = combine_replicas(per)
    out: dict[str, np.ndarray] = {}
    for k in keys:
        out[k] = st.mean[k]
        if k not in ("step", "scaled_time", "time", "dt_scaled"):
            out[k + "_stderr"] = st.stderr[k]
    return out


def combine_windows(all_windows: list[list[dict]]) -> list[dict]:
    """Windows at the steps every replica has: the replicas' mean fields and their standard errors."""
    from granhydro.sweep import combine_replicas

    by_step = [{w["step"]: w for w in ws} for ws in all_windows]
    common = sorted(set(by_step[0]).intersection(*by_step[1:]))
    out = []
    for step in common:
        ws = [b[step] for b in by_step]
        st = combine_replicas([w["fields"] for w in ws])
        c = {k: ws[0][k] for k in ("step", "time", "scaled_time", "collisions_per_particle", "steps")}
        c.update(fields=st.mean, errors=st.stderr, replicas=st.n)
        out.append(c)
    return out


def run_scene(scene: Scene, out: str | Path | None, *, force: bool = False, progress: bool = False,
              replicas: int | None = None, restart: bool = False, client=None) -> dict:
    """Run ``replicas`` (default ``[dsmc] replicas``) replicas of ``scene``; write the outputs under ``out``.

    One replica: the run folder is ``out`` itself.  Several: ``out/replica_NNN/`` per replica
    (its diagnostics, checkpoints and window fields) and, in ``out``, ``diagnostics.csv``
    (replica means and ``<col>_stderr``) and the window-averaged VTK series with ``<name>_stderr``
    across replicas.  ``client``: a Dask client (one task per replica,
    :func:`granhydro.sweep.run_replicas`), ``None`` in-process.  ``restart``: continue every
    replica from its latest checkpoint (docs/dsmc_scenes.md).  Ctrl-C: every running replica
    writes a checkpoint, then ``KeyboardInterrupt`` is raised.
    Returns a summary with the per-replica diagnostics rows.
    """
    import functools
    import shutil

    from granhydro.output import PVDSeries, prepare_outdir, write_csv, write_snapshot
    from granhydro.sweep import replica_seeds, run_replicas

    R = int(scene.dsmc.replicas if replicas is None else replicas)
    if R < 1:
        raise ValueError(f"replicas = {R} is outside the valid range replicas >= 1")
    if R != scene.dsmc.replicas:  # the [dsmc] section is the scene's extension table (Scene.dsmc reads it)
        from dataclasses import replace

        ext = dict(scene.extensions)
        ext["dsmc"] = {**ext.get("dsmc", {}), "replicas": R}
        scene = replace(scene, extensions=ext)
    from .cellsize import resolve_subcells

    resolve_subcells(scene, warn=True)  # a coarse collision cell: one warning with the expected bias
    meta_sim = SceneDSMC(scene, 0, particles=False)
    case_text = meta_sim.resolved_toml()
    outp = None if out is None else Path(out)
    if outp is not None:
        if restart:
            prepare_outdir(outp, code="dsmc", case_text=case_text, restart=True)
        else:
            prepare_outdir(outp, code="dsmc", case_text=case_text, force=force, extra={"replicas": R})
            for d in outp.glob("replica_[0-9][0-9][0-9]"):
                if d.is_dir():
                    shutil.rmtree(d)
            for name in ("error.txt", RUNNING_FILE):
                (outp / name).unlink(missing_ok=True)
            shutil.rmtree(outp / WINDOWS_DIR, ignore_errors=True)
        (outp / STOP_FILE).unlink(missing_ok=True)
    wall0 = _time.perf_counter()
    fn = functools.partial(run_one_replica, scene=scene, out=None if outp is None else str(outp), replicas=R,
                           restart=restart, progress=progress and client is None, raise_on_interrupt=client is None)
    seeds = replica_seeds(int(scene.dsmc.seed), R)
    try:
        results = run_replicas(fn, seeds, client, progress=progress and client is not None)
    except KeyboardInterrupt:
        if client is not None and outp is not None:
            _stop_workers(outp, R)
        raise
    if any(r["reason"] == "interrupt" for r in results):
        raise KeyboardInterrupt("replicas stopped on request (checkpoints written)")
    summary = {
        "replicas": R,
        "particles": meta_sim.N,
        "scheme": meta_sim.scheme.value,
        "kernel": meta_sim.kernel.value,
        "steps": results[0]["steps"],
        "steps_run": results[0].get("steps_run", results[0]["steps"]),
        "reason": results[0]["reason"],
        "scaled_time": results[0]["scaled_time"],
        "wall_time_s": float(sum(r["wall_time_s"] for r in results)),
        "elapsed_s": _time.perf_counter() - wall0,
        "collisions": int(sum(r["collisions"] for r in results)),  # this run's (a restart: since the restart)
        "collisions_total": int(sum(r["collisions_total"] for r in results)),
        "violations": int(sum(r["violations"] for r in results)),
        "omega_max": max(r["omega_max"] for r in results),
        "rows": [r["rows"] for r in results],
        "replica_windows": [r["windows"] for r in results],  # per replica, as run (granhydro compare of clusters)
    }
    subs = [int(row["subcells"]) for rows in summary["rows"] for row in rows if "subcells" in row]
    if subs:  # automatic cells: the combined outputs record the range the replicas used, not the start's
        summary["subcells_used"] = (min(subs), max(subs))
        meta_sim.record_subcells_used(*summary["subcells_used"])
    summary["collisions_per_s"] = summary["collisions"] / summary["wall_time_s"] if summary["wall_time_s"] > 0 else float("nan")
    summary["collisions_per_particle"] = float(np.mean([r["collisions_per_particle"] for r in results]))
    windows = combine_windows([r["windows"] for r in results]) if R > 1 else [
        dict(w, replicas=1) for w in results[0]["windows"]]
    summary["windows"] = windows
    if outp is not None and R > 1:
        cols = combine_rows(summary["rows"])
        meta = meta_sim.meta()
        meta["combined"] = f"mean over {R} replicas; <col>_stderr = std/sqrt(R)"
        write_csv(outp / "diagnostics.csv", cols, meta)
        if scene.output.vtk:
            for p in list(outp.glob("fields*.pvd")) + list(outp.glob("fields_*.vtr")):
                p.unlink()
            series = PVDSeries(outp / "fields.pvd")
            for w in windows:
                snap = make_snapshot(meta_sim, w["fields"], w["errors"], int(w["steps"]), R, int(w["step"]),
                                     float(w["time"]), float(w["scaled_time"]), float(w["collisions_per_particle"]))
                p = write_snapshot(outp / f"fields_{int(w['step']):09d}.vtr", snap)
                series.add(p.name, snap.time, snap.scaled_time, step=snap.step,
                           collisions_per_particle=snap.collisions_per_particle)
    if windows:
        w = windows[-1]
        err = w["errors"] if w["errors"] is not None else {k: np.full_like(np.asarray(v, dtype=float), np.nan)
                                                           for k, v in w["fields"].items()}
        summary["final"] = make_snapshot(meta_sim, w["fields"], err, int(w["steps"]), int(w["replicas"]), int(w["step"]),
                                         float(w["time"]), float(w["scaled_time"]), float(w["collisions_per_particle"]))
    return summary
