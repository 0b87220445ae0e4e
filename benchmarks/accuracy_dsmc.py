"""The speed-accuracy trade of the DSMC, measured (printed and written, not asserted).

Two families, each a list of studies (one dict per study: fixed settings + one knob grid), every
configuration run with several seeds in ONE run (the machine is a shared 2-core one: absolute wall
times are indicative, compare ratios within the run):

* ``hcs``: homogeneous cooling state (``dsmc.hcs``, public API), alpha = 0.9 unless the study says
  otherwise: the cooling rate per collision ``-d ln T / dC`` and ``a2`` over the scaling regime
  (collisions per particle ``TRANSIENT .. C_END``), vs the particle number N and the step
  (nominal collisions per particle per step).  Noise = the spread over seeds (the standard
  deviation of one run's estimate), compared with the block error the run itself reports; bias
  = the seed mean minus the reference (the pooled N >= 1e4 runs at step 0.1), with its error.
* ``shear``: the decay rate of a dilute elastic shear mode (``dsmc run`` on a 1D scene, closure
  boltzmann, NTC, k l = 0.2, amplitude 0.2, s = 25: the scene of tests/test_dsmc_scenes.py, where
  the DSMC and the hydrodynamics use the same viscosity) vs N, collision-cell size (subcells) and
  replicas; error against granhydro.stability's eigenvalue ``-eta* k^2``, error bar by jackknife.

Noise model fitted here (a user predicts the error bar of a run from it):

    stderr(cooling rate) = B_zeta / sqrt(N C),   stderr(a2) = B_a2 / sqrt(N C)      (C = collisions per
                                                                                  particle sampled)
    stderr(shear rate)   = B_shear / sqrt(N R)   (at this scene's s = 25, amplitude 0.2)

Writes docs/figures/accuracy_dsmc.csv (one row per configuration, run_metadata and the fitted
prefactors in the header) and docs/figures/accuracy_dsmc.png.

Run:  FIPY_SOLVERS=scipy python benchmarks/accuracy_dsmc.py [--quick]
      FIPY_SOLVERS=scipy NUMBA_NUM_THREADS=1 python benchmarks/accuracy_dsmc.py --cell-bias   # the cell-size table only
"""
from __future__ import annotations

import itertools
import math
import sys
import time
from pathlib import Path

import numpy as np

from dsmc.analysis import analyse
from dsmc.hcs import HCSConfig, HCSRun

FIG = Path(__file__).resolve().parents[1] / "docs" / "figures"
QUICK = "--quick" in sys.argv

ALPHA = 0.9
TRANSIENT, C_END = 10.0, 60.0  # collisions per particle: discarded, end
SEEDS = 6 if not QUICK else 3
HCS_STUDIES = [
    {"name": "hcs_particles", "fixed": {"alpha": ALPHA, "step": 0.1},
     "grid": {"particles": [300, 1000, 3000, 10000, 30000] if not QUICK else [300, 3000]}},
    {"name": "hcs_step", "fixed": {"alpha": ALPHA, "particles": 3000},
     "grid": {"step": [0.02, 0.1, 0.5, 1.0, 2.0] if not QUICK else [0.1, 2.0]}},
    {"name": "hcs_alpha", "fixed": {"particles": 3000, "step": 0.1},
     "grid": {"alpha": [0.5, 0.7] if not QUICK else [0.5]}},
]
KL, S_END, AMPLITUDE, CELLS = 0.2, 25.0, 0.2, 16
SHEAR_STUDIES = [
    {"name": "shear_particles", "fixed": {"replicas": 4, "subcells": 8},
     "grid": {"particles": [5000, 10000, 20000, 40000] if not QUICK else [5000, 10000]}},
    {"name": "shear_cells", "fixed": {"replicas": 4, "particles": 20000},
     "grid": {"subcells": [1, 2, 4, 8] if not QUICK else [1, 8]}},
    {"name": "shear_replicas", "fixed": {"particles": 10000, "subcells": 8},
     "grid": {"replicas": [3, 6, 12] if not QUICK else [3]}},
]
SHEAR_SCENE = """
[material]
alpha = 1.0
phi = 0.01
closure = "boltzmann"
[domain]
dimension = 1
length = {L}
length_unit = "sigma"
cells = {cells}
[initial]
kind = "shear"
amplitude = {amplitude}
[stop]
scaled_time = {S}
[output]
vtk = false
progress = false
diagnostics_every = 5
[dsmc]
particles = {particles}
replicas = {replicas}
subcells = {subcells}
seed = {seed}
"""


