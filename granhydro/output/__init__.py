"""Output shared by granhydro and dsmc: atomic files, metadata, CSV, VTK, checkpoints.

Modules: ``vtk`` (write_snapshot, PVDSeries, write_particles), ``writers`` (Schedule and
the scheduled writers, run-loop order), ``checkpoint`` (save/load/latest, out-dir claims).
See docs/output.md for the file layout and the restart protocol.

Writers only read state; they never change it.  Every file is written to a
temporary name in the destination folder and renamed into place, so an
interrupted run never leaves a half-written file behind.
"""
from .atomic import atomic_path, atomic_write_text
from .meta import UNITS, cools_freely, run_metadata
from .snapshot import Snapshot
from .table import read_csv, write_csv

__all__ = ["atomic_path", "atomic_write_text", "UNITS", "cools_freely", "run_metadata", "read_csv", "write_csv", "Snapshot"]

# VTK (pyvista) is imported only when a VTK file is written, so these imports stay cheap.
from .checkpoint import (  # noqa: E402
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
from .vtk import PVDSeries, write_particles, write_snapshot  # noqa: E402
from .writers import (  # noqa: E402
    CheckpointWriter,
    Clock,
    DiagnosticsWriter,
    ParticleSeriesWriter,
    Schedule,
    VTKSeriesWriter,
    Writers,
)

__all__ += [
    "CheckpointError", "OutdirInUse", "case_hash", "latest_checkpoint", "load_checkpoint", "load_restart", "prepare_outdir",
    "rng_from_state", "rng_state", "save_checkpoint", "PVDSeries", "write_particles", "write_snapshot",
    "CheckpointWriter", "Clock", "DiagnosticsWriter", "ParticleSeriesWriter", "Schedule", "VTKSeriesWriter",
    "Writers",
]
