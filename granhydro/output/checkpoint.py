"""Checkpoints (one atomic ``.npz`` each), finding the last one, and out-dir ownership.

API
---
``save_checkpoint(path, arrays, meta) -> Path``
    ``arrays``: name -> ndarray, the FULL state (saved bit for bit, no pickles).
    ``meta``: a JSON-able dict; REQUIRED keys ``code`` ("granhydro" or "dsmc"),
    ``step`` (int), ``time`` (physical t), ``case_text`` (the resolved case as
    TOML text).  Optional: ``scaled_time``, ``collisions_per_particle``,
    ``rng_state`` (``rng_state(rng)``; dsmc), ``reason`` ("interval", "stop",
    "error", "interrupt"), anything else JSON-able.  Added here: ``format``,
    ``format_version``, ``version`` (granhydro's), ``case_sha256``.
    The meta is stored as a JSON string in the array ``__meta__``.

``load_checkpoint(path, expect_case_hash=None, expect_code=None) -> (arrays, meta)``
    Refuses (``CheckpointError``, a ``ValueError``) a file that is not a
    checkpoint, has another checkpoint format, was written by an incompatible
    code version (different major.minor), by the other code, or (when
    ``expect_case_hash`` is given) for a different case; the message names both.

``latest_checkpoint(outdir) -> Path | None``
    The checkpoint with the highest step in ``OUTDIR/checkpoints/`` that loads.

``prepare_outdir(outdir, *, code, case_text, force=False, restart=False)``
    Claims an output folder: writes ``OUTDIR/run.json`` (code, version, case
    sha256) and ``OUTDIR/case.toml``.  Refuses (``OutdirInUse``) a folder that
    already holds a run unless ``force`` (which removes that run's outputs,
    only the file names granhydro writes, never a user's files) or ``restart``
    (which requires the same case), and a non-empty folder that holds no run
    unless ``force``.

``load_restart(outdir, *, code, case_text=None) -> (arrays, meta, path)``
    What ``run --restart OUTDIR`` calls: checks ``OUTDIR/run.json`` (same code;
    same case when ``case_text`` is given), loads the latest checkpoint and
    returns it; ``meta["case_text"]`` is the resolved case to rebuild the scene.

``rng_state(rng)`` / ``rng_from_state(state)``: a numpy Generator to/from a JSON-able dict.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .atomic import atomic_path, atomic_write_text

__all__ = [
    "CHECKPOINT_FORMAT",
    "CHECKPOINT_FORMAT_VERSION",
    "CheckpointError",
    "OutdirInUse",
    "case_hash",
    "case_hashes",
    "save_checkpoint",
    "load_checkpoint",
    "checkpoint_path",
    "list_checkpoints",
    "latest_checkpoint",
    "prepare_outdir",
    "read_run_info",
    "load_restart",
    "rng_state",
    "rng_from_state",
    "versions_compatible",
]

CHECKPOINT_FORMAT = "granhydro-checkpoint"
#: Bump when the layout of checkpoint files changes incompatibly.
CHECKPOINT_FORMAT_VERSION = 1
CHECKPOINT_DIR = "checkpoints"
RUN_INFO = "run.json"
CASE_COPY = "case.toml"
_META_KEY = "__meta__"
_REQUIRED = ("code", "step", "time", "case_text")
_CKPT_RE = re.compile(r"^checkpoint_(\d+)\.npz$")

#: File names a run writes into its out dir (removed by ``prepare_outdir(force=True)``).
OUTPUT_PATTERNS = ("fields_*.vtr", "fields*.pvd", "fields*.xdmf", "fields*.h5", "particles_*.vtu", "particles*.pvd",
                   "diagnostics.csv", RUN_INFO, CASE_COPY, "error.txt", "render_*.png",
                   "clusters*.csv", "structure_factor*.csv", "clusters*.png")  # granhydro.analysis (docs/clusters.md)
#: Folders a run (or ``granhydro plot``) writes into, and the file names it writes there: only
#: those are removed by ``prepare_outdir(force=True)``; the folder goes only if that empties it.
OUTPUT_DIRS = {CHECKPOINT_DIR: ("checkpoint_*.npz",),
               "plots": ("flow_energy.png", "density.png", "haff.png", "modes.png")}
#: What marks a folder as holding a run (a user's own ``*.vtr`` does not).
_RUN_MARKERS = (RUN_INFO, "diagnostics.csv", "fields.pvd", "fields.xdmf", "particles.pvd")


class CheckpointError(ValueError):
    """A checkpoint that cannot be used for this run (other case, incompatible version, not a checkpoint)."""


class OutdirInUse(ValueError):
    """The output folder already holds another run (use --force or --restart)."""


def _version() -> str:
    from .. import __version__

    return __version__


def case_hash(case_text: str) -> str:
    """sha256 (hex) of the resolved case's content, the identity of a run's case: the TOML parsed and written as
    canonical JSON, so that comments (the unit notes of the resolved ``case.toml``, a header) and layout are not
    part of it and a documentation change does not strand a run's checkpoints; without its ``[stop]`` table, so
    that ``--restart DIR stop.scaled_time=...`` continues a finished run further.  Text that is not TOML: its
    bytes."""
    import tomllib

    try:
        data = tomllib.loads(case_text)
        data.pop("stop", None)  # when to stop is not what is run: a restart may extend a finished run
        blob = json.dumps(data, sort_keys=True, default=str)
    except tomllib.TOMLDecodeError:
        blob = case_text
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()


def case_hashes(case_text: str) -> tuple[str, str]:
    """The identities a run of ``case_text`` may carry: :func:`case_hash`, and the sha256 of the raw text that runs
    written before it carry (their checkpoints still restart)."""
    return case_hash(case_text), hashlib.sha256(case_text.encode("utf-8")).hexdigest()


def _accepted_hashes(outdir: Path, info: Mapping[str, Any], case_text: str) -> tuple[str, ...] | None:
    """The identities under which the run in ``outdir`` (``info``: its run.json) is a run of ``case_text``, or
    ``None`` when it is not: :func:`case_hashes`, or, for a run of the raw-text identity whose wording has changed
    since, its stored ``case.toml`` when that text is the one it was hashed from and has the same content.  A run
    moved to the new identity on a restart keeps its old one (``case_sha256_before``) for its older checkpoints."""
    stored = info.get("case_sha256")
    hs = case_hashes(case_text) + tuple(h for h in (info.get("case_sha256_before"),) if h)
    if stored is None or stored in hs:
        return hs + ((stored,) if stored is not None and stored not in hs else ())
    texts = []  # the texts that may be the one the raw-text identity was taken of: the folder's copy, the checkpoints'
    copy = outdir / CASE_COPY
    if copy.exists():
        texts.append(copy.read_text(encoding="utf-8"))
    for _, p in reversed(list_checkpoints(outdir)[-2:]):
        t = _checkpoint_case_text(p)
        if t is not None:
            texts.append(t)
    for old in texts:
        if case_hashes(old)[1] == stored and case_hash(old) == hs[0]:
            return hs + (stored,)
    return None


def _meta_of(z) -> dict[str, Any]:
    """The meta dict of an open checkpoint ``np.load`` (stored as a JSON string in ``__meta__``)."""
    return json.loads(str(z[_META_KEY][()]))


def _checkpoint_case_text(path: Path) -> str | None:
    """The ``case_text`` of a checkpoint's meta, read without its arrays (``None`` if unreadable)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return str(_meta_of(z).get("case_text"))
    except Exception:  # noqa: BLE001 - a damaged or foreign file: no evidence
        return None


