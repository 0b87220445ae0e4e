"""``granhydro compare`` of a 2D cluster scene: the checks, both runs, the analysis (docs/clusters.md).

Order: :func:`check` refuses a scene the comparison cannot serve (before anything is written);
:func:`run_cluster_compare` runs the hydro twins and the DSMC replicas (:mod:`.runs`), measures
(:mod:`.observables`, :mod:`.fits`) and writes the report (:mod:`.report`).

Measured, per code (the DSMC replicas; the hydro twins started from their initial particles):

* the amplitude growth rate of the lowest-``|k|`` shear (vortex) mode, from ``E_perp1``: ``ln <E>(s)``
  fitted with ``2 lambda s`` (replica mean) over the linear window ``s_from <= s <= s_lin``
  (``s_lin``: where the rms velocity of the lowest shear modes, ``u1 = sqrt(8 E_perp1 / N_cells)`` in
  v0_H, first reaches ``u_linear`` in either code's replica mean), jackknife errors over replicas,
  against :mod:`granhydro.stability` at ``k1``;
* the heat (density) mode's rate from its response to the initial amplitude, ``H1x``
  (:func:`~granhydro.compare_cluster.fits.fit_mean_response`: ``ln sum_r H1x_r`` fitted with
  ``lambda s`` over ``heat_s_from <= s <= s_lin_heat``, ``u1`` reaching ``heat_u_linear``), free of
  the part the DSMC's thermal noise feeds into the mode energy ``H1``; the energy fit of ``H1`` over
  the shear window is kept as ``density_energy`` (it reads about 15 % high: docs/clusters.md);
* the doubling time ``s_2``: the first time the coarse-grained max phi reaches ``doubling * phi``,
  per replica, mean and standard error, and the paired difference DSMC - hydro.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..scene import InitialKind, Scene

__all__ = ["ClusterCompareSettings", "ClusterCompareInputError", "is_cluster_scene", "check", "run_cluster_compare", "analyse",
           "MIN_REPLICAS", "MIN_PARTICLES_PER_CELL"]

#: Fewest replicas: the standard errors are over replicas (jackknife needs 3).
MIN_REPLICAS = 3
#: The hydro twins stop when a cell's phi passes this many times the doubling level.
TWIN_STOP = 1.5
#: Fewest DSMC particles per output cell: the hydro twins start from the cell sums (no empty cell, T > 0).
MIN_PARTICLES_PER_CELL = 20


class ClusterCompareInputError(ValueError):
    """A scene or setting the cluster compare refuses (one line: parameter, value, valid range)."""


@dataclass(frozen=True)
class ClusterCompareSettings:
    """How the cluster compare measures (units in brackets)."""

    coarse_block: int = 4  #: output cells per coarse cell and axis for max phi [-]
    #: start of the fit window [1/nu_H]; None: ``1/lambda_perp(k1)``, one e-fold of the shear mode, past the
    #: transients (the DSMC's particle noise feeds the growing modes at first, docs/clusters.md)
    s_from: float | None = None
    u_linear: float = 0.1  #: end of the linear window: rms velocity of the lowest shear modes [v0_H]
    doubling: float = 2.0  #: the doubling threshold of max phi_coarse, in units of the mean phi [-]
    #: start of the heat-mode response window [1/nu_H] (the response has no noise-fed transient; past the DSMC's
    #: kinetic relaxation of a few collisions)
    heat_s_from: float = 10.0
    #: end of the heat-mode window: rms velocity of the lowest shear modes [v0_H]; the vortices start to mix the
    #: density mode before they saturate (the twins' heat response is 3-14 % below linear theory by u1 = 0.1)
    heat_u_linear: float = 0.05


def is_cluster_scene(scene: Scene) -> bool:
    """A 2D periodic scene that starts from the HCS or from noise: what ``compare`` treats as a cluster scene."""
    return (scene.domain.dimension == 2 and scene.walls is None
            and scene.initial.kind in (InitialKind.HCS, InitialKind.NOISE))


def check(scene: Scene, settings: ClusterCompareSettings) -> None:
    """Refuse what the comparison cannot serve, naming the parameter, its value and the valid range."""
    d = scene.domain.dimension
    if d != 2:
        raise ClusterCompareInputError(f"domain.dimension = {d}: the cluster compare needs a 2D box; "
                                       "valid: domain.dimension = 2 (1D/3D: compare without --clusters)")
    if scene.initial.kind not in (InitialKind.HCS, InitialKind.NOISE, InitialKind.LONGITUDINAL):
        raise ClusterCompareInputError(f"initial.kind = {scene.initial.kind.value!r}: the cluster compare starts "
                                       "from the HCS (plus noise or a seeded heat mode); valid: hcs, noise, "
                                       "longitudinal (with --clusters)")
    R = int(scene.dsmc.replicas)
    if R < MIN_REPLICAS:
        raise ClusterCompareInputError(f"dsmc.replicas = {R}: the cluster compare needs at least {MIN_REPLICAS} "
                                       f"replicas for its standard errors; valid: --replicas >= {MIN_REPLICAS}")
    shape = scene.domain.shape()
    ncells = int(np.prod(shape))
    N = int(scene.dsmc.particles)
    if N < MIN_PARTICLES_PER_CELL * ncells:
        raise ClusterCompareInputError(
            f"dsmc.particles = {N} gives {N / ncells:.3g} particles per output cell ({ncells} cells); the hydro twins "
            f"start from the cell sums and need >= {MIN_PARTICLES_PER_CELL}; valid: --particles >= "
            f"{MIN_PARTICLES_PER_CELL * ncells}, or fewer domain.cells")
    b = int(settings.coarse_block)
    if b < 1 or any(n % b for n in shape):
        raise ClusterCompareInputError(f"--coarse-block = {b} must divide the cells per side {list(shape)}; "
                                       f"valid: a common divisor >= 1")
    lin = scene.linear()
    L = max(scene.box_sigma())
    lam = float(lin.shear(2.0 * math.pi / L * lin.l))
    if lam <= 0:
        raise ClusterCompareInputError(f"domain.length: the box side {L:.4g} sigma is below the shear-mode critical "
                                       f"length L_perp = {lin.L_perp_sigma:.4g} sigma (no growing mode); valid: a side "
                                       f"> L_perp (a few critical lengths, e.g. length = 2, length_unit = \"L_par\")")
    if scene.output.snapshot_interval <= 0:
        raise ClusterCompareInputError("output.snapshot_interval = 0: the cluster compare samples the fields at "
                                       "every snapshot; valid: output.snapshot_interval > 0 (e.g. 2, in 1/nu_H)")


def collision_cell_bias(scene: Scene) -> dict:
    """The DSMC's collision-cell size in mean free paths (at the mean density) and the viscosity bias expected
    there (:func:`dsmc.cellsize.viscosity_bias`, the measured table of docs/accuracy.md)."""
    from dsmc.cellsize import resolve_subcells, viscosity_bias

    from ..closures import n_from_phi
    from ..hcs import mean_free_path_l

    m = scene.material
    sub = resolve_subcells(scene, warn=False)
    dx = max(L / n for L, n in zip(scene.box_sigma(), scene.domain.shape())) / sub
    r = dx / mean_free_path_l(float(n_from_phi(m.phi)), m.closure_obj)
    return {"subcells": sub, "cell_over_l": r, "viscosity_bias": viscosity_bias(r)}


def _u1(E_perp1: np.ndarray, ncells: int) -> np.ndarray:
    """rms velocity (v0_H) of the field made of the lowest shear modes (4 modes of ``E_perp1`` each)."""
    return np.sqrt(8.0 * np.asarray(E_perp1) / ncells)


def run_cluster_compare(scene: Scene, out: Path, settings: ClusterCompareSettings = ClusterCompareSettings(),
                        progress: bool = False) -> dict:
    """Run and compare (docs/clusters.md); write OUT/compare_clusters*.csv, the PNGs; return the results."""
    from dataclasses import replace

    from .report import write_report
    from .runs import run_dsmc_replicas, run_hydro_twins

    check(scene, settings)
    out = Path(out)
    R = int(scene.dsmc.replicas)
    coarse = scene.domain.shape()[0] // int(settings.coarse_block)
    # the twins stop once a cell passes 1.5 x the doubling level (after the coarse doubling, which they measure):
    # the collapse beyond costs most of the hydro's steps and is not measured
    phi_stop = min(scene.stop.max_phi, TWIN_STOP * settings.doubling * float(scene.material.phi))
    twins = replace(scene, stop=replace(scene.stop, max_phi=phi_stop))
    hrows, hsums, hsnaps = run_hydro_twins(twins, out / "hydro", R, coarse, progress=progress)
    drows, dsum, dsnaps = run_dsmc_replicas(scene, out / "dsmc", coarse, progress=progress)
    res = analyse(scene, settings, hrows, drows)
    res.update(hydro_summaries=hsums, dsmc_summary=dsum, hydro_snapshots=hsnaps, dsmc_snapshots=dsnaps,
               dsmc_scheme=dsum["scheme"], dsmc_kernel=dsum["kernel"], dsmc_subcells_used=dsum.get("subcells_used"))
    write_report(out, res)
    return res


def analyse(scene: Scene, settings: ClusterCompareSettings, hrows, drows) -> dict:
    """The comparison from the observables of each hydro twin (``hrows``) and DSMC replica (``drows``): per
    replica a list of :func:`~granhydro.compare_cluster.observables.observe` rows (also what
    ``compare_clusters_series.csv`` holds, :func:`~granhydro.compare_cluster.report.read_series`)."""
    from dataclasses import replace

    from .fits import common_grid, doubling_times, estimate, fit_mean_growth, fit_mean_response, paired_jackknife
    from .observables import linear_rates, lowest_modes
    from .runs import replica_series

    R = len(drows)
    shape = scene.domain.shape()
    lin = scene.linear()
    k1 = lowest_modes(np.zeros(shape), np.zeros((2,) + tuple(shape)), tuple(scene.box_sigma()))["k1"]
    theory = linear_rates(lin, k1)
    theory["density_energy"] = theory["density"]
    cell = collision_cell_bias(scene)
    # the shear rate with the DSMC's expected viscosity at its collision-cell size: lambda(k) = zeta*/2 - eta* k^2
    theory["shear_cell"] = theory["shear"] - cell["viscosity_bias"] * (float(lin.shear(0.0)) - theory["shear"])
    if settings.s_from is None:
        settings = replace(settings, s_from=1.0 / theory["shear"])
    ncells = int(np.prod(shape))
    phi = float(scene.material.phi)

    # common sample times: the DSMC's (one time grid for all replicas) up to the shortest replica; twins interpolated
    n_d = min(len(r) for r in drows)
    s_d = np.array([r["scaled_time"] for r in drows[0][:n_d]])
    series = {}
    keys = ["E_perp1", "H1", "S1", "max_phi_coarse"]
    has_response = all("H1x" in row for rr in list(drows) + list(hrows) for row in rr)
    if has_response:
        keys.append("H1x")
    for key in keys:
        series[("dsmc", key)] = np.array([[row[key] for row in rr[:n_d]] for rr in drows], dtype=float)
        series[("hydro", key)] = common_grid(replica_series(hrows, key), s_d, log=(key != "H1x"))
    u1 = {code: _u1(np.nanmean(series[(code, "E_perp1")], axis=0), ncells) for code in ("hydro", "dsmc")}

    def first_over(u):
        over = np.nonzero((u1["hydro"] >= u) | (u1["dsmc"] >= u))[0]
        return (float(s_d[over[0]]) if over.size else float(s_d[-1])), bool(over.size)

    s_lin, reached = first_over(settings.u_linear)
    s_lin_heat, _ = first_over(settings.heat_u_linear)
    notes = []
    if not reached:
        notes.append(f"the lowest shear modes stayed below u1 = {settings.u_linear} (v0_H) up to s = {s_d[-1]:.4g}: "
                     "the whole run is the fit window")
    fits = {}
    windows = {"shear": (settings.s_from, s_lin), "density_energy": (settings.s_from, s_lin),
               "density": (settings.heat_s_from, s_lin_heat)}
    for mode, key, fit in (("shear", "E_perp1", fit_mean_growth), ("density_energy", "H1", fit_mean_growth),
                           ("density", "H1x", fit_mean_response)):
        for code in ("hydro", "dsmc"):
            if (code, key) not in series:
                fits[(mode, code)] = None
                continue
            try:
                fits[(mode, code)] = fit(s_d, series[(code, key)], *windows[mode])
            except ValueError as exc:
                fits[(mode, code)] = None
                notes.append(f"{code} {mode} rate: {exc}")
    if not has_response:
        notes.append("the series have no H1x (written before the heat-mode response existed): the heat rate is the "
                     "energy fit only; granhydro.compare_cluster.runs.reobserve measures H1x from the stored fields")
    # doubling: each replica on its own samples (they may stop at different times)
    rows_of = {"hydro": hrows, "dsmc": drows}
    doubling = {code: doubling_times(replica_series(rows_of[code], "max_phi_coarse"), phi, settings.doubling)
                for code in ("hydro", "dsmc")}
    for code in ("hydro", "dsmc"):
        miss = R - doubling[code].count
        if miss:
            notes.append(f"{code}: {miss} of {R} replicas did not reach max phi_coarse = {settings.doubling * phi:.4g} "
                         f"by the end of the run (raise stop.scaled_time)")
    paired = {}
    for mode in ("shear", "density", "density_energy"):
        a, c = fits[(mode, "dsmc")], fits[(mode, "hydro")]
        paired[mode] = paired_jackknife(a, c) if a is not None and c is not None else (math.nan, math.nan)
    paired["doubling"] = estimate(np.array(doubling["dsmc"].values) - np.array(doubling["hydro"].values))
    return {"scene": scene, "settings": settings, "k1": k1, "k1_l": k1 * lin.l, "theory": theory, "fits": fits,
            "doubling": doubling, "paired": paired, "s_lin": s_lin, "s_lin_heat": s_lin_heat, "windows": windows,
            "s": s_d, "series": series,
            "coarse": shape[0] // int(settings.coarse_block), "hydro_rows": hrows, "dsmc_rows": drows, "notes": notes,
            "replicas": R, "particles": int(scene.dsmc.particles), "lin": lin, "cell": cell}
