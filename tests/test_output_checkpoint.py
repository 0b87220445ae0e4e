"""Checkpoints: bitwise round trip, refusal of other cases/versions, out-dir claims, latest checkpoint."""
from __future__ import annotations

import json

import numpy as np
import pytest

import granhydro
from granhydro.output import (
    CheckpointError,
    OutdirInUse,
    case_hash,
    latest_checkpoint,
    load_checkpoint,
    load_restart,
    prepare_outdir,
    rng_from_state,
    rng_state,
    save_checkpoint,
)
from granhydro.output.checkpoint import checkpoint_path, list_checkpoints

CASE = '[scene]\nalpha = 0.9\nphi = 0.05\n'
OTHER = '[scene]\nalpha = 0.8\nphi = 0.05\n'


def _meta(step=3, case=CASE, **kw):
    return dict(code="granhydro", step=step, time=0.1 * step, case_text=case, **kw)


def test_round_trip_is_bitwise_and_meta_complete(tmp_path):
    rng = np.random.default_rng(0)
    arrays = {"n": rng.random((5, 4)), "U": rng.standard_normal((5, 4, 3)), "count": np.arange(7),
              "mask": np.array([True, False]), "tiny": np.array([5e-324, -0.0, np.inf])}
    p = save_checkpoint(tmp_path / "c.npz", arrays, _meta(dt=1e-3, counters={"collisions": 12345678901234}))
    got, meta = load_checkpoint(p, expect_case_hash=case_hash(CASE), expect_code="granhydro")
    assert set(got) == set(arrays)
    for k, a in arrays.items():
        assert got[k].dtype == a.dtype and got[k].tobytes() == a.tobytes(), k
    assert meta["step"] == 3 and meta["time"] == 0.1 * 3 and meta["dt"] == 1e-3
    assert meta["counters"]["collisions"] == 12345678901234
    assert meta["case_text"] == CASE and meta["case_sha256"] == case_hash(CASE)
    assert meta["version"] == granhydro.__version__ and meta["format"] == "granhydro-checkpoint"
    assert [q.name for q in tmp_path.iterdir()] == ["c.npz"]  # no temporary left behind


def test_rng_state_round_trip_continues_the_same_stream(tmp_path):
    rng = np.random.default_rng(1234)
    rng.random(1000)
    save_checkpoint(tmp_path / "c.npz", {}, _meta(rng_state=rng_state(rng)))
    expected = rng.random(50)
    _, meta = load_checkpoint(tmp_path / "c.npz")
    again = rng_from_state(meta["rng_state"])
    assert again.random(50).tobytes() == expected.tobytes()


def test_missing_required_meta_is_refused(tmp_path):
    with pytest.raises(ValueError, match="case_text"):
        save_checkpoint(tmp_path / "c.npz", {}, {"code": "dsmc", "step": 1, "time": 0.0})
    assert not (tmp_path / "c.npz").exists()


def test_different_case_is_refused_naming_both(tmp_path):
    p = save_checkpoint(tmp_path / "c.npz", {"x": np.zeros(2)}, _meta())
    with pytest.raises(CheckpointError, match="different case") as e:
        load_checkpoint(p, expect_case_hash=case_hash(OTHER))
    assert case_hash(CASE)[:12] in str(e.value) and case_hash(OTHER)[:12] in str(e.value)
    with pytest.raises(CheckpointError, match="'granhydro' checkpoint, this is 'dsmc'"):
        load_checkpoint(p, expect_code="dsmc")


def test_incompatible_version_is_refused_naming_both(tmp_path, monkeypatch):
    p = save_checkpoint(tmp_path / "c.npz", {"x": np.zeros(2)}, _meta())
    monkeypatch.setattr(granhydro, "__version__", "0.2.0")
    with pytest.raises(CheckpointError, match="version 0.1.0, incompatible with this version 0.2.0"):
        load_checkpoint(p)
    monkeypatch.setattr(granhydro, "__version__", "0.1.7")  # same major.minor: accepted
    load_checkpoint(p)


