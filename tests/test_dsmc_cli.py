"""The ``dsmc hcs`` command: outputs, metadata, bad input."""
from __future__ import annotations

import json

import numpy as np
import pytest

from dsmc.cli import main
from granhydro.output import read_csv


def test_hcs_command_writes_series_distribution_plots(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["hcs", "--alpha", "0.7", "--particles", "5000", "--collisions-per-particle", "45", "--seed", "3",
               "--out", str(out), "--no-progress"])
    assert rc == 0
    for name in ("hcs_timeseries.csv", "hcs_distribution.csv", "hcs_summary.json", "hcs_temperature.png",
                 "hcs_distribution.png", "case.toml", "run.json"):
        assert (out / name).stat().st_size > 0
    assert len(list((out / "checkpoints").glob("checkpoint_*.npz"))) == 1  # the final state
    cols, meta = read_csv(out / "hcs_timeseries.csv")
    assert meta["alpha"] == "0.7" and meta["closure"] == "carnahan_starling" and "units" in meta
    for k in ("time", "collisions_per_particle", "T", "a2", "a2_running_stderr", "tail_ratio"):
        assert k in cols
    # physical T follows Haff's law in collisions: ln T drops by the measured rate per collision
    summ = json.loads((out / "hcs_summary.json").read_text())["statistics"]
    inside = cols["scaling_regime"] == 1
    C, lnT = cols["collisions_per_particle"][inside], np.log(cols["T"][inside])
    slope = np.polyfit(C, lnT, 1)[0]
    assert -slope == pytest.approx(summ["cooling_rate_per_collision"]["mean"], rel=0.01)
    dist, _ = read_csv(out / "hcs_distribution.csv")
    c, phi = dist["c"], dist["phi"]
    dc = c[1] - c[0]
    assert np.sum(4 * np.pi * c**2 * phi) * dc == pytest.approx(1.0, abs=0.01)
    assert "a2 =" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args,word",
    [(["--alpha", "1.5"], "alpha"), (["--alpha", "0.5", "--phi", "0.7"], "phi"),
     (["--alpha", "0.5", "--particles", "5"], "particles"), (["--alpha", "0.5", "--step", "-1"], "step"),
     (["--alpha", "0.5", "--collisions-per-particle", "10", "--transient", "20"], "transient"),
     (["--alpha", "0.5", "--particles", "1000", "--collisions-per-particle", "8"], "collisions-per-particle = 8.0 is too short: need >= 42"),
     (["--alpha", "0.5", "--particles", "1000", "--collisions-per-particle", "1", "--transient", "0.5"],
      "collisions-per-particle = 1.0 is too short: need >= 32.5 = transient 0.5")],
)
def test_hcs_command_bad_input(tmp_path, capsys, args, word):
    out = tmp_path / "bad"
    rc = main(["hcs", *args, "--out", str(out), "--no-progress"])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and word in err[0]
    assert not out.exists()


