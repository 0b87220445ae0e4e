"""``granhydro compare`` of a wall scene: steady hydrodynamic and DSMC profiles side by side.

The hydrodynamic wall solver (:class:`granhydro.walls.WallSimulation`; with thermal walls also once more
with ``walls.temperature_jump = true``, OUT/hydro_jump) and the DSMC with walls
(:mod:`dsmc.walls`, ``[dsmc]`` replicas) run the same scene to its stop condition.  The DSMC
profile is the last snapshot's window average (``dsmc.window``; the case files set it to the
second half of the run), its error bar the standard error across replicas (one replica: over the
window's sub-blocks, an underestimate).  In 2D the profiles are averaged along the periodic axis.

Outputs: ``OUT/compare_walls.csv`` (per cell along the wall normal: hydro n, T; DSMC n, T with
standard errors; the differences in standard errors), ``OUT/compare_walls.png``, and a printed
summary: the largest difference in the bulk (cells more than one mean free path ``l`` from every
wall) and in the wall cells (the cells next to the thermal and no-slip walls, :func:`profile_regions`),
in standard errors and relative; the measured temperature jump at
each thermal wall (the DSMC's ``T`` extrapolated to the wall by a weighted quadratic fit of the
``JUMP_CELLS`` nearest cells, minus ``T_w``; the hydro model has none, docs/walls.md); the wall
heat input and the collisional dissipation per unit wall area (DSMC: rates over the window from
the cumulative diagnostics, mean over replicas; hydro: the steady ``wall_heat_flux``, ``dissipation``).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

__all__ = ["compare_walls", "wall_profiles", "profile_regions", "temperature_jump", "JUMP_CELLS"]

JUMP_CELLS = 4  #: cells next to a wall fitted (quadratic) to extrapolate the DSMC temperature to the wall


def _normal_axis(scene) -> int:
    w = scene.walls
    walled = [a for a in range(scene.domain.dimension) if not w.periodic(a)]
    if len(walled) != 1:
        raise ValueError(f"compare needs walls on exactly one axis (has walls on {['xy'[a] for a in walled]}): "
                         "the profiles are along the wall normal")
    return walled[0]


def _profile(arr: np.ndarray, axis: int, d: int) -> np.ndarray:
    """A grid array (x fastest as in the snapshots: shape ``(nx[, ny])``) averaged over the axes other than ``axis``."""
    a = np.asarray(arr, float)
    other = tuple(b for b in range(d) if b != axis)
    return a.mean(axis=other) if other else a


def wall_profiles(hsnap, dsnap, axis: int):
    """Cell centres and the profiles along ``axis``: hydro n, T; DSMC n, T and their standard errors."""
    d = len(hsnap.shape)
    L, nc = hsnap.lengths[axis], hsnap.shape[axis]
    x = (np.arange(nc) + 0.5) * L / nc
    out = {"x": x}
    for k in ("n", "T"):
        out[f"{k}_hydro"] = _profile(hsnap.cell_data[k], axis, d)
        out[f"{k}_dsmc"] = _profile(dsnap.cell_data[k], axis, d)
        m = max(1, int(np.prod([s for b, s in enumerate(dsnap.shape) if b != axis])))
        out[f"{k}_dsmc_stderr"] = _profile(np.asarray(dsnap.cell_data[f"{k}_stderr"]) ** 2, axis, d) ** 0.5 / math.sqrt(m)
    return out


def profile_regions(x, L: float, l: float, kinds) -> tuple[np.ndarray, np.ndarray]:
    """``(bulk, wall cells)`` masks of the cell centres ``x`` on ``[0, L]`` along the wall normal: the bulk is
    more than ``l`` from both walls; the wall cells are the first and last cells, each only when its wall is
    not specular (a specular wall is a mirror: no wall layer, so its cell is not a wall cell).  ``kinds``:
    the ``(lo, hi)`` wall kinds of the axis."""
    x = np.asarray(x, dtype=float)
    bulk = (x > l) & (x < L - l)
    at_wall = np.zeros_like(bulk)
    for end, kind in zip((0, -1), kinds):
        if getattr(kind, "value", kind) != "specular":
            at_wall[end] = True
    return bulk, at_wall


def temperature_jump(x, T, se, wall: float, T_w: float, cells: int = JUMP_CELLS):
    """``(T_gas(wall) - T_w, its standard error)``: a weighted quadratic fit of the ``cells`` nearest cells
    (weights ``1/se^2``), evaluated at the wall (the fit's covariance gives the error)."""
    idx = np.argsort(np.abs(x - wall))[:cells]
    xs, Ts, ss = x[idx] - wall, T[idx], se[idx]
    if not np.all(np.isfinite(ss)) or np.any(ss <= 0):
        ss = np.full_like(Ts, max(float(np.nanmean(np.abs(ss))), 1e-12))
    A = np.vstack([np.ones_like(xs), xs, xs * xs]).T
    W = 1.0 / ss ** 2
    cov = np.linalg.inv(A.T @ (A * W[:, None]))
    coef = cov @ (A.T @ (W * Ts))
    return float(coef[0] - T_w), float(math.sqrt(cov[0, 0]))


def _rates(rows_per_replica, key: str, s_from: float):
    """Per replica: (value at the end - value at the first row with s >= s_from) / elapsed physical time."""
    out = []
    for rows in rows_per_replica:
        s = np.array([r["scaled_time"] for r in rows])
        i0 = int(np.searchsorted(s, s_from - 1e-9))
        i0 = min(i0, len(rows) - 2)
        r0, r1 = rows[i0], rows[-1]
        out.append((r1[key] - r0[key]) / (r1["time"] - r0["time"]))
    a = np.array(out)
    return float(a.mean()), (float(a.std(ddof=1) / math.sqrt(a.size)) if a.size > 1 else float("nan"))


def _with_jump(scene):
    """The scene with ``walls.temperature_jump = true`` when it has a thermal wall and the jump is off, else None."""
    from dataclasses import replace

    w = scene.walls
    if w.temperature_jump or not any(k.value == "thermal" for a in range(scene.domain.dimension) for k in w.kinds(a)):
        return None
    ext = dict(scene.extensions)
    ext["walls"] = dict(ext["walls"], temperature_jump=True)
    return replace(scene, extensions=ext)


def compare_walls(scene, out: Path, progress: bool) -> int:
    """Run both levels on the wall scene, write the CSV and the PNG, print the summary (exit status)."""
    import sys

    from dsmc.replica_loop import sampling_window
    from dsmc.scene_run import DSMCError, run_scene

    from ..cliutil import EXIT_RUN_FAILED, UsageError
    from ..hcs import mean_free_path_l
    from ..output import OutdirInUse, run_metadata, write_csv
    from ..scene import SceneError
    from ..solver import Simulation, SimulationError

    try:
        axis = _normal_axis(scene)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    walls = scene.walls
    jump_scene = _with_jump(scene)
    S = float(scene.stop.scaled_time)
    window = sampling_window(scene)  # what the averages span
    if window > 0.5 * S:  # said before the runs: the averages would reach back into the start
        import warnings

        warnings.warn(f"the DSMC averaging window, {window:g} (dsmc.window = {scene.dsmc.window:g}, at most "
                      f"output.snapshot_interval), is more than half of stop.scaled_time = {S:g} (the packaged cases "
                      "average the second half): the 'steady' profile and rates average over the start-up transient as "
                      f"well (they are taken over s in [{max(S - window, 0.0):g}, {S:g}]); run longer or set a shorter "
                      "dsmc.window for a steady state", UserWarning, stacklevel=2)
    try:
        sim = Simulation(scene)
        hsum = sim.run(out=out / "hydro", progress=progress, force=True)
        jsim = None
        if jump_scene is not None:  # the same hydro model with the first-order temperature jump at the thermal walls
            jsim = Simulation(jump_scene)
            jsim.run(out=out / "hydro_jump", progress=progress, force=True)
        dsum = run_scene(scene, out / "dsmc", force=True, progress=progress)
    except (OutdirInUse, SceneError) as exc:
        raise UsageError(str(exc)) from None
    except (SimulationError, DSMCError) as exc:
        print(f"granhydro compare: error: {exc}", file=sys.stderr)
        return EXIT_RUN_FAILED
    hs, ds = sim.snapshot(), dsum["final"]
    P = wall_profiles(hs, ds, axis)
    if jsim is not None:
        J = wall_profiles(jsim.snapshot(), ds, axis)
        P["n_hydro_jump"], P["T_hydro_jump"] = J["n_hydro"], J["T_hydro"]
    x = P["x"]
    L = hs.lengths[axis]
    l = float(mean_free_path_l(sim.n_mean, sim.closure, sim.transport))
    table = dict(P)
    models = [("hydro", "")] + ([("hydro with the temperature jump", "_jump")] if jsim is not None else [])
    for _, suf in models:
        for k in ("n", "T"):
            table[f"{k}{suf}_diff_in_stderr"] = (P[f"{k}_dsmc"] - P[f"{k}_hydro{suf}"]) / P[f"{k}_dsmc_stderr"]
            table[f"{k}{suf}_rel_diff"] = P[f"{k}_dsmc"] / P[f"{k}_hydro{suf}"] - 1.0
    bulk, at_wall = profile_regions(x, L, l, walls.kinds(axis))
    lines = []
    for label, suf in models:
        for k in ("n", "T"):
            for name, sel in (("bulk (> l from the walls)", bulk), ("wall cells", at_wall)):
                if not np.any(sel):
                    continue
                dse = np.abs(table[f"{k}{suf}_diff_in_stderr"][sel])
                rel = np.abs(table[f"{k}{suf}_rel_diff"][sel])
                lines.append(f"{k}: {name}: max |dsmc - {label}| = {np.nanmax(dse):.3g} standard errors, "
                             f"{100 * np.nanmax(rel):.3g} % (relative)")
    kinds = walls.kinds(axis)
    jumps = {}
    for side, wall_x, kind in (("lo", 0.0, kinds[0]), ("hi", L, kinds[1])):
        if kind.value != "thermal":
            continue
        j, je = temperature_jump(x, P["T_dsmc"], P["T_dsmc_stderr"], wall_x, walls.T_w)
        jh, _ = temperature_jump(x, P["T_hydro"], np.ones_like(x), wall_x, walls.T_w)
        jumps[side] = (j, je, jh)
        txt = (f"temperature jump at {'xy'[axis]}_{side}: dsmc T(wall) - T_w = {j:.4g} +- {je:.2g} "
               f"({j / walls.T_w * 100:.3g} % of T_w); hydro {jh:.2g}"
               + (" (with the jump condition)" if walls.temperature_jump else " (T = T_w imposed)"))
        if jsim is not None:
            jj, _ = temperature_jump(x, P["T_hydro_jump"], np.ones_like(x), wall_x, walls.T_w)
            txt += f"; hydro with the jump condition {jj:.4g}"
        lines.append(txt)
    s_from = max(float(ds.scaled_time) - window, 0.0)  # the rows start at s = 0
    rW, eW = _rates(dsum["rows"], "wall_energy_in", s_from)
    rD, eD = _rates(dsum["rows"], "collisional_loss", s_from)
    hb = sim.energy_budget()
    jb = jsim.energy_budget() if jsim is not None else None
    jtxt = f", hydro with the jump {jb['wall_heat']:.5g}" if jb else ""
    lines.append(f"wall heat input per unit area: dsmc {rW:.5g} +- {eW:.2g}, hydro {hb['wall_heat']:.5g}{jtxt}; "
                 f"collisional dissipation: dsmc {rD:.5g} +- {eD:.2g}, hydro {hb['dissipation']:.5g} "
                 f"(dsmc rates over s in [{s_from:.4g}, {float(ds.scaled_time):.4g}])")
    lines.append(f"hydro steady residual at the end: {sim.steady_residual():.3g}")
    R = int(dsum["replicas"])
    meta = run_metadata(sim.alpha, scene.material.phi, sim.closure, T0=sim.T_ref, transport=sim.transport, hcs_cooling=False,
                        replicas=R,
                        particles=dsum["particles"], scheme=dsum["scheme"], T_w=walls.T_w, gravity=walls.gravity,
                        walls=" ".join(f"{s}={getattr(walls, s).value}" for s in ("x_lo", "x_hi", "y_lo", "y_hi")),
                        profile_axis="xy"[axis], l_sigma=l, dsmc_window_s=window,
                        stderr=("across replicas" if R > 1 else "over the window's sub-blocks (1 replica: underestimate)"),
                        x_unit="sigma", n_unit="sigma^-3", T_unit="eps",
                        **{f"T_jump_{'xy'[axis]}_{k}": f"{v[0]:.6g} +- {v[1]:.3g}" for k, v in jumps.items()},
                        dsmc_wall_heat=f"{rW:.6g} +- {eW:.3g}", dsmc_dissipation=f"{rD:.6g} +- {eD:.3g}",
                        hydro_wall_heat=hb["wall_heat"], hydro_dissipation=hb["dissipation"])
    write_csv(out / "compare_walls.csv", table, meta)
    _figure(out, scene, P, walls, axis, R, dsum["particles"])
    print(f"granhydro compare: hydro {hsum['steps']} steps ({hsum['wall_time_s']:.1f} s), dsmc {dsum['steps']} steps x "
          f"{R} replicas x {dsum['particles']} particles ({dsum['wall_time_s']:.1f} s); outputs in {out}")
    for line in lines:
        print(line)
    return 0


def _figure(out: Path, scene, P, walls, axis: int, R: int, N: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..output import atomic_path

    m = scene.material
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    lab = {"n": r"n  [$\sigma^{-3}$]", "T": r"T  [$\varepsilon$]"}
    for ax, k in zip(axes, ("n", "T")):
        ax.plot(P["x"], P[f"{k}_hydro"], "-", label="hydro (FiPy wall solver)" + (", T jump" if walls.temperature_jump else ", T = T_w"))
        if f"{k}_hydro_jump" in P:
            ax.plot(P["x"], P[f"{k}_hydro_jump"], "--", label="hydro with the first-order temperature jump")
        ax.errorbar(P["x"], P[f"{k}_dsmc"], yerr=P[f"{k}_dsmc_stderr"], fmt=".", ms=4,
                    label=f"DSMC ({R} replicas x {N})")
        if k == "T":
            ax.axhline(walls.T_w, color="k", lw=0.8, ls=":", label=r"$T_w$")
        ax.set_xlabel(f"{'xy'[axis]}  [$\\sigma$]")
        ax.set_ylabel(lab[k])
        ax.legend(fontsize=8)
    g = f", m g = {walls.gravity:g}" if walls.gravity > 0 else ""
    fig.suptitle(f"steady profiles: alpha = {m.alpha}, <phi> = {m.phi}, {m.closure}, T_w = {walls.T_w:g}{g}", fontsize=10)
    with atomic_path(out / "compare_walls.png") as p:
        fig.savefig(p, dpi=120, bbox_inches="tight", format="png")
    plt.close(fig)
