"""Cluster statistics (granhydro.analysis.clusters) against linear theory and exact cases."""
import math

import numpy as np
import pytest

from granhydro.analysis import clusters as C
from granhydro.scene import load_scene
from granhydro.solver import build


def test_structure_factor_of_a_single_mode_and_of_white_noise():
    L, N = 50.0, 32
    x = (np.arange(N) + 0.5) * L / N
    X, Y = np.meshgrid(x, x, indexing="ij")
    rho = 0.1 * np.cos(2 * math.pi * 3 * X / L)  # one mode: shell 3 holds (N^2 A^2 / 4) / N^2 ... per mode
    k, S, count = C.structure_factor(rho, (L, L))
    m = int(np.argmax(S))
    assert k[m] == pytest.approx(2 * math.pi * 3 / L)
    # Parseval: mean rho^2 = (1/N) sum count S
    assert np.sum(count * S) / rho.size == pytest.approx(np.mean(rho ** 2), rel=1e-12)
    assert C.cluster_size(k, S) == pytest.approx(L / 3, rel=1e-12)
    rng = np.random.default_rng(0)
    noise = rng.normal(0, 0.2, (64, 64))
    k, S, count = C.structure_factor(noise, (L, L))
    assert np.average(S, weights=count) == pytest.approx(0.04, rel=0.05)  # white noise: S = variance (5 % ~ 4 sigma)


LINEAR_RUN = ["domain.cells=24", "domain.length=2", 'initial.fields=["rho"]', "initial.amplitude=1e-3", "initial.cutoff=3",
              "output.progress=false", "stop.scaled_time=300", "stop.max_phi=1", "output.snapshot_interval=10",
              "output.structure_factor_interval=10"]


@pytest.fixture(scope="module")
def linear_run(tmp_path_factory):
    """2D box of 2 L_par, 24^2 cells, density noise 1e-3 (the linear regime), S(k, s) in-run and VTK every s = 10."""
    out = tmp_path_factory.mktemp("linear") / "o"
    sc = load_scene("cluster_2d.toml", LINEAR_RUN)
    summary = build(sc).run(out=out, progress=False)
    return sc, out, summary


def test_in_run_structure_factor_grows_at_2_lambda_h_and_equals_the_post_processing(linear_run):
    """The in-run S(k, s) of the fundamental shell (k l = 0.078, k_par/2) grows as exp(2 lambda_h s).

    Tolerance 1 % on the rate (grid error at 24 cells per wavelength: 0.4 %, docs/accuracy.md), in
    the run's own automatic window (the later half of rho_rms <= 0.01) and in s = 150-300; the
    post-processing of the same run's VTK snapshots (the same functions on the written fields) gives
    the same records and rates to round-off (1e-10); the onset time (rho_rms = 0.01) predicted from
    the shells at s = 150 within 3 %.
    """
    sc, out, summary = linear_run
    lin = sc.linear()
    auto = summary["clusters"]
    assert auto["lowest_linear"] > 0  # the fundamental shell is unstable
    assert auto["lowest_k_l"] == pytest.approx(2 * math.pi / sc.box_sigma()[0] * lin.l, rel=1e-12)
    assert auto["lowest_k_l"] == pytest.approx(lin.k_par / 2, rel=1e-6)  # the box is 2 L_par
    assert auto["s_from"] >= 100 and auto["s_to"] <= 300 and abs(auto["lowest_rel_error"]) < 0.01
    recs = C.read_tables(out)
    assert len(recs) == 31 and recs[0].step == 0
    cmp = C.compare_with_linear(recs, lin, 150, 300)
    assert abs(cmp["rel_error"][0]) < 0.01
    on = C.onset(recs, lin, threshold=0.01, s_ref=150)
    assert math.isfinite(on["measured"]) and abs(on["predicted"] / on["measured"] - 1) < 0.03
    # post-processing of the snapshots: the run's files are kept, its own go beside them
    post = C.analyse_run(out)
    assert post["suffix"] == "_snapshots" and (out / "structure_factor_snapshots.csv").exists()
    prec = post["records"]
    assert [r.step for r in prec] == [r.step for r in recs]
    for a, b in zip(recs, prec):
        assert a.scaled_time == b.scaled_time
        # round-off of the fields (the VTK file holds n and U, the run its conserved state): 1e-12 of the spectrum's peak
        np.testing.assert_allclose(b.S, a.S, rtol=1e-10, atol=1e-12 * np.max(a.S))
        np.testing.assert_allclose(b.E_perp, a.E_perp, rtol=1e-10, atol=1e-12 * np.max(a.E_perp + a.E_par))
        assert b.L_cluster == pytest.approx(a.L_cluster, rel=1e-10) and b.enstrophy == pytest.approx(a.enstrophy, rel=1e-10)
    assert post["summary"]["lowest_measured"] == pytest.approx(auto["lowest_measured"], rel=1e-10)
    assert post["summary"]["onset_predicted"] == auto["onset_predicted"]


