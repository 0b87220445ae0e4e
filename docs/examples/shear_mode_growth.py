"""Literate example: a single shear mode grows at the linear-theory rate.

Nondimensionalization: scaled HCS variables. Time is the scaled time s (ds = nu_H dt, nu the
kinetic-model collision frequency), lengths are in sigma for the box and in l = v0_H / nu_H for
wavenumbers, velocities in v0_H = sqrt(2 T_H / m). Code units m = sigma = k_B = 1.

The case `cases/shear_mode_1d.toml` seeds u_y(x) = A cos(k x) in a 1D periodic box whose side is
twice the shear critical length, so k = k_perp / 2. Linear theory (docs/theory.md) says

    A(s) = A(0) exp(lambda s),   lambda = zeta*/2 - eta* k^2.

Run it with ``python docs/examples/shear_mode_growth.py``; it asserts the answer.
"""
import numpy as np

from granhydro.scene import load_scene
from granhydro.solver import build

# 1. The scene: alpha = 0.9, phi = 0.1, L = 2 L_perp, 32 cells; the overrides go through the
#    same validation as the case file.
scene = load_scene("cases/shear_mode_1d.toml", ["stop.scaled_time=30"])
lin = scene.linear()  # the LinearHCS of the same material
k_l = lin.k_perp / 2.0
expected = float(lin.shear(k_l))
print(f"k l = {k_l:.4f}, k_perp l = {lin.k_perp:.4f}, predicted rate = {expected:.6f} nu_H")

# 2. Run it (no output folder: the history stays in memory).
sim = build(scene)
sim.run(progress=False)
h = sim.history_columns()
s, A = np.asarray(h["scaled_time"]), np.asarray(h["mode_amplitude"])

# 3. Fit log A(s) by least squares and compare.
rate = np.polyfit(s, np.log(A), 1)[0]
err = rate / expected - 1.0
print(f"measured rate = {rate:.6f} nu_H  (relative error {err:+.2e})")
assert abs(err) < 0.01, "the shear mode must grow at the linear rate within 1 %"
