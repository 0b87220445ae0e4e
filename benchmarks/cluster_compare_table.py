"""The agreement-against-N table of docs/clusters.md from the folders of benchmarks/cluster_compare_vs_N.sh.

Usage: python benchmarks/cluster_compare_table.py OUTDIR [FIGDIR]
Reads each OUTDIR/N*/compare_clusters_series.csv (the measured observables) and OUTDIR/N*/dsmc/case.toml, analyses
them again with granhydro.compare_cluster (default settings: the same analysis as the compare itself) and prints
each comparison's table and one markdown row per particle number; with FIGDIR, writes
FIGDIR/compare_clusters_N<N>.png (the compare's mode figure) for each.  A folder whose series predate the heat-mode
response (no H1x column) is measured again from its stored fields (granhydro.compare_cluster.runs.reobserve).
"heat" is the response fit (the compare's density_rate), "heat energy fit" the old, noise-biased one
(docs/clusters.md, "The heat-mode excess").
"""
import sys
from pathlib import Path

import numpy as np

from granhydro.compare_cluster.compare import ClusterCompareSettings, analyse
from granhydro.compare_cluster.report import quantity_rows, read_series, table_lines
from granhydro.compare_cluster.runs import reobserve
from granhydro.scene import load_scene


def main(root, figdir=None):
    rows = []
    for d in sorted((p for p in Path(root).glob("N*") if p.is_dir()), key=lambda p: int(p.name[1:])):
        if not (d / "compare_clusters_series.csv").exists():
            continue
        scene = load_scene(str(d / "dsmc" / "case.toml"))
        rows_h, rows_d = read_series(d / "compare_clusters_series.csv")
        if not all("H1x" in row for rr in rows_h + rows_d for row in rr):
            # H1x measured again from the stored fields, onto the saved rows (which keep the runs' final records)
            _, new_h, new_d = reobserve(d, ClusterCompareSettings().coarse_block)
            for saved, new in ((rows_h, new_h), (rows_d, new_d)):
                for rr, nn in zip(saved, new):
                    t = np.array([row["scaled_time"] for row in nn])
                    x = np.array([row["H1x"] for row in nn])
                    for row in rr:
                        row["H1x"] = float(np.interp(row["scaled_time"], t, x, right=np.nan))
        res = analyse(scene, ClusterCompareSettings(), rows_h, rows_d)
        print("\n".join(table_lines(res)), end="\n\n")
        rows.append((res, quantity_rows(res)))
        if figdir:
            from granhydro.compare_cluster.report import mode_figure

            mode_figure(Path(figdir) / f"compare_clusters_N{res['particles']}.png", res)
    # the columns of the table in docs/clusters.md (replicas per row: printed below it)
    print("| N | cell/l | fit window s | shear: DSMC | DSMC - theory | DSMC - theory at cell viscosity | hydro twins "
          "| paired DSMC - hydro | heat: DSMC | DSMC - theory | hydro twins | s_2: DSMC | hydro twins | paired DSMC - hydro "
          "| heat energy fit: DSMC | DSMC - theory |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")

    def pm(x, e, f, sign=""):
        return f"{x:{sign}{f}} +- {e:{f}}"

    for res, r in rows:
        sh, de, db, den = r["shear_rate"], r["density_rate"], r["doubling_time"], r["density_rate_energy"]
        print(f"| {res['particles']} | {res['cell']['cell_over_l']:.2f} | "
              f"{res['settings'].s_from:.1f}-{res['s_lin']:.1f} | {pm(sh['dsmc'], sh['dsmc_stderr'], '.5f')} | "
              f"{100 * sh['dsmc_vs_theory_rel']:+.1f} % ({sh['dsmc_vs_theory_se']:+.1f} se) | "
              f"{sh['dsmc_vs_theory_cell_se']:+.1f} se | {pm(sh['hydro'], sh['hydro_stderr'], '.5f')} | "
              f"{pm(sh['paired_diff'], sh['paired_diff_stderr'], '.4f', '+')} | "
              f"{pm(de['dsmc'], de['dsmc_stderr'], '.4f')} | {100 * de['dsmc_vs_theory_rel']:+.0f} % "
              f"({de['dsmc_vs_theory_se']:+.1f} se) | {pm(de['hydro'], de['hydro_stderr'], '.4f')} | "
              f"{pm(db['dsmc'], db['dsmc_stderr'], '.1f')} | {pm(db['hydro'], db['hydro_stderr'], '.1f')} | "
              f"{pm(db['paired_diff'], db['paired_diff_stderr'], '.1f', '+')} ({db['paired_diff'] / db['paired_diff_stderr']:+.1f} se) | "
              f"{pm(den['dsmc'], den['dsmc_stderr'], '.4f')} | {100 * den['dsmc_vs_theory_rel']:+.0f} % "
              f"({den['dsmc_vs_theory_se']:+.1f} se) |")
    print("replicas: " + ", ".join(f"{res['replicas']} (N = {res['particles']})" for res, _ in rows))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "cluster-compare-N", sys.argv[2] if len(sys.argv) > 2 else None)
