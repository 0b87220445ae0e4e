"""Automatic collision cells follow the local mean free path (dsmc.cellsize.local_subcells, SceneDSMC._follow_density).

Physics check on a clustered state: a dense Gaussian blob (peak phi 0.04, width 4 sigma) in a dilute
background, an elastic Boltzmann gas (NTC: the partner is drawn from the particle's own collision
cell).  Its collision count over a short time (0.2 time units, free flight widens the blob by 0.25 %)
has an exact expectation, ``(1/2) int 4 sqrt(pi) n(x, t)^2 dx dt`` with the free-flight Gaussian
``n(x, t)``; a cell DSMC instead collides at the cell-averaged density, ``sum_c V_c nbar_c^2``.  The
cells the mean density asks for (l/4 at the mean density: one 4-sigma output cell) are as wide as
the blob and lose ~4.5 % of the collisions (exactly the cell-averaging prediction); the automatic
cells (l/4 at the densest output cell) agree with the exact count within 4 standard errors (Poisson
counts: se = sqrt(collisions)).  About 3 s.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import erf

from dsmc import compiled
from dsmc.cellsize import subcells_for_density
from dsmc.engine import SceneDSMC
from dsmc.spatial import CellIndex
from granhydro.closures import n_from_phi
from granhydro.scene import parse_scene

L, CELLS, WIDTH, PHI_PEAK, PHI_BACK = 64.0, 16, 4.0, 0.04, 0.001
N_PEAK, N_BACK = float(n_from_phi(PHI_PEAK)), float(n_from_phi(PHI_BACK))
M_BLOB = N_PEAK * WIDTH * math.sqrt(2 * math.pi)  # blob mass per unit cross-section
N_MEAN = (M_BLOB + N_BACK * L) / L


def _case(N: int, subcells: int, kernel: str = "auto") -> str:
    return f"""
