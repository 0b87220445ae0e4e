"""Same-process A/B of the compiled hydro step: this tree's granhydro against another tree's (printed, not asserted).

The reference tree (e.g. a worktree of main: ``git worktree add --detach ../ref main``) is imported as a
second package, ``granhydro_ref``, beside this one, and ``Simulation.advance`` of the cluster scenes
(cluster_2d at 128^2, cluster_3d at 64^3, numerics.kernel = "numba") is timed interleaved, best of
``--reps``, on all threads and on one: ``new / ref`` per configuration, and the rate per CPU second (on
a machine whose other core is busy the two-thread runs get about one core; their per-CPU figure then
tells).  Both trees share one OpenMP runtime, so its settings (``OMP_WAIT_POLICY``) are this tree's.

numba's on-disk cache goes to ``--cache`` (default a directory under the system temp dir): the reference
package's cached kernels would otherwise be written beside its sources under the name
``granhydro_ref``, which that tree's own runs cannot load.  The first run compiles both trees' kernels
(a few minutes); later runs load them.

Run:  python benchmarks/bench_hydro_ab.py --ref ../ref [--reps 5] [128^2] [64^3]
"""
from __future__ import annotations

import importlib.util
import os
import sys
import tempfile
import time
from pathlib import Path


def _arg(name, default):
    return sys.argv[sys.argv.index(name) + 1] if name in sys.argv else default


def main():
    ref = _arg("--ref", None)
    if ref is None:
        sys.exit("usage: bench_hydro_ab.py --ref PATH_OF_A_GRANHYDRO_TREE [--reps N] [--cache DIR] [128^2] [64^3]")
    pkg = Path(ref).resolve() / "granhydro"
    if not (pkg / "__init__.py").exists():
        sys.exit(f"--ref {ref}: no granhydro package there ({pkg})")
    os.environ.setdefault("NUMBA_CACHE_DIR", _arg("--cache", str(Path(tempfile.gettempdir()) / "granhydro_ab_numba_cache")))
    reps = int(_arg("--reps", 5))
    spec = importlib.util.spec_from_file_location("granhydro_ref", pkg / "__init__.py", submodule_search_locations=[str(pkg)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules["granhydro_ref"] = mod
    spec.loader.exec_module(mod)
    import numba

    from granhydro.scene import load_scene
    from granhydro.solver import build
    from granhydro_ref.scene import load_scene as load_ref
    from granhydro_ref.solver import build as build_ref

    grids = [(128, 2, 20), (64, 3, 4)]
    picked = [g for g in grids if f"{g[0]}^{g[1]}" in sys.argv]
    grids = picked or grids
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} at start; ref {pkg.parent}; best of {reps}")
    nt = numba.get_num_threads()
    for cells, dim, steps in grids:
        case = "cluster_2d.toml" if dim == 2 else "cluster_3d.toml"
        ov = [f"domain.cells={cells}", "output.progress=false", "numerics.kernel=numba"]
        sims = {"ref": build_ref(load_ref(case, ov)), "new": build(load_scene(case, ov))}
        dt = min(sims["ref"].step_limits().values())
        for s in sims.values():
            s.advance(dt)
        wall, cpu = {}, {}
        for _ in range(reps):
            for th in (nt, 1):
                numba.set_num_threads(th)
                for k, s in sims.items():
                    t, c = time.perf_counter(), time.process_time()
                    for _ in range(steps):
                        s.advance(dt)
                    n = s.box.ncells * steps
                    wall[k, th] = max(wall.get((k, th), 0.0), n / (time.perf_counter() - t))
                    cpu[k, th] = max(cpu.get((k, th), 0.0), n / (time.process_time() - c))
        numba.set_num_threads(nt)
        for th in (nt, 1):
            print(f"{cells}^{dim} {th} thread{'s' if th > 1 else ''}: ref {wall['ref', th]:.3g}, new {wall['new', th]:.3g} cell-steps/s, "
                  f"new/ref {wall['new', th] / wall['ref', th]:.2f}   (per CPU second: ref {cpu['ref', th]:.3g}, new {cpu['new', th]:.3g}, "
                  f"{cpu['new', th] / cpu['ref', th]:.2f})", flush=True)
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} at the end (OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY')})")


if __name__ == "__main__":
    main()
