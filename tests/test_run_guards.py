"""What a new user tripped over (issue 14): file modes, --force and foreign folders, the empty scene's defaults,
a box unit changed without its length, the progress setting and bar, one interface for case names, restart and
misspelt keys, the wall-clock checkpoint.  Small runs (8-16^2 cells, a few steps) except the empty scene itself."""
from __future__ import annotations

import os
import stat

import pytest

from granhydro.cli import main
from granhydro.output import read_csv
from granhydro.output.checkpoint import list_checkpoints, load_checkpoint
from granhydro.run.preflight import length_unit_problem, resolution_warnings
from granhydro.scene import load_scene
from granhydro.solver import build

TINY = ["default_cluster_2d.toml", "domain.cells=8", "stop.max_steps=3", "--no-progress"]


def _files(root):
    return sorted(p for p in root.rglob("*") if p.is_file())


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o027, 0o640)])
def test_output_files_honour_the_umask(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        assert main(["run", *TINY, "output.checkpoint_every=1", "--out", str(tmp_path / "o")]) == 0
    finally:
        os.umask(old)
    files = _files(tmp_path / "o")
    assert {"case.toml", "run.json", "diagnostics.csv", "fields.pvd"} <= {p.name for p in files}
    assert any(p.suffix == ".npz" for p in files) and any(p.suffix == ".vtr" for p in files)
    assert {p.name: oct(stat.S_IMODE(p.stat().st_mode)) for p in files} == {p.name: oct(mode) for p in files}


def test_force_removes_only_what_the_run_wrote(tmp_path):
    out = tmp_path / "o"
    assert main(["run", *TINY, "--out", str(out)]) == 0
    (out / "plots").mkdir()
    (out / "plots" / "flow_energy.png").write_bytes(b"png of granhydro plot")
    (out / "plots" / "sketch.png").write_bytes(b"the user's own")
    (out / "notes.txt").write_text("the user's notes")
    assert main(["run", *TINY, "--out", str(out)]) == 2  # holds a run: refused without --force
    assert main(["run", *TINY, "stop.max_steps=2", "--out", str(out), "--force"]) == 0
    assert not (out / "plots" / "flow_energy.png").exists()
    assert (out / "plots" / "sketch.png").read_bytes() == b"the user's own"
    assert (out / "notes.txt").read_text() == "the user's notes"
    assert read_csv(out / "diagnostics.csv")[0]["step"].tolist() == [0, 2]  # the new run's, not the old one's


def test_force_knows_every_plot_granhydro_plot_writes():
    from granhydro.commands.plot import PLOTS
    from granhydro.output.checkpoint import OUTPUT_DIRS

    assert set(OUTPUT_DIRS["plots"]) == {f"{name}.png" for name in PLOTS}


def test_out_refuses_a_foreign_non_empty_folder(tmp_path, capsys):
    out = tmp_path / "thesis"
    out.mkdir()
    (out / "thesis.tex").write_text("\\documentclass{article}")
    assert main(["run", *TINY, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not empty (thesis.tex, ...) and holds no run" in err[0] and "--force" in err[0]
    assert [p.name for p in out.iterdir()] == ["thesis.tex"]  # nothing written
    assert main(["run", *TINY, "--out", str(out), "--force"]) == 0
    assert (out / "thesis.tex").exists() and (out / "diagnostics.csv").exists()


def test_the_empty_scene_is_a_run_that_works(tmp_path, capsys):
    """The built-in defaults (an empty case file): the run clusters and stops on stop.max_phi (default 0.45)
    before the late stage, where the default 2.5 l cells gave T < 0 at s = 176 (max phi 0.47)."""
    case = tmp_path / "empty.toml"
    case.write_text("")
    out = tmp_path / "o"
    assert main(["run", str(case), "--out", str(out), "--no-progress"]) == 0
    assert "stopped on max_phi" in capsys.readouterr().out
    cols, _ = read_csv(out / "diagnostics.csv")
    assert cols["max_phi"][-1] >= 0.45 and cols["max_phi"][0] == pytest.approx(0.1, rel=1e-6)  # it did cluster
    assert cols["min_n"].min() > 0 and cols["mean_T"].min() > 0
    assert load_checkpoint(list_checkpoints(out)[-1][1])[1]["reason"] == "end"


def test_a_unit_changed_without_its_length_is_refused_with_the_cost(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["run", "default_cluster_2d.toml", "domain.length_unit=sigma", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "domain.length_unit=sigma changes the unit (was L_max) but domain.length = 3.0 stays" in err[0]
    assert "4096 cells of 0.0" in err[0] and "steps" in err[0]  # the cost of what was asked
    assert not out.exists()
    assert length_unit_problem({"domain": {"length_unit": "l"}}) is not None  # the default 4 in l
    assert length_unit_problem({"domain": {"length_unit": "l", "length": 60}}) is None
    assert length_unit_problem({"domain": {"length": 3}}, ["domain.length_unit=sigma", "domain.length=50"]) is None
    assert length_unit_problem({"domain": {"length_unit": "sigma"}}, ["domain.length_unit=sigma"]) is not None


def test_cells_far_below_l_are_warned_with_the_cost():
    fine = build(load_scene("default_cluster_2d.toml", ["domain.length_unit=sigma", "domain.length=3"]))
    (w,) = resolution_warnings(fine)
    assert "far below the mean free path" in w and "steps" in w and "granhydro advise" in w
    assert resolution_warnings(build(load_scene("default_cluster_2d.toml"))) == []


def test_output_progress_false_is_honoured_and_the_bar_names_the_stop(tmp_path, capsys):
    assert main(["run", *TINY[:-1], "output.progress=false", "--out", str(tmp_path / "a")]) == 0
    assert "stop at" not in capsys.readouterr().err
    assert main(["run", *TINY[:-1], "--out", str(tmp_path / "b")]) == 0
    assert "stop at steps 3/3" in capsys.readouterr().err


def test_sweep_takes_packaged_case_names_and_misspelt_keys_get_the_closest(tmp_path, capsys):
    assert main(["sweep", "shear_mode_1d.toml", "--vary", "alpha=0.5,0.6", "--runner", "linear", "--dry-run",
                 "--out", str(tmp_path / "s")]) == 0
    assert main(["sweep", "shear_mode_1d.toml", "--vary", "alfa=0.5,0.6", "--runner", "linear",
                 "--out", str(tmp_path / "t")]) == 2
    assert "'alfa' is not a key of the case file nor a scene key (did you mean material.alpha?)" in capsys.readouterr().err
    assert main(["run", *TINY, "material.alfa=0.5", "--out", str(tmp_path / "r")]) == 2
    assert "material.alfa is not a known key (did you mean material.alpha?)" in capsys.readouterr().err


def test_restart_takes_the_folder_in_either_form(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["run", *TINY, "--out", str(out)]) == 0
    assert main(["run", "--restart", str(out), "material.alpha=0.8", "--no-progress"]) == 2  # another case: refused
    assert "different case" in capsys.readouterr().err
    assert main(["run", "--restart", str(out), "--out", str(tmp_path / "x"), "--no-progress"]) == 2
    assert "differs from --restart" in capsys.readouterr().err
    assert main(["run", "--restart", str(out), "--no-progress"]) == 0  # max_steps counts per call: 3 more
    assert main(["run", "--restart", "--out", str(out), "--no-progress"]) == 0
    assert load_checkpoint(list_checkpoints(out)[-1][1])[1]["step"] == 9


def test_wall_clock_checkpoints(tmp_path):
    """output.checkpoint_wall: a checkpoint whenever that many seconds have passed (here: every step)."""
    out = tmp_path / "o"
    assert main(["run", *TINY, "stop.max_steps=4", "output.checkpoint_wall=1e-9", "--out", str(out)]) == 0
    cks = list_checkpoints(out)
    assert [s for s, _ in cks] == [3, 4]  # keep = 2
    assert load_checkpoint(cks[0][1])[1]["reason"] == "interval"
