"""``dsmc run --restart``: a run split by Ctrl-C, an error stop or a lost tail ends in the same state and the same
files as an uninterrupted run (the same random stream), bit for bit; refusals (other case, other code, --force).

Tiny runs (400 particles, 4 cells, 26 steps): what is tested is bookkeeping, not statistics.
"""
from __future__ import annotations

import json
import signal

import numpy as np
import pytest

from granhydro.output import load_checkpoint
from granhydro.output.checkpoint import list_checkpoints

from dsmc.cli import main
from dsmc.scene_run import DSMCError, SceneDSMC
from dsmc_cases import assert_refused_step_keeps_state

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
scaled_time = 2.0
[output]
snapshot_interval = 0.5
diagnostics_every = 2
checkpoint_every = 7
progress = false
[dsmc]
particles = 400
subcells = 2
window = 0.3
"""

STATE_META = ("rng_state", "step_count", "collisions", "counters", "omega_max", "sampler_k", "sampler_expected",
              "step", "time", "scaled_time", "collisions_per_particle")


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    p = tmp_path_factory.mktemp("case") / "c.toml"
    p.write_text(CASE)
    return p


@pytest.fixture(scope="module")
def uninterrupted(case, tmp_path_factory):
    """The reference runs: one replica and two replicas, never interrupted."""
    out = {}
    for R in (1, 2):
        d = tmp_path_factory.mktemp(f"ref{R}") / "o"
        assert main(["run", str(case), "--out", str(d), "--replicas", str(R), "--no-progress"]) == 0
        out[R] = d
    return out


def _interrupt_at(monkeypatch, step: int, replica: int = 0):
    """Ctrl-C (a real SIGINT) delivered inside the step that starts at ``step`` of ``replica``."""
    orig = SceneDSMC.step

    def step_with_sigint(self):
        if self.step_count == step and self.replica == replica:
            signal.raise_signal(signal.SIGINT)
        return orig(self)

    monkeypatch.setattr(SceneDSMC, "step", step_with_sigint)


def _final_checkpoint(d):
    _, p = list_checkpoints(d)[-1]
    return load_checkpoint(p)


def assert_same_run(a, b):
    """Same final state (arrays and counters bitwise) and byte-identical outputs."""
    arr_a, meta_a = _final_checkpoint(a)
    arr_b, meta_b = _final_checkpoint(b)
    assert sorted(arr_a) == sorted(arr_b)
    assert {"x", "v", "n_bar", "sampler_sums", "sampler_steps"} <= set(arr_a)
    for k in arr_a:
        assert arr_a[k].dtype == arr_b[k].dtype and np.array_equal(arr_a[k], arr_b[k]), k
        assert arr_a[k].tobytes() == arr_b[k].tobytes(), k
    for k in STATE_META:
        assert meta_a[k] == meta_b[k], k
    files_a = sorted(p.name for p in a.iterdir() if p.suffix in (".csv", ".pvd", ".vtr"))
    files_b = sorted(p.name for p in b.iterdir() if p.suffix in (".csv", ".pvd", ".vtr"))
    assert files_a == files_b and "diagnostics.csv" in files_a
    for name in files_a:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_ctrl_c_checkpoints_exits_130_and_restart_equals_uninterrupted(case, uninterrupted, tmp_path, monkeypatch, capsys):
    out = tmp_path / "o"
    _interrupt_at(monkeypatch, 10)  # mid-window (the window of the snapshot at s = 1.0), after the checkpoint at 7
    assert main(["run", str(case), "--out", str(out), "--no-progress"]) == 130
    assert f"dsmc run --restart {out}" in capsys.readouterr().err
    arrays, meta = _final_checkpoint(out)
    # taken at the end of the step the Ctrl-C came in: a clean state, with the partial window sums
    assert meta["reason"] == "interrupt" and meta["step"] == 11 and meta["sampler_k"] > 0
    assert [s for s, _ in list_checkpoints(out)] == [7, 11]
    monkeypatch.undo()
    # nothing is overwritten without --force; --force with --restart is refused
    assert main(["run", str(case), "--out", str(out), "--no-progress"]) == 2
    assert "--restart" in capsys.readouterr().err
    assert main(["run", "--restart", str(out), "--force", "--no-progress"]) == 2
    # the case comes from OUTDIR/case.toml
    assert main(["run", "--restart", str(out), "--no-progress"]) == 0
    assert_same_run(uninterrupted[1], out)


def test_restart_from_an_earlier_checkpoint_and_twice(case, uninterrupted, tmp_path, monkeypatch):
    """Killed without a stop checkpoint (only the scheduled one at 7 survives): the later output is dropped and redone."""
    out = tmp_path / "o"
    _interrupt_at(monkeypatch, 16)
    assert main(["run", str(case), "--out", str(out), "--no-progress"]) == 130
    for s, p in list_checkpoints(out):
        if s > 14:
            p.unlink()  # as if the process had been killed before its stop checkpoint
    _interrupt_at(monkeypatch, 20)  # the continuation is interrupted too
    assert main(["run", "--restart", str(out), str(case), "--no-progress"]) == 130
    monkeypatch.undo()
    assert main(["run", "--restart", str(out), "--no-progress"]) == 0
    assert_same_run(uninterrupted[1], out)


def test_replicas_each_resume_from_their_own_checkpoint(case, uninterrupted, tmp_path, monkeypatch):
    """Two replicas in-process; Ctrl-C in replica 1: replica 0 is complete, replica 1 resumes; same combined outputs."""
    out = tmp_path / "o"
    _interrupt_at(monkeypatch, 12, replica=1)
    assert main(["run", str(case), "--out", str(out), "--replicas", "2", "--no-progress"]) == 130
    assert _final_checkpoint(out / "replica_000")[1]["reason"] == "end"
    assert _final_checkpoint(out / "replica_001")[1]["reason"] == "interrupt"
    assert not (out / "diagnostics.csv").exists()  # combined only when every replica is done
    monkeypatch.undo()
    assert main(["run", "--restart", str(out), "--no-progress"]) == 0
    ref = uninterrupted[2]
    for r in ("replica_000", "replica_001"):
        a0, m0 = _final_checkpoint(ref / r)
        a1, m1 = _final_checkpoint(out / r)
        assert m0["seed"] == m1["seed"] and m0["rng_state"] == m1["rng_state"]
        for k in a0:
            assert a0[k].tobytes() == a1[k].tobytes(), (r, k)
        assert (ref / r / "diagnostics.csv").read_bytes() == (out / r / "diagnostics.csv").read_bytes()
    names = sorted(p.name for p in ref.iterdir() if p.suffix in (".csv", ".pvd", ".vtr"))
    assert len([n for n in names if n.endswith(".vtr")]) == 5
    for name in names:
        assert (ref / name).read_bytes() == (out / name).read_bytes(), name


def test_error_stop_keeps_the_last_good_state(case, tmp_path, monkeypatch, capsys):
    # the step itself: a DSMCError leaves positions, velocities, densities and the generator untouched
    from granhydro.scene import load_scene

    sim = SceneDSMC(load_scene(str(case)))
    for _ in range(3):
        sim.step()
    assert_refused_step_keeps_state(sim, 0.01)
    # the run: exit 1, an "error" checkpoint at the last good step, error.txt
    orig = SceneDSMC.step

    def failing(self):
        if self.step_count == 9:
            raise DSMCError("smoothed local phi beyond range (test)")
        return orig(self)

    monkeypatch.setattr(SceneDSMC, "step", failing)
    out = tmp_path / "o"
    assert main(["run", str(case), "--out", str(out), "--no-progress"]) == 1
    assert "last good state" in capsys.readouterr().err
    _, meta = _final_checkpoint(out)
    assert meta["reason"] == "error" and meta["step"] == 9
    assert "DSMCError" in (out / "error.txt").read_text()


def test_restart_refuses_another_case_or_code(case, tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["run", str(case), "--out", str(out), "--no-progress", "stop.scaled_time=0.3"]) == 0
    capsys.readouterr()
    # overrides that change the case
    assert main(["run", "--restart", str(out), "dsmc.particles=500", "--no-progress"]) == 2
    assert "different case" in capsys.readouterr().err
    # a folder without a run, a granhydro folder
    assert main(["run", "--restart", str(tmp_path / "none"), "--no-progress"]) == 2
    capsys.readouterr()
    info = json.loads((out / "run.json").read_text())
    info["code"] = "granhydro"
    (out / "run.json").write_text(json.dumps(info))
    assert main(["run", "--restart", str(out), "--no-progress"]) == 2
    assert "not a 'dsmc' run" in capsys.readouterr().err
    # a checkpoint of an incompatible version
    info["code"] = "dsmc"
    (out / "run.json").write_text(json.dumps(info))
    _, p = list_checkpoints(out)[-1]
    arrays, meta = load_checkpoint(p)
    import granhydro

    major, minor = granhydro.__version__.split(".")[:2]
    meta["version"] = f"{major}.{int(minor) + 1}.0"
    np.savez(p, **arrays, __meta__=np.array(json.dumps(meta)))
    assert main(["run", "--restart", str(out), "--no-progress"]) == 2
    assert "incompatible with this version" in capsys.readouterr().err
