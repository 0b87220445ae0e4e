"""Cost of the linear theory with the generated operator (granhydro.linearize) against the hand-written one.

Prints, for this worktree and for a baseline tree given by ``--baseline`` (default: none; e.g. the
main checkout, whose stability.py writes the matrix by hand), the time of

* ``LinearHCS(...)`` construction (the generated path evaluates granhydro.equations on one mode),
* ``dispersion``: ``longitudinal(k)`` and ``shear(k)`` over 1e3 wavenumbers,
* ``k_par`` (grid of 1e3 k plus brentq),

each the median of repeats, run alternately in subprocesses in the same run; ratios are the figures
to read (the machine is shared: absolute times are loaded).

    .venv/bin/python benchmarks/bench_stability.py --baseline ../granhydro-main   # a clone of main beside this one
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

PROBE = r'''
import json, time, statistics
import numpy as np
from granhydro.stability import LinearHCS
def med(f, r):
    ts = []
    for _ in range(r):
        t = time.perf_counter(); f(); ts.append(time.perf_counter() - t)
    return statistics.median(ts)
k = np.linspace(0.0, 1.0, 1000)
out = {}
for ts_name in ("kinetic_model", "enskog"):
    lin = LinearHCS(0.9, 0.2, None, ts_name)
    out[ts_name] = {
        "construct_ms": 1e3 * med(lambda: LinearHCS(0.9, 0.2, None, ts_name), 50),
        "dispersion_1e3_ms": 1e3 * med(lambda: (lin.longitudinal(k), lin.shear(k)), 20),
        "k_par_ms": 1e3 * med(lambda: LinearHCS(0.9, 0.2, None, ts_name).k_par, 10),
    }
print(json.dumps(out))
'''


def probe(tree: str) -> dict:
    env = dict(os.environ, PYTHONPATH=tree)
    r = subprocess.run([sys.executable, "-c", PROBE], env=env, cwd=tree, capture_output=True, text=True, check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default=None, help="a granhydro tree to compare with (e.g. ../granhydro-main, a clone of main)")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    trees = {"this": here} | ({"baseline": args.baseline} if args.baseline else {})
    res = {name: [] for name in trees}
    for _ in range(args.rounds):
        for name, tree in trees.items():
            res[name].append(probe(tree))
    best = {name: {ts: {m: min(r[ts][m] for r in rs) for m in rs[0][ts]} for ts in rs[0]} for name, rs in res.items()}
    print(f"{'set':14s} {'figure':20s} " + " ".join(f"{n:>12s}" for n in trees) + ("   ratio this/baseline" if args.baseline else ""))
    for ts in best["this"]:
        for m in best["this"][ts]:
            row = f"{ts:14s} {m:20s} " + " ".join(f"{best[n][ts][m]:12.3f}" for n in trees)
            if args.baseline:
                row += f"   {best['this'][ts][m] / best['baseline'][ts][m]:.2f}"
            print(row)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
