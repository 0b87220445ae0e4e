"""Cost and error of three [dsmc] knobs without a published figure: chi_relax, window, blocks (printed, not asserted).

Everything in ONE run, many seeds per configuration, errors in units of the measured spread over seeds (the
machine is a shared 2-core one: absolute wall times are indicative, compare ratios within the run).

* ``chi_relax`` (the relaxation time, in mean free times, of the smoothed cell density ``n_bar`` that the Enskog
  ``chi`` is evaluated at; chi sees the box mean of ``n_bar`` over ``chi_width`` = 1 sigma, the default).
  Observable with a known answer: an elastic, uniform 2D box at phi = 0.25 (Carnahan-Starling, chi = 2.074),
  default automatic cells (at the floor of about 2 particles per collision cell) and step 0.1.  Measured per run,
  after a warm-up of 100 steps (10 mean free times: 2.5 relaxation times at chi_relax = 4), over 800 steps:
  the Enskog collision frequency per particle against ``4 sqrt(pi) chi n sqrt(T)`` and the collisional
  pressure ``P^c`` (the sampled collisional transfer, trace/3) against ``4 phi chi n T`` (so ``p/(nT) = 1 + 4 phi
  chi``).  Bias = seed mean - theory, error = seed spread / sqrt(seeds).  Printed beside it: the convexity term
  ``chi''/(2 chi) var(n_chi)`` predicted from the measured variance of the density chi sees (what a noisy density
  alone adds to a convex chi).  Two particle resolutions: 40 simulated particles per sigma^2 (about the packaged
  cluster_2d_dsmc scene at 4e5 particles) and 10 per sigma^2 (that scene at its 1e5), the automatic cells giving
  collision cells of 0.24 and 0.5 sigma; a control row with the first's particles in 0.5-sigma cells
  (``subcells = 8``) tells the two apart.  Cost: wall time of the steps, ratio to chi_relax = 1 (the default) in
  the same run, seeds interleaved.  A run that stops with DSMCError (smoothed phi beyond the closure's range) is
  counted as failed.

* ``window`` and ``blocks``: the quality of the single-replica standard error a snapshot reports (the spread of
  the window's ``blocks`` sub-block means / sqrt(blocks), dsmc/sampling.py) against the true spread of the
  window mean over independent seeds.  Scene: an elastic uniform 2D box at phi = 0.1 with the packaged
  cluster_2d_dsmc's output cells (3.2 sigma = 3.1 l, 98 particles per output cell; 8 x 8 of them), step 0.1.
  One trajectory per seed feeds one ``dsmc.sampling.CellSampler`` per (window, blocks) pair exactly as the run
  loop does with ``output.snapshot_interval = window`` (every step sampled, the window reset when its snapshot
  fires; checked against ``dsmc.scene_run.run_scene`` bit for bit below).  For each field (rho_n = n/n_mean,
  theta = T/T_H, u_x, p*) and each pair: ``ratio = sqrt(<reported stderr^2>) / (true std)`` over all
  (seed, window, cell) samples, error by jackknife over seeds; ``coverage`` = fraction of samples within one
  reported stderr of the truth (0.68 if the error were right and the field Gaussian); and the ratio predicted
  from the measured autocorrelation of the per-step cell fields (``ratio^2 = (V(b)/V(W) - 1)/(B - 1)``, ``V(b)``
  the variance of a mean over ``b`` consecutive steps: 1 for independent blocks).  Cost of the sampling: wall
  time of ``run_scene`` with ``window`` 0 / 0.25 / 1 / 4 at a snapshot interval of 4 (sampled fraction 0, 1/16,
  1/4, 1), blocks 4 and 16 (wall and process CPU time, 3 repeats interleaved).

Writes docs/figures/accuracy_dsmc_knobs.csv (one row per configuration and field, run metadata in the header).

Run:  PYTHONPATH=. FIPY_SOLVERS=scipy NUMBA_NUM_THREADS=1 python benchmarks/accuracy_dsmc_knobs.py [--quick]
(about 4-5 min of one core; --quick: fewer seeds and steps, for a smoke test.)
"""
from __future__ import annotations

import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

FIG = Path(__file__).resolve().parents[1] / "docs" / "figures"
QUICK = "--quick" in sys.argv

