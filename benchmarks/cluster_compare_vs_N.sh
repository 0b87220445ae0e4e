#!/bin/sh
# The hydro-DSMC cluster comparison against the particle number (docs/clusters.md, "Agreement against N"):
# cases/cluster_2d_dsmc.toml (alpha 0.9, phi 0.1, enskog, 2 L_par, 32^2 cells) with 5 replicas of 2.5e4, 5e4 and
# 1e5 particles, the default collision cells.  Then the table: python benchmarks/cluster_compare_table.py OUTDIR
# Usage: sh benchmarks/cluster_compare_vs_N.sh OUTDIR [REPLICAS]   (about 12 min of one idle core in all)
#        NS="25000 50000" sh benchmarks/cluster_compare_vs_N.sh OUTDIR 5   (only these particle numbers)
set -e
OUT=${1:-cluster-compare-N}
R=${2:-5}
export FIPY_SOLVERS=scipy
GH=${GRANHYDRO:-granhydro}
for N in ${NS:-25000 50000 100000}; do
    $GH compare cluster_2d_dsmc.toml --particles "$N" --replicas "$R" --out "$OUT/N$N" --force --no-progress
done
