"""Cluster statistics of a hydrodynamic run: structure factor, cluster and vortex sizes, linear theory.

Definitions (periodic box of sides ``L_a`` with ``N`` cells, density contrast ``rho = n/<n> - 1``):

* structure factor ``S(k) = < |rho_k|^2 > / N`` averaged over the shell ``|k| in [(m - 1/2) dk,
  (m + 1/2) dk)``, ``dk = 2 pi / max L_a``, ``m = 1, 2, ...``; ``rho_k = sum_x rho(x) exp(-i k.x)``
  (so a white noise of variance ``v`` has ``S = v``).  ``S(k, t)`` is the usual small-angle
  scattering measure of the clusters;
* cluster size ``L(t) = 2 pi sum_k S / sum_k k S`` (the inverse first moment of the shell-averaged
  ``S``, over ``k > 0``) - the standard scaling length of coarsening;
* vortex size ``L_vortex = 2 pi sum E_perp / sum k E_perp`` with ``E_perp(k)`` the shell energy of
  the solenoidal (transverse) part of the velocity ``u = U / v0_H`` - the vortex pattern; ``E_par``
  is the compressive part;
* ``rho_rms`` and the mean enstrophy ``<|curl u|^2>`` (``u`` in v0_H, lengths in l, i.e. ``nu_H^2``).

Linear theory (:mod:`granhydro.stability`, docs/theory.md): a density fluctuation at wave number
``k`` grows as ``exp(lambda_h(k) s)`` with ``lambda_h`` the largest real part of the longitudinal
eigenvalues (the heat mode), so ``S(k, s) ~ exp(2 lambda_h(k) s)`` while it is small.
:func:`compare_with_linear` fits the measured ``d ln S / ds`` per shell in a window and reports it
against ``2 lambda_h``; :func:`onset` gives the time at which clusters form (``rho_rms`` reaching
``threshold``, default 0.1) and the time linear theory predicts by extrapolating the measured shells
of an early time with their ``2 lambda_h``.  With velocity-only noise the density is first driven
by the compressive part of the noise and then, beyond linear order, by the vortices (the density
then grows faster than the linear heat mode): the comparison says how far the run is from linear.

Everything here only reads fields (a :class:`granhydro.output.Snapshot`, or a
:class:`~granhydro.solver.Simulation`): it is a writer-side tool.  The same functions serve both
paths: the in-run writer :class:`granhydro.analysis.cluster_writer.ClusterStatsWriter`
(``output.structure_factor``) calls :func:`record` on the simulation, ``python -m granhydro.analysis
OUTDIR`` (:func:`analyse_run`) calls it on the VTK snapshots; both write their records with
:func:`write_tables`, compare them with linear theory with :func:`linear_summary` and plot them with
:func:`plot_clusters`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["wavenumbers", "structure_factor", "cluster_size", "velocity_spectra", "cluster_columns", "ClusterRecord",
           "record", "growth_rates", "linear_density_rate", "compare_with_linear", "onset", "analyse_run",
           "cluster_tables", "write_tables", "read_tables", "linear_window", "linear_summary", "write_linear_summary",
           "plot_clusters", "table_meta", "finish_tables", "summary_text", "TABLE_FILES", "ONSET_RHO_RMS", "LINEAR_RHO_RMS"]

#: rho_rms at which the clusters are said to have formed (onset time).
ONSET_RHO_RMS = 0.1
#: rho_rms below which the density is taken as linear (the early-growth window of :func:`linear_window`).
LINEAR_RHO_RMS = 0.01
#: The files of one set of cluster records (``suffix`` inserted before the extension):
#: per record, per shell, the comparison with linear theory, the plot.
TABLE_FILES = ("clusters.csv", "structure_factor.csv", "clusters_linear.csv", "clusters.png")


def wavenumbers(shape, lengths):
    """Per axis the FFT wave numbers ``2 pi m / L`` (1/sigma), and the shell index of every mode."""
    ks = [2.0 * math.pi * np.fft.fftfreq(N, d=L / N) for N, L in zip(shape, lengths)]
    K = np.meshgrid(*ks, indexing="ij")
    kmag = np.sqrt(sum(k * k for k in K))
    dk = 2.0 * math.pi / max(lengths)
    shell = np.rint(kmag / dk).astype(int)
    return K, kmag, shell, dk


def _shell_mean(values, shell, nshell):
    s = np.bincount(shell.ravel(), weights=values.ravel(), minlength=nshell + 1)[: nshell + 1]
    c = np.bincount(shell.ravel(), minlength=nshell + 1)[: nshell + 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        return s / c, c


def _nshell(shape, lengths, dk):
    """Shells fully inside the grid's Nyquist sphere."""
    return max(1, int(min(math.pi * N / L for N, L in zip(shape, lengths)) / dk))