[material]
alpha = 1.0
phi = {N_MEAN * math.pi / 6!r}
closure = "boltzmann"
[domain]
dimension = 1
length = {L}
length_unit = "sigma"
cells = {CELLS}
[initial]
kind = "hcs"
[stop]
scaled_time = 1000.0
[output]
vtk = false
progress = false
[dsmc]
particles = {N}
subcells = {subcells}
step = 0.002
chi_relax = 0.0
seed = 3
kernel = "{kernel}"
"""


def _blob(N: int, subcells: int, seed: int = 7, kernel: str = "auto"):
    """The replica with its particles replaced by the blob (Maxwellian, T = 1), and (N_blob, N_back)."""
    sim = SceneDSMC(parse_scene(_case(N, subcells, kernel)))
    rng = np.random.default_rng(seed)
    NG = int(rng.binomial(N, M_BLOB / (M_BLOB + N_BACK * L)))
    sim.x[0] = np.concatenate([rng.random(N - NG) * L, (L / 2 + WIDTH * rng.standard_normal(NG)) % L])
    sim.v[:] = rng.standard_normal((3, N))
    sim.index = CellIndex.build(sim.coll_grid, sim.x, N)
    sim.density.n_bar = sim.index.count * sim.w_coll  # chi_relax = 0: the instantaneous density
    return sim, NG, N - NG


def _expected(sim, NG: int, Nb: int, t_end: float, cell: float | None = None) -> float:
    """Expected collisions until ``t_end``: (1/2)/w int 4 sqrt(pi) int n^2 dx dt, the blob under free flight
    (variance WIDTH^2 + t^2 at T = 1); with ``cell``, the density averaged over cells of that size."""
    w = N_MEAN * L / sim.N
    nb, mG = Nb * w / L, NG * w

    def integral(t):
        st = math.sqrt(WIDTH * WIDTH + t * t)
        if cell is None:
            return nb * nb * L + 2 * nb * mG + mG * mG / (2 * math.sqrt(math.pi) * st)
        edges = np.arange(0.0, L + 0.5 * cell, cell) - L / 2
        mass = mG * 0.5 * np.diff(erf(edges / (math.sqrt(2) * st)))
        return float(np.sum((nb + mass / cell) ** 2) * cell)

    ts = np.linspace(0.0, t_end, 101)
    return 0.5 / w * 4 * math.sqrt(math.pi) * float(np.trapezoid([integral(t) for t in ts], ts))


@pytest.mark.skipif(not compiled.available(), reason="numba is not importable: the compiled engine is not checked")
def test_collision_count_in_a_dense_blob_auto_cells_agree_mean_density_cells_do_not():
    N, t_end = 800_000, 0.2
    sc = parse_scene(_case(N, 0))
    mean_rule = subcells_for_density(sc, N_MEAN)
    assert mean_rule == 1 and subcells_for_density(sc, N_PEAK) >= 4  # one output cell vs l/4 in the blob
    res = {}
    for label, sub in (("auto", 0), ("mean", mean_rule)):
        sim, NG, Nb = _blob(N, sub)
        while sim.time < t_end:
            sim.step()
        res[label] = (sim, NG, Nb)
    sim, NG, Nb = res["auto"]
    dx = L / CELLS
    assert sim.subcells >= 4 and dx / sim.subcells <= 0.25 * _l(float(sim.out_density().max()))
    exact = _expected(sim, NG, Nb, sim.time)
    se = math.sqrt(sim.collisions)
    assert abs(sim.collisions - exact) < 4 * se, (sim.collisions, exact, se)
    sim, NG, Nb = res["mean"]
    exact = _expected(sim, NG, Nb, sim.time)
    se = math.sqrt(sim.collisions)
    assert sim.subcells == 1 and exact - sim.collisions > 4 * se, (sim.collisions, exact, se)  # resolved bias
    cell_avg = _expected(sim, NG, Nb, sim.time, cell=dx)  # what a cell DSMC at these cells must give
    assert abs(sim.collisions - cell_avg) < 4 * se, (sim.collisions, cell_avg, se)


def _l(n: float) -> float:
    from granhydro.closures import get_closure
    from granhydro.hcs import mean_free_path_l

    return mean_free_path_l(n, get_closure("boltzmann"))


@pytest.mark.parametrize("kernel", ["numpy", pytest.param("numba", marks=pytest.mark.skipif(
    not compiled.available(), reason="numba is not importable"))])
def test_restart_across_a_regrid_is_bit_for_bit(kernel):
    """A checkpoint before the cells refine (step 0) and one after (step 12, a second re-evaluation
    passed) continue the run bit for bit: the checkpoint carries the current subdivision."""
    N = 40_000
    ref, _, _ = _blob(N, 0, kernel=kernel)
    saved = {}
    for k in range(25):
        if k in (0, 12):
            meta = ref.state_meta()
            meta.update(step=ref.step_count, time=ref.time, scaled_time=ref.s)
            saved[k] = ({a: b.copy() for a, b in ref.state_arrays().items()}, meta, ref.subcells)
        ref.step()
    assert saved[0][2] == 1 and saved[12][2] == ref.subcells > 1
    for k, (arrays, meta, sub) in saved.items():
        sim = SceneDSMC(parse_scene(_case(N, 0, kernel)), 0, (arrays, meta))
        assert sim.subcells == sub
        while sim.step_count < 25:
            sim.step()
        np.testing.assert_array_equal(sim.x, ref.x)
        np.testing.assert_array_equal(sim.v, ref.v)
        np.testing.assert_array_equal(sim.density.n_bar, ref.density.n_bar)
        assert sim.collisions == ref.collisions and sim.subcells == ref.subcells


def test_combined_metadata_records_the_automatic_cells_used(tmp_path):
    """With automatic cells the combined (replica) outputs record ``subcells = "auto"`` and the range the replicas
    used (here a heat mode of amplitude 0.3: the densest cell asks for more cells than the mean density's choice from
    the first step on), equal to the rows' ``subcells`` column, not the mean density's starting choice; a replica's
    own header (written at its start) says "auto" and the start's."""
    import warnings

    from dsmc.cellsize import resolve_subcells
    from dsmc.ensemble import run_scene
    from granhydro.output import read_csv
    from granhydro.scene import load_scene

    scene = load_scene("heat_mode_1d.toml", ["initial.amplitude=0.3", "dsmc.particles=20000", "stop.scaled_time=0.5"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        start = resolve_subcells(scene, warn=False)
        summary = run_scene(scene, tmp_path / "run", replicas=3, force=True)
    cols, meta = read_csv(tmp_path / "run" / "diagnostics.csv")
    used = sorted({int(round(s)) for s in cols["subcells"]})
    assert used[-1] > start  # the run's cells are not the start's: the check below can fail
    lo, hi = summary["subcells_used"]
    assert (lo, hi) == (used[0], used[-1])
    assert meta["subcells"] == "auto" and meta["subcells_used"].startswith(f"{lo} " if lo == hi else f"{lo}-{hi} ")
    _, rmeta = read_csv(tmp_path / "run" / "replica_000" / "diagnostics.csv")  # a replica's header: its start
    assert rmeta["subcells"] == "auto" and rmeta["subcells_used"].startswith(f"{start} at step 0 ")
    if compiled.available() and summary["kernel"] == "numba":  # the compiler that built the kernel
        import numba

        assert meta["numba"] == numba.__version__
