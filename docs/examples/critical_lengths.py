"""Literate example: critical box sizes of the HCS over (alpha, phi), as a dispersion script would.

Nondimensionalization: wavenumbers in 1/l with l = v0/nu_H (v0 = sqrt(2T/m), nu the kinetic-model
collision frequency); box sides in sigma (code units m = sigma = k_B = 1). Both are independent of
time for hard spheres, so "is my box stable?" has one answer for the whole cooling history.

Near the elastic limit the shear critical wavenumber follows from lambda_perp = zeta*/2 - eta* k^2,
    k_perp = sqrt(zeta* / (2 eta*)),   zeta* = (5c/12)(1 - alpha^2),
so k_perp ~ sqrt(1 - alpha^2): the critical box side diverges as (1 - alpha^2)^(-1/2).
Run it with ``python docs/examples/critical_lengths.py [out.png]``; it asserts that scaling.
"""
import sys

import numpy as np

from granhydro.stability import LinearHCS

alphas = np.array([0.5, 0.7, 0.8, 0.9, 0.95, 0.99, 0.999, 0.9999])
table = {}
for phi in (0.05, 0.1, 0.2, 0.3):
    rows = [LinearHCS(a, phi) for a in alphas]
    table[phi] = (np.array([r.L_perp_sigma for r in rows]), np.array([r.L_par_sigma for r in rows]))
    print(f"phi = {phi}: L_perp/sigma = {np.round(table[phi][0], 1)}, L_par/sigma = {np.round(table[phi][1], 1)}")

# near alpha = 1 the shear critical length scales as (1 - alpha^2)^(-1/2)
L = table[0.1][0]
slope = np.polyfit(np.log(1 - alphas[-3:] ** 2), np.log(L[-3:]), 1)[0]
print(f"d ln L_perp / d ln(1 - alpha^2) near alpha = 1: {slope:.4f} (theory -1/2)")
assert abs(slope + 0.5) < 1e-3
# denser gases have shorter critical lengths (l shrinks as 1/(n chi))
assert np.all(table[0.3][0] < table[0.05][0])

if len(sys.argv) > 1:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
    for phi, (Lp, Ll) in table.items():
        (line,) = ax.loglog(1 - alphas**2, Lp, "-o", ms=3, label=rf"$L_\perp$, $\phi$={phi}")
        ax.loglog(1 - alphas**2, Ll, "--", color=line.get_color())
    ax.set_xlabel(r"$1-\alpha^2$")
    ax.set_ylabel(r"critical box side / $\sigma$ (dashed: $L_\parallel$)")
    ax.legend(fontsize=8)
    fig.savefig(sys.argv[1], dpi=110)
