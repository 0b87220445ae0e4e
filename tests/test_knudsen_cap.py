"""The Knudsen (free-streaming) cap on the diffusivities, ``numerics.knudsen_cap`` (granhydro.solver.knudsen).

* linear regime: at the recommended C the cap moves the heat-mode (the real, clustering longitudinal
  eigenvalue) and shear-mode rates of the box modes m = 1..4 by < 1e-4 relative at the shipped cluster
  resolutions (the linearised capped fluxes carry the cap's factor at the mean state only: its
  derivatives multiply a gradient, second order), and by > 1e-3 at C = 1 (the check can fail);
* the compiled kernels equal the numpy path to 1e-12 after 100 steps with the cap on and active;
* the explicit step rule's diffusive limit is the capped one, against an independent evaluation;
* bad values of the key are refused with the key, the value and the valid range.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from granhydro.closures import transport
from granhydro.scene import SceneError, load_scene
from granhydro.solver import build
from granhydro.solver.knudsen import LINEAR_SAFE, capped_transport_set, knudsen_cap
from granhydro.stability import LinearHCS
from hydro_steps import steps as _steps

TOL = 1e-12


def _mode_changes(case, C):
    """Largest change of the shear and heat (real, clustering branch) rates over the box modes m = 1..4,
    relative to ``max(|rate|, zeta*/2)``: relative, except near the critical wave number where a rate
    crosses 0 (there in units of the HCS rate zeta*/2)."""
    sc = load_scene(case)
    m = sc.material
    lin = sc.linear()
    box, cells = sc.box_sigma(), sc.domain.shape()
    dx = min(b / c for b, c in zip(box, cells))
    capped = LinearHCS(m.alpha, m.phi, m.closure_obj, capped_transport_set(m.transport_obj, C * dx))
    k = 2.0 * math.pi * np.arange(1, 5) / (box[0] / lin.l)  # box modes m = 1..4 (units 1/l)
    scale = 0.5 * lin.zeta_star
    s0, s1 = lin.shear(k), capped.shear(k)
    h0, h1 = lin.longitudinal_modes(k)[0][:, 0], capped.longitudinal_modes(k)[0][:, 0]
    assert np.all(h0.imag == 0.0) and np.all(h1.imag == 0.0)  # the real (heat) branch
    shear = np.abs(s1 - s0) / np.maximum(np.abs(s0), scale)
    heat = np.abs(h1 - h0) / np.maximum(np.abs(h0), scale)
    return float(np.max(shear)), float(np.max(heat))


@pytest.mark.parametrize("case, C", [("cluster_2d.toml", LINEAR_SAFE), ("cluster_3d.toml", LINEAR_SAFE), ("cluster_3d.toml", 8.0)])
def test_recommended_cap_leaves_the_linear_shear_and_heat_modes_alone(case, C):
    shear, heat = _mode_changes(case, C)
    assert shear < 1e-4 and heat < 1e-4
    shear1, heat1 = _mode_changes(case, C / 8.0)
    assert heat1 > 1e-3  # a cap 8x lower is active in the bulk: the measure sees it


def test_cap_function_limits_and_identity():
    n, T = np.array([1e-4, 0.1, 0.1]), np.array([40.0, 1.0, 1.0])
    tr = transport(n, T, 0.9)
    L = 1.0
    eta, kappa, lam, mu = knudsen_cap(n, T, tr.eta, tr.kappa, tr.lam, tr.mu, L)
    Dmax = L * np.sqrt(T)
    # the void (l >> L): D_eff -> D_max; free streaming
    assert 2.0 * lam[0] / (3.0 * n[0]) == pytest.approx(Dmax[0], rel=1e-6)
    assert eta[0] / n[0] == pytest.approx(Dmax[0], rel=1e-6)
    assert mu[0] / lam[0] == pytest.approx(tr.mu[0] / tr.lam[0], rel=1e-14)  # the heat flux scaled as a whole
    # small D / D_max: 1 - f = r^4 / 4 to leading order
    r = 2.0 * tr.lam[1] / (3.0 * n[1] * 1e3 * Dmax[1])
    lam_far = knudsen_cap(n, T, tr.eta, tr.kappa, tr.lam, tr.mu, 1e3 * L)[2]
    assert 1.0 - lam_far[1] / tr.lam[1] == pytest.approx(r**4 / 4.0, rel=1e-3)
    off = knudsen_cap(n, T, tr.eta, tr.kappa, tr.lam, tr.mu, math.inf)
    for a, b in zip(off, (tr.eta, tr.kappa, tr.lam, tr.mu)):
        assert np.array_equal(a, b)  # off: bit for bit


ACTIVE = 0.5  # a cap active in the bulk of the small test boxes (D / D_max ~ 1)


@pytest.mark.parametrize("case, overrides", [
    ("cluster_2d.toml", ["domain.cells=32", "domain.length=2", "initial.amplitude=0.1", "initial.cutoff=4"]),
    ("cluster_3d.toml", ["domain.cells=12", "domain.length=1", "initial.amplitude=0.1"]),
])
def test_compiled_equals_numpy_with_the_cap_on(case, overrides):
    pytest.importorskip("numba")
    base = overrides + ["output.progress=false"]
    a, b, off = (build(load_scene(case, base + [f"numerics.kernel={k}", f"numerics.knudsen_cap={c}"]))
                 for k, c in (("numpy", ACTIVE), ("numba", ACTIVE), ("numpy", 0)))
    assert type(b.model).__name__ == "CompiledModel"
    la, lb = _steps(a, 100), _steps(b, 100)
    _steps(off, 100)
    assert a.time == pytest.approx(b.time, rel=TOL)
    rel = float(np.max(np.abs(a.Q - b.Q) / np.max(np.abs(a.Q), axis=1, keepdims=True)))
    assert rel < TOL
    for k in la:
        assert la[k] == pytest.approx(lb[k], rel=TOL)
    # the cap is active here: the uncapped run differs (at equal step count)
    assert float(np.max(np.abs(off.Q - a.Q) / np.max(np.abs(a.Q), axis=1, keepdims=True))) > 1e-6


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
def test_step_rule_uses_the_capped_diffusivities(kernel):
    if kernel == "numba":
        pytest.importorskip("numba")
    C = ACTIVE
    sim = build(load_scene("cluster_3d.toml", ["domain.cells=12", "domain.length=1", "initial.amplitude=0.1",
                                               f"numerics.kernel={kernel}", f"numerics.knudsen_cap={C}", "output.progress=false"]))
    rng = np.random.default_rng(0)
    Q = sim.Q.copy()
    Q[0] *= np.exp(-2.5 * np.abs(rng.standard_normal(Q[0].shape)))  # n down by up to ~3 decades: void-like cells
    Q[-1] = Q[0] * 1.5 * sim.T_ref * np.exp(rng.standard_normal(Q[0].shape)) + 0.5 * np.sum(Q[1:-1] ** 2, axis=0) / Q[0]
    sim.Q = Q
    lim = sim.step_limits()
    # independent: the uncapped coefficients, the cap written out here
    n, T = Q[0], (2.0 / 3.0) * (Q[-1] / Q[0] - 0.5 * np.sum(Q[1:-1] ** 2, axis=0) / Q[0] ** 2)
    tr = transport(n, T, sim.alpha, sim.closure)
    Dmax = C * min(sim.box.dx) * np.sqrt(T)
    f = lambda D: (1.0 + (D / Dmax) ** 4) ** -0.25  # noqa: E731
    De, Dq = tr.eta / n, 2.0 * tr.lam / (3.0 * n)
    D = np.maximum((4.0 / 3.0 * tr.eta + tr.kappa) / n * f(De), Dq * f(Dq))
    inv = sum(1.0 / h**2 for h in sim.box.dx)
    fourier = sim.scene.numerics.fourier
    assert lim["diffusion"] == pytest.approx(fourier / (2.0 * np.max(D) * inv), rel=1e-12)
    D0 = np.maximum((4.0 / 3.0 * tr.eta + tr.kappa) / n, Dq)
    assert lim["diffusion"] > 10.0 * fourier / (2.0 * np.max(D0) * inv)  # the cap pays in the voids


@pytest.mark.parametrize("value, match", [
    ("-1", "numerics.knudsen_cap"), ("nan", "numerics.knudsen_cap = nan"), ("inf", "numerics.knudsen_cap"),
    ("2000", "numerics.knudsen_cap"), ('"big"', "numerics.knudsen_cap"),
])
def test_bad_knudsen_cap_is_refused(value, match):
    with pytest.raises(SceneError, match=match):
        load_scene("cluster_3d.toml", [f"numerics.knudsen_cap={value}"])


@pytest.mark.parametrize("other", ["numerics.time_scheme=fipy_imex", "numerics.diffusion=sts"])
def test_knudsen_cap_refused_where_it_is_not_applied(other):
    with pytest.raises(SceneError, match="numerics.knudsen_cap = 8.0 is not applied with"):
        load_scene("cluster_3d.toml", ["numerics.knudsen_cap=8", other])