def _combos(st):
    keys = list(st["grid"])
    for combo in itertools.product(*(st["grid"][k] for k in keys)):
        yield {**st["fixed"], **dict(zip(keys, combo))}


# ------------------------------------------------------------------------------------------
# homogeneous cooling state
# ------------------------------------------------------------------------------------------
def hcs_run(alpha, particles, step, seed):
    sim = HCSRun(HCSConfig(alpha=alpha, particles=particles, step=step, seed=seed, sample_every=0.5))
    t0 = time.perf_counter()
    sim.run(C_END)
    wall = time.perf_counter() - t0
    st = analyse(sim, TRANSIENT)
    return {"zeta": st.cooling_rate.mean, "zeta_block": st.cooling_rate.stderr, "a2": st.a2.mean,
            "a2_block": st.a2.stderr, "wall_s": wall, "collisions": sim.collisions,
            "C_stats": st.end - TRANSIENT, "violations": st.violations, "zeta_theory": st.cooling_rate_theory,
            "a2_sonine": st.a2_sonine}


def hcs_studies():
    rows = []
    for st in HCS_STUDIES:
        for cfg in _combos(st):
            runs = [hcs_run(cfg["alpha"], cfg["particles"], cfg["step"], 1000 * i + 7) for i in range(SEEDS)]
            z = np.array([r["zeta"] for r in runs])
            a = np.array([r["a2"] for r in runs])
            wall = float(np.mean([r["wall_s"] for r in runs]))
            coll = float(np.mean([r["collisions"] for r in runs]))
            row = {"study": st["name"], "alpha": cfg["alpha"], "particles": cfg["particles"], "step": cfg["step"],
                   "seeds": SEEDS, "C_stats": runs[0]["C_stats"],
                   "zeta_mean": float(z.mean()), "zeta_noise": float(z.std(ddof=1)),
                   "zeta_block_err": float(np.mean([r["zeta_block"] for r in runs])),
                   "a2_mean": float(a.mean()), "a2_noise": float(a.std(ddof=1)),
                   "a2_block_err": float(np.mean([r["a2_block"] for r in runs])),
                   "zeta_theory_sonine": float(np.mean([r["zeta_theory"] for r in runs])),
                   "a2_sonine": runs[0]["a2_sonine"],
                   "wall_s": wall, "collisions_per_s": coll / wall,
                   "violations": int(sum(r["violations"] for r in runs))}
            rows.append(row)
            print(f"{st['name']:14s} alpha {cfg['alpha']:.2f} N {cfg['particles']:6d} step {cfg['step']:5.2f}: "
                  f"zeta {row['zeta_mean']:.5f} +- {row['zeta_noise']:.2e} (block {row['zeta_block_err']:.2e})  "
                  f"a2 {row['a2_mean']:+.4f} +- {row['a2_noise']:.4f} (block {row['a2_block_err']:.4f})  "
                  f"wall {wall:.2f} s/run  {row['collisions_per_s']:.3g} coll/s", flush=True)
    # reference: pooled large-N runs at alpha 0.9, step 0.1 (inverse-variance weighted)
    ref = [r for r in rows if r["alpha"] == ALPHA and r["step"] == 0.1 and r["particles"] >= (10000 if not QUICK else 3000)]
    for q in ("zeta", "a2"):
        w = np.array([r["seeds"] / r[f"{q}_noise"] ** 2 for r in ref])
        m = float(np.sum(w * np.array([r[f"{q}_mean"] for r in ref])) / w.sum())
        e = float(1.0 / math.sqrt(w.sum()))
        for r in rows:
            if r["alpha"] == ALPHA:
                r[f"{q}_ref"], r[f"{q}_ref_err"] = m, e
                r[f"{q}_bias"] = r[f"{q}_mean"] - m
                r[f"{q}_bias_err"] = math.hypot(r[f"{q}_noise"] / math.sqrt(r["seeds"]), e)
            else:
                r[f"{q}_ref"] = r[f"{q}_ref_err"] = r[f"{q}_bias"] = r[f"{q}_bias_err"] = float("nan")
    return rows


