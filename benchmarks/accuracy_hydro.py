"""The speed-accuracy trade of the hydrodynamic solver, measured (printed and written, not asserted).

Errors against independent references, each with the wall time it cost, in ONE run (so the cost
ratios are comparable; the machine is shared, absolute times are indicative):

* shear rate of a 1D shear mode (k = k_perp/2) vs the eigenvalue of granhydro.stability,
* heat-mode rate of a 1D longitudinal eigenmode (k = k_par/2) vs its eigenvalue,
* Haff's law (homogeneous scene, physical variables) vs granhydro.hcs at s = 50,

as functions of the knobs in ``STUDIES`` (cells per wavelength, the step-rule numbers cfl / fourier /
collision_dt, the time scheme, the convection scheme).  A study is one dict: add the FiPy implicit
scheme's knobs (``numerics.scheme``, ``sweeps``, ``tolerance``) as new entries, nothing else changes.

Writes docs/figures/accuracy_hydro.csv (one row per run, with run_metadata) and
docs/figures/accuracy_hydro_{space,time,cost}.png; prints the fitted error models that
granhydro/advice.py holds and the cheapest measured setting per target accuracy.

Run:  FIPY_SOLVERS=scipy python benchmarks/accuracy_hydro.py [--quick]
"""
from __future__ import annotations

import itertools
import math
import sys
import time
from pathlib import Path

import numpy as np

from granhydro.hcs import HCS
from granhydro.output import read_csv, run_metadata, write_csv
from granhydro.scene import load_scene
from granhydro.solver import build
from granhydro.solver.initial import longitudinal_mode

FIG = Path(__file__).resolve().parents[1] / "docs" / "figures"
QUICK = "--quick" in sys.argv

# ------------------------------------------------------------------------------------------
# what is measured: scene family x knob grid (data, not code)
# ------------------------------------------------------------------------------------------
CELLS = [8, 12, 16, 24, 32, 48, 64] if not QUICK else [8, 16, 32]
STUDIES = [
    # name, family, fixed overrides, knob grid {override key: values}
    {"name": "shear_cells", "family": "shear", "fixed": [], "grid": {"domain.cells": CELLS}},
    {"name": "shear_fourier", "family": "shear", "fixed": ["domain.cells=32", "numerics.collision_dt=2.0"],
     "grid": {"numerics.time_scheme": ["ssprk3", "ssprk2"], "numerics.fourier": [0.125, 0.25, 0.5, 1.0]}},
    {"name": "heat_cells", "family": "heat", "fixed": [],
     "grid": {"numerics.convection": ["central", "muscl", "upwind"], "domain.cells": CELLS}},
    {"name": "heat_collision_dt", "family": "heat", "fixed": ["domain.cells=32", "numerics.cfl=1.5", "numerics.fourier=1.2"],
     "grid": {"numerics.time_scheme": ["ssprk3", "ssprk2"], "numerics.collision_dt": [0.25, 0.5, 1.0, 2.0]}},
    {"name": "haff_collision_dt", "family": "haff", "fixed": ["stop.scaled_time=50"],
     "grid": {"numerics.time_scheme": ["ssprk3", "ssprk2", "euler"], "numerics.collision_dt": [0.1, 0.2, 0.4, 0.8, 1.6]}},
    # the FiPy implicit path (numerics.time_scheme = fipy_imex), same scene and grid as shear_fourier:
    # its error is reported against the eigenvalue (grid-dominated) and against the ssprk3 rate on the
    # same 32 cells at fourier 0.125 ("discrete" error: time + sweeps + linear solver).
    {"name": "shear_fipy_sweeps", "family": "shear", "fixed": ["domain.cells=32", "numerics.time_scheme=fipy_imex"],
     "grid": {"numerics.sweeps": [1, 2, 4]}},
    {"name": "shear_fipy_tolerance", "family": "shear", "fixed": ["domain.cells=32", "numerics.time_scheme=fipy_imex"],
     "grid": {"numerics.tolerance": [1e-6, 1e-8, 1e-10, 1e-12]}},
    {"name": "shear_fipy_solver", "family": "shear", "fixed": ["domain.cells=32", "numerics.time_scheme=fipy_imex"],
     "grid": {"numerics.solver": ["bicgstab", "lu"]}},
    {"name": "shear_fipy_step", "family": "shear", "fixed": ["domain.cells=32", "numerics.time_scheme=fipy_imex"],
     "grid": {"numerics.cfl": [0.25, 0.5, 1.0, 1.5]}},
    {"name": "haff_fipy", "family": "haff", "fixed": ["stop.scaled_time=50", "numerics.time_scheme=fipy_imex"],
     "grid": {"numerics.sweeps": [1, 2], "numerics.collision_dt": [0.1, 0.2, 0.4, 0.8, 1.6]}},
]
if QUICK:
    STUDIES = [st for st in STUDIES if not st["name"].startswith("shear_fipy")] + [
        {"name": "shear_fipy_sweeps", "family": "shear", "fixed": ["domain.cells=32", "numerics.time_scheme=fipy_imex"],
         "grid": {"numerics.sweeps": [1, 2]}}]
