"""Metadata recorded in every output: material, closure, units and scales."""
from __future__ import annotations

import math
from typing import Any

#: Code units, written into every output file.
UNITS = "code units m = sigma = k_B = 1; temperature in an energy unit eps (T0 given in eps); time in sigma*sqrt(m/eps)"


def run_metadata(alpha: float, phi: float, closure: Any, *, T0: float = 1.0, transport: Any = None,
                 hcs_cooling: bool = True, **extra: Any) -> dict[str, Any]:
    """The metadata every granhydro/dsmc output records (a flat JSON-able dict).

    Includes alpha, phi, the closure name, the transport set (default kinetic_model), the units and
    the HCS scales at t = 0 (of that set):
    the length unit ``l`` (in sigma), ``nu0``, ``zeta_star`` and the Haff time ``t0``.
    ``hcs_cooling=False`` (a scene with walls or a drive, not a freely cooling gas): without the HCS
    cooling rate ``zeta_star`` and the Haff time ``t0_haff``, which mean nothing there.
    """
    from .. import __version__
    from ..hcs import HCS

    h = HCS(alpha=alpha, phi=phi, T0=T0, closure=closure, transport=transport)
    meta: dict[str, Any] = {
        "code": "granhydro",
        "version": __version__,
        "alpha": float(h.alpha),
        "phi": float(h.phi),
        "n": float(h.n),
        "closure": h.closure.name,
        "transport": h.transport.name,
        "units": UNITS,
        "T0": float(h.T0),
        "l_sigma": float(h.l),
        "nu0": float(h.nu0),
        "zeta_star": float(h.zeta_star),
        "t0_haff": float(h.t0) if math.isfinite(h.t0) else "inf",
    }
    if not hcs_cooling:
        del meta["zeta_star"], meta["t0_haff"]
    meta.update(extra)
    return meta


def cools_freely(scene: Any) -> bool:
    """Whether a scene's gas cools freely (no ``[walls]``, no ``[drive]``): only then do the HCS cooling rate
    ``zeta_star`` and Haff's time ``t0_haff`` belong in its metadata (``run_metadata(hcs_cooling=...)``)."""
    ext = getattr(scene, "extensions", {}) or {}
    return "walls" not in ext and "drive" not in ext