def scene(phi, L, cells, N, extra="", s_end=1000.0, interval=0.0):
    """An elastic uniform 2D box (the packaged cluster scene's file with every key the study sets overridden);
    ``extra``: ``[dsmc]`` lines ``key = value``."""
    from granhydro.scene import load_scene

    over = ["material.alpha=1.0", f"material.phi={phi}", 'material.closure="carnahan_starling"', "domain.dimension=2",
            f"domain.length={L}", 'domain.length_unit="sigma"', f"domain.cells={cells}", 'initial.kind="hcs"',
            f"stop.scaled_time={s_end}", "stop.max_phi=0.45", "output.vtk=false", "output.progress=false",
            f"output.snapshot_interval={interval}", "output.diagnostics_every=1000", f"dsmc.particles={N}"]
    over += ["dsmc." + "=".join(part.strip() for part in line.split("=", 1)) for line in extra.splitlines() if line.strip()]
    return load_scene("cluster_2d.toml", over)


def new_sim(sc, replica):
    from dsmc.engine import SceneDSMC

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the automatic cells at the particle floor warn (expected here)
        return SceneDSMC(sc, replica)


# ------------------------------------------------------------------------------------------
# chi_relax
# ------------------------------------------------------------------------------------------
CHI_PHI = 0.25
CHI_RELAX = [0.0, 0.25, 1.0, 4.0]
# name, L, output cells, N, extra [dsmc] lines: the third is a control (the first's particles with the second's
# collision cells of 0.5 sigma): it tells the cell size from the simulated particles per sigma^2
CHI_RES = [("40/sigma^2", 16.0, 4, 10240, ""), ("10/sigma^2", 32.0, 8, 10240, ""),
           ("40/sigma^2, cells 0.5", 16.0, 4, 10240, "subcells = 8")]
CHI_SEEDS = 12 if not QUICK else 2
CHI_WARM, CHI_STEPS = (100, 800) if not QUICK else (40, 100)


def _chi(phi):
    from granhydro.closures import get_closure

    return float(get_closure("carnahan_starling").chi(np.array([phi]))[0])


def _convexity(n):
    """chi''/(2 chi) in the density n (so that the convexity term is this times var(n_chi))."""
    from granhydro.closures import phi_from_n

    def c(x):
        return _chi(float(phi_from_n(x)))

    dn = 1e-3 * n
    return 0.5 * (c(n + dn) - 2.0 * c(n) + c(n - dn)) / dn**2 / c(n)


def chi_run(res, relax, seed):
    from dsmc.engine import DSMCError
    from dsmc.sampling import CellSampler
    from dsmc.spatial import box_mean

    name, L, cells, N, extra = res
    sc = scene(CHI_PHI, L, cells, N, f"chi_relax = {relax}\nseed = {seed}\n{extra}")
    sim = new_sim(sc, 0)
    step_wall = step_cpu = 0.0
    try:
        for _ in range(CHI_WARM):
            t0, cpu0 = time.perf_counter(), time.process_time()
            sim.step()
            step_wall += time.perf_counter() - t0
            step_cpu += time.process_time() - cpu0
        sim.sampler = CellSampler(sim.out_grid.ncells, 1, sim.n_mean, sim.w_out)
        sim.sampler.reset(CHI_STEPS)
        c0, t_start, cand0 = sim.collisions, sim.time, sim.counters.candidates
        var_chi = []
        for k in range(CHI_STEPS):
            t0, cpu0 = time.perf_counter(), time.process_time()
            sim.step()
            step_wall += time.perf_counter() - t0
            step_cpu += time.process_time() - cpu0
            sim.sample()
            if k % 50 == 49:  # the density chi sees (box mean of n_bar, dsmc.spatial.box_mean)
                shape, h, per = sim._chi_box()
                nb = sim.density.n_bar
                n_chi = nb if h is None else box_mean(nb, shape, h, per)
                var_chi.append(float(np.var(n_chi)))
    except DSMCError as exc:
        return {"failed": f"after {sim.step_count} steps: {str(exc).split(' (')[0]}", "wall_s": step_wall,
                "cpu_s": step_cpu}
    coll = sim.collisions - c0
    n, T = sim.n_mean, sim.internal_T()
    chi = _chi(CHI_PHI)
    omega = 4.0 * math.sqrt(math.pi) * chi * n * math.sqrt(T)
    f, _ = sim.sampler.fields()
    theta = T / sim.T_H()
    pc = float(np.mean(f["P_collisional_diag"]))  # scaled by n_mean T_H
    box = sim._chi_box()[1]
    return {"failed": "", "rate_excess": 2.0 * coll / N / (sim.time - t_start) / omega - 1.0,
            "pc_excess": pc / (4.0 * CHI_PHI * chi * theta) - 1.0,
            "p_over_nT": float(np.mean(f["p_star"])) / theta,
            "convexity_term": _convexity(n) * float(np.mean(var_chi)),
            "rel_sd_nchi": math.sqrt(float(np.mean(var_chi))) / n,
            "collisions": coll, "cand_per_coll": (sim.counters.candidates - cand0) / coll,
            "wall_s": step_wall, "cpu_s": step_cpu, "subcells": sim.subcells, "per_cell": N / sim.coll_grid.ncells,
            "box_cells": "cell" if box is None else "x".join(str(2 * b + 1) for b in box),
            "violations": sim.counters.violations}