def hcs_fit(rows):
    """B = noise sqrt(N C) (geometric mean over N >= 1000), slope of log noise vs log N, coll/s."""
    out = {}
    sel = [r for r in rows if r["particles"] >= 1000 and r["alpha"] == ALPHA]
    for q in ("zeta", "a2"):
        B = np.array([r[f"{q}_noise"] * math.sqrt(r["particles"] * r["C_stats"]) for r in sel])
        out[f"B_{q}"] = float(np.exp(np.mean(np.log(B))))
        out[f"B_{q}_spread"] = float(np.std(np.log(B)))
        ns = [r for r in rows if r["study"] == "hcs_particles"]
        out[f"slope_{q}_vs_N"] = float(np.polyfit(np.log([r["particles"] for r in ns]),
                                                 np.log([r[f"{q}_noise"] for r in ns]), 1)[0])
        out[f"block_over_spread_{q}"] = float(np.mean([r[f"{q}_block_err"] / r[f"{q}_noise"] for r in sel]))
    out["zeta_ref"] = rows[0]["zeta_ref"]
    big = [r for r in rows if r["study"] == "hcs_particles" and r["particles"] >= 3000]
    out["collisions_per_s_step0.1"] = float(np.mean([r["collisions_per_s"] for r in big]))
    for r in rows:
        if r["study"] == "hcs_alpha":
            out[f"B_zeta_alpha{r['alpha']}"] = r["zeta_noise"] * math.sqrt(r["particles"] * r["C_stats"])
            out[f"B_a2_alpha{r['alpha']}"] = r["a2_noise"] * math.sqrt(r["particles"] * r["C_stats"])
            out[f"zeta_alpha{r['alpha']}"] = r["zeta_mean"]
    return out


# ------------------------------------------------------------------------------------------
# dilute shear mode (dsmc run)
# ------------------------------------------------------------------------------------------
def shear_run(particles, replicas, subcells, seed=0):
    from dsmc.rates import fit_mode_rate, linear_rate
    from dsmc.scene_run import run_scene
    from granhydro.scene import parse_scene
    from granhydro.stability import LinearHCS

    lin = LinearHCS(1.0, 0.01, "boltzmann")
    L = 2 * math.pi * lin.l / KL
    sc = parse_scene(SHEAR_SCENE.format(L=L, cells=CELLS, amplitude=AMPLITUDE, S=S_END, particles=particles,
                                        replicas=replicas, subcells=subcells, seed=seed))
    t0 = time.perf_counter()
    res = run_scene(sc, None)
    wall = time.perf_counter() - t0
    rows = res["rows"]
    s = np.array([r["scaled_time"] for r in rows[0]])
    A = np.array([[r["mode_real"] for r in rr] for rr in rows])
    th = np.array([[r["theta_mean"] for r in rr] for rr in rows])
    fit = fit_mode_rate(s, A, particles, th)
    lam = linear_rate(sc)
    return {"rate": fit.rate, "stderr": fit.stderr, "error_kind": fit.error_kind, "theory": lam,
            "rel_error": fit.rate / lam - 1.0, "rel_stderr": fit.stderr / abs(lam), "wall_s": wall,
            "cell_over_l": L / (CELLS * subcells) / lin.l, "collisions": res["collisions"]}


def shear_studies():
    rows = []
    for st in SHEAR_STUDIES:
        for cfg in _combos(st):
            r = shear_run(cfg["particles"], cfg["replicas"], cfg["subcells"])
            row = {"study": st["name"], **cfg, **r}
            rows.append(row)
            print(f"{st['name']:16s} N {cfg['particles']:6d} R {cfg['replicas']:3d} subcells {cfg['subcells']} "
                  f"(cell {r['cell_over_l']:.2f} l): rate {r['rate']:.5f} +- {r['stderr']:.5f} vs {r['theory']:.5f} "
                  f"({100 * r['rel_error']:+.1f} % +- {100 * r['rel_stderr']:.1f} %)  wall {r['wall_s']:.1f} s", flush=True)
    return rows


