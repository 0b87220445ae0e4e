"""``granhydro compare`` smoke test: one small shear-mode scene through both codes (2 x 4000 particles, s <= 5).

What is checked: compare.csv holds the rows and columns docs/dsmc_scenes.md documents, with run metadata; the
hydro rates match linear theory (the shear-mode rate within 1 %, Haff cooling within 1 %); the three PNGs exist.
The DSMC numbers are only required to be finite here (2 replicas are no statistics).
"""
from __future__ import annotations

import math

from granhydro.cli import main
from granhydro.hcs import zeta_star
from granhydro.output import read_csv


def test_compare_shear_mode_smoke(tmp_path, capsys):
    out = tmp_path / "cmp"
    rc = main(["compare", "shear_mode_1d.toml", "--particles", "4000", "--replicas", "2", "--out", str(out),
               "--no-progress", "initial.amplitude=0.1", "stop.scaled_time=5"])
    assert rc == 0, capsys.readouterr().err
    assert "seeded mode rate" in capsys.readouterr().out
    cols, meta = read_csv(out / "compare.csv")
    assert list(cols) == ["quantity", "linear_theory", "hydro", "dsmc", "dsmc_stderr"]
    assert list(cols["quantity"]) == ["mode_rate_per_nu_H", "dlnT_ds"]
    assert float(meta["alpha"]) == 0.9 and float(meta["phi"]) == 0.1 and meta["closure"] == "carnahan_starling"
    assert int(meta["replicas"]) == 2 and int(meta["particles"]) == 4000 and "units" in meta
    row = {q: {k: float(cols[k][i]) for k in cols if k != "quantity"} for i, q in enumerate(cols["quantity"])}
    mode, cool = row["mode_rate_per_nu_H"], row["dlnT_ds"]
    assert abs(mode["hydro"] / mode["linear_theory"] - 1) < 0.01, mode
    assert cool["linear_theory"] == -zeta_star(0.9)  # Haff's law, d ln T/ds = -zeta*
    assert abs(cool["hydro"] / cool["linear_theory"] - 1) < 0.01, cool
    assert math.isfinite(cool["dsmc"]) and math.isfinite(cool["dsmc_stderr"]) and math.isfinite(mode["dsmc"])
    for name in ("compare_mode.png", "compare_T.png", "compare_fields.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert (out / "hydro" / "diagnostics.csv").exists() and (out / "dsmc").is_dir()