def chi_study():
    rows = []
    chi = _chi(CHI_PHI)
    for res in CHI_RES:
        runs = {r: [] for r in CHI_RELAX}
        for seed in range(CHI_SEEDS):  # seeds outer: the configurations share the machine's load
            for r in CHI_RELAX:
                runs[r].append(chi_run(res, r, 100 + seed))
        wall_ref = np.mean([x["wall_s"] for x in runs[1.0]])
        cpu_ref = np.mean([x["cpu_s"] for x in runs[1.0]])
        for r in CHI_RELAX:
            ok = [x for x in runs[r] if not x["failed"]]
            fails = [x["failed"] for x in runs[r] if x["failed"]]
            row = {"study": "chi_relax", "resolution": res[0], "L_sigma": res[1], "particles": res[3],
                   "chi_relax": r, "seeds": len(ok), "failed_seeds": len(fails), "failure": fails[0] if fails else "",
                   "wall_s": float(np.mean([x["wall_s"] for x in runs[r]])),
                   "wall_ratio": float(np.mean([x["wall_s"] for x in runs[r]]) / wall_ref),
                   "cpu_s": float(np.mean([x["cpu_s"] for x in runs[r]])),
                   "cpu_ratio": float(np.mean([x["cpu_s"] for x in runs[r]]) / cpu_ref),
                   "p_theory": 1.0 + 4.0 * CHI_PHI * chi}
            if len(ok) >= 2:
                for q in ("rate_excess", "pc_excess", "p_over_nT", "convexity_term", "rel_sd_nchi", "cand_per_coll"):
                    a = np.array([x[q] for x in ok])
                    row[q] = float(a.mean())
                    row[q + "_err"] = float(a.std(ddof=1) / math.sqrt(len(a)))
                row["rate_poisson_err"] = 1.0 / math.sqrt(sum(x["collisions"] for x in ok))
                row.update(subcells=ok[0]["subcells"], per_cell=ok[0]["per_cell"], box_cells=ok[0]["box_cells"],
                           violations=int(sum(x["violations"] for x in ok)))
            rows.append(row)
            if len(ok) >= 2:
                print(f"chi_relax {r:4.2f} {res[0]:21s} (subcells {row['subcells']}, {row['per_cell']:.2f}/cell, box "
                      f"{row['box_cells']}): rate {100 * row['rate_excess']:+.2f} +- {100 * row['rate_excess_err']:.2f} % "
                      f"(Poisson {100 * row['rate_poisson_err']:.2f})  P^c {100 * row['pc_excess']:+.2f} +- "
                      f"{100 * row['pc_excess_err']:.2f} %  p/nT {row['p_over_nT']:.4f} +- {row['p_over_nT_err']:.4f} "
                      f"(theory {row['p_theory']:.4f})  convexity term {100 * row['convexity_term']:+.2f} %  "
                      f"sd(n_chi)/n {row['rel_sd_nchi']:.3f}  cand/coll {row['cand_per_coll']:.2f}  "
                      f"wall {row['wall_s']:.2f} s ({row['wall_ratio']:.2f}x, CPU {row['cpu_ratio']:.2f}x)  failed {len(fails)}/{CHI_SEEDS} {fails[:1]}",
                      flush=True)
            else:
                print(f"chi_relax {r:4.2f} {res[0]:21s}: failed {len(fails)}/{CHI_SEEDS}: {fails[:1]}", flush=True)
    return rows