def shear_fit(rows):
    sel = [r for r in rows if r["error_kind"] == "jackknife"]
    B = np.array([r["rel_stderr"] * math.sqrt(r["particles"] * r["replicas"]) for r in sel])
    return {"B_shear_rel": float(np.exp(np.mean(np.log(B)))), "B_shear_rel_spread": float(np.std(np.log(B))),
            "shear_wall_per_particle_replica_s": float(np.mean([r["wall_s"] / (r["particles"] * r["replicas"])
                                                                for r in rows if r["subcells"] == 8]))}


# ------------------------------------------------------------------------------------------
def plots(hrows, srows):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 4, figsize=(14.5, 3.5))
    ax = axs[0]
    sel = [r for r in hrows if r["study"] == "hcs_particles"]
    w = [r["wall_s"] for r in sel]
    ax.loglog(w, [r["zeta_noise"] / r["zeta_ref"] for r in sel], "o-", label="cooling rate: noise (1 run)")
    ax.loglog(w, [max(abs(r["zeta_bias"]), 1e-6) / r["zeta_ref"] for r in sel], "o:", label="cooling rate: |bias|")
    ax.loglog(w, [r["a2_noise"] for r in sel], "s-", label="a2: noise (absolute)")
    ax.loglog(w, [max(abs(r["a2_bias"]), 1e-6) for r in sel], "s:", label="a2: |bias| (absolute)")
    for r in sel:
        ax.annotate(f"N={r['particles']}", (r["wall_s"], r["zeta_noise"] / r["zeta_ref"]), fontsize=6)
    ax.axhline(1e-2, color="0.6", lw=0.7, ls="--")
    ax.axhline(1e-3, color="0.6", lw=0.7, ls=":")
    ax.set(xlabel="wall time per run (s, shared 2 cores)", ylabel="error", title=f"HCS alpha {ALPHA}: N, {C_END - TRANSIENT:g} coll/particle")
    ax = axs[1]
    sel = [r for r in hrows if r["study"] == "hcs_step"]
    st = [r["step"] for r in sel]
    ax.errorbar(st, [r["zeta_bias"] / r["zeta_ref"] for r in sel], [r["zeta_bias_err"] / r["zeta_ref"] for r in sel],
                fmt="o-", ms=3, capsize=2, label="cooling rate bias (rel.)")
    ax.errorbar(st, [r["a2_bias"] for r in sel], [r["a2_bias_err"] for r in sel], fmt="s-", ms=3, capsize=2, label="a2 bias")
    ax2 = ax.twinx()
    ax2.plot(st, [r["wall_s"] for r in sel], "k^--", ms=3, label="wall (s, right)")
    ax2.set_ylabel("wall per run (s)")
    ax.set_xscale("log")
    ax.axhline(0, color="0.6", lw=0.7)
    ax.set(xlabel="step (collisions per particle per step)", ylabel="bias", title="HCS N = 3000: time step")
    ax2.legend(fontsize=6, loc="lower left")
    ax = axs[2]
    for study, key in (("shear_particles", "particles"), ("shear_replicas", "replicas")):
        sel = [r for r in srows if r["study"] == study]
        ax.loglog([r["wall_s"] for r in sel], [r["rel_stderr"] for r in sel], "o-", ms=3, label=f"stderr, {key}")
        ax.loglog([r["wall_s"] for r in sel], [max(abs(r["rel_error"]), 1e-4) for r in sel], "x:", ms=4, label=f"|error|, {key}")
    ax.set(xlabel="wall time (s, all replicas)", ylabel="relative error of the shear rate", title="dilute shear mode, k l = 0.2")
    ax = axs[3]
    sel = [r for r in srows if r["study"] == "shear_cells"]
    ax.errorbar([r["cell_over_l"] for r in sel], [r["rel_error"] for r in sel], [r["rel_stderr"] for r in sel],
                fmt="o-", ms=3, capsize=2, label="DSMC - theory")
    x = np.linspace(0, max(r["cell_over_l"] for r in sel) * 1.05, 50)
    # Alexander-Garcia-Alder: eta(dx) = eta (1 + 8/(45 pi) (dx/lambda)^2), lambda = hard-sphere mean free path
    ax.plot(x, 8 / (45 * math.pi) * (x / LAMBDA_OVER_L) ** 2, "k--", lw=0.8, label="Alexander-Garcia-Alder")
    ax.axhline(0, color="0.6", lw=0.7)
    ax.set(xlabel="collision cell / l", ylabel="relative rate error", title="cell size (N = 2e4, 4 replicas)")
    for a in axs:
        a.legend(fontsize=6)
        a.grid(alpha=0.3, which="both", lw=0.3)
    fig.tight_layout()
    fig.savefig(FIG / "accuracy_dsmc.png", dpi=80)
    plt.close(fig)


