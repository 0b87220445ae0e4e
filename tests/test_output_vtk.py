"""VTK files read back with VTK's own XML readers, compared bit for bit with the in-memory fields."""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

vtk = pytest.importorskip("vtk")
from vtk.util.numpy_support import vtk_to_numpy  # noqa: E402

from granhydro.output import PVDSeries, Snapshot, run_metadata, write_particles, write_snapshot  # noqa: E402
from granhydro.output.vtk import padded_geometry  # noqa: E402

META = run_metadata(0.8, 0.2, "carnahan_starling")


def read_vtr(path):
    r = vtk.vtkXMLRectilinearGridReader()
    r.SetFileName(str(path))
    r.Update()
    assert r.GetErrorCode() == 0
    return r.GetOutput()


def cell_arrays(grid):
    cd = grid.GetCellData()
    return {cd.GetArrayName(i): vtk_to_numpy(cd.GetArray(i)) for i in range(cd.GetNumberOfArrays())}


def field_values(grid):
    fd = grid.GetFieldData()
    out = {}
    for i in range(fd.GetNumberOfArrays()):
        a = fd.GetAbstractArray(i)
        if a.IsA("vtkStringArray"):
            out[fd.GetArrayName(i)] = a.GetValue(0)
        else:
            out[fd.GetArrayName(i)] = vtk_to_numpy(a).copy()
    return out


def make_snapshot(shape, lengths, seed=0, **extra_fd):
    rng = np.random.default_rng(seed)
    cd = {
        "n": rng.random(shape),
        "phi": rng.random(shape),
        "T": rng.random(shape) * 1e-7,  # cooled: tiny numbers must survive exactly
        "theta": 1 + rng.standard_normal(shape) * 1e-3,
        "U": rng.standard_normal(tuple(shape) + (3,)),
        "p": rng.random(shape),
        "count": rng.integers(0, 50, size=shape),
        "n_stderr": rng.random(shape) * 1e-2,
    }
    if len(shape) == 2:
        cd["vorticity"] = rng.standard_normal(shape)
    elif len(shape) == 3:
        cd["vorticity"] = rng.standard_normal(tuple(shape) + (3,))
    fd = dict(META, **extra_fd)
    return Snapshot(step=17, time=0.1 + 0.2, scaled_time=math.pi, collisions_per_particle=2.5e3,
                    lengths=tuple(lengths), shape=tuple(shape), cell_data=cd, field_data=fd)


@pytest.mark.parametrize("shape,lengths", [((7,), (21.0,)), ((6, 5), (12.0, 7.5)), ((4, 3, 5), (8.0, 6.0, 10.0)),
                                           ((), ())])
def test_snapshot_round_trip_bit_for_bit(tmp_path, shape, lengths):
    snap = make_snapshot(shape, lengths)
    if not shape:  # homogeneous scene: one cell
        snap = Snapshot(3, 1.0, 2.0, 0.5, (), (), {"T": np.array(0.25)}, dict(META))
    p = write_snapshot(tmp_path / "s.vtr", snap)
    g = read_vtr(p)
    L3, n3 = padded_geometry(lengths, shape)
    assert g.GetDimensions() == tuple(nc + 1 for nc in n3)
    assert g.GetBounds() == (0.0, L3[0], 0.0, L3[1], 0.0, L3[2])
    got = cell_arrays(g)
    assert set(got) == set(snap.cell_data)
    for name, a in snap.cell_data.items():
        b = got[name]
        a = np.asarray(a)
        # back to (x, y, z) index order: VTK cells run x fastest
        b = b.reshape(a.shape, order="F")
        assert b.dtype == a.dtype, name
        assert b.tobytes() == np.ascontiguousarray(a).tobytes(), name
    fd = field_values(g)
    assert fd["alpha"][0] == 0.8 and fd["phi"][0] == 0.2
    assert fd["closure"] == META["closure"]
    assert fd["units"] == META["units"]
    assert fd["time"][0] == snap.time and fd["scaled_time"][0] == snap.scaled_time
    assert fd["step"][0] == snap.step and fd["collisions_per_particle"][0] == snap.collisions_per_particle
    assert fd["dimension"][0] == len(shape)
    from granhydro import __version__
    assert fd["version"] == __version__
    for k in ("l_sigma", "nu0", "zeta_star", "T0"):
        assert fd[k][0] == META[k]


def test_vector_components_and_cell_order_against_cell_centres(tmp_path):
    """Cell (i, j, k) of the array lands in the VTK cell whose centre is ((i+1/2)dx, (j+1/2)dy, (k+1/2)dz)."""
    shape, lengths = (5, 4, 3), (10.0, 4.0, 6.0)
    idx = np.indices(shape)
    centres = np.stack([(idx[d] + 0.5) * lengths[d] / shape[d] for d in range(3)], axis=-1)
    snap = Snapshot(0, 0.0, 0.0, 0.0, lengths, shape, {"X": centres, "i": idx[0] + 10 * idx[1] + 100 * idx[2]},
                    dict(META))
    g = read_vtr(write_snapshot(tmp_path / "c.vtr", snap))
    cc = vtk.vtkCellCenters()
    cc.SetInputData(g)
    cc.Update()
    xyz = vtk_to_numpy(cc.GetOutput().GetPoints().GetData())
    X = vtk_to_numpy(g.GetCellData().GetArray("X"))
    assert X.shape == (60, 3)
    np.testing.assert_allclose(X, xyz, rtol=0, atol=1e-12)
    i = vtk_to_numpy(g.GetCellData().GetArray("i"))
    k = np.round(xyz / (np.array(lengths) / shape) - 0.5).astype(int)
    assert np.array_equal(i, k[:, 0] + 10 * k[:, 1] + 100 * k[:, 2])


