"""The equations written once: the IMEX split is exact, and the step rule's operator is the stability module's."""
import dataclasses

import numpy as np
import pytest

from granhydro.scene import load_scene
from granhydro.solver import Simulation
from granhydro.solver.fipy_terms import implicit_tendency
from granhydro.solver.model import Model
from granhydro.stability import LinearHCS
from granhydro.transport import get_transport


def _euler_set(ts):
    """The set ``ts`` with every dissipative coefficient set to 0: what remains is the explicit (Euler) part."""

    def arith(n, T, alpha, chi, g, transfer):
        p, zeta, nu, eta, kappa, lam, mu = ts.arith(n, T, alpha, chi, g, transfer)
        z = 0.0 * p
        return p, z, nu, z, z, z, z

    return dataclasses.replace(ts, arith=arith)


def _random_state(sim, rng):
    Q = sim.Q.copy()
    n, U, T = sim.model.primitives(Q)
    n = n * (1 + 0.2 * rng.uniform(-1, 1, n.shape))
    T = T * (1 + 0.3 * rng.uniform(-1, 1, T.shape))
    U = U + 0.3 * rng.normal(size=U.shape)
    Q[0], Q[1:-1], Q[-1] = n, n * U, 1.5 * n * T + 0.5 * n * np.sum(U * U, axis=0)
    return Q


@pytest.mark.parametrize("transport", ["kinetic_model", "enskog"])
@pytest.mark.parametrize("convection", ["central", "upwind"])
def test_implicit_part_equals_the_dissipative_part_of_the_explicit_rhs(transport, convection):
    """rhs(full set) - rhs(the set without eta, kappa, lam, mu, zeta; gamma = 0) = implicit_tendency, 2D random state."""
    scene = load_scene("cluster_2d.toml", ["domain.cells=8", f"material.transport={transport}", f"numerics.convection={convection}"])
    sim = Simulation(scene)
    Q = _random_state(sim, np.random.default_rng(11))
    m = sim.model
    full, _ = m.rhs(Q)
    n, U, T, tr = m.last_check
    euler = Model(m.box, m.comps, m.alpha, m.closure, 0.0, m.rhie_chow, convection=m.convection,
                  transport=_euler_set(m.transport))
    explicit, _ = euler.rhs(Q)
    Im, IE = implicit_tendency(m, n, U, T, tr)
    scale = np.max(np.abs(full), axis=1, keepdims=True)
    np.testing.assert_allclose((full - explicit)[1:-1] / scale[1:-1], Im / scale[1:-1], rtol=0, atol=1e-13)
    np.testing.assert_allclose((full - explicit)[-1] / scale[-1], IE / scale[-1], rtol=0, atol=1e-13)
    # mass has no implicit part (the compiled central kernels' mass flux multiplies by 1/dx: equal to round-off)
    np.testing.assert_allclose(full[0] / scale[0], explicit[0] / scale[0], rtol=0, atol=1e-13)
    assert np.max(np.abs(IE)) > 0.1 * scale[-1, 0]  # a real test: the implicit part is not negligible


@pytest.mark.parametrize("transport", ["kinetic_model", "enskog"])
def test_step_rule_uses_the_stability_operator(transport, monkeypatch):
    """steprule.spectrum gets its matrix from LinearHCS.longitudinal_symbol/shear_symbol: doubling them doubles it."""
    from granhydro.solver import steprule

    # rhie_chow = 0: its term is added beside the symbol (tests/test_steprule_rhie_chow.py checks it)
    scene = load_scene("cluster_2d.toml", ["domain.cells=16", f"material.transport={transport}", "numerics.rhie_chow=0"])
    sim = Simulation(scene)  # HCS initial state: U = 0 (no convective shift), central convection (no damping)
    sim.Q[1:-1] = 0.0
    base = steprule.spectrum(sim)
    lin = scene.linear()
    assert lin.transport is get_transport(transport)
    orig_l, orig_s = LinearHCS.longitudinal_symbol, LinearHCS.shear_symbol
    k = np.array([0.05, 0.3, 1.1])  # at the symbols of exact derivatives the symbol is the Fourier matrix
    np.testing.assert_array_equal(orig_l(lin, k, k * k), lin.longitudinal_matrix(k))
    monkeypatch.setattr(LinearHCS, "longitudinal_symbol", lambda self, s1, s2: 2.0 * orig_l(self, s1, s2))
    monkeypatch.setattr(LinearHCS, "shear_symbol", lambda self, s2: 2.0 * orig_s(self, s2))
    doubled = steprule.spectrum(sim)
    dist = np.min(np.abs(doubled[:, None] - 2.0 * base[None, :]), axis=1)  # each eigenvalue has its double
    assert doubled.size == base.size and np.max(dist) < 1e-10 * np.max(np.abs(base))
