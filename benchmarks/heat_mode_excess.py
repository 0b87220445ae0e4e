"""Why the DSMC cluster compare's heat-mode *energy* fit reads ~15 % above linear theory (docs/clusters.md,
"The heat-mode excess"), and what the response fit reads instead.  Prints figures, asserts nothing.

Usage:
  python benchmarks/heat_mode_excess.py                  # A only: synthetic replicas (seconds)
  python benchmarks/heat_mode_excess.py DIR [DIR ...]    # A, then B for finished compare folders
  python benchmarks/heat_mode_excess.py --run OUT        # A, C (the decisive runs into OUT/seeded, OUT/thermal), B of them
  (FIPY_SOLVERS=scipy NUMBA_NUM_THREADS=1; --run: about 20 min of one core for the two compares, 1 min for D)

A. Synthetic: replicas of a linear SDE da = lambda a ds + dW (2 complex modes per replica, lambda = lambda_h(k1)
   = 0.01716, <|a(0)|^2> = E0, the noise's share c (e^(2 lambda s) - 1)) at several c/E0: the energy fit of the
   compare (ln <|a|^2> over s = 27.5-75.5, halved) against the analytic log-slope of (E0 + c) e^(2 lambda s) - c,
   and the response fit (ln <Re a(s) conj a(0)> over s = 10-55.5); means and spreads over 400 ensembles of 20.
B. A compare folder, measured again from its stored fields (granhydro.compare_cluster.runs.reobserve): the heat
   rate from the energy fit and from the response fit, both codes; the noise feed c = <H1_dsmc - H1_twin> /
   (e^(2 lambda s) - 1) (s = 10 to the end of the energy window, jackknife) and the energy-fit excess it predicts
   (the analytic log-slope of the noise-fed mean at the theory rate, E0 = the twins' <H1(0)>) plus the twins' own
   energy-fit excess in the same window (the nonlinear part).
C. The decisive runs: cluster_2d_dsmc.toml at 5e4 particles, 16 replicas, stop.scaled_time = 110, (1) with the
   heat mode seeded at amplitude 0.03 (initial.kind = longitudinal: its energy is ~30 x the DSMC's noise feed, so
   an energy fit has no room for a noise-fed excess) and (2) from the HCS (thermal noise only, as the compare).
   An engine bias in the energy transport would show in both; the noise feed only in (2).
D. Hydro twins only (no DSMC; seeded heat mode plus the initial particles' cell noise) at 5e4, 2e5 and 8e5
   particles, 6 twins each: the twins' heat response against linear theory as the initial noise shrinks.
"""
import math
import sys
import time
from pathlib import Path

import numpy as np

LAM_H = 0.0171554426431514  # lambda_h(k1) of cluster_2d_dsmc.toml (granhydro.stability)


def synthetic(c_over_E0, R=20, ensembles=400, seed=1):
    from granhydro.compare_cluster.fits import fit_mean_growth, fit_mean_response

    rng = np.random.default_rng(seed)
    lam, E0, s = LAM_H, 1.0, np.arange(0.0, 80.0, 2.0)
    c = c_over_E0 * E0
    ds = s[1] - s[0]
    f, sd = math.exp(lam * ds), math.sqrt(0.5 * c * (math.exp(2 * lam * ds) - 1.0))
    x = np.empty((ensembles, R, 4, s.size))
    x[..., 0] = rng.normal(0.0, math.sqrt(0.5 * E0), (ensembles, R, 4))
    for i in range(1, s.size):
        x[..., i] = f * x[..., i - 1] + sd * rng.normal(size=(ensembles, R, 4))
    E, X = 0.5 * np.sum(x * x, axis=2), 0.5 * np.sum(x * x[..., :1], axis=2)
    ok = (s >= 27.5) & (s <= 75.5)
    analytic = 0.5 * np.polyfit(s[ok], np.log((E0 + c) * np.exp(2 * lam * s[ok]) - c), 1)[0]
    en = np.array([fit_mean_growth(s, E[m], 27.5, 75.5).rate for m in range(ensembles)])
    rs = np.array([fit_mean_response(s, X[m], 10.0, 55.5).rate for m in range(ensembles)])
    return analytic, en, rs


def part_a():
    print("A. synthetic noise-fed heat mode, lambda = %.5f, 20 replicas, 400 ensembles" % LAM_H)
    print("| c/E0 | energy fit: analytic | energy fit: mean (spread) | response fit: mean (spread) |")
    print("|---|---|---|---|")
    for q in (0.0, 0.2, 0.45, 0.8):
        analytic, en, rs = synthetic(q)
        print(f"| {q:.2f} | {100 * (analytic / LAM_H - 1):+.1f} % | {100 * (en.mean() / LAM_H - 1):+.1f} % "
              f"({100 * en.std(ddof=1) / LAM_H:.1f} %) | {100 * (rs.mean() / LAM_H - 1):+.1f} % "
              f"({100 * rs.std(ddof=1) / LAM_H:.1f} %) |")
    print()


