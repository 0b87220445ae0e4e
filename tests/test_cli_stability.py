"""`granhydro critical` and `granhydro dispersion`: JSON, CSV, plot, bad input."""
import json
import subprocess
import sys

import numpy as np
import pytest

from granhydro.cli import main
from granhydro.output import read_csv
from granhydro.stability import LinearHCS


def test_critical_json(capsys):
    assert main(["critical", "--alpha", "0.9", "--phi", "0.1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("alpha", "phi", "closure", "k_perp", "k_par", "L_perp_sigma", "L_par_sigma", "zeta_star", "units"):
        assert key in out
    lin = LinearHCS(0.9, 0.1)
    assert out["k_perp"] == pytest.approx(lin.k_perp, rel=1e-14)
    assert out["k_par"] == pytest.approx(lin.k_par, rel=1e-14)
    assert out["L_par_sigma"] == pytest.approx(2 * np.pi * lin.l / lin.k_par)
    assert out["closure"] == "carnahan_starling"


def test_critical_text_with_box(capsys):
    lin = LinearHCS(0.9, 0.1)
    L = 0.5 * (lin.L_perp_sigma + lin.L_par_sigma)  # shear-unstable, longitudinally stable
    assert main(["critical", "--alpha", "0.9", "--phi", "0.1", "--box", str(L)]) == 0
    out = capsys.readouterr().out
    assert "shear (vortex) instability" in out and "clustering" not in out
    assert main(["critical", "--alpha", "0.9", "--phi", "0.1", "--box", "10"]) == 0
    assert "linearly stable" in capsys.readouterr().out


def test_critical_elastic_json_has_no_infinity(capsys):
    assert main(["critical", "--alpha", "1", "--phi", "0.2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["k_perp"] == 0 and out["L_perp_sigma"] is None


def test_dispersion_csv_and_plot(tmp_path):
    csv, png = tmp_path / "d.csv", tmp_path / "d.png"
    assert main(["dispersion", "--alpha", "0.7", "--phi", "0.2", "--nk", "50", "--kmax", "1",
                 "--csv", str(csv), "--plot", str(png)]) == 0
    cols, meta = read_csv(csv)
    assert list(cols) == ["k", "shear", "long1_re", "long1_im", "long2_re", "long2_im", "long3_re", "long3_im"]
    assert meta["alpha"] == "0.7" and meta["closure"] == "carnahan_starling" and "units" in meta
    lin = LinearHCS(0.7, 0.2)
    np.testing.assert_allclose(cols["k"], np.linspace(0, 1, 50))
    np.testing.assert_allclose(cols["shear"], lin.shear(cols["k"]), rtol=1e-12, atol=1e-15)
    re = np.stack([cols[f"long{j}_re"] for j in (1, 2, 3)], axis=1)
    assert np.all(np.diff(re, axis=1) <= 1e-12)  # sorted by real part, largest first
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["critical", "--alpha", "1.5", "--phi", "0.1"], "alpha = 1.5"),
        (["critical", "--alpha", "0.9", "--phi", "0.7"], "phi = 0.7"),
        (["critical", "--alpha", "0.9", "--phi", "0.1", "--closure", "nope"], "closure = 'nope'"),
        (["critical", "--alpha", "0.9", "--phi", "0.1", "--box", "-3"], "box = -3"),
        (["dispersion", "--alpha", "0.9", "--phi", "0.1", "--nk", "1"], "--nk = 1"),
        (["dispersion", "--alpha", "0.9", "--phi", "0.1", "--kmax", "-1"], "--kmax = -1"),
    ],
)
def test_bad_input_exit_2_one_line(argv, needle, capsys, tmp_path):
    argv = argv + ["--csv", str(tmp_path / "x.csv")] if argv[0] == "dispersion" else argv
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1
    assert not (tmp_path / "x.csv").exists()


def test_argparse_errors_are_one_line():
    r = subprocess.run([sys.executable, "-m", "granhydro.cli", "critical", "--alpha", "x", "--phi", "0.1"],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "invalid float value" in r.stderr


@pytest.mark.parametrize("opt,name", [("--csv", "x.csv"), ("--plot", "x.png")])
def test_dispersion_refuses_a_missing_folder_and_creates_none(opt, name, capsys, tmp_path):
    target = tmp_path / "nonexistent" / "dir" / name
    assert main(["dispersion", "--alpha", "0.9", "--phi", "0.1", opt, str(target)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{opt} '{target}'" in err and "does not exist" in err
    assert not (tmp_path / "nonexistent").exists()


def test_output_piped_into_head_ends_quietly():
    """``granhydro dispersion ... | head -1``: the closed pipe is not an error of the command (no traceback, exit 0)."""
    import shlex
    import subprocess
    import sys

    cmd = f"{shlex.quote(sys.executable)} -m granhydro.cli dispersion --alpha 0.9 --phi 0.1 --nk 4000 | head -1"
    r = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], capture_output=True, text=True)
    assert r.stdout.startswith("k,") and "Traceback" not in r.stderr and "BrokenPipe" not in r.stderr, r.stderr
    assert r.returncode == 0
