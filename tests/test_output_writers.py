"""Scheduled writers: when they fire, the diagnostics CSV, stops, and a restart that equals an uninterrupted run."""
from __future__ import annotations

import math

import numpy as np
import pytest

from granhydro.output import (
    CheckpointWriter,
    Clock,
    DiagnosticsWriter,
    ParticleSeriesWriter,
    PVDSeries,
    Schedule,
    Snapshot,
    VTKSeriesWriter,
    Writers,
    load_restart,
    prepare_outdir,
    read_csv,
    rng_from_state,
    rng_state,
    run_metadata,
)

META = run_metadata(0.9, 0.1, "carnahan_starling")
CASE = '[scene]\nalpha = 0.9\n'


def fired(schedule, clocks):
    from granhydro.output.writers import Writer

    w = Writer(schedule)
    return [c.step for c in clocks if w.due(c)]


def test_schedule_steps_times_and_collisions():
    clocks = [Clock(k, 0.1 * k, 0.3 * k, 0.07 * k) for k in range(21)]
    assert fired(Schedule(every_steps=5), clocks) == [0, 5, 10, 15, 20]
    assert fired(Schedule(every_steps=5, at_start=False), clocks) == [5, 10, 15, 20]
    # t = 0.1 k accumulates rounding (0.30000000000000004, 0.7999999999999999): multiples still count
    assert fired(Schedule(every_time=0.4), clocks) == [0, 4, 8, 12, 16, 20]
    assert fired(Schedule(every_scaled_time=1.0), clocks) == [0, 4, 7, 10, 14, 17, 20]
    assert fired(Schedule(every_collisions=0.5), clocks) == [0, 8, 15]
    assert fired(Schedule(every_steps=10, every_time=0.7), clocks) == [0, 7, 10, 14, 20]
    assert fired(Schedule(), clocks) == [0]


@pytest.mark.parametrize("kw,match", [({"every_steps": 0}, "every_steps = 0"), ({"every_steps": 1.5}, "every_steps"),
                                      ({"every_time": -1.0}, "every_time = -1.0 .*code time units"),
                                      ({"every_scaled_time": math.inf}, "every_scaled_time"),
                                      ({"every_collisions": 0}, "collisions per particle")])
def test_schedule_rejects_bad_intervals(kw, match):
    with pytest.raises(ValueError, match=match):
        Schedule(**kw)


def test_snapshot_is_built_only_when_a_writer_is_due(tmp_path):
    calls = []

    def snap():
        calls.append(1)
        return Snapshot(0, 0.0, 0.0, 0.0, (4.0,), (4,), {"n": np.ones(4)}, dict(META))

    w = Writers([VTKSeriesWriter(tmp_path, Schedule(every_steps=3)),
                 DiagnosticsWriter(tmp_path / "d.csv", Schedule(every_steps=3), meta=META)])
    for k in range(7):
        w.update(Clock(k, float(k)), snap, {"mass": 1.0})
    assert len(calls) == 3  # steps 0, 3, 6: once per update, shared by both writers


def test_diagnostics_csv_round_trip_is_exact_and_keeps_metadata(tmp_path):
    w = DiagnosticsWriter(tmp_path / "diagnostics.csv", Schedule(every_steps=1), meta=META)
    rows = []
    for k in range(5):
        d = {"mass": 1 / 3 + k, "T_mean": 1e-300 * (k + 1), "n_max": np.float64(np.pi)}
        if k == 3:
            del d["n_max"]  # a missing value is written as nan
        rows.append(d)
        w.update(Clock(k, 0.1 * k, 0.2 * k, 0.3 * k), None, d)
    cols, meta = read_csv(tmp_path / "diagnostics.csv")
    assert list(cols) == ["step", "time", "scaled_time", "collisions_per_particle", "mass", "T_mean", "n_max"]
    assert meta["alpha"] == "0.9" and meta["closure"] == "carnahan_starling" and "units" in meta
    assert cols["mass"].tolist() == [r["mass"] for r in rows]
    assert cols["T_mean"].tolist() == [r["T_mean"] for r in rows]
    assert cols["time"].tolist() == [0.1 * k for k in range(5)]
    assert math.isnan(cols["n_max"][3]) and cols["n_max"][4] == np.pi
    with pytest.raises(ValueError, match="\\['energy'\\] are not among the columns"):
        w.update(Clock(5, 0.5), None, {"mass": 1.0, "energy": 2.0})