#: the ssprk3 run whose rate is the discrete reference of the fipy_imex shear studies
DISCRETE_REF = ("shear_fourier", "numerics.time_scheme=ssprk3 numerics.fourier=0.125")
KNOBS = ("domain.cells", "numerics.time_scheme", "numerics.convection", "numerics.cfl", "numerics.fourier",
         "numerics.collision_dt", "numerics.sweeps", "numerics.tolerance", "numerics.solver")
FAMILIES = {"shear": "shear_mode_1d.toml", "heat": "heat_mode_1d.toml", "haff": "hcs.toml"}


def _rate(sim):
    h = sim.history_columns()
    s, a = np.asarray(h["scaled_time"]), np.asarray(h["mode_amplitude"])
    return float(np.polyfit(s, np.log(a), 1)[0])


def measure(family: str, overrides: list[str]) -> dict:
    sc = load_scene(FAMILIES[family], overrides)
    sim = build(sc)
    t0 = time.perf_counter()
    sim.run(progress=False)
    wall = time.perf_counter() - t0
    if family == "shear":
        lin = sc.linear()
        ref = float(lin.shear(2 * math.pi / sim.box.lengths[0] * lin.l))
        val = _rate(sim)
    elif family == "heat":
        ref = float(longitudinal_mode(sim)[0].real)
        val = _rate(sim)
    else:
        m = sc.material
        ref = float(HCS(m.alpha, m.phi, m.T0).temperature(sim.physical_time))
        val = sim.diagnostics()["mean_T"]
    h = sim.history_columns()
    return {"value": val, "reference": ref, "error": abs(val / ref - 1.0), "wall_s": wall, "steps": sim.step,
            "cells": sim.box.ncells, "dt_scaled": float(np.median(np.asarray(h["dt_scaled"])[1:])) if len(h["dt_scaled"]) > 1 else float("nan"),
            "cell_steps_per_s": sim.box.ncells * sim.step / wall}


def run_studies() -> list[dict]:
    rows = []
    for st in STUDIES:
        keys = list(st["grid"])
        for combo in itertools.product(*(st["grid"][k] for k in keys)):
            ov = list(st["fixed"]) + [f"{k}={v}" for k, v in zip(keys, combo)]
            r = measure(st["family"], ov)
            row = {"study": st["name"], "family": st["family"], "settings": " ".join(ov)}
            for k in KNOBS:
                row[k.split(".")[1]] = next((o.split("=")[1] for o in ov if o.startswith(k + "=")), "default")
            row.update(r)
            rows.append(row)
            print(f"{st['name']:20s} {row['settings']:70s} err {r['error']:.3e}  wall {r['wall_s']:.3f} s  dt* {r['dt_scaled']:.3g}", flush=True)
    ref = next((r for r in rows if r["study"] == DISCRETE_REF[0] and r["settings"].endswith(DISCRETE_REF[1])), None)
    for r in rows:
        r["discrete_error"] = (abs(r["value"] / ref["value"] - 1.0) if ref is not None and r["family"] == "shear"
                               and "fipy" in r["study"] else float("nan"))
        r["wall_ratio_vs_ssprk3"] = r["wall_s"] / ref["wall_s"] if ref is not None and r["family"] == "shear" else float("nan")
    return rows