def test_hcs_out_under_a_file_is_refused_before_work(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    rc = main(["hcs", "--alpha", "0.5", "--particles", "1000", "--collisions-per-particle", "50", "--out", str(f / "x"),
               "--no-progress"])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot be created" in err[0] and str(f / "x") in err[0]


def test_hcs_refuses_an_earlier_run_unless_force(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["hcs", "--alpha", "0.5", "--particles", "1000", "--collisions-per-particle", "42", "--out", str(out),
            "--no-progress", "--no-plots"]
    assert main(args) == 0
    (out / "notes.txt").write_text("mine")
    before = (out / "hcs_summary.json").read_text()
    capsys.readouterr()
    assert main(args + ["--seed", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "already holds a dsmc hcs run" in err[0] and "--force" in err[0]
    assert (out / "hcs_summary.json").read_text() == before
    assert main(args + ["--seed", "1", "--force"]) == 0
    assert (out / "hcs_summary.json").read_text() != before and (out / "notes.txt").read_text() == "mine"


def test_hcs_ctrl_c_writes_what_it_has_and_exits_130(tmp_path):
    """A real SIGINT to a `dsmc hcs` subprocess long before the 60 s periodic write."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    code = ("import sys; from dsmc.cli import main; sys.exit(main(['hcs', '--alpha', '0.7', '--particles', '2000', "
            f"'--collisions-per-particle', '1e6', '--out', {str(out)!r}, '--no-progress']))")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while not out.is_dir() and time.monotonic() - t0 < 60:  # the folder is claimed before the run starts
        time.sleep(0.1)
    time.sleep(3.0)  # well past 42 collisions per particle at N = 2000
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, (stdout, stderr)
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr
    lines = stdout.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("interrupted at ")
    summ = json.loads((out / "hcs_summary.json").read_text())
    assert summ["statistics"]["scaling_regime"]["to_collisions_per_particle"] > 42
    assert list((out / "checkpoints").glob("checkpoint_*.npz")) and not (out / "hcs_temperature.png").exists()
    assert f"continue with: dsmc hcs --restart {out}" in lines[0]
    assert not list(out.glob("*.tmp*")) and not list(out.glob(".*"))


RESTART_ARGS = ["hcs", "--alpha", "0.7", "--particles", "2000", "--collisions-per-particle", "45", "--seed", "3",
                "--no-progress", "--no-plots"]


def _last_checkpoint(out):
    from granhydro.output import load_checkpoint

    return load_checkpoint(sorted((out / "checkpoints").glob("checkpoint_*.npz"))[-1])


def test_hcs_restart_continues_the_run_bit_for_bit(tmp_path, capsys):
    """dsmc hcs stopped at step 150 (--max-steps; 15 collisions per particle, before the statistics have their
    samples) and continued with --restart gives byte for byte the outputs of the uninterrupted run with the
    same seed (time series, distribution, summary), and the same final state; the summary counts the combined
    run, the printed line only the restarted part."""
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(RESTART_ARGS + ["--out", str(a)]) == 0
    capsys.readouterr()
    assert main(RESTART_ARGS + ["--out", str(b), "--max-steps", "150"]) == 0
    line = capsys.readouterr().out.strip().splitlines()
    assert len(line) == 1 and line[0].startswith("stopped on max-steps at ") and "--restart" in line[0]
    _, meta_k = _last_checkpoint(b)
    assert meta_k["step"] == 150 and meta_k["reason"] == "end"
    assert main(["hcs", "--restart", str(b), "--no-progress", "--no-plots"]) == 0
    printed = capsys.readouterr().out.strip().splitlines()[-1]
    for name in ("hcs_timeseries.csv", "hcs_distribution.csv", "hcs_summary.json"):
        assert (b / name).read_bytes() == (a / name).read_bytes(), name
    (xa, ma), (xb, mb) = _last_checkpoint(a), _last_checkpoint(b)
    assert ma["step"] == mb["step"] and ma["rng_state"] == mb["rng_state"]
    for k in xa:
        np.testing.assert_array_equal(xa[k], xb[k])
    summ = json.loads((b / "hcs_summary.json").read_text())
    assert summ["collisions"] == ma["collisions"] and summ["steps"] == ma["step"]
    assert printed.startswith(f"{ma['collisions'] - meta_k['collisions']} collisions since the restart in ")


def test_hcs_restart_refuses_other_options_and_foreign_folders(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(RESTART_ARGS + ["--out", str(out), "--max-steps", "20"]) == 0
    before = sorted(p.name for p in (out / "checkpoints").iterdir())
    for extra, word in ((["--seed", "4"], "seed = 4 differs from the run's 3"),
                        (["--collisions-per-particle", "60"], "collisions-per-particle = 60.0 differs"),
                        (["--force"], "give only one of them")):
        capsys.readouterr()
        assert main(["hcs", "--restart", str(out), "--no-progress", *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and word in err[0], err
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == before
    other = tmp_path / "empty"
    other.mkdir()
    assert main(["hcs", "--restart", str(other), "--no-progress"]) == 2
    assert "not a dsmc hcs run folder" in capsys.readouterr().err


@pytest.mark.parametrize("opt", ["--particles", "--replicas"])
def test_an_option_of_zero_after_the_case_file_is_refused_not_dropped(tmp_path, capsys, opt):
    """Options may follow the case file; a value 0 there is the user's value (it was taken for 'not given' and the
    run went on with the case's), so it is refused like the same option before the case."""
    from dsmc.cli import main

    for args in (["run", "shear_mode_1d.toml", opt, "0"], ["run", opt, "0", "shear_mode_1d.toml"]):
        out = tmp_path / ("o" + str(len(args)) + opt)
        assert main(args + ["--out", str(out), "--no-progress"]) == 2
        assert not out.exists()
        assert "outside the valid range" in capsys.readouterr().err


def test_more_error_blocks_than_window_steps_is_said(tmp_path, capsys):
    from dsmc.cli import main

    assert main(["run", "shear_mode_1d.toml", "--out", str(tmp_path / "o"), "--no-progress", "dsmc.particles=2000",
                 "stop.scaled_time=0.5", "dsmc.window=0.25", "dsmc.blocks=16"]) == 0
    err = capsys.readouterr().err
    assert "dsmc.blocks = 16 is more than the 3 steps of a sampling window" in err and "blocks <= 3" in err
