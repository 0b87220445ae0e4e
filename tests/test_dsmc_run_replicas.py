"""``dsmc run --replicas R`` on Dask (granhydro.sweep.run_replicas): the ensemble on a LocalCluster of 2 workers equals
the in-process one bit for bit, and its means and standard errors are those of the replicas run alone with the
same seeds; the CLI options; a restart on the cluster; the stop request workers honour.

One cluster for the module; tiny particle numbers (bookkeeping, not statistics).
"""
from __future__ import annotations

import math
import signal

import numpy as np
import pytest

distributed = pytest.importorskip("dask.distributed")

from granhydro.output import load_checkpoint, read_csv, prepare_outdir  # noqa: E402
from granhydro.output.checkpoint import list_checkpoints  # noqa: E402
from granhydro.scene import load_scene  # noqa: E402
from granhydro.sweep import dask_client  # noqa: E402

from dsmc.cli import main  # noqa: E402
from dsmc.scene_run import STOP_FILE, SceneDSMC, run_one_replica, run_scene  # noqa: E402

CASE = """
[material]
alpha = 0.9
phi = 0.1
[domain]
dimension = 1
length = 20.0
length_unit = "sigma"
cells = 4
[initial]
kind = "shear"
amplitude = 0.2
[stop]
scaled_time = 1.5
[output]
snapshot_interval = 0.5
diagnostics_every = 2
checkpoint_every = 7
progress = false
[dsmc]
particles = 300
subcells = 2
window = 0.3
replicas = 3
seed = 40
"""


@pytest.fixture(scope="module")
def client():
    with dask_client(workers=2) as c:
        yield c


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    p = tmp_path_factory.mktemp("case") / "c.toml"
    p.write_text(CASE)
    return p


def _outputs(d):
    return sorted(p.name for p in d.iterdir() if p.suffix in (".csv", ".pvd", ".vtr"))


def _same_files(a, b):
    names = _outputs(a)
    assert names == _outputs(b) and "diagnostics.csv" in names and len([n for n in names if n.endswith(".vtr")]) == 4
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_ensemble_on_dask_equals_serial_and_the_mean_of_replicas_run_alone(client, case, tmp_path):
    scene = load_scene(str(case))
    on_dask = run_scene(scene, tmp_path / "dask", client=client)
    serial = run_scene(scene, tmp_path / "serial")
    _same_files(tmp_path / "dask", tmp_path / "serial")
    assert len(client.scheduler_info()["workers"]) == 2
    # each replica alone: seed 40 + i, one replica
    alone = [run_scene(load_scene(str(case), ["dsmc.replicas=1", f"dsmc.seed={40 + i}"]), None) for i in range(3)]
    cols, meta = read_csv(tmp_path / "dask" / "diagnostics.csv")
    assert meta["replicas"] == "3"
    n = len(cols["step"])
    assert n == len(alone[0]["rows"][0]) == 11  # steps 0, 2, ..., 20 (s = 1.5 is reached in 20 steps)
    for k in ("mode_real", "mean_T", "energy", "collisions", "a2", "flow_kinetic_energy"):
        vals = np.array([[r[k] for r in a["rows"][0]] for a in alone])
        assert np.array_equal(cols[k], vals.mean(axis=0)), k
        np.testing.assert_allclose(cols[k + "_stderr"], vals.std(axis=0, ddof=1) / math.sqrt(3), rtol=1e-12, atol=0)
    assert np.all(cols["mode_real_stderr"][1:] > 0)
    # window fields: the combined snapshots are the replicas' mean, errors across replicas
    for w_dask, w_serial, *w_alone in zip(on_dask["windows"], serial["windows"], *[a["windows"] for a in alone]):
        assert w_dask["step"] == w_serial["step"] == w_alone[0]["step"] and w_dask["replicas"] == 3
        for k in ("rho_n", "u", "theta", "P_collisional_diag", "q_kinetic"):
            vals = np.array([w["fields"][k] for w in w_alone])
            assert np.array_equal(w_dask["fields"][k], vals.mean(axis=0), equal_nan=True), k
            np.testing.assert_allclose(w_dask["errors"][k], vals.std(axis=0, ddof=1) / math.sqrt(3), rtol=1e-12)
    assert on_dask["final"].cell_data["n_stderr"].max() > 0


def test_cli_scheduler_and_a_restart_on_the_cluster(client, case, tmp_path, monkeypatch, capsys):
    addr = client.scheduler.address
    ref = tmp_path / "ref"
    assert main(["run", str(case), "--out", str(ref), "--workers", "0", "--no-progress"]) == 0
    assert main(["run", str(case), "--out", str(tmp_path / "sch"), "--scheduler", addr, "--no-progress"]) == 0
    assert "3 replica(s) x 300 particles" in capsys.readouterr().out
    _same_files(ref, tmp_path / "sch")
    with pytest.raises(SystemExit) as exc:  # the one-line parser: exit status 2, one line
        main(["run", str(case), "--out", str(tmp_path / "x"), "--scheduler", addr, "--workers", "2"])
    assert exc.value.code == 2 and "--workers" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    # in-process run interrupted in replica 1 (Ctrl-C), continued on the cluster
    out = tmp_path / "o"
    orig = SceneDSMC.step

    def step_with_sigint(self):
        if self.step_count == 9 and self.replica == 1:
            signal.raise_signal(signal.SIGINT)
        return orig(self)

    monkeypatch.setattr(SceneDSMC, "step", step_with_sigint)
    assert main(["run", str(case), "--out", str(out), "--no-progress"]) == 130
    monkeypatch.undo()
    assert not (out / "replica_002").exists()  # never started: a restart starts it afresh
    assert main(["run", "--restart", str(out), "--scheduler", addr, "--no-progress"]) == 0
    _same_files(ref, out)


def test_a_worker_replica_stops_with_a_checkpoint_on_request(client, case, tmp_path):
    """OUT/STOP (what the client writes on Ctrl-C): the replica stops at the end of a step with an interrupt checkpoint."""
    scene = load_scene(str(case))
    out = tmp_path / "o"
    prepare_outdir(out, code="dsmc", case_text=SceneDSMC(scene, particles=False).resolved_toml())
    (out / STOP_FILE).write_text("stop\n")
    res = client.submit(run_one_replica, 41, scene=scene, out=str(out), replicas=3, raise_on_interrupt=False,
                        pure=False).result()
    assert res["reason"] == "interrupt" and res["replica"] == 1
    rdir = out / "replica_001"
    _, p = list_checkpoints(rdir)[-1]
    _, meta = load_checkpoint(p)
    assert meta["reason"] == "interrupt" and meta["seed"] == 41
    assert not (rdir / "RUNNING").exists()