def speed_probe() -> dict:
    """Cell-steps per second of a 2D (64^2) and a 3D (24^3) cluster scene, same run."""
    out = {}
    for d, ov in ((2, ["domain.cells=64"]), (3, ["domain.cells=24"])):
        sim = build(load_scene("default_cluster_2d.toml" if d == 2 else "cluster_3d.toml", ov + ["stop.max_steps=30"]))
        t0 = time.perf_counter()
        sim.run(progress=False)
        out[d] = sim.box.ncells * sim.step / (time.perf_counter() - t0)
    return out


def fit(rows):
    """Fitted models: space err = C (2 pi/N)^2 S(k) (S the rate's k-sensitivity), time err = A cdt^p."""
    from granhydro.advice import sensitivity

    models = {}
    for fam in ("shear", "heat"):
        sel = [r for r in rows if r["study"] == f"{fam}_cells" and r.get("convection", "default") in ("default", "central")]
        N = np.array([float(r["cells"]) for r in sel])
        e = np.array([r["error"] for r in sel])
        sc = load_scene(FAMILIES[fam])
        S = sensitivity(fam, sc.material.alpha, sc.material.phi, 2 * math.pi * sc.linear().l / sc.box_sigma()[0])
        slope = float(np.polyfit(np.log(N), np.log(e), 1)[0])
        C = float(np.exp(np.mean(np.log(e / ((2 * math.pi / N) ** 2 * S)))))
        models[fam] = {"C": C, "slope": slope}
    for scheme in ("ssprk3", "ssprk2", "euler"):
        sel = [r for r in rows if r["study"] == "haff_collision_dt" and r["time_scheme"] == scheme]
        c = np.array([float(r["collision_dt"]) for r in sel])
        e = np.array([r["error"] for r in sel])
        p, lnA = np.polyfit(np.log(c), np.log(e), 1)
        models["haff_" + scheme] = {"A_per_50s": float(np.exp(lnA)), "p": float(p)}
    for sw in ("1", "2"):
        sel = [r for r in rows if r["study"] == "haff_fipy" and r["sweeps"] == sw]
        if len(sel) >= 2:
            c = np.array([float(r["collision_dt"]) for r in sel])
            e = np.array([r["error"] for r in sel])
            p, lnA = np.polyfit(np.log(c), np.log(e), 1)
            models[f"haff_fipy_imex_sweeps{sw}"] = {"A_per_50s": float(np.exp(lnA)), "p": float(p)}
    return models


