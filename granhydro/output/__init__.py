"""Output shared by granhydro and dsmc: atomic files, metadata, CSV, VTK, checkpoints.

Writers only read state; they never change it.  Every file is written to a
temporary name in the destination folder and renamed into place, so an
interrupted run never leaves a half-written file behind.
"""
from .atomic import atomic_path, atomic_write_text
from .meta import UNITS, run_metadata
from .snapshot import Snapshot
from .table import read_csv, write_csv

__all__ = ["atomic_path", "atomic_write_text", "UNITS", "run_metadata", "read_csv", "write_csv", "Snapshot"]
