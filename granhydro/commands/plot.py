"""``granhydro plot OUTDIR``: PNGs of a run's diagnostics (matplotlib).

Reads ``OUTDIR/diagnostics.csv`` (written by ``DiagnosticsWriter``) and writes, into
``OUTDIR/plots/`` (or ``--out DIR``):

- ``flow_energy.png``: flow kinetic energy vs collisions per particle (log scale);
- ``density.png``: max and min density vs collisions per particle;
- ``haff.png``: mean temperature vs time against Haff's law
  ``T0 (1 + t/t0)^-2`` (``T0``, ``t0_haff`` from the CSV metadata), with the ratio;
- ``modes.png``: seeded-mode amplitude vs scaled time against the linear-theory
  growth ``A0 exp(rate (s - s0))``; the rate comes from a ``mode_growth_rate``
  column or the ``# mode_growth_rate = ...`` metadata line (scaled-time units).

A plot whose columns are missing is skipped with a note; nothing else fails.
The clock on the x axis falls back from collisions per particle to scaled time to
time when a column is missing or not finite.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..cliutil import UsageError

PLOTS = ("flow_energy", "density", "haff", "modes")


def add_parser(sub):
    p = sub.add_parser("plot", help="PNG plots of a run's diagnostics (energy, density, Haff's law, mode growth)",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("outdir", metavar="OUTDIR", help="a run's output folder (holds diagnostics.csv)")
    p.add_argument("--out", metavar="DIR", default=None, help="folder for the PNGs (default OUTDIR/plots)")
    p.add_argument("--dpi", type=int, default=120, help="resolution of the PNGs, dots per inch (default 120)")
    p.set_defaults(func=run)
    return p


def haff_temperature(t, T0: float, t0: float):
    """Haff's law T0 (1 + t/t0)^-2 (t, t0 in code time units; t0 = inf: elastic, constant T)."""
    t = np.asarray(t, dtype=float)
    if not math.isfinite(t0):
        return np.full_like(t, T0)
    return T0 / (1.0 + t / t0) ** 2


def linear_theory_amplitude(s, s0: float, A0: float, rate: float):
    """A0 exp(rate (s - s0)): a linear mode growing at ``rate`` per unit scaled time."""
    return A0 * np.exp(rate * (np.asarray(s, dtype=float) - s0))


#: Alternative column names accepted for the plotted quantities.
COLUMN_ALIASES = {"min_n": "n_min", "max_n": "n_max", "mean_T": "T_mean"}


def _finite(cols, name):
    return name in cols and cols[name].dtype != object and np.isfinite(cols[name]).any()


def _meta_float(meta, key):
    try:
        return float(meta[key])
    except (KeyError, ValueError):
        return None


def clock_axis(cols):
    """(values, label) of the best available clock for the x axis."""
    for name, label in (("collisions_per_particle", "collisions per particle"),
                        ("scaled_time", "scaled time s"), ("time", "time t  [sigma (m/T0)^1/2]"),
                        ("step", "step")):
        if _finite(cols, name):
            return cols[name], label
    raise UsageError("diagnostics.csv has none of the clock columns collisions_per_particle, scaled_time, time, step")


def _title(meta):
    bits = [f"{k} = {meta[k]}" for k in ("alpha", "phi", "closure") if k in meta]
    return ", ".join(bits)


def _save(fig, path: Path, dpi: int):
    from ..output import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi)