def structure_factor(rho, lengths):
    """``(k, S, count)`` for shells m = 1..: k in 1/sigma, S as in the module docstring."""
    rho = np.asarray(rho, dtype=float)
    shape = rho.shape
    _, _, shell, dk = wavenumbers(shape, lengths)
    rk = np.fft.fftn(rho - rho.mean())
    P = (rk * np.conj(rk)).real / rho.size
    ns = _nshell(shape, lengths, dk)
    S, c = _shell_mean(P, shell, ns)
    m = np.arange(ns + 1)
    return m[1:] * dk, S[1:], c[1:]


def cluster_size(k, S):
    """``2 pi sum S / sum k S`` (sigma): the cluster size from the first moment of S."""
    k, S = np.asarray(k), np.asarray(S)
    ok = np.isfinite(S)
    den = float(np.sum(k[ok] * S[ok]))
    return 2.0 * math.pi * float(np.sum(S[ok])) / den if den > 0 else float("nan")


def velocity_spectra(u, lengths):
    """``(k, E_perp, E_par)``: shell sums of the solenoidal and compressive velocity energy (1/2 |u_k|^2 / N).

    ``u``: array ``(d, *shape)`` of the velocity components along the resolved axes.
    """
    u = np.asarray(u, dtype=float)
    d = u.shape[0]
    shape = u.shape[1:]
    K, kmag, shell, dk = wavenumbers(shape, lengths)
    uk = np.array([np.fft.fftn(u[a]) for a in range(d)])
    with np.errstate(invalid="ignore", divide="ignore"):
        khat = [np.where(kmag > 0, K[a] / kmag, 0.0) for a in range(d)]
    par = sum(khat[a] * uk[a] for a in range(d))
    E_tot = 0.5 * sum((uk[a] * np.conj(uk[a])).real for a in range(d)) / kmag.size
    E_par = 0.5 * (par * np.conj(par)).real / kmag.size
    E_perp = E_tot - E_par
    ns = _nshell(shape, lengths, dk)
    ep = np.bincount(shell.ravel(), weights=E_perp.ravel(), minlength=ns + 1)[1: ns + 1]
    el = np.bincount(shell.ravel(), weights=E_par.ravel(), minlength=ns + 1)[1: ns + 1]
    return np.arange(1, ns + 1) * dk, ep, el


def _vorticity_sq(u, lengths):
    """``<|curl u|^2>`` by spectral derivatives (u along the resolved axes; a 2D box: only w_z)."""
    d = u.shape[0]
    if d < 2:
        return 0.0
    K, _, _, _ = wavenumbers(u.shape[1:], lengths)
    uk = [np.fft.fftn(u[a]) for a in range(d)]

    def dd(b, a):  # d_b u_a
        return np.fft.ifftn(1j * K[b] * uk[a]).real

    w2 = (dd(0, 1) - dd(1, 0)) ** 2
    if d == 3:
        w2 = w2 + (dd(1, 2) - dd(2, 1)) ** 2 + (dd(2, 0) - dd(0, 2)) ** 2
    return float(np.mean(w2))


def _fields_of(source, l_sigma=None):
    """(rho grid, u grid (d, ...), lengths in sigma, scaled time, l in sigma or None, step) of a Simulation or Snapshot."""
    if hasattr(source, "box"):  # a Simulation
        sim = source
        f = sim.fields()
        g = sim.box.to_grid
        d = sim.box.dimension
        rho = g(f["rho"])
        u = np.array([g(f["u"][a]) for a in range(d)])
        return rho, u, sim.box.lengths, sim.scaled_time, l_sigma or float(sim.scene.linear().l), int(sim.step)
    snap = source
    n = np.asarray(snap.cell_data["n"], dtype=float)
    d = snap.dimension
    rho = n / n.mean() - 1.0
    U = np.asarray(snap.cell_data["U"], dtype=float)
    T_H = float(snap.field_data.get("T_H", np.nan))
    v0 = math.sqrt(2.0 * T_H) if math.isfinite(T_H) else 1.0
    u = np.array([U[..., a] / v0 for a in range(d)])
    return rho, u, tuple(snap.lengths), float(snap.scaled_time), l_sigma, int(snap.step)