def _lambda_over_l():
    """Hard-sphere mean free path 1/(sqrt 2 pi n) over granhydro's l (dilute, phi = 0.01)."""
    from granhydro.closures import n_from_phi
    from granhydro.stability import LinearHCS

    n = float(n_from_phi(0.01))
    return 1.0 / (math.sqrt(2) * math.pi * n) / LinearHCS(1.0, 0.01, "boltzmann").l


LAMBDA_OVER_L = _lambda_over_l()


def cell_bias(particles: int = 20000, replicas: int = 96, subcells=(16, 8, 4, 2, 1)):
    """``--cell-bias``: the collision-cell bias of the dilute shear-mode rate (= of the viscosity) at 96 replicas x 2e4
    particles per cell size, against the finest (dsmc/cellsize.py's table; about 6 min of one core in all)."""
    rows = [shear_run(particles, replicas, sub) | {"subcells": sub} for sub in subcells]
    ref = rows[0]
    print(f"reference: subcells {ref['subcells']} (cell {ref['cell_over_l']:.3f} l): rate {ref['rate']:.6f} +- "
          f"{ref['stderr']:.6f}, {100 * ref['rel_error']:+.2f} % +- {100 * ref['rel_stderr']:.2f} % from -eta* k^2")
    for r in rows[1:]:
        q = r["rate"] / ref["rate"]
        se = abs(q) * math.hypot(r["stderr"] / r["rate"], ref["stderr"] / ref["rate"])
        print(f"cell {r['cell_over_l']:.3f} l (subcells {r['subcells']}): rate {r['rate']:.6f} +- {r['stderr']:.6f} "
              f"({100 * r['rel_error']:+.1f} % from theory); bias against the reference {100 * (q - 1):+.1f} % +- "
              f"{100 * se:.1f} %  wall {r['wall_s']:.0f} s", flush=True)


def main():
    if "--cell-bias" in sys.argv:
        return cell_bias()
    from granhydro.closures import get_closure
    from granhydro.output import run_metadata, write_csv

    FIG.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    hrows = hcs_studies()
    hfit = hcs_fit(hrows)
    srows = shear_studies()
    sfit = shear_fit(srows)
    keys = sorted({k for r in hrows + srows for k in r})
    cols = {k: [r.get(k, float("nan")) for r in hrows + srows] for k in keys}
    meta = run_metadata(ALPHA, 0.01, get_closure("carnahan_starling"),
                        machine="shared 2-core machine, other jobs running: absolute times indicative, ratios within this run",
                        hcs=f"dsmc.hcs, seeds {SEEDS} per row, statistics over collisions per particle {TRANSIENT:g}..{C_END:g}",
                        shear=f"dsmc run, dilute elastic (boltzmann, alpha 1, phi 0.01), k l {KL}, amplitude {AMPLITUDE}, s {S_END}",
                        **{f"fit_{k}": f"{v:.4g}" for k, v in {**hfit, **sfit}.items()})
    write_csv(FIG / "accuracy_dsmc.csv", cols, meta=meta)
    plots(hrows, srows)
    print("\nfitted noise model (copy into granhydro/advice.py DSMC_MODELS):")
    for k, v in {**hfit, **sfit}.items():
        print(f"  {k}: {v:.4g}")
    z, Bz, Ba = hfit["zeta_ref"], hfit["B_zeta"], hfit["B_a2"]
    cps = hfit["collisions_per_s_step0.1"]
    print("\nsettings for a target (one run, 1 standard error):")
    for tgt in (1e-2, 1e-3):
        NC = (Bz / (tgt * z)) ** 2
        print(f"  cooling rate {tgt:g}: N C = {NC:.3g} (e.g. N = {NC / 50:.3g} for 50 collisions per particle), "
              f"~{NC / 2 / cps:.2g} s of collisions + the transient")
    NC = (Ba / 0.002) ** 2
    print(f"  a2 +- 0.002: N C = {NC:.3g} (N = {NC / 50:.3g} for 50 collisions per particle), ~{NC / 2 / cps:.2g} s")
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
