"""Validation of the homogeneous DSMC against kinetic theory (results in docs/dsmc.md).

Prints a2(alpha) with block-averaged errors against the first-Sonine estimate,
the tail ratio P(|V| >= 3 v0)/Maxwellian at alpha = 0.5, 0.7, 0.9 (paper: about
1.16 at alpha = 0.7), the cooling rate and collision frequency checks, the sign
change of a2, the step-size convergence at alpha = 0.5, and writes the plots of
an alpha = 0.7 run (through the ``dsmc hcs`` command) into docs/figures/.

    python benchmarks/bench_dsmc_validate.py [--particles N] [--collisions C]
"""
from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from dsmc.analysis import analyse
from dsmc.cli import main as dsmc_main
from dsmc.hcs import DEFAULT_STEP, HCSConfig, HCSRun
from dsmc.stats import a2_first_sonine, cooling_rate_per_collision

ROOT = Path(__file__).resolve().parents[1]


def run(alpha, N, C, seed, step=DEFAULT_STEP):
    sim = HCSRun(HCSConfig(alpha=alpha, particles=N, step=step, seed=seed))
    sim.run(C)
    return analyse(sim, 20.0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--particles", type=int, default=100_000)
    ap.add_argument("--collisions", type=float, default=120.0)
    args = ap.parse_args()
    N, C = args.particles, args.collisions
    t0 = time.perf_counter()
    print(f"N = {N}, {C:g} collisions per particle, statistics after 20, errors: block averaging (1 sigma)")
    print("| alpha | a2 DSMC | a2 first Sonine | diff / sigma | tail ratio DSMC | tail ratio first Sonine "
          "| -dlnT/dC DSMC | theory (measured a2) | (rate - theory)/sigma | freq / Enskog | 1 - a2/16 |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    res = {}
    for k, a in enumerate([0.3, 0.4, 0.5, 0.6, 0.65, 0.7, 0.75, 0.8, 0.9]):
        st = run(a, N, C, seed=1000 + k)
        res[a] = st
        son = float(a2_first_sonine(a))
        th = cooling_rate_per_collision(a, st.a2.mean)
        print(f"| {a} | {st.a2.mean:.4f} +- {st.a2.stderr:.4f} | {son:.4f} | {(st.a2.mean - son) / st.a2.stderr:+.1f} "
              f"| {st.tail_ratio.mean:.3f} +- {st.tail_ratio.stderr:.3f} | {st.tail_ratio_sonine:.3f} "
              f"| {st.cooling_rate.mean:.5f} +- {st.cooling_rate.stderr:.5f} | {th:.5f} "
              f"| {(st.cooling_rate.mean - th) / st.cooling_rate.stderr:+.1f} "
              f"| {st.frequency_ratio.mean:.4f} +- {st.frequency_ratio.stderr:.4f} | {st.frequency_ratio_theory:.4f} |",
              flush=True)
    # zero of a2 by linear interpolation between the bracketing alphas
    alphas = sorted(res)
    for lo, hi in zip(alphas, alphas[1:]):
        y0, y1 = res[lo].a2, res[hi].a2
        if y0.mean > 0 >= y1.mean:
            z = lo + (hi - lo) * y0.mean / (y0.mean - y1.mean)
            # error by propagation of the two standard errors
            d = y0.mean - y1.mean
            dz = (hi - lo) * math.hypot(y1.mean * y0.stderr, y0.mean * y1.stderr) / d**2
            print(f"a2 changes sign between alpha = {lo} ({y0.mean / y0.stderr:+.1f} sigma) and {hi} "
                  f"({y1.mean / y1.stderr:+.1f} sigma); linear zero at alpha = {z:.4f} +- {dz:.4f} "
                  f"(first Sonine: 1/sqrt(2) = {1 / math.sqrt(2):.4f})")
    print("step-size convergence, alpha = 0.5:")
    steps = np.array([0.025, 0.05, DEFAULT_STEP, 0.3, 1.0])
    rows = [run(0.5, N, C, seed=2000 + k, step=float(s)) for k, s in enumerate(steps)]
    for name, get in (("a2", lambda st: st.a2), ("cooling rate", lambda st: st.cooling_rate)):
        y = np.array([get(st).mean for st in rows])
        e = np.array([get(st).stderr for st in rows])
        w = 1 / e**2
        A = np.vstack([np.ones_like(steps), steps]).T
        cov = np.linalg.inv(A.T @ (A * w[:, None]))
        c0, c1 = cov @ (A.T @ (w * y))
        for s, yy, ee in zip(steps, y, e):
            print(f"  {name}: step {s:<6} {yy:.5f} +- {ee:.5f}")
        dev = c1 * DEFAULT_STEP
        rel = dev / c0 if name == "cooling rate" else dev
        print(f"  {name}: zero-step extrapolation {c0:.5f} +- {math.sqrt(cov[0, 0]):.5f}, slope {c1:+.5f} +- "
              f"{math.sqrt(cov[1, 1]):.5f}; default-step deviation {rel:+.5f} +- "
              f"{math.sqrt(cov[1, 1]) * DEFAULT_STEP / (c0 if name == 'cooling rate' else 1):.5f}"
              f"{' (relative)' if name == 'cooling rate' else ''}")
    fig = ROOT / "docs" / "figures" / "dsmc_hcs_alpha07"
    dsmc_main(["hcs", "--alpha", "0.7", "--particles", str(N), "--collisions-per-particle", str(C),
               "--seed", "7", "--out", str(fig), "--no-progress", "--force"])
    print(f"total wall time {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