@dataclass
class ClusterRecord:
    """The cluster statistics of one instant (lengths in sigma; ``*_l`` in the HCS unit l)."""

    scaled_time: float
    k: np.ndarray
    S: np.ndarray
    E_perp: np.ndarray
    E_par: np.ndarray
    rho_rms: float
    L_cluster: float
    L_vortex: float
    enstrophy: float
    count: np.ndarray  # modes per shell
    step: int | None = None  # the time step of the state (None: unknown)

    def columns(self, l_sigma: float | None = None) -> dict:
        row = {"rho_rms": self.rho_rms, "L_cluster": self.L_cluster, "L_vortex": self.L_vortex,
               "S_max": float(np.nanmax(self.S)), "k_S_max": float(self.k[int(np.nanargmax(self.S))]),
               "enstrophy": self.enstrophy}
        if l_sigma:
            row["L_cluster_l"] = self.L_cluster / l_sigma
            row["L_vortex_l"] = self.L_vortex / l_sigma
        return row


def record(source, l_sigma: float | None = None) -> ClusterRecord:
    """The :class:`ClusterRecord` of a Simulation or a Snapshot (dimension >= 1; ``l_sigma``: l in sigma)."""
    rho, u, lengths, s, l_sigma, step = _fields_of(source, l_sigma)
    k, S, count = structure_factor(rho, lengths)
    kv, Ep, El = velocity_spectra(u, lengths)
    Lv = cluster_size(kv, Ep) if np.sum(Ep) > 0 else float("nan")
    scale = (l_sigma or 1.0) ** 2  # derivatives per l: enstrophy in nu_H^2
    return ClusterRecord(s, k, S, Ep, El, float(np.sqrt(np.mean(rho * rho))), cluster_size(k, S), Lv,
                         _vorticity_sq(u, lengths) * scale, count, step)


def cluster_columns(sim, l_sigma: float | None = None) -> dict:
    """Diagnostics-CSV columns of a simulation: rho_rms, L_cluster, L_vortex (sigma and l), S_max, k_S_max, enstrophy."""
    l_sigma = l_sigma or float(sim.scene.linear().l)
    return record(sim, l_sigma).columns(l_sigma)


# ---------------------------------------------------------------------------------------------
# linear theory
# ---------------------------------------------------------------------------------------------
def linear_density_rate(lin, k_sigma):
    """``lambda_h(k)``: largest real part of the longitudinal eigenvalues at k (1/sigma), units nu_H."""
    k = np.asarray(k_sigma, dtype=float) * lin.l
    return np.asarray(lin.longitudinal(k)).real.max(axis=-1)


def growth_rates(records, s_from: float, s_to: float):
    """Per shell the least-squares slope of ``ln S`` over ``s_from <= s <= s_to`` (units nu_H): ``(k, rate)``."""
    sel = [r for r in records if s_from <= r.scaled_time <= s_to]
    if len(sel) < 3:
        raise ValueError(f"growth_rates: {len(sel)} records in s = [{s_from}, {s_to}]; need at least 3")
    s = np.array([r.scaled_time for r in sel])
    lnS = np.log(np.array([r.S for r in sel]))
    A = np.vstack([s, np.ones_like(s)]).T
    coef, *_ = np.linalg.lstsq(A, lnS, rcond=None)
    return sel[0].k, coef[0]


def compare_with_linear(records, lin, s_from: float, s_to: float) -> dict:
    """Measured ``d ln S / ds`` per shell against ``2 lambda_h(k)``: columns k (1/sigma), k_l, measured, linear, rel_error."""
    k, rate = growth_rates(records, s_from, s_to)
    lin_rate = 2.0 * linear_density_rate(lin, k)
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = (rate - lin_rate) / np.abs(lin_rate)
    return {"k": k, "k_l": k * lin.l, "measured": rate, "linear": lin_rate, "rel_error": rel}


