#!/bin/sh
# Validation runs of docs/verification.md (hydro vs DSMC).  About 10 minutes on 2 cores.
# Usage: sh benchmarks/dsmc_scenes_validation.sh OUTDIR
set -e
OUT=${1:-validation-dsmc}
export FIPY_SOLVERS=scipy
granhydro compare shear_mode_1d.toml initial.amplitude=0.1 stop.scaled_time=30 dsmc.subcells=2 \
    output.diagnostics_every=5 --particles 20000 --replicas 4 --out "$OUT/shear_mode_1d" --force --no-progress
granhydro compare heat_mode_1d.toml initial.amplitude=0.1 stop.scaled_time=40 dsmc.subcells=2 \
    output.diagnostics_every=5 --particles 20000 --replicas 4 --out "$OUT/heat_mode_1d" --force --no-progress
granhydro compare cluster_2d.toml domain.length=1.5 domain.cells=32 initial.amplitude=0.05 stop.scaled_time=150 \
    output.snapshot_interval=50 output.diagnostics_every=10 dsmc.window=5.0 \
    --particles 100000 --replicas 1 --out "$OUT/cluster_2d_reduced" --force --no-progress
