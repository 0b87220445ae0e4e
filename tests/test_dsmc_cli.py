"""The ``dsmc hcs`` command: outputs, metadata, bad input."""
from __future__ import annotations

import json

import numpy as np
import pytest

from dsmc.cli import main
from granhydro.output import read_csv


def test_hcs_command_writes_series_distribution_plots(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["hcs", "--alpha", "0.7", "--particles", "5000", "--collisions-per-particle", "40", "--seed", "3",
               "--out", str(out), "--no-progress"])
    assert rc == 0
    for name in ("hcs_timeseries.csv", "hcs_distribution.csv", "hcs_summary.json", "hcs_temperature.png",
                 "hcs_distribution.png", "hcs_state.npz"):
        assert (out / name).stat().st_size > 0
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
     (["--alpha", "0.5", "--collisions-per-particle", "10", "--transient", "20"], "transient")],
)
def test_hcs_command_bad_input(tmp_path, capsys, args, word):
    out = tmp_path / "bad"
    rc = main(["hcs", *args, "--out", str(out), "--no-progress"])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and word in err[0]
    assert not out.exists()