def test_diagnostics_resume_drops_later_rows_and_a_torn_line(tmp_path):
    p = tmp_path / "diagnostics.csv"
    w = DiagnosticsWriter(p, Schedule(every_steps=1), meta=META)
    for k in range(6):
        w.update(Clock(k, float(k)), None, {"mass": float(k)})
    with open(p, "a") as fh:
        fh.write("6,6.0,nan,nan,6.")  # interrupted mid-line
    w2 = DiagnosticsWriter(p, Schedule(every_steps=1), meta=META)
    w2.resume(Clock(3, 3.0))
    assert read_csv(p)[0]["step"].tolist() == [0, 1, 2, 3]
    w2.update(Clock(4, 4.0), None, {"mass": 40.0})
    cols, meta = read_csv(p)
    assert cols["step"].tolist() == [0, 1, 2, 3, 4] and cols["mass"][-1] == 40.0 and meta["alpha"] == "0.9"


class IterSim:
    """An iterated state (explicit nonlinear diffusion, optional noise from a seeded rng): restart-sensitive."""

    def __init__(self, noise=False, seed=7):
        self.n = 1 + 0.1 * np.cos(2 * np.pi * np.arange(32) / 32)[:, None] * np.ones((32, 8))
        self.k, self.t = 0, 0.0
        self.rng = np.random.default_rng(seed) if noise else None

    def step(self):
        lap = sum(np.roll(self.n, s, a) for s in (1, -1) for a in (0, 1)) - 4 * self.n
        self.n = self.n + 0.1 * lap + 0.01 * self.n * (1 - self.n)
        if self.rng is not None:
            self.n = self.n + 1e-3 * self.rng.standard_normal(self.n.shape)
        self.k += 1
        self.t += 0.05 * (1 + 0.1 * np.sin(self.k))  # irregular time steps

    def clock(self):
        return Clock(self.k, self.t, 2.0 * self.t, 0.5 * self.t)

    def snapshot(self):
        c = self.clock()
        return Snapshot(c.step, c.time, c.scaled_time, c.collisions_per_particle, (32.0, 8.0), (32, 8),
                        {"n": self.n.copy()}, dict(META))

    def diagnostics(self):
        return {"mass": float(self.n.sum()), "n_max": float(self.n.max())}

    def state(self):
        meta = {"code": "dsmc" if self.rng is not None else "granhydro", "case_text": CASE}
        if self.rng is not None:
            meta["rng_state"] = rng_state(self.rng)
        return {"n": self.n}, meta

    def load(self, arrays, meta):
        self.n = arrays["n"].copy()
        self.k, self.t = meta["step"], meta["time"]
        if "rng_state" in meta:
            self.rng = rng_from_state(meta["rng_state"])


def writers_for(out, sim):
    return Writers([
        VTKSeriesWriter(out, Schedule(every_time=0.3)),
        DiagnosticsWriter(out / "diagnostics.csv", Schedule(every_steps=2), meta=META),
        CheckpointWriter(out, Schedule(every_steps=7), state=sim.state),
    ])


def run(out, sim, w, until):
    while sim.k < until:
        sim.step()
        w.update(sim.clock(), sim.snapshot, sim.diagnostics)


@pytest.mark.parametrize("noise", [False, True], ids=["deterministic", "rng"])
def test_restart_gives_the_same_state_and_the_same_files(tmp_path, noise):
    code = "dsmc" if noise else "granhydro"
    a, b = tmp_path / "straight", tmp_path / "split"
    # uninterrupted
    prepare_outdir(a, code=code, case_text=CASE)
    sa = IterSim(noise)
    wa = writers_for(a, sa)
    wa.update(sa.clock(), sa.snapshot, sa.diagnostics)
    run(a, sa, wa, 30)
    wa.stop(sa.clock(), sa.snapshot, sa.diagnostics)
    # interrupted at step 17 (Ctrl-C), after a scheduled checkpoint at 14; restarted from the stop checkpoint
    prepare_outdir(b, code=code, case_text=CASE)
    sb = IterSim(noise)
    wb = writers_for(b, sb)
    wb.update(sb.clock(), sb.snapshot, sb.diagnostics)
    try:
        run(b, sb, wb, 17)
        raise KeyboardInterrupt
    except KeyboardInterrupt:
        wb.stop(sb.clock(), sb.snapshot, sb.diagnostics, reason="interrupt")
    del sb, wb
    arrays, meta, path = load_restart(b, code=code)
    assert meta["step"] == 17 and meta["reason"] == "interrupt" and path.name == "checkpoint_000000017.npz"
    sc = IterSim(noise, seed=999)  # a different seed: the stream must come from the checkpoint
    sc.load(arrays, meta)
    wc = writers_for(b, sc)
    wc.resume(meta)
    run(b, sc, wc, 30)
    wc.stop(sc.clock(), sc.snapshot, sc.diagnostics)
    assert sc.n.tobytes() == sa.n.tobytes()
    assert (b / "diagnostics.csv").read_text() == (a / "diagnostics.csv").read_text()
    assert (b / "fields.pvd").read_text() == (a / "fields.pvd").read_text()
    assert sorted(p.name for p in b.glob("*.vtr")) == sorted(p.name for p in a.glob("*.vtr"))
    for p in a.glob("*.vtr"):
        assert (b / p.name).read_bytes() == p.read_bytes(), p.name
    la, _, _ = load_restart(a, code=code)
    lb, _, _ = load_restart(b, code=code)
    assert la["n"].tobytes() == lb["n"].tobytes()