def test_foreign_and_damaged_files_are_refused(tmp_path):
    np.savez(tmp_path / "plain.npz", x=np.zeros(3))
    with pytest.raises(CheckpointError, match="not a granhydro checkpoint"):
        load_checkpoint(tmp_path / "plain.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_checkpoint(tmp_path / "junk.npz")
    p = save_checkpoint(tmp_path / "c.npz", {}, _meta())
    with np.load(p) as z:
        meta = json.loads(str(z["__meta__"][()]))
    meta["format_version"] = 99
    np.savez(tmp_path / "future.npz", __meta__=np.array(json.dumps(meta)))
    with pytest.raises(CheckpointError, match="format version 99 is incompatible"):
        load_checkpoint(tmp_path / "future.npz")


def test_latest_checkpoint_takes_highest_step_and_skips_a_damaged_one(tmp_path):
    assert latest_checkpoint(tmp_path) is None
    for step in (5, 40, 100):
        save_checkpoint(checkpoint_path(tmp_path, step), {"s": np.array([step])}, _meta(step))
    assert [s for s, _ in list_checkpoints(tmp_path)] == [5, 40, 100]
    assert latest_checkpoint(tmp_path).name == "checkpoint_000000100.npz"
    checkpoint_path(tmp_path, 200).write_bytes(b"truncated")
    assert latest_checkpoint(tmp_path).name == "checkpoint_000000100.npz"
    save_checkpoint(checkpoint_path(tmp_path, 300), {}, _meta(300, case=OTHER))
    with pytest.raises(CheckpointError, match="different case"):
        latest_checkpoint(tmp_path, expect_case_hash=case_hash(CASE))


def test_prepare_outdir_claims_refuses_forces_and_restarts(tmp_path):
    out = tmp_path / "run"
    prepare_outdir(out, code="granhydro", case_text=CASE)
    info = json.loads((out / "run.json").read_text())
    assert info["case_sha256"] == case_hash(CASE) and (out / "case.toml").read_text() == CASE
    (out / "fields_000000000.vtr").write_text("x")
    (out / "notes.txt").write_text("mine")
    save_checkpoint(checkpoint_path(out, 10), {}, _meta(10))
    with pytest.raises(OutdirInUse, match="already holds a granhydro run .*use --force to overwrite or --restart"):
        prepare_outdir(out, code="granhydro", case_text=OTHER)
    assert (out / "fields_000000000.vtr").exists()  # nothing touched
    prepare_outdir(out, code="granhydro", case_text=CASE, restart=True)  # same case: fine, nothing removed
    assert (out / "fields_000000000.vtr").exists()
    with pytest.raises(OutdirInUse, match="different case"):
        prepare_outdir(out, code="granhydro", case_text=OTHER, restart=True)
    with pytest.raises(OutdirInUse, match="not a 'dsmc' run"):
        prepare_outdir(out, code="dsmc", case_text=CASE, restart=True)
    prepare_outdir(out, code="granhydro", case_text=OTHER, force=True)
    assert sorted(q.name for q in out.iterdir()) == ["case.toml", "notes.txt", "run.json"]
    assert json.loads((out / "run.json").read_text())["case_sha256"] == case_hash(OTHER)
    with pytest.raises(OutdirInUse, match="holds no run to restart"):
        prepare_outdir(tmp_path / "empty", code="granhydro", case_text=CASE, restart=True)


def test_load_restart_finds_the_last_checkpoint_and_checks_the_case(tmp_path):
    with pytest.raises(CheckpointError, match="no such output folder"):
        load_restart(tmp_path / "nope", code="granhydro")
    prepare_outdir(tmp_path, code="granhydro", case_text=CASE)
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_restart(tmp_path, code="granhydro")
    for step in (10, 20):
        save_checkpoint(checkpoint_path(tmp_path, step), {"s": np.array([step])}, _meta(step))
    arrays, meta, p = load_restart(tmp_path, code="granhydro")
    assert meta["step"] == 20 and arrays["s"][0] == 20 and meta["case_text"] == CASE
    load_restart(tmp_path, code="granhydro", case_text=CASE)
    with pytest.raises(CheckpointError, match="different case"):
        load_restart(tmp_path, code="granhydro", case_text=OTHER)
    with pytest.raises(CheckpointError, match="not a 'dsmc' run"):
        load_restart(tmp_path, code="dsmc")


def test_the_case_identity_is_its_content_not_its_comments(tmp_path):
    """A code change that only rewords a unit comment of the resolved case.toml (or its header) must not strand a
    run's checkpoints: the identity is the parsed TOML. Runs written with the raw-text hash (before) restart too,
    also when their checkpoints mix both identities (a run continued after the change)."""
    import hashlib

    from granhydro.output.checkpoint import case_hashes

    noted = "# resolved scene\n[scene]\nalpha = 0.9  # 1 (restitution)\nphi = 0.05  # solid fraction\n"
    assert case_hash(noted) == case_hash(CASE) != case_hash(OTHER)
    assert case_hash(CASE.replace("0.05", "0.050")) == case_hash(CASE)  # the same float
    assert case_hash(CASE.replace("0.05", "0.06")) != case_hash(CASE)
    legacy = hashlib.sha256(CASE.encode()).hexdigest()
    assert case_hashes(CASE) == (case_hash(CASE), legacy)
    # a run of the old identity: run.json and its first checkpoint carry the raw-text hash
    prepare_outdir(tmp_path, code="granhydro", case_text=CASE)
    info = json.loads((tmp_path / "run.json").read_text())
    (tmp_path / "run.json").write_text(json.dumps({**info, "case_sha256": legacy}))
    p10 = save_checkpoint(checkpoint_path(tmp_path, 10), {"s": np.array([10])}, _meta(10))
    with np.load(p10) as z:  # rewrite the checkpoint's own identity to the old one
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays.pop("__meta__")[()]))
    meta["case_sha256"] = legacy
    with open(p10, "wb") as fh:
        np.savez(fh, **arrays, __meta__=np.array(json.dumps(meta)))
    assert load_checkpoint(p10)[1]["case_sha256"] == legacy
    prepare_outdir(tmp_path, code="granhydro", case_text=noted, restart=True)
    save_checkpoint(checkpoint_path(tmp_path, 20), {"s": np.array([20])}, _meta(20, case=noted))
    arrays, meta, p = load_restart(tmp_path, code="granhydro", case_text=noted)
    assert meta["step"] == 20
    with pytest.raises(CheckpointError, match="different case"):
        load_restart(tmp_path, code="granhydro", case_text=OTHER)