def make_plots(cols, meta, out: Path, dpi: int = 120) -> tuple[list[Path], list[str]]:
    """Write the plots the columns allow; return (written paths, notes on skipped plots)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x, xlabel = clock_axis(cols)
    written, notes = [], []
    title = _title(meta)

    def finish(fig, name):
        fig.tight_layout()
        p = out / f"{name}.png"
        _save(fig, p, dpi)
        plt.close(fig)
        written.append(p)

    # flow kinetic energy
    if _finite(cols, "flow_kinetic_energy"):
        fig, ax = plt.subplots(figsize=(6, 4))
        y = cols["flow_kinetic_energy"]
        ax.plot(x, y, "-", label="flow kinetic energy")
        if np.all(y[np.isfinite(y)] > 0):
            ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(r"$\sum \frac{1}{2} n U^2\,\Delta V$  [m sigma^2 / time^2]")
        ax.set_title(title, fontsize=9)
        ax.legend()
        finish(fig, "flow_energy")
    else:
        notes.append("flow_energy.png skipped: no flow_kinetic_energy column")

    # density extremes
    have = [k for k in ("n_max", "n_min") if _finite(cols, k)]
    if have:
        fig, ax = plt.subplots(figsize=(6, 4))
        for k in have:
            ax.plot(x, cols[k], "-", label=k.replace("_", " "))
        n_mean = _meta_float(meta, "n")
        if n_mean is not None:
            ax.axhline(n_mean, color="0.5", lw=0.8, ls="--", label="mean n")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(r"density n  [sigma$^{-3}$]")
        ax.set_title(title, fontsize=9)
        ax.legend()
        finish(fig, "density")
    else:
        notes.append("density.png skipped: no n_max/n_min columns")

    # Haff's law
    if _finite(cols, "T_mean") and _finite(cols, "time"):
        t, T = cols["time"], cols["T_mean"]
        T0 = _meta_float(meta, "T0")
        t0 = _meta_float(meta, "t0_haff")
        if t0 is None and str(meta.get("t0_haff", "")).strip() == "inf":
            t0 = math.inf
        fig, (ax, ax2) = plt.subplots(2, 1, figsize=(6, 6), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
        ax.plot(t, T, "o", ms=3, label="T (run)")
        if T0 is not None and t0 is not None:
            TH = haff_temperature(t, T0, t0)
            ax.plot(t, TH, "-", label=r"Haff: $T_0 (1 + t/t_0)^{-2}$" + f", t0 = {t0:.4g}")
            ax2.plot(t, T / TH, "o-", ms=3)
            ax2.axhline(1.0, color="0.5", lw=0.8)
            ax2.set_ylabel("T / T_Haff")
            ax2.ticklabel_format(axis="y", useOffset=False)
        else:
            notes.append("haff.png: no T0/t0_haff metadata, Haff's law not drawn")
        if np.all(T[np.isfinite(T)] > 0):
            ax.set_yscale("log")
        ax.set_ylabel("mean temperature T  [m sigma^2 / time^2]")
        ax2.set_xlabel("time t  [sigma (m/T0)^1/2]")
        ax.set_title(title, fontsize=9)
        ax.legend()
        finish(fig, "haff")
    else:
        notes.append("haff.png skipped: no T_mean or time column")

    # mode growth
    if _finite(cols, "mode_amplitude"):
        s_ok = _finite(cols, "scaled_time")
        s = cols["scaled_time"] if s_ok else x
        A = np.abs(cols["mode_amplitude"])
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.plot(s, A, "o", ms=3, label="seeded mode (run)")
        rate = None
        if _finite(cols, "mode_growth_rate"):
            rate = float(cols["mode_growth_rate"][np.isfinite(cols["mode_growth_rate"])][0])
        elif _meta_float(meta, "mode_growth_rate") is not None:
            rate = _meta_float(meta, "mode_growth_rate")
        i0 = int(np.flatnonzero(np.isfinite(A) & (A > 0))[0]) if np.any(np.isfinite(A) & (A > 0)) else None
        if rate is not None and i0 is not None and s_ok:
            ax.plot(s, linear_theory_amplitude(s, s[i0], A[i0], rate), "-",
                    label=f"linear theory, rate {rate:.4g} per unit s")
        else:
            notes.append("modes.png: no mode_growth_rate (column or metadata), linear theory not drawn")
        if np.all(A[np.isfinite(A)] > 0):
            ax.set_yscale("log")
        ax.set_xlabel("scaled time s" if s_ok else xlabel)
        ax.set_ylabel("mode amplitude")
        ax.set_title(title, fontsize=9)
        ax.legend()
        finish(fig, "modes")
    else:
        notes.append("modes.png skipped: no mode_amplitude column")
    return written, notes


def run(args) -> int:
    from ..output import read_csv

    outdir = Path(args.outdir)
    csv_path = outdir / "diagnostics.csv"
    if not outdir.is_dir():
        raise UsageError(f"OUTDIR {str(outdir)!r} is not a folder")
    if not csv_path.is_file():
        raise UsageError(f"{csv_path} not found: OUTDIR must be a run's output folder")
    if args.dpi < 20 or args.dpi > 1200:
        raise UsageError(f"--dpi {args.dpi} must be in 20..1200 dots per inch")
    try:
        cols, meta = read_csv(csv_path)
        for alias, name in COLUMN_ALIASES.items():  # the solver's column names
            if alias in cols and name not in cols:
                cols[name] = cols[alias]
    except (IndexError, StopIteration):
        raise UsageError(f"{csv_path} has no header row") from None
    if not cols or len(next(iter(cols.values()))) == 0:
        raise UsageError(f"{csv_path} holds no rows yet")
    out = Path(args.out) if args.out else outdir / "plots"
    written, notes = make_plots(cols, meta, out, dpi=args.dpi)
    for n in notes:
        print(f"note: {n}")
    for p in written:
        print(p)
    return 0