def _hash_ok(got, expect) -> bool:
    """``expect``: ``None`` (anything), one hash, or a tuple of accepted hashes."""
    if expect is None:
        return True
    return got in expect if isinstance(expect, tuple) else got == expect


def versions_compatible(a: str, b: str) -> bool:
    """Checkpoints are exchangeable between versions with the same major.minor."""
    return a.split(".")[:2] == b.split(".")[:2]


def rng_state(rng: np.random.Generator) -> dict[str, Any]:
    """The JSON-able state of a numpy Generator (its bit generator's state dict)."""
    return rng.bit_generator.state


def rng_from_state(state: Mapping[str, Any]) -> np.random.Generator:
    """A Generator continuing exactly from ``state`` (as returned by :func:`rng_state`)."""
    name = state["bit_generator"]
    bg_cls = getattr(np.random, name, None)
    if bg_cls is None:
        raise CheckpointError(f"rng_state bit_generator = {name!r} is not a numpy bit generator")
    bg = bg_cls()
    bg.state = dict(state)
    return np.random.Generator(bg)


def _jsonable(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return x


def save_checkpoint(path: str | os.PathLike, arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> Path:
    """Write one checkpoint ``.npz`` atomically (see module docstring); return its path."""
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"checkpoint path {str(path)!r} must end in .npz")
    missing = [k for k in _REQUIRED if k not in meta]
    if missing:
        raise ValueError(f"checkpoint meta lacks required key(s) {missing}; required: {list(_REQUIRED)}")
    if _META_KEY in arrays:
        raise ValueError(f"array name {_META_KEY!r} is reserved for the checkpoint metadata")
    full = _jsonable(dict(meta))
    full["step"] = int(full["step"])
    full["time"] = float(full["time"])
    full.update(
        format=CHECKPOINT_FORMAT,
        format_version=CHECKPOINT_FORMAT_VERSION,
        version=_version(),
        case_sha256=case_hash(str(meta["case_text"])),
    )
    text = json.dumps(full, sort_keys=True, allow_nan=True)
    payload = {}
    for k, v in arrays.items():
        a = np.asarray(v)
        if a.dtype == object:
            raise ValueError(f"checkpoint array {k!r} has dtype object; only numeric/bool/str arrays are saved")
        payload[k] = a
    payload[_META_KEY] = np.array(text)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **payload)
    return path


