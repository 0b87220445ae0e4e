"""The ``granhydro sweep`` command and the shared --replicas/--scheduler/--workers options."""
import argparse
import json
import sys
import tomllib

import pytest

from granhydro.cli import main
from granhydro.cliutil import OneLineParser, UsageError
from granhydro.output import read_csv
from granhydro.stability import LinearHCS
from granhydro.sweep import add_distributed_options, client_from_args, dask_client

CASE = """# a cluster case
[material]
alpha = 0.9
phi = 0.1
closure = "carnahan_starling"

[box]
L = 40.0
"""


@pytest.fixture
def case(tmp_path):
    p = tmp_path / "hcs.toml"
    p.write_text(CASE)
    return p


def test_sweep_serial_end_to_end(case, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["sweep", str(case), "--vary", "alpha=0.5,0.7", "--vary", "box.L=30,80", "--workers", "0", "--out", str(out),
            "--runner", "linear"]
    assert main(argv) == 0
    names = ["alpha=0.5_box.L=30", "alpha=0.5_box.L=80", "alpha=0.7_box.L=30", "alpha=0.7_box.L=80"]
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == names
    c = tomllib.loads((out / "alpha=0.7_box.L=80" / "case.toml").read_text())
    assert c["material"]["alpha"] == 0.7 and c["box"]["L"] == 80 and c["material"]["phi"] == 0.1
    cols, meta = read_csv(out / "summary.csv")
    assert list(cols["case"]) == names and set(cols["status"]) == {"done"}
    for i in range(4):
        # the overrides reached the runner: its rates are those of this row's (alpha, L)
        b = LinearHCS(cols["alpha"][i], 0.1).box(cols["box.L"][i])
        assert cols["shear_rate"][i] == pytest.approx(b["shear_rate"], rel=1e-12)
        assert cols["longitudinal_rate"][i] == pytest.approx(b["longitudinal_rate"], rel=1e-12)
        assert cols["theory_k_min"][i] == pytest.approx(b["k_min"], rel=1e-12)
    assert cols["L_sigma"].tolist() == [30.0, 80.0, 30.0, 80.0]
    assert meta["closure"] == "carnahan_starling" and "sigma" in meta["units"]
    assert (out / "summary.png").exists()
    assert "4 ran, 0 already complete, 0 failed" in capsys.readouterr().out
    # a rerun runs nothing
    assert main(argv) == 0
    assert "0 ran, 4 already complete" in capsys.readouterr().out
    # dry run lists the state of each case
    (out / names[1] / "DONE.json").unlink()
    assert main(argv + ["--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].split()[0] == "partial" and lines[0].split()[0] == "complete"


@pytest.mark.parametrize(
    "extra, msg",
    [
        (["--vary", "alpha=0.5:0.9"], "exactly three parts"),
        (["--vary", "alpha=0.5,1.5"], "case alpha=1.5: alpha = 1.5"),
        (["--vary", "phi=0.1,0.7"], "phi"),
        (["--vary", "alpha=0.5", "--runner", "nope"], "invalid choice"),
        (["--vary", "alpha=0.5", "--runner", "solver"], "box is not a known section"),
        (["--vary", "alpha=0.5", "--workers", "-1"], "valid range"),
        (["--vary", "alpha=0.5", "--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"], "not allowed with"),
        ([], "--vary"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(case, tmp_path, capsys, extra, msg):
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as e:
        rc = main(["sweep", str(case), "--out", str(out), "--runner", "linear", *extra])
        raise SystemExit(rc)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert msg in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_missing_case_file(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "nope.toml"), "--vary", "alpha=0.5", "--workers", "0"]) == 2
    assert "nope.toml" in capsys.readouterr().err


def flaky_runner(case_text, outdir):
    alpha = tomllib.loads(case_text)["material"]["alpha"]
    if alpha > 0.75:
        raise ArithmeticError(f"time step collapsed at alpha = {alpha}")
    return {"x": alpha}


def test_failed_cases_are_reported_and_give_exit_1(case, tmp_path, capsys, monkeypatch):
    from granhydro.sweep import runners

    monkeypatch.setitem(runners.RUNNERS, "flaky", f"{__name__}:flaky_runner")
    out = tmp_path / "o"
    rc = main(["sweep", str(case), "--vary", "alpha=0.6,0.8", "--runner", "flaky", "--workers", "0", "--out", str(out)])
    assert rc == 1
    cap = capsys.readouterr()
    assert "1 ran, 0 already complete, 1 failed" in cap.out
    assert "FAILED alpha=0.8: ArithmeticError: time step collapsed at alpha = 0.8" in cap.err
    assert json.loads((out / "alpha=0.8" / "FAILED.json").read_text())["error"].startswith("ArithmeticError")
    cols, _ = read_csv(out / "summary.csv")
    assert list(cols["status"]) == ["done", "failed"] and cols["x"][0] == 0.6


def test_case_without_box_gives_critical_wavenumbers(tmp_path, capsys):
    p = tmp_path / "nobox.toml"
    p.write_text("[material]\nalpha = 0.9\nphi = 0.1\n")  # no box side: rates need one, k_perp/k_par not
    assert main(["sweep", str(p), "--vary", "alpha=0.6,0.8", "--workers", "0", "--out", str(tmp_path / "o"),
                 "--runner", "linear"]) == 0
    cols, _ = read_csv(tmp_path / "o" / "summary.csv")
    assert cols["k_perp"][0] == pytest.approx(LinearHCS(0.6, 0.1).k_perp, rel=1e-12)


def _parse(argv):
    p = OneLineParser(prog="dsmc hcs")
    p.add_argument("--seed", type=int, default=0)
    add_distributed_options(p)
    return p.parse_args(argv)


def test_distributed_options(capsys):
    a = _parse([])
    assert (a.replicas, a.scheduler, a.workers) == (1, None, None)
    a = _parse(["--replicas", "8", "--workers", "2"])
    assert (a.replicas, a.workers) == (8, 2)
    assert _parse(["--scheduler", "tcp://10.0.0.1:8786"]).scheduler == "tcp://10.0.0.1:8786"
    for bad, why in ((["--replicas", "0"], "integer >= 1"), (["--workers", "x"], "integer >= 0"),
                     (["--workers", "1", "--scheduler", "tcp://h:1"], "not allowed with")):
        with pytest.raises(SystemExit) as e:
            _parse(bad)
        assert e.value.code == 2 and why in capsys.readouterr().err
    # one replica and no option: in-process, no cluster started
    with client_from_args(_parse([]), tasks=1) as c:
        assert c is None
    with client_from_args(_parse(["--workers", "0", "--replicas", "4"]), tasks=4) as c:
        assert c is None


def test_missing_dask_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    with pytest.raises(UsageError, match=r"pip install 'granhydro\[dask\]'"):
        with dask_client(workers=2):
            pass
    with dask_client(workers=0) as c:  # in-process needs no dask
        assert c is None


SHEAR = """[material]
alpha = 0.9
phi = 0.1
[domain]
dimension = 1
length = 2.0
length_unit = "L_perp"
cells = 32
[initial]
kind = "shear"
amplitude = 1e-3
[stop]
scaled_time = 30.0
[output]
diagnostics_every = 1
vtk = false
"""


def test_solver_sweep_measures_the_shear_rate_of_linear_theory(tmp_path, capsys):
    case = tmp_path / "shear.toml"
    case.write_text(SHEAR)
    out = tmp_path / "out"
    rc = main(["sweep", str(case), "--vary", "material.alpha=0.7,0.9", "--vary", "domain.length=1.5,3",
               "--workers", "0", "--out", str(out)])
    assert rc == 0
    cols, meta = read_csv(out / "summary.csv")
    assert meta["sweep_runner"] == "solver" and list(cols["status"]) == ["done"] * 4
    for i in range(4):
        lin = LinearHCS(cols["material.alpha"][i], 0.1)
        k = lin.k_perp / cols["domain.length"][i]  # length in units of L_perp = 2 pi l / k_perp
        assert cols["theory_shear_rate"][i] == pytest.approx(lin.shear(k), rel=1e-10)
        # 32 cells: the discretisation error of the rate is below 1 % (granhydro's own solver tests)
        assert cols["shear_rate"][i] == pytest.approx(lin.shear(k), rel=1e-2)
    assert cols["final_max_phi"].tolist() == pytest.approx([0.1] * 4, rel=1e-9)  # a shear mode leaves n uniform
    d = out / "material.alpha=0.7_domain.length=3"
    assert (d / "diagnostics.csv").exists() and (d / "DONE.json").exists()
    assert "alpha = 0.7" in (d / "case.toml").read_text()  # the solver's fully resolved scene


def test_solver_sweep_rejects_a_bad_scene_value_before_any_work(tmp_path, capsys):
    case = tmp_path / "shear.toml"
    case.write_text(SHEAR)
    out = tmp_path / "out"
    assert main(["sweep", str(case), "--vary", "material.alpha=0.9,1.5", "--workers", "0", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "case material.alpha=1.5: material.alpha = 1.5 is outside the valid range" in err
    assert not out.exists()


def test_fixed_overrides_after_the_case_apply_to_every_case(case, tmp_path, capsys):
    """``granhydro sweep CASE --vary alpha=... box.L=60``: the override (after the case, among the options, as in the
    other commands) is in every resolved case; --vary given before and after the case add up."""
    out = tmp_path / "out"
    argv = ["sweep", "--vary", "alpha=0.5,0.7", str(case), "box.L=60", "--vary", "phi=0.05", "--workers", "0",
            "--out", str(out), "--runner", "linear", "--no-plot"]
    assert main(argv) == 0
    cases = sorted(out.glob("*/case.toml"))
    assert len(cases) == 2
    for p in cases:
        c = tomllib.loads(p.read_text())
        assert c["box"]["L"] == 60 and c["material"]["phi"] == 0.05 and c["material"]["alpha"] in (0.5, 0.7)
    capsys.readouterr()
    assert main(["sweep", str(case), "--vary", "alpha=0.5", "nodot", "--out", str(tmp_path / "b"), "--workers", "0"]) == 2
    assert "not an override" in capsys.readouterr().err
    assert main(["sweep", str(case), "--vary", "alpha=0.5", "phi=0.2", "--out", str(tmp_path / "b"), "--workers", "0"]) == 2
    err = capsys.readouterr().err
    assert "override 'phi=0.2' must look like section.key=value" in err and "--vary" not in err
