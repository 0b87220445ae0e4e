"""``granhydro critical``: critical wavenumbers and box sizes of the HCS."""
from __future__ import annotations

import json
import math


def add_parser(sub):
    p = sub.add_parser(
        "critical",
        help="critical wavenumbers k_perp, k_par and box sizes of the homogeneous cooling state",
        description=(
            "Critical wavenumbers (units 1/l, l = v0/nu_H) and critical box sides (in sigma and in l) "
            "of the shear and longitudinal (heat) instabilities of the HCS."
        ),
    )
    p.add_argument("--alpha", type=float, required=True, help="restitution coefficient, 0 < alpha <= 1")
    p.add_argument("--phi", type=float, required=True, help="solid fraction pi n sigma^3/6")
    p.add_argument("--closure", default="carnahan_starling", help="contact-value closure (default carnahan_starling)")
    p.add_argument("--transport", default="kinetic_model",
                   help="transport set: kinetic_model (the paper's, default) or enskog (Garzo-Dufty 1999)")
    p.add_argument("--box", type=float, default=None, help="side L of a periodic cube, in sigma: say what it shows")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.set_defaults(func=run)
    return p


def _num(x: float):
    return x if math.isfinite(x) else None  # JSON has no inf: null means "no instability"


def run(args) -> int:
    from ..stability import UNITS, LinearHCS

    lin = LinearHCS(args.alpha, args.phi, args.closure, args.transport)
    box = lin.box(args.box) if args.box is not None else None
    if args.json:
        out = {
            "alpha": lin.alpha,
            "phi": lin.phi,
            "closure": lin.closure.name,
            "transport": lin.transport.name,
            "k_perp": lin.k_perp,
            "k_par": _num(lin.k_par),
            "longitudinal_unstable_all_k": math.isinf(lin.k_par),
            "L_perp_sigma": _num(lin.L_perp_sigma),
            "L_par_sigma": _num(lin.L_par_sigma),
            "L_perp_l": _num(lin.L_perp),
            "L_par_l": _num(lin.L_par),
            "l_sigma": lin.l,
            "zeta_star": lin.zeta_star,
            "units": UNITS,
        }
        if box is not None:
            out["box"] = box
        print(json.dumps(out))
        return 0
    print(f"HCS at alpha = {lin.alpha:g}, phi = {lin.phi:g}, closure {lin.closure.name}, transport {lin.transport.name}")
    print(f"  units: {UNITS}")
    print(f"  l = {lin.l:.6g} sigma, zeta* = {lin.zeta_star:.6g}")
    print(f"  shear:        k_perp = {lin.k_perp + 0.0:.6g} / l   L_perp = {lin.L_perp_sigma:.6g} sigma = {lin.L_perp:.6g} l")
    if math.isinf(lin.k_par):
        print(
            "  longitudinal: no finite k_par: the Navier-Stokes operator stays unstable as k -> inf "
            f"(rate -> {lin.large_k_rate:.4g} nu_H), a breakdown of hydrodynamics at this dissipation"
        )
    else:
        print(f"  longitudinal: k_par  = {lin.k_par + 0.0:.6g} / l   L_par  = {lin.L_par_sigma:.6g} sigma = {lin.L_par:.6g} l")
    if box is not None:
        what = []
        if box["shear_unstable"]:
            what.append(f"shear (vortex) instability, rate {box['shear_rate']:.4g} nu_H")
        if box["longitudinal_unstable"]:
            what.append(f"longitudinal (clustering) instability, rate {box['longitudinal_rate']:.4g} nu_H")
        verdict = "linearly stable" if box["stable"] else "unstable: " + "; ".join(what)
        print(f"  box L = {box['L_sigma']:g} sigma = {box['L_l']:.4g} l (k_min = {box['k_min']:.4g}/l): {verdict}")
    return 0