def load_checkpoint(
    path: str | os.PathLike,
    expect_case_hash: str | tuple[str, ...] | None = None,
    expect_code: str | None = None,
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read a checkpoint: ``(arrays, meta)``; refuse one that does not belong to this run."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            if _META_KEY not in z.files:
                raise CheckpointError(f"{path}: not a granhydro checkpoint (no {_META_KEY} entry)")
            meta = _meta_of(z)
            arrays = {k: z[k] for k in z.files if k != _META_KEY}
    except CheckpointError:
        raise
    except FileNotFoundError:
        raise
    except Exception as exc:  # zipfile/npy errors: a damaged or foreign file
        raise CheckpointError(f"{path}: not a readable checkpoint ({exc.__class__.__name__}: {exc})") from exc
    if meta.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path}: format {meta.get('format')!r} is not {CHECKPOINT_FORMAT!r}")
    if meta.get("format_version") != CHECKPOINT_FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format version {meta.get('format_version')} is incompatible with "
            f"this code's format version {CHECKPOINT_FORMAT_VERSION}"
        )
    here = _version()
    if not versions_compatible(str(meta.get("version", "?")), here):
        raise CheckpointError(
            f"{path}: written by version {meta.get('version')}, incompatible with this version {here} "
            "(major.minor must match)"
        )
    if expect_code is not None and meta.get("code") != expect_code:
        raise CheckpointError(f"{path}: a {meta.get('code')!r} checkpoint, this is {expect_code!r}")
    if not _hash_ok(meta.get("case_sha256"), expect_case_hash):
        mine = expect_case_hash[0] if isinstance(expect_case_hash, tuple) else expect_case_hash
        raise CheckpointError(
            f"{path}: checkpoint is for a different case (case sha256 {str(meta.get('case_sha256'))[:12]}..., "
            f"this case {mine[:12]}...)"
        )
    return arrays, meta


def checkpoint_path(outdir: str | os.PathLike, step: int) -> Path:
    """``OUTDIR/checkpoints/checkpoint_<step:09d>.npz``."""
    return Path(outdir) / CHECKPOINT_DIR / f"checkpoint_{int(step):09d}.npz"