def noise_feed(res):
    """c = <H1_dsmc - H1_twin>/(e^(2 lambda s) - 1) over s = 10 .. end of the energy window, with its jackknife error;
    the energy-fit excess it predicts at the theory rate; the twins' own energy-fit excess (nonlinear part)."""
    s, lam = res["s"], res["theory"]["density"]
    a, b = res["windows"]["density_energy"]
    HD, HT = res["series"][("dsmc", "H1")], res["series"][("hydro", "H1")]
    m = (s >= 10.0) & (s <= b)
    g = np.exp(2 * lam * s[m]) - 1.0

    def c_of(D, T):
        return float(np.mean((D[:, m] - T[:, m]).mean(axis=0) / g))

    R = HD.shape[0]
    c = c_of(HD, HT)
    jk = np.array([c_of(np.delete(HD, r, 0), np.delete(HT, r, 0)) for r in range(R)])
    ce = float(math.sqrt((R - 1) / R * np.sum((jk - jk.mean()) ** 2)))
    E0 = float(np.nanmean(HT[:, 0]))
    ok = (s >= a) & (s <= b)
    pred = 0.5 * np.polyfit(s[ok], np.log((E0 + c) * np.exp(2 * lam * s[ok]) - c), 1)[0] / lam - 1.0
    twin = res["fits"][("density_energy", "hydro")]
    return c, ce, E0, pred, (twin.rate / lam - 1.0) if twin is not None else math.nan


def part_b(folders):
    from granhydro.compare_cluster.compare import ClusterCompareSettings, analyse
    from granhydro.compare_cluster.runs import reobserve

    print("B. compare folders measured again from their stored fields (heat mode; lambda_h = %.5f)" % LAM_H)
    print("| folder | R x N | initial | energy window | DSMC energy fit | twins energy fit | response window | "
          "DSMC response | twins response | paired response | c/E0 | predicted energy excess: noise + nonlinear |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for d in folders:
        t0 = time.time()
        scene, h, dr = reobserve(Path(d), ClusterCompareSettings().coarse_block)
        res = analyse(scene, ClusterCompareSettings(), h, dr)
        lam = res["theory"]["density"]

        def pm(f):
            if f is None:
                return "-"
            return f"{f.rate:.5f} +- {f.stderr:.5f} ({100 * (f.rate / lam - 1):+.1f} %, {(f.rate - lam) / f.stderr:+.1f} se)"

        F = res["fits"]
        c, ce, E0, pred, twin = noise_feed(res)
        pd, pe = res["paired"]["density"]
        we, wr = res["windows"]["density_energy"], res["windows"]["density"]
        print(f"| {d} | {res['replicas']} x {res['particles']} | {scene.initial.kind.value} | {we[0]:.1f}-{we[1]:.1f} | "
              f"{pm(F[('density_energy', 'dsmc')])} | {pm(F[('density_energy', 'hydro')])} | {wr[0]:.0f}-{wr[1]:.1f} | "
              f"{pm(F[('density', 'dsmc')])} | {pm(F[('density', 'hydro')])} | {pd:+.5f} +- {pe:.5f} | "
              f"{c / E0:.2f} +- {ce / E0:.2f} | {100 * pred:+.1f} % + {100 * twin:+.1f} % = {100 * (pred + twin):+.1f} % |",
              flush=True)
        sh, ls = F[("shear", "dsmc")], res["theory"]["shear"]
        print(f"  ({time.time() - t0:.0f} s; shear energy fit: DSMC {sh.rate:.5f} +- {sh.stderr:.5f} "
              f"({100 * (sh.rate / ls - 1):+.1f} %), theory {ls:.5f})" if sh is not None else "", flush=True)
    print()


def part_c(out):
    import subprocess

    out = Path(out)
    base = ["compare", "cluster_2d_dsmc.toml", "stop.scaled_time=110", "--particles", "50000", "--replicas", "16",
            "--force", "--no-progress"]
    runs = {"seeded": ["--clusters", "initial.kind=longitudinal", "initial.amplitude=0.03", "initial.direction=x",
                       "initial.mode=1"], "thermal": []}
    gh = str(Path(sys.executable).with_name("granhydro"))
    for name, extra in runs.items():
        t0 = time.time()
        subprocess.run([gh] + base + extra + ["--out", str(out / name)], check=True)
        print(f"C. {name}: {time.time() - t0:.0f} s of wall clock", flush=True)
    return [str(out / n) for n in runs]


def part_d():
    from granhydro.compare_cluster.fits import common_grid, fit_mean_response
    from granhydro.compare_cluster.runs import replica_series, run_hydro_twins
    from granhydro.scene import load_scene

    import tempfile

    print("D. hydro twins only: seeded heat mode (0.03) + the initial particles' cell noise, 6 twins, s = 10-57.5")
    print("| particles | per output cell | twins' heat response | vs theory |")
    print("|---|---|---|---|")
    s = np.arange(0.0, 60.01, 2.0)
    with tempfile.TemporaryDirectory() as tmp:
        for N in (50000, 200000, 800000):
            sc = load_scene("cluster_2d_dsmc.toml", ["initial.kind=longitudinal", "initial.amplitude=0.03",
                                                     "initial.direction=x", "stop.scaled_time=60", f"dsmc.particles={N}",
                                                     "dsmc.replicas=6", "output.vtk=false"])
            rows, _, _ = run_hydro_twins(sc, Path(tmp) / f"N{N}", 6, 8)
            f = fit_mean_response(s, common_grid(replica_series(rows, "H1x"), s, log=False), 10.0, 57.5)
            print(f"| {N} | {N / 1024:.0f} | {f.rate:.5f} +- {f.stderr:.5f} | {100 * (f.rate / LAM_H - 1):+.2f} % |",
                  flush=True)
    print("(the hydro's grid error of this mode at 32 cells per wavelength: +0.33 %, a noise-free seeded run)")


def main(argv):
    part_a()
    if argv[:1] == ["--run"]:
        folders = part_c(argv[1] if len(argv) > 1 else "heat-mode-excess")
        part_b(folders)
        part_d()
    elif argv:
        part_b(argv)


if __name__ == "__main__":
    main(sys.argv[1:])