def test_restart_from_an_earlier_checkpoint_truncates_later_output(tmp_path):
    prepare_outdir(tmp_path, code="granhydro", case_text=CASE)
    s = IterSim()
    w = writers_for(tmp_path, s)
    w.update(s.clock(), s.snapshot, s.diagnostics)
    run(tmp_path, s, w, 20)  # checkpoints at 7 and 14 (keep=2), VTK up to step 18
    late = [e.step for e in PVDSeries.read(tmp_path / "fields.pvd")]
    assert max(late) > 14
    arrays, meta, _ = load_restart(tmp_path, code="granhydro")
    assert meta["step"] == 14
    s2 = IterSim()
    s2.load(arrays, meta)
    w2 = writers_for(tmp_path, s2)
    w2.resume(meta)
    assert max(e.step for e in PVDSeries.read(tmp_path / "fields.pvd")) <= 14
    assert not any(int(p.stem.split("_")[1]) > 14 for p in tmp_path.glob("fields_*.vtr"))
    assert read_csv(tmp_path / "diagnostics.csv")[0]["step"].max() == 14


def test_error_stop_writes_a_checkpoint_and_final_outputs_once(tmp_path):
    prepare_outdir(tmp_path, code="granhydro", case_text=CASE)
    s = IterSim()
    w = writers_for(tmp_path, s)
    w.update(s.clock(), s.snapshot, s.diagnostics)
    run(tmp_path, s, w, 5)
    w.stop(s.clock(), s.snapshot, s.diagnostics, reason="error")
    _, meta, _ = load_restart(tmp_path, code="granhydro")
    assert meta["reason"] == "error" and meta["step"] == 5
    assert PVDSeries.read(tmp_path / "fields.pvd")[-1].step == 5
    assert read_csv(tmp_path / "diagnostics.csv")[0]["step"].tolist() == [0, 2, 4, 5]
    w.stop(s.clock(), s.snapshot, s.diagnostics, reason="end")  # a second stop at the same step adds nothing
    assert read_csv(tmp_path / "diagnostics.csv")[0]["step"].tolist() == [0, 2, 4, 5]


def test_particle_series_writer(tmp_path):
    vtk = pytest.importorskip("vtk")
    from vtk.util.numpy_support import vtk_to_numpy

    rng = np.random.default_rng(3)
    x, v = rng.random((50, 3)), rng.standard_normal((50, 3))
    w = ParticleSeriesWriter(tmp_path, Schedule(every_steps=2), particles=lambda: (x, v))
    snap = Snapshot(0, 0.0, 0.0, 0.0, (), (), {}, dict(META))
    for k in range(5):
        w.update(Clock(k, 0.1 * k, 0.2 * k, 0.3 * k), snap)
    assert [e.step for e in PVDSeries.read(tmp_path / "particles.pvd")] == [0, 2, 4]
    r = vtk.vtkXMLUnstructuredGridReader()
    r.SetFileName(str(tmp_path / "particles_000000004.vtu"))
    r.Update()
    g = r.GetOutput()
    assert vtk_to_numpy(g.GetPointData().GetArray("velocity")).tobytes() == v.tobytes()
    assert vtk_to_numpy(g.GetFieldData().GetArray("time"))[0] == 0.1 * 4
    assert vtk_to_numpy(g.GetFieldData().GetArray("alpha"))[0] == 0.9


def test_a_run_written_before_a_column_was_renamed_resumes_under_the_new_names(tmp_path):
    """The kinetic level's USF pressure columns were renamed (Pxx_nT -> P_xx_star ...): a run folder written before
    resumes, its header rewritten to the new names, its rows kept, and the new rows appended under them."""
    p = tmp_path / "diagnostics.csv"
    w = DiagnosticsWriter(p, Schedule(every_steps=1), meta=META)
    for k in range(4):
        w.update(Clock(k, float(k)), None, {"mass": 1.0, "Pxx_nT": 1.0 + k, "Pxy_nT": -0.1 * k})
    w2 = DiagnosticsWriter(p, Schedule(every_steps=1), meta=META)
    w2.resume(Clock(3, 3.0))
    w2.update(Clock(4, 4.0), None, {"mass": 1.0, "P_xx_star": 5.0, "P_xy_star": -0.4})
    cols, meta = read_csv(p)
    assert "Pxx_nT" not in cols and cols["P_xx_star"].tolist() == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert cols["P_xy_star"][-1] == -0.4 and cols["step"].tolist() == [0, 1, 2, 3, 4] and meta["alpha"] == "0.9"
