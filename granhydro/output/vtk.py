"""VTK XML output that ParaView opens: one ``.vtr`` per snapshot plus a ``.pvd`` time series.

API
---
``write_snapshot(path, snap) -> Path``
    Write a :class:`~granhydro.output.snapshot.Snapshot` as a VTK XML rectilinear
    grid (``.vtr``, written by pyvista/VTK, atomically).  The periodic box
    ``[0, L_x] x [0, L_y] x [0, L_z]`` (sigma) is always a 3D grid: a 1D or 2D box
    gets ONE cell in each missing direction, of thickness equal to the largest
    resolved box side (1 sigma for a homogeneous scene), so ParaView shows it at
    once from its default camera.  Cell arrays are written exactly as given
    (float64 stays float64, bit for bit); a ``shape + (3,)`` array becomes a
    3-component vector.  Field data = ``snap.field_data`` plus ``time``,
    ``scaled_time``, ``step``, ``collisions_per_particle``, ``dimension``,
    ``lengths`` and ``version``.  ``snap.field_data`` must hold at least
    ``alpha, phi, closure, units`` (use ``run_metadata``), else ``ValueError``.

``PVDSeries(path)``
    A ``.pvd`` collection.  ``add(filename, time, scaled_time, step=...)`` appends
    one entry and rewrites the index atomically, so an interrupted run always
    leaves a valid series.  Opening an existing ``.pvd`` reloads its entries
    (restart); ``truncate_after(step)`` drops entries written after a restart
    point.  Two files are kept: ``NAME.pvd`` whose ``timestep`` is the physical
    time t, and ``NAME_scaled.pvd`` whose ``timestep`` is the HCS scaled time s
    (ParaView's time slider then runs in collisions-clock units).  Every entry
    also carries the other times as extra attributes.

``write_particles(path, positions, velocities, field_data=None) -> Path``
    A dsmc particle snapshot as ``.vtu`` points (one VTK_VERTEX per particle) with
    a ``velocity`` point vector.

Index order of every cell array is (x, y, z) as in :class:`Snapshot`; VTK's
x-fastest cell order is produced here (Fortran-order flattening).
"""
from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .atomic import atomic_path, atomic_write_text
from .snapshot import Snapshot

__all__ = ["write_snapshot", "PVDSeries", "PVDEntry", "write_particles", "padded_geometry", "to_vtk_cell_array"]


#: Field data every snapshot must carry (``run_metadata`` provides them).
REQUIRED_FIELD_DATA = ("alpha", "phi", "closure", "units")


def _version() -> str:
    from .. import __version__

    return __version__


def padded_geometry(lengths, shape) -> tuple[tuple[float, float, float], tuple[int, int, int]]:
    """Box sides and cell counts in 3D: missing directions get 1 cell of the largest resolved side.

    ``lengths`` in sigma, ``shape`` cells per resolved direction.  A homogeneous
    scene (no resolved direction) becomes one 1 x 1 x 1 sigma cell.
    """
    lengths = tuple(float(x) for x in lengths)
    shape = tuple(int(x) for x in shape)
    if len(lengths) != len(shape):
        raise ValueError(f"lengths {lengths} and shape {shape} must have the same length (the dimension)")
    if len(shape) > 3:
        raise ValueError(f"dimension must be 0..3, got shape {shape}")
    for i, (L, nc) in enumerate(zip(lengths, shape)):
        if not (math.isfinite(L) and L > 0):
            raise ValueError(f"lengths[{i}] = {L} must be a finite positive box side in sigma")
        if nc < 1:
            raise ValueError(f"shape[{i}] = {nc} must be >= 1 cell")
    pad = max(lengths) if lengths else 1.0
    L3 = lengths + (pad,) * (3 - len(lengths))
    n3 = shape + (1,) * (3 - len(shape))
    return L3, n3


def to_vtk_cell_array(name: str, a: Any, shape: tuple[int, ...]) -> np.ndarray:
    """An (x, y, z)-indexed array of shape ``shape`` or ``shape + (3,)`` in VTK cell order.

    Returns ``(ncells,)`` for a scalar, ``(ncells, 3)`` for a vector; the dtype is kept.
    """
    a = np.asarray(a)
    shape = tuple(shape)
    ncells = int(np.prod(shape)) if shape else 1
    if a.shape == shape:
        return np.ascontiguousarray(a.reshape(ncells, order="F"))
    if a.shape == shape + (3,):
        return np.ascontiguousarray(a.reshape(ncells, 3, order="F"))
    raise ValueError(
        f"cell array {name!r} has shape {a.shape}; expected {shape} (scalar) or {shape + (3,)} (3-component vector)"
    )


