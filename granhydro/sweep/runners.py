"""Runners: what executes one case.  ``runner(case_text, outdir) -> {quantity: float}``.

A runner reads the resolved case TOML, writes whatever it likes into ``outdir`` (its
own folder; the sweep writes the markers) and returns the summary quantities that go
into the sweep's table.  Runners are registered by name as ``"module:function"`` so that
a worker imports them itself (nothing heavier than the name travels to it).

Summary names that have a linear-theory counterpart (``shear_rate``,
``longitudinal_rate``: growth rates at the box's smallest wavenumber, in units of
``nu_H``, i.e. per unit scaled time s) are plotted beside it.
"""
from __future__ import annotations

import importlib
import json
import math
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from ..output import atomic_write_text

__all__ = ["RUNNERS", "DEFAULT_RUNNER", "get_runner", "runner_id", "case_parameters", "linear_theory", "linear_runner"]

#: name -> "module:function".  The FiPy solver's runner is one more line here.
RUNNERS: dict[str, str] = {
    "linear": "granhydro.sweep.runners:linear_runner",
}
#: The runner ``granhydro sweep`` uses without ``--runner``.
DEFAULT_RUNNER = "linear"


def get_runner(name: str) -> Callable[[str, Path], Mapping[str, float]]:
    if name not in RUNNERS:
        raise ValueError(f"runner = {name!r} is not one of {', '.join(sorted(RUNNERS))}")
    mod, _, fn = RUNNERS[name].partition(":")
    return getattr(importlib.import_module(mod), fn)


def runner_id(runner: str | Callable) -> str:
    """Stable identity of a runner (a registered name or ``module.qualname``), part of each case hash."""
    if isinstance(runner, str):
        return runner
    import functools

    if isinstance(runner, functools.partial):
        kw = ",".join(f"{k}={v!r}" for k, v in sorted(runner.keywords.items()))
        return f"{runner_id(runner.func)}({','.join(map(repr, runner.args))};{kw})"
    return f"{getattr(runner, '__module__', '?')}.{getattr(runner, '__qualname__', repr(runner))}"


# --- reading the physical parameters out of a case -----------------------------------------
#: Where the parameters the linear theory needs live in a case file, first match wins.
PARAM_KEYS: dict[str, tuple[str, ...]] = {
    "alpha": ("material.alpha", "alpha"),
    "phi": ("material.phi", "initial.phi", "phi"),
    "closure": ("material.closure", "closure"),
    "L": ("box.L", "box.lengths", "box.length", "domain.L", "domain.lengths", "domain.length", "L", "box"),
}


def _lookup(case: Mapping[str, Any], keys: tuple[str, ...]):
    for key in keys:
        cur: Any = case
        for part in key.split("."):
            if isinstance(cur, Mapping) and part in cur:
                cur = cur[part]
            else:
                break
        else:
            if not isinstance(cur, Mapping):
                return cur
    return None


def case_parameters(case: Mapping[str, Any] | str) -> dict[str, Any]:
    """``{alpha, phi, closure, L_sigma}`` of a case (dict or TOML text); ``L_sigma`` None if absent.

    ``L_sigma`` is the largest box side (it sets the smallest wavenumber ``2 pi l / L``).
    """
    if isinstance(case, str):
        case = tomllib.loads(case)
    alpha = _lookup(case, PARAM_KEYS["alpha"])
    phi = _lookup(case, PARAM_KEYS["phi"])
    if alpha is None or phi is None:
        raise ValueError(
            "the case gives no alpha or phi: expected "
            f"{' or '.join(PARAM_KEYS['alpha'])} and {' or '.join(PARAM_KEYS['phi'])}"
        )
    L = _lookup(case, PARAM_KEYS["L"])
    if isinstance(L, (list, tuple)):
        L = max(float(x) for x in L) if L else None
    return {
        "alpha": float(alpha),
        "phi": float(phi),
        "closure": _lookup(case, PARAM_KEYS["closure"]) or "carnahan_starling",
        "L_sigma": None if L is None else float(L),
    }


def linear_theory(alpha: float, phi: float, closure: Any = None, L_sigma: float | None = None) -> dict[str, float]:
    """Linear-theory quantities of the HCS (granhydro.stability.LinearHCS), JSON-able floats.

    ``k_perp, k_par`` (1/l), ``l_sigma``, ``zeta_star``; with a box side ``L_sigma`` also
    ``k_min`` (1/l), ``shear_rate`` and ``longitudinal_rate`` (nu_H) at ``k_min`` and
    ``stable`` (1.0 or 0.0).
    """
    from ..stability import LinearHCS

    lin = LinearHCS(alpha, phi, closure)
    out = {"k_perp": lin.k_perp, "k_par": lin.k_par, "l_sigma": lin.l, "zeta_star": lin.zeta_star}
    if L_sigma is not None:
        b = lin.box(L_sigma)
        out.update(
            k_min=b["k_min"],
            shear_rate=b["shear_rate"],
            longitudinal_rate=b["longitudinal_rate"],
            stable=float(b["stable"]),
        )
    return {k: float(v) for k, v in out.items()}


def linear_runner(case_text: str, outdir: Path) -> dict[str, float]:
    """The linear theory of the case's (alpha, phi, closure, box): writes ``linear_theory.json``.

    Returns the growth rates at the box's smallest wavenumber (``shear_rate``,
    ``longitudinal_rate``, in nu_H), or ``k_perp, k_par`` when the case has no box side.
    """
    p = case_parameters(case_text)
    res = linear_theory(p["alpha"], p["phi"], p["closure"], p["L_sigma"])
    keys = ("shear_rate", "longitudinal_rate") if p["L_sigma"] is not None else ("k_perp", "k_par")
    from ..output import run_metadata

    meta = run_metadata(p["alpha"], p["phi"], p["closure"], L_sigma=p["L_sigma"])
    atomic_write_text(
        Path(outdir) / "linear_theory.json",
        json.dumps({"meta": meta, "linear_theory": {k: (v if math.isfinite(v) else str(v)) for k, v in res.items()}}, indent=1),
    )
    return {k: res[k] for k in keys}
