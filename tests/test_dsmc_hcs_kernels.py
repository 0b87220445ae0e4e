"""The homogeneous scene on the one engine with either kernel: numpy (the reference) and numba (compiled)
give statistically the same gas; the kernel option is validated and recorded."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dsmc import compiled
from dsmc.cli import main
from dsmc.hcs import HCSConfig, HCSRun
from granhydro.output import read_csv
from granhydro.scene import DSMCKernel

needs_numba = pytest.mark.skipif(not compiled.available(),
                                 reason="numba is not importable: the compiled engine is not checked")


def _hcs_estimates(kernel: str, seed: int, N: int = 3000, C0: float = 5.0, C1: float = 40.0):
    sim = HCSRun(HCSConfig(alpha=0.5, particles=N, seed=seed, kernel=kernel, step=0.5))
    sim.run(C1)
    ser = sim.series()
    C, lnT, a2 = ser["collisions_per_particle"], ser["log_T"], ser["a2"]
    k = C >= C0
    slope = np.polyfit(C[k], lnT[k], 1)[0]  # d ln T / d(collisions per particle) = -2 zeta / omega
    omega = ser["d_collisions"][1:].sum() / ser["expected_collisions"][1:].sum()  # / Enskog-Maxwellian
    return -slope, a2[k].mean(), omega, sim.counters.violations


@needs_numba
def test_hcs_compiled_is_statistically_the_numpy_run():
    """The compiled stage draws its own candidates (not bitwise the numpy stream).  Cooling rate per
    collision, a2 and the collision frequency over 8 seeds each agree within 4 combined standard errors
    (and the errors are small enough to mean something)."""
    R = 8
    est = {k: np.array([_hcs_estimates(k, seed)[:3] for seed in range(R)]) for k in ("numpy", "numba")}
    # a2's spread over 8 seeds is itself uncertain: floor it with the measured noise model of
    # docs/accuracy.md, stderr(a2) = 1.4 / sqrt(N C) for one run of N particles over C collisions
    a2_model = 1.4 / math.sqrt(3000 * 35.0)
    for q, name in enumerate(("cooling rate per collision", "a2", "collision frequency ratio")):
        a, b = est["numpy"][:, q], est["numba"][:, q]
        va, vb = a.var(ddof=1), b.var(ddof=1)
        if q == 1:
            va, vb = max(va, a2_model ** 2), max(vb, a2_model ** 2)
        err = math.sqrt(va / a.size + vb / b.size)
        assert abs(a.mean() - b.mean()) < 4 * err, (name, a.mean(), b.mean(), err)
    zeta = est["numba"][:, 0]
    assert zeta.std(ddof=1) / math.sqrt(R) < 0.005 * zeta.mean()  # 0.5 %: resolves a kernel bias of ~2 %
    a2 = est["numba"][:, 1]
    assert a2.mean() > 0.03 and a2.std(ddof=1) / math.sqrt(R) < 0.01  # alpha = 0.5: a2 ~ +0.05, resolved


def test_kernel_option_validation(monkeypatch):
    with pytest.raises(ValueError, match="kernel"):
        HCSConfig(alpha=0.5, kernel="fortran")
    assert HCSConfig(alpha=0.5, kernel="numpy").kernel_used is DSMCKernel.NUMPY
    # pretend numba is missing: "numba" is a clear error, "auto" falls back to numpy
    monkeypatch.setattr(compiled, "_numba", None)
    monkeypatch.setattr(compiled, "_import_error", "ModuleNotFoundError: No module named 'numba'")
    with pytest.raises(ValueError, match=r"kernel = 'numba' needs the numba package.*granhydro\[fast\]"):
        HCSConfig(alpha=0.5, kernel="numba")
    cfg = HCSConfig(alpha=0.5, particles=500)
    assert cfg.kernel == "auto" and cfg.kernel_used is DSMCKernel.NUMPY
    assert HCSRun(cfg).kernel is DSMCKernel.NUMPY


def test_cli_kernel_numba_missing_is_usage_error(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(compiled, "_numba", None)
    monkeypatch.setattr(compiled, "_import_error", "ModuleNotFoundError: No module named 'numba'")
    out = tmp_path / "run"
    rc = main(["hcs", "--alpha", "0.7", "--particles", "500", "--collisions-per-particle", "5", "--kernel", "numba",
               "--out", str(out), "--no-progress", "--no-plots"])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "numba" in err[0]
    assert not out.exists()


@pytest.mark.parametrize("kernel", ["numpy", pytest.param("numba", marks=needs_numba)])
def test_cli_records_kernel(kernel, tmp_path):
    out = tmp_path / kernel
    rc = main(["hcs", "--alpha", "0.7", "--particles", "2000", "--collisions-per-particle", "34", "--transient", "1",
               "--seed", "2", "--kernel", kernel, "--out", str(out), "--no-progress", "--no-plots"])
    assert rc == 0
    _, meta = read_csv(out / "hcs_timeseries.csv")
    assert meta["kernel"] == kernel
    summ = json.loads((out / "hcs_summary.json").read_text())
    assert summ["metadata"]["kernel"] == kernel and summ["config"]["kernel"] == kernel
    if kernel == "numba":  # the compiler's version is recorded with the compiled kernel (and only there)
        import numba

        assert meta["numba"] == summ["metadata"]["numba"] == numba.__version__
    else:
        assert "numba" not in meta and "numba" not in summ["metadata"]
