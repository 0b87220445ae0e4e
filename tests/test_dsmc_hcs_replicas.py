"""`dsmc hcs --replicas R`: the ensemble equals the replicas run alone with the same seeds."""
import json

import numpy as np
import pytest

from dsmc.cli import main

ARGS = ["hcs", "--alpha", "0.7", "--particles", "2000", "--collisions-per-particle", "42",
        "--transient", "10", "--no-plots", "--no-progress"]
KEYS = ("a2", "tail_ratio_3v0", "cooling_rate_per_collision", "collision_frequency_ratio")


def _alone(tmp_path, seed):
    out = tmp_path / f"alone_{seed}"
    assert main(ARGS + ["--seed", str(seed), "--out", str(out)]) == 0
    st = json.loads((out / "hcs_summary.json").read_text())["statistics"]
    return {k: st[k]["mean"] for k in KEYS}


@pytest.mark.parametrize("workers", ["0", "2"])
def test_ensemble_mean_and_stderr_equal_replicas_run_alone(tmp_path, workers, capsys):
    out = tmp_path / f"ens_{workers}"
    assert main(ARGS + ["--seed", "5", "--replicas", "3", "--workers", workers, "--out", str(out)]) == 0
    ens = json.loads((out / "ensemble.json").read_text())
    alone = [_alone(tmp_path, s) for s in (5, 6, 7)]
    for k in KEYS:
        vals = np.array([a[k] for a in alone])
        assert ens["mean"][k] == vals.mean()  # bitwise: same seeds, same stream, same arithmetic
        assert ens["stderr"][k] == pytest.approx(vals.std(ddof=1) / np.sqrt(3), rel=1e-12)
    assert [r["seed"] for r in ens["replicas"]] == [5, 6, 7]
    assert (out / "replica_6" / "hcs_timeseries.csv").exists()
    head = (out / "replicas.csv").read_text()
    assert "# closure = carnahan_starling" in head and "# units = " in head
    assert "over 3 replicas" in capsys.readouterr().out


def test_bad_replicas_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(ARGS + ["--replicas", "0", "--out", str(tmp_path / "x")])
    assert e.value.code == 2 and not (tmp_path / "x").exists()