def _crossing(records, threshold: float) -> float:
    """The scaled time ``rho_rms`` first reaches ``threshold``, interpolated in ``ln rho_rms`` between the
    two records around it (nan if it never does)."""
    prev = None
    for r in records:
        if r.rho_rms >= threshold:
            if prev is None or not prev.rho_rms > 0:
                return float(r.scaled_time)
            a, b = math.log(prev.rho_rms), math.log(r.rho_rms)
            f = (math.log(threshold) - a) / (b - a) if b > a else 1.0
            return float(prev.scaled_time + f * (r.scaled_time - prev.scaled_time))
        prev = r
    return float("nan")


def onset(records, lin, threshold: float = ONSET_RHO_RMS, s_ref: float | None = None) -> dict:
    """Measured and linearly predicted time at which ``rho_rms`` reaches ``threshold``.

    Measured: between the two records around the crossing, interpolated in ``ln rho_rms``.

    Prediction: the shells at ``s_ref`` (default the first record) continued as ``S(k) exp(2 lambda_h(k) (s -
    s_ref))``, ``rho_rms^2 = sum_modes S / N`` (Parseval), until it reaches ``threshold^2``.
    """
    measured = _crossing(records, threshold)
    ref = records[0] if s_ref is None else min(records, key=lambda r: abs(r.scaled_time - s_ref))
    k = ref.k
    rate = 2.0 * linear_density_rate(lin, k)
    # Parseval: rho_rms^2 = (1/N) sum_modes |rho_k|^2 / N = (1/N) sum_shells count S (+ the modes outside the shells)
    r2_ref = ref.rho_rms ** 2
    w = ref.S * ref.count
    scale = r2_ref / float(np.nansum(w)) if np.nansum(w) > 0 else float("nan")
    predicted = float("nan")
    ds = np.linspace(0.0, 5000.0, 50001)
    ok = np.isfinite(w) & np.isfinite(rate)
    with np.errstate(over="ignore", invalid="ignore"):
        r2 = scale * np.sum(w[ok][None, :] * np.exp(np.outer(ds, rate[ok])), axis=1)
    hit = np.nonzero(r2 >= threshold ** 2)[0]
    if hit.size:
        predicted = ref.scaled_time + float(ds[hit[0]])
    return {"threshold": threshold, "measured": measured, "predicted": predicted, "s_ref": ref.scaled_time}


# ---------------------------------------------------------------------------------------------
# the early growth and the onset against linear theory, automatically
# ---------------------------------------------------------------------------------------------
def linear_window(records, rho_linear: float = LINEAR_RHO_RMS, min_records: int = 3, threshold: float = ONSET_RHO_RMS):
    """The early-growth window ``(s_from, s_to)`` of a run's records, or ``None`` when it has too few records.

    ``s_to``: the last record with ``rho_rms <= rho_linear`` before ``rho_rms`` first reaches the
    onset ``threshold`` (the density is still linear; an acoustic transient of velocity noise that
    passes ``rho_linear`` and decays again is skipped); ``s_from``: halfway from the first record with
    a density contrast (``rho_rms > 1e-12``) to ``s_to`` (the first half is the transient in which the initial
    condition's damped modes decay), so the window is the later half of the linear regime.  At least
    ``min_records`` records must lie in it.
    """
    recs = [r for r in records if np.isfinite(r.rho_rms)]
    live = [r for r in recs if r.rho_rms > 1e-12 and np.all(np.asarray(r.S)[:1] > 0)]  # not the round-off of a uniform n
    if not live:
        return None
    s0 = live[0].scaled_time
    s_to = None
    for r in recs:
        if r.rho_rms >= threshold:
            break
        if r.rho_rms <= rho_linear:
            s_to = r.scaled_time
    if s_to is None or s_to <= s0:
        return None
    s_from = s0 + 0.5 * (s_to - s0)
    inside = [r for r in live if s_from <= r.scaled_time <= s_to]
    if len(inside) < min_records:
        return None
    return inside[0].scaled_time, inside[-1].scaled_time


