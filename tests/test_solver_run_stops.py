"""``granhydro run`` stops and restarts: Ctrl-C keeps the last completed step, a run split into chunks with
``--restart`` ends in the same state and the same files as an uninterrupted run, error.txt is written atomically.

Small 2D cluster runs (16^2 cells, a few dozen steps): what is tested is bookkeeping, not physics.
"""
from __future__ import annotations

from pathlib import Path

import pytest

from granhydro.output import load_restart
from granhydro.scene import load_scene
from granhydro.solver import build
from granhydro.solver.writers import RunWriter


def test_error_txt_is_written_atomically(tmp_path, monkeypatch):
    """A crash while error.txt is being written leaves no torn error.txt (and the stop checkpoint is still taken)."""
    sim = build(load_scene("default_cluster_2d.toml", ["domain.cells=8", "stop.max_steps=2"]))
    out = tmp_path / "o"
    w = RunWriter(sim, out)
    w.start()
    orig = Path.write_text

    def torn(self, text, *a, **k):
        if "error" in self.name:
            orig(self, text[: len(text) // 2], *a, **k)  # half written, then the disk is full
            raise OSError(28, "No space left on device")
        return orig(self, text, *a, **k)

    monkeypatch.setattr(Path, "write_text", torn)
    with pytest.raises(OSError, match="No space left"):
        w.failed("unphysical state at step 3, scaled time s = 1.5: a long message naming the cell")
    monkeypatch.undo()
    assert not (out / "error.txt").exists()
    assert not [p.name for p in out.iterdir() if p.name.startswith(".error")]  # no temporary left behind
    assert load_restart(out, code="granhydro")[1]["reason"] == "error"
    w.failed("unphysical state at step 3")
    assert (out / "error.txt").read_text() == "unphysical state at step 3\n"