def list_checkpoints(outdir: str | os.PathLike) -> list[tuple[int, Path]]:
    """``(step, path)`` of the checkpoints in ``OUTDIR/checkpoints``, by increasing step."""
    d = Path(outdir) / CHECKPOINT_DIR
    if not d.is_dir():
        return []
    out = []
    for p in d.iterdir():
        m = _CKPT_RE.match(p.name)
        if m:
            out.append((int(m.group(1)), p))
    return sorted(out)


def latest_checkpoint(outdir: str | os.PathLike, expect_case_hash: str | tuple[str, ...] | None = None,
                      expect_code: str | None = None) -> Path | None:
    """The highest-step checkpoint in ``outdir`` that loads and belongs to this run (``None`` if none).

    A damaged last file (there should be none: writes are atomic) falls back to the one before;
    a checkpoint of another case or version is an error, not skipped.
    """
    for _, p in reversed(list_checkpoints(outdir)):
        try:
            load_checkpoint(p, expect_case_hash=expect_case_hash, expect_code=expect_code)
        except CheckpointError as exc:
            if "not a readable checkpoint" in str(exc):
                continue
            raise
        return p
    return None


def read_run_info(outdir: str | os.PathLike) -> dict[str, Any] | None:
    """``OUTDIR/run.json`` as a dict, or ``None`` when the folder holds no run."""
    p = Path(outdir) / RUN_INFO
    if not p.exists():
        return None
    return json.loads(p.read_text(encoding="utf-8"))


def _holds_run(outdir: Path) -> bool:
    if list_checkpoints(outdir):
        return True
    return any((outdir / name).exists() for name in _RUN_MARKERS)


def clear_run_outputs(outdir: str | os.PathLike, extra_patterns=()) -> list[Path]:
    """Remove the files a run writes (``OUTPUT_PATTERNS``, the known names in ``OUTPUT_DIRS``); keep everything else.

    A folder of ``OUTPUT_DIRS`` is removed only when nothing else is left in it (a user's own
    files in ``plots/`` stay, and so does the folder).  ``extra_patterns``: more file patterns
    of the caller's code (relative to ``outdir``).
    """
    outdir = Path(outdir)
    removed = []
    for pat in tuple(OUTPUT_PATTERNS) + tuple(extra_patterns):
        for p in outdir.glob(pat):
            if p.is_file() or p.is_symlink():
                p.unlink()
                removed.append(p)
    for name, pats in OUTPUT_DIRS.items():
        d = outdir / name
        if not d.is_dir():
            continue
        for pat in pats:
            for p in d.glob(pat):
                if p.is_file():
                    p.unlink()
                    removed.append(p)
        for p in d.glob(".*.tmp"):  # temporaries of an interrupted atomic write
            p.unlink(missing_ok=True)
        if not any(d.iterdir()):
            d.rmdir()
            removed.append(d)
    return removed