def linear_summary(records, lin, threshold: float = ONSET_RHO_RMS, rho_linear: float = LINEAR_RHO_RMS,
                   window=None) -> dict:
    """The run against linear theory (:mod:`granhydro.stability`), from :func:`compare_with_linear` and :func:`onset`.

    ``window``: ``(s_from, s_to)`` of the growth fit (default :func:`linear_window`).  Returns a flat
    dict: ``s_from, s_to`` (nan: no window, ``note`` says why), per shell ``k, k_l, measured, linear,
    rel_error`` (arrays: fitted ``d ln S/ds`` and ``2 lambda_h``), the lowest shell's
    ``lowest_k_l, lowest_measured, lowest_linear, lowest_rel_error``, and the onset
    ``onset_threshold, onset_measured, onset_predicted`` (predicted from the shells at ``s_from``
    continued with ``2 lambda_h``; nan where the run did not get there).
    """
    out = {"s_from": float("nan"), "s_to": float("nan"), "rho_linear": rho_linear, "onset_threshold": threshold,
           "onset_measured": float("nan"), "onset_predicted": float("nan"), "lowest_k_l": float("nan"),
           "lowest_measured": float("nan"), "lowest_linear": float("nan"), "lowest_rel_error": float("nan"), "note": ""}
    records = [r for r in records if np.isfinite(r.scaled_time)]
    if window is None:
        window = linear_window(records, rho_linear, threshold=threshold)
    if window is None:
        out["note"] = (f"fewer than 3 records with 0 < rho_rms <= {rho_linear:g} (the linear regime): "
                       "no growth fit (lower output.structure_factor_interval)")
        out["onset_measured"] = _crossing(records, threshold)
        return out
    s_from, s_to = window
    cmp = compare_with_linear(records, lin, s_from, s_to)
    on = onset(records, lin, threshold, s_ref=s_from)
    out.update(s_from=float(s_from), s_to=float(s_to), onset_measured=on["measured"], onset_predicted=on["predicted"],
               lowest_k_l=float(cmp["k_l"][0]), lowest_measured=float(cmp["measured"][0]),
               lowest_linear=float(cmp["linear"][0]), lowest_rel_error=float(cmp["rel_error"][0]))
    out.update({key: [float(x) for x in cmp[key]] for key in ("k", "k_l", "measured", "linear", "rel_error")})
    return out


#: Above this relative gap the printed growth comes with :data:`_MIXED_NOTE` (a fit window in which S(k)
#: is not yet the heat mode's alone; measured cases in docs/clusters.md).
MIXED_REL_ERROR = 0.2
_MIXED_NOTE = ("; S(k) here still mixes the heat mode with the damped sound modes (a velocity-noise start "
               "excites them, and at the lowest k they decay slowly), so this is not a test of the heat-mode rate: "
               "see docs/clusters.md")


def summary_text(summary: dict) -> list[str]:
    """One or two lines for a run's end-of-run summary."""
    s = summary
    lines = []
    if math.isfinite(s["s_from"]):
        lines.append(f"S(k, s) of the lowest shell (k l = {s['lowest_k_l']:.3g}) grows at {s['lowest_measured']:.4g} nu_H "
                     f"over s = {s['s_from']:.4g}..{s['s_to']:.4g}; linear theory 2 lambda_h = {s['lowest_linear']:.4g} "
                     f"({100 * s['lowest_rel_error']:+.2f} %)" + (_MIXED_NOTE if abs(s["lowest_rel_error"]) > MIXED_REL_ERROR else ""))
    else:
        lines.append(f"S(k, s): {s['note']}")
    if math.isfinite(s["onset_measured"]):
        formed = f"clusters formed (rho_rms >= {s['onset_threshold']:g}) at s = {s['onset_measured']:.4g}"
    else:
        formed = f"no clusters in this run (rho_rms stayed below {s['onset_threshold']:g})"
    if math.isfinite(s["onset_predicted"]):
        lines.append(f"{formed}; linear theory from s = {s['s_from']:.4g}: {s['onset_predicted']:.4g}")
    else:
        lines.append(f"{formed}; no linear-theory onset (it needs the S(k, s) fit above)")
    return lines


# ---------------------------------------------------------------------------------------------
# the files (shared by the in-run writer and the post-processing)
# ---------------------------------------------------------------------------------------------
def _name(base: str, suffix: str) -> str:
    stem, dot, ext = base.rpartition(".")
    return f"{stem}{suffix}.{ext}"