def _field_value(name: str, v: Any) -> Any:
    """Field data as VTK takes it: numbers as 1-element arrays, strings as strings."""
    if isinstance(v, str):
        return v
    if isinstance(v, (bool, np.bool_)):
        return np.array([int(v)], dtype=np.int64)
    if isinstance(v, (int, np.integer)):
        return np.array([int(v)], dtype=np.int64)
    if isinstance(v, (float, np.floating)):
        return np.array([float(v)], dtype=np.float64)
    arr = np.asarray(v)
    if arr.ndim == 1 and arr.dtype.kind in "fiu" and arr.size > 0:
        return arr
    raise TypeError(f"field data {name!r} = {v!r}: must be a number, a string or a 1D numeric sequence")


def snapshot_field_data(snap: Snapshot) -> dict[str, Any]:
    """Field data written for ``snap``: its own field_data plus the clock and the code version."""
    fd: dict[str, Any] = dict(snap.field_data)
    fd.update(
        time=float(snap.time),
        scaled_time=float(snap.scaled_time),
        step=int(snap.step),
        collisions_per_particle=float(snap.collisions_per_particle),
        dimension=int(snap.dimension),
        version=str(fd.get("version", _version())),
    )
    if snap.lengths:
        fd["lengths"] = np.asarray(snap.lengths, dtype=np.float64)
    return fd


def write_snapshot(path: str | os.PathLike, snap: Snapshot) -> Path:
    """Write ``snap`` to ``path`` (``.vtr``) atomically; return the path.

    See the module docstring for the geometry, array and field-data conventions.
    """
    import pyvista as pv

    path = Path(path)
    if path.suffix != ".vtr":
        raise ValueError(f"snapshot path {str(path)!r} must end in .vtr (VTK XML rectilinear grid)")
    missing = [k for k in REQUIRED_FIELD_DATA if k not in snap.field_data]
    if missing:
        raise ValueError(f"snapshot field_data lacks {missing}: every output records {list(REQUIRED_FIELD_DATA)} "
                         "(build it with granhydro.output.run_metadata)")
    L3, n3 = padded_geometry(snap.lengths, snap.shape)
    coords = [np.linspace(0.0, L, nc + 1) for L, nc in zip(L3, n3)]
    for c, L in zip(coords, L3):
        c[-1] = L  # exact box side
    grid = pv.RectilinearGrid(*coords)
    for name, a in snap.cell_data.items():
        grid.cell_data[name] = to_vtk_cell_array(name, a, tuple(snap.shape))
    for name, v in snapshot_field_data(snap).items():
        grid.field_data[name] = _field_value(name, v)
    with atomic_path(path) as tmp:
        grid.save(tmp, binary=True)
    return path


def write_particles(
    path: str | os.PathLike,
    positions: np.ndarray,
    velocities: np.ndarray,
    field_data: Mapping[str, Any] | None = None,
    point_data: Mapping[str, np.ndarray] | None = None,
) -> Path:
    """Write particles as ``.vtu`` points (VTK_VERTEX cells) with a ``velocity`` vector, atomically.

    ``positions`` and ``velocities``: ``(N, 3)`` arrays (sigma, and sigma per code time unit).
    ``point_data``: more per-particle arrays (``(N,)`` or ``(N, 3)``).  ``field_data`` as for snapshots.
    """
    import pyvista as pv

    path = Path(path)
    if path.suffix != ".vtu":
        raise ValueError(f"particle path {str(path)!r} must end in .vtu (VTK XML unstructured grid)")
    x = np.asarray(positions, dtype=np.float64)
    v = np.asarray(velocities)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"positions have shape {x.shape}; expected (N, 3)")
    if v.shape != x.shape:
        raise ValueError(f"velocities have shape {v.shape}; expected {x.shape} like the positions")
    n = x.shape[0]
    cells = np.column_stack([np.ones(n, dtype=np.int64), np.arange(n, dtype=np.int64)]).ravel()
    celltypes = np.full(n, pv.CellType.VERTEX, dtype=np.uint8)
    grid = pv.UnstructuredGrid(cells, celltypes, x)
    grid.point_data["velocity"] = v
    for name, a in (point_data or {}).items():
        a = np.asarray(a)
        if a.shape[:1] != (n,):
            raise ValueError(f"point array {name!r} has shape {a.shape}; expected ({n},) or ({n}, k)")
        grid.point_data[name] = a
    fd = dict(field_data or {})
    fd.setdefault("version", _version())
    for name, val in fd.items():
        grid.field_data[name] = _field_value(name, val)
    with atomic_path(path) as tmp:
        grid.save(tmp, binary=True)
    return path