def test_in_run_files_carry_the_run_metadata_and_the_linear_comparison(linear_run):
    from granhydro.output import read_csv

    sc, out, summary = linear_run
    for name in ("structure_factor.csv", "clusters.csv", "clusters_linear.csv"):
        cols, meta = read_csv(out / name)
        for key in ("alpha", "phi", "closure", "transport", "units", "l_sigma", "nu0", "zeta_star", "source"):
            assert key in meta, (name, key)
        assert meta["source"].startswith("run") and float(meta["alpha"]) == 0.9
    sk, _ = read_csv(out / "structure_factor.csv")
    assert set(sk) >= {"step", "scaled_time", "k", "k_l", "count", "S", "S_linear_rate", "E_perp", "E_par"}
    lc, lmeta = read_csv(out / "clusters_linear.csv")
    assert lc["measured"][0] == pytest.approx(summary["clusters"]["lowest_measured"], rel=1e-15)
    assert float(lmeta["s_from"]) == summary["clusters"]["s_from"]
    assert (out / "clusters.png").stat().st_size > 1000


def test_analyse_run_writes_csv_and_plot_and_diagnostics_carry_the_cluster_size(tmp_path):
    from granhydro.output import read_csv

    sc = load_scene("cluster_2d.toml", ["domain.cells=16", "domain.length=1", "stop.scaled_time=20", "output.snapshot_interval=10",
                                        "output.progress=false", "output.structure_factor=off"])
    sim = build(sc)
    sim.run(out=tmp_path, progress=False)
    assert not (tmp_path / "structure_factor.csv").exists()  # off: no in-run records
    res = C.analyse_run(tmp_path)
    assert res["suffix"] == ""  # nothing of the run's own to keep: the plain names
    cols, meta = read_csv(tmp_path / "clusters.csv")
    assert len(cols["scaled_time"]) == 3 and np.all(cols["L_cluster"][1:] > 0) and "closure" in meta  # s = 0: rho = 0, L undefined (nan)
    sk, _ = read_csv(tmp_path / "structure_factor.csv")
    assert set(sk) >= {"scaled_time", "k", "k_l", "S", "S_linear_rate", "E_perp", "E_par"}
    assert (tmp_path / "clusters.png").stat().st_size > 1000
    # the VTK-read snapshot gives the in-memory numbers of the last state
    last = C.record(sim)
    assert res["records"][-1].L_cluster == pytest.approx(last.L_cluster, rel=1e-10)
    diag, _ = read_csv(tmp_path / "diagnostics.csv")
    assert diag["L_cluster"][-1] == pytest.approx(last.L_cluster, rel=1e-10)
    assert diag["L_cluster_l"][-1] == pytest.approx(last.L_cluster / sc.linear().l, rel=1e-10)


@pytest.mark.parametrize("dimension", [2, 3])
def test_cluster_scenes_write_in_run_statistics_and_the_density_and_vorticity_fields(dimension, tmp_path, capsys):
    """The packaged cluster scenes (velocity noise): in-run S(k, s) by default (auto), the CLI's summary
    lines, and the VTK fields rho (scalar) and vorticity (scalar in 2D, vector in 3D)."""
    import pyvista as pv

    from granhydro.cli import main
    from granhydro.output import read_csv

    out = tmp_path / "o"
    cells = 16 if dimension == 2 else 8
    assert main(["run", f"cluster_{dimension}d.toml", f"domain.cells={cells}", "stop.scaled_time=6",
                 "output.structure_factor_interval=2", "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "S(k, s)" in text  # s = 6 is before the clusters: said so, with no NaN printed
    assert "no clusters in this run (rho_rms stayed below 0.1)" in text and "nan" not in text
    cl, meta = read_csv(out / "clusters.csv")
    st = cl["scaled_time"]  # at the start, at the first step past each multiple of 2, at the stop
    assert st[0] == 0 and st[-1] == pytest.approx(6) and len(st) >= 4 and np.all(np.diff(st) > 0)
    assert meta["closure"] == "carnahan_starling"
    sk, _ = read_csv(out / "structure_factor.csv")
    assert np.all(sk["E_perp"][sk["scaled_time"] > 0] > 0)  # the vortices of the velocity noise
    g = pv.read(str(sorted(out.glob("fields_*.vtr"))[-1]))
    assert g.cell_data["rho"].ndim == 1
    assert g.cell_data["vorticity"].shape == ((cells ** 2,) if dimension == 2 else (cells ** 3, 3))
    assert np.max(np.abs(g.cell_data["vorticity"])) > 0


def test_structure_factor_keys_are_checked():
    from granhydro.scene import SceneError

    with pytest.raises(SceneError, match="output.structure_factor_interval"):
        load_scene("cluster_2d.toml", ["output.structure_factor_interval=0"])
    with pytest.raises(SceneError, match="output.structure_factor"):
        load_scene("cluster_2d.toml", ['output.structure_factor="sometimes"'])
    with pytest.raises(SceneError, match="output.structure_factor = 'on' needs a periodic hydrodynamic scene"):
        load_scene(None, ["domain.dimension=0", 'initial.kind="hcs"', 'output.structure_factor="on"'])
    from granhydro.analysis.cluster_writer import enabled

    assert enabled(load_scene("cluster_3d.toml")) and not enabled(load_scene("shear_mode_1d.toml"))
    assert enabled(load_scene("shear_mode_1d.toml", ['output.structure_factor="on"']))
