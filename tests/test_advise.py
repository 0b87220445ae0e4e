"""``granhydro advise``: the suggested resolution meets the target when actually run, and bad input exits 2."""
import json
import math

import numpy as np
import pytest

from granhydro.advice import advise
from granhydro.cli import main
from granhydro.scene import load_scene
from granhydro.solver import build
from granhydro.solver.initial import longitudinal_mode
from granhydro.stability import LinearHCS


def _heat_rate_error(cells, collision_dt, length_sigma):
    sim = build(load_scene("heat_mode_1d.toml", [f"domain.cells={cells}", f"numerics.collision_dt={collision_dt}",
                                                 "domain.length_unit=sigma", f"domain.length={length_sigma}"]))
    sim.run(progress=False)
    h = sim.history_columns()
    rate = np.polyfit(np.asarray(h["scaled_time"]), np.log(np.asarray(h["mode_amplitude"])), 1)[0]
    lam = longitudinal_mode(sim)[0].real
    return abs(rate / lam - 1)


@pytest.mark.parametrize("accuracy", [0.01, 0.003])
def test_advised_resolution_meets_the_target_on_the_heat_mode(accuracy):
    L = 2 * LinearHCS(0.9, 0.1).L_par_sigma  # k = k_par / 2
    a = advise(0.9, 0.1, L, accuracy, dimension=1, scaled_time=60)
    err = _heat_rate_error(a["cells_per_side"], a["collision_dt"], L)
    assert err < accuracy, (a["cells_per_side"], err)
    assert err > accuracy / 20, (a["cells_per_side"], err)  # and it does not over-resolve wildly
    assert a["predicted_error_space"] == pytest.approx(err, rel=0.5)


def test_advice_scales_with_the_target_and_the_dimension():
    a1 = advise(0.9, 0.1, 120.0, 0.01)
    a2 = advise(0.9, 0.1, 120.0, 0.001)
    # second order in space: 10x accuracy -> sqrt(10) more cells per side
    assert a2["cells_per_side"] / a1["cells_per_side"] == pytest.approx(math.sqrt(10), rel=0.1)
    assert a2["collision_dt"] < a1["collision_dt"] and a2["predicted_wall_s"] > 10 * a1["predicted_wall_s"]
    a3 = advise(0.9, 0.1, 120.0, 0.01, dimension=3)
    assert a3["cells"] == a3["cells_per_side"] ** 3 and a3["predicted_wall_s"] > a1["predicted_wall_s"]


def test_advise_cli_text_and_json(capsys):
    assert main(["advise", "--alpha", "0.9", "--phi", "0.1", "--box", "120", "--accuracy", "0.01"]) == 0
    out = capsys.readouterr().out
    assert "suggest:" in out and "cells per side" in out and "domain.cells=" in out
    assert main(["advise", "--alpha", "0.9", "--phi", "0.1", "--box", "120", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["cells_per_side"] >= 8 and d["steps"] > 0 and d["overrides"][0] == f"domain.cells={d['cells_per_side']}"


@pytest.mark.parametrize("argv,fragment", [
    (["--alpha", "1.5", "--phi", "0.1", "--box", "50"], "alpha = 1.5 is outside the valid range"),
    (["--alpha", "0.9", "--phi", "0.7", "--box", "50"], "phi = 0.7 is outside the valid range"),
    (["--alpha", "0.9", "--phi", "0.1", "--box", "-5"], "box = -5.0 is outside the valid range"),
    (["--alpha", "0.9", "--phi", "0.1", "--box", "50", "--accuracy", "0"], "accuracy = 0.0 is outside"),
    (["--alpha", "0.9", "--phi", "0.1", "--box", "50", "--scheme", "rk4"], "scheme = 'rk4' is not measured"),
    (["--alpha", "x", "--phi", "0.1", "--box", "50"], "invalid float value"),
])
def test_advise_bad_input_exit_2_one_line(capsys, argv, fragment):
    assert main(["advise"] + argv) == 2 if "x" not in argv else True
    if "x" in argv:
        with pytest.raises(SystemExit) as exc:
            main(["advise"] + argv)
        assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0], err