# ------------------------------------------------------------------------------------------
# window and blocks
# ------------------------------------------------------------------------------------------
WIN_PHI, WIN_L, WIN_CELLS, WIN_N = 0.1, 25.6, 8, 6272
WINDOWS = [0.25, 1.0, 4.0]
BLOCKS = [2, 4, 8, 16]
WIN_SEEDS = 16 if not QUICK else 3
WIN_S_END = 64.0 if not QUICK else 16.0
FIELDS = {"rho_n": lambda f: f["rho_n"], "theta": lambda f: f["theta"], "u_x": lambda f: f["u"][0],
          "p_star": lambda f: f["p_star"]}
MAX_LAG = 400  # steps, for the autocorrelation


def _fires(s, ds, interval):
    """The run loop's snapshot schedule (dsmc.replica_loop._window_gate): the step ending at s fires a window."""
    eps = 1e-9
    return math.floor(s / interval + eps) > math.floor((s - ds) / interval + eps)


def window_trajectory(seed_replica):
    """One trajectory: per (window, blocks) the windows' (fields, errors), and the per-step cell fields."""
    from dsmc.sampling import CellSampler

    sc = scene(WIN_PHI, WIN_L, WIN_CELLS, WIN_N, "seed = 0")
    sim = new_sim(sc, seed_replica)
    nc = sim.out_grid.ncells
    samplers, expected = {}, {}
    for W in WINDOWS:
        expected[W] = max(1, int(round(W / sim.ds)))
        for B in BLOCKS:
            samplers[W, B] = CellSampler(nc, B, sim.n_mean, sim.w_out)
            samplers[W, B].reset(expected[W])
    inst = CellSampler(nc, 1, sim.n_mean, sim.w_out)
    out = {k: {f: ([], []) for f in FIELDS} for k in samplers}
    series = {f: [] for f in FIELDS}
    t_step = t_add = t_fields = 0.0
    nsteps = int(round(WIN_S_END / sim.ds))
    for _ in range(nsteps):
        t0 = time.perf_counter()
        sim.step()
        t1 = time.perf_counter()
        t_step += t1 - t0
        inst.reset(1)
        sim.sampler = inst
        sim.sample()
        f1, _ = inst.fields()
        for f, get in FIELDS.items():
            series[f].append(np.array(get(f1)))
        for key, smp in samplers.items():
            t0 = time.perf_counter()
            sim.sampler = smp
            sim.sample()
            t_add += time.perf_counter() - t0
            W, B = key
            if _fires(sim.s, sim.ds, W):
                t0 = time.perf_counter()
                fv, fe = smp.fields()
                t_fields += time.perf_counter() - t0
                for f, get in FIELDS.items():
                    out[key][f][0].append(np.array(get(fv)))
                    out[key][f][1].append(np.array(get(fe)))
                smp.reset(expected[W])
    n_add = nsteps * len(samplers)
    return out, {f: np.array(v) for f, v in series.items()}, {
        "step_s": t_step / nsteps, "add_s": t_add / n_add, "ds": sim.ds, "nsteps": nsteps,
        "fields_s_per_block": t_fields / sum(len(out[k]["rho_n"][0]) * k[1] for k in out)}


def _acov(x):
    """Autocovariance (per step lag, lags 0..MAX_LAG) of series x[time, cell], averaged over cells."""
    x = x - x.mean(axis=0)
    T = x.shape[0]
    F = np.fft.rfft(x, n=2 * T, axis=0)
    lags = min(MAX_LAG, T - 1) + 1
    ac = np.fft.irfft(F * np.conj(F), n=2 * T, axis=0)[:lags] / (T - np.arange(lags))[:, None]
    out = np.zeros(MAX_LAG + 1)
    out[:lags] = ac.mean(axis=1)
    return out


def _V(acov, b):
    """Variance of the mean of b consecutive steps from the autocovariance (lags beyond MAX_LAG: 0)."""
    k = np.arange(-(b - 1), b)
    c = acov[np.minimum(np.abs(k), MAX_LAG)] * (np.abs(k) <= MAX_LAG)
    return float(np.sum((b - np.abs(k)) * c)) / b**2