def table_meta(meta: dict, lin) -> dict:
    """The header of the cluster files: the run's metadata plus the definitions and l."""
    out = dict(meta)
    out.update({"lengths": "sigma (k in 1/sigma; *_l columns and k_l in the HCS unit l = v0/nu_H)", "l_sigma": float(lin.l),
                "S": "<|rho_k|^2>/N over shells |k| ~ m 2pi/L_max, rho = n/<n> - 1",
                "E_perp": "shell sum of 1/2 |u_k|^2/N of the solenoidal velocity, u = U/v0_H (E_par: compressive)",
                "L_cluster": "2 pi sum S / sum k S", "L_vortex": "2 pi sum E_perp / sum k E_perp",
                "enstrophy": "<|curl u|^2>, lengths in l (nu_H^2)",
                "S_linear_rate": "2 lambda_h(k), granhydro.stability.LinearHCS (units nu_H)"})
    return out


def cluster_tables(records, lin) -> tuple[dict, dict]:
    """``(clusters, structure_factor)`` columns: one row per record, and one row per record and shell."""
    rows = [dict(step=-1 if r.step is None else r.step, scaled_time=r.scaled_time, **r.columns(lin.l)) for r in records]
    clusters = {key: [row[key] for row in rows] for key in rows[0]} if rows else {}
    sk = {key: [] for key in ("step", "scaled_time", "k", "k_l", "count", "S", "S_linear_rate", "E_perp", "E_par")}
    for r in records:
        lr = 2.0 * linear_density_rate(lin, r.k)
        m = r.k.size
        sk["step"] += [-1 if r.step is None else r.step] * m
        sk["scaled_time"] += [r.scaled_time] * m
        sk["k"] += list(r.k)
        sk["k_l"] += list(r.k * lin.l)
        sk["count"] += [int(c) for c in r.count]
        sk["S"] += list(r.S)
        sk["S_linear_rate"] += list(lr)
        sk["E_perp"] += list(r.E_perp)
        sk["E_par"] += list(r.E_par)
    return clusters, sk


def write_tables(dest, records, lin, meta: dict, suffix: str = "") -> None:
    """``dest/clusters<suffix>.csv`` and ``dest/structure_factor<suffix>.csv`` (atomic) from ``records``."""
    from ..output.table import write_csv

    dest = Path(dest)
    clusters, sk = cluster_tables(records, lin)
    head = table_meta(meta, lin)
    write_csv(dest / _name("clusters.csv", suffix), clusters, head)
    write_csv(dest / _name("structure_factor.csv", suffix), sk, head)


def read_tables(dest, suffix: str = "") -> list[ClusterRecord]:
    """The records :func:`write_tables` wrote (exact: floats round-trip), in time order."""
    from ..output.table import read_csv

    dest = Path(dest)
    cl, _ = read_csv(dest / _name("clusters.csv", suffix))
    sk, _ = read_csv(dest / _name("structure_factor.csv", suffix))
    if "scaled_time" not in cl or not len(np.atleast_1d(cl["scaled_time"])):
        return []
    out = []
    st = np.asarray(sk["step"]).astype(int)
    for i, s in enumerate(np.atleast_1d(cl["scaled_time"])):
        step = int(cl["step"][i])
        sel = (st == step) & (np.asarray(sk["scaled_time"]) == s)
        out.append(ClusterRecord(float(s), sk["k"][sel], sk["S"][sel], sk["E_perp"][sel], sk["E_par"][sel],
                                 float(cl["rho_rms"][i]), float(cl["L_cluster"][i]), float(cl["L_vortex"][i]),
                                 float(cl["enstrophy"][i]), sk["count"][sel].astype(int), None if step < 0 else step))
    return out


def write_linear_summary(path, summary: dict, meta: dict) -> None:
    """``clusters_linear.csv``: per shell the fitted ``d ln S/ds`` and ``2 lambda_h``; the window and the onset in the header."""
    from ..output.table import write_csv

    head = dict(meta)
    for key in ("s_from", "s_to", "rho_linear", "onset_threshold", "onset_measured", "onset_predicted", "lowest_k_l",
                "lowest_measured", "lowest_linear", "lowest_rel_error", "note"):
        head[key] = summary[key]
    head["measured"] = "least-squares d ln S / ds over s_from..s_to (units nu_H)"
    head["onset"] = "scaled time at which rho_rms reaches onset_threshold; predicted: the shells at s_from continued with 2 lambda_h"
    cols = {key: summary.get(key, []) for key in ("k", "k_l", "measured", "linear", "rel_error")}
    write_csv(path, cols, head)