def prepare_outdir(
    outdir: str | os.PathLike,
    *,
    code: str,
    case_text: str,
    force: bool = False,
    restart: bool = False,
    extra: Mapping[str, Any] | None = None,
    restartable: bool = True,
) -> Path:
    """Claim ``outdir`` for a run of ``case_text``; see module docstring.  Call BEFORE any work starts.

    - fresh or empty folder: claimed.
    - a non-empty folder that holds no run (someone else's files): ``OutdirInUse`` unless
      ``force`` (then the run writes beside those files, which are never removed).
    - holds a run, ``restart``: must be the same code and case, else ``OutdirInUse``; nothing is removed.
    - holds a run, ``force``: its outputs are removed, then claimed.
    - holds a run, neither: ``OutdirInUse`` ("... use --force to overwrite or --restart to continue").
    """
    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise OutdirInUse(f"output folder {str(outdir)!r} exists and is not a folder")
    h = case_hash(case_text)
    if outdir.is_dir() and _holds_run(outdir):
        info = read_run_info(outdir) or {}
        if restart:
            if info.get("code") not in (None, code):
                raise OutdirInUse(f"{outdir} holds a {info.get('code')!r} run, not a {code!r} run; cannot restart it")
            if _accepted_hashes(outdir, info, case_text) is None:
                raise OutdirInUse(
                    f"{outdir} holds a run of a different case (case sha256 {info['case_sha256'][:12]}..., "
                    f"this case {h[:12]}...); cannot restart it"
                )
            copy = outdir / CASE_COPY
            if not copy.exists() or copy.read_text(encoding="utf-8") != case_text:
                if info.get("case_sha256") not in (None, h):  # a raw-text identity: moved to the content one
                    info = {**info, "case_sha256": h, "case_sha256_before": info["case_sha256"]}
                    atomic_write_text(outdir / RUN_INFO, json.dumps(info, indent=2, sort_keys=True) + "\n")
                atomic_write_text(copy, case_text)  # the same run, its stop (or wording) of now: what a later restart reads
            return outdir
        if not force:
            what = f"a {info.get('code', 'previous')} run" + (
                f" (case sha256 {info['case_sha256'][:12]}...)" if "case_sha256" in info else "")
            how = "use --force to overwrite or --restart to continue it" if restartable else (
                "use --force to overwrite it, or another --out")
            raise OutdirInUse(f"{outdir} already holds {what}; {how}")
        clear_run_outputs(outdir)
    elif restart:
        raise OutdirInUse(f"{outdir} holds no run to restart")
    elif outdir.is_dir() and not force and any(outdir.iterdir()):
        first = sorted(p.name for p in outdir.iterdir())[0]
        raise OutdirInUse(f"{outdir} is not empty ({first}, ...) and holds no run; choose an empty or new folder, "
                          "or use --force to write the run beside those files (they are kept)")
    outdir.mkdir(parents=True, exist_ok=True)
    info = {"code": code, "version": _version(), "case_sha256": h, "checkpoint_format_version": CHECKPOINT_FORMAT_VERSION}
    info.update(_jsonable(dict(extra or {})))
    atomic_write_text(outdir / CASE_COPY, case_text)
    atomic_write_text(outdir / RUN_INFO, json.dumps(info, indent=2, sort_keys=True) + "\n")
    return outdir


def load_restart(
    outdir: str | os.PathLike, *, code: str, case_text: str | None = None
) -> tuple[dict[str, np.ndarray], dict[str, Any], Path]:
    """Find and load the checkpoint to continue the run in ``outdir`` (``--restart OUTDIR``).

    Refuses (``CheckpointError``) a folder without a run or without a checkpoint,
    a run of the other code, and, when ``case_text`` is given, a different case.
    Returns ``(arrays, meta, checkpoint path)``.
    """
    outdir = Path(outdir)
    if not outdir.is_dir():
        raise CheckpointError(f"--restart {outdir}: no such output folder")
    info = read_run_info(outdir)
    if info is None:
        raise CheckpointError(f"--restart {outdir}: the folder holds no run ({RUN_INFO} missing)")
    if info.get("code") != code:
        raise CheckpointError(f"--restart {outdir}: a {info.get('code')!r} run, not a {code!r} run")
    expect = info.get("case_sha256")
    if case_text is None and (outdir / CASE_COPY).exists():
        case_text = (outdir / CASE_COPY).read_text(encoding="utf-8")
    if case_text is not None:
        hs = _accepted_hashes(outdir, info, case_text)
        if hs is None:
            raise CheckpointError(
                f"--restart {outdir}: the folder holds a run of a different case (case sha256 {expect[:12]}..., "
                f"this case {case_hash(case_text)[:12]}...)"
            )
        expect = hs  # checkpoints of either identity (a run begun before the canonical hash, continued after it)
    p = latest_checkpoint(outdir, expect_case_hash=expect, expect_code=code)
    if p is None:
        raise CheckpointError(f"--restart {outdir}: no checkpoint in {outdir / CHECKPOINT_DIR}")
    arrays, meta = load_checkpoint(p, expect_case_hash=expect, expect_code=code)
    return arrays, meta, p