def window_study():
    trajs = []
    for i in range(WIN_SEEDS):
        trajs.append(window_trajectory(i))
        print(f"  window trajectory {i + 1}/{WIN_SEEDS}", flush=True)
    info = trajs[0][2]
    ds = info["ds"]
    rows = []
    # autocorrelation of the per-step cell fields (pooled over seeds and cells)
    acov = {f: np.mean([_acov(t[1][f]) for t in trajs], axis=0) for f in FIELDS}
    tau = {}
    for f, ac in acov.items():
        rho = ac / ac[0]
        cut = int(np.argmax(rho < 0.0)) if np.any(rho < 0.0) else MAX_LAG
        tau[f] = (1.0 + 2.0 * float(np.sum(rho[1:cut]))) * ds  # integrated autocorrelation time, scaled time
        print(f"{f:7s}: per-step sd {math.sqrt(ac[0]):.4f}, integrated autocorrelation time {tau[f]:.2f} (1/nu_H) "
              f"= {tau[f] / ds:.1f} steps (summed to the first zero, lag {cut})", flush=True)
    for W in WINDOWS:
        for B in BLOCKS:
            for f in FIELDS:
                vals = [np.array(t[0][W, B][f][0]) for t in trajs]  # [window, cell] per seed
                errs = [np.array(t[0][W, B][f][1]) for t in trajs]
                grand = float(np.mean([v.mean() for v in vals]))

                def ratio(idx):
                    d2 = np.concatenate([((vals[i] - grand) ** 2).ravel() for i in idx])
                    e2 = np.concatenate([(errs[i] ** 2).ravel() for i in idx])
                    return math.sqrt(float(np.mean(e2)) / float(np.mean(d2)))

                S = len(trajs)
                r_all = ratio(range(S))
                jk = np.array([ratio([j for j in range(S) if j != i]) for i in range(S)])
                r_err = math.sqrt((S - 1) / S * float(np.sum((jk - jk.mean()) ** 2)))
                dev = np.concatenate([np.abs(v - grand).ravel() for v in vals])
                ee = np.concatenate([e.ravel() for e in errs])
                cover = float(np.mean(dev < ee))
                steps_w = np.mean([len(t[0][W, B][f][0]) for t in trajs])
                Wst = max(1, int(round(W / ds)))
                used = min(B, Wst)
                bb = max(1, int(round(Wst / used)))
                pred = math.sqrt(max(0.0, (_V(acov[f], bb) / _V(acov[f], Wst) - 1.0) / (used - 1))) if used > 1 else float("nan")
                true_sd = math.sqrt(float(np.mean(np.concatenate([((v - grand) ** 2).ravel() for v in vals]))))
                rows.append({"study": "window_blocks", "window": W, "blocks": B, "blocks_used": used, "field": f,
                             "steps_per_window": Wst, "steps_per_block": bb, "windows_per_seed": steps_w,
                             "seeds": S, "ratio": r_all, "ratio_err": r_err, "coverage_1se": cover,
                             "ratio_predicted_acf": pred, "true_sd": true_sd, "tau_int": tau[f]})
    print("\nreported stderr / true spread (jackknife over seeds), coverage of +-1 reported stderr, ACF prediction:")
    for f in FIELDS:
        print(f"  {f}  (true sd of the window mean at W = 0.25 / 1 / 4: " + " / ".join(
            f"{r['true_sd']:.4f}" for r in rows if r["field"] == f and r["blocks"] == 4) + ")")
        for W in WINDOWS:
            sel = [r for r in rows if r["field"] == f and r["window"] == W]
            print(f"    window {W:4.2f} ({sel[0]['steps_per_window']} steps): " + "  ".join(
                f"B={r['blocks']}{'' if r['blocks_used'] == r['blocks'] else '(' + str(r['blocks_used']) + ')'}: "
                f"{r['ratio']:.3f}+-{r['ratio_err']:.3f} [{r['coverage_1se']:.2f}] ({r['ratio_predicted_acf']:.2f})"
                for r in sel), flush=True)
    print(f"sampling cost (manual loop): step {1e3 * info['step_s']:.2f} ms, one sampler's add {1e3 * info['add_s']:.3f} ms "
          f"per step ({100 * info['add_s'] / info['step_s']:.1f} % of a step), fields() {1e3 * info['fields_s_per_block']:.3f} "
          f"ms per block per window")
    return rows, trajs, info


