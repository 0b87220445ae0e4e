"""`granhydro plot` and `granhydro render` on synthetic run folders."""
from __future__ import annotations

import math

import numpy as np
import pytest

from granhydro.cliutil import dispatch
from granhydro.commands.plot import haff_temperature, linear_theory_amplitude
from granhydro.hcs import HCS
from granhydro.output import write_csv
from output_synth import ALPHA, CLOSURE, PHI, make_run

MODULES = ["granhydro.commands.plot", "granhydro.commands.render"]


def cli(*argv):
    return dispatch("granhydro", "test", MODULES, list(map(str, argv)))


def png_image(path):
    import matplotlib.image as mpimg

    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    return img


def test_haff_and_linear_theory_curves_match_independent_formulas():
    h = HCS(alpha=ALPHA, phi=PHI, T0=1.0, closure=CLOSURE)
    t = np.linspace(0, 50, 11)
    np.testing.assert_allclose(haff_temperature(t, 1.0, h.t0), h.temperature(t), rtol=1e-13)
    assert np.all(haff_temperature(t, 2.0, math.inf) == 2.0)  # elastic: no cooling
    s = np.array([1.0, 2.0, 4.0])
    np.testing.assert_allclose(linear_theory_amplitude(s, 1.0, 1e-3, 0.3), 1e-3 * np.exp(0.3 * (s - 1.0)), rtol=0)


def test_plot_writes_all_pngs_for_a_complete_run(tmp_path, capsys):
    make_run(tmp_path)
    assert cli("plot", tmp_path) == 0
    names = sorted(p.name for p in (tmp_path / "plots").iterdir())
    assert names == ["density.png", "flow_energy.png", "haff.png", "modes.png"]
    for p in (tmp_path / "plots").iterdir():
        img = png_image(p)
        assert np.std(img[..., :3]) > 0.01  # not blank
    out = capsys.readouterr().out
    assert "note" not in out


def test_plot_skips_what_the_columns_do_not_allow(tmp_path, capsys):
    write_csv(tmp_path / "diagnostics.csv", {"step": [0, 1, 2], "time": [0.0, 0.5, 1.0], "n_max": [1.0, 1.1, 1.3]},
              meta={"alpha": 0.9})
    assert cli("plot", tmp_path, "--out", tmp_path / "pics") == 0
    assert sorted(p.name for p in (tmp_path / "pics").iterdir()) == ["density.png"]
    out = capsys.readouterr().out
    assert "flow_energy.png skipped" in out and "haff.png skipped" in out and "modes.png skipped" in out


def test_plot_bad_input_exit_2_one_line_nothing_written(tmp_path, capsys):
    assert cli("plot", tmp_path / "missing") == 2
    assert cli("plot", tmp_path) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "diagnostics.csv not found" in err[1]
    assert list(tmp_path.iterdir()) == []


def test_render_last_and_nearest_time_offscreen(tmp_path, capsys):
    make_run(tmp_path, steps=8, vtk_every_steps=4)  # snapshots at steps 0, 4, 8
    assert cli("render", tmp_path) == 0
    p = tmp_path / "render_phi_000000008.png"
    img = png_image(p)
    assert img.shape[:2] == (800, 1000)
    colours = np.unique(np.round(img[..., :3].reshape(-1, 3) * 255).astype(int), axis=0)
    assert len(colours) > 50  # the colour map was drawn
    from granhydro.output import PVDSeries

    e4 = PVDSeries.read(tmp_path / "fields.pvd")[1]
    assert cli("render", tmp_path, "--field", "U", "--time", e4.time * 1.01, "--size", "400x300") == 0
    assert png_image(tmp_path / "render_U_000000004.png").shape[:2] == (300, 400)
    assert cli("render", tmp_path, "--field", "theta", "--time", 0.9, "--scaled", "--out", tmp_path / "s.png") == 0
    assert (tmp_path / "s.png").exists()  # scaled time 0.9 is nearest to the step-4 snapshot (s = 1.0)


@pytest.mark.parametrize("argv,match", [
    (["--field", "nope"], "--field 'nope' is not in"),
    (["--time", "soon"], "--time 'soon' must be 'last' or a number"),
    (["--size", "big"], "--size 'big' must be WIDTHxHEIGHT"),
    (["--out", "x.jpg"], "--out 'x.jpg' must end in .png"),
])
def test_render_bad_input(tmp_path, capsys, argv, match):
    make_run(tmp_path, steps=4)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert cli("render", tmp_path, *argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before