@dataclass(frozen=True)
class PVDEntry:
    """One ``<DataSet>`` of a ``.pvd``: file name relative to the ``.pvd``, times, step."""

    file: str
    time: float
    scaled_time: float
    step: int
    collisions_per_particle: float = float("nan")


class PVDSeries:
    """A ``.pvd`` time series, rewritten atomically after every :meth:`add`.

    ``path``: the ``NAME.pvd`` (physical time t as ParaView's time).  A companion
    ``NAME_scaled.pvd`` (scaled time s as ParaView's time) is kept alongside.
    An existing ``NAME.pvd`` is reloaded, so a restarted run appends to it.
    """

    def __init__(self, path: str | os.PathLike, *, scaled_companion: bool = True):
        self.path = Path(path)
        if self.path.suffix != ".pvd":
            raise ValueError(f"series path {str(self.path)!r} must end in .pvd")
        self.scaled_path = self.path.with_name(self.path.stem + "_scaled.pvd") if scaled_companion else None
        self.entries: list[PVDEntry] = []
        if self.path.exists():
            self.entries = self.read(self.path)

    # -- reading ---------------------------------------------------------------
    @staticmethod
    def read(path: str | os.PathLike) -> list[PVDEntry]:
        """Entries of a ``.pvd`` written by this class (``file``, ``time``, ``scaled_time``, ``step``)."""
        root = ET.parse(path).getroot()
        if root.get("type") != "Collection":
            raise ValueError(f"{path}: not a VTK Collection (.pvd) file")
        out = []
        for ds in root.iter("DataSet"):
            t = float(ds.get("time", ds.get("timestep")))
            out.append(
                PVDEntry(
                    file=ds.get("file"),
                    time=t,
                    scaled_time=float(ds.get("scaled_time", "nan")),
                    step=int(ds.get("step", "-1")),
                    collisions_per_particle=float(ds.get("collisions_per_particle", "nan")),
                )
            )
        return out

    # -- writing ---------------------------------------------------------------
    def add(self, filename: str | os.PathLike, time: float, scaled_time: float, *, step: int = -1,
            collisions_per_particle: float = float("nan")) -> None:
        """Append a dataset (``filename`` absolute or relative to the .pvd) and rewrite the index(es)."""
        f = Path(filename)
        if f.is_absolute():
            f = Path(os.path.relpath(f, self.path.parent))
        entry = PVDEntry(f.as_posix(), float(time), float(scaled_time), int(step), float(collisions_per_particle))
        # a re-written step (after a restart) replaces the old entry
        self.entries = [e for e in self.entries if not (e.file == entry.file or (step >= 0 and e.step == step))]
        self.entries.append(entry)
        self.entries.sort(key=lambda e: (e.time, e.step))
        self.flush()

    def truncate_after(self, step: int) -> list[PVDEntry]:
        """Drop entries with ``step`` greater than ``step`` (a restart point); return the dropped ones."""
        dropped = [e for e in self.entries if e.step > step]
        if dropped:
            self.entries = [e for e in self.entries if e.step <= step]
            self.flush()
        return dropped

    def _xml(self, time_key: str) -> str:
        lines = [
            '<?xml version="1.0"?>',
            '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
            "  <Collection>",
        ]
        for e in self.entries:
            ts = e.time if time_key == "time" else e.scaled_time
            attrs = {
                "timestep": repr(float(ts)),
                "part": "0",
                "file": e.file,
                "time": repr(e.time),
                "scaled_time": repr(e.scaled_time),
                "step": str(e.step),
                "collisions_per_particle": repr(e.collisions_per_particle),
            }
            from xml.sax.saxutils import quoteattr

            lines.append("    <DataSet " + " ".join(f"{k}={quoteattr(v)}" for k, v in attrs.items()) + "/>")
        lines += ["  </Collection>", "</VTKFile>", ""]
        return "\n".join(lines)

    def flush(self) -> None:
        """Rewrite the ``.pvd`` (and its ``_scaled`` companion) atomically."""
        atomic_write_text(self.path, self._xml("time"))
        if self.scaled_path is not None:
            atomic_write_text(self.scaled_path, self._xml("scaled_time"))

    def __len__(self) -> int:
        return len(self.entries)