def finish_tables(dest, records, lin, meta: dict, suffix: str = "", plot: bool = True) -> dict:
    """The end of a set of records: ``clusters_linear<suffix>.csv`` and ``clusters<suffix>.png``; the summary."""
    dest = Path(dest)
    summary = linear_summary(records, lin)
    write_linear_summary(dest / _name("clusters_linear.csv", suffix), summary, table_meta(meta, lin))
    if plot and records:
        plot_clusters(dest / _name("clusters.png", suffix), records, lin, summary)
    return summary


# ---------------------------------------------------------------------------------------------
# post-processing of a run directory
# ---------------------------------------------------------------------------------------------
def _read_vtr(path, names=("n", "U")):
    """A :class:`granhydro.output.Snapshot` of a VTK snapshot with the cell fields ``names`` (scalars or 3-vectors)."""
    import pyvista as pv

    from ..output import Snapshot

    g = pv.read(str(path))
    fd = {k: (g.field_data[k].tolist()[0] if g.field_data[k].size == 1 else g.field_data[k].tolist()) for k in g.field_data.keys()}
    d = int(fd["dimension"])
    lengths = tuple(float(x) for x in np.atleast_1d(fd["lengths"]))
    dims = [int(x) - 1 for x in g.dimensions]
    shape = tuple(dims[:d])
    cd = {}
    for name in names:
        a = np.asarray(g.cell_data[name])
        full = tuple(max(x, 1) for x in dims)
        cd[name] = a.reshape(full + a.shape[1:], order="F")[tuple([slice(None)] * d + [0] * (3 - d))] if a.ndim == 1 else \
            a.reshape(full + (3,), order="F")[tuple([slice(None)] * d + [0] * (3 - d))]
    return Snapshot(step=int(fd.get("step", 0)), time=float(fd.get("time", 0.0)), scaled_time=float(fd["scaled_time"]),
                    collisions_per_particle=float(fd.get("collisions_per_particle", 0.0)), lengths=lengths, shape=shape,
                    cell_data=cd, field_data=fd)


#: The metadata of a snapshot copied into the post-processing files.
_META_KEYS = ("code", "version", "alpha", "phi", "n", "closure", "transport", "variables", "units", "T0", "l_sigma", "nu0",
              "zeta_star", "t0_haff")


def analyse_run(outdir, lin=None, plot: bool = True, suffix: str | None = None) -> dict:
    """Cluster statistics of every VTK snapshot of a run.

    Writes ``clusters<suffix>.csv`` (one row per snapshot), ``structure_factor<suffix>.csv``
    (columns step, scaled_time, k, k_l, count, S, S_linear_rate, E_perp, E_par),
    ``clusters_linear<suffix>.csv`` (the early growth and the onset against linear theory) and
    ``clusters<suffix>.png``.  ``suffix`` None: ``""``, or ``"_snapshots"`` when the folder holds
    the run's own in-run records (``output.structure_factor``), which are never overwritten.
    Returns ``{"records", "clusters", "summary", "suffix"}``.
    """
    from ..output.table import read_csv

    outdir = Path(outdir)
    files = sorted(outdir.glob("fields_*.vtr"))
    if not files:
        raise FileNotFoundError(f"no fields_*.vtr snapshots in {str(outdir)!r} (run with output.vtk = true)")
    snaps = [_read_vtr(f) for f in files]
    snaps.sort(key=lambda s: s.scaled_time)
    fd = snaps[0].field_data
    meta = {k: fd[k] for k in _META_KEYS if k in fd}
    if lin is None:
        from ..closures import get_closure
        from ..stability import LinearHCS

        lin = LinearHCS(float(meta["alpha"]), float(meta["phi"]), get_closure(str(meta["closure"])), meta.get("transport"))
    if suffix is None:
        suffix = ""
        p = outdir / "structure_factor.csv"
        if p.exists() and read_csv(p)[1].get("source", "").startswith("run"):
            suffix = "_snapshots"
    meta["source"] = f"snapshots ({len(snaps)} fields_*.vtr, python -m granhydro.analysis)"
    recs = [record(s, lin.l) for s in snaps]
    write_tables(outdir, recs, lin, meta, suffix)
    summary = finish_tables(outdir, recs, lin, meta, suffix, plot)
    cols, _ = cluster_tables(recs, lin)
    return {"records": recs, "clusters": cols, "summary": summary, "suffix": suffix}


