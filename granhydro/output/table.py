"""CSV tables with a commented metadata header (``# key = value`` lines)."""
from __future__ import annotations

import csv
import io
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .atomic import atomic_write_text


def _fmt(x: Any) -> str:
    if isinstance(x, (float, np.floating)):
        return repr(float(x))
    return str(x)


def write_csv(path: str | os.PathLike, columns: Mapping[str, Sequence[Any]], meta: Mapping[str, Any] | None = None) -> None:
    """Write equal-length columns to ``path`` atomically, metadata as ``# key = value`` lines."""
    names = list(columns)
    cols = [list(np.asarray(columns[k]).tolist()) for k in names]
    lengths = {len(c) for c in cols}
    if len(lengths) > 1:
        raise ValueError(f"columns have different lengths: {dict(zip(names, map(len, cols)))}")
    buf = io.StringIO()
    for k, v in (meta or {}).items():
        buf.write(f"# {k} = {v}\n")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    for row in zip(*cols):
        w.writerow([_fmt(x) for x in row])
    atomic_write_text(path, buf.getvalue())


def read_csv(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Read a file written by :func:`write_csv`: ``(columns as float arrays where possible, meta)``."""
    meta: dict[str, str] = {}
    lines = []
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            if line.startswith("#"):
                k, _, v = line[1:].partition("=")
                meta[k.strip()] = v.strip()
            else:
                lines.append(line)
    rows = list(csv.reader(lines))
    names, body = rows[0], rows[1:]
    out: dict[str, np.ndarray] = {}
    for j, name in enumerate(names):
        col = [r[j] for r in body]
        try:
            out[name] = np.array(col, dtype=float)
        except ValueError:
            out[name] = np.array(col, dtype=object)
    return out, meta
