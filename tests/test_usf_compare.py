"""``granhydro compare`` on a uniform-shear scene (granhydro.driven.usf_compare): every level, CSV/PNG/table.

Physics checks on the compare's own output (fixed seeds): the NS column is the NS steady a* (the ODE has relaxed),
the kinetic-model column is its exact steady state, the Grad column is Grad's, and the DSMC a* and N1* agree with
Grad's within 3 standard errors plus Grad's 2.5 % truncation allowance (tests/test_usf_grad.py).
"""
import csv
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("numba")

ROOT = Path(__file__).resolve().parents[1]
DILUTE = str(ROOT / "cases" / "usf_dilute.toml")
DENSE = str(ROOT / "cases" / "usf_dense.toml")
EXE = [sys.executable, "-m", "granhydro.cli", "compare"]


def _table(path):
    rows = [r for r in csv.reader(l for l in open(path) if not l.startswith("#"))]
    head = rows[0]
    return {r[0]: dict(zip(head[1:], map(float, r[1:]))) for r in rows[1:]}


def test_usf_compare_dilute(tmp_path):
    from granhydro.driven.usf_grad import grad_steady
    from granhydro.driven.usf_theory import kinetic_model_steady, navier_stokes_steady

    out = tmp_path / "cmp"
    r = subprocess.run(EXE + [DILUTE, "--out", str(out), "--no-progress", "--particles", "2000", "--replicas", "2",
                              "stop.scaled_time=90"], capture_output=True, text=True, env={"MPLBACKEND": "Agg",
                              "FIPY_SOLVERS": "scipy", "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    for name in ("usf_compare.csv", "usf_transient.csv", "usf_compare.png"):
        assert (out / name).exists(), name
    assert "a_star" in r.stdout and "dsmc_stderr" in r.stdout
    t = _table(out / "usf_compare.csv")
    a = t["a_star"]
    assert a["navier_stokes"] == pytest.approx(navier_stokes_steady(0.9, 0.01, "boltzmann").a_star, rel=1e-3)
    assert a["kinetic_model"] == pytest.approx(kinetic_model_steady(0.9, 0.01, "boltzmann").a_star, rel=1e-12)
    g = grad_steady(0.9)
    assert a["grad"] == pytest.approx(g.a_star, rel=1e-12) and t["N1"]["grad"] == pytest.approx(g.N1, rel=1e-12)
    assert abs(a["dsmc"] - g.a_star) <= 3 * a["dsmc_stderr"] + 0.025 * g.a_star, a
    n1 = t["N1"]
    assert abs(n1["dsmc"] - g.N1) <= 3 * n1["dsmc_stderr"] + 0.025 * g.N1, n1
    assert t["N1"]["navier_stokes"] == 0.0 and a["dsmc_stderr"] > 0
    meta = open(out / "usf_compare.csv").read()
    assert "alpha = 0.9" in meta and "closure" in meta and "units" in meta
    tr = _table(out / "usf_transient.csv")
    assert len(tr) > 100


@pytest.mark.parametrize("extra,word", [(["--kinetic"], "--kinetic"), (["drive.thermostat=true"], "drive.thermostat"),
                                        (["material.transport=\"enskog\""], "material.transport")])
def test_usf_compare_bad_input(tmp_path, extra, word):
    out = tmp_path / "bad"
    r = subprocess.run(EXE + [DENSE, "--out", str(out), "--no-progress"] + extra, capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    assert word in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()