def plot_clusters(path, recs, lin, summary: dict | None = None) -> None:
    """``S(k, s)`` coloured by time; the lowest shells' ``S`` against s with the linear ``exp(2 lambda_h s)``
    through the fit window; the cluster and vortex sizes against s.  Atomic PNG."""
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..output.atomic import atomic_path

    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.13, top=0.92, wspace=0.25)  # (tight_layout: 3x the cost)
    cmap = plt.get_cmap("viridis")
    for i, r in enumerate(recs):
        if not np.any(r.S > 0):  # a uniform density (velocity noise at s = 0): nothing on log axes
            continue
        ax[0].loglog(r.k * lin.l, np.where(r.S > 0, r.S, np.nan), color=cmap(i / max(len(recs) - 1, 1)),
                     label=f"s = {r.scaled_time:.0f}" if i % max(len(recs) // 6, 1) == 0 else None)
    top = max((float(np.nanmax(r.S)) for r in recs if np.any(r.S > 0)), default=1.0)
    ax[0].set_ylim(top * 1e-14, top * 3)  # 14 decades: the rest is round-off of the uniform parts
    ax[0].xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax[0].set_xlabel("k l")
    ax[0].set_ylabel("S(k, s)")
    if ax[0].get_legend_handles_labels()[0]:  # a run of one uniform record has nothing to label
        ax[0].legend(fontsize=7)
    s = np.array([r.scaled_time for r in recs])
    nshow = min(3, min(r.k.size for r in recs))
    for m in range(nshow):
        Sm = np.array([r.S[m] for r in recs])
        if not np.any(Sm > 0):
            continue
        line, = ax[1].semilogy(s, np.where(Sm > 0, Sm, np.nan), label=f"k l = {recs[0].k[m] * lin.l:.3g}")
        if summary is not None and math.isfinite(summary["s_from"]):
            rate = 2.0 * float(linear_density_rate(lin, recs[0].k[m]))
            sel = (s >= summary["s_from"]) & (s <= summary["s_to"]) & (Sm > 0)
            if sel.any():
                # the linear growth through the window's mean of ln S, continued over the whole run
                c = float(np.mean(np.log(Sm[sel]) - rate * s[sel]))
                ax[1].semilogy(s, np.exp(c + rate * s), "--", color=line.get_color(), lw=0.8)
    if summary is not None and math.isfinite(summary["s_from"]):
        ax[1].axvspan(summary["s_from"], summary["s_to"], color="0.9", zorder=0, label="fit window")
        ax[1].set_title("dashed: linear theory exp(2 lambda_h s)", fontsize=9)
    ax[1].set_xlabel("s")
    ax[1].set_ylabel("S(k, s), lowest shells")
    if ax[1].get_legend_handles_labels()[0]:  # a run of one uniform record has nothing to label
        ax[1].legend(fontsize=7)
    ax[2].plot(s, [r.L_cluster / lin.l for r in recs], label="cluster size L / l")
    ax[2].plot(s, [r.L_vortex / lin.l for r in recs], label="vortex size / l")
    if summary is not None and math.isfinite(summary.get("onset_measured", float("nan"))):
        ax[2].axvline(summary["onset_measured"], color="k", lw=0.8, ls=":", label="onset (rho_rms 0.1)")
    if summary is not None and math.isfinite(summary.get("onset_predicted", float("nan"))):
        ax[2].axvline(summary["onset_predicted"], color="r", lw=0.8, ls=":", label="onset, linear theory")
    ax[2].set_xlabel("s")
    if ax[2].get_legend_handles_labels()[0]:  # a run of one uniform record has nothing to label
        ax[2].legend(fontsize=7)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


_plot = plot_clusters  # the name of the earlier versions