def test_padding_of_1d_and_2d_boxes():
    assert padded_geometry((21.0,), (7,)) == ((21.0, 21.0, 21.0), (7, 1, 1))
    assert padded_geometry((12.0, 7.5), (6, 5)) == ((12.0, 7.5, 12.0), (6, 5, 1))
    assert padded_geometry((), ()) == ((1.0, 1.0, 1.0), (1, 1, 1))
    with pytest.raises(ValueError, match="lengths\\[0\\]"):
        padded_geometry((-1.0,), (3,))
    with pytest.raises(ValueError, match="shape\\[1\\]"):
        padded_geometry((1.0, 1.0), (3, 0))


def test_bad_snapshots_are_refused_before_writing(tmp_path):
    snap = make_snapshot((4, 3), (4.0, 3.0))
    bad = Snapshot(0, 0.0, 0.0, 0.0, (4.0, 3.0), (4, 3), {"n": np.ones((3, 4))}, dict(META))
    with pytest.raises(ValueError, match="'n' has shape \\(3, 4\\)"):
        write_snapshot(tmp_path / "a.vtr", bad)
    no_meta = Snapshot(0, 0.0, 0.0, 0.0, (4.0, 3.0), (4, 3), {"n": np.ones((4, 3))}, {"alpha": 0.9})
    with pytest.raises(ValueError, match="field_data lacks"):
        write_snapshot(tmp_path / "b.vtr", no_meta)
    with pytest.raises(ValueError, match="must end in .vtr"):
        write_snapshot(tmp_path / "c.vtu", snap)
    assert list(tmp_path.iterdir()) == []


def test_failed_write_leaves_previous_file_and_no_temporaries(tmp_path, monkeypatch):
    import pyvista as pv

    p = write_snapshot(tmp_path / "s.vtr", make_snapshot((4, 3), (4.0, 3.0), seed=1))
    before = p.read_bytes()

    def boom(self, *a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(pv.RectilinearGrid, "save", boom)
    with pytest.raises(OSError):
        write_snapshot(p, make_snapshot((4, 3), (4.0, 3.0), seed=2))
    assert p.read_bytes() == before
    assert [q.name for q in tmp_path.iterdir()] == ["s.vtr"]


def test_pvd_series_reload_truncate_and_read_by_pyvista(tmp_path):
    import pyvista as pv

    series = PVDSeries(tmp_path / "fields.pvd")
    for step in range(4):
        snap = make_snapshot((4, 3), (4.0, 3.0), seed=step)
        snap = Snapshot(step, 0.5 * step, 0.7 * step, 1.1 * step, snap.lengths, snap.shape, snap.cell_data,
                        snap.field_data)
        p = write_snapshot(tmp_path / f"fields_{step:09d}.vtr", snap)
        series.add(p.name, snap.time, snap.scaled_time, step=step, collisions_per_particle=snap.collisions_per_particle)
        # after every add the index on disk is complete and valid
        assert len(ET.parse(tmp_path / "fields.pvd").getroot().findall("./Collection/DataSet")) == step + 1
    r = pv.get_reader(str(tmp_path / "fields.pvd"))
    assert r.time_values == [0.0, 0.5, 1.0, 1.5]
    rs = pv.get_reader(str(tmp_path / "fields_scaled.pvd"))
    assert rs.time_values == [0.0, 0.7, 1.4, 0.7 * 3]
    again = PVDSeries(tmp_path / "fields.pvd")  # restart: reload
    assert [e.step for e in again.entries] == [0, 1, 2, 3]
    assert again.entries[2].collisions_per_particle == 1.1 * 2
    dropped = again.truncate_after(1)
    assert [e.step for e in dropped] == [2, 3]
    assert [e.step for e in PVDSeries.read(tmp_path / "fields.pvd")] == [0, 1]
    assert [e.step for e in PVDSeries.read(tmp_path / "fields_scaled.pvd")] == [0, 1]
    # re-adding a step replaces its entry instead of duplicating it
    again.add("fields_000000001.vtr", 0.5, 0.7, step=1)
    assert [e.step for e in PVDSeries.read(tmp_path / "fields.pvd")] == [0, 1]


def test_particles_vtu_round_trip(tmp_path):
    rng = np.random.default_rng(5)
    x = rng.random((200, 3)) * 10
    v = rng.standard_normal((200, 3))
    species = rng.integers(0, 3, 200)
    p = write_particles(tmp_path / "p.vtu", x, v, field_data=dict(META, time=1.5, step=9),
                        point_data={"cell": species})
    r = vtk.vtkXMLUnstructuredGridReader()
    r.SetFileName(str(p))
    r.Update()
    g = r.GetOutput()
    assert g.GetNumberOfPoints() == 200 and g.GetNumberOfCells() == 200
    assert {g.GetCellType(i) for i in range(200)} == {vtk.VTK_VERTEX}
    assert vtk_to_numpy(g.GetPoints().GetData()).tobytes() == x.tobytes()
    assert vtk_to_numpy(g.GetPointData().GetArray("velocity")).tobytes() == v.tobytes()
    assert np.array_equal(vtk_to_numpy(g.GetPointData().GetArray("cell")), species)
    fd = field_values(g)
    assert fd["time"][0] == 1.5 and fd["step"][0] == 9 and fd["alpha"][0] == 0.8
    with pytest.raises(ValueError, match="velocities have shape"):
        write_particles(tmp_path / "q.vtu", x, v[:10])