def check_against_run_scene(trajs):
    """The manual windows of seed 0 (window 1, blocks 4) against dsmc.scene_run.run_scene's (snapshot interval 1)."""
    from dsmc.scene_run import run_scene

    sc = scene(WIN_PHI, WIN_L, WIN_CELLS, WIN_N, "seed = 0\nwindow = 1.0\nblocks = 4", s_end=8.0, interval=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = run_scene(sc, None)
    ws = [w for w in res["windows"] if w["step"] > 0]
    mine = trajs[0][0][1.0, 4]
    diff = 0.0
    for k, w in enumerate(ws):
        for f, get in FIELDS.items():
            diff = max(diff, float(np.nanmax(np.abs(get(w["fields"]) - mine[f][0][k]))),
                       float(np.nanmax(np.abs(get(w["errors"]) - mine[f][1][k]))))
    print(f"check: run_scene (window 1, blocks 4, snapshot interval 1) vs this benchmark's sampler, {len(ws)} windows: "
          f"max |difference| of fields and errors = {diff:.3g}", flush=True)
    return diff


def sampling_cost():
    """Wall time of run_scene at snapshot interval 4 for window 0 / 0.25 / 1 / 4 and blocks 4 / 16 (3 repeats, interleaved)."""
    from dsmc.scene_run import run_scene

    cfgs = [(0.0, 4)] + [(W, B) for W in WINDOWS for B in (4, 16)]
    wall = {c: [] for c in cfgs}
    cpu = {c: [] for c in cfgs}
    s_end = 64.0 if not QUICK else 8.0
    for rep in range(3):
        for W, B in cfgs:
            sc = scene(WIN_PHI, WIN_L, WIN_CELLS, WIN_N, f"seed = {rep}\nwindow = {W}\nblocks = {B}", s_end=s_end,
                       interval=4.0)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                t0, cpu0 = time.perf_counter(), time.process_time()
                run_scene(sc, None)
                wall[W, B].append(time.perf_counter() - t0)
                cpu[W, B].append(time.process_time() - cpu0)
    ref, cref = float(np.mean(wall[0.0, 4])), float(np.mean(cpu[0.0, 4]))
    rows = []
    for W, B in cfgs:
        w, c = float(np.mean(wall[W, B])), float(np.mean(cpu[W, B]))
        rows.append({"study": "sampling_cost", "window": W, "blocks": B, "sampled_fraction": min(W, 4.0) / 4.0,
                     "wall_s": w, "wall_ratio": w / ref, "cpu_s": c, "cpu_ratio": c / cref})
        print(f"run_scene s = {s_end:g}, snapshot interval 4, window {W:4.2f}, blocks {B:2d} (sampled fraction "
              f"{min(W, 4.0) / 4.0:.3f}): wall {w:.2f} s = {w / ref:.3f}x window 0; CPU {c:.2f} s = {c / cref:.3f}x",
              flush=True)
    return rows


def main():
    from granhydro.closures import get_closure
    from granhydro.output import run_metadata, write_csv

    from dsmc.cellsize import CellSizeWarning

    # the automatic cells sit at the particle floor in these boxes (expected; irrelevant to equilibrium observables)
    warnings.simplefilter("ignore", CellSizeWarning)
    t_all = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        new_sim(scene(0.1, 8.0, 4, 400), 0).step()  # compile / load the numba cache before any timing
    crow = chi_study()
    print(f"[chi_relax study done at {time.perf_counter() - t_all:.0f} s]\n", flush=True)
    wrows, trajs, info = window_study()
    diff = check_against_run_scene(trajs)
    cost = sampling_cost()
    rows = crow + wrows + cost
    keys = sorted({k for r in rows for k in r})
    cols = {k: [r.get(k, float("nan")) for r in rows] for k in keys}
    FIG.mkdir(parents=True, exist_ok=True)
    meta = run_metadata(1.0, CHI_PHI, get_closure("carnahan_starling"),
                        machine="shared 2-core machine, other jobs running: absolute times indicative, ratios within this run",
                        chi_relax=f"2D elastic phi {CHI_PHI}, auto cells, step 0.1, {CHI_SEEDS} seeds, warm-up {CHI_WARM} + {CHI_STEPS} steps",
                        window_blocks=f"2D elastic phi {WIN_PHI}, {WIN_CELLS}^2 cells of {WIN_L / WIN_CELLS:g} sigma, N {WIN_N}, "
                                      f"{WIN_SEEDS} seeds to s = {WIN_S_END:g}",
                        run_scene_check_max_diff=f"{diff:.3g}", step_ms=f"{1e3 * info['step_s']:.3g}",
                        sampler_add_ms=f"{1e3 * info['add_s']:.3g}")
    write_csv(FIG / "accuracy_dsmc_knobs.csv", cols, meta=meta)
    print(f"\ntotal {time.perf_counter() - t_all:.0f} s")


if __name__ == "__main__":
    main()