def plots(rows):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def panel(ax, study, group, xkey, label):
        sel = [r for r in rows if r["study"] == study]
        for g in sorted({r[group] for r in sel}):
            rs = [r for r in sel if r[group] == g]
            ax.loglog([r[xkey] for r in rs], [r["error"] for r in rs], "o-", ms=3, label=f"{label} {g}")

    fig, axs = plt.subplots(1, 4, figsize=(14.5, 3.4))
    panel(axs[0], "shear_cells", "study", "wall_s", "shear, N =")
    panel(axs[0], "heat_cells", "convection", "wall_s", "heat,")
    axs[0].set(xlabel="wall time (s, shared 2 cores)", ylabel="relative rate error", title="cells per wavelength 8..64")
    panel(axs[1], "shear_fourier", "time_scheme", "wall_s", "shear fourier,")
    panel(axs[1], "heat_collision_dt", "time_scheme", "wall_s", "heat collision_dt,")
    axs[1].set(xlabel="wall time (s)", title="time step (32 cells)")
    panel(axs[2], "haff_collision_dt", "time_scheme", "steps", "Haff,")
    panel(axs[2], "haff_fipy", "sweeps", "steps", "Haff fipy_imex, sweeps")
    axs[2].set(xlabel="steps (to s = 50)", ylabel="|T/T_Haff - 1|", title="Haff's law, collision_dt 0.1..1.6")
    # error vs cost, explicit vs implicit, shear mode on the same 32 cells
    ax = axs[3]
    ex = [r for r in rows if r["study"] == "shear_fourier" and r["time_scheme"] == "ssprk3"]
    ax.loglog([r["wall_s"] for r in ex], [max(abs(r["value"] / ex[0]["value"] - 1), 1e-12) for r in ex], "ks-", ms=3,
              label="ssprk3, fourier 0.125..1 (vs its finest)")
    for study, key, mk in (("shear_fipy_sweeps", "sweeps", "o"), ("shear_fipy_tolerance", "tolerance", "^"),
                           ("shear_fipy_solver", "solver", "D"), ("shear_fipy_step", "cfl", "v")):
        rs = [r for r in rows if r["study"] == study]
        if rs:
            ax.loglog([r["wall_s"] for r in rs], [max(r["discrete_error"], 1e-12) for r in rs], mk + "-", ms=4,
                      label=f"fipy_imex {key} " + ",".join(str(r[key]) for r in rs))
    ax.set(xlabel="wall time (s)", ylabel="rate error vs ssprk3 (same grid)", title="shear, 32 cells: time+solver error")
    ax.axhline(1.1e-3, color="r", lw=0.7, ls="-.", label="grid error (both)")
    for ax in axs:
        ax.axhline(1e-2, color="0.6", lw=0.7, ls="--")
        ax.axhline(1e-3, color="0.6", lw=0.7, ls=":")
        ax.legend(fontsize=6)
        ax.grid(alpha=0.3, which="both", lw=0.3)
    fig.tight_layout()
    fig.savefig(FIG / "accuracy_hydro.png", dpi=90)
    plt.close(fig)


def recommend(rows, targets=(1e-2, 1e-3)):
    out = []
    for fam in ("shear", "heat", "haff"):
        for tgt in targets:
            ok = [r for r in rows if r["family"] == fam and r["error"] <= tgt]
            best = min(ok, key=lambda r: r["wall_s"]) if ok else None
            out.append((fam, tgt, best))
    return out


def main():
    FIG.mkdir(parents=True, exist_ok=True)
    rows = run_studies()
    speed = speed_probe()
    models = fit(rows)
    cols = {k: [r[k] for r in rows] for k in rows[0]}
    sc = load_scene(FAMILIES["shear"])
    meta = run_metadata(sc.material.alpha, sc.material.phi, sc.material.closure_obj,
                        machine="shared 2-core machine, other jobs running: absolute times indicative, ratios within this run",
                        error="relative error vs linear theory (rates) or Haff's law (T at s = 50)",
                        cell_steps_per_s_2d=f"{speed[2]:.4g}", cell_steps_per_s_3d=f"{speed[3]:.4g}",
                        **{f"fit_{k}_{kk}": f"{vv:.4g}" for k, v in models.items() for kk, vv in v.items()})
    write_csv(FIG / "accuracy_hydro.csv", cols, meta=meta)
    plots(rows)
    print("\nfitted models (copy into granhydro/advice.py):")
    for k, v in models.items():
        print(f"  {k}: {v}")
    print(f"  cell-steps/s: 2D {speed[2]:.4g}, 3D {speed[3]:.4g}")
    print("\ncheapest measured setting per target:")
    for fam, tgt, best in recommend(rows):
        print(f"  {fam:6s} {tgt:g}: " + (f"{best['settings']}  (err {best['error']:.2e}, {best['wall_s']:.3f} s)" if best else "none measured"))
    _ = read_csv


if __name__ == "__main__":
    main()
