#!/bin/sh
# The DSMC time step's cost and error on a transport scene (docs/accuracy.md, "DSMC time step on the shear
# mode"): the seeded 1D shear mode, 16 replicas x 20000 particles, dsmc.step from 0.05 to 1 mean free times.
# Prints each run's rate line (lambda +- jackknife error) and its wall time.  About 2 minutes on 2 cores.
# Usage: sh benchmarks/dsmc_step_bias.sh [OUTDIR]
set -e
OUT=${1:-dsmc-step-bias}
export FIPY_SOLVERS=scipy
for step in 0.05 0.1 0.2 0.5 1.0; do
    echo "dsmc.step = $step"
    /usr/bin/time -f "  %e s wall, %U s CPU" dsmc run shear_mode_1d.toml --particles 20000 --replicas 16 \
        initial.amplitude=0.1 stop.scaled_time=30 dsmc.step=$step --out "$OUT/step_$step" --force --no-progress 2>&1 \
        | grep -E "seeded mode|wall"
done
