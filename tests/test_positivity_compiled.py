"""The compiled positivity limiter (solver/_positivity_nb.py) against the numpy reference (solver/positivity.py).

Both are run on states built to break the central scheme: a 2D (and a 3D) box with density
contrasts of 160 (voids at 0.025 <n>) and random velocities, and a cold supersonic stream (T = 1e-3
T_ref in 10 % of the cells, |U| ~ 3 v_T), stepped with 1-32 times the step rule's dt: the unlimited
SSP-RK3 step gives n < 0 or T < 0 there (asserted), the limited one keeps n and T positive in every
cell (by its construction: troubled stages are blended, split, floored) and conserves mass and
momentum to round-off (physical variables: no frame source), and the two implementations give the
same states to 1e-12 (each conserved variable relative to its largest value), with the same
counters.
"""
import numpy as np
import pytest

pytest.importorskip("numba")

from granhydro.scene import load_scene  # noqa: E402
from granhydro.solver import build  # noqa: E402
from granhydro.solver.model import StateError  # noqa: E402
from granhydro.solver.positivity import CompiledPositivityLimiter, PositivityLimiter  # noqa: E402


def _sim(dim, cells):
    ov = [f"domain.cells={cells}", "numerics.variables=physical", "output.progress=false"]
    if dim == 3:
        ov += ["domain.dimension=3"]
    return build(load_scene(None, ov))


def _state(sim, seed, cold):
    """Clusters and voids (n 0.025-4 <n>) and random velocities; ``cold``: T = 1e-3 T_ref in 10 % of the cells, |U| ~ 3 v_T."""
    rng = np.random.default_rng(seed)
    box, nm = sim.box, sim.n_mean
    N, L = box.ncells, box.lengths[0]
    s = np.prod([np.sin(2 * np.pi * box.centers[a] / L + a) for a in range(box.dimension)], axis=0)
    n = nm * 10 ** (1.1 * s / max(np.max(np.abs(s)), 1e-300) - 0.5) * np.exp(0.05 * rng.standard_normal(N))
    T = sim.T_ref * np.exp(0.3 * rng.standard_normal(N))
    amp = 0.8
    if cold:
        T = T * np.where(rng.random(N) < 0.1, 1e-3, 1.0)
        amp = 3.0
    U = amp * np.sqrt(sim.T_ref) * rng.standard_normal((box.dimension, N))
    return np.vstack([n, n * U, 1.5 * n * T + 0.5 * n * np.sum(U * U, axis=0)])


def _step(sim, cls, Q, dt):
    sim.limiter = cls(sim.model, sim.n_mean) if cls is not None else None
    Q2, _ = sim._ssp_step(Q, dt)
    return Q2, sim.limiter


def _close(a, b, tol=1e-12):
    scale = np.max(np.abs(a), axis=1, keepdims=True)
    return float(np.max(np.abs(a - b) / scale)) <= tol


#: (dimension, cells, seed, cold stream, dt / step rule's dt): limited stages, step splits (2D) and energy floors (3D)
CASES = [(2, 16, 5, False, 16), (2, 16, 3, False, 32), (2, 16, 3, True, 1), (2, 16, 3, True, 16), (2, 16, 4, True, 32),
         (3, 8, 3, True, 4), (3, 8, 6, True, 16)]


@pytest.mark.parametrize("dim, cells, seed, cold, factor", CASES)
def test_compiled_limiter_equals_numpy_and_keeps_positivity(dim, cells, seed, cold, factor):
    sim = _sim(dim, cells)
    Q = _state(sim, seed, cold)
    sim.Q = Q
    dt = factor * min(sim.step_limits().values())
    with pytest.raises(StateError, match=r"^(n|T) = -"):  # the state breaks the unlimited scheme
        _step(sim, None, Q, dt)
    ref, lr = _step(sim, PositivityLimiter, Q, dt)
    got, lc = _step(sim, CompiledPositivityLimiter, Q, dt)
    assert lr.limited_cells > 0 and (factor < 16 or lr.splits > 0) and (dim < 3 or factor > 8 or lr.floored_cells > 0)
    assert (lc.limited_cells, lc.splits, lc.floored_cells) == (lr.limited_cells, lr.splits, lr.floored_cells)
    assert _close(ref, got)
    n, U, T = sim.model.primitives(got)
    assert np.all(n > 0) and np.all(T > 0)  # positivity kept
    assert abs(got[0].sum() / Q[0].sum() - 1) < 1e-13  # mass
    scale = np.sum(np.abs(Q[1:-1]), axis=1)
    assert np.all(np.abs(got[1:-1].sum(axis=1) - Q[1:-1].sum(axis=1)) < 1e-12 * scale)  # momentum


def test_compiled_passes_equal_numpy_on_a_troubled_stage():
    """troubled, the fallback flux (with and without the heat-flux limit) and the energy floor, one by one."""
    sim = _sim(2, 16)
    Q = _state(sim, 4, True)
    sim.Q = Q
    dt = 4 * min(sim.step_limits().values())
    dQ, _ = sim.model.rhs(Q)
    Qs = Q + dt * dQ  # the unlimited Euler stage: troubled
    ref, got = PositivityLimiter(sim.model, sim.n_mean), CompiledPositivityLimiter(sim.model, sim.n_mean)
    bad = ref.troubled(Qs)
    assert bad.sum() > 0 and np.array_equal(bad, got.troubled(Qs))
    cells = ref._widen(bad)
    assert np.array_equal(cells, got._widen(bad))
    for heat in (True, False):
        ref.limit_heat_flux = got.limit_heat_flux = heat
        a, b = ref.correction(Q, cells), got.correction(Q, cells)
        assert np.any(a != 0) and _close(a, b, 1e-13)
    Fa, Fb = ref.energy_floor(Q, Qs), got.energy_floor(Q, Qs)
    assert ref.floored_cells > 0 and got.floored_cells == ref.floored_cells
    assert _close(Fa, Fb, 1e-14)
    assert abs(Fb[-1].sum() / Qs[-1].sum() - 1) < 1e-13  # the floor moves internal energy, conserving the total


def test_runs_pick_the_compiled_limiter_with_the_compiled_kernel():
    assert isinstance(build(load_scene(None, ["domain.cells=8"])).limiter, CompiledPositivityLimiter)
    sim = build(load_scene(None, ["domain.cells=8", "numerics.kernel=numpy"]))
    assert type(sim.limiter) is PositivityLimiter