def test_a_finished_run_is_extended_by_a_restart_with_a_later_stop(tmp_path, capsys):
    """``granhydro run --restart DIR stop.scaled_time=10`` continues a run that stopped at s = 5 (the [stop] table is
    not part of the case's identity); the folder's case.toml then records the new stop; another change is refused."""
    from granhydro.cli import main

    assert case_hash("[stop]\nscaled_time = 5.0\n[material]\nalpha = 0.9\n") == case_hash("[material]\nalpha = 0.9\n")
    out = tmp_path / "run"
    assert main(["run", "shear_mode_1d.toml", "--out", str(out), "--no-progress", "stop.scaled_time=5"]) == 0
    rows5 = (out / "diagnostics.csv").read_text().strip().splitlines()
    assert main(["run", "--restart", str(out), "stop.scaled_time=10", "--no-progress"]) == 0
    rows10 = (out / "diagnostics.csv").read_text().strip().splitlines()
    assert rows10[: len(rows5)] == rows5 and len(rows10) > len(rows5)  # appended, the first part kept
    assert "scaled_time = 10.0" in (out / "case.toml").read_text()
    capsys.readouterr()
    assert main(["run", "--restart", str(out), "material.alpha=0.8", "--no-progress"]) == 2
    assert "different case" in capsys.readouterr().err


def test_a_legacy_run_whose_case_toml_stop_was_edited_by_hand_restarts(tmp_path):
    """A run of the raw-text identity whose case.toml [stop] a user edited: its checkpoints' case text vouches for
    the content, so the restart (with the edited stop) goes on; another change is still refused."""
    import hashlib

    text = "[material]\nalpha = 0.9\n[stop]\nscaled_time = 1.0\n"
    legacy = hashlib.sha256(text.encode()).hexdigest()
    prepare_outdir(tmp_path, code="granhydro", case_text=text)
    info = json.loads((tmp_path / "run.json").read_text())
    (tmp_path / "run.json").write_text(json.dumps({**info, "case_sha256": legacy}))
    p = save_checkpoint(checkpoint_path(tmp_path, 5), {"s": np.array([5])}, _meta(5, case=text))
    with np.load(p) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays.pop("__meta__")[()]))
    with open(p, "wb") as fh:
        np.savez(fh, **arrays, __meta__=np.array(json.dumps({**meta, "case_sha256": legacy})))
    edited = text.replace("1.0", "2.0")
    (tmp_path / "case.toml").write_text(edited)
    prepare_outdir(tmp_path, code="granhydro", case_text=edited, restart=True)
    assert load_restart(tmp_path, code="granhydro", case_text=edited)[1]["step"] == 5
    with pytest.raises(CheckpointError, match="different case"):
        load_restart(tmp_path, code="granhydro", case_text=edited.replace("0.9", "0.8"))
