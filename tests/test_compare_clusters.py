"""``granhydro compare`` of a 2D cluster scene (granhydro/compare_cluster, docs/clusters.md).

Default run (~15 s on 2 idle cores): the measurements on exact fields (a single Fourier mode, the heat
eigenmode, block means), the growth-rate fit on synthetic replica data with a known rate, a tiny
comparison end to end through the CLI (files, metadata, the twins' initial state equal to the DSMC
replicas' cells), and the refusals (exit 2, one line, nothing written).  The long run checking the
DSMC growth rates against linear theory within their standard errors is ``@pytest.mark.validate``.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from granhydro.compare_cluster.fits import (doubling_times, estimate, first_crossing, fit_mean_growth, fit_mean_response,
                                           paired_jackknife)
from granhydro.compare_cluster.observables import coarse_max_phi, heat_mode_left, lowest_modes
from granhydro.stability import LinearHCS

from cli_refusal import run_cli

TINY = """
[material]
alpha = 0.9
phi = 0.1
transport = "enskog"
[domain]
dimension = 2
length = 1.5
length_unit = "L_par"
cells = 12
[initial]
kind = "hcs"
[stop]
scaled_time = 50.0
[output]
snapshot_interval = 2.0
diagnostics_every = 5
[dsmc]
# 6000: at 3000 the noise-fed shear mode reached u1 = 0.1 near s = 30-38, just after the fit window opens
# (1/lambda_perp = 29.4), so the window held 2-5 samples by the luck of the random streams
particles = 6000
replicas = 3
"""


def _grid(N, L):
    x = (np.arange(N) + 0.5) * L / N
    return np.meshgrid(x, x, indexing="ij")


def test_packaged_cluster_compare_scene_loads_documents_itself_and_is_accepted():
    from granhydro.compare_cluster import ClusterCompareSettings, check, is_cluster_scene
    from granhydro.scene import load_scene, packaged_case

    text = packaged_case("cluster_2d_dsmc.toml")
    assert text.startswith("#") and "Nondimensionalization" in text and "Shows" in text
    sc = load_scene("cluster_2d_dsmc.toml")
    assert is_cluster_scene(sc) and sc.dsmc.replicas == 5 and sc.material.transport == "enskog"
    check(sc, ClusterCompareSettings())  # no refusal
    assert sc.box_sigma()[0] == pytest.approx(2 * sc.linear().L_par_sigma)


def test_lowest_modes_of_exact_fields():
    """One shear mode, one density mode and a (1, 1) mode: only |k| = 2 pi/L counts, normalised as
    structure_factor (A cos: |f_k|^2/N = A^2 N/4 on two of the four modes)."""
    L, N = 80.0, 16
    X, Y = _grid(N, L)
    k = 2 * math.pi / L
    A = 0.01
    u = np.array([np.zeros_like(X), A * np.cos(k * X)])  # u_y(x): transverse
    rho = A * np.cos(k * Y) + 0.3 * np.cos(k * (X + Y))  # the (1, 1) part is at sqrt(2) k: not counted
    m = lowest_modes(rho, u, (L, L))
    assert m["modes"] == 4 and m["k1"] == pytest.approx(k)
    assert m["S1"] == pytest.approx(A * A * N * N / 4 * 2 / 4, rel=1e-12)
    assert m["E_perp1"] == pytest.approx(0.5 * A * A * N * N / 4 * 2 / 4, rel=1e-12)
    assert m["E_par1"] == pytest.approx(0.0, abs=1e-20)
    u_long = np.array([A * np.cos(k * X), np.zeros_like(X)])  # compressive: no transverse energy
    m = lowest_modes(rho, u_long, (L, L))
    assert m["E_perp1"] == pytest.approx(0.0, abs=1e-20) and m["E_par1"] > 0


def test_heat_mode_projection_sees_the_heat_mode_and_not_the_sound_modes():
    lin = LinearHCS(0.9, 0.1)
    L, N = 100.0, 16
    X, _ = _grid(N, L)
    k = 2 * math.pi / L
    _, vec = lin.longitudinal_modes(k * lin.l)
    for branch, expect in ((0, 1.0), (1, 0.0), (2, 0.0)):
        v = vec[:, branch] * 0.01
        e = np.exp(1j * k * X)
        rho, w, th = (np.real(v[i] * e) for i in range(3))
        m = lowest_modes(rho, np.array([w, np.zeros_like(w)]), (L, L), th, lin)
        # amplitude 0.01/2 on the +k and -k modes, none on the two y modes
        assert m["H1"] == pytest.approx(expect * (0.005 * N * N) ** 2 / (N * N) * 2 / 4, rel=1e-9, abs=1e-18)
    assert heat_mode_left(lin, k) @ vec[:, 0] == pytest.approx(1.0)


def test_heat_mode_response_is_the_projection_on_the_reference_amplitude():
    """H1x = <Re a_k conj(ref_k)>/N: the field itself as reference gives H1; the same heat mode grown by g gives
    g H1(ref); a quarter-wavelength shift (phase i) and the sound modes give 0."""
    lin = LinearHCS(0.9, 0.1)
    L, N = 100.0, 16
    X, _ = _grid(N, L)
    k = 2 * math.pi / L
    _, vec = lin.longitudinal_modes(k * lin.l)

    def fields(branch, amp, shift=0.0):
        e = np.exp(1j * k * (X + shift))
        rho, w, th = (np.real(amp * vec[i, branch] * e) for i in range(3))
        return rho, np.array([w, np.zeros_like(w)]), (L, L), th, lin

    ref = lowest_modes(*fields(0, 0.01))
    assert ref["H1x"] == pytest.approx(ref["H1"], rel=1e-12) and ref["H1"] > 0
    a0 = ref["heat_amplitudes"]
    assert lowest_modes(*fields(0, 0.03), ref=a0)["H1x"] == pytest.approx(3.0 * ref["H1"], rel=1e-9)
    assert lowest_modes(*fields(0, 0.03, shift=L / 4), ref=a0)["H1x"] == pytest.approx(0.0, abs=1e-12 * ref["H1"])
    for branch in (1, 2):
        assert lowest_modes(*fields(branch, 0.03), ref=a0)["H1x"] == pytest.approx(0.0, abs=1e-9 * ref["H1"])
    with pytest.raises(ValueError, match="reference amplitudes"):
        lowest_modes(*fields(0, 0.01), ref=a0[:2])


def test_coarse_max_phi_is_the_densest_block_mean():
    n = np.full((8, 8), 0.2)
    n[0:2, 2:4] = [[0.5, 0.3], [0.3, 0.1]]  # mean 0.3 in one 2 x 2 block
    assert coarse_max_phi(n, 4) == pytest.approx(math.pi * 0.3 / 6)
    with pytest.raises(ValueError, match="coarse = 3 does not divide"):
        coarse_max_phi(n, 3)


def test_growth_fit_recovers_a_known_rate_from_noisy_replicas():
    """Synthetic replicas of a linear mode with a noise source: E_r(s) = |a_r + b_r(s)|^2 exp(2 lambda s), a_r
    random (chi-square initial energies), b_r(s) the integrated forcing (its mean square saturates at c), times a
    5 % multiplicative sampling noise.  lambda = 0.036: the fit of the replica mean over s = 30-85 (past the
    forcing's transient) recovers it within 3 jackknife errors, and the error is below 10 %; a pure exponential
    gives it exactly."""
    rng = np.random.default_rng(7)
    lam, R = 0.036, 16
    s = np.arange(0.0, 90.0, 1.0)
    E = []
    for _ in range(R):
        a = rng.normal(size=4) + 1j * rng.normal(size=4)
        xi = (rng.normal(size=(s.size, 4)) + 1j * rng.normal(size=(s.size, 4))) * math.sqrt(2 * lam * 0.5)
        b = np.cumsum(xi * np.exp(-lam * s)[:, None], axis=0)  # d b = e^{-lam s} xi ds: the forcing's part
        Er = np.mean(np.abs(a[None, :] + b) ** 2, axis=1) * np.exp(2 * lam * s)
        E.append(Er * np.exp(0.05 * rng.normal(size=s.size)))
    fit = fit_mean_growth(s, np.array(E), 30.0, 85.0)
    assert fit.replicas == R and len(fit.jackknife) == R
    assert 0 < fit.stderr < 0.1 * lam
    assert abs(fit.rate - lam) < 3 * fit.stderr, (fit.rate, fit.stderr)
    exact = fit_mean_growth(s, np.array([c * np.exp(2 * lam * s) for c in (3.0, 1.0, 2.0)]), 30.0, 85.0)
    assert exact.rate == pytest.approx(lam, rel=1e-10) and exact.A == pytest.approx(2.0, rel=1e-9)
    d, e = paired_jackknife(fit, fit)
    assert d == 0.0 and e == 0.0
    with pytest.raises(ValueError, match="holds 2 samples"):
        fit_mean_growth(s, np.array(E), 30.0, 31.0)


def _noise_fed_heat_mode(rng, lam, c, E0, R, s, ensembles):
    """Linear SDE replicas of the heat mode at the DSMC's measured noise level: da = lam a ds + dW, 2 complex modes
    per replica (the +-k pairs of the x and y modes), <|a(0)|^2> = E0 and <|a(s) - a(0) e^(lam s)|^2> =
    c (e^(2 lam s) - 1) (the noise's share), sampled exactly at the times s.  Returns (energies, responses),
    each (ensembles, R, len(s))."""
    ds = s[1] - s[0]
    f, sd = math.exp(lam * ds), math.sqrt(0.5 * c * (math.exp(2 * lam * ds) - 1.0))  # per real component
    x = np.empty((ensembles, R, 4, s.size))
    x[..., 0] = rng.normal(0.0, math.sqrt(0.5 * E0), (ensembles, R, 4))
    for i in range(1, s.size):
        x[..., i] = f * x[..., i - 1] + sd * rng.normal(size=(ensembles, R, 4))
    return 0.5 * np.sum(x * x, axis=2), 0.5 * np.sum(x * x[..., :1], axis=2)


def test_noise_fed_heat_mode_energy_fit_is_biased_and_the_response_fit_is_not():
    """The heat-mode excess of the DSMC cluster compare (docs/clusters.md), on synthetic replicas with the known
    rate lambda_h = 0.01716 and the noise feed measured in the 20-replica DSMC run (c/E0 = 0.45, 20 replicas):
    the energy fit of <H1> over the compare's window s = 27.5-75.5 comes out at the rate an independent
    computation gives, the least-squares log-slope of the analytic noise-fed mean (E0 + c) exp(2 lambda s) - c
    (+6 %), within 3 ensemble standard errors, and more than 4 % high; the response fit (fit_mean_response) over
    s = 10-55.5 recovers lambda within 3 ensemble standard errors and 1.5 %.  Exact exponentials give both rates
    to round-off; responses whose replica sum is not positive are left out."""
    rng = np.random.default_rng(16)
    lam, c, E0, R, M = 0.0171554, 0.45, 1.0, 20, 300
    s = np.arange(0.0, 80.0, 2.0)
    E, X = _noise_fed_heat_mode(rng, lam, c, E0, R, s, M)
    ok = (s >= 27.5) & (s <= 75.5)
    analytic = 0.5 * np.polyfit(s[ok], np.log((E0 + c) * np.exp(2 * lam * s[ok]) - c), 1)[0]
    assert analytic > 1.05 * lam
    energy = np.array([fit_mean_growth(s, E[m], 27.5, 75.5).rate for m in range(M)])
    resp = [fit_mean_response(s, X[m], 10.0, 55.5) for m in range(M)]
    rates = np.array([f.rate for f in resp])
    se_e, se_r = energy.std(ddof=1) / math.sqrt(M), rates.std(ddof=1) / math.sqrt(M)
    assert abs(energy.mean() - analytic) < 3 * se_e, (energy.mean(), analytic, se_e)
    assert energy.mean() > 1.04 * lam
    assert abs(rates.mean() - lam) < 3 * se_r and abs(rates.mean() / lam - 1) < 0.015, (rates.mean(), se_r)
    # the jackknife error of one ensemble is the spread of the ensembles (within 25 %)
    assert np.mean([f.stderr for f in resp]) == pytest.approx(rates.std(ddof=1), rel=0.25)
    exact = fit_mean_response(s, np.array([a * np.exp(lam * s) for a in (3.0, 1.0, 2.0)]), 10.0, 55.5)
    assert exact.rate == pytest.approx(lam, rel=1e-10) and exact.power == 1 and exact.A == pytest.approx(2.0)
    neg = np.array([np.exp(lam * s), np.exp(lam * s), -3.0 * np.exp(lam * s) * (s > 40)])
    f = fit_mean_response(s, neg, 10.0, 55.5)
    assert f.s_to == 40.0 and f.rate == pytest.approx(lam, rel=1e-10)
    with pytest.raises(ValueError, match="positive response"):
        fit_mean_response(s, -np.ones((3, s.size)), 10.0, 55.5)


def test_doubling_time_interpolates_the_first_crossing():
    s = np.array([0.0, 10.0, 20.0, 30.0])
    assert first_crossing(s, np.array([0.1, 0.15, 0.25, 0.18]), 0.2) == pytest.approx(15.0)
    assert math.isnan(first_crossing(s, np.array([0.1, 0.12, 0.13, 0.14]), 0.2))
    est = doubling_times([(s, np.array([0.1, 0.15, 0.25, 0.3])), (s, np.array([0.1, 0.11, 0.21, 0.3])),
                          (s, np.array([0.1, 0.1, 0.1, 0.1]))], 0.1)
    assert est.count == 2 and est.mean == pytest.approx((15.0 + 19.0) / 2) and est.stderr == pytest.approx(2.0)
    assert math.isnan(estimate([1.0]).stderr)


def test_cluster_compare_end_to_end(tmp_path, monkeypatch, capsys):
    """A tiny 2D cluster compare through the CLI: exit 0, the table, every file with its metadata, and the hydro
    twins start from the DSMC replicas' cells (S1, H1, E_perp1 and max phi equal at s = 0)."""
    from granhydro.cli import main
    from granhydro.output import read_csv

    case = tmp_path / "tiny.toml"
    case.write_text(TINY)
    out = tmp_path / "cmp"
    monkeypatch.chdir(tmp_path)
    rc = main(["compare", str(case), "--out", str(out), "--no-progress"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "cluster compare:" in cap.out and "shear rate lambda_perp(k1)" in cap.out and "s at max phi_c" in cap.out
    cols, meta = read_csv(out / "compare_clusters.csv")
    assert list(cols["quantity"]) == ["shear_rate", "density_rate", "density_rate_energy", "doubling_time"]
    for k in ("linear_theory", "hydro", "hydro_stderr", "dsmc", "dsmc_stderr", "dsmc_vs_theory_se", "paired_diff"):
        assert k in cols
    assert float(meta["alpha"]) == 0.9 and float(meta["phi"]) == 0.1 and meta["closure"] == "carnahan_starling"
    assert meta["transport"] == "enskog" and "sigma" in meta["units"] and int(meta["replicas"]) == 3
    assert int(meta["particles"]) == 6000 and "initial particles" in meta["initial_noise"]
    _, dmeta = read_csv(out / "dsmc" / "diagnostics.csv")  # the collision cells the DSMC replicas used
    drows, _ = read_csv(out / "dsmc" / "replica_000" / "diagnostics.csv")
    assert dmeta["subcells"] == "auto" and dmeta["subcells_used"].split()[0] in meta["collision_cells"]
    assert str(int(round(float(drows["subcells"][-1])))) in dmeta["subcells_used"].split()[0].split("-")
    from granhydro.scene import load_scene

    lin = load_scene(str(case)).linear()
    k1 = 2 * math.pi / (1.5 * lin.L_par_sigma)
    assert float(cols["linear_theory"][0]) == pytest.approx(lin.shear(k1 * lin.l), rel=1e-12)
    assert math.isfinite(float(cols["hydro"][0])) and math.isfinite(float(cols["dsmc"][0]))
    ser, smeta = read_csv(out / "compare_clusters_series.csv")
    assert smeta["closure"] == "carnahan_starling"
    code = np.asarray(ser["code"])
    for r in range(3):
        at0 = [(np.asarray(ser["replica"]) == r) & (code == c) & (np.asarray(ser["scaled_time"], float) == 0.0)
               for c in ("hydro", "dsmc")]
        for key in ("S1", "E_perp1", "max_phi_coarse"):  # (H1 holds the cell T: estimated differently by the two)
            h, d = (float(np.asarray(ser[key], float)[m][0]) for m in at0)
            assert h == pytest.approx(d, rel=1e-9), (r, key, h, d)
        for m in at0:  # the response's reference is each code's own first snapshot
            assert float(np.asarray(ser["H1x"], float)[m][0]) == pytest.approx(float(np.asarray(ser["H1"], float)[m][0]),
                                                                              rel=1e-12)
    assert "heat_fit_window_s" in meta and "density_rate" in meta["rates"]
    # the stored fields measured again (granhydro.compare_cluster.runs.reobserve) give the run's own series
    from granhydro.compare_cluster.report import read_series
    from granhydro.compare_cluster.runs import reobserve

    _, h2, d2 = reobserve(out, 4)
    h1, d1 = read_series(out / "compare_clusters_series.csv")
    for a, b in ((h1, h2), (d1, d2)):
        assert len(a) == len(b) == 3
        for ra, rb in zip(a, b):
            tb = {row["scaled_time"]: row for row in rb}
            assert len(ra) >= 10 and sum(row["scaled_time"] in tb for row in ra) >= len(ra) - 1
            for row in ra:
                if row["scaled_time"] in tb:
                    for key in ("S1", "H1", "H1x", "E_perp1"):
                        assert tb[row["scaled_time"]][key] == pytest.approx(row[key], rel=1e-6, abs=1e-12), key
    rep, _ = read_csv(out / "compare_clusters_replicas.csv")
    assert list(rep["seed"]) == [0, 1, 2]
    for name in ("compare_clusters.png", "compare_T.png", "compare_fields.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert (out / "hydro" / "replica_002" / "diagnostics.csv").exists() and (out / "dsmc" / "replica_002").is_dir()


@pytest.mark.parametrize("extra, needle", [
    (["--clusters", "domain.dimension=1"], "domain.dimension = 1"),
    (["--replicas", "2"], "dsmc.replicas = 2"),
    (["--particles", "500"], "dsmc.particles = 500"),
    (["--coarse-block", "5"], "--coarse-block = 5"),
    (["--kinetic"], "--kinetic"),
    (["domain.length=0.5"], "below the shear-mode critical length"),
    (["--clusters", "initial.kind=shear"], "initial.kind = 'shear'"),
])
def test_cluster_compare_refuses_bad_input(tmp_path, monkeypatch, capsys, extra, needle):
    case = tmp_path / "tiny.toml"
    case.write_text(TINY)
    rc, err, before, after = run_cli(tmp_path, monkeypatch, capsys, ["compare", str(case), "--out", "o"] + extra)
    assert rc == 2 and needle in err and len(err.strip().splitlines()) == 1, err
    assert before == after


@pytest.mark.validate
def test_dsmc_cluster_mode_growth_against_linear_theory(tmp_path):
    """The packaged cluster_2d_dsmc scene (5 replicas x 1e5 particles, ~5 min of one idle core): the hydro twins'
    shear rate is linear theory within 1.5 % (the window ends at u1 = 0.1 v0_H: -0.9 % of saturation measured);
    the DSMC's shear rate is the linear theory at its collision cells' expected viscosity (docs/accuracy.md)
    within 3 jackknife errors (the error itself below 3 %), its heat-mode rate (the response to the initial
    amplitude, free of the noise feed) linear theory within 3 errors;
    every replica of both codes doubles its coarse max phi, and the paired doubling-time difference is within
    3 standard errors of 0 (measured: 1.6 +- 2.9 for s_2 = 158, docs/clusters.md)."""
    from granhydro.compare_cluster import run_cluster_compare
    from granhydro.scene import load_scene

    sc = load_scene("cluster_2d_dsmc.toml", ["output.progress=false"])
    res = run_cluster_compare(sc, tmp_path / "cmp")
    th = res["theory"]
    h, d = res["fits"][("shear", "hydro")], res["fits"][("shear", "dsmc")]
    assert abs(h.rate / th["shear"] - 1) < 0.015, h
    assert d.stderr < 0.03 * th["shear"], d
    assert abs(d.rate - th["shear_cell"]) < 3 * d.stderr, (d.rate, d.stderr, th)
    dh = res["fits"][("density", "dsmc")]  # the response: free of the noise feed (docs/clusters.md)
    assert abs(dh.rate - th["density"]) < 3 * dh.stderr, (dh.rate, dh.stderr, th)
    # the twins' heat response: linear theory within 3 jackknife errors plus 3 % (the initial cell noise slows it by
    # about 1 % at 1e5 particles, docs/clusters.md; measured -2.6 +- 3.0 %)
    hh = res["fits"][("density", "hydro")]
    assert abs(hh.rate - th["density"]) < 0.03 * th["density"] + 3 * hh.stderr, hh
    t_h, t_d = res["doubling"]["hydro"], res["doubling"]["dsmc"]
    assert t_h.count == t_d.count == 5
    p = res["paired"]["doubling"]
    assert abs(p.mean) < 3 * p.stderr, p
