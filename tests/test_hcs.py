"""HCS: Haff's law against direct integration of dT/dt = -zeta(T) T; scaled clock."""
import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from granhydro import closures as C
from granhydro.hcs import HCS, mean_free_path_l, zeta_star


@pytest.mark.parametrize("alpha,phi,closure", [(0.9, 0.1, None), (0.5, 0.3, None), (0.2, 0.5, "torquato"), (0.7, 0.01, "boltzmann")])
def test_haff_law_matches_integrated_energy_balance(alpha, phi, closure):
    h = HCS(alpha, phi, T0=2.0, closure=closure)
    n = h.n
    sol = solve_ivp(lambda t, T: -C.zeta(n, T, alpha, closure) * T, (0, 5 * h.t0), [2.0],
                    rtol=1e-11, atol=1e-14, dense_output=True)
    t = np.linspace(0, 5 * h.t0, 7)
    np.testing.assert_allclose(h.temperature(t), sol.sol(t)[0], rtol=1e-8)


def test_scaled_time_is_integral_of_nu_and_inverts():
    h = HCS(0.8, 0.2)
    t = 3.7 * h.t0
    s_num, _ = quad(lambda tt: C.nu(h.n, h.temperature(tt)), 0, t, epsabs=0, epsrel=1e-12)
    assert h.scaled_time(t) == pytest.approx(s_num, rel=1e-10)
    assert h.physical_time(h.scaled_time(t)) == pytest.approx(t, rel=1e-12)
    c_num, _ = quad(lambda tt: C.collision_frequency(h.n, h.temperature(tt)), 0, t, epsabs=0, epsrel=1e-12)
    assert h.collisions_per_particle(t) == pytest.approx(c_num, rel=1e-10)
    assert h.time_from_collisions(h.collisions_per_particle(t)) == pytest.approx(t, rel=1e-12)


def test_elastic_hcs_is_stationary():
    h = HCS(1.0, 0.2)
    assert math.isinf(h.t0) and h.temperature(100.0) == 1.0
    assert h.scaled_time(2.0) == pytest.approx(2.0 * h.nu0)
    assert h.physical_time(h.scaled_time(2.0)) == pytest.approx(2.0)


def test_scaled_constants():
    assert zeta_star(0.9) == pytest.approx(C.zeta(0.3, 1.7, 0.9) / C.nu(0.3, 1.7), rel=1e-14)
    h = HCS(0.9, 0.1)
    # l is the same at any temperature
    n = h.n
    assert mean_free_path_l(n) == pytest.approx(math.sqrt(2 * 5.0) / C.nu(n, 5.0), rel=1e-14)
    assert h.t0 == pytest.approx(2 / h.zeta0)


def test_bad_hcs_input():
    with pytest.raises(ValueError, match="T = -1"):
        HCS(0.9, 0.1, T0=-1.0)
    with pytest.raises(ValueError, match="alpha"):
        HCS(1.1, 0.1)
